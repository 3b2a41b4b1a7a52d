"""Debug views drawn over the reflections in the viewport.

* Construction rays (the paper's figure 3): for each triangle of the selected reflectors, and for the
  reflector triangle under the mouse, the triangle in grey and its three construction rays (the eye ray
  reflected about the vertex normals) in red.
* kd-tree leaf boxes of every diffuse source, in world space.
* A per-camera candidate heat map: each reflector triangle coloured by the number of candidate points
  its camera projects this frame (log scale, blue few to red many, grey none).

The geometry is built by plain numpy functions (tested without a GPU); ``draw`` only uploads and draws.
"""

from __future__ import annotations

import bpy
import numpy as np

from ... import gpu_shaders
from ..blender import runtime
from ..core.c3rc import build_c3rcs

MAX_RAY_TRIANGLES = 512
MAX_LEAF_BOXES = 4096
RAY_COLOR = (0.95, 0.1, 0.05, 1.0)
TRIANGLE_COLOR = (0.55, 0.55, 0.55, 1.0)
LEAF_COLOR = (0.1, 0.85, 0.3, 0.6)
NONE_COLOR = (0.5, 0.5, 0.5, 0.35)
HEAT_ALPHA = 0.55
DEPTH_BIAS = 2e-4

_BOX_EDGES = np.array(
    [(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7), (0, 4), (1, 5), (2, 6), (3, 7)]
)


# The mouse over a 3D viewport, kept by the c3rc.track_hover operator in the runtime.
def hover() -> tuple[int, int, int] | None:
    """(region pointer, x, y) of the mouse over a 3D viewport, or None."""
    return runtime.get().hover


def set_hover(at: tuple[int, int, int] | None) -> None:
    runtime.get().hover = at


def hover_tracking() -> bool:
    return runtime.get().hover_tracking


def set_hover_tracking(on: bool) -> None:
    runtime.get().hover_tracking = on


def pixel_ray(view_proj: np.ndarray, viewport: tuple[int, int], x: float, y: float) -> tuple:
    """World ray (origin, unit direction) through region pixel (x, y); y counts up from the bottom, as
    Blender's event.mouse_region_y does."""
    w, h = viewport
    ndc = np.array([2 * x / w - 1, 2 * y / h - 1])
    inv = np.linalg.inv(np.asarray(view_proj, np.float64))
    near, far = (inv @ np.array([ndc[0], ndc[1], z, 1.0]) for z in (-1.0, 1.0))
    near, far = near[:3] / near[3], far[:3] / far[3]
    d = far - near
    return near, d / np.linalg.norm(d)


def pick_triangle(reflectors: list, origin: np.ndarray, direction: np.ndarray) -> tuple[int, int] | None:
    """(reflector index, face index) of the nearest reflector triangle the ray hits, or None.

    Moller-Trumbore over every triangle at once (vectorised; no loop over triangles).
    """
    best = (np.inf, None)
    for ri, r in enumerate(reflectors):  # a few reflector objects
        v = np.asarray(r.vertices, np.float64)[np.asarray(r.faces)]
        e1, e2 = v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]
        p = np.cross(direction, e2)
        det = np.einsum("ij,ij->i", e1, p)
        ok = np.abs(det) > 1e-12
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        s = origin - v[:, 0]
        u = np.einsum("ij,ij->i", s, p) * inv
        q = np.cross(s, e1)
        w = (q @ direction) * inv
        t = np.einsum("ij,ij->i", e2, q) * inv
        hit = ok & (u >= 0) & (w >= 0) & (u + w <= 1) & (t > 0)
        if np.any(hit):
            k = int(np.argmin(np.where(hit, t, np.inf)))
            if t[k] < best[0]:
                best = (float(t[k]), (ri, k))
    return best[1]


def _stride(n: int, cap: int) -> np.ndarray:
    return np.arange(n) if n <= cap else np.linspace(0, n - 1, cap).astype(np.int64)


