"""The sidebar panel, tooltips and units, preferences, the draw callback's one-message error path, and the
debug views.

Headless Blender has no real ``UILayout`` (layouts exist only while a region is being drawn), so the
panels' ``draw`` is called with a recording stand-in for ``self.layout`` inside a ``temp_override`` of the
default screen's VIEW_3D area. The recorder is strict where it can be: every ``prop`` must name a real
property of its data, every ``operator`` a registered operator, every property set on an operator button
must exist on that operator (enum values must be valid items), and every icon must be one Blender knows.
"""

import types

import bpy
import numpy as np
import pytest
from blend_helpers import make_mesh

from c3rc_reflections.addon.blender import runtime
from c3rc_reflections.addon.core.kdtree import build_kdtree
from c3rc_reflections.addon.dev import shapes
from c3rc_reflections.addon.ui import debug_draw, preferences, properties, viewport
from c3rc_reflections.addon.ui import panels as ui

ICONS = set(bpy.types.UILayout.bl_rna.functions["label"].parameters["icon"].enum_items.keys())
FLAGS = {"alert", "active", "enabled", "scale_x", "scale_y", "use_property_split", "use_property_decorate"}


class OpButton:
    def __init__(self, idname, rna, log):
        object.__setattr__(self, "_rna", rna)
        object.__setattr__(self, "_entry", {"idname": idname, "props": {}})
        log.append(("operator", self._entry))

    def __setattr__(self, name, value):
        prop = self._rna.properties.get(name)
        assert prop is not None, f"{self._entry['idname']} has no property {name!r}"
        if prop.type == "ENUM":
            assert value in prop.enum_items.keys(), f"{value!r} is not an item of {name}"
        self._entry["props"][name] = value


class Recorder:
    """A stand-in for bpy.types.UILayout that records and checks what a panel draws."""

    def __init__(self, log):
        object.__setattr__(self, "log", log)

    def __setattr__(self, name, value):
        assert name in FLAGS, f"UILayout has no settable {name!r} here"
        object.__setattr__(self, name, value)

    def _child(self, *args, **kwargs):
        return Recorder(self.log)

    row = column = box = split = grid_flow = column_flow = _child

    def separator(self, **kwargs):
        pass

    def label(self, text="", icon="NONE", **kwargs):
        assert icon in ICONS, f"unknown icon {icon!r}"
        self.log.append(("label", text))

    def prop(self, data, prop, icon="NONE", **kwargs):
        assert prop in data.bl_rna.properties.keys(), f"{type(data).__name__} has no property {prop!r}"
        assert icon in ICONS, f"unknown icon {icon!r}"
        self.log.append(("prop", prop))

    def operator(self, idname, icon="NONE", **kwargs):
        assert icon in ICONS, f"unknown icon {icon!r}"
        module, name = idname.split(".")
        op = getattr(getattr(bpy.ops, module), name)
        rna = op.get_rna_type()  # raises for an operator that is not registered
        return OpButton(idname, rna, self.log)


