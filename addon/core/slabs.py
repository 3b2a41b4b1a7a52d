"""Slab hulls: a tighter backward-phase test where a camera's sweeping triangle turns over.

The culling (core/culling.py) tests each box against the convex hull of the sweeping triangle at
t = 0 and at t_max. Where the construction rays cross (a concave mirror's focus), the triangle shrinks,
turns over and grows again: the true view volume is an hourglass and its hull holds far more (the
concave dish example: 5 % of the candidate points had a valid projection). Every slab of the volume,
t in [t_k, t_k+1], lies in the hull of the sweeping triangle at its two ends (each of its points is
sum w_i (v_i + t d_i), a convex combination of the same w at t_k and t_k+1), so the union of those
slab hulls holds the volume for any breakpoints: a leaf pair none of them reaches has no valid
projection. Breakpoints where the triangle turns over and where it is narrowest (its normal against
the base's, a quadratic in t) make the hulls close to the volume; a camera whose triangle only grows
is left to the one hull. Measured on the examples' leaf pairs: the concave dish keeps 56 % of its
candidate points, the bowl 64 % (uniform slabs: 63 and 64 % with four, 47 and 64 % with eight).

This filters the leaf pairs culling kept (either culler), in the source's object space; the level of
detail's representative pairs are kept as they are.
"""

from __future__ import annotations

import os
from dataclasses import replace

import numpy as np

from ._vec import cross as _cross
from .cubic import solve_quadratic
from .culling import CHUNK_PAIRS, CullResult, _hull_planes, _inside_hulls, _margin, t_max_for_box

__all__ = ["turn_over_times", "slab_breaks", "filter_leaf_pairs"]

MAX_SLABS = 4  # split at two turn-over times and the waist between them
# Both cullers test the slabs (core/frame.cull_source, gpu/cull.gpu_cull_source); C3RC_SLABS=0 turns
# the test off (the same image, more candidate points: for comparisons).
ENABLED = os.environ.get("C3RC_SLABS", "1") != "0"


def turn_over_times(v: np.ndarray, d: np.ndarray, t_max: np.ndarray) -> np.ndarray:
    """(N, 3) the t in (0, t_max) where each camera's sweeping triangle turns over or is narrowest,
    ascending, NaN where there is none. With n(t) = (e1 + t f1) x (e2 + t f2) the sweeping triangle's
    normal, n(t) . n(0) (its area projected on the base's plane, a quadratic in t) changes sign where
    the triangle turns over, and is smallest at its waist (a focus of the rays)."""
    e1, e2 = v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]
    f1, f2 = d[:, 1] - d[:, 0], d[:, 2] - d[:, 0]
    n0 = _cross(e1, e2)
    a0 = np.einsum("nj,nj->n", n0, n0)
    a1 = np.einsum("nj,nj->n", _cross(e1, f2) + _cross(f1, e2), n0)
    a2 = np.einsum("nj,nj->n", _cross(f1, f2), n0)
    # With a1 and a2 >= 0 as a0 = |n0|^2 is, n(t) . n(0) only grows for t > 0: no turn and no waist
    # there (the solver's roots are <= 0 then too). Most cameras of a convex mirror: solved for the rest.
    some = np.flatnonzero(~((a1 >= 0.0) & (a2 >= 0.0)))
    a0, a1, a2, t_max = a0[some], a1[some], a2[some], np.broadcast_to(t_max, a0.shape)[some]
    roots, real = solve_quadratic(a0, a1, a2)
    with np.errstate(divide="ignore", invalid="ignore"):
        waist = np.where(a2 > 0.0, -a1 / (2.0 * a2), np.nan)
    t = np.concatenate([np.where(real, roots, np.nan), waist[:, None]], axis=1)
    with np.errstate(invalid="ignore"):
        inside = (t > 0.0) & (t < t_max[:, None])
    out = np.full((len(v), 3), np.nan)
    out[some] = np.sort(np.where(inside, t, np.nan), axis=1)  # NaN sorts last
    return out