def construction_rays(
    reflectors: list, eye: np.ndarray, length: float, faces: list[np.ndarray | None] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """LINES (positions (M, 3), colours (M, 4)): triangle outlines and construction rays, world space.

    ``faces``: per reflector, the face indices to show (None: all, thinned to MAX_RAY_TRIANGLES).
    """
    pos, col = [], []
    for i, r in enumerate(reflectors):
        cams = build_c3rcs(r.vertices, r.faces, np.asarray(eye, np.float64), r.normals, dtype=np.float64)
        want = None if faces is None else faces[i]
        idx = (
            _stride(cams.count, MAX_RAY_TRIANGLES)
            if want is None
            else np.flatnonzero(np.isin(cams.tri, want))
        )
        v, d = cams.v[idx], cams.d[idx]
        edges = np.stack([v, np.roll(v, -1, axis=1)], axis=2).reshape(-1, 3)  # (n, 3 edges, 2 ends)
        rays = np.stack([v, v + length * d], axis=2).reshape(-1, 3)
        pos += [edges, rays]
        col += [np.tile(TRIANGLE_COLOR, (len(edges), 1)), np.tile(RAY_COLOR, (len(rays), 1))]
    if not pos:
        return np.zeros((0, 3)), np.zeros((0, 4))
    return np.concatenate(pos), np.concatenate(col)


def leaf_boxes(sources: list) -> tuple[np.ndarray, np.ndarray]:
    """LINES of the kd-tree leaf boxes of every source, transformed to world space."""
    pos = []
    for src in sources:
        leaves = src.tree.leaves[_stride(len(src.tree.leaves), MAX_LEAF_BOXES)]
        lo, hi = src.tree.node_lo[leaves], src.tree.node_hi[leaves]
        bits = np.array([[(k >> a) & 1 for a in range(3)] for k in range(8)], bool)  # corner k: x, y, z bits
        corners = np.where(bits[None], hi[:, None], lo[:, None])  # (n, 8, 3)
        m = np.asarray(src.matrix_world, np.float64)
        corners = corners @ m[:3, :3].T + m[:3, 3]
        pos.append(corners[:, _BOX_EDGES].reshape(-1, 3))
    if not pos:
        return np.zeros((0, 3)), np.zeros((0, 4))
    p = np.concatenate(pos)
    return p, np.tile(LEAF_COLOR, (len(p), 1))


def candidates_per_camera(plan: object) -> np.ndarray:
    """(N,) candidate points of each camera of the plan, summed over the sources."""
    n = plan.cams.count
    total = np.zeros(n, np.float64)
    for pairs in plan.sources:
        if pairs.n_pairs:
            total += np.bincount(pairs.cam, weights=pairs.count, minlength=n)[:n]
    return total


def heat_colors(counts: np.ndarray) -> np.ndarray:
    """(N, 4) colours: log-scaled blue (few) to red (many), grey for none."""
    counts = np.asarray(counts, np.float64)
    top = np.log1p(counts.max()) if len(counts) and counts.max() > 0 else 1.0
    t = np.log1p(counts) / top
    rgb = np.stack([t, 1.0 - np.abs(2 * t - 1), 1.0 - t], axis=1)
    out = np.c_[rgb, np.full(len(t), HEAT_ALPHA)]
    out[counts == 0] = NONE_COLOR
    return out


def heat_map(plan: object) -> tuple[np.ndarray, np.ndarray]:
    """TRIS (positions (3N, 3), colours (3N, 4)): each camera's base triangle in its heat colour."""
    counts = candidates_per_camera(plan)
    tris = np.asarray(plan.cams.v, np.float64).reshape(-1, 3)
    return tris, np.repeat(heat_colors(counts), 3, axis=0)


def _draw(kind: str, pos: np.ndarray, col: np.ndarray, viewproj: np.ndarray) -> int:
    if len(pos) == 0:
        return 0
    from gpu_extras.batch import batch_for_shader
    from mathutils import Matrix

    shader = gpu_shaders.get("debug_color")
    batch = batch_for_shader(
        shader,
        kind,
        {"pos": np.ascontiguousarray(pos, np.float32), "color": np.ascontiguousarray(col, np.float32)},
    )
    shader.bind()
    shader.uniform_float("viewproj", Matrix(np.asarray(viewproj, np.float64).tolist()))
    shader.uniform_float("depth_bias", DEPTH_BIAS)
    batch.draw(shader)
    return len(pos)


def selected_reflectors(context: bpy.types.Context, reflectors: list) -> list:
    """The reflectors that are selected (the active one counts too)."""
    names = {o.name for o in getattr(context, "selected_objects", None) or []}
    active = getattr(context, "active_object", None)
    if active is not None:
        names.add(active.name)
    return [r for r in reflectors if r.name in names]


def hovered_triangle(context: bpy.types.Context, inputs: object) -> tuple[int, int] | None:
    """(reflector index, face) under the mouse when it is over this region, else None."""
    at = hover()
    region = getattr(context, "region", None)
    if at is None or region is None or at[0] != region.as_pointer():
        return None
    origin, direction = pixel_ray(inputs.view_proj, inputs.viewport, at[1] + 0.5, at[2] + 0.5)
    return pick_triangle(inputs.reflectors, origin, direction)


def draw(context: bpy.types.Context, settings: object, inputs: object, renderer: object) -> dict:
    """Draw the debug views that are on into the bound framebuffer; returns vertices drawn per view."""
    import gpu

    from ..gpu.targets import saved_state

    drawn = {"heat_map": 0, "leaf_boxes": 0, "construction_rays": 0}
    vp = inputs.view_proj
    with saved_state():
        gpu.state.depth_test_set("LESS_EQUAL")
        gpu.state.depth_mask_set(False)
        gpu.state.blend_set("ALPHA")
        if settings.debug_heatmap:
            plan, _reused = renderer.plan(inputs)
            drawn["heat_map"] = _draw("TRIS", *heat_map(plan), vp)
        if settings.debug_leaves:
            drawn["leaf_boxes"] = _draw("LINES", *leaf_boxes(inputs.sources), vp)
        if settings.debug_rays:
            refl = selected_reflectors(context, inputs.reflectors)
            faces: list = [None] * len(refl)
            hovered = hovered_triangle(context, inputs)
            if hovered is not None:
                r = inputs.reflectors[hovered[0]]
                if r in refl:
                    faces[refl.index(r)] = None  # already shown whole
                else:
                    refl.append(r)
                    faces.append(np.array([hovered[1]]))
            pos, col = construction_rays(refl, inputs.eye, float(settings.debug_ray_length), faces)
            drawn["construction_rays"] = _draw("LINES", pos, col, vp)
    return drawn
