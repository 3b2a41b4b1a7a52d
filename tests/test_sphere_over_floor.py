"""The built-in sphere_over_floor example (a sphere mirror on a 30-unit floor, a cube near it and a
column far out) against the exact (Alhazen) answer at the scene's default settings: automatic density,
level of detail, one-sided points. Issue 10's bars on the compute path: median <= 0.35 px, p95 <= 0.8
px, holes and spurious pixels each <= 0.5 %."""

import bpy
import numpy as np
import pytest
import raytrace
from compare_scene import example_scenes

from c3rc_reflections.addon.blender.scene_cache import SceneCache
from c3rc_reflections.addon.blender.view_inputs import build_inputs
from c3rc_reflections.addon.core.views import look_at, perspective, to_pixels
from c3rc_reflections.addon.dev.oracle import sphere_reflection_points

pytestmark = pytest.mark.gpu

CENTRE, EYE = np.array([0.0, 0.0, 1.0]), np.array([0.0, -5.0, 2.2])
# (lo, hi) of the example's floor, cube and column (examples/scenes.py's sphere_over_floor).
BOXES = [((-15.0, -15.0, -0.2), (15.0, 15.0, 0.0)), ((1.3, -1.3, 0.0), (1.9, -0.7, 0.6)),
         ((-6.4, 4.6, 0.0), (-5.6, 5.4, 3.0))]  # fmt: skip


def outline(mask):
    """The pixels of ``mask`` with a 4-neighbour outside it."""
    m = np.pad(mask, 1)
    inner = m[:-2, 1:-1] & m[2:, 1:-1] & m[1:-1, :-2] & m[1:-1, 2:]
    return mask & ~inner


def scores(out, inp):
    """(median px, p95 px, hole rate, spurious rate, rim holes) against the exact sphere, its outline
    apart: there the exact sphere and the example's 96-segment mesh differ, and the rim's edge-on
    triangles fall under the footprint threshold (both leave the environment in a 1-px ring)."""
    pos = out["position"]
    shows = np.isfinite(pos[..., 0])
    mirror, expected = raytrace.sphere_reflections(inp.view_proj, inp.viewport, CENTRE, 1.0, BOXES)
    rim = outline(mirror)
    n = int((expected & ~rim).sum())
    assert n > 5000  # the floor fills the lower half of the mirror (measured 6.6k pixels)
    rows, cols = np.nonzero(shows & expected)
    X, ok = sphere_reflection_points(CENTRE, 1.0, inp.eye, pos[rows, cols].astype(np.float64))
    assert ok.mean() > 0.99
    centre = np.stack([cols, rows], 1)[ok] + 0.5
    err = np.linalg.norm(to_pixels(X[ok], inp.view_proj, inp.viewport) - centre, axis=1)
    return (
        np.median(err),
        np.percentile(err, 95),
        (expected & ~shows & ~rim).sum() / n,
        (shows & ~expected & ~rim).sum() / n,
        int((expected & ~shows & rim).sum()),
    )


@pytest.mark.parametrize("path", ["compute", "vertex"])
def test_sphere_over_floor_against_the_exact_answer(blank_file, gpu_info, path):
    from c3rc_reflections.addon.gpu.compute_forward import supported
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    if path == "compute" and not supported():
        pytest.skip("the compute path needs Blender 5.0 or newer")
    example_scenes().sphere_over_floor()
    view = look_at(EYE, (0.0, 0.0, 0.9))
    proj = perspective(np.radians(40.0), 1.0, 0.1, 100.0)
    inp = build_inputs(bpy.context.scene, bpy.context.view_layer, view, proj, (256, 256), SceneCache(),
                       ["Sphere"], ["Floor", "Cube", "Column"])  # fmt: skip
    assert inp.lod_px is not None and inp.cull_backfacing_points  # the defaults under test
    renderer = ReflectionRenderer(forward_path=path)
    median, p95, holes, spurious, rim_holes = scores(renderer.render(inp, aov=True), inp)
    renderer.free()
    if path == "compute":
        # Measured 0.11 / 0.35 px, holes 0.1 % (isolated pixels along the cube's reflected outline:
        # the cube's splat cores hide the floor where its weight stays under half; 0.3 % before the
        # resolve filled cracks), spurious 0.2 %.
        assert median <= 0.35 and p95 <= 0.8, (median, p95)
        assert holes <= 0.005 and spurious <= 0.005, (holes, spurious)
    else:
        # The vertex path's fixed 1-px splats (the fallback where compute shaders are missing) miss
        # these bars: measured 1.0 / 1.4 px, holes 6.2 %, spurious 4.0 %.
        assert median <= 1.5 and p95 <= 2.0, (median, p95)
        assert holes <= 0.1 and spurious <= 0.08, (holes, spurious)
    assert rim_holes <= 40  # of 392 outline pixels (measured 27 compute, 22 vertex)
