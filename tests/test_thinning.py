"""Thinning on the compute path (forward_probe, forward_project): where the mirror minifies a densely
sampled object, each leaf draws a prefix of its progressive order with wider splats, and the drawn
reflection stays the same (coverage and colour), with far fewer points solved and splatted."""

from dataclasses import replace

import numpy as np
import pytest
import scenes_numpy as S

from c3rc_reflections.addon.dev import shapes

pytestmark = pytest.mark.gpu


def _inputs():
    # A dense floor and a box beside a sphere mirror: the floor's far part is strongly minified.
    fv, ff = shapes.plane(12.0, 24)
    floor = S.source("floor", fv, ff, (0.5, 0.5, 0.5), 250000, S.translation(0.0, 0.0, -1.0))
    # A colour ramp across the floor, so that a wrong blend of the thinned splats shows.
    world_x = floor.positions[:, 0]
    floor.colors[:, 0] = 0.5 + 0.5 * np.sin(world_x * 1.3)
    floor.colors[:, 1] = 0.5 + 0.5 * np.cos(floor.positions[:, 1] * 0.9)
    bv, bf = shapes.box((0.6, 0.6, 0.6))
    box = S.source("box", bv, bf, (0.85, 0.3, 0.1), 40000, S.translation(1.4, -0.6, -0.4))
    return S.inputs(
        S.sphere_reflector(),
        [(floor, (fv, ff)), (box, (bv, bf))],
        eye=(0.3, -4.5, 1.2),
        target=(0.0, 0.0, -0.2),
        size=(192, 192),
        background=(0.2, 0.4, 0.9),
    )


@pytest.fixture(scope="module")
def frames(gpu_info):
    from c3rc_reflections.addon.gpu.compute_forward import supported
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    if not supported():
        pytest.skip("Blender 4.5 draws with the vertex path only (thinning is the compute path's)")
    inp = _inputs()
    out = {}
    for thin in (None, 0.5):
        r = ReflectionRenderer(forward_path="compute")
        out[thin] = r.render(replace(inp, thin_px=thin), aov=True)
    return out


def test_thinning_draws_far_fewer_splats(frames):
    full, thin = frames[None]["stats"], frames[0.5]["stats"]
    assert full.splat_records > 50000
    assert thin.splat_records < 0.5 * full.splat_records
    # The leaf probe (forward_probe) cuts what pass 1a solves, beyond the plan's bound (measured: to 60 %;
    # the bound alone: 93 %).
    assert thin.shader_vertices < 0.75 * full.shader_vertices, (thin.shader_vertices, full.shader_vertices)
    assert thin.thinned_points == full.shader_vertices - thin.shader_vertices
    # Leaves whose points the probe puts within the level of detail's pixel of their mean are drawn
    # as their representatives, beyond those the (looser) bound chose.
    assert thin.representatives > full.representatives


def test_the_thinned_reflection_covers_the_same_pixels_in_the_same_colours(frames):
    a, b = frames[None], frames[0.5]
    ma, mb = np.isfinite(a["position"][..., 0]), np.isfinite(b["position"][..., 0])
    assert ma.sum() > 3000
    # Thinned splats weigh as many samples as they stand for: no holes open, no silhouette grows.
    # Measured: 0.2 % of the pixels differ (4 lost, 4 gained), along the floor's far silhouette.
    assert np.count_nonzero(ma != mb) <= 0.01 * ma.sum()
    both = ma & mb
    diff = np.abs(a["image"][..., :3].astype(np.float64) - b["image"][..., :3].astype(np.float64))
    scale = 255.0 if a["image"].dtype == np.uint8 else 1.0
    assert np.median(diff[both]) / scale < 0.01
    assert np.percentile(diff[both], 95) / scale < 0.06


def test_a_reused_plan_reuses_the_leaf_probe(gpu_info):
    """A frame whose view and objects have not moved reuses its plan (its candidate pairs) and so
    pass 0's answer for them: the probe runs again only for a new plan, and the image is the same."""
    from c3rc_reflections.addon.gpu.compute_forward import supported
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    if not supported():
        pytest.skip("Blender 4.5 draws with the vertex path only (thinning is the compute path's)")
    inp = _inputs()
    r = ReflectionRenderer(forward_path="compute")
    first = r.render(inp)
    runs = r._compute.probe_runs
    assert runs >= 1  # the floor's leaves were probed
    again = r.render(inp)
    assert again["stats"].leave_out["reused_candidates"]
    assert r._compute.probe_runs == runs
    assert np.array_equal(again["image"], first["image"])
    assert again["stats"].thinned_points == first["stats"].thinned_points
    r._plan_key = None  # as after a camera move: a new plan, probed again
    r.render(inp)
    assert r._compute.probe_runs > runs
    r.free()
