"""The POST_VIEW draw handler: a thin adapter from a 3D viewport to the renderer.

It reads the view from ``context.region_data`` and draws into the bound framebuffer, which holds the
viewport's depth, so reflections show only where the reflector itself is visible. It never raises
every frame: the first exception turns the overlay off and keeps one message for the panel and the
info area (``last_error``; ``c3rc.reset_error`` clears it).

State here holds numpy arrays and names only, never a bpy object, so undo, file loads and deleted
objects cannot leave a stale reference behind.
"""

from __future__ import annotations

import time
import traceback
from collections import deque

import bpy
import numpy as np

from . import mesh_cache
from .frame_inputs import build_inputs
from .scene_cache import SceneCache

AUTO_DENSITY_TOLERANCE = 2.0  # automatic density: resample only when the asked density changes 2x
FPS_FRAMES = 30

_state: dict = {
    "renderer": None,
    "cache": None,
    "error": None,
    "frames": 0,
    "reports": 0,  # messages sent to the info area (one per error)
    "times": deque(maxlen=FPS_FRAMES),
    "scene": None,  # name of the scene last drawn
}


def last_error() -> str | None:
    """The message of the exception that turned the overlay off, if any."""
    return _state["error"]


def clear_error() -> None:
    """Forget the error so the overlay may draw again (``c3rc.reset_error``)."""
    _state["error"] = None
    _state["times"].clear()
    release_gpu()


def fps() -> float:
    """Frames per second over the last frames drawn (0 before two frames)."""
    t = _state["times"]
    if len(t) < 2 or t[-1] <= t[0]:
        return 0.0
    return (len(t) - 1) / (t[-1] - t[0])


def last_stats() -> dict:
    """The renderer's last frame statistics plus ``fps``, ``points`` (sampled) and ``valid_ratio``."""
    r = _state["renderer"]
    stats = dict(r.last_stats) if r is not None else {}
    if stats:
        stats["fps"] = fps()
        c = _state["cache"]
        stats["points"] = stats.get("points") or (c.total_points() if c is not None else 0)
        if "valid_ratio" not in stats:
            valid = stats.get("valid_projections")
            cand = stats.get("candidate_points") or stats.get("shader_vertices")
            stats["valid_ratio"] = (valid / cand) if (valid is not None and cand) else None
    return stats


def cache() -> SceneCache:
    if _state["cache"] is None:
        _state["cache"] = SceneCache()
    return _state["cache"]


def cache_if_any() -> SceneCache | None:
    """The cache if one exists (live updates must not create one)."""
    return _state["cache"]


def renderer() -> object | None:
    return _state["renderer"]


def release_gpu() -> None:
    """Free the renderer's GPU buffers but keep the sampled points (overlay off, scene switch)."""
    r = _state["renderer"]
    if r is not None:
        r.free()
    _state["renderer"] = None


def reset() -> None:
    """Free GPU buffers and caches (file load, unregister)."""
    release_gpu()
    if bpy.app.timers.is_registered(_disable_overlay):
        bpy.app.timers.unregister(_disable_overlay)
    _state.update(cache=None, error=None, frames=0, reports=0, scene=None)
    _state["times"].clear()


def tag_redraw() -> None:
    """Ask every 3D viewport to redraw (no-op without a window manager, e.g. headless)."""
    wm = getattr(bpy.context, "window_manager", None)
    for window in getattr(wm, "windows", ()):
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                area.tag_redraw()


def scene_still_shown(name: str | None) -> bool:
    """Whether a window still shows scene ``name`` (two windows may show two scenes)."""
    if name is None:
        return False
    wm = getattr(bpy.context, "window_manager", None)
    windows = list(getattr(wm, "windows", ()))
    return any(w.scene is not None and w.scene.name == name for w in windows)


def _disable_overlay() -> None:
    # ID data cannot be written from a draw callback; this timer runs outside it.
    for scene in bpy.data.scenes:
        settings = getattr(scene, "c3rc", None)
        if settings is not None and settings.enabled:
            settings.enabled = False
    message = _state["error"]
    if message:
        try:  # an operator's report is what reaches the info area and the status bar
            bpy.ops.c3rc.report_error(message=f"C3RC reflections turned off: {message}")
        except Exception:
            print(f"C3RC Reflections: reflections turned off: {message}")
    tag_redraw()
    return None


def _turn_off(message: str) -> None:
    _state["error"] = message
    _state["reports"] += 1
    release_gpu()
    if not bpy.app.timers.is_registered(_disable_overlay):
        bpy.app.timers.register(_disable_overlay, first_interval=0.0)


def draw_callback() -> None:
    """Draw C3RC reflections for the current 3D viewport region."""
    context = bpy.context
    scene = context.scene
    settings = getattr(scene, "c3rc", None)
    if settings is None:
        return
    if _state["scene"] != scene.name:  # scene switch: the other scene's GPU copies go
        if not scene_still_shown(_state["scene"]):
            release_gpu()
        _state["scene"] = scene.name
    if not settings.enabled or _state["error"] is not None:
        return
    rv3d, region = context.region_data, context.region
    if rv3d is None or region is None:
        return
    try:
        from . import preferences
        from .renderer import ReflectionRenderer

        if _state["renderer"] is None:
            _state["renderer"] = ReflectionRenderer(budget_mb=preferences.current(context).gpu_budget_mb)
        c = cache()
        c.density_tolerance = AUTO_DENSITY_TOLERANCE if settings.density == 0.0 else 1.0
        inputs = build_inputs(
            scene,
            context.view_layer,
            np.array(rv3d.view_matrix, np.float64),
            np.array(rv3d.window_matrix, np.float64),
            (region.width, region.height),
            c,
            read=mesh_cache.read,
        )
        _state["renderer"].draw(inputs)
        if settings.debug_rays or settings.debug_leaves or settings.debug_heatmap:
            from . import debug_draw

            debug_draw.draw(context, settings, inputs, _state["renderer"])
        _state["frames"] += 1
        _state["times"].append(time.perf_counter())
    except Exception as exc:  # never raise every frame: turn off once, explain once
        traceback.print_exc()
        _turn_off(f"{type(exc).__name__}: {exc}" if not _is_user_error(exc) else str(exc))


def _is_user_error(exc: Exception) -> bool:
    from .renderer import BudgetError
    from .scene_data import SceneDataError

    return isinstance(exc, SceneDataError | BudgetError)
