"""Live updates: keep the sampled point clouds in step with the scene while the artist works.

* A rigid move (location, rotation, scale, parenting, animation) only changes the object's matrix: the
  kd-tree is in object space, so nothing is resampled (``SceneCache.source`` matches on geometry).
* An edit of geometry or modifiers marks that object dirty and *holds* its old points (the cache keeps
  serving them) until no edit came for ``DEBOUNCE_S``; then a timer (``flush``) resamples that object
  only, once.
* Deleted or renamed objects, undo/redo, file loads and scene switches: the cache is keyed by object name
  and holds no bpy reference; names that no longer exist are dropped, holds are released, and GPU copies
  of a scene that is no longer shown are freed.
"""

from __future__ import annotations

import bpy
from bpy.app.handlers import persistent

from . import prefs, runtime
from .scene_cache import SamplingJob
from .windows import scene_still_shown, tag_redraw

DEBOUNCE_S = 0.4
LIVE_CHUNK_POINTS = 200_000  # edits of objects with more points resample in chunks of this size


def pending() -> set[str]:
    """Objects whose resample waits for the debounce timer."""
    return set(runtime.get().pending)


def _schedule() -> None:
    # Restart the timer on every edit: the resample runs DEBOUNCE_S after the last one.
    if bpy.app.timers.is_registered(flush):
        bpy.app.timers.unregister(flush)
    bpy.app.timers.register(flush, first_interval=DEBOUNCE_S)


@persistent
def on_depsgraph_update(scene: bpy.types.Scene, depsgraph: bpy.types.Depsgraph) -> None:
    """depsgraph_update_post: note geometry edits of cached objects; react to scene switches."""
    try:
        rt = runtime.get()
        previous = rt.depsgraph_scene
        if previous is not None and scene is not None and scene.name != previous:
            if not scene_still_shown(previous):
                rt.release_gpu()  # the other scene's GPU copies are not shown any more
        rt.depsgraph_scene = scene.name if scene is not None else None
        edited = []
        for update in depsgraph.updates:
            obj = update.id
            if isinstance(obj, bpy.types.Material | bpy.types.Image | bpy.types.World | bpy.types.NodeTree):
                rt.meshes.bump()  # colours and textures may have changed for every object
            elif isinstance(obj, bpy.types.Object) and (
                update.is_updated_geometry or update.is_updated_shading
            ):
                # Transform-only updates need nothing: the matrix is read every frame.
                name = getattr(obj.original, "name", obj.name)
                rt.meshes.bump(name)
                if update.is_updated_geometry:
                    edited.append(name)
        cache = rt.cache
        dirty = False
        for name in edited:
            if name in cache:
                cache.hold(name)
                rt.pending.add(name)
                dirty = True
        # Deleted and renamed objects are left to the next frame: it drops names that left the scene and
        # adopts a renamed object's points (same geometry), so a rename costs no resample.
        if dirty:
            _schedule()
    except Exception as exc:  # a handler must never break Blender's update loop
        prefs.log(f"live update skipped: {type(exc).__name__}: {exc}")


def flush() -> None:
    """Debounce timer: resample each pending object once, with the settings its points were made with.

    Small objects resample here and now. Above LIVE_CHUNK_POINTS points the work goes in chunks, one per
    timer call (``step_jobs``), so the interface stays responsive; the old points stay on screen (the
    object is held) until the new ones are complete.
    """
    rt = runtime.get()
    names = sorted(rt.pending)
    rt.pending.clear()
    cache = rt.cache
    if not names:
        return None
    from .scene_cache import point_count
    from .scene_data import SceneDataError, read_mesh

    try:
        depsgraph = bpy.context.evaluated_depsgraph_get()
    except Exception:
        for name in names:
            cache.release(name)
        return None
    for name in names:
        entry = cache.entry(name)
        obj = bpy.data.objects.get(name)
        if entry is None or obj is None or obj.type != "MESH":
            cache.release(name)
            cache.forget(name)
            continue
        key, _src = entry
        _geometry, density, leaf, seed = key
        try:
            mesh = read_mesh(obj, depsgraph)
        except SceneDataError as exc:  # e.g. every face deleted: drop it, the next frame explains
            cache.release(name)
            cache.forget(name)
            prefs.log(str(exc))
            continue
        if cache.key(mesh, density, leaf, seed) == key:  # back to what was sampled (undo): keep it
            cache.release(name)
            continue
        chunk = LIVE_CHUNK_POINTS if point_count(mesh, density) > LIVE_CHUNK_POINTS else None
        rt.jobs.append((name, cache.job(mesh, density, leaf, seed, chunk_points=chunk)))
    while rt.jobs and rt.jobs[0][1].steps <= 2:  # one chunk and the kd-tree: not worth a timer
        step_jobs()
    if rt.jobs and not bpy.app.timers.is_registered(step_jobs):
        bpy.app.timers.register(step_jobs, first_interval=0.0)
    tag_redraw()
    return None


def queue_sampling(job: SamplingJob) -> None:
    """Sample an object that is not cached yet in chunks on a timer (the viewport's first frames).

    The object stays out of the frames until its points are complete; a second request for the same
    object and settings while one runs is ignored.
    """
    rt = runtime.get()
    name = job.mesh.name
    if any(n == name and j.key == job.key for n, j in rt.jobs):
        return
    rt.jobs[:] = [(n, j) for n, j in rt.jobs if n != name]  # settings changed: the newer job wins
    rt.jobs.append((name, job))
    if not bpy.app.timers.is_registered(step_jobs):
        bpy.app.timers.register(step_jobs, first_interval=0.0)


def step_jobs() -> float | None:
    """One step of the first pending resample; the timer calls again until none is left."""
    rt = runtime.get()
    if not rt.jobs:
        return None
    name, job = rt.jobs[0]
    try:
        done = job.step()
    except Exception as exc:
        done = True
        rt.cache.forget(name)
        prefs.log(f"resampling '{name}' failed: {type(exc).__name__}: {exc}")
    if done:
        rt.jobs.pop(0)
        rt.cache.release(name)
        prefs.log(f"'{name}' edited: resampled in {job.steps} step(s)")
        tag_redraw()
    return 0.0 if rt.jobs else None


@persistent
def on_undo_redo(*_args: object) -> None:
    """undo_post / redo_post: data was replaced wholesale; no hold or pending name may survive it."""
    rt = runtime.get()
    rt.meshes.clear()
    for name in [*rt.pending, *(n for n, _job in rt.jobs)]:
        rt.cache.release(name)
    rt.pending.clear()
    rt.jobs.clear()
    stop_timers()
    existing = set(bpy.data.objects.keys())
    for name in rt.cache.names():
        if name not in existing:
            rt.cache.forget(name)
    tag_redraw()


def stop_timers() -> None:
    """Unregister the debounce and chunked-resample timers (undo, file load, unregister)."""
    for fn in TIMERS:
        if bpy.app.timers.is_registered(fn):
            bpy.app.timers.unregister(fn)


TIMERS = [flush, step_jobs]


APP_HANDLERS = [
    (bpy.app.handlers.depsgraph_update_post, on_depsgraph_update),
    (bpy.app.handlers.undo_post, on_undo_redo),
    (bpy.app.handlers.redo_post, on_undo_redo),
]
