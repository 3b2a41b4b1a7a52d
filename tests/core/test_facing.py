"""Normal cones (core/facing.py): culling the mirror's own points that face away never loses one
the forward phase would draw, and drops many that it would not."""

import numpy as np
import pytest

from c3rc_reflections.addon.core import facing
from c3rc_reflections.addon.core.c3rc import build_c3rcs, weld_vertex_normals
from c3rc_reflections.addon.core.contract import self_gap
from c3rc_reflections.addon.core.culling import cull, expand_pairs
from c3rc_reflections.addon.core.frame import Reflector
from c3rc_reflections.addon.core.mirror_points import mirror_source
from c3rc_reflections.addon.core.projection import project_all
from c3rc_reflections.addon.dev import shapes


def _mirror(shape, eye):
    v, f = shape
    _, n = weld_vertex_normals(v, f)
    src = mirror_source(Reflector("R", v, f, n), spacing=0.045)
    cams = build_c3rcs(v, f, np.asarray(eye, float), n)
    return src, cams


def _front_facing_valid(src, cams, cam_ids):
    """(cameras, points) bool: a valid projection whose point faces the base point (brute force)."""
    sub = cams.subset(np.isin(np.arange(cams.count), cam_ids))
    r = project_all(sub, src.positions)
    P = np.asarray(src.positions)[None, :, None, :]
    n = np.asarray(src.normals)[None, :, None, :]
    front = np.sum(n * (P - r.position), axis=-1) <= 0.0
    return (r.valid & front).any(axis=-1)


@pytest.mark.parametrize(
    ("shape", "eye", "share"),
    [
        (shapes.torus(1.0, 0.35, 32, 12), (0.3, -3.0, 1.5), 0.85),
        (shapes.teapot_like(), (2.0, -4.0, 2.5), 0.85),
        (shapes.bowl(2.0, 24, 10, 70.0), (0.2, 0.4, 3.0), 1.0),  # concave: every point faces the base
    ],
)
def test_facing_away_loses_no_front_facing_projection(shape, eye, share):
    src, cams = _mirror(shape, eye)
    cones = src.node_cones()
    assert cones is not None
    plain = cull(src.tree, cams.v, cams.d)
    faced = cull(src.tree, cams.v, cams.d, facing_away=facing.facing_away_test(cones, cams.v))
    # It drops a good share of the candidates where the mirror curves away from itself...
    print(faced.stats["candidate_points"] / plain.stats["candidate_points"])
    assert faced.stats["candidate_points"] <= share * plain.stats["candidate_points"]
    # ...and none that show: every camera of a random subset, every point, brute force.
    ids = np.sort(np.random.default_rng(1).choice(cams.count, min(cams.count, 80), replace=False))
    truth = _front_facing_valid(src, cams, ids)
    assert truth.sum() > 100  # the mirror does see itself here
    cam_idx, pt_idx = expand_pairs(faced, src.tree)
    kept = np.zeros((cams.count, src.tree.n_points), bool)
    kept[cam_idx, pt_idx] = True
    assert not np.any(truth & ~kept[ids])


def test_a_cone_holds_its_points_normals_and_a_wide_one_never_culls():
    src, cams = _mirror(shapes.torus(1.0, 0.35, 24, 10), (0.0, -3.0, 1.0))
    c = src.node_cones()
    t = src.tree
    leaf = t.leaves[5]
    sl = slice(t.node_start[leaf], t.node_start[leaf] + t.node_count[leaf])
    cos = np.asarray(src.normals)[sl] @ c.axis[leaf]
    assert np.all(np.sqrt(1 - np.min(cos) ** 2) <= c.sin_half[leaf])
    assert np.isclose(np.min(np.asarray(src.positions)[sl] @ c.axis[leaf]), c.lo_along[leaf])
    assert np.isinf(c.sin_half[0])  # the root holds every direction
    test = facing.facing_away_test(c, cams.v)
    assert not np.any(test(np.arange(cams.count), np.zeros(cams.count, np.int64)))


def test_only_one_sided_mirror_points_under_a_similarity_get_cones():
    v, f = shapes.torus(1.0, 0.35, 24, 10)
    _, n = weld_vertex_normals(v, f)
    one = mirror_source(Reflector("R", v, f, n), spacing=0.05)
    two = mirror_source(Reflector("R2", v, f, n, two_sided=True), spacing=0.05)
    assert one.node_cones() is not None and two.node_cones() is None
    sheared = mirror_source(Reflector("R3", v, f, n), spacing=0.05)
    sheared.matrix_world = np.diag([1.0, 2.0, 1.0, 1.0])
    sheared.lod_cache.clear()
    assert sheared.node_cones() is None


@pytest.mark.parametrize(
    ("shape", "eye"),
    [
        (shapes.torus(1.0, 0.35, 32, 12), (0.3, -3.0, 1.5)),
        (shapes.teapot_like(), (2.0, -4.0, 2.5)),
        (shapes.bowl(2.0, 24, 10, 70.0), (0.2, 0.4, 3.0)),
    ],
)
def test_the_rays_test_loses_no_projection_beyond_the_self_gap(shape, eye):
    # A reflector's own points as the frame culls them: the view volume starts at the self gap.
    src, cams = _mirror(shape, eye)
    gap = self_gap(cams.L, src.world_spacing)
    v = cams.v + gap[:, None, None] * cams.d
    cones = src.node_cones()
    base = cull(src.tree, v, cams.d, facing_away=facing.facing_away_test(cones, cams.v))
    rays = cull(src.tree, v, cams.d, facing_away=facing.facing_away_test(cones, cams.v, d=cams.d))
    assert rays.stats["candidate_points"] <= base.stats["candidate_points"]
    ids = np.sort(np.random.default_rng(2).choice(cams.count, min(cams.count, 300), replace=False))
    sub = cams.subset(np.isin(np.arange(cams.count), ids))
    r = project_all(sub, src.positions)
    P = np.asarray(src.positions)[None, :, None, :]
    n = np.asarray(src.normals)[None, :, None, :]
    front = np.sum(n * (P - r.position), axis=-1) <= 0.0
    beyond = np.linalg.norm(P - r.position, axis=-1) >= gap[ids][:, None, None]
    truth = (r.valid & front & beyond).any(axis=-1)
    assert truth.sum() > 100
    cam_idx, pt_idx = expand_pairs(rays, src.tree)
    kept = np.zeros((cams.count, src.tree.n_points), bool)
    kept[cam_idx, pt_idx] = True
    assert not np.any(truth & ~kept[ids])


