"""Operators say what is wrong, change nothing when refusing, undo, and resample in cancellable chunks."""

import blend_helpers
import bpy
import pytest

from c3rc_reflections.addon.dev import shapes
from c3rc_reflections.addon.ui import preferences, viewport
from c3rc_reflections.operators import resample


def make_mesh(name, verts, faces, metallic=0.0, roughness=0.6, location=(0, 0, 0)):
    return blend_helpers.make_mesh(name, verts, faces, location, metallic=metallic, roughness=roughness)


def mirror_scene():
    """The factory Cube (diffuse) above a plane (plain material: its role decides)."""
    pv, pf = shapes.plane(4.0, 2)
    plane = make_mesh("Plane", pv, pf, location=(0, 0, -1.5))
    return bpy.data.objects["Cube"], plane


def select(*objs):
    bpy.ops.object.select_all(action="DESELECT")
    for o in objs:
        o.select_set(True)
    if objs:
        bpy.context.view_layer.objects.active = objs[0]


def roles():
    return {o.name: o.c3rc.role for o in bpy.data.objects}


ROLE_OPS = [
    ("add_selection", {"role": "REFLECTOR"}),
    ("add_selection", {"role": "DIFFUSE"}),
    ("set_role", {"role": "REFLECTOR"}),
    ("remove_selection", {"role": "DIFFUSE"}),
]


@pytest.mark.parametrize(("op", "kwargs"), ROLE_OPS)
def test_empty_selection_is_refused_with_a_message(addon, op, kwargs):
    select()
    before = roles()
    with pytest.raises(RuntimeError, match="[Ss]elect one or more mesh objects"):
        getattr(bpy.ops.c3rc, op)(**kwargs)
    assert roles() == before


@pytest.mark.parametrize(("op", "kwargs"), ROLE_OPS)
def test_non_mesh_and_faceless_meshes_are_refused_and_nothing_changes(addon, op, kwargs):
    cube = bpy.data.objects["Cube"]
    select(cube, bpy.data.objects["Camera"])
    before = roles()
    with pytest.raises(RuntimeError, match="'Camera' is a camera, not a mesh"):
        getattr(bpy.ops.c3rc, op)(**kwargs)
    assert roles() == before, "a refused operator must change nothing, not even the valid objects"

    empty = bpy.data.objects.new("Empty Mesh", bpy.data.meshes.new("Empty Mesh"))
    bpy.context.scene.collection.objects.link(empty)
    select(empty, cube)
    with pytest.raises(RuntimeError, match="'Empty Mesh' has no faces"):
        getattr(bpy.ops.c3rc, op)(**kwargs)
    assert roles() == {**before, "Empty Mesh": "AUTO"}


def test_reflector_without_usable_normals_is_refused(addon):
    # Faces exist, but every one has zero area: no normal, no C3RC camera.
    verts = [(0, 0, 0), (1, 0, 0), (2, 0, 0), (3, 0, 0)]
    flat = make_mesh("Sliver", verts, [(0, 1, 2), (1, 2, 3)])
    select(flat)
    with pytest.raises(RuntimeError, match="'Sliver' has no usable normals.*recalculate the normals"):
        bpy.ops.c3rc.add_selection(role="REFLECTOR")
    assert flat.c3rc.role == "AUTO"
    with pytest.raises(RuntimeError, match="'Sliver' has no surface area to sample"):
        bpy.ops.c3rc.add_selection(role="DIFFUSE")
    assert flat.c3rc.role == "AUTO"


