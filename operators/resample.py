"""Resample the diffuse sources and rebuild their kd-trees now, with progress, cancellable for big meshes.

Small jobs run at once (with ``window_manager.progress_*``). Jobs over ``CHUNKED_POINTS`` points run as a
modal operator that samples ``CHUNK_POINTS`` points per timer tick, so the interface stays responsive;
Esc cancels and leaves the previous points in place (nothing is installed until every object is done).
``ResampleJob`` and ``drive`` hold that logic apart from Blender's event loop, so tests run it headless.
"""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty

from ..addon.blender.scene_cache import CHUNK_POINTS, SamplingJob
from ..addon.blender.scene_data import SceneDataError, read_mesh, scene_roles
from ..addon.core.budget import BudgetError, check_budget
from ..addon.ui import preferences, viewport
from . import checks

CHUNKED_POINTS = 400_000  # above this many points in all, the operator runs modal and cancellable


class ResampleJob:
    """Resample every (or every selected) diffuse source of the scene; all-or-nothing."""

    def __init__(
        self, context: bpy.types.Context, selected_only: bool = False, chunk_points: int = CHUNK_POINTS
    ) -> None:
        scene = context.scene
        refl_objs, diff_objs = scene_roles(scene, context.view_layer)
        if selected_only:
            chosen = {o.name for o in getattr(context, "selected_objects", None) or []}
            diff_objs = [o for o in diff_objs if o.name in chosen]
        if not diff_objs:
            where = "among the selected objects" if selected_only else f"in scene '{scene.name}'"
            raise SceneDataError(
                f"No diffuse source to resample {where}: add meshes with Add Selection under Diffuse Sources"
            )
        depsgraph = context.evaluated_depsgraph_get()
        refl = [read_mesh(o, depsgraph) for o in refl_objs]
        diff = [read_mesh(o, depsgraph) for o in diff_objs]
        cache = viewport.cache()
        leaf = int(scene.c3rc.leaf_size)
        self.jobs: list[SamplingJob] = [
            cache.job(
                m,
                checks.estimated_density(context, m, refl),
                leaf,
                chunk_points=chunk_points,
                autocommit=False,
            )
            for m in diff
        ]
        # Nothing is sampled over the GPU memory budget (the viewport would refuse it afterwards anyway).
        check_budget({j.mesh.name: j.count for j in self.jobs}, preferences.current(context).gpu_budget_mb)
        self.total = sum(j.steps for j in self.jobs)
        self.points = sum(j.count for j in self.jobs)
        self.cancelled = False
        self.committed = False

    @property
    def done(self) -> int:
        return sum(j.done_steps for j in self.jobs)

    @property
    def finished(self) -> bool:
        return self.committed

    def step(self) -> bool:
        """One chunk of work; True once every object is resampled and the results are installed."""
        if self.committed or self.cancelled:
            return self.committed
        for job in self.jobs:
            if not job.finished:
                job.step()
                return False
        for job in self.jobs:
            job.commit()
        self.committed = True
        viewport.tag_redraw()
        return True

    def cancel(self) -> None:
        """Drop the work done so far: the cache keeps the points it had."""
        self.cancelled = True
        self.jobs = []


def drive(op: object, context: bpy.types.Context, event_type: str) -> set[str]:
    """The modal step: ESC cancels, TIMER advances one chunk, anything else passes through."""
    job: ResampleJob = op._job
    wm = context.window_manager
    if event_type == "ESC":
        job.cancel()
        _end(op, context)
        op.report({"WARNING"}, "Resampling cancelled: the previous points are kept")
        return {"CANCELLED"}
    if event_type != "TIMER":
        return {"PASS_THROUGH"}
    finished = job.step()
    wm.progress_update(job.done)
    if finished:
        _end(op, context)
        op.report({"INFO"}, f"Resampled {len(job.jobs)} object(s): {job.points:,} points")
        return {"FINISHED"}
    return {"RUNNING_MODAL"}


def _end(op: object, context: bpy.types.Context) -> None:
    wm = context.window_manager
    timer = getattr(op, "_timer", None)
    if timer is not None:
        wm.event_timer_remove(timer)
        op._timer = None
    wm.progress_end()
    area = getattr(context, "area", None)
    if area is not None:
        area.header_text_set(None)


class C3RC_OT_resample(bpy.types.Operator):
    """Resample the diffuse sources into points and rebuild their kd-trees now (Esc cancels big jobs)"""

    bl_idname = "c3rc.resample"
    bl_label = "Resample Now"
    bl_options = {"REGISTER"}  # the sampled points live outside the .blend: nothing to undo

    selected_only: BoolProperty(
        name="Selected Only", description="Resample only the selected diffuse sources", default=False
    )

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return checks.poll_scene_settings(cls, context)

    def _make_job(self, context: bpy.types.Context) -> ResampleJob | None:
        try:
            return ResampleJob(context, self.selected_only)
        except (SceneDataError, BudgetError) as exc:
            self.report({"ERROR"}, str(exc))
            return None

    def execute(self, context: bpy.types.Context) -> set[str]:
        job = self._make_job(context)
        if job is None:
            return {"CANCELLED"}
        wm = context.window_manager
        wm.progress_begin(0, job.total)
        try:
            while not job.step():
                wm.progress_update(job.done)
        finally:
            wm.progress_end()
        preferences.log(f"resampled {len(job.jobs)} object(s), {job.points} points")
        self.report({"INFO"}, f"Resampled {len(job.jobs)} object(s): {job.points:,} points")
        return {"FINISHED"}

    def invoke(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        if context.window is None:
            return self.execute(context)
        job = self._make_job(context)
        if job is None:
            return {"CANCELLED"}
        if job.points <= CHUNKED_POINTS:
            job.cancel()
            return self.execute(context)
        self._job = job
        wm = context.window_manager
        wm.progress_begin(0, job.total)
        self._timer = wm.event_timer_add(0.01, window=context.window)
        wm.modal_handler_add(self)
        if context.area is not None:
            context.area.header_text_set(f"C3RC: resampling {job.points:,} points (Esc to cancel)")
        return {"RUNNING_MODAL"}

    def modal(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        return drive(self, context, event.type)

    def cancel(self, context: bpy.types.Context) -> None:
        job = getattr(self, "_job", None)
        if isinstance(job, ResampleJob):
            job.cancel()
        _end(self, context)


CLASSES = [C3RC_OT_resample]
