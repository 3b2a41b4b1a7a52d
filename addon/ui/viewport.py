"""The POST_VIEW draw handler: a thin adapter from a 3D viewport to the renderer.

It reads the view from ``context.region_data`` and draws into the bound framebuffer, which holds the
viewport's depth, so reflections show only where the reflector itself is visible. It never raises
every frame: the first exception turns the overlay off and keeps one message for the panel and the
info area (``last_error``; ``c3rc.reset_error`` clears it).

Its state (renderer, caches, error, frame times) lives in the add-on's one ``runtime`` object.
"""

from __future__ import annotations

import time
import traceback

import bpy
import numpy as np

from ..blender import live, runtime
from ..blender.scene_cache import SceneCache
from ..blender.view_inputs import build_inputs
from ..blender.windows import scene_still_shown, tag_redraw

__all__ = ["draw_callback", "tag_redraw", "scene_still_shown"]

AUTO_DENSITY_TOLERANCE = 2.0  # automatic density: resample only when the asked density changes 2x


def last_error() -> str | None:
    """The message of the exception that turned the overlay off, if any."""
    return runtime.get().error


def clear_error() -> None:
    """Forget the error so the overlay may draw again (``c3rc.reset_error``)."""
    rt = runtime.get()
    rt.error = None
    rt.times.clear()
    rt.release_gpu()


def fps() -> float:
    """Frames per second over the last frames drawn (0 before two frames)."""
    t = runtime.get().times
    if len(t) < 2 or t[-1] <= t[0]:
        return 0.0
    return (len(t) - 1) / (t[-1] - t[0])


def last_stats() -> dict:
    """The renderer's last frame statistics plus ``fps`` and ``points`` (sampled)."""
    rt = runtime.get()
    stats = rt.renderer.last_stats.to_dict() if rt.renderer is not None and rt.renderer.last_stats else {}
    if stats:
        stats["fps"] = fps()
        stats["points"] = stats.get("points") or rt.cache.total_points()
    return stats


def cache() -> SceneCache:
    return runtime.get().cache


def renderer() -> object | None:
    return runtime.get().renderer


def release_gpu() -> None:
    """Free the renderer's GPU buffers but keep the sampled points (overlay off, scene switch)."""
    runtime.get().release_gpu()


def reset() -> None:
    """Stop the error timer and forget the state (caches, GPU buffers, error)."""
    if bpy.app.timers.is_registered(_disable_overlay):
        bpy.app.timers.unregister(_disable_overlay)
    runtime.drop()


def _disable_overlay() -> None:
    # ID data cannot be written from a draw callback; this timer runs outside it.
    for scene in bpy.data.scenes:
        settings = getattr(scene, "c3rc", None)
        if settings is not None and settings.enabled:
            settings.enabled = False
    message = runtime.get().error
    if message:
        try:  # an operator's report is what reaches the info area and the status bar
            bpy.ops.c3rc.report_error(message=f"C3RC reflections turned off: {message}")
        except Exception:
            print(f"C3RC Reflections: reflections turned off: {message}")
    tag_redraw()
    return None


def _turn_off(message: str) -> None:
    rt = runtime.get()
    rt.error = message
    rt.reports += 1
    rt.release_gpu()
    if not bpy.app.timers.is_registered(_disable_overlay):
        bpy.app.timers.register(_disable_overlay, first_interval=0.0)


def draw_callback() -> None:
    """Draw C3RC reflections for the current 3D viewport region."""
    context = bpy.context
    scene = context.scene
    settings = getattr(scene, "c3rc", None)
    if settings is None:
        return
    rt = runtime.get()
    if rt.scene != scene.name:  # scene switch: the other scene's GPU copies go
        if not scene_still_shown(rt.scene):
            rt.release_gpu()
        rt.scene = scene.name
    if not settings.enabled or rt.error is not None:
        return
    rv3d, region = context.region_data, context.region
    if rv3d is None or region is None:
        return
    try:
        from ..blender import prefs
        from ..gpu.renderer import ReflectionRenderer

        if rt.renderer is None:
            rt.renderer = ReflectionRenderer(budget_mb=prefs.current(context).gpu_budget_mb)
        c = rt.cache
        c.density_tolerance = AUTO_DENSITY_TOLERANCE if settings.density == 0.0 else 1.0
        inputs = build_inputs(
            scene,
            context.view_layer,
            np.array(rv3d.view_matrix, np.float64),
            np.array(rv3d.window_matrix, np.float64),
            (region.width, region.height),
            c,
            read=rt.meshes.read,
            defer=live.queue_sampling,  # never sample inside the draw callback
            world_version=rt.meshes.shared_version,
            mirror_points=rt.renderer.draws_mirror_points,
        )
        rt.renderer.draw(inputs)
        if settings.debug_rays or settings.debug_leaves or settings.debug_heatmap:
            from . import debug_draw

            debug_draw.draw(context, settings, inputs, rt.renderer)
        rt.frames += 1
        rt.times.append(time.perf_counter())
    except Exception as exc:  # never raise every frame: turn off once, explain once
        traceback.print_exc()
        _turn_off(f"{type(exc).__name__}: {exc}" if not _is_user_error(exc) else str(exc))


def _is_user_error(exc: Exception) -> bool:
    from ..blender.scene_data import SceneDataError
    from ..core.budget import BudgetError

    return isinstance(exc, SceneDataError | BudgetError)
