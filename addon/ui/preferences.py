"""Add-on preferences: GPU memory budget, the density new scenes start with, debug logging.

``bl_idname`` must be the add-on's module name: ``c3rc_reflections`` when run from the repository (tests,
``pip install -e``) and ``bl_ext.<repo>.c3rc_reflections`` when installed as an extension. It is derived
from ``__package__``, so both work. ``current()`` falls back to the defaults when the add-on was registered
without being enabled through Blender's add-on system (the tests' ``register()``), so callers never need to
check.
"""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, FloatProperty

from ..blender.prefs import DEFAULT_BUDGET_MB, PACKAGE, Prefs, current, log

__all__ = ["CLASSES", "C3RC_AP_preferences", "Prefs", "current", "log"]


class C3RC_AP_preferences(bpy.types.AddonPreferences):
    """C3RC Reflections preferences (Edit > Preferences > Add-ons)."""

    bl_idname = PACKAGE

    gpu_budget_mb: FloatProperty(
        name="GPU Memory Budget (MiB)",
        description=(
            "Most GPU memory the diffuse point clouds may use, in MiB. An object whose points would exceed "
            "it is refused with a message; lower the point density or raise this budget"
        ),
        default=DEFAULT_BUDGET_MB,
        min=16.0,
        soft_max=8192.0,
        step=1000,
        precision=0,
    )
    default_density: FloatProperty(
        name="Default Point Density",
        description=(
            "Points per square unit a scene starts with when reflections are first turned on "
            "(0 = automatic: chosen from the splat size and the view)"
        ),
        default=0.0,
        min=0.0,
        soft_max=1e6,
    )
    debug_logging: BoolProperty(
        name="Debug Logging",
        description="Print what the add-on does (resampling, live updates, timings) to the system console",
        default=False,
    )

    def draw(self, context: bpy.types.Context) -> None:
        layout = self.layout
        layout.use_property_split = True
        layout.prop(self, "gpu_budget_mb")
        layout.prop(self, "default_density")
        layout.prop(self, "debug_logging")


CLASSES = [C3RC_AP_preferences]
