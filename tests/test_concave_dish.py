"""A concave dish with an object at its focus, against exact rays: the magnification density and the
compute path's splats (capped per axis, depth tolerance from the depth gradient) leave no holes."""

import numpy as np
import pytest
import raytrace
import scenes_numpy as S

from c3rc_reflections.addon.core.magnification import needed_density
from c3rc_reflections.addon.dev import shapes

pytestmark = pytest.mark.gpu

RADIUS, OPENING_DEG = 3.0, 40.0  # a spherical cap around (0, 0, RADIUS), its bottom at the origin
CUBE_AT, HALF = np.array([0.0, 0.0, 1.5]), 0.125  # at the focus, half the radius above the bottom
EYE, TARGET, FOV_DEG, SIZE = np.array([0.0, -1.0, 12.0]), (0.0, 0.0, 0.3), 18.6, 256


def dish():
    v, f = shapes.bowl(RADIUS, 96, 32, OPENING_DEG)
    return v, f, (np.array([0.0, 0.0, RADIUS]) - v) / RADIUS  # exact inward normals


def dish_hits(view_proj, viewport):
    """(reflects the cube, on the mirror) per pixel for the exact spherical cap."""
    points, mirror = raytrace.cap_reflection_points(
        view_proj, viewport, RADIUS, OPENING_DEG, CUBE_AT - HALF, CUBE_AT + HALF
    )
    return np.isfinite(points[..., 0]), mirror


def render_dish(renderer, density, **kw):
    """(shown, expected, on the mirror) per pixel: what the renderer shows of the cube, and the exact
    cap's."""
    cube = shapes.box((2 * HALF,) * 3)
    count = max(int(density * 6 * (2 * HALF) ** 2), 2000)
    src = S.source("cube", *cube, (0.9, 0.5, 0.05), count, S.translation(*CUBE_AT))
    inp = S.inputs(dish(), [(src, cube)], eye=EYE, target=TARGET, fov_deg=FOV_DEG, size=(SIZE, SIZE),
                   splat_px=2.0, background=(0.0, 0.0, 1.0), **kw)  # fmt: skip
    out = renderer.render(inp, aov=True)
    expected, mirror = dish_hits(inp.view_proj, inp.viewport)
    return np.isfinite(out["position"][..., 0]), expected, mirror


def frame(renderer, density):
    shown, expected, mirror = render_dish(renderer, density)
    holes = (expected & ~shown).sum() / expected.sum()
    spurious = (shown & mirror & ~expected).sum() / (mirror & ~expected).sum()
    return holes, spurious


def focal_px():
    return 0.5 * SIZE / np.tan(np.radians(0.5 * FOV_DEG))


def test_the_dish_asks_for_its_magnification():
    v, f, n = dish()
    density = needed_density(v, f, n, EYE, focal_px(), CUBE_AT - HALF, CUBE_AT + HALF, 2.0)
    assert density > 30 * 4650  # section 3.1's flat rule gives 4,650 points a unit^2 here (measured 60x)


def test_a_dish_with_an_object_at_its_focus_has_no_holes(path_renderer):
    v, f, n = dish()
    density = needed_density(v, f, n, EYE, focal_px(), CUBE_AT - HALF, CUBE_AT + HALF, 2.0)
    holes, spurious = frame(path_renderer, density)
    # Measured: compute 1.2 % / 0.9 %, vertex 0.8 % / 2.7 % (the issue asks for at most 2 % holes).
    assert holes <= 0.02, holes
    assert spurious <= 0.05, spurious


def test_multiple_projections_fill_pixels_of_the_dish(path_renderer):
    """Near the focus a camera's reflected rays cross, so a cube point can lie on one camera's rays two
    or three times (paper sec. 5.1). Some pixels only those further roots fill, and there the exact
    cap shows the cube too."""
    v, f, n = dish()
    density = needed_density(v, f, n, EYE, focal_px(), CUBE_AT - HALF, CUBE_AT + HALF, 2.0)
    shown = {mp: render_dish(path_renderer, density, multiple_projections=mp) for mp in (True, False)}
    expected = shown[True][1]
    only = shown[True][0] & ~shown[False][0]
    # Measured: compute 18 pixels, all on the cube's exact reflection, none lost; the vertex path 2
    # (its 2-px splats and hole filling cover most of the others already).
    assert only.sum() >= (10 if path_renderer.forward_path == "compute" else 1), only.sum()
    assert (only & expected).sum() >= 0.9 * only.sum()
    assert (shown[False][0] & ~shown[True][0]).sum() <= 0.1 * only.sum()


def test_the_flat_rule_leaves_the_dish_full_of_holes(gpu_info):
    """The mutation check of the test above: at section 3.1's density the vertex path's fixed splats
    leave most of the magnified cube empty (measured 81 %)."""
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    r = ReflectionRenderer(forward_path="vertex")
    holes, _ = frame(r, 4650.0)
    r.free()
    assert holes > 0.5, holes


@pytest.fixture
def dish_file(blank_file):
    """The dish and the cube as Blender objects, a camera looking down at them."""
    import bpy
    from blend_helpers import make_mesh

    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)
    v, f = shapes.bowl(RADIUS, 96, 32, OPENING_DEG)
    mirror = make_mesh("Dish", v, f, color=(0.9, 0.9, 0.9), metallic=1.0, roughness=0.02)
    mirror.data.polygons.foreach_set("use_smooth", [True] * len(mirror.data.polygons))
    mirror.data.update()
    make_mesh("Cube", *shapes.box((2 * HALF,) * 3), location=tuple(CUBE_AT), color=(0.9, 0.5, 0.05))
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.location, cam.data.lens = tuple(EYE), 110.0  # 18.6 degrees across 36 mm, FOV_DEG
    cam.rotation_euler = (0.08, 0.0, 0.0)
    bpy.context.scene.collection.objects.link(cam)
    bpy.context.scene.camera = cam
    bpy.context.view_layer.update()
    return bpy.context.scene


def cube_points(scene, monkeypatch, budget_mb):
    from c3rc_reflections.addon.blender import prefs
    from c3rc_reflections.addon.blender.scene_cache import SceneCache
    from c3rc_reflections.addon.blender.view_inputs import frame_inputs_for_camera

    monkeypatch.setattr(prefs, "current", lambda context=None: prefs.Prefs(gpu_budget_mb=budget_mb))
    inputs = frame_inputs_for_camera(scene, scene.camera, (256, 256), ["Dish"], ["Cube"], SceneCache())
    return len(inputs.sources[0].positions)


def test_the_automatic_density_follows_the_dishs_magnification(dish_file, monkeypatch):
    """Render, compare and the viewport (one build_inputs) sample the cube for the dish's magnification,
    not section 3.1's flat bound (2,000 points, the floor, here), and fit a small GPU budget instead of
    refusing the frame."""
    full = cube_points(dish_file, monkeypatch, 512.0)
    assert full > 30_000, full  # measured 105k
    small = cube_points(dish_file, monkeypatch, 2.0)  # half of 2 MiB holds about 21k points
    assert 2_000 < small <= 0.5 * 2 * 2**20 / 48, small
