"""Live updates: rigid moves cost nothing, geometry edits resample that object once (debounced), and
deletes, renames, undo, file loads and scene switches leave no stale state and raise nothing."""

import bpy
import numpy as np
import pytest
from blend_helpers import make_mesh

from c3rc_reflections.addon import registry
from c3rc_reflections.addon.blender import live, runtime
from c3rc_reflections.addon.blender.view_inputs import build_inputs
from c3rc_reflections.addon.core.views import look_at, perspective
from c3rc_reflections.addon.dev import shapes
from c3rc_reflections.addon.ui import viewport

VIEW = look_at((0.0, -8.0, 4.0), (0.0, 0.0, 0.0))
PROJ = perspective(np.radians(50.0), 1.0, 0.1, 100.0)


@pytest.fixture
def scene(addon):
    """Cube and Ball as diffuse sources over a reflector plane, sampled once as a frame would."""
    pv, pf = shapes.plane(6.0, 2)
    plane = make_mesh("Plane", pv, pf, location=(0, 0, -1.5))
    plane.c3rc.role = "REFLECTOR"
    bv, bf = shapes.box((0.5, 0.5, 0.5))
    make_mesh("Ball", bv, bf, location=(2.0, 0.0, 0.0)).c3rc.role = "DIFFUSE"
    bpy.data.objects["Cube"].c3rc.role = "DIFFUSE"
    bpy.context.scene.c3rc.density = 300.0
    frame()
    assert viewport.cache().rebuilds == 2
    return bpy.context.scene


def frame(view=VIEW):
    """What the draw callback does each frame, without the GPU."""
    return build_inputs(bpy.context.scene, bpy.context.view_layer, view, PROJ, (64, 64), viewport.cache())


def update():
    bpy.context.view_layer.update()  # runs depsgraph_update_post, as the UI does after each change


def test_rigid_move_does_not_resample(scene):
    cube = bpy.data.objects["Cube"]
    cache = viewport.cache()
    points = cache.entry("Cube")[1].positions
    cube.location.x += 1.0
    cube.rotation_euler.z += 0.5
    cube.scale = (1.5, 1.5, 1.5)
    update()
    assert live.pending() == set() and not bpy.app.timers.is_registered(live.flush)
    inputs = frame()
    assert cache.rebuilds == 2, "a rigid move must not resample or rebuild the kd-tree"
    src = next(s for s in inputs.sources if s.name == "Cube")
    assert src.positions is points
    assert np.allclose(src.matrix_world, np.array(cube.matrix_world))


def test_geometry_edit_resamples_that_object_once_after_the_debounce(scene):
    cube = bpy.data.objects["Cube"]
    cache = viewport.cache()
    ball_before = cache.entry("Ball")
    for step in range(3):  # three quick edits: one resample
        cube.data.vertices[0].co.x += 0.1
        cube.data.update()
        update()
        assert live.pending() == {"Cube"} and "Cube" in cache.held
        assert bpy.app.timers.is_registered(live.flush)
        frame()  # frames during the edit keep the old points: no rebuild per edit
        assert cache.rebuilds == 2, f"edit {step}: resampled before the debounce ran out"
    live.flush()  # what the debounce timer calls
    assert cache.rebuilds == 3
    assert cache.entry("Ball") is ball_before, "only the edited object is resampled"
    assert live.pending() == set() and not cache.held
    frame()
    assert cache.rebuilds == 3, "the next frame uses the new points"


def test_modifier_edit_resamples_once(scene):
    cube = bpy.data.objects["Cube"]
    cube.modifiers.new("Bevel", "BEVEL")
    update()
    assert live.pending() == {"Cube"}
    live.flush()
    assert viewport.cache().rebuilds == 3
    frame()
    assert viewport.cache().rebuilds == 3


def test_automatic_density_tolerates_small_view_moves(scene):
    scene.c3rc.density = 0.0
    cache = viewport.cache()
    cache.density_tolerance = viewport.AUTO_DENSITY_TOLERANCE  # as draw_callback sets it
    frame()
    n = cache.rebuilds
    frame(look_at((0.3, -8.2, 4.1), (0.0, 0.0, 0.0)))
    assert cache.rebuilds == n, "a slightly different view must not resample"