def view3d_override():
    area = next(a for a in bpy.context.screen.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    return bpy.context.temp_override(area=area, region=region, space_data=area.spaces.active)


def draw_panels():
    """Draw every C3RC panel as the sidebar would; returns the recorded calls."""
    log = []
    with view3d_override():
        context = bpy.context
        assert context.area.type == "VIEW_3D"
        for panel in ui.CLASSES:
            assert panel.bl_space_type == "VIEW_3D" and panel.bl_region_type == "UI"
            assert panel.bl_category == "C3RC"
            assert panel.poll(context)
            panel.draw(types.SimpleNamespace(layout=Recorder(log)), context)
    return log


def labels(log):
    return [text for kind, text in log if kind == "label"]


def operators(log):
    return [
        (e["idname"], e["props"].get("role"), e["props"].get("name")) for kind, e in log if kind == "operator"
    ]


def test_panel_is_registered_in_the_sidebar_tab(addon):
    assert bpy.types.C3RC_PT_main.bl_category == "C3RC"
    for panel in ui.CLASSES[1:]:
        assert panel.bl_parent_id == "C3RC_PT_main"


def test_panel_draws_on_the_first_click_scene(addon):
    log = draw_panels()
    ops = operators(log)
    assert ("c3rc.toggle", None, None) in ops
    for role in ("REFLECTOR", "DIFFUSE"):
        assert ("c3rc.add_selection", role, None) in ops
        assert ("c3rc.remove_selection", role, "") in ops
    assert ("c3rc.resample", None, None) in ops
    props = {p for kind, p in log if kind == "prop"}
    assert {"density", "leaf_size", "splat_size", "multiple_projections", "background"} <= props
    assert {"debug_rays", "debug_ray_length", "debug_leaves", "debug_heatmap", "role"} <= props
    text = labels(log)
    assert "Reflectors (0)" in text and "Diffuse Sources (1)" in text  # the factory Cube is diffuse
    assert "No frame drawn yet" in text
    assert not any("C3RC reflections turned off" in t for t in text)


def test_panel_lists_objects_shows_stats_and_custom_background(addon, monkeypatch):
    pv, pf = shapes.plane(4.0, 2)
    make_mesh("Mirror", pv, pf).c3rc.role = "REFLECTOR"
    scene = bpy.context.scene
    scene.c3rc.background = "COLOR"
    stats = {
        "times_ms": {"construction": 1.25, "culling": 2.5, "upload": 0.5, "cpu_plan": 3.75, "total": 9.0},
        "cameras": 1234,
        "candidate_pairs": 5678,
        "points": 24000,
        "fps": 12.5,
        "valid_ratio": 0.2,
        "skipped": {"backfacing": 3, "off_screen": 0},
        "representatives": 321,
        "represented_points": 9_876,
    }
    monkeypatch.setattr(viewport, "last_stats", lambda: stats)
    log = draw_panels()
    text = labels(log)
    assert "Reflectors (1)" in text and "Mirror" in text and "Cube (auto)" in text
    assert ("c3rc.remove_selection", "REFLECTOR", "Mirror") in operators(log)
    assert ("c3rc.remove_selection", "DIFFUSE", "Cube") in operators(log)
    assert "background_color" in {p for kind, p in log if kind == "prop"}
    rows = dict(ui.stats_lines(stats))
    assert rows["Construction"] == "1.2 ms" and rows["Total"] == "9.0 ms"
    assert rows["Frames per Second"] == "12.5" and rows["Cameras"] == "1,234"
    assert rows["Candidate Pairs"] == "5,678" and rows["Valid Ratio"] == "20 %"
    assert rows["Points"] == "24,000" and rows["Skipped"] == "backfacing 3"
    assert rows["LOD Splats"] == "321 for 9,876 points"
    assert "level_of_detail" in {p for kind, p in log if kind == "prop"}
    for label, value in rows.items():
        assert label in text and value in text
    unmeasured = ui.stats_lines({"cameras": 1})
    assert [label for label, _ in unmeasured].count("Valid Ratio") == 1
    assert "LOD Splats" not in dict(unmeasured)  # no level of detail used: no line
    assert dict(unmeasured)["Valid Ratio"] == "not measured"


def every_property(rna):
    return [p for p in rna.properties if p.identifier not in {"rna_type", "name"}]


def test_every_property_has_a_tooltip_and_units(addon):
    groups = [properties.C3RC_PG_scene, properties.C3RC_PG_object, preferences.C3RC_AP_preferences]
    rnas = [g.bl_rna for g in groups]
    rnas += [
        getattr(bpy.ops.c3rc, n).get_rna_type() for n in ("set_role", "add_selection", "remove_selection")
    ]
    rnas += [getattr(bpy.ops.c3rc, n).get_rna_type() for n in ("reset_error", "resample", "report_error")]
    for rna in rnas:
        for prop in every_property(rna):
            if prop.identifier == "bl_idname":
                continue
            assert prop.description.strip(), f"{rna.identifier}.{prop.identifier} has no tooltip"
            if prop.type == "ENUM":
                for item in prop.enum_items:
                    assert item.description.strip(), f"{rna.identifier}.{prop.identifier}: {item.identifier}"
    scene = properties.C3RC_PG_scene.bl_rna.properties
    assert scene["splat_size"].subtype == "PIXEL"
    assert scene["background_color"].subtype == "COLOR"
    assert scene["debug_ray_length"].subtype == "DISTANCE" and scene["debug_ray_length"].unit == "LENGTH"
    for op in ("toggle", "add_selection", "remove_selection", "set_role"):
        assert "UNDO" in getattr(bpy.types, f"C3RC_OT_{op}").bl_options


def test_preferences_are_the_addon_package_and_apply(blank_file):
    import addon_utils

    assert preferences.C3RC_AP_preferences.bl_idname == "c3rc_reflections"
    addon_utils.enable("c3rc_reflections", default_set=True)
    try:
        prefs = bpy.context.preferences.addons["c3rc_reflections"].preferences
        assert preferences.current() == preferences.Prefs()
        prefs.gpu_budget_mb = 64.0
        prefs.default_density = 321.0
        prefs.debug_logging = True
        assert preferences.current() == preferences.Prefs(64.0, 321.0, True)
        scene = bpy.context.scene
        scene.c3rc.enabled = True  # the first time a scene turns on, it takes the default density
        assert scene.c3rc.density == pytest.approx(321.0) and scene.c3rc.initialized
        scene.c3rc.enabled = False
        scene.c3rc.density = 5.0
        scene.c3rc.enabled = True
        assert scene.c3rc.density == pytest.approx(5.0), "only the first time"
    finally:
        addon_utils.disable("c3rc_reflections", default_set=True)
    assert preferences.current() == preferences.Prefs()


def test_draw_callback_error_turns_off_once_with_one_message(addon, monkeypatch):
    calls = []

    def broken(*args, **kwargs):
        calls.append(1)
        raise RuntimeError("kaputt")

    monkeypatch.setattr(viewport, "build_inputs", broken)
    scene = bpy.context.scene
    scene.c3rc.enabled = True
    with view3d_override():
        viewport.draw_callback()
        viewport.draw_callback()  # the next frame does not try again, nor report again
    assert len(calls) == 1
    assert viewport.last_error() == "RuntimeError: kaputt"
    assert runtime.get().reports == 1
    assert bpy.app.timers.is_registered(viewport._disable_overlay)
    assert scene.c3rc.enabled, "ID data is not written from inside a draw callback"
    viewport._disable_overlay()  # the timer, run by hand
    bpy.app.timers.unregister(viewport._disable_overlay)
    assert not scene.c3rc.enabled
    text = labels(draw_panels())
    assert sum("RuntimeError: kaputt" in t for t in text) == 1, text
    assert "c3rc.reset_error" in {op for op, _r, _n in operators(draw_panels())}


def test_user_errors_read_as_plain_messages(addon):
    scene = bpy.context.scene
    bpy.data.objects["Cube"].c3rc.role = "DIFFUSE"
    scene.c3rc.enabled = True  # set directly (scripts can): no reflector in the scene
    with view3d_override():
        viewport.draw_callback()
    assert viewport.last_error().startswith("no reflector: give a mesh a metallic")
    viewport.reset()


def test_construction_rays_reflect_the_eye_ray_at_each_vertex():
    tri = types.SimpleNamespace(
        name="T",
        vertices=np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]),
        faces=np.array([[0, 1, 2]]),
        normals=np.tile([0.0, 0.0, 1.0], (3, 1)),
    )
    eye = np.array([0.2, 0.2, 2.0])
    pos, col = debug_draw.construction_rays([tri], eye, length=1.0)
    assert pos.shape == (12, 3) and col.shape == (12, 4)  # 3 edges and 3 rays, 2 ends each
    rays = pos[6:].reshape(3, 2, 3)
    for j in range(3):
        incoming = tri.vertices[j] - eye
        expected = incoming * [1, 1, -1] / np.linalg.norm(incoming)  # a mirror in z = 0
        assert np.allclose(rays[j, 0], tri.vertices[j])
        assert np.allclose(rays[j, 1] - rays[j, 0], expected)
    assert np.allclose(col[6:], debug_draw.RAY_COLOR) and np.allclose(col[:6], debug_draw.TRIANGLE_COLOR)


