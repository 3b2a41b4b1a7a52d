"""The construction-ray debug view follows the mouse: pixel rays, triangle picking, one C3RC drawn."""

import numpy as np

from c3rc_reflections.addon.core.frame import FrameInputs, Reflector
from c3rc_reflections.addon.core.views import look_at, perspective, to_pixels
from c3rc_reflections.addon.dev import shapes
from c3rc_reflections.addon.ui import debug_draw

VIEW = look_at((0.0, -4.0, 3.0), (0.0, 0.0, 0.0))
PROJ = perspective(np.radians(45.0), 1.5, 0.1, 100.0)
SIZE = (150, 100)


def plane_inputs():
    v, f = shapes.plane(4.0, 4)
    refl = Reflector("Mirror", v, f, np.tile([0.0, 0.0, 1.0], (len(v), 1)))
    return FrameInputs(VIEW, PROJ, SIZE, [refl], [])


def test_pixel_ray_passes_through_the_point_shown_at_that_pixel():
    point = np.array([0.7, 0.4, 0.2])
    px = to_pixels(point[None], PROJ @ VIEW, SIZE)[0]  # y down from the top
    origin, direction = debug_draw.pixel_ray(PROJ @ VIEW, SIZE, px[0], SIZE[1] - px[1])  # y up, as Blender
    along = np.dot(point - origin, direction)
    assert np.linalg.norm(origin + along * direction - point) < 1e-9


def test_pick_triangle_finds_the_face_under_the_mouse():
    inputs = plane_inputs()
    v, f = inputs.reflectors[0].vertices, inputs.reflectors[0].faces
    centres = v[f].mean(axis=1)
    px = to_pixels(centres, inputs.view_proj, SIZE)
    for k in (0, 7, len(f) - 1):
        o, d = debug_draw.pixel_ray(inputs.view_proj, SIZE, px[k, 0], SIZE[1] - px[k, 1])
        assert debug_draw.pick_triangle(inputs.reflectors, o, d) == (0, k)
    o, d = debug_draw.pixel_ray(inputs.view_proj, SIZE, 1.0, SIZE[1] - 1.0)  # the sky above the mirror
    assert debug_draw.pick_triangle(inputs.reflectors, o, d) is None


class _Region:
    def __init__(self, pointer):
        self.pointer = pointer

    def as_pointer(self):
        return self.pointer


class _Context:
    def __init__(self, region):
        self.region = region
        self.selected_objects = []
        self.active_object = None


def test_hovered_triangle_only_in_the_region_under_the_mouse():
    inputs = plane_inputs()
    v, f = inputs.reflectors[0].vertices, inputs.reflectors[0].faces
    px = to_pixels(v[f[5]].mean(axis=0)[None], inputs.view_proj, SIZE)[0]
    try:
        debug_draw.set_hover((1234, int(px[0]), int(SIZE[1] - px[1])))
        assert debug_draw.hovered_triangle(_Context(_Region(1234)), inputs) == (0, 5)
        assert debug_draw.hovered_triangle(_Context(_Region(999)), inputs) is None  # another viewport
    finally:
        debug_draw.set_hover(None)
    pos, col = debug_draw.construction_rays(inputs.reflectors, inputs.eye, 1.0, [np.array([5])])
    assert pos.shape == (12, 3)  # one triangle: three edges and three rays, two ends each
    np.testing.assert_allclose(pos[:6:2], v[f[5]], atol=1e-12)  # the edges start at its vertices


def test_tracker_records_mouse_moves_and_ends_with_the_view(addon):
    from types import SimpleNamespace

    from c3rc_reflections.operators.hover import C3RC_OT_track_hover

    redraws = []
    area = SimpleNamespace(type="VIEW_3D", tag_redraw=lambda: redraws.append(1))
    ctx = SimpleNamespace(scene=SimpleNamespace(c3rc=SimpleNamespace(debug_rays=True)), area=area,
                          region=_Region(42))  # fmt: skip
    move = SimpleNamespace(type="MOUSEMOVE", mouse_region_x=10, mouse_region_y=20)
    try:
        assert C3RC_OT_track_hover.modal(None, ctx, move) == {"PASS_THROUGH"}
        assert debug_draw.hover() == (42, 10, 20) and redraws
        ctx.scene.c3rc.debug_rays = False
        assert C3RC_OT_track_hover.modal(None, ctx, move) == {"FINISHED"}
        assert debug_draw.hover() is None and not debug_draw.hover_tracking()
    finally:
        debug_draw.set_hover(None)
