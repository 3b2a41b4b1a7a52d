"""Construction-ray refinement: smaller cameras where interpolating a camera's three reflected rays strays
from the mirror's own reflected field.

A C3RC's rays are the linear interpolation of its three construction rays. The mirror (and Cycles)
reflects each pixel's view ray about the interpolated smooth normal instead, which is not linear in the
barycentrics: the view direction turns across a triangle and the normal is renormalised. On a coarsely
tessellated smooth reflector (a low-poly cylinder's tall triangles span much of the view) the two fields
part, and reflected points land a pixel or more from where Cycles puts them. The base stays the flat
triangle either way, so splitting a camera into four at its edge midpoints, with the exact reflected
ray there, keeps its surface and brings its rays to the exact field at those points.

The bound, per edge of a camera: at the midpoint the exact ray differs from the interpolated one by the
chord ``delta``; the construction rays at the edge's ends part by ``alpha`` over its length ``l``. A
point at distance ``t`` along the exact ray is reached by the camera from a base point about
``delta t l / (l + alpha t)`` away (the rays' spread turns a sideways miss into a shift of the base),
which grows with ``t``: at ``t = reach``, the farthest a diffuse object lies, scaled to pixels by the
edge's own length on screen, it bounds the camera's error. Cameras over ``MAX_ERROR_PX`` split, up to
``MAX_LEVELS`` times, never into pieces under four times the screen-area floor (a smaller camera would
show the environment only), and at most ``max(EXTRA_PER_CAMERA x cameras, EXTRA_FLOOR)`` new cameras a
frame, the worst first. With nothing to reflect nothing splits (the environment is looked up per pixel
along the exact ray).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ._vec import cross, dot, norm
from .c3rc import C3RCSet, _normalize, reflect_directions
from .valid_reflection import valid_reflection_normal

__all__ = ["MAX_ERROR_PX", "MAX_LEVELS", "corner_normals", "ray_error_px", "refine_cameras"]

MAX_ERROR_PX = 0.5  # a camera whose bound exceeds this many pixels splits
MAX_LEVELS = 2  # at most 16 cameras per triangle
EXTRA_PER_CAMERA = 3  # the frame's new cameras at most this many times its cameras ...
EXTRA_FLOOR = 8192  # ... or this many, whichever is more (a coarse mesh has few cameras to start with)
_EDGES = ((0, 1), (1, 2), (2, 0))
# _EDGES' first ends, then their second ends
_EDGE_ENDS = tuple(np.array(ends) for ends in zip(*_EDGES, strict=True))
_PIECES = np.array([[0, 3, 5], [3, 1, 4], [5, 4, 2], [3, 4, 5]])  # corners 0-2, edge midpoints 3-5


def corner_normals(cams: C3RCSet, normals: np.ndarray) -> np.ndarray:
    """(N, 3, 3) the smooth normals at each camera's corners as build_c3rcs uses them before Cycles'
    tilt: unit, a zero one replaced by the face normal, one against the face normal negated."""
    fn, _ = _normalize(cross(cams.v[:, 1] - cams.v[:, 0], cams.v[:, 2] - cams.v[:, 0]))
    n, length = _normalize(np.asarray(normals, np.float64))
    n = np.where((length > 0)[..., None], n, fn[:, None, :])
    return np.where((dot(n, fn[:, None, :]) < 0)[..., None], -n, n)


def _directions(eye: np.ndarray, p: np.ndarray, n: np.ndarray, ng: np.ndarray) -> np.ndarray:
    """(M, 3) the exact reflected rays at points ``p`` of triangles with unit normal ``ng`` (facing the
    eye) about the interpolated smooth normals ``n`` (not unit), tilted as Cycles tilts them."""
    n, _ = _normalize(n)
    to_eye, _ = _normalize(eye - p)
    return reflect_directions(eye, p, valid_reflection_normal(ng, to_eye, n))


def _screen(p: np.ndarray, view_proj: np.ndarray, viewport: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """(pixel positions (..., 2), in front of the eye (...)) of world points ``p`` (..., 3); the products
    written out (a matmul over a stack of 3 x 3 blocks costs several times more)."""
    m = view_proj
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    w = x * m[3, 0] + y * m[3, 1] + z * m[3, 2] + m[3, 3]
    front = w > 0
    inv = 1.0 / np.where(front, w, 1.0)
    px = np.stack(
        [
            (x * m[0, 0] + y * m[0, 1] + z * m[0, 2] + m[0, 3]) * inv * (0.5 * viewport[0]),
            (x * m[1, 0] + y * m[1, 1] + z * m[1, 2] + m[1, 3]) * inv * (0.5 * viewport[1]),
        ],
        axis=-1,
    )
    return px, front


def ray_error_px(
    v: np.ndarray,
    d: np.ndarray,
    d_mid: np.ndarray,
    view_proj: np.ndarray,
    viewport: tuple[int, int],
    reach: np.ndarray,
) -> np.ndarray:
    """(N,) each camera's error bound in pixels (module docstring): corners ``v`` and construction rays
    ``d`` (N, 3, 3), the exact rays at the edge midpoints ``d_mid`` (N, 3, 3; edges 01, 12, 20), and
    ``reach`` (N,) the farthest a diffuse object lies from the camera. 0 where a corner is behind the eye."""
    px, front = _screen(v, view_proj, viewport)
    return _error_px(v, d, d_mid, px, front, reach)


def _error_px(
    v: np.ndarray, d: np.ndarray, d_mid: np.ndarray, px: np.ndarray, front: np.ndarray, reach: np.ndarray
) -> np.ndarray:
    """ray_error_px with the corners' pixel positions ``px`` (N, 3, 2) and ``front`` (N, 3) given."""
    # The three edges (01, 12, 20) at once: (N, 3) per quantity, a third of the numpy calls.
    a, b = _EDGE_ENDS
    edge_px = np.hypot(px[:, a, 0] - px[:, b, 0], px[:, a, 1] - px[:, b, 1])
    err = _edge_bound(v[:, a], v[:, b], d[:, a], d[:, b], d_mid, edge_px, reach[:, None])
    return np.where(np.all(front, axis=1), np.maximum(err.max(axis=1), 0.0), 0.0)


