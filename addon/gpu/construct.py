"""The frame's C3RC construction on the GPU: ``core.construction.construct_cameras`` in one compute
dispatch a reflector mesh (c3rc_construct.comp.glsl), one invocation a triangle.

Each mesh goes to the GPU once (its corners relative to its centre, so float32 keeps its accuracy far
from the origin; the degenerate test, which does not depend on the eye, decided in float64); a frame
uploads the eye and the view. A mesh with a shape key stays there through its rigid moves: the frame
maps the eye and the view into the coordinates it was uploaded in, and its rays back. The construction
rays come back per triangle with each triangle's verdict, and the CPU gathers the kept ones into a
``C3RCSet``: the base vertices from the float64 mesh, the rays renormalised in float64. A triangle whose
eye side float32 cannot tell (the eye within rounding of its plane) is decided by the float64
reference, so every verdict but the screen tests' (whose thresholds are heuristics) is the reference's.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import gpu
import numpy as np
from mathutils import Matrix

from ... import gpu_shaders
from ..core.c3rc import C3RCSet, degenerate_triangles
from ..core.construction import (
    NORMAL_FIXES,
    SKIP_KEYS,
    CameraMesh,
    Construction,
    build_screened,
    concatenated,
)
from ..core.lod import pixels_per_bary
from ..core.orient import face_eye
from ..core.planar import planar_cameras
from ..core.sweeping import first_fold
from .targets import GPU_CLOCK, bind, read_texture_data, texture_rgba32f, work_groups

CODES = gpu_shaders.CONSTRUCT_CODES
SHIFT = gpu_shaders.CONSTRUCT_TRI_SHIFT
ROW = 1 << SHIFT
SHARE_CHUNK = 64  # c3rc_screen_share's triangles an invocation (its CHUNK)
CACHE_ENTRIES = 16  # meshes kept on the GPU (a scene's reflectors and their coarse copies)
# Each code's count in skipped (KEEP and UNSURE have none: UNSURE is recounted by the reference).
_SKIP_OF = {
    CODES[c]: k
    for c, k in zip(
        ("DEGENERATE", "EYE_ON_PLANE", "BACKFACING", "OFF_SCREEN", "SMALL"), SKIP_KEYS, strict=True
    )
}


@dataclass
class _GPUMesh:
    """One mesh on the GPU and what the CPU keeps of it."""

    vertices: np.ndarray  # the caller's array (identity: the cache's check when there is no key)
    centre: np.ndarray  # (3,) float64
    pose: np.ndarray  # (4, 4) the mesh's pose when uploaded (the identity without a shape key)
    tris: object  # GPUTexture, 6 texels a triangle
    rays: object  # GPUTexture, 4 texels a triangle
    n_tris: int
    planar: np.ndarray  # (F, 2) bool: core/planar.py's verdict, as wound and turned (float64, once)


def _matrix(m: np.ndarray) -> Matrix:
    return Matrix(np.asarray(m, np.float64).tolist())


def _model(entry: _GPUMesh, moved: np.ndarray) -> np.ndarray:
    """Upload coordinates relative to the mesh's centre -> the mesh's coordinates now."""
    shift = np.eye(4)
    shift[:3, 3] = entry.centre
    return moved @ shift


def _tri_rows(mesh: CameraMesh, centre: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """(rows, 6 ROW, 4) float32: each triangle's relative corners (w: degenerate) and normals."""
    f = np.asarray(mesh.faces, np.int64)
    n = len(f)
    rows = np.zeros((max(1, -(-n // ROW)) * ROW, 6, 4), np.float32)
    rows[:n, 0:3, :3] = corners - centre
    rows[:n, 0, 3] = degenerate_triangles(corners, np.float64)
    rows[:n, 3:6, :3] = np.asarray(mesh.normals, np.float64)[f]
    return rows.reshape(-1, 6 * ROW, 4)


class GPUConstructor:
    """``construct_cameras`` on the GPU; keeps the last CACHE_ENTRIES meshes there."""

    def __init__(self) -> None:
        self._meshes: OrderedDict[object, _GPUMesh] = OrderedDict()
        self._joined: tuple[tuple[_GPUMesh, ...], tuple] | None = None  # the last frame's concatenation
        self.uploads = 0  # meshes sent to the GPU (a test's count)
        self.unsure = 0  # the last frame's triangles float32 could not decide (the reference did)

    def free(self) -> None:
        self._meshes.clear()
        self._joined = None

    def _mesh(self, mesh: CameraMesh) -> tuple[_GPUMesh, np.ndarray]:
        """The mesh's GPU copy and the rigid map from the coordinates it was uploaded in to the
        mesh's now (the identity unless it moved since)."""
        shaped = mesh.shape_key is not None and mesh.pose is not None
        if shaped:
            key = ("shape", mesh.shape_key, mesh.two_sided)
        else:
            key = ("key", mesh.key) if mesh.key is not None else ("id", id(mesh.vertices))
        hit = self._meshes.get(key)
        same = hit is not None and hit.n_tris == len(mesh.faces)
        if same and (key[0] != "id" or hit.vertices is mesh.vertices):
            self._meshes.move_to_end(key)
            return hit, (np.asarray(mesh.pose, np.float64) @ np.linalg.inv(hit.pose) if shaped else np.eye(4))
        vertices = np.asarray(mesh.vertices, np.float64)
        corners = vertices[np.asarray(mesh.faces, np.int64)]
        lo, hi = (vertices.min(0), vertices.max(0)) if len(vertices) else (np.zeros(3), np.zeros(3))
        centre = 0.5 * (lo + hi)
        rows = _tri_rows(mesh, centre, corners)
        tris = texture_rgba32f(rows.reshape(-1, 4), 6 * ROW)[0]
        rays = gpu.types.GPUTexture((4 * ROW, rows.shape[0]), format="RGBA32F")
        fn = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        corner_n = np.asarray(mesh.normals, np.float64)[np.asarray(mesh.faces, np.int64)]
        planar = np.stack([planar_cameras(corner_n, fn), planar_cameras(corner_n, -fn)], axis=1)
        pose = np.asarray(mesh.pose, np.float64) if shaped else np.eye(4)
        entry = _GPUMesh(mesh.vertices, centre, pose, tris, rays, len(corners), planar)
        self._meshes[key] = entry
        self.uploads += 1
        while len(self._meshes) > CACHE_ENTRIES:
            self._meshes.popitem(last=False)
        return entry, np.eye(4)

    def screen_share(
        self, mesh: CameraMesh, view_proj: np.ndarray, viewport: tuple[int, int], min_px: float
    ) -> tuple[float, float]:
        """(screen area, of it in triangles under ``min_px``) of ``mesh``, px^2, as
        core/reflector_lod.py's screen_areas sums them (its coarsening test)."""
        entry, moved = self._mesh(mesh)
        chunks = -(-entry.n_tris // SHARE_CHUNK)
        out = gpu.types.GPUTexture((ROW, max(1, -(-chunks // ROW))), format="RGBA32F")
        shader = gpu_shaders.get("c3rc_screen_share")
        bind(
            shader,
            ints={"n_tris": entry.n_tris},
            floats={
                "view_proj": _matrix(np.asarray(view_proj, np.float64) @ _model(entry, moved)),
                "screen": (float(viewport[0]), float(viewport[1]), float(min_px), 0.0),
            },
            samplers={"tris_tex": entry.tris},
            images={"share_img": out},
        )
        with GPU_CLOCK:
            gpu.compute.dispatch(shader, *work_groups(chunks, "c3rc_screen_share"), 1)
        sums = np.asarray(read_texture_data(out), np.float32).reshape(-1, 4)[:chunks, :2].astype(np.float64)
        total, small = sums.sum(axis=0)
        return float(total), float(small)

    def camera_bounds(
        self, cams: C3RCSet, view_proj: np.ndarray, viewport: tuple[int, int]
    ) -> tuple[np.ndarray, np.ndarray]:
        """(first fold, pixels per barycentric unit) of cameras the construction did not make (the
        refined pieces), (N,) each: as it bounds its own (c3rc_fold.glsl), the fold never after
        core/sweeping.py's first_fold (inf for none) and the pixels never below core/lod.py's."""
        n = cams.count
        if n == 0:
            return np.zeros(0), np.zeros(0)
        origin = cams.v.reshape(-1, 3).mean(axis=0)  # relative coordinates keep float32's accuracy
        rows = np.zeros((n, 6, 4), np.float32)
        rows[:, :3, :3] = cams.v - origin
        rows[:, 3:, :3] = cams.d
        cams_tex = texture_rgba32f(rows.reshape(-1, 4), 6 * ROW)[0]
        out = gpu.types.GPUTexture((ROW, -(-n // ROW)), format="RGBA32F")
        shift = np.eye(4)
        shift[:3, 3] = origin
        shader = gpu_shaders.get("c3rc_camera_bounds")
        bind(
            shader,
            floats={
                "view_proj": _matrix(np.asarray(view_proj, np.float64) @ shift),
                "screen": (float(viewport[0]), float(viewport[1]), 0.0, 0.0),
            },
            samplers={"cams_tex": cams_tex},
            images={"bounds_img": out},
        )
        shader.uniform_int("n_cams", n)  # an INT after the images (a lone one before read a unit)
        with GPU_CLOCK:
            gpu.compute.dispatch(shader, *work_groups(n, "c3rc_camera_bounds"), 1)
        got = np.asarray(read_texture_data(out), np.float32).reshape(-1, 4)[:n].astype(np.float64)
        return np.where(got[:, 0] >= 0, got[:, 0], np.inf), got[:, 1]

    def _rays(
        self,
        entry: _GPUMesh,
        moved: np.ndarray,
        two_sided: bool,
        eye: np.ndarray,
        vp: np.ndarray,
        screen: tuple,
        reach: np.ndarray,
    ) -> np.ndarray:
        """(F, 4, 4) the shader's output for one mesh: rays (xyz, in the mesh's coordinates now), the
        verdicts (w), the screening."""
        model = _model(entry, moved)
        local = np.linalg.inv(model)  # the mesh's coordinates now -> its upload's, relative to its centre
        shader = gpu_shaders.get("c3rc_construct")
        rows = np.zeros((max(len(reach), 1), 4), np.float32)
        rows[: len(reach), :3] = reach @ local[:3, :3].T + local[:3, 3]
        reach_tex = texture_rgba32f(rows, len(rows))[0]
        bind(
            shader,
            ints={"n_tris": entry.n_tris, "two_sided": int(two_sided), "n_reach": len(reach)},
            floats={
                "view_proj": _matrix(vp @ model),
                "eye": (*(local[:3, :3] @ eye + local[:3, 3]), 1.0),
                "screen": screen,
            },
            samplers={"tris_tex": entry.tris, "reach_tex": reach_tex},
            images={"rays_img": entry.rays},
        )
        with GPU_CLOCK:
            gpu.compute.dispatch(shader, *work_groups(entry.n_tris, "c3rc_construct"), 1)
        out = np.asarray(read_texture_data(entry.rays), np.float32).reshape(-1, 4, 4)[: entry.n_tris]
        if not np.array_equal(moved, np.eye(4)):  # the rays turned with the mesh (distances stay)
            out = out.copy()
            rays = out[:, :3, :3].reshape(-1, 3) @ moved[:3, :3].T.astype(np.float32)  # one product
            out[:, :3, :3] = rays.reshape(-1, 3, 3)
        return out

    def __call__(
        self,
        meshes: list[CameraMesh],
        eye: np.ndarray,
        view_proj: np.ndarray,
        viewport: tuple[int, int],
        min_px: float,
        reach_points: np.ndarray | None = None,
    ) -> Construction:
        """``construct_cameras``; with ``reach_points`` (world points whose farthest from a camera
        bounds how far its reflected points lie), each camera's refinement screening too."""
        eye = np.asarray(eye, np.float64)
        reach = (
            np.zeros((0, 3)) if reach_points is None else np.asarray(reach_points, np.float64).reshape(-1, 3)
        )
        vp = np.asarray(view_proj, np.float64)
        placed = [self._mesh(m) for m in meshes]
        entries = [e for e, _ in placed]
        # The same entries and vertex arrays, by identity (the tuple keeps them alive, so no new one
        # takes an old id): a moved mesh's arrays are new ones.
        ids = tuple((e, m.vertices) for e, m in zip(entries, meshes, strict=True))
        joined = self._joined
        if (
            joined is None
            or len(joined[0]) != len(ids)
            or any(a[0] is not b[0] or a[1] is not b[1] for a, b in zip(joined[0], ids, strict=True))
        ):
            vertices, normals, faces, owner = concatenated(meshes)
            self._joined = (ids, (vertices, normals, faces, owner, vertices[faces]))
        vertices, normals, faces, owner, corners = self._joined[1]
        screen = (float(viewport[0]), float(viewport[1]), float(min_px), 0.0)
        out = np.concatenate(
            [
                self._rays(e, moved, m.two_sided, eye, vp, screen, reach)
                for (e, moved), m in zip(placed, meshes, strict=True)
            ]
        )
        code = np.rint(out[:, 0, 3]).astype(np.int64)
        turned = out[:, 2, 3] > 0.5
        if turned.any():  # two-sided triangles wound to the eye, as the cameras are
            faces = np.where(turned[:, None], faces[:, [0, 2, 1]], faces)
        counts = np.bincount(code, minlength=len(CODES))
        skipped = {k: int(counts[c]) for c, k in _SKIP_OF.items()}
        made = (code == CODES["KEEP"]) | (code == CODES["OFF_SCREEN"]) | (code == CODES["SMALL"])
        fixes = np.rint(out[made, 1, 3]).astype(np.int64)
        for k, name in enumerate(NORMAL_FIXES):  # zero + 4 flipped + 16 tilted corners
            skipped[name] = int(((fixes >> (2 * k)) & 3).sum())

        tri = np.flatnonzero(code == CODES["KEEP"])
        v = corners[tri]
        v = np.where(turned[tri, None, None], v[:, [0, 2, 1]], v)
        d = out[tri, :3, :3].astype(np.float64)
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        screening = out[tri, 3, 0].astype(np.float64)
        fold = np.where(out[tri, 3, 1] >= 0, out[tri, 3, 1].astype(np.float64), np.inf)
        ppb = out[tri, 3, 2].astype(np.float64)
        unsure = np.flatnonzero(code == CODES["UNSURE"])
        self.unsure = len(unsure)
        if len(unsure):
            # The float64 reference decides these (their faces wound as face_eye winds them).
            sub = faces[unsure]
            two = np.repeat([m.two_sided for m in meshes], [len(m.faces) for m in meshes])[unsure]
            if two.any():
                sub = np.where(two[:, None], face_eye(vertices, sub, eye), sub)
                turned = turned.copy()
                turned[unsure] = np.any(sub != faces[unsure], axis=1)
                faces = faces.copy()
                faces[unsure] = sub
            ref = build_screened(vertices, sub, normals, eye, vp, viewport, min_px)
            for k in (*SKIP_KEYS, *NORMAL_FIXES):
                skipped[k] += int(ref.skipped.get(k, 0))
            if ref.count:  # often none: an edge-on triangle's footprint is under the threshold
                order = np.argsort(np.concatenate([tri, unsure[ref.tri]]), kind="stable")
                tri = np.concatenate([tri, unsure[ref.tri]])[order]
                v = np.concatenate([v, ref.v])[order]
                d = np.concatenate([d, ref.d])[order]
                screening = np.concatenate([screening, np.full(ref.count, np.inf)])[order]  # not screened
                fold = np.concatenate([fold, first_fold(ref)])[order]
                ppb = np.concatenate([ppb, pixels_per_bary(ref.v, vp, viewport)])[order]
        cams = C3RCSet(v, d, tri.astype(np.int64), skipped)
        planar = np.concatenate([e.planar for e in entries])
        planar = np.where(turned, planar[:, 1], planar[:, 0])
        return Construction(
            cams,
            vertices,
            normals,
            faces,
            owner,
            screening=screening if reach_points is not None else None,
            planar=planar,
            fold=fold,
            ppb=ppb,
        )
