"""The add-on preferences as plain values, readable from every room (the panel itself is in ``ui``).

``current()`` falls back to the defaults when the add-on was registered without being enabled through
Blender's add-on system (the tests' ``register()``), so callers never need to check.
"""

from __future__ import annotations

from dataclasses import dataclass

import bpy

# The root package: "c3rc_reflections", or "bl_ext.<repo>.c3rc_reflections" when installed; Blender
# keys the preferences by it.
PACKAGE = __package__.removesuffix(".addon.blender")

DEFAULT_BUDGET_MB = 512.0


@dataclass(frozen=True)
class Prefs:
    """The preference values, with their defaults."""

    gpu_budget_mb: float = DEFAULT_BUDGET_MB
    default_density: float = 0.0
    debug_logging: bool = False


def current(context: bpy.types.Context | None = None) -> Prefs:
    """The add-on's preferences, or the defaults when it is not enabled as an add-on."""
    context = context or bpy.context
    prefs_root = getattr(context, "preferences", None) or bpy.context.preferences
    addon = prefs_root.addons.get(PACKAGE) if prefs_root is not None else None
    prefs = getattr(addon, "preferences", None)
    if prefs is None or not hasattr(prefs, "gpu_budget_mb"):
        return Prefs()
    return Prefs(float(prefs.gpu_budget_mb), float(prefs.default_density), bool(prefs.debug_logging))


def log(message: str) -> None:
    """Print ``message`` when debug logging is on."""
    try:
        enabled = current().debug_logging
    except Exception:  # no context during shutdown
        enabled = False
    if enabled:
        print(f"C3RC Reflections: {message}")
