"""Backward phase (paper section 5.2): the kd-tree leaves each reflector camera can see, all cameras at once.

A camera (C3RC) has base vertices ``v_i`` and construction-ray directions ``d_i``; truncated at ``t_max``
its view volume is ``{sum_i w_i (v_i + t d_i) : w in the simplex, 0 <= t <= t_max}``. Every such point
is the convex combination ``(1 - t/T) sum w_i v_i + (t/T) sum w_i (v_i + T d_i)``, so the volume lies
inside the convex hull of the six points ``{v_i, v_i + T d_i}``. The culling test is conservative in
the only direction that matters: a box is dropped only when it misses the camera's axis-aligned bounds
or lies entirely outside one supporting plane of that hull, so no valid projection is ever culled. The
paper's exact box / side-wall test (a quadratic per box edge) can be applied afterwards to the
surviving leaves through ``exact_test``.

All arrays are in the kd-tree's object space: for a moving diffuse object, pass the cameras through
:func:`to_object_space` with the object's matrix (positions by the inverse matrix, directions by the
inverse linear part, not renormalised, so the ray parameter ``t`` and ``t_max`` keep their meaning).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ._arrays import as_float_array
from ._vec import cross as _cross
from ._vec import norm as _norm
from .kdtree import KDTree

__all__ = [
    "CullResult",
    "box_corners",
    "hull_planes",
    "t_max_for_box",
    "box_within_reach",
    "cull",
    "expand_pairs",
    "to_object_space",
]

ExactTest = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
# f(cam (K,), node (K,)) -> (K,) bool: True where the node's representative splat may stand for its points
# through that camera (level of detail, ``core/lod.py``).
Representable = Callable[[np.ndarray, np.ndarray], np.ndarray]

# The 20 triples of the hull's 6 points (0..2 base vertices, 3..5 far vertices).
_TRIPLES = np.array(
    [(i, j, k) for i in range(6) for j in range(i + 1, 6) for k in range(j + 1, 6)], dtype=np.int64
)
#: Pairs tested per vectorised chunk; bounds the (pairs, planes, 4) temporaries to tens of MB.
CHUNK_PAIRS = 1 << 16
#: Hull planes tested on every pair before the rest (``_inside_hulls``).
FIRST_PLANES = 8
#: Default plane / box margin: this fraction of the camera's longest base edge, plus REL_EXTENT of the
#: hull's diagonal. It covers the projection's tolerances (t >= -1e-4 L; float32 barycentric slack ~8e-6).
REL_EDGE = 1e-3
REL_EXTENT = 1e-5


@dataclass(frozen=True)
class CullResult:
    """Surviving (camera, leaf) pairs, sorted by camera then leaf, and (camera, node) representative pairs.

    Attributes:
        cam: (K,) int64 camera indices.
        leaf: (K,) int64 kd-tree node ids (leaves).
        rep_cam, rep_node: (R,) int64 pairs whose node's representative stands for all its points (level
            of detail; empty without a ``representable`` test), sorted likewise.
        stats: counts: ``levels`` (list of ``{"depth", "tested", "passed"}``; depth -1 is the cheap
            camera-bounds-vs-root-box test that spares hull planes for cameras that see nothing),
            ``prefilter_pairs`` (leaf pairs after the box and plane tests), ``exact_pairs`` (after
            ``exact_test``; equal to prefilter_pairs without one), ``candidate_points`` (sum of the
            leaves' point counts) and ``unbounded_cameras`` (see :func:`cull`).
    """

    cam: np.ndarray
    leaf: np.ndarray
    stats: dict = field(default_factory=dict)
    rep_cam: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    rep_node: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    # (K,) float64 upper bound of pixels per object unit over each leaf seen by its camera
    # (``lod.node_magnification``), where the level of detail's bounds were built; inf: unbounded.
    leaf_mag: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.cam.shape[0])


def _cameras(v: ArrayLike, d: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    va = as_float_array(v, "v", (None, 3, 3), dtype=np.float64)
    da = as_float_array(d, "d", (len(va), 3, 3), dtype=np.float64)
    return va, da


def _t_array(t_max: ArrayLike, n: int) -> np.ndarray:
    t = np.asarray(t_max, dtype=np.float64)
    if t.ndim == 0:
        t = np.full(n, float(t))
    if t.shape != (n,):
        raise ValueError(f"t_max must be a number or have shape ({n},), got {t.shape}")
    if np.any(~np.isfinite(t)) or np.any(t < 0):
        raise ValueError("t_max must be finite and >= 0")
    return t


def box_corners(lo: ArrayLike, hi: ArrayLike) -> np.ndarray:
    """(8, 3) the corners of the axis-aligned box [lo, hi]."""
    lo_a, hi_a = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    return np.array([np.where(np.array(c) == 1, hi_a, lo_a) for c in np.ndindex(2, 2, 2)])


def t_max_for_box(v: ArrayLike, d: ArrayLike, lo: ArrayLike, hi: ArrayLike) -> np.ndarray:
    """Per camera, a ray length past which no point of the box ``[lo, hi]`` can lie in the view volume.

    A view-volume point is ``P = B + t D`` with ``B`` on the base and ``D = sum w_i d_i``. Two bounds,
    the smaller is returned:

    * with ``u`` the unit mean of the ``d_i`` and ``delta = min_i u . d_i > 0``: ``u . D >= delta``, so
      ``t <= (max_box u . x - min_i u . v_i) / delta`` (tight for narrow cameras);
    * with ``m = min |D|`` over the simplex (the distance from the origin to the triangle of the
      ``d_i``): ``t <= max |x - v_i| / m`` over box corners ``x`` and base vertices (``|P - B|`` is convex,
      so its maximum is at those extreme points).

    Only cameras whose direction triangle contains the origin (``m = 0``) get ``inf``.

    Args:
        v, d: (N, 3, 3) base vertices and directions (object units).
        lo, hi: (3,) box corners.

    Returns:
        (N,) float64, >= 0 or inf.
    """
    va, da = _cameras(v, d)
    lo_a = as_float_array(lo, "lo", (3,), dtype=np.float64)
    hi_a = as_float_array(hi, "hi", (3,), dtype=np.float64)
    return np.minimum(_t_dir(va, da, lo_a, hi_a), _t_len(va, da, lo_a, hi_a))


def box_within_reach(v: ArrayLike, d: ArrayLike, lo: ArrayLike, hi: ArrayLike, t: ArrayLike) -> np.ndarray:
    """Per camera, ``t <= t_max_for_box(v, d, lo, hi)``, the same comparison of the same numbers, with
    the second bound computed only where the first does not already decide it: (N,) bool."""
    va, da = _cameras(v, d)
    lo_a = as_float_array(lo, "lo", (3,), dtype=np.float64)
    hi_a = as_float_array(hi, "hi", (3,), dtype=np.float64)
    t_a = np.broadcast_to(np.asarray(t, np.float64), (len(va),))
    t_dir = _t_dir(va, da, lo_a, hi_a)
    # t <= min(t_dir, t_len) exactly when both hold (NaN fails either way, as in np.minimum).
    out = t_a <= t_dir
    some = np.flatnonzero(out)
    # t_len = reach / m, and m (the shortest direction over the simplex) is at most the longest d_i:
    # t well under reach / max |d_i| is under t_len, without the simplex's minimum.
    reach = _box_reach(va[some], lo_a, hi_a)
    longest = _norm(da[some]).max(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        sure = t_a[some] <= (1.0 - 1e-12) * (reach / longest)
    rest = some[~sure]
    out[rest] = t_a[rest] <= _t_len(va[rest], da[rest], lo_a, hi_a)
    return out


def _t_dir(va: np.ndarray, da: np.ndarray, lo_a: np.ndarray, hi_a: np.ndarray) -> np.ndarray:
    """t_max_for_box's first bound, along the cameras' mean direction."""
    s = da.sum(axis=1)
    norm = np.linalg.norm(s, axis=1, keepdims=True)
    u = s / np.where(norm > 0, norm, 1.0)
    delta = np.einsum("nj,nij->ni", u, da).min(axis=1)
    reach = np.where(u > 0, hi_a, lo_a)  # the box corner farthest along u
    top = np.einsum("nj,nj->n", u, reach) - np.einsum("nj,nij->ni", u, va).min(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where((delta > 0) & (norm[:, 0] > 0), np.maximum(top, 0.0) / delta, np.inf)


def _t_len(va: np.ndarray, da: np.ndarray, lo_a: np.ndarray, hi_a: np.ndarray) -> np.ndarray:
    """t_max_for_box's second bound, from the shortest ray direction over the simplex."""
    with np.errstate(divide="ignore", invalid="ignore"):
        m = _min_norm_in_triangle(da)
        return np.where(m > 0, _box_reach(va, lo_a, hi_a) / m, np.inf)


def _box_reach(va: np.ndarray, lo_a: np.ndarray, hi_a: np.ndarray) -> np.ndarray:
    """Per camera, the largest distance from a base vertex to a corner of the box."""
    corners = box_corners(lo_a, hi_a)
    return _norm(corners[None, :, None, :] - va[:, None, :, :]).max(axis=(1, 2))


def _min_norm_in_triangle(tri: np.ndarray) -> np.ndarray:
    """(N,) distance from the origin to each triangle ``tri`` (N, 3, 3): min over interior and edges."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    best = np.full(len(tri), np.inf)
    for p, q in ((a, b), (b, c), (c, a)):  # the three edges, clamped projections of the origin
        e = q - p
        ee = np.einsum("nj,nj->n", e, e)
        s = np.clip(-np.einsum("nj,nj->n", p, e) / np.where(ee > 0, ee, 1.0), 0.0, 1.0)
        best = np.minimum(best, _norm(p + s[:, None] * e))
    nrm = _cross(b - a, c - a)
    nn = np.einsum("nj,nj->n", nrm, nrm)
    ok = nn > 0
    x = nrm * (np.einsum("nj,nj->n", nrm, a) / np.where(ok, nn, 1.0))[:, None]  # origin's foot on the plane
    # Inside when the three sub-triangle normals point along the face normal.
    inside = ok.copy()
    for p, q in ((a, b), (b, c), (c, a)):
        inside &= np.einsum("nj,nj->n", _cross(q - p, x - p), nrm) >= 0
    return np.where(inside, np.minimum(best, _norm(x)), best)


def _margin(pts6: np.ndarray, v: np.ndarray, margin: ArrayLike | None) -> np.ndarray:
    if margin is not None:
        m = np.broadcast_to(np.asarray(margin, dtype=np.float64), (len(v),)).copy()
        if np.any(~np.isfinite(m)) or np.any(m < 0):
            raise ValueError("margin must be finite and >= 0")
        return m
    edge = np.linalg.norm(v - np.roll(v, 1, axis=1), axis=2).max(axis=1)
    diag = np.linalg.norm(pts6.max(axis=1) - pts6.min(axis=1), axis=1)
    return REL_EDGE * edge + REL_EXTENT * diag + 1e-300


def hull_planes(
    v: ArrayLike, d: ArrayLike, t_max: ArrayLike, *, margin: ArrayLike | None = None
) -> np.ndarray:
    """Supporting planes of the convex hull of ``{v_i, v_i + t_max d_i}`` per camera.

    Each of the 20 triples of the six points spans a candidate plane; a candidate (with either normal
    orientation) is kept when all six points lie on its inner side, i.e. when it is a hull face. The
    offset is then recomputed from all six points and pushed out by ``margin``, so every returned plane
    bounds the whole hull whatever the rounding in the face test. Cameras with fewer faces (coplanar
    points give duplicates, flat hulls both orientations) are padded with the always-true plane
    ``(0, 0, 0, -1)``.

    Args:
        v, d: (N, 3, 3) base vertices and directions (camera, vertex, xyz), object units.
        t_max: number or (N,) ray truncation length (units of ``t``).
        margin: number or (N,) outward offset, object units; default ``REL_EDGE * longest base edge +
            REL_EXTENT * hull diagonal``.

    Returns:
        (N, P, 4) float64 planes ``(n, w)`` with unit outward ``n``: every view-volume point ``x`` has
        ``n . x + w <= 0``.
    """
    va, da = _cameras(v, d)
    t = _t_array(t_max, len(va))
    pts6 = np.concatenate([va, va + t[:, None, None] * da], axis=1)  # (N, 6, 3)
    return _hull_planes(pts6, _margin(pts6, va, margin))


def _hull_planes(pts6: np.ndarray, margin: np.ndarray) -> np.ndarray:
    # Components as separate (N, 6) arrays: explicit products beat einsum / short-axis reductions here.
    x, y, z = pts6[..., 0], pts6[..., 1], pts6[..., 2]
    i0, i1, i2 = _TRIPLES[:, 0], _TRIPLES[:, 1], _TRIPLES[:, 2]
    ax, ay, az = x[:, i0], y[:, i0], z[:, i0]  # (N, 20)
    ux, uy, uz = x[:, i1] - ax, y[:, i1] - ay, z[:, i1] - az
    vx, vy, vz = x[:, i2] - ax, y[:, i2] - ay, z[:, i2] - az
    nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    length = np.sqrt(nx * nx + ny * ny + nz * nz)
    scale = np.sqrt(sum((c.max(axis=1) - c.min(axis=1)) ** 2 for c in (x, y, z)))  # hull diagonal
    ok = length > 1e-12 * scale[:, None] ** 2
    inv = 1.0 / np.where(ok, length, 1.0)
    nx, ny, nz = nx * inv, ny * inv, nz * inv
    proj = nx[..., None] * x[:, None, :] + ny[..., None] * y[:, None, :] + nz[..., None] * z[:, None, :]
    pmax = proj[..., 0].copy()
    pmin = proj[..., 0].copy()
    for k in range(1, 6):  # the six hull points
        np.maximum(pmax, proj[..., k], out=pmax)
        np.minimum(pmin, proj[..., k], out=pmin)
    pa = nx * ax + ny * ay + nz * az
    tol = 1e-9 * scale[:, None]
    keep = np.concatenate([ok & (pmax - pa <= tol), ok & (pmin - pa >= -tol)], axis=1)  # (N, 40)
    # Offsets from all six points, so each plane bounds the hull exactly, then widened by the margin.
    m = margin[:, None]
    planes = np.stack(
        [
            np.concatenate([nx, -nx], axis=1),
            np.concatenate([ny, -ny], axis=1),
            np.concatenate([nz, -nz], axis=1),
            np.concatenate([-pmax - m, pmin - m], axis=1),
        ],
        axis=2,
    )
    planes[~keep] = (0.0, 0.0, 0.0, -1.0)
    width = max(int(keep.sum(axis=1).max()) if len(pts6) else 0, 1)
    first = np.argsort(~keep, axis=1, kind="stable")[:, :width]  # kept planes first
    return np.take_along_axis(planes, first[..., None], axis=1)


def _inside_hulls(
    cam: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    cam_lo: np.ndarray,
    cam_hi: np.ndarray,
    planes: np.ndarray,
    aplanes: np.ndarray,
) -> np.ndarray:
    """(K,) whether each (camera, node box) pair overlaps the camera's bounds and is outside none of
    its hull planes. The planes are tested in two stages, the first FIRST_PLANES on every pair that
    overlaps and the rest on those still in: most culled pairs fail early, at a fraction of the work."""
    # Reductions run over the long axis (an (P, K) layout): numpy's short-axis reductions are slow.
    clo, chi = cam_lo[cam], cam_hi[cam]
    keep = np.logical_and.reduce([(lo[:, j] <= chi[:, j]) & (hi[:, j] >= clo[:, j]) for j in range(3)])
    centre = np.concatenate([0.5 * (lo + hi), np.ones((len(lo), 1))], axis=1)  # (K, 4)
    half = 0.5 * (hi - lo)
    stages = (slice(0, FIRST_PLANES), slice(FIRST_PLANES, None))
    for st in stages if planes.shape[1] > FIRST_PLANES else stages[:1]:
        some = np.flatnonzero(keep)
        c = cam[some]
        # Smallest n . x + w over the box, reached at the corner farthest along -n.
        low = np.einsum("kpj,kj->pk", planes[c, st], centre[some]) - np.einsum(
            "kpj,kj->pk", aplanes[c, st], half[some]
        )
        keep[some] = ~np.any(low > 0.0, axis=0)
    return keep


@dataclass(frozen=True)
class CullSetup:
    """What every level of culling tests a (camera, node) pair against, per camera: its bounds
    (cam_lo, cam_hi (N, 3); infinite for an unbounded camera), its hull planes (N, P, 4) padded with
    (0, 0, 0, -1), which cull nothing, and the cameras whose bounds reach the root box (``live``)."""

    cam_lo: np.ndarray
    cam_hi: np.ndarray
    planes: np.ndarray
    live: np.ndarray
    unbounded: np.ndarray


def cull_setup(
    tree: KDTree,
    v: ArrayLike,
    d: ArrayLike,
    t_max: ArrayLike | None = None,
    margin: ArrayLike | None = None,
    t_box: np.ndarray | None = None,
) -> CullSetup:
    """The per-camera part of :func:`cull` (see there for ``t_max``, ``margin`` and ``t_box``)."""
    va, da = _cameras(v, d)
    n_cam = len(va)
    if t_box is None:
        t_box = t_max_for_box(va, da, tree.node_lo[0], tree.node_hi[0])
    if t_max is None:
        # Cameras whose rays cannot be bounded (direction triangle around the origin; not produced by a
        # reflector seen from the front) are not culled at all: every leaf is kept for them.
        unbounded = np.isinf(t_box)
        t = np.where(unbounded, 0.0, t_box)
    else:
        unbounded = np.zeros(n_cam, dtype=bool)
        t = np.minimum(_t_array(t_max, n_cam), t_box)

    pts6 = np.concatenate([va, va + t[:, None, None] * da], axis=1)
    mrg = _margin(pts6, va, margin)
    cam_lo = pts6.min(axis=1) - mrg[:, None]
    cam_hi = pts6.max(axis=1) + mrg[:, None]
    cam_lo[unbounded] = -np.inf
    cam_hi[unbounded] = np.inf
    # Cameras whose bounds miss the root box see nothing: skip their hull planes altogether.
    live = np.flatnonzero(np.all((tree.node_lo[0] <= cam_hi) & (tree.node_hi[0] >= cam_lo), axis=1))
    planes = np.zeros((n_cam, 1, 4))
    planes[..., 3] = -1.0
    if len(live):
        pl_live = _hull_planes(pts6[live], mrg[live])
        planes = np.zeros((n_cam, pl_live.shape[1], 4))
        planes[..., 3] = -1.0
        planes[live] = pl_live
    planes[unbounded] = (0.0, 0.0, 0.0, -1.0)
    return CullSetup(cam_lo, cam_hi, planes, live, unbounded)


def cull(
    tree: KDTree,
    v: ArrayLike,
    d: ArrayLike,
    t_max: ArrayLike | None = None,
    *,
    exact_test: ExactTest | None = None,
    max_pairs: int | None = None,
    margin: ArrayLike | None = None,
    representable: Representable | None = None,
    facing_away: Representable | None = None,
    t_box: np.ndarray | None = None,
) -> CullResult:
    """Hierarchical, breadth-first culling of the kd-tree against every camera's view volume.

    Starting from all (camera, root) pairs, each level keeps the pairs whose node box (a) overlaps the
    camera's axis-aligned bounds and (b) is not entirely outside any supporting plane of the camera's
    hull (tested at the box corner farthest inside the plane); surviving internal nodes are replaced by
    their children, surviving leaves are collected. The loop runs over tree levels only.

    Args:
        tree: the kd-tree of the diffuse points (object space).
        v, d: (N, 3, 3) camera base vertices and construction-ray directions, in the tree's object space.
        t_max: number or (N,) ray truncation length. ``None``: derived per camera from the tree's root
            box with :func:`t_max_for_box` (tight and exact for the tree's points; a camera it cannot
            bound keeps every leaf, counted in ``stats["unbounded_cameras"]``); a given value is also
            clipped by that bound.
        exact_test: optional ``f(cam (K,) int64, lo (K, 3), hi (K, 3)) -> (K,) bool`` applied to the
            surviving leaf pairs; False drops the pair. It must itself be conservative.
        max_pairs: raise ValueError if a level would test more pairs than this (a memory guard).
        margin: outward margin of the hull planes and camera bounds (see :func:`hull_planes`).
        representable: level of detail: a surviving (camera, node) pair for which it returns True is
            emitted as a representative pair and not descended (leaves included). Culling itself is
            unchanged, so a representative is only ever used for a node that passed every test.
        facing_away: one-sided points: a (camera, node) pair for which it returns True is dropped, as
            the forward phase would drop each of its projections (``core/facing.py``).
        t_box: :func:`t_max_for_box` of these cameras and the tree's root box, where already known.

    Returns:
        A :class:`CullResult`.
    """
    setup = cull_setup(tree, v, d, t_max, margin, t_box)
    n_cam = len(setup.cam_lo)
    # |n| per plane (N, P, 3): the box's half extents along it give the corner farthest inside.
    aplanes = np.abs(setup.planes[..., :3])

    cam = setup.live.astype(np.int64)
    node = np.zeros(len(cam), dtype=np.int64)
    levels: list[dict] = [{"depth": -1, "tested": int(n_cam), "passed": int(len(cam))}]
    out_cam: list[np.ndarray] = []
    out_leaf: list[np.ndarray] = []
    rep_cam: list[np.ndarray] = []
    rep_node: list[np.ndarray] = []
    depth = 0
    while len(cam):
        if max_pairs is not None and len(cam) > max_pairs:
            raise ValueError(f"culling level {depth} would test {len(cam)} pairs > max_pairs={max_pairs}")
        keep = np.empty(len(cam), dtype=bool)
        for s in range(0, len(cam), CHUNK_PAIRS):  # chunks of pairs, bounding temporaries
            sl = slice(s, s + CHUNK_PAIRS)
            lo, hi = tree.node_lo[node[sl]], tree.node_hi[node[sl]]
            keep[sl] = _inside_hulls(cam[sl], lo, hi, setup.cam_lo, setup.cam_hi, setup.planes, aplanes)
        if facing_away is not None:
            some = np.flatnonzero(keep)
            keep[some] = ~np.asarray(facing_away(cam[some], node[some]), dtype=bool)
        levels.append({"depth": depth, "tested": int(len(cam)), "passed": int(np.count_nonzero(keep))})
        cam, node = cam[keep], node[keep]
        if representable is not None and len(cam):
            rep = np.asarray(representable(cam, node), dtype=bool)
            rep_cam.append(cam[rep])
            rep_node.append(node[rep])
            cam, node = cam[~rep], node[~rep]
        nchild = tree.node_child_count[node]
        is_leaf = nchild == 0
        out_cam.append(cam[is_leaf])
        out_leaf.append(node[is_leaf])
        cam, node, nchild = cam[~is_leaf], node[~is_leaf], nchild[~is_leaf]
        # Replace each internal node by its contiguous children.
        total = int(nchild.sum())
        offs = np.arange(total, dtype=np.int64) - np.repeat(np.cumsum(nchild) - nchild, nchild)
        node = np.repeat(tree.node_child_start[node], nchild) + offs
        cam = np.repeat(cam, nchild)
        depth += 1

    rc = np.concatenate(out_cam) if out_cam else np.zeros(0, dtype=np.int64)
    rl = np.concatenate(out_leaf) if out_leaf else np.zeros(0, dtype=np.int64)
    n_pre = len(rc)
    if exact_test is not None and n_pre:
        ok = np.asarray(exact_test(rc, tree.node_lo[rl], tree.node_hi[rl]), dtype=bool)
        if ok.shape != (n_pre,):
            raise ValueError(f"exact_test must return shape ({n_pre},), got {ok.shape}")
        rc, rl = rc[ok], rl[ok]
    pc = np.concatenate(rep_cam) if rep_cam else np.zeros(0, dtype=np.int64)
    pn = np.concatenate(rep_node) if rep_node else np.zeros(0, dtype=np.int64)
    return cull_result(tree, rc, rl, pc, pn, levels, setup.unbounded, prefilter_pairs=n_pre)


def _by_camera_then_node(cam: np.ndarray, node: np.ndarray, n_nodes: int) -> np.ndarray:
    """The order that sorts (camera, node) pairs by camera, then node: one argsort of a combined key,
    a quarter of lexsort's time; each pair occurs once, so any sort gives the same pairs."""
    return np.argsort(np.asarray(cam, np.int64) * int(n_nodes) + np.asarray(node, np.int64))


def cull_result(
    tree: KDTree,
    rc: np.ndarray,
    rl: np.ndarray,
    pc: np.ndarray,
    pn: np.ndarray,
    levels: list[dict],
    unbounded: np.ndarray,
    prefilter_pairs: int | None = None,
    leaf_mag: np.ndarray | None = None,
) -> CullResult:
    """A :class:`CullResult` of leaf pairs (rc, rl) and representative pairs (pc, pn), each sorted by
    camera then node, with its statistics (``prefilter_pairs``: before an exact test, if any) and
    the leaf pairs' magnification bounds ``leaf_mag`` when known."""
    srt = _by_camera_then_node(rc, rl, tree.n_nodes)
    rc, rl = rc[srt], rl[srt]
    leaf_mag = None if leaf_mag is None else np.asarray(leaf_mag, np.float64)[srt]
    srt = _by_camera_then_node(pc, pn, tree.n_nodes)
    pc, pn = pc[srt], pn[srt]
    stats = {
        "levels": levels,
        "prefilter_pairs": int(len(rc) if prefilter_pairs is None else prefilter_pairs),
        "exact_pairs": int(len(rc)),
        "candidate_points": int(tree.node_count[rl].sum()),
        "unbounded_cameras": int(np.count_nonzero(unbounded)),
        "representatives": int(len(pc)),
        "represented_points": int(tree.node_count[pn].sum()),
    }
    return CullResult(cam=rc, leaf=rl, stats=stats, rep_cam=pc, rep_node=pn, leaf_mag=leaf_mag)


def expand_pairs(result: CullResult, tree: KDTree) -> tuple[np.ndarray, np.ndarray]:
    """Candidate (camera, point) pairs of a culling result, for the forward phase.

    Returns:
        ``(cam_idx (Q,), point_idx (Q,))`` int64; ``point_idx`` indexes the reordered points
        ``points[tree.order]`` (``tree.order[point_idx]`` is the input index). Sorted by camera.
    """
    cnt = tree.node_count[result.leaf]
    total = int(cnt.sum())
    cam_idx = np.repeat(result.cam, cnt)
    point_idx = np.repeat(tree.node_start[result.leaf] - (np.cumsum(cnt) - cnt), cnt) + np.arange(
        total, dtype=np.int64
    )
    return cam_idx, point_idx


def to_object_space(v: ArrayLike, d: ArrayLike, object_matrix: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Bring world-space cameras into the object space of a diffuse object with ``object_matrix``.

    Positions go through the inverse matrix, directions through the inverse of its linear part. The
    directions are not renormalised, so a world point ``v + t d`` maps to ``v' + t d'``: ``t`` and
    ``t_max`` are unchanged even under scaling.

    Args:
        v, d: (N, 3, 3) world-space base vertices and directions.
        object_matrix: (4, 4) affine object-to-world matrix (column vectors, Blender's matrix_world).

    Returns:
        ``(v', d')``, each (N, 3, 3) float64.
    """
    va, da = _cameras(v, d)
    m = as_float_array(object_matrix, "object_matrix", (4, 4), dtype=np.float64)
    if not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0], atol=1e-12):
        raise ValueError("object_matrix must be affine (last row 0, 0, 0, 1)")
    inv = np.linalg.inv(m[:3, :3]).T

    def apply(x: np.ndarray) -> np.ndarray:  # one (3N, 3) product: half the time of N stacked ones
        return (x.reshape(-1, 3) @ inv).reshape(x.shape)

    return apply(va - m[:3, 3]), apply(da)
