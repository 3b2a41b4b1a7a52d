"""The POST_VIEW draw handler draws reflections into the viewport's framebuffer (headless)."""

import bpy
import numpy as np
import pytest
from mathutils import Matrix

from c3rc_reflections.addon.core import shapes
from c3rc_reflections.addon.core.views import look_at, to_pixels

pytestmark = pytest.mark.gpu


def _object(name, verts, faces, color, metallic, roughness, location=(0, 0, 0)):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(verts.tolist(), [], faces.tolist())
    mat = bpy.data.materials.new(name)
    mat.diffuse_color = (*color, 1.0)
    mat.metallic, mat.roughness = metallic, roughness
    if mat.node_tree is not None:
        bsdf = mat.node_tree.nodes.get("Principled BSDF")
        if bsdf is not None:
            bsdf.inputs["Base Color"].default_value = (*color, 1.0)
            bsdf.inputs["Metallic"].default_value = metallic
            bsdf.inputs["Roughness"].default_value = roughness
    mesh.materials.append(mat)
    obj = bpy.data.objects.new(name, mesh)
    obj.location = location
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _draw(context, area, region, space, with_overlay):
    """draw_view3d into an offscreen, then (optionally) the add-on's callback over it, as Blender does."""
    import gpu

    from c3rc_reflections.addon import viewport
    from c3rc_reflections.addon.gpu_util import read_pixels

    rv3d = space.region_3d
    w, h = region.width, region.height
    off = gpu.types.GPUOffScreen(w, h)
    try:
        off.draw_view3d(
            context.scene, context.view_layer, space, region, rv3d.view_matrix, rv3d.window_matrix
        )
        with off.bind():
            if with_overlay:
                with context.temp_override(area=area, region=region, space_data=space):
                    viewport.draw_callback()
            return read_pixels(gpu.state.active_framebuffer_get(), w, h)[::-1]
    finally:
        off.free()


def test_draw_handler_draws_the_reflection_into_the_viewport(addon, gpu_info):
    from c3rc_reflections.addon import viewport

    context = bpy.context
    bpy.data.objects.remove(bpy.data.objects["Cube"])
    pv, pf = shapes.plane(6.0, 4)
    _object("Mirror", pv, pf, (0.9, 0.9, 0.9), metallic=1.0, roughness=0.02)
    bv, bf = shapes.box((0.8, 0.8, 0.8))
    _object("Box", bv, bf, (0.05, 0.1, 0.9), metallic=0.0, roughness=0.6, location=(0, 0.6, 0.8))
    context.scene.c3rc.enabled = True
    context.scene.c3rc.density = 20000.0

    area = next(a for a in context.screen.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    space = area.spaces.active
    space.overlay.show_overlays = False
    view = look_at((0.0, -5.0, 2.5), (0.0, 0.4, 0.2))
    space.region_3d.view_matrix = Matrix(view.tolist())

    before = _draw(context, area, region, space, with_overlay=False)
    after = _draw(context, area, region, space, with_overlay=True)
    assert viewport.last_error() is None
    assert viewport.last_stats()["cameras"] > 0

    changed = np.any(np.abs(after[..., :3] - before[..., :3]) > 2 / 255, axis=-1)
    blue = (after[..., 2] > after[..., 0] + 0.2) & changed
    assert blue.sum() > 200  # the box's reflection appeared on the mirror
    # And it sits inside the screen bounds of the box's mirror image (the box mirrored in z = 0).
    proj = np.array(space.region_3d.window_matrix) @ np.array(space.region_3d.view_matrix)
    corners = (bv + [0.0, 0.6, 0.8]) * [1, 1, -1]
    px = to_pixels(corners, proj, (region.width, region.height))
    rows, cols = np.nonzero(blue)
    assert px[:, 0].min() - 2 <= cols.min() and cols.max() <= px[:, 0].max() + 2
    assert px[:, 1].min() - 2 <= rows.min() and rows.max() <= px[:, 1].max() + 2
    assert (cols.max() - cols.min()) > 0.5 * (px[:, 0].max() - px[:, 0].min())
