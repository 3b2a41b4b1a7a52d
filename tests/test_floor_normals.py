"""Sampled points carry the normals Blender shades with: a flat floor's points face up everywhere.

A large box floor under a sphere mirror lost most of its far reflection: its 8 shared vertices have
averaged (diagonal) normals, the points interpolated them, tilted away from the mirror, and the
forward phase culled them as facing away. Points now carry Blender's corner (split) normals.
"""

import bpy
import numpy as np
import pytest
from blend_helpers import make_mesh

from c3rc_reflections.addon.blender.scene_cache import SceneCache
from c3rc_reflections.addon.blender.scene_data import read_mesh
from c3rc_reflections.addon.blender.view_inputs import build_inputs
from c3rc_reflections.addon.core.views import look_at, perspective
from c3rc_reflections.addon.dev import shapes
from c3rc_reflections.addon.dev.splat import reference_projections, splat


@pytest.fixture
def floor_scene(blank_file):
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)
    floor = make_mesh("Floor", *shapes.box((30.0, 30.0, 0.2)), location=(0, 0, -0.1), color=(0.5, 0.5, 0.5))
    sv, sf = shapes.uv_sphere(1.0, 64, 32, center=(0.0, 0.0, 1.0))
    sphere = make_mesh("Sphere", sv, sf, color=(0.9, 0.9, 0.9), metallic=1.0, roughness=0.02)
    sphere.data.polygons.foreach_set("use_smooth", [True] * len(sphere.data.polygons))
    sphere.data.update()
    return floor, sphere


def test_flat_faces_give_their_face_normal(floor_scene):
    floor, _ = floor_scene
    mesh = read_mesh(floor, bpy.context.evaluated_depsgraph_get())
    assert len(mesh.vertices) == 8  # shared corners: their vertex normals are diagonal
    src = SceneCache().source(mesh, density=2.0, leaf_size=64)
    top = src.positions[:, 2] > 0.1 - 1e-6  # on the top face, not the sides
    assert top.sum() > 500
    assert np.allclose(src.normals[top], [0.0, 0.0, 1.0], atol=1e-6)


@pytest.mark.gpu
@pytest.mark.parametrize("path", ["vertex", "compute"])
def test_the_far_floor_shows_in_the_sphere(floor_scene, gpu_info, path):
    from c3rc_reflections.addon.gpu.compute_forward import supported
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    if path == "compute" and not supported():
        pytest.skip("the compute path needs Blender 5.0 or newer")
    size = (160, 160)
    view = look_at((0.0, -5.0, 2.2), (0.0, 0.0, 0.9))
    proj = perspective(np.radians(40.0), 1.0, 0.1, 100.0)
    scene = bpy.context.scene
    inp = build_inputs(scene, bpy.context.view_layer, view, proj, size, SceneCache(), ["Sphere"], ["Floor"])
    renderer = ReflectionRenderer(forward_path=path)
    out = renderer.render(inp, aov=True)
    plan, _ = renderer.plan(inp)
    ref = reference_projections(
        plan, [(s.tree, s.drawable()[0], s.matrix_world) for s in inp.sources], inp.eye
    )
    expected = splat(ref["P"], ref["B"], inp.view_proj, inp.viewport)
    # Pixels whose nearest reference point is on the floor's top face (it faces the mirror).
    top = (
        np.isfinite(expected[..., 0])
        & (expected[..., 2] > -1e-3)
        & (np.abs(expected[..., :2]) < 14.9).all(-1)
    )
    far = top & (np.linalg.norm(expected[..., :2], axis=-1) > 2.5)
    assert far.sum() > 100
    shown = np.isfinite(out["position"][..., 0])
    # The reference draws 2-px squares like the vertex path; the compute path's splats do not grow
    # past the surface, so along the floor's reflected horizon it shows fewer (measured 94 / 91 %).
    bar = 0.95 if path == "vertex" else 0.9
    assert (shown & top).sum() >= bar * top.sum()  # 69 % before the fix
    assert (shown & far).sum() >= bar * far.sum()
    renderer.free()
