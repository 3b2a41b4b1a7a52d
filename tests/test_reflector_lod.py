"""Screen-space level of detail over the reflector mesh (core/reflector_lod.py): a dense mirror seen
small still reflects, on cameras built from a clustered copy."""

import numpy as np
import pytest
import scenes_numpy as S

from c3rc_reflections.addon.core import reflector_lod as RL
from c3rc_reflections.addon.core.frame import plan_frame
from c3rc_reflections.addon.dev import shapes

BOX = shapes.box((0.6, 0.6, 0.6))
BOX_AT = (1.4, -0.4, 0.2)


def _sphere(segments):
    return S.sphere_reflector(1.0, segments, segments // 2)


def _inputs(segments, size=(128, 128)):
    src = S.source("box", *BOX, (0.1, 0.8, 0.1), 30000, S.translation(*BOX_AT))
    return S.inputs(_sphere(segments), [(src, BOX)], eye=(0, -4.5, 0.8), target=(0.3, 0, 0), size=size,
                    splat_px=1.0, self_reflection=False)  # fmt: skip


def test_clustering_keeps_the_surface_and_drops_collapsed_triangles():
    v, f, n = _sphere(256)
    cv, cf, cn = RL.cluster(v, f, n, 0.1)
    assert 200 < len(cf) < len(f) / 10
    assert np.abs(np.linalg.norm(cv, axis=1) - 1.0).max() < 0.1  # within a cell of the sphere
    assert np.allclose(np.linalg.norm(cn, axis=1), 1.0)
    assert np.all((cf[:, 0] != cf[:, 1]) & (cf[:, 1] != cf[:, 2]) & (cf[:, 0] != cf[:, 2]))
    p = cv[cf]
    outward = np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p.mean(axis=1))
    assert np.mean(outward > 0) > 0.99  # the winding survives: faces still face out


def test_only_a_mirror_whose_triangles_are_too_small_is_coarsened():
    for segments, size, coarse in (
        (448, (128, 128), True),
        (64, (128, 128), False),
        (448, (1024, 1024), False),
    ):
        inp = _inputs(segments, size)
        r = inp.reflectors[0]
        areas = RL.screen_areas(r.vertices, r.faces, inp.view_proj, inp.viewport)
        assert RL.needs_coarsening(areas, inp.min_footprint_px) is coarse, (segments, size)


def test_the_camera_count_follows_the_screen_not_the_mesh():
    plan = plan_frame([*_inputs(448).reflectors], _inputs(448).eye, _inputs(448).view_proj, (128, 128),
                      _inputs(448).sources)  # fmt: skip
    assert plan.stats.coarse_reflectors == 1
    assert plan.stats.skipped["small_footprint"] < 0.5 * plan.stats.cameras  # most patches hold a camera
    assert np.all(plan.cam_reflector == 0)


@pytest.mark.gpu
def test_a_200k_triangle_sphere_at_128px_reflects_the_box_as_a_coarse_one_does(path_renderer):
    dense = path_renderer.render(_inputs(448), aov=True)
    coarse = path_renderer.render(_inputs(64), aov=True)
    assert len(_inputs(448).reflectors[0].faces) > 190_000
    assert dense["stats"].leave_out["coarse_reflector"] and not coarse["stats"].leave_out["coarse_reflector"]
    a, b = np.isfinite(dense["position"][..., 0]), np.isfinite(coarse["position"][..., 0])
    assert b.sum() > 100
    assert abs(int(a.sum()) - int(b.sum())) <= 0.1 * b.sum(), (a.sum(), b.sum())
    assert (a & b).sum() >= 0.8 * b.sum()  # the same pixels, not only as many


def test_a_shape_is_clustered_once_and_moved_with_its_pose(monkeypatch):
    """A dense mirror with a shape key, turned about its centre: its clustered copy is the first
    pose's turned (not clustered again), under the same key, and a frame plans on it."""
    from dataclasses import replace

    calls = []
    original = RL.cluster
    monkeypatch.setattr(RL, "cluster", lambda *a: calls.append(1) or original(*a))
    monkeypatch.setattr(RL, "_cache", type(RL._cache)())
    inp = _inputs(448)
    base = inp.reflectors[0]
    c, s = np.cos(0.3), np.sin(0.3)
    turn = np.eye(4)
    turn[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]  # about the sphere's centre, the origin
    copies, plans = [], []
    for k, pose in enumerate((np.eye(4), turn)):
        v, n = base.vertices @ pose[:3, :3].T, base.normals @ pose[:3, :3].T
        args = (v, base.faces, n, inp.eye, inp.view_proj, inp.viewport, inp.min_footprint_px)
        copies.append(RL.coarse_cameras_mesh("sphere", *args, pose=pose))
        r = replace(base, vertices=v, normals=n, key=("sphere", k), shape_key="sphere", pose=pose)
        plans.append(plan_frame([r], inp.eye, inp.view_proj, inp.viewport, inp.sources))
    (v0, f0, n0, k0), (v1, f1, n1, k1) = copies
    assert len(calls) == 2  # once for the copies' shape key, once for the plans' (shape, two_sided)
    assert k0 == k1 and f0 is f1
    assert np.allclose(v1, v0 @ turn[:3, :3].T, atol=1e-12) and np.allclose(
        n1, n0 @ turn[:3, :3].T, atol=1e-12
    )
    assert all(p.stats.coarse_reflectors == 1 and p.stats.cameras > 50 for p in plans)
