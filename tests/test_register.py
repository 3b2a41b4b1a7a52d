"""Registering and unregistering leaves Blender exactly as it was; operators say what is wrong."""

import bpy
import pytest

import c3rc_reflections
from c3rc_reflections import operators
from c3rc_reflections.addon import registry

OUR_TYPES = (
    "C3RC_OT_set_role",
    "C3RC_OT_add_selection",
    "C3RC_OT_remove_selection",
    "C3RC_OT_toggle",
    "C3RC_OT_reset_error",
    "C3RC_OT_report_error",
    "C3RC_OT_resample",
    "C3RC_OT_doctor",
    "C3RC_OT_track_hover",
    "C3RC_PG_scene",
    "C3RC_PG_object",
    "C3RC_AP_preferences",
    "C3RC_PT_main",
    "C3RC_PT_objects",
    "C3RC_PT_sampling",
    "C3RC_PT_background",
    "C3RC_PT_stats",
    "C3RC_PT_debug",
)
OUR_HANDLERS = [
    "depsgraph_update_post:on_depsgraph_update",
    "load_post:_on_load_post",
    "load_pre:_on_load_pre",
    "redo_post:on_undo_redo",
    "undo_post:on_undo_redo",
]


def registered_types() -> list[str]:
    # PropertyGroups are not exposed in bpy.types, so ask each class; operators are looked up too.
    classes = registry.all_classes(operators.CLASSES)
    assert sorted(c.__name__ for c in classes) == sorted(OUR_TYPES)
    names = {c.__name__ for c in classes if c.is_registered}
    names |= {n for n in OUR_TYPES if hasattr(bpy.types, n)}
    return [n for n in OUR_TYPES if n in names]


def leftovers() -> dict:
    handlers = bpy.app.handlers
    ours = [
        f"{name}:{fn.__name__}"
        for name in dir(handlers)
        if isinstance(getattr(handlers, name), list)
        for fn in getattr(handlers, name)
        if "c3rc_reflections" in getattr(fn, "__module__", "")
    ]
    return {
        "types": registered_types(),
        "scene_prop": hasattr(bpy.types.Scene, "c3rc"),
        "object_prop": hasattr(bpy.types.Object, "c3rc"),
        "app_handlers": ours,
        "state": {k: v for k, v in registry.registered_state().items() if v},
    }


CLEAN = {"types": [], "scene_prop": False, "object_prop": False, "app_handlers": [], "state": {}}


def test_twenty_register_cycles_leave_nothing_behind(blank_file):
    assert leftovers() == CLEAN
    for _ in range(20):
        c3rc_reflections.register()
        now = leftovers()
        assert now["types"] == list(OUR_TYPES)
        assert now["scene_prop"] and now["object_prop"]
        assert sorted(now["app_handlers"]) == OUR_HANDLERS
        assert now["state"]["cli"] == 1
        assert now["state"]["draw_handlers"] == 1  # the viewport overlay
        c3rc_reflections.unregister()
        assert leftovers() == CLEAN


def test_unregister_stops_the_live_update_timers(blank_file):
    """A chunked resample and a debounce timer running at unregister are stopped and counted."""
    from c3rc_reflections.addon.blender import live

    for fn in (live.step_jobs, live.flush):
        c3rc_reflections.register()
        bpy.app.timers.register(fn, first_interval=60.0)
        assert registry.registered_state()["timers"] == 1  # the leak check sees this timer
        c3rc_reflections.unregister()
        assert not bpy.app.timers.is_registered(fn)
        assert leftovers() == CLEAN


def test_register_twice_is_harmless(blank_file):
    c3rc_reflections.register()
    try:
        first = leftovers()
        c3rc_reflections.register()  # used to fail half-way and roll back the first registration too
        assert leftovers() == first
        assert first["types"] == list(OUR_TYPES) and first["state"]["draw_handlers"] == 1
    finally:
        c3rc_reflections.unregister()
    assert leftovers() == CLEAN