def test_leaf_boxes_and_heat_map_geometry():
    pts = np.random.default_rng(1).random((500, 3))
    tree = build_kdtree(pts, leaf_size=32)
    m = np.eye(4)
    m[:3, 3] = (10.0, 0.0, 0.0)
    src = types.SimpleNamespace(tree=tree, matrix_world=m)
    pos, col = debug_draw.leaf_boxes([src])
    assert pos.shape == (24 * len(tree.leaves), 3)
    assert pos[:, 0].min() >= 10.0 - 1e-9 and pos[:, 0].max() <= 11.0 + 1e-9
    counts = np.array([0.0, 1.0, 100.0])
    colors = debug_draw.heat_colors(counts)
    assert np.allclose(colors[0], debug_draw.NONE_COLOR)
    assert colors[2][0] > 0.99 and colors[2][2] < 0.01  # the most: red
    assert colors[1][2] > colors[2][2]  # fewer: bluer
    pairs = types.SimpleNamespace(cam=np.array([1, 2, 2]), count=np.array([1, 50, 50]), n_pairs=3)
    plan = types.SimpleNamespace(cams=types.SimpleNamespace(count=3, v=np.zeros((3, 3, 3))), sources=[pairs])
    assert debug_draw.candidates_per_camera(plan).tolist() == counts.tolist()
    tris, tcol = debug_draw.heat_map(plan)
    assert tris.shape == (9, 3) and tcol.shape == (9, 4)