def test_deleted_object_pending_an_edit_is_dropped_without_error(scene):
    cube = bpy.data.objects["Cube"]
    cube.data.vertices[0].co.x += 0.1
    cube.data.update()
    update()
    assert live.pending() == {"Cube"}
    bpy.data.objects.remove(cube)
    update()
    live.flush()
    cache = viewport.cache()
    assert "Cube" not in cache and cache.rebuilds == 2
    inputs = frame()
    assert [s.name for s in inputs.sources] == ["Ball"]


def test_renamed_object_keeps_its_points(scene):
    cache = viewport.cache()
    before = cache.entry("Ball")[1]
    bpy.data.objects["Ball"].name = "Sphere"
    update()
    inputs = frame()
    assert cache.rebuilds == 2, "a rename is not an edit"
    src = next(s for s in inputs.sources if s.name == "Sphere")
    assert src.positions is before.positions and src.key == before.key  # same GPU copy too
    assert "Ball" not in cache


def test_undo_and_redo_leave_no_stale_state(scene):
    cache = viewport.cache()
    ball = cache.entry("Ball")
    bpy.ops.ed.undo_push(message="before edit")
    cube = bpy.data.objects["Cube"]
    cube.data.vertices[0].co.x += 0.3
    cube.data.update()
    update()
    bpy.ops.ed.undo_push(message="edit")
    assert live.pending() == {"Cube"}
    bpy.ops.ed.undo()  # undo_post drops holds; the re-evaluation after it may mark objects again
    live.flush()
    frame()  # the undone geometry is read fresh: no exception, no stale object
    assert cache.rebuilds == 2, "undo brought back the geometry that was sampled: nothing to resample"
    assert cache.entry("Ball") is ball and not cache.held and live.pending() == set()
    bpy.ops.ed.redo()
    live.flush()
    frame()
    assert cache.rebuilds == 3, "redo brought the edit back: the edited object alone is resampled"
    assert cache.entry("Ball") is ball


def test_file_load_drops_pending_work_and_the_cache(scene, tmp_path):
    cube = bpy.data.objects["Cube"]
    cube.data.vertices[0].co.x += 0.1
    cube.data.update()
    update()
    assert bpy.app.timers.is_registered(live.flush)
    path = tmp_path / "live.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    assert not bpy.app.timers.is_registered(live.flush) and live.pending() == set()
    assert not viewport.cache().names() and viewport.renderer() is None
    assert registry.registered_state()["draw_handlers"] == 1
    assert bpy.data.objects["Cube"].c3rc.role == "DIFFUSE"
    frame()


class FakeRenderer:
    freed = 0

    def free(self):
        FakeRenderer.freed += 1


