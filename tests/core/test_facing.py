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