def test_diffuse_object_over_the_memory_budget_is_refused(addon, monkeypatch):
    cube, plane = mirror_scene()
    plane.c3rc.role = "REFLECTOR"
    bpy.context.scene.c3rc.density = 1e6  # 24 square units: the 2M-point cap, 92 MiB of GPU memory
    monkeypatch.setattr(preferences, "current", lambda context=None: preferences.Prefs(gpu_budget_mb=32.0))
    pv, pf = shapes.plane(5.0, 2)
    big = make_mesh("Big", pv, pf, location=(0, 0, 3))
    big.c3rc.role = "IGNORE"
    select(big)
    before = roles()
    with pytest.raises(RuntimeError, match="'Big' is too large for the GPU memory budget.*32 MiB"):
        bpy.ops.c3rc.add_selection(role="DIFFUSE")
    assert roles() == before
    with pytest.raises(RuntimeError, match="too large for the GPU memory budget.*Lower the point density"):
        bpy.ops.c3rc.toggle()
    assert not bpy.context.scene.c3rc.enabled


def test_add_and_remove_selection_and_undo(addon):
    cube, plane = mirror_scene()
    select(plane)
    bpy.ops.ed.undo_push(message="before")
    assert "UNDO" in bpy.types.C3RC_OT_add_selection.bl_options
    assert bpy.ops.c3rc.add_selection(role="REFLECTOR") == {"FINISHED"}
    assert plane.c3rc.role == "REFLECTOR"
    bpy.ops.ed.undo_push(message="C3RC add")  # Python-called operators do not push; the UI does
    bpy.ops.ed.undo()
    assert bpy.data.objects["Plane"].c3rc.role == "AUTO", "undo brings the old role back"
    bpy.ops.ed.redo()
    plane = bpy.data.objects["Plane"]  # undo replaced the data: fetch it again
    assert plane.c3rc.role == "REFLECTOR"

    # Removing a reflector that AUTO would keep a reflector leaves it out (IGNORE); else back to AUTO.
    assert bpy.ops.c3rc.remove_selection(role="REFLECTOR", name="Plane") == {"FINISHED"}
    assert plane.c3rc.role == "AUTO"  # its plain material makes it a diffuse source under AUTO
    select(bpy.data.objects["Cube"])
    assert bpy.ops.c3rc.remove_selection(role="DIFFUSE") == {"FINISHED"}
    assert bpy.data.objects["Cube"].c3rc.role == "IGNORE"
    with pytest.raises(RuntimeError, match="'Cube' is not a diffuse source"):
        bpy.ops.c3rc.remove_selection(role="DIFFUSE")
    with pytest.raises(RuntimeError, match="No object named 'Nope'"):
        bpy.ops.c3rc.remove_selection(role="DIFFUSE", name="Nope")


def test_toggle_explains_a_scene_without_reflector_and_undoes(addon):
    scene = bpy.context.scene
    with pytest.raises(RuntimeError, match="No reflector in scene 'Scene'.*Add Selection under Reflectors"):
        bpy.ops.c3rc.toggle()
    assert not scene.c3rc.enabled
    cube, plane = mirror_scene()
    plane.c3rc.role = "REFLECTOR"
    cube.c3rc.role = "IGNORE"
    with pytest.raises(RuntimeError, match="Nothing to reflect"):
        bpy.ops.c3rc.toggle()
    cube.c3rc.role = "AUTO"
    bpy.ops.ed.undo_push(message="before")
    assert bpy.ops.c3rc.toggle() == {"FINISHED"}
    assert scene.c3rc.enabled and scene.c3rc.initialized
    bpy.ops.ed.undo_push(message="toggle")
    bpy.ops.ed.undo()
    assert not bpy.context.scene.c3rc.enabled
    bpy.ops.ed.redo()
    assert bpy.context.scene.c3rc.enabled
    assert bpy.ops.c3rc.toggle() == {"FINISHED"}
    assert not bpy.context.scene.c3rc.enabled


def test_reset_error_clears_the_message_and_turns_back_on(addon):
    cube, plane = mirror_scene()
    plane.c3rc.role = "REFLECTOR"
    assert not bpy.ops.c3rc.reset_error.poll()
    viewport._turn_off("RuntimeError: boom")
    viewport._disable_overlay()  # the timer it registered, run now
    assert viewport.last_error() == "RuntimeError: boom"
    assert bpy.ops.c3rc.reset_error() == {"FINISHED"}
    assert viewport.last_error() is None
    assert bpy.context.scene.c3rc.enabled