@pytest.mark.gpu
def test_debug_views_draw_in_the_viewport(addon, gpu_info):
    import gpu

    from c3rc_reflections import gpu_shaders
    from c3rc_reflections.addon.gpu.targets import read_pixels

    pv, pf = shapes.plane(6.0, 4)
    mirror = make_mesh("Mirror", pv, pf, location=(0, 0, -1.5))
    mirror.c3rc.role = "REFLECTOR"
    bpy.data.objects["Cube"].c3rc.role = "DIFFUSE"
    scene = bpy.context.scene
    scene.c3rc.density = 2000.0
    scene.c3rc.enabled = True
    scene.c3rc.debug_rays = scene.c3rc.debug_leaves = scene.c3rc.debug_heatmap = True
    bpy.ops.object.select_all(action="DESELECT")
    mirror.select_set(True)
    assert "debug_color" in gpu_shaders.SPECS
    with view3d_override():
        region = bpy.context.region
        w, h = min(region.width, 320), min(region.height, 240)
        region_data = bpy.context.region_data
        from mathutils import Matrix

        from c3rc_reflections.addon.core.views import look_at

        region_data.view_matrix = Matrix(look_at((0.0, -7.0, 3.0), (0.0, 0.0, -1.0)).tolist())
        off = gpu.types.GPUOffScreen(w, h)
        try:
            with off.bind():
                fb = gpu.state.active_framebuffer_get()
                fb.clear(color=(0.0, 0.0, 0.0, 1.0), depth=1.0)
                viewport.draw_callback()
                assert viewport.last_error() is None, viewport.last_error()
                r = viewport.renderer()
                inputs = viewport.build_inputs(
                    scene,
                    bpy.context.view_layer,
                    np.array(region_data.view_matrix),
                    np.array(region_data.window_matrix),
                    (region.width, region.height),
                    viewport.cache(),
                )
                drawn = debug_draw.draw(bpy.context, scene.c3rc, inputs, r)
                image = read_pixels(fb, w, h)
        finally:
            off.free()
    assert drawn["construction_rays"] == 12 * 32  # 32 triangles of the selected mirror
    assert drawn["leaf_boxes"] > 0 and drawn["heat_map"] > 0
    assert np.count_nonzero(image[..., :3].max(-1) > 0.05) > 100
    stats = viewport.last_stats()
    assert stats["cameras"] > 0 and stats["points"] > 0