def view3d_override():
    area = next(a for a in bpy.context.screen.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    return bpy.context.temp_override(area=area, region=region, space_data=area.spaces.active)


def link_marker(to_scene, name):
    marker = bpy.data.objects.new(name, None)
    to_scene.collection.objects.link(marker)
    update()


def test_scene_switch_frees_the_gpu_copies(scene):
    FakeRenderer.freed = 0
    with view3d_override():
        viewport.draw_callback()  # reflections off: draws nothing, but notes the scene
    link_marker(scene, "Marker")  # the depsgraph handler notes the scene too
    runtime.get().renderer = FakeRenderer()
    other = bpy.data.scenes.new("Other")
    bpy.context.window.scene = other
    link_marker(other, "Other Marker")  # the depsgraph handler notices the switch ...
    assert FakeRenderer.freed == 1 and viewport.renderer() is None

    runtime.get().renderer = FakeRenderer()
    with view3d_override():
        viewport.draw_callback()  # ... and so does the first redraw of the other scene
    assert FakeRenderer.freed == 2 and viewport.renderer() is None
    bpy.context.window.scene = scene


def test_turning_reflections_off_frees_the_gpu_copies(scene):
    scene.c3rc.enabled = True
    runtime.get().renderer = FakeRenderer()
    FakeRenderer.freed = 0
    scene.c3rc.enabled = False
    assert FakeRenderer.freed == 1 and viewport.renderer() is None


def test_viewport_frames_read_only_the_meshes_that_changed(scene):
    meshes = runtime.get().meshes

    def cached_frame():
        return build_inputs(bpy.context.scene, bpy.context.view_layer, VIEW, PROJ, (64, 64), viewport.cache(),
                            read=meshes.read)  # fmt: skip

    cached_frame()
    reads = meshes.reads
    cube = bpy.data.objects["Cube"]
    cube.location.x += 1.0
    update()
    inputs = cached_frame()
    assert meshes.reads == reads, "a move re-reads no mesh"
    src = next(s for s in inputs.sources if s.name == "Cube")
    assert np.allclose(src.matrix_world, np.array(cube.matrix_world))

    cube.data.vertices[0].co.x += 0.1
    cube.data.update()
    update()
    cached_frame()
    assert meshes.reads == reads + 1, "an edit re-reads that object only"

    mat = bpy.data.materials.new("Paint")
    cube.data.materials.append(mat)
    update()
    cached_frame()
    after_slot = meshes.reads
    assert after_slot >= reads + 2, "a new material slot re-reads the object using it"
    mat.diffuse_color = (1.0, 0.0, 0.0, 1.0)
    update()
    cached_frame()
    assert meshes.reads > after_slot, "a material edit re-reads what it colours"
    settled = meshes.reads
    cached_frame()
    assert meshes.reads == settled, "nothing changed: nothing is read"


def test_large_edits_resample_in_chunks_keeping_the_old_points_meanwhile(scene, monkeypatch):
    monkeypatch.setattr(live, "LIVE_CHUNK_POINTS", 500)  # the cube's ~2000 points then take 4+ chunks
    cube = bpy.data.objects["Cube"]
    cache = viewport.cache()
    old = cache.entry("Cube")[1]
    cube.data.vertices[0].co.x += 0.2
    cube.data.update()
    update()
    live.flush()
    assert cache.rebuilds == 2 and bpy.app.timers.is_registered(live.step_jobs)
    steps = 0
    while live.step_jobs() is not None:  # what the timer does, one chunk a call
        steps += 1
        inputs = frame()  # the viewport keeps drawing the old points between chunks
        assert next(s for s in inputs.sources if s.name == "Cube").positions is old.positions
        assert cache.rebuilds == 2
    assert steps >= 3
    assert cache.rebuilds == 3 and "Cube" not in cache.held
    assert cache.entry("Cube")[1].positions is not old.positions


@pytest.mark.parametrize("points", [False, True])
def test_the_viewport_samples_the_mirrors_own_points_only_where_they_are_drawn(addon, points):
    """The vertex path draws a concave mirror's own points, so the viewport defers their sampling;
    the compute path traces its second hits instead, so only the test of which reflectors can see
    themselves is deferred, and no point of the mirror is sampled."""
    from c3rc_reflections.addon.core import mirror_points

    v, f = shapes.bowl(2.1 + 0.1 * points, 21, 7, 60.0)  # a shape no other test caches
    make_mesh("Dish", v, f).c3rc.role = "REFLECTOR"
    bpy.data.objects["Cube"].c3rc.role = "DIFFUSE"
    bpy.data.objects["Cube"].location = (0.0, 0.0, 3.0)
    bpy.context.scene.c3rc.density = 300.0
    jobs = []

    def viewport_frame():
        return build_inputs(bpy.context.scene, bpy.context.view_layer, VIEW, PROJ, (64, 64), viewport.cache(),
                            defer=jobs.append, mirror_points=points)  # fmt: skip

    mirror_jobs = []
    for _frame in range(3):  # the diffuse points are sampled on the first frames' timers
        jobs.clear()
        inputs = viewport_frame()
        mirror_jobs = [j for j in jobs if isinstance(j, mirror_points.MirrorPointsJob)]
        if mirror_jobs:
            break
        for job in jobs:
            while not job.step():
                pass
    dish = [r for r in inputs.reflectors if r.name == "Dish"]
    assert len(mirror_jobs) == 1 and mirror_jobs[0].points is points
    assert inputs.mirror_sources == []  # nothing of the mirror in this frame: it waits for the job
    assert mirror_points.seeing_themselves(dish, build=False) is None
    for job in jobs:
        while not job.step():
            pass
    assert [r.name for r in mirror_points.seeing_themselves(dish, build=False)] == ["Dish"]
    again = viewport_frame()
    assert again.sources, "the cube's points are sampled"
    sampled = mirror_points.mirror_sources(again.reflectors, again.sources, build=False)
    assert (sampled is not None) is points
    jobs.clear()
    again = viewport_frame()
    assert not [j for j in jobs if isinstance(j, mirror_points.MirrorPointsJob)]
    assert len(again.mirror_sources) == (1 if points else 0)