def slab_breaks(v: np.ndarray, d: np.ndarray, t_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The cameras whose sweeping triangle turns over or narrows within [0, t_max] (indices) and
    their slabs' ends: (K,) and (K, MAX_SLABS + 1) ascending, NaN after the last end (t_max)."""
    turns = turn_over_times(v, d, t_max)
    cams = np.flatnonzero(np.isfinite(turns[:, 0]) & np.isfinite(t_max))
    ends = np.concatenate([np.zeros((len(cams), 1)), turns[cams], t_max[cams, None]], axis=1)
    ends = np.sort(np.where(np.isnan(ends), np.inf, ends), axis=1)  # t_max before the unused ones
    return cams, np.where(np.isfinite(ends), ends, np.nan)


def filter_leaf_pairs(
    res: CullResult,
    root_lo: np.ndarray,
    root_hi: np.ndarray,
    node_lo: np.ndarray,
    node_hi: np.ndarray,
    v: np.ndarray,
    d: np.ndarray,
) -> CullResult:
    """``res`` without the leaf pairs that no slab hull of their camera reaches (cameras (v, d) and
    boxes in the source's object space; root: the source's kd-tree root box, which bounds t as the
    culling does). Counts the pairs dropped in ``stats["slab_dropped"]``."""
    stats = {**res.stats, "slab_dropped": 0}
    if len(res) == 0:
        return replace(res, stats=stats)
    seen = np.unique(res.cam)  # only the cameras with leaf pairs to test
    t_max = np.full(len(v), np.nan)
    t_max[seen] = t_max_for_box(v[seen], d[seen], root_lo, root_hi)
    cams, ends = slab_breaks(v[seen], d[seen], t_max[seen])
    cams = seen[cams]
    where = np.full(len(v), -1, np.int64)
    where[cams] = np.arange(len(cams))
    slot = where[res.cam]
    tested = np.flatnonzero(slot >= 0)
    if len(tested) == 0:
        return replace(res, stats=stats)
    # The slab hulls of the cameras that turn over, each with its camera's whole-hull margin (the
    # projection's tolerances scale with the camera, not with the slab); a slab that misses the
    # tree's root box holds no leaf and needs no planes.
    t0, t1 = ends[:, :-1], ends[:, 1:]
    live = np.isfinite(t0) & np.isfinite(t1) & (t1 > t0)  # (K, MAX_SLABS)
    k_of, s_of = np.nonzero(live)
    vv, dd = v[cams[k_of]], d[cams[k_of]]
    near, far = t0[k_of, s_of, None, None], t1[k_of, s_of, None, None]
    pts6 = np.concatenate([vv + near * dd, vv + far * dd], axis=1)
    whole = np.concatenate([v[cams], v[cams] + t_max[cams, None, None] * d[cams]], axis=1)
    margin = _margin(whole, v[cams], None)[k_of]
    lo = pts6.min(axis=1) - margin[:, None]
    hi = pts6.max(axis=1) + margin[:, None]
    meets = np.all((lo <= root_hi) & (hi >= root_lo), axis=1)
    k_of, pts6, margin, lo, hi = k_of[meets], pts6[meets], margin[meets], lo[meets], hi[meets]
    planes = _hull_planes(pts6, margin)
    aplanes = np.abs(planes[..., :3])
    first = np.searchsorted(k_of, np.arange(len(cams)))  # each camera's slabs are contiguous
    n_slabs = np.bincount(k_of, minlength=len(cams))
    keep = np.ones(len(res), bool)
    step = CHUNK_PAIRS // MAX_SLABS  # (pair, slab) rows a chunk, as the culling's (camera, node) pairs
    for part in range(0, len(tested), step):  # memory chunks, not a loop over pairs
        pair = tested[part : part + step]
        k = slot[pair]
        reps = n_slabs[k]
        owner = np.repeat(np.arange(len(pair)), reps)
        slab = np.repeat(first[k], reps) + (np.arange(reps.sum()) - np.repeat(np.cumsum(reps) - reps, reps))
        leaf = res.leaf[pair][owner]
        inside = _inside_hulls(slab, node_lo[leaf], node_hi[leaf], lo, hi, planes, aplanes)
        keep[pair] = np.bincount(owner, weights=inside, minlength=len(pair)) > 0
    stats["slab_dropped"] = int(len(res) - np.count_nonzero(keep))
    return replace(
        res,
        cam=res.cam[keep],
        leaf=res.leaf[keep],
        leaf_mag=None if res.leaf_mag is None else res.leaf_mag[keep],
        stats=stats,
    )
