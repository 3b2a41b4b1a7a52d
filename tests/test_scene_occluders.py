"""The scene's occluders as the headless commands read them (view_inputs.build_inputs): the diffuse
meshes in object space with their matrices, the reflectors as the reflectors' own world-space arrays.
A frame with them is the frame with every occluder's world-space copy: the same image and the same
position AOV (whose mask draws the reflectors again over the occluders' depths)."""

from dataclasses import replace

import bpy
import numpy as np
import pytest
from blend_helpers import build_example

from c3rc_reflections.addon.dev import shapes

pytestmark = pytest.mark.gpu


def test_scene_occluders_draw_as_their_world_space_copies(gpu_info, tmp_path):
    from c3rc_reflections.addon.blender.scene_cache import SceneCache
    from c3rc_reflections.addon.blender.view_inputs import frame_inputs_for_camera
    from c3rc_reflections.addon.cli.render import open_scene, parse_resolution, scene_camera
    from c3rc_reflections.addon.core.frame import Occluder
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer
    from c3rc_reflections.addon.ui import properties

    blend = build_example("chrome_torus", tmp_path)
    with properties.registered():
        open_scene(str(blend))
        scene = bpy.context.scene
        size = parse_resolution("160x120", scene)
        inputs = frame_inputs_for_camera(scene, scene_camera(None), size, None, None, SceneCache())
    placed = [o for o in inputs.occluders if o.matrix is not None]
    assert placed and all(not np.array_equal(o.to_world(), np.eye(4)) for o in placed)  # object space
    assert all(any(o.vertices is r.vertices for o in inputs.occluders) for r in inputs.reflectors)
    world = replace(inputs, occluders=[Occluder(o.world_vertices(), o.faces) for o in inputs.occluders])
    out = {}
    for name, inp in (("scene", inputs), ("world", world)):
        r = ReflectionRenderer()
        try:
            out[name] = r.render(inp, aov=True)
        finally:
            r.free()
    a, b = out["scene"], out["world"]
    assert np.isfinite(b["position"][..., 0]).sum() > 1000
    assert np.abs(a["image"] - b["image"]).max() < 2e-3
    assert np.array_equal(np.isfinite(a["position"][..., 0]), np.isfinite(b["position"][..., 0]))
    assert np.array_equal(a["self_reflection"], b["self_reflection"])


def test_a_textured_glossy_floors_backdrop_shows_its_image_and_its_layer(gpu_info, blank_file):
    """The glue (view_inputs.surface_look): a floor whose Base Color is a 2 x 2 image (red and blue
    texels), whose Specular IOR Level is 0.5 and which emits a little reaches the backdrop with that
    image and the same specular layer and emission as its points; the drawn floor shows both
    colours of the image."""
    from blend_helpers import make_mesh

    from c3rc_reflections.addon.blender.scene_cache import SceneCache
    from c3rc_reflections.addon.blender.view_inputs import frame_inputs_for_camera
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)
    quad = [(-3, -3, 0), (3, -3, 0), (3, 3, 0), (-3, 3, 0)]
    floor = make_mesh("Floor", quad, [(0, 1, 2, 3)], color=(0.5,) * 3)
    floor.data.uv_layers.new(name="UV")  # one quad: its corners span the image once
    image = bpy.data.images.new("Checker", 2, 2, float_buffer=True)
    red, blue = [0.8, 0.1, 0.1, 1.0], [0.1, 0.1, 0.8, 1.0]
    texels = np.array([red, blue, blue, red])
    image.pixels.foreach_set(texels.ravel().astype(np.float32))
    mat = floor.data.materials[0]
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    tex = mat.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image = image
    mat.node_tree.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    bsdf.inputs["Specular IOR Level"].default_value = 0.5
    bsdf.inputs["Emission Color"].default_value = (0.5, 0.5, 0.5, 1.0)  # grey and faint: the hues stay
    bsdf.inputs["Emission Strength"].default_value = 0.1
    v, f = shapes.uv_sphere(0.5, 24, 12)
    make_mesh("Mirror", v + [2.0, 2.0, 0.5], f, color=(0.9,) * 3, metallic=1.0, roughness=0.0)
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    bpy.context.scene.collection.objects.link(cam)
    cam.location, cam.rotation_euler = (0.0, -7.0, 5.0), (np.radians(55.0), 0.0, 0.0)
    bpy.context.scene.camera = cam
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 3.0
    bpy.context.scene.collection.objects.link(sun)
    bpy.context.view_layer.update()
    inputs = frame_inputs_for_camera(bpy.context.scene, cam, (96, 96), None, None, SceneCache())
    (look,) = [o.look for o in inputs.occluders if o.look is not None]
    src = next(s for s in inputs.sources if s.name == "Floor")
    assert look.textured and look.texture.shape == (2, 2, 4) and look.gloss == src.gloss is not None
    np.testing.assert_allclose(src.emission, (0.05, 0.05, 0.05))  # Emission Color x Strength
    assert tuple(look.emission) == tuple(src.emission)
    r = ReflectionRenderer()
    try:
        image_out = r.render(inputs, backdrop=True)["image"][..., :3]
    finally:
        r.free()
    reddish = (image_out[..., 0] > image_out[..., 2] + 0.2).sum()
    bluish = (image_out[..., 2] > image_out[..., 0] + 0.2).sum()
    assert reddish > 100 and bluish > 100, (reddish, bluish)  # the texels' centres, blended between