def test_the_rays_test_drops_a_cameras_own_surface_beside_it():
    # On a mirror that curves away from itself most candidates are its own surface around each camera:
    # their points face the way its rays leave, which the base test alone cannot see.
    src, cams = _mirror(shapes.teapot_like(), (2.0, -4.0, 2.5))
    v = cams.v + self_gap(cams.L, src.world_spacing)[:, None, None] * cams.d
    cones = src.node_cones()
    base = cull(src.tree, v, cams.d, facing_away=facing.facing_away_test(cones, cams.v))
    rays = cull(src.tree, v, cams.d, facing_away=facing.facing_away_test(cones, cams.v, d=cams.d))
    assert rays.stats["candidate_points"] <= 0.9 * base.stats["candidate_points"]


def _diffuse_beside_a_sphere(matrix=None):
    """A box's sampled points (face normals) beside a sphere mirror, and the frame's view."""
    from c3rc_reflections.addon.core.frame import Source
    from c3rc_reflections.addon.core.kdtree import build_kdtree
    from c3rc_reflections.addon.core.sampling import sample_mesh
    from c3rc_reflections.addon.core.views import look_at, perspective

    bv, bf = shapes.box((0.5, 0.4, 0.6))
    pts = sample_mesh(bv, bf, count=6000, seed=5)
    tree = build_kdtree(pts.positions, leaf_size=32)
    m = np.eye(4)
    m[:3, 3] = (1.5, -0.7, 0.2)
    if matrix is not None:
        m = m @ matrix
    src = Source("box", tree, m, pts.positions[tree.order], normals=pts.normals[tree.order])
    v, f = shapes.uv_sphere(1.0, 48, 24)
    mirror = Reflector("sphere", v, f, weld_vertex_normals(v, f)[1])
    eye = np.array([0.3, -5.0, 1.2])
    vp = perspective(np.radians(40.0), 1.0, 0.1, 100.0) @ look_at(eye, (0.3, 0.0, 0.0))
    return src, mirror, eye, vp


def test_diffuse_points_get_cones_only_where_the_frame_culls_their_back_faces():
    src, *_ = _diffuse_beside_a_sphere()
    assert src.node_cones() is None  # two-sided points: the forward phase keeps both sides
    assert src.node_cones(cull_backfacing=True) is not None
    scaled, *_ = _diffuse_beside_a_sphere(np.diag([1.0, 1.0, 3.0, 1.0]))
    assert scaled.node_cones(cull_backfacing=True) is None  # a stretch turns the normals
    turned, *_ = _diffuse_beside_a_sphere(np.diag([2.0, 2.0, 2.0, 1.0]))
    assert turned.node_cones(cull_backfacing=True) is not None  # a similarity keeps their angles


def test_culling_a_diffuse_objects_back_faces_loses_no_projection_that_shows():
    """What the forward phase draws of a one-sided diffuse object (a valid projection whose point
    faces its base point) stays a candidate, brute force over every camera and point; the pairs whose
    points all face away go (about half of a box's: the faces turned from the mirror)."""
    from c3rc_reflections.addon.core.frame import plan_frame

    src, mirror, eye, vp = _diffuse_beside_a_sphere()
    plans = {
        cull: plan_frame([mirror], eye, vp, (256, 256), [src], cull_backfacing=cull, max_ray_error_px=None)
        for cull in (False, True)
    }
    both, faced = plans[False], plans[True]
    assert np.array_equal(both.cams.v, faced.cams.v)
    assert faced.stats.candidate_points <= 0.7 * both.stats.candidate_points
    # Cameras at random, and as many among those that see the box without the test (where a loss
    # would show), against every point.
    rng = np.random.default_rng(4)
    seeing = np.unique(both.sources[0].cam)
    ids = np.unique(np.r_[rng.choice(faced.cams.count, 150, replace=False), rng.choice(seeing, 150)])
    world = src.positions @ src.matrix_world[:3, :3].T + src.matrix_world[:3, 3]
    r = project_all(faced.cams.subset(ids), world)
    normals = np.asarray(src.normals)[None, :, None, :]
    front = np.sum(normals * (world[None, :, None, :] - r.position), axis=-1) <= 0.0
    shows = (r.valid & front).any(axis=-1)
    assert shows.sum() > 500
    pairs = faced.sources[0]
    kept = np.zeros((faced.cams.count, len(world)), bool)
    owner = np.repeat(np.arange(pairs.n_pairs), pairs.count)
    first = np.cumsum(pairs.count) - pairs.count
    pts = np.repeat(pairs.start - first, pairs.count) + np.arange(int(pairs.count.sum()))
    kept[pairs.cam[owner], pts] = True
    assert not np.any(shows & ~kept[ids])
