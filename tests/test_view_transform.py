"""Colour as Blender shows it: the scene's view transform as a table (core/view_lut.py), checked
against Cycles renders and the sRGB curve, and applied by the GPU composite."""

import numpy as np
import pytest
import scenes_numpy as S
from blend_helpers import make_mesh

from c3rc_reflections.addon.core import view_lut as L
from c3rc_reflections.addon.core.color import linear_to_srgb
from c3rc_reflections.addon.dev import shapes


def test_the_table_layout_round_trips_and_encodes_in_stops():
    img = L.as_image(8)
    assert img.shape == (8, 64, 3)
    assert np.array_equal(L.from_image(img, 8), L.grid(8))
    assert L.encode(np.array([2.0**L.LOG2_MIN, 2.0**L.LOG2_MAX, 1e9, 0.0])).tolist() == [0.0, 1.0, 1.0, 0.0]
    with pytest.raises(ValueError, match="view table"):
        L.from_image(np.zeros((8, 63, 3)), 8)


def test_a_table_of_the_srgb_curve_reproduces_it():
    lut = np.clip(linear_to_srgb(L.grid()), 0.0, 1.0)
    x = np.random.default_rng(0).uniform(0.0, 0.9, (5000, 3)) ** 2
    assert np.abs(L.apply(lut, x) - linear_to_srgb(x)).max() < 1.0 / 255
    assert np.all(L.apply(lut, np.zeros((1, 3))) == 0.0)  # black stays black below the grid


def _emissive_patch_display(scene, strength, color=(0.8, 0.5, 0.2)):
    """The display value Cycles gives a flat emissive patch filling the frame, saved as Blender does."""
    import tempfile
    from pathlib import Path

    import bpy

    for o in list(scene.objects):  # the factory file's cube, lamp and camera
        bpy.data.objects.remove(o)
    v, f = shapes.plane(4.0, 1)
    obj = make_mesh("patch", v, f)
    mat = bpy.data.materials.new("emit")
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    em, out = nt.nodes.new("ShaderNodeEmission"), nt.nodes.new("ShaderNodeOutputMaterial")
    em.inputs["Color"].default_value = (*color, 1.0)
    em.inputs["Strength"].default_value = strength
    nt.links.new(em.outputs[0], out.inputs["Surface"])
    obj.data.materials.append(mat)
    cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
    scene.collection.objects.link(cam)
    cam.location = (0.0, 0.0, 3.0)
    scene.camera = cam
    scene.render.engine = "CYCLES"
    scene.cycles.samples = 1
    scene.cycles.device = "CPU"
    scene.render.resolution_x = scene.render.resolution_y = 8
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_depth = "16"
    bpy.ops.render.render()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "r.png"
        bpy.data.images["Render Result"].save_render(str(path), scene=scene)
        img = bpy.data.images.load(str(path))
        img.colorspace_settings.name = "Non-Color"
        px = np.empty(8 * 8 * 4, np.float32)
        img.pixels.foreach_get(px)
        bpy.data.images.remove(img)
    for o in (obj, cam):
        bpy.data.objects.remove(o)
    return px.reshape(8, 8, 4)[4, 4, :3], np.asarray(color) * strength


@pytest.mark.cycles
@pytest.mark.parametrize(
    ("view", "exposure", "gamma"),
    [("AgX", 0.0, 1.0), ("Filmic", 0.0, 1.0), ("AgX", 1.5, 0.8), ("Standard", -1.0, 1.0)],
)
def test_the_table_matches_a_cycles_render_of_an_emissive_patch(blank_file, view, exposure, gamma):
    from c3rc_reflections.addon.blender.view_transform import scene_lut

    scene = blank_file.scene
    scene.world = None
    scene.view_settings.view_transform = view
    scene.view_settings.exposure, scene.view_settings.gamma = exposure, gamma
    lut = scene_lut(scene)
    assert lut is not None
    for strength in (0.02, 0.3, 1.0, 6.0):
        shown, linear = _emissive_patch_display(scene, strength)
        assert np.abs(L.apply(lut, linear) - shown).max() < 1.5 / 255, (view, strength)


