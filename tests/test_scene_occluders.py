"""The scene's occluders as the headless commands read them (view_inputs.build_inputs): the diffuse
meshes in object space with their matrices, the reflectors as the reflectors' own world-space arrays.
A frame with them is the frame with every occluder's world-space copy: the same image and the same
position AOV (whose mask draws the reflectors again over the occluders' depths)."""

from dataclasses import replace

import bpy
import numpy as np
import pytest
from blend_helpers import build_example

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