def test_draw_handlers_are_replaced_on_load_and_removed_on_unregister(addon):
    def draw() -> None:
        pass

    registry.add_draw_handler(bpy.types.SpaceView3D, draw, (), "WINDOW", "POST_VIEW")
    assert registry.registered_state()["draw_handlers"] == 2
    before = list(registry._draw_handles)
    bpy.ops.wm.read_homefile(app_template="")  # load_pre drops both, load_post adds the overlay again
    assert registry.registered_state()["draw_handlers"] == 1
    assert not set(map(id, registry._draw_handles)) & set(map(id, before))
    c3rc_reflections.unregister()
    assert registry.registered_state()["draw_handlers"] == 0
    c3rc_reflections.register()  # the fixture unregisters again


def test_failed_registration_rolls_back(blank_file, monkeypatch):
    def broken() -> None:
        raise RuntimeError("boom")

    monkeypatch.setattr(registry.properties, "attach", broken)
    with pytest.raises(RuntimeError, match="boom"):
        c3rc_reflections.register()
    assert leftovers() == CLEAN


def test_set_role_sets_meshes_and_refuses_bad_selection(addon):
    ctx = bpy.context
    bpy.ops.object.select_all(action="DESELECT")
    cube = bpy.data.objects["Cube"]
    camera = bpy.data.objects["Camera"]
    cube.select_set(True)
    assert bpy.ops.c3rc.set_role(role="REFLECTOR") == {"FINISHED"}
    assert cube.c3rc.role == "REFLECTOR"

    camera.select_set(True)
    with pytest.raises(RuntimeError, match="'Camera' is a camera, not a mesh"):
        bpy.ops.c3rc.set_role(role="DIFFUSE")
    assert cube.c3rc.role == "REFLECTOR", "a refused operator must change nothing"

    empty_mesh = bpy.data.objects.new("Empty Mesh", bpy.data.meshes.new("Empty Mesh"))
    ctx.collection.objects.link(empty_mesh)
    bpy.ops.object.select_all(action="DESELECT")
    empty_mesh.select_set(True)
    with pytest.raises(RuntimeError, match="has no faces"):
        bpy.ops.c3rc.set_role(role="DIFFUSE")
    assert empty_mesh.c3rc.role == "AUTO"

    bpy.ops.object.select_all(action="DESELECT")
    assert not bpy.ops.c3rc.set_role.poll()


def test_settings_survive_save_and_reload(addon, tmp_path):
    scene = bpy.context.scene
    scene.c3rc.leaf_size = 17
    scene.c3rc.enabled = True
    scene.c3rc.density = 1234.5
    scene.c3rc.splat_size = 3.5
    scene.c3rc.multiple_projections = False
    scene.c3rc.background = "COLOR"
    scene.c3rc.background_color = (0.25, 0.5, 0.75)
    scene.c3rc.debug_rays = True
    scene.c3rc.debug_ray_length = 1.25
    scene.c3rc.debug_leaves = True
    scene.c3rc.debug_heatmap = True
    bpy.data.objects["Cube"].c3rc.role = "DIFFUSE"
    path = tmp_path / "settings.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.read_homefile(app_template="")
    assert bpy.context.scene.c3rc.leaf_size == 64
    bpy.ops.wm.open_mainfile(filepath=str(path))
    s = bpy.context.scene.c3rc
    assert s.leaf_size == 17
    assert s.enabled
    assert s.density == pytest.approx(1234.5) and s.splat_size == pytest.approx(3.5)
    assert not s.multiple_projections
    assert s.background == "COLOR" and tuple(s.background_color) == pytest.approx((0.25, 0.5, 0.75))
    assert s.debug_rays and s.debug_leaves and s.debug_heatmap
    assert s.debug_ray_length == pytest.approx(1.25)
    assert bpy.data.objects["Cube"].c3rc.role == "DIFFUSE"
