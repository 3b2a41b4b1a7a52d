"""Turn the viewport reflections on and off, and recover from an error that turned them off."""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, StringProperty

from ..addon.blender.scene_data import SceneDataError, read_mesh, scene_roles
from ..addon.ui import viewport
from . import checks


def enable_problem(context: bpy.types.Context) -> str | None:
    """Why reflections cannot be turned on in this scene (no reflector, nothing to reflect, ...)."""
    scene = context.scene
    try:
        refl, diff = scene_roles(scene, context.view_layer)
    except SceneDataError as exc:
        return str(exc)
    if not refl:
        return (
            f"No reflector in scene '{scene.name}': select a shiny mesh and press Add Selection under "
            "Reflectors (or give it a metallic, low-roughness material)"
        )
    if not diff:
        return (
            "Nothing to reflect: every visible mesh is a reflector or ignored. Select a mesh and press "
            "Add Selection under Diffuse Sources"
        )
    depsgraph = context.evaluated_depsgraph_get()
    problems = [p for p in (checks.reflector_problem(o, depsgraph) for o in refl) if p]
    if problems:
        return "; ".join(problems)
    try:
        diff_meshes = [read_mesh(o, depsgraph) for o in diff]
        refl_meshes = [read_mesh(o, depsgraph) for o in refl]
    except SceneDataError as exc:
        return str(exc)
    return checks.budget_problem(context, diff_meshes, refl_meshes, set())


class C3RC_OT_toggle(bpy.types.Operator):
    """Turn C3RC reflections in the 3D viewport on or off"""

    bl_idname = "c3rc.toggle"
    bl_label = "Toggle Reflections"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return checks.poll_scene_settings(cls, context)

    def execute(self, context: bpy.types.Context) -> set[str]:
        settings = context.scene.c3rc
        if settings.enabled:
            settings.enabled = False
            self.report({"INFO"}, "C3RC reflections off")
            return {"FINISHED"}
        problem = enable_problem(context)
        if problem:
            self.report({"ERROR"}, problem)
            return {"CANCELLED"}
        if viewport.last_error() is not None:
            viewport.clear_error()
        settings.enabled = True
        self.report({"INFO"}, "C3RC reflections on")
        return {"FINISHED"}


class C3RC_OT_reset_error(bpy.types.Operator):
    """Forget the error that turned the reflections off and try again"""

    bl_idname = "c3rc.reset_error"
    bl_label = "Reset Error"
    bl_options = {"REGISTER"}

    enable: BoolProperty(
        name="Turn Back On",
        description="Turn the reflections back on after clearing the error (when the scene allows it)",
        default=True,
    )

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        if viewport.last_error() is None:
            cls.poll_message_set("There is no error to reset")
            return False
        return True

    def execute(self, context: bpy.types.Context) -> set[str]:
        viewport.clear_error()
        settings = getattr(context.scene, "c3rc", None)
        if self.enable and settings is not None:
            problem = enable_problem(context)
            if problem:
                self.report({"WARNING"}, f"Error cleared, reflections stay off: {problem}")
                return {"FINISHED"}
            settings.enabled = True
        self.report({"INFO"}, "Error cleared")
        viewport.tag_redraw()
        return {"FINISHED"}


class C3RC_OT_report_error(bpy.types.Operator):
    """Show a C3RC message in the info area and the status bar (used by the viewport overlay)"""

    bl_idname = "c3rc.report_error"
    bl_label = "C3RC Message"
    bl_options = {"INTERNAL"}

    message: StringProperty(name="Message", description="The text to show")

    def execute(self, context: bpy.types.Context) -> set[str]:
        self.report({"ERROR"}, self.message)
        return {"FINISHED"}


CLASSES = [C3RC_OT_toggle, C3RC_OT_reset_error, C3RC_OT_report_error]