def test_plain_srgb_needs_no_table(blank_file):
    from c3rc_reflections.addon.blender.view_transform import scene_lut

    scene = blank_file.scene
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    assert scene_lut(scene) is None
    scene.view_settings.view_transform = "AgX"
    assert scene_lut(scene) is not None


@pytest.mark.gpu
@pytest.mark.parametrize("view", ["AgX", "Filmic"])
def test_the_composite_shows_the_mirror_through_the_scenes_transform(blank_file, gpu_info, view):
    from c3rc_reflections.addon.blender.view_transform import scene_lut
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    blank_file.scene.view_settings.view_transform = view
    lut = scene_lut(blank_file.scene)
    sky = (0.6, 1.4, 3.0)  # beyond 1: a view transform's shoulder, not a clip
    box = shapes.box((0.2, 0.2, 0.2))
    src = S.source("box", *box, (0.5, 0.5, 0.5), 2000, S.translation(0.0, 30.0, 0.0))
    inp = S.inputs(S.sphere_reflector(), [(src, box)], eye=(0, -4, 0.5), target=(0, 0, 0), size=(64, 64),
                   background=sky, view_lut=lut, self_reflection=False)  # fmt: skip
    r = ReflectionRenderer(forward_path="vertex")
    out = r.render(inp)
    r.free()
    centre = out["image"][30:34, 30:34, :3].reshape(-1, 3)  # the mirror's middle faces the eye: F = 1
    want = L.apply(lut, np.asarray(sky))
    assert np.abs(centre - want).max() < 1.5 / 255, (centre[0], want)
    assert np.abs(want - np.clip(linear_to_srgb(np.asarray(sky)), 0, 1)).max() > 0.05  # not Standard
    corner = out["image"][1, 1, :3]  # the backdrop: the world colour through the same transform
    assert np.abs(corner - want).max() < 1.5 / 255


def test_the_viewport_bakes_the_table_on_its_timer_not_in_its_draw(blank_file):
    """A draw callback may not create the image the bake saves: the viewport's inputs queue the bake
    and draw plain sRGB until the job has run, then carry the table."""
    import bpy

    from c3rc_reflections.addon.blender import view_inputs
    from c3rc_reflections.addon.blender.scene_cache import SceneCache
    from c3rc_reflections.addon.blender.view_transform import ViewTableJob, cached_lut, scene_lut
    from c3rc_reflections.addon.core.views import look_at, perspective

    scene = blank_file.scene
    scene.view_settings.view_transform = "Filmic"
    scene.view_settings.exposure = 0.37  # settings no earlier test baked
    assert cached_lut(scene) == (False, None)
    v, f = shapes.uv_sphere(1.0, 32, 16)
    make_mesh("Mirror", v, f, color=(0.9, 0.9, 0.9), metallic=1.0, roughness=0.05)
    make_mesh("Box", *shapes.box((0.5, 0.5, 0.5)), location=(1.5, 0.0, 0.0), color=(0.2, 0.8, 0.2))
    bpy.context.evaluated_depsgraph_get()
    jobs, cache = [], SceneCache()
    view, proj = look_at((0.0, -5.0, 1.0), (0.0, 0.0, 0.0)), perspective(0.8, 1.0, 0.1, 100.0)

    def inputs():
        return view_inputs.build_inputs(
            scene, bpy.context.view_layer, view, proj, (64, 64), cache, defer=jobs.append
        )

    assert inputs().view_lut is None
    tables = [j for j in jobs if isinstance(j, ViewTableJob)]
    assert len(tables) >= 1
    for job in tables:
        assert job.step()
    assert np.array_equal(inputs().view_lut, scene_lut(scene))