def test_resample_reports_a_scene_without_diffuse_sources(addon):
    for o in bpy.data.objects:
        if o.type == "MESH":
            o.c3rc.role = "IGNORE"
    with pytest.raises(RuntimeError, match="No diffuse source to resample in scene 'Scene'"):
        bpy.ops.c3rc.resample()


def test_resample_now_rebuilds_every_diffuse_source_once(addon):
    cube, plane = mirror_scene()
    plane.c3rc.role = "REFLECTOR"
    bpy.context.scene.c3rc.density = 500.0
    cache = viewport.cache()
    assert bpy.ops.c3rc.resample() == {"FINISHED"}
    assert cache.rebuilds == 1 and cache.names() == ["Cube"]
    assert len(cache.entry("Cube")[1].positions) == round(24 * 500.0)
    assert bpy.ops.c3rc.resample() == {"FINISHED"}  # "now" means now, even if nothing changed
    assert cache.rebuilds == 2


class FakeOp:
    """What ``resample.drive`` needs of a running modal operator."""

    def __init__(self, job):
        self._job, self._timer, self.reports = job, None, []

    def report(self, kind, message):
        self.reports.append((set(kind), message))


def test_chunked_resample_runs_to_completion(addon):
    cube, plane = mirror_scene()
    plane.c3rc.role = "REFLECTOR"
    bpy.context.scene.c3rc.density = 1000.0  # 24,000 points in chunks of 5,000
    job = resample.ResampleJob(bpy.context, chunk_points=5000)
    assert job.total == 5 + 1  # five chunks and the kd-tree
    op = FakeOp(job)
    cache = viewport.cache()
    results = []
    for _ in range(20):
        assert resample.drive(op, bpy.context, "MOUSEMOVE") == {"PASS_THROUGH"}  # the UI keeps working
        results.append(resample.drive(op, bpy.context, "TIMER"))
        if results[-1] == {"FINISHED"}:
            break
        assert cache.rebuilds == 0, "nothing is installed before the last step"
    assert results == [{"RUNNING_MODAL"}] * 6 + [{"FINISHED"}]
    assert cache.rebuilds == 1
    src = cache.entry("Cube")[1]
    assert len(src.positions) == 24000 and src.tree.n_points == 24000
    assert "Resampled 1 object(s): 24,000 points" in op.reports[-1][1]


def test_cancelled_resample_keeps_the_previous_points(addon):
    cube, plane = mirror_scene()
    plane.c3rc.role = "REFLECTOR"
    bpy.context.scene.c3rc.density = 200.0
    assert bpy.ops.c3rc.resample() == {"FINISHED"}
    cache = viewport.cache()
    before = cache.entry("Cube")
    bpy.context.scene.c3rc.density = 1000.0
    job = resample.ResampleJob(bpy.context, chunk_points=5000)
    op = FakeOp(job)
    assert resample.drive(op, bpy.context, "TIMER") == {"RUNNING_MODAL"}
    assert resample.drive(op, bpy.context, "TIMER") == {"RUNNING_MODAL"}
    assert resample.drive(op, bpy.context, "ESC") == {"CANCELLED"}
    assert "cancelled" in op.reports[-1][1]
    assert cache.entry("Cube") is before and cache.rebuilds == 1
    assert not job.step(), "a cancelled job does no more work"
    assert cache.entry("Cube") is before


def test_invoke_runs_small_jobs_at_once(addon):
    cube, plane = mirror_scene()
    plane.c3rc.role = "REFLECTOR"
    bpy.context.scene.c3rc.density = 100.0
    assert bpy.ops.c3rc.resample("INVOKE_DEFAULT") == {"FINISHED"}
    assert viewport.cache().rebuilds == 1
