"""The POST_VIEW draw handler: a thin adapter from a 3D viewport to the renderer.

It reads the view from ``context.region_data`` and draws into the bound framebuffer, which holds the
viewport's depth, so reflections show only where the reflector itself is visible. It never raises
every frame: the first exception turns the overlay off and keeps one message for the panel and the
info area.
"""

from __future__ import annotations

import traceback

import bpy
import numpy as np

from .frame_inputs import build_inputs
from .scene_cache import SceneCache

_state: dict = {"renderer": None, "cache": None, "error": None, "frames": 0}


def last_error() -> str | None:
    """The message of the exception that turned the overlay off, if any."""
    return _state["error"]


def last_stats() -> dict:
    r = _state["renderer"]
    return dict(r.last_stats) if r is not None else {}


def cache() -> SceneCache:
    if _state["cache"] is None:
        _state["cache"] = SceneCache()
    return _state["cache"]


def reset() -> None:
    """Free GPU buffers and caches (file load, unregister)."""
    r = _state["renderer"]
    if r is not None:
        r.free()
    _state.update(renderer=None, cache=None, error=None, frames=0)


def _turn_off(message: str) -> None:
    _state["error"] = message
    print(f"C3RC Reflections: overlay turned off: {message}")

    def later() -> None:
        # ID data cannot be written from a draw callback; a timer runs outside it.
        for scene in bpy.data.scenes:
            if hasattr(scene, "c3rc"):
                scene.c3rc.enabled = False
        return None

    bpy.app.timers.register(later, first_interval=0.0)


def draw_callback() -> None:
    """Draw C3RC reflections for the current 3D viewport region."""
    context = bpy.context
    scene = context.scene
    settings = getattr(scene, "c3rc", None)
    if settings is None or not settings.enabled or _state["error"] is not None:
        return
    rv3d, region = context.region_data, context.region
    if rv3d is None or region is None:
        return
    try:
        from .renderer import ReflectionRenderer

        if _state["renderer"] is None:
            prefs = _preferences(context)
            _state["renderer"] = ReflectionRenderer(budget_mb=prefs.get("budget_mb", 512.0))
        inputs = build_inputs(
            scene,
            context.view_layer,
            np.array(rv3d.view_matrix, np.float64),
            np.array(rv3d.window_matrix, np.float64),
            (region.width, region.height),
            cache(),
        )
        _state["renderer"].draw(inputs)
        _state["frames"] += 1
    except Exception as exc:  # never raise every frame: turn off once, explain once
        traceback.print_exc()
        _turn_off(f"{type(exc).__name__}: {exc}")


def _preferences(context: bpy.types.Context) -> dict:
    package = __package__.rpartition(".")[0]
    addon = context.preferences.addons.get(package)
    prefs = getattr(addon, "preferences", None)
    return {"budget_mb": float(getattr(prefs, "gpu_budget_mb", 512.0))}