def _edge_bound(
    va: np.ndarray,
    vb: np.ndarray,
    da: np.ndarray,
    db: np.ndarray,
    d_mid: np.ndarray,
    edge_px: np.ndarray,
    reach: np.ndarray,
) -> np.ndarray:
    """(N,) the bound of one edge (ends va, vb with rays da, db; the exact ray d_mid at its midpoint;
    its length on screen edge_px): delta edge_px reach / (l + alpha reach), 0 where undefined. Any
    leading shape (N, 3 edges) works alike."""
    lin, _ = _normalize(da + db)
    delta, alpha = norm(d_mid - lin), norm(da - db)
    with np.errstate(divide="ignore", invalid="ignore"):
        e = delta * edge_px * reach / (norm(va - vb) + alpha * reach)
    return np.nan_to_num(e, nan=0.0, posinf=0.0)


def _area_px(px: np.ndarray) -> np.ndarray:
    """(N,) screen areas of triangles with corners at pixel positions ``px`` (N, 3, 2)."""
    e1, e2 = px[:, 1] - px[:, 0], px[:, 2] - px[:, 0]
    return 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])


def _longest_edge_error(
    cams: C3RCSet, normals: np.ndarray, eye: np.ndarray, px: np.ndarray, front: np.ndarray, reach: np.ndarray
) -> np.ndarray:
    """(N,) the bound on each camera's longest edge on screen alone: one exact ray a camera, a third of
    the full bound's work, to find the few cameras worth the full one (the error grows with the edge)."""
    v, d = cams.v.astype(np.float64), cams.d.astype(np.float64)
    lengths = [np.hypot(px[:, a, 0] - px[:, b, 0], px[:, a, 1] - px[:, b, 1]) for a, b in _EDGES]
    first = (lengths[0] >= lengths[1]) & (lengths[0] >= lengths[2])
    second = ~first & (lengths[1] >= lengths[2])

    def pick(x: np.ndarray, corner: int) -> np.ndarray:
        """x's rows at each camera's longest edge's first (0) or second (1) corner."""
        ends = [x[:, e[corner]] for e in _EDGES]
        return np.where(first[:, None], ends[0], np.where(second[:, None], ends[1], ends[2]))

    va, vb, da, db = pick(v, 0), pick(v, 1), pick(d, 0), pick(d, 1)
    edge_px = np.where(first, lengths[0], np.where(second, lengths[1], lengths[2]))
    ng, _ = _normalize(cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]))
    dm = _directions(eye, 0.5 * (va + vb), pick(normals, 0) + pick(normals, 1), ng)
    return np.where(np.all(front, axis=1), _edge_bound(va, vb, da, db, dm, edge_px, reach), 0.0)


def _concat(a: C3RCSet, b: C3RCSet) -> C3RCSet:
    """The cameras of ``a`` then those of ``b`` (``a``'s skipped counts)."""
    return replace(a, **{k: np.concatenate([getattr(a, k), getattr(b, k)]) for k in ("v", "d", "tri")})


