"""Reading meshes out of Blender: orient()'s work is kept by mesh content, so the headless commands'
repeated reads of an unchanged scene skip it, and any edit is read afresh."""

import bpy
import numpy as np
from blend_helpers import make_mesh

from c3rc_reflections.addon.blender import scene_data
from c3rc_reflections.addon.dev import shapes


def _box(name, inside_out=False):
    v, f = shapes.box((1.0, 1.0, 1.0))
    f = np.asarray(f)
    return make_mesh(name, v, f[:, ::-1] if inside_out else f)


def test_an_unchanged_mesh_is_oriented_once(blank_file):
    box = _box("Box")
    first = scene_data.read_mesh(box, bpy.context.evaluated_depsgraph_get())
    again = scene_data.read_mesh(box, bpy.context.evaluated_depsgraph_get())
    assert again.faces is first.faces  # the kept orientation, not a second orient()
    assert not again.faces.flags.writeable  # shared between reads: nobody may change it in place
    assert np.array_equal(again.vertices, first.vertices)


def test_an_edited_mesh_is_oriented_again(blank_file):
    box = _box("Box")
    before = scene_data.read_mesh(box, bpy.context.evaluated_depsgraph_get())
    box.data.vertices[0].co.x += 0.25  # an edit: new content, new key
    box.data.update()
    after = scene_data.read_mesh(box, bpy.context.evaluated_depsgraph_get())
    assert after.faces is not before.faces
    assert not np.array_equal(after.vertices, before.vertices)


def test_the_same_box_wound_inside_out_still_faces_out(blank_file):
    """Two meshes with the same positions but opposite windings have different keys: each is wound
    outwards by its own orient()."""
    out = scene_data.read_mesh(_box("Out"), bpy.context.evaluated_depsgraph_get())
    inv = scene_data.read_mesh(_box("In", inside_out=True), bpy.context.evaluated_depsgraph_get())
    assert inv.faces is not out.faces

    def volume(m):
        p = m.vertices[m.faces]
        return np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0

    assert volume(out) > 0.9 and volume(inv) > 0.9  # outward winding: positive signed volume


def test_the_frame_takes_cycles_glossy_bounce_limit(blank_file):
    import math

    from c3rc_reflections.addon.blender.scene_cache import SceneCache
    from c3rc_reflections.addon.blender.view_inputs import frame_inputs_for_camera

    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)
    make_mesh("Mirror", *shapes.uv_sphere(1.0, 24, 12), color=(0.9, 0.9, 0.9), metallic=1.0, roughness=0.0)
    make_mesh("Cube", *shapes.box((0.4, 0.4, 0.4)), location=(1.8, 1.5, -0.6), color=(0.8, 0.2, 0.1))
    sc = bpy.context.scene
    cam = bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam"))
    cam.location, cam.rotation_euler = (0.0, -5.0, 0.0), (math.radians(90), 0.0, 0.0)
    sc.collection.objects.link(cam)
    bpy.context.view_layer.update()

    def limit() -> int:
        return frame_inputs_for_camera(sc, cam, (32, 32), ["Mirror"], ["Cube"], SceneCache()).glossy_bounces

    sc.cycles.glossy_bounces, sc.cycles.max_bounces = 7, 12
    assert limit() == 7
    sc.cycles.max_bounces = 3  # the total limit caps the glossy one, as in Cycles
    assert limit() == 3
