"""Normal cones of kd-tree nodes: culling (camera, node) pairs whose every point faces away.

The forward phase drops a projection of a one-sided point whose normal n faces away from its base
point B on the reflector (``n . (P - B) > 0``: the surface in front of it hides it). Where a mirror
sees itself that test rejects most candidates: on the bench's teapot 96 % of its own points' pairs
(valid or not) show nothing, because the hulls keep much of the teapot's surface for every camera.
This module drops those pairs during culling, before any projection, with a test that can only keep
too much:

For a node with unit cone axis ``a`` holding every point normal within half-angle ``theta`` and a
camera base (the triangle, widened by the barycentric slack a projection may take), every point P of
the node and every base point B give x = P - B with

    a . x >= min_P a . P - max_B a . B   and   |x| <= max_j |c - v_j| + r

(c, r: the node's bounding sphere; v_j: the widened triangle's vertices). If a . x > sin(theta +
delta) |x| for all of them, every normal n of the node makes an angle below 90 deg - delta with x,
so ``n . x > 0``: every projection of every point is culled by the shader. delta (1 mrad) keeps the
decision away from the shader's float32 rounding. The loops run over tree depths only.

A reflector's own points have a second test (``d`` given): every valid projection of theirs lies
farther than the self gap along its ray (core/contract.py), so x = t D with t > 0 and D a ray of the
widened camera, a combination of its widened construction rays w_j with non-negative weights. If
a . w_j > sin(theta + delta) |w_j| for the three, every normal of the node makes an angle below 90 deg
with every such D (the rays within that circular cone form a convex set), so ``n . x > 0`` again.
This one culls what the first cannot: a camera's own surface beside it, whose points face the way its
rays leave (the teapot example: 23.6k of its pairs to 18.0k).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .kdtree import KDTree

__all__ = ["NodeCones", "node_cones", "facing_away_test", "widened", "ANGLE_MARGIN", "BASE_SLACK"]

ANGLE_MARGIN = 1e-3  # radians added to every cone's half-angle
# Barycentric slack the test allows a projection's base point: a level-of-detail representative may
# land up to 0.5 outside its camera (forward_splats.comp.glsl clamps its slack there).
BASE_SLACK = 0.5


@dataclass(frozen=True)
class NodeCones:
    """Per node: unit cone axis (M, 3), sin of the widened half-angle (M,; inf where the cone is 90
    degrees or wider, which never culls), min over its points of axis . P (M,), and its bounding
    sphere, centre (M, 3) and radius (M,). Object space."""

    axis: np.ndarray
    sin_half: np.ndarray
    lo_along: np.ndarray
    centre: np.ndarray
    radius: np.ndarray


def node_cones(tree: KDTree, positions: np.ndarray, normals: np.ndarray) -> NodeCones:
    """Normal cones of every node of ``tree``; positions and unit normals (N, 3) in tree order."""
    pos = np.asarray(positions, np.float64)
    nrm = np.asarray(normals, np.float64)
    if pos.shape != (tree.n_points, 3) or nrm.shape != pos.shape:
        raise ValueError(f"positions and normals must be ({tree.n_points}, 3) in tree order")
    start, count = tree.node_start, tree.node_count
    cs = np.concatenate([np.zeros((1, 3)), np.cumsum(nrm, axis=0)])
    nsum = cs[start + count] - cs[start]
    length = np.linalg.norm(nsum, axis=1)
    axis = nsum / np.maximum(length, 1e-300)[:, None]
    cos_min = np.full(tree.n_nodes, -1.0)
    lo_along = np.zeros(tree.n_nodes)
    for depth in range(tree.max_depth + 1):  # ranges are disjoint within a depth
        nodes = np.flatnonzero(tree.node_depth == depth)
        cnt = count[nodes]
        owner = np.repeat(np.arange(len(nodes)), cnt)
        idx = np.repeat(start[nodes] - (np.cumsum(cnt) - cnt), cnt) + np.arange(int(cnt.sum()))
        a = axis[nodes][owner]
        first = np.cumsum(cnt) - cnt
        cos_min[nodes] = np.minimum.reduceat(np.einsum("ij,ij->i", a, nrm[idx]), first)
        lo_along[nodes] = np.minimum.reduceat(np.einsum("ij,ij->i", a, pos[idx]), first)
    theta = np.arccos(np.clip(cos_min, -1.0, 1.0)) + ANGLE_MARGIN
    ok = (length > 0) & (theta < 0.5 * np.pi)
    sin_half = np.where(ok, np.sin(np.minimum(theta, 0.5 * np.pi)), np.inf)
    lo, hi = tree.node_lo, tree.node_hi
    return NodeCones(
        axis=axis,
        sin_half=sin_half,
        lo_along=lo_along,
        centre=0.5 * (lo + hi),
        radius=0.5 * np.linalg.norm(hi - lo, axis=1),
    )


def widened(v: np.ndarray, slack: float) -> np.ndarray:
    """(N, 3, 3) the vertices of each triangle with barycentrics in [-slack, 1 + 2 slack]."""
    s = float(slack)
    total = v.sum(axis=1, keepdims=True)
    return (1.0 + 3.0 * s) * v - s * total


def facing_away_test(
    cones: NodeCones, v: np.ndarray, slack: float = BASE_SLACK, d: np.ndarray | None = None
) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """``f(cam (K,), node (K,)) -> (K,) bool``: True where every point of the node faces away from
    every base point of the camera (see the module docstring). v: (N, 3, 3) the cameras' base
    vertices in the tree's object space (the reflector triangles themselves, not a shifted start);
    ``d``: their construction rays there, for a reflector's own points only (valid projections at
    t > 0): also True where every point faces away from every ray."""
    w = widened(np.asarray(v, np.float64), slack)
    wd = None if d is None else widened(np.asarray(d, np.float64), slack)

    def test(cam: np.ndarray, node: np.ndarray) -> np.ndarray:
        a = cones.axis[node]
        tri = w[cam]  # (K, 3, 3)
        max_b = np.einsum("kx,kjx->kj", a, tri).max(axis=1)
        reach = np.linalg.norm(tri - cones.centre[node][:, None, :], axis=2).max(axis=1) + cones.radius[node]
        with np.errstate(invalid="ignore"):  # inf x 0 (a point-sized node on the base): not culled
            away = cones.lo_along[node] - max_b > cones.sin_half[node] * reach
        if wd is not None:
            dirs = wd[cam]  # (K, 3, 3) the widened rays
            lens = np.linalg.norm(dirs, axis=2)
            along = np.einsum("kx,kjx->kj", a, dirs) - cones.sin_half[node][:, None] * lens
            away |= (along > 0).all(axis=1)
        return away

    return test