def refine_cameras(
    cams: C3RCSet,
    normals: np.ndarray,
    eye: np.ndarray,
    view_proj: np.ndarray,
    viewport: tuple[int, int],
    reach: np.ndarray,
    *,
    min_footprint_px: float,
    fixed: np.ndarray | None = None,
    max_error_px: float = MAX_ERROR_PX,
    max_levels: int = MAX_LEVELS,
    screened: np.ndarray | None = None,
) -> tuple[C3RCSet, int]:
    """(the cameras with those over ``max_error_px`` split into four, up to ``max_levels`` times; how many
    of the given cameras were split). ``normals``: (N, 3, 3) from :func:`corner_normals`; ``reach``: (N,)
    world distance to the farthest diffuse object; ``fixed``: (N,) cameras never split (a planar one's
    pinhole projection is exact, core/planar.py); ``screened``: (N,) the cameras whose screening bound
    (below) is over half the threshold, found by the caller (gpu/construct.py), or None to screen here;
    only their rows of ``normals`` and ``reach`` are read then. The cameras that stay keep their order;
    the pieces follow them, each with its camera's ``tri``, in the cameras' dtype."""
    if cams.count == 0 or max_levels <= 0:
        return cams, 0
    eye = np.asarray(eye, np.float64)
    vp = np.asarray(view_proj, np.float64)
    normals = np.asarray(normals, np.float64)
    reach = np.asarray(reach, np.float64)
    if screened is None:
        px, front = _screen(cams.v.astype(np.float64), vp, viewport)
        # Screening: the longest edge's bound, at half the threshold (another edge may be worse).
        screen = _longest_edge_error(cams, normals, eye, px, front, reach) > 0.5 * max_error_px
        screen &= _area_px(px) >= 4.0 * min_footprint_px
    else:
        screen = np.asarray(screened, bool).copy()
    if fixed is not None:
        screen &= ~np.asarray(fixed, bool)
    cand = np.flatnonzero(screen)
    if len(cand) == 0:
        return cams, 0
    v, d = cams.v[cand].astype(np.float64), cams.d[cand].astype(np.float64)
    parent = cand
    w = np.broadcast_to(np.eye(3), (len(cand), 3, 3)).copy()  # corners' barycentrics in their camera
    ng, _ = _normalize(cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]))
    slot = np.full(cams.count, -1, np.int64)
    slot[cand] = np.arange(len(cand))
    budget = max(EXTRA_PER_CAMERA * cams.count, EXTRA_FLOOR)  # new cameras left; a split adds 3
    pieces: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    split = np.zeros(cams.count, bool)
    for level in range(max_levels):  # a level at a time, vectorised over the candidates
        wm = np.stack([0.5 * (w[:, a] + w[:, b]) for a, b in _EDGES], axis=1)
        pm = np.stack([0.5 * (v[:, a] + v[:, b]) for a, b in _EDGES], axis=1)
        nc = normals[parent]  # Cycles interpolates the corners' normals
        nm = wm[..., 0:1] * nc[:, None, 0] + wm[..., 1:2] * nc[:, None, 1] + wm[..., 2:3] * nc[:, None, 2]
        g = np.repeat(ng[slot[parent]], 3, axis=0)
        dm = _directions(eye, pm.reshape(-1, 3), nm.reshape(-1, 3), g).reshape(-1, 3, 3)
        lpx, lfront = _screen(v, vp, viewport)
        err = _error_px(v, d, dm, lpx, lfront, reach[parent])
        err[_area_px(lpx) < 4.0 * min_footprint_px] = 0.0
        worst = np.argsort(-err, kind="stable")[: budget // 3]
        over = np.zeros(len(v), bool)
        over[worst[err[worst] > max_error_px]] = True
        budget -= 3 * int(np.count_nonzero(over))
        if level > 0:
            pieces.append((v[~over], d[~over], parent[~over]))  # a level-0 camera that stays is cams' own
        else:
            split[parent[over]] = True
        if not over.any():
            break
        cv = np.concatenate([v[over], pm[over]], axis=1)
        cd = np.concatenate([d[over], dm[over]], axis=1)
        cw = np.concatenate([w[over], wm[over]], axis=1)
        v, d, w = (x[:, _PIECES].reshape(-1, 3, 3) for x in (cv, cd, cw))
        parent = np.repeat(parent[over], 4)
    else:
        pieces.append((v, d, parent))
    n_split = int(np.count_nonzero(split))
    if n_split == 0:
        return cams, 0
    dt = cams.v.dtype
    pv = np.concatenate([x for x, _, _ in pieces]).astype(dt)
    pd = np.concatenate([x for _, x, _ in pieces]).astype(dt)
    tri = cams.tri[np.concatenate([p for _, _, p in pieces])]
    new = replace(cams, v=pv, d=pd, tri=tri)
    return _concat(cams.subset(~split), new), n_split
