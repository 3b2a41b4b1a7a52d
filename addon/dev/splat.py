"""Numpy reference of the forward phase: project the candidate points and splat them with push-back.

The GPU does this in gpu_shaders/reflect_points.vert.glsl; this version exists to check it, and to
render where no GPU is available. It uses the same float32 projection and the same rules: every valid
projection lands at its position B on the reflector base, and of the points reaching one pixel the one
nearest the reflector (smallest |P - B|) wins.
"""

from __future__ import annotations

import numpy as np

from ..core.frame import FramePlan
from ..core.kdtree import KDTree
from ..core.planar import project_planar
from ..core.projection import project
from ..core.views import to_pixels

__all__ = ["reference_projections", "splat"]


def reference_projections(
    plan: FramePlan,
    trees_points: list[tuple[KDTree, np.ndarray, np.ndarray]],
    eye: np.ndarray,
    dtype: type = np.float32,
) -> dict:
    """All valid projections of a plan: world points P, reflector points B and source index, (Q, 3) each.

    trees_points: per source (tree, positions in tree order (N, 3) object space, matrix_world (4, 4)).
    Only as many root slots as the GPU draws are kept (three for multi cameras, one otherwise).
    """
    cams = plan.cams
    c32 = cams.subset(np.arange(cams.count))
    if np.dtype(dtype) == np.float32:
        from ..core.c3rc import make_c3rcs

        c32 = make_c3rcs(cams.v.astype(np.float32), cams.d.astype(np.float32), cams.tri)
    out_p, out_b, out_s = [], [], []
    for si, ((_tree, pos, matrix), pairs) in enumerate(zip(trees_points, plan.sources, strict=True)):
        if pairs.n_pairs == 0:
            continue
        cnt = pairs.count
        cam = np.repeat(pairs.cam, cnt)
        idx = np.repeat(pairs.start - (np.cumsum(cnt) - cnt), cnt) + np.arange(int(cnt.sum()))
        world = (pos[idx] @ matrix[:3, :3].T + matrix[:3, 3]).astype(dtype)
        planar = plan.planar[cam]
        res = project(c32, cam, world)
        valid = res.valid.copy()
        # The GPU draws the first valid root for single-root cameras: keep the same one.
        first_only = ~plan.multi[cam]
        rank = np.cumsum(valid, axis=1)
        valid &= ~first_only[:, None] | (rank == 1)
        valid[planar] = False
        b_pos = res.position
        kk, rr = np.nonzero(valid)
        out_p.append(world[kk])
        out_b.append(b_pos[kk, rr])
        out_s.append(np.full(len(kk), si))
        if np.any(planar):
            _, pv, ppos = project_planar(c32, cam[planar], world[planar], np.asarray(eye, dtype))
            out_p.append(world[planar][pv])
            out_b.append(ppos[pv])
            out_s.append(np.full(int(pv.sum()), si))
    if not out_p:
        z = np.zeros((0, 3), dtype)
        return {"P": z, "B": z, "source": np.zeros(0, np.int64)}
    return {"P": np.concatenate(out_p), "B": np.concatenate(out_b), "source": np.concatenate(out_s)}


def splat(P: np.ndarray, B: np.ndarray, view_proj: np.ndarray, viewport: tuple[int, int]) -> np.ndarray:
    """(H, W, 3) position image (row 0 at the top, NaN where empty) of 1-pixel splats with push-back."""
    w, h = viewport
    out = np.full((h, w, 3), np.nan, np.float32)
    if len(P) == 0:
        return out
    px = np.floor(to_pixels(B, view_proj, viewport)).astype(np.int64)
    inside = (px[:, 0] >= 0) & (px[:, 0] < w) & (px[:, 1] >= 0) & (px[:, 1] < h)
    px, P, B = px[inside], P[inside], B[inside]
    depth = np.linalg.norm(P.astype(np.float64) - B, axis=1)
    flat = px[:, 1] * w + px[:, 0]
    order = np.lexsort((depth, flat))  # per pixel, nearest to the reflector first
    flat, P = flat[order], P[order]
    first = np.r_[True, flat[1:] != flat[:-1]]
    out.reshape(-1, 3)[flat[first]] = P[first]
    return out
