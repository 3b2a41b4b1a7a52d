"""Level of detail in the kd-tree: representatives bound their points, the magnification bound holds
against the projection's exact Jacobian, a representative lands within its threshold of its points, and
culling with LOD still covers every valid projection."""

from dataclasses import replace

import numpy as np
import pytest

from c3rc_reflections.addon.core.culling import cull, expand_pairs, to_object_space
from c3rc_reflections.addon.core.footprint import projection_jacobian, sigma_max
from c3rc_reflections.addon.core.frame import Reflector, Source, plan_frame
from c3rc_reflections.addon.core.kdtree import build_kdtree
from c3rc_reflections.addon.core.lod import (
    build_node_splats,
    camera_bounds,
    node_magnification,
    pixels_per_bary,
)
from c3rc_reflections.addon.core.projection import project
from c3rc_reflections.addon.core.sampling import sample_mesh
from c3rc_reflections.addon.core.views import look_at, perspective, to_pixels
from c3rc_reflections.addon.dev import shapes

EYE = np.array([0.0, -5.0, 1.0])
SIZE = (256, 256)
VIEW_PROJ = perspective(np.radians(40.0), 1.0, 0.1, 100.0) @ look_at(EYE, (0.0, 0.0, 0.0))


def sphere(segments=48):
    v, f = shapes.uv_sphere(1.0, segments, segments // 2)
    return Reflector("sphere", v, f, v.copy())


def make_source(n=60_000, at=(1.6, -0.8, 0.3), mesh=None, seed=0):
    verts, faces = mesh if mesh is not None else shapes.box((0.6, 0.6, 0.6))
    fc = np.random.default_rng(seed).uniform(0.1, 0.9, (len(faces), 4)).astype(np.float32)
    pts = sample_mesh(verts, faces, count=n, face_colors=fc, seed=seed)
    tree = build_kdtree(pts.positions)
    m = np.eye(4)
    m[:3, 3] = at
    o = tree.order
    return Source("obj", tree, m, pts.positions[o], pts.colors[o], pts.normals[o])


def point_ranges(tree, nodes):
    """(node index into ``nodes``, point index) of every point under each node."""
    cnt = tree.node_count[nodes]
    owner = np.repeat(np.arange(len(nodes)), cnt)
    idx = np.repeat(tree.node_start[nodes] - (np.cumsum(cnt) - cnt), cnt) + np.arange(int(cnt.sum()))
    return owner, idx


def test_a_representative_is_never_farther_from_its_points_than_its_radius():
    src = make_source(20_000, mesh=shapes.teapot_like())
    rep = build_node_splats(src.tree, src.positions, src.normals, src.colors)
    tree = src.tree
    assert rep.count == tree.n_nodes
    owner, idx = point_ranges(tree, np.arange(tree.n_nodes))
    dist = np.linalg.norm(src.positions[idx].astype(np.float64) - rep.position[owner], axis=1)
    finite = np.isfinite(rep.radius)
    far = np.zeros(tree.n_nodes)
    np.maximum.at(far, owner, dist)
    # float32 positions: the radius (float64 from the same points) holds to float32 rounding.
    assert np.all(far[finite] <= rep.radius[finite] * (1 + 1e-6) + 1e-6)
    assert np.allclose(far[finite], rep.radius[finite], rtol=1e-4, atol=1e-5)  # and it is tight
    # The root stands for everything: its mean and colour are the plain means.
    assert np.allclose(rep.position[0], src.positions.mean(axis=0, dtype=np.float64), atol=1e-5)
    assert np.allclose(rep.color[0], src.colors.mean(axis=0, dtype=np.float64), atol=1e-5)
    assert np.allclose(np.linalg.norm(rep.normal, axis=1), 1.0, atol=1e-5)
    # A closed surface's root faces every way: it has no representative; leaves of one point are exact.
    assert not np.isfinite(rep.radius[0])
    assert np.allclose(rep.scale**2, tree.node_count)


def test_the_magnification_bound_holds_against_the_exact_jacobian():
    src = make_source(30_000)
    refl = sphere()
    plan = plan_frame([refl], EYE, VIEW_PROJ, SIZE, [src])
    cams = plan.cams
    v, d = to_object_space(cams.v, cams.d, src.matrix_world)
    res = cull(src.tree, v, d, None)
    ci, pi = expand_pairs(res, src.tree)
    world = src.positions[pi].astype(np.float64) + src.matrix_world[:3, 3]
    pr = project(cams, ci, world)
    ok = pr.count > 0
    k = np.argmax(pr.valid, axis=1)
    rows = np.flatnonzero(ok)
    J = projection_jacobian(cams, ci[rows], pr.bary[rows, k[rows]], pr.t[rows, k[rows]], VIEW_PROJ, SIZE)
    exact = sigma_max(J)
    assert len(exact) > 10_000 and np.all(np.isfinite(exact))
    leaf = np.repeat(res.leaf, src.tree.node_count[res.leaf])[rows]
    ppb = pixels_per_bary(cams.v, VIEW_PROJ, SIZE)
    tree = src.tree
    for bounds in (camera_bounds(v, d, ppb), camera_bounds(v, d, ppb, tree.node_lo[0], tree.node_hi[0])):
        at_leaf = node_magnification(bounds, ci[rows], tree.node_lo[leaf], tree.node_hi[leaf])
        at_root = node_magnification(
            bounds,
            ci[rows],
            np.repeat(tree.node_lo[:1], len(rows), 0),
            np.repeat(tree.node_hi[:1], len(rows), 0),
        )
        assert np.all(exact <= at_leaf) and np.all(at_leaf <= at_root * (1 + 1e-9))
        # Conservative, but not uselessly so: within 4x of the exact value at the median leaf.
        assert np.median(exact / at_leaf) > 0.25


@pytest.mark.parametrize("lod_px", [0.5, 1.0, 2.0])
def test_a_representative_lands_within_the_threshold_of_its_points(lod_px):
    src = make_source(120_000)
    plan = plan_frame([sphere()], EYE, VIEW_PROJ, SIZE, [src], lod_px=lod_px)
    pairs = plan.sources[0]
    assert pairs.n_representatives > 100
    n = src.tree.n_points
    is_rep = pairs.start >= n
    cam, node = pairs.cam[is_rep], pairs.start[is_rep] - n
    owner, idx = point_ranges(src.tree, node)
    rep = src.node_splats()
    off = src.matrix_world[:3, 3]
    rep_proj = project(plan.cams, cam, rep.position[node].astype(np.float64) + off)
    pt_proj = project(plan.cams, cam[owner], src.positions[idx].astype(np.float64) + off)
    # Where both the representative and its point project (first valid root; a convex mirror has one).
    kr, kp = np.argmax(rep_proj.valid, axis=1), np.argmax(pt_proj.valid, axis=1)
    both = (rep_proj.count[owner] > 0) & (pt_proj.count > 0)
    assert both.sum() > 1000
    rows = np.flatnonzero(both)
    a = to_pixels(rep_proj.position[owner[rows], kr[owner[rows]]], VIEW_PROJ, SIZE)
    b = to_pixels(pt_proj.position[rows, kp[rows]], VIEW_PROJ, SIZE)
    gap = np.linalg.norm(a - b, axis=1)
    assert gap.max() <= lod_px, gap.max()


def test_culling_with_lod_still_covers_every_valid_projection():
    src = make_source(200_000, mesh=shapes.teapot_like())
    refl = sphere()
    full = plan_frame([refl], EYE, VIEW_PROJ, SIZE, [src])
    lod = plan_frame([refl], EYE, VIEW_PROJ, SIZE, [src], lod_px=1.0)
    n = src.tree.n_points
    p = full.sources[0]
    cam = np.repeat(p.cam, p.count)
    point = np.repeat(p.start - (np.cumsum(p.count) - p.count), p.count) + np.arange(p.n_candidate_points)
    valid = (
        project(full.cams, cam, src.positions[point].astype(np.float64) + src.matrix_world[:3, 3]).count > 0
    )
    want = cam[valid] * n + point[valid]
    q = lod.sources[0]
    assert q.n_representatives > 1000 and q.n_candidate_points < 0.97 * p.n_candidate_points
    # What the LOD plan covers: its leaf points, and every point under a representative's node.
    is_rep = q.start >= n
    cnt = np.where(is_rep, src.tree.node_count[np.where(is_rep, q.start - n, 0)], q.count)
    first = np.where(is_rep, src.tree.node_start[np.where(is_rep, q.start - n, 0)], q.start)
    c2 = np.repeat(q.cam, cnt)
    p2 = np.repeat(first - (np.cumsum(cnt) - cnt), cnt) + np.arange(int(cnt.sum()))
    assert np.isin(want, c2 * n + p2).all()
    assert lod.stats.representatives == q.n_representatives
    assert lod.stats.represented_points == int(src.tree.node_count[q.start[is_rep] - n].sum())


def test_rigid_moves_need_no_rebuild():
    src = make_source(40_000)
    refl = sphere()
    first = plan_frame([refl], EYE, VIEW_PROJ, SIZE, [src], lod_px=1.0)
    built = src.node_splats()
    # Move the whole scene (mirror, object, eye) rigidly: the object-space tree and its
    # representatives are reused, and the same nodes are chosen for the same cameras.
    ang = np.radians(30.0)
    rot = np.array([[np.cos(ang), -np.sin(ang), 0.0], [np.sin(ang), np.cos(ang), 0.0], [0.0, 0.0, 1.0]])
    move = np.eye(4)
    move[:3, :3], move[:3, 3] = rot, (3.0, -2.0, 0.5)
    src.matrix_world = move @ src.matrix_world
    moved = Reflector("sphere", refl.vertices @ rot.T + move[:3, 3], refl.faces, refl.normals @ rot.T)
    eye = rot @ EYE + move[:3, 3]
    view_proj = VIEW_PROJ @ np.linalg.inv(move)
    second = plan_frame([moved], eye, view_proj, SIZE, [src], lod_px=1.0)
    assert src.node_splats() is built
    # Copies made for instances and moves (dataclasses.replace) share them too: no rebuild per frame.
    assert replace(src, name="instance", matrix_world=np.eye(4)).node_splats() is built
    a, b = first.sources[0], second.sources[0]
    key_a = set(zip(a.cam.tolist(), a.start.tolist(), strict=True))
    key_b = set(zip(b.cam.tolist(), b.start.tolist(), strict=True))
    assert a.n_representatives > 0 and len(key_a ^ key_b) <= 0.01 * len(key_a)


def test_lod_px_must_be_a_number_or_none():
    src = make_source(2_000)
    with pytest.raises(ValueError, match="lod_px"):
        plan_frame([sphere()], EYE, VIEW_PROJ, SIZE, [src], lod_px=-1.0)
    assert plan_frame([sphere()], EYE, VIEW_PROJ, SIZE, [src], lod_px=None).stats.representatives == 0
