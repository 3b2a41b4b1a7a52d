"""Give selected meshes a C3RC role (reflector, diffuse source, ...)."""

from __future__ import annotations

import bpy
from bpy.props import EnumProperty

from ..addon.properties import ROLE_ITEMS


def mesh_problem(obj: bpy.types.Object) -> str | None:
    """Why ``obj`` cannot take a role, or None when it can."""
    if obj.type != "MESH":
        return f"'{obj.name}' is a {obj.type.lower()}, not a mesh"
    if len(obj.data.polygons) == 0:
        return f"'{obj.name}' has no faces"
    return None


class C3RC_OT_set_role(bpy.types.Operator):
    """Set the C3RC role of the selected mesh objects"""

    bl_idname = "c3rc.set_role"
    bl_label = "Set C3RC Role"
    bl_options = {"REGISTER", "UNDO"}

    role: EnumProperty(name="Role", items=ROLE_ITEMS, default="REFLECTOR")

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        if not context.selected_objects:
            cls.poll_message_set("Select one or more mesh objects first")
            return False
        return True

    def execute(self, context: bpy.types.Context) -> set[str]:
        objects = list(context.selected_objects)
        problems = [p for p in (mesh_problem(o) for o in objects) if p]
        if problems:
            # All or nothing: a half-applied role change is harder to undo by hand than none.
            self.report({"ERROR"}, "; ".join(problems) + ". Select meshes with faces only.")
            return {"CANCELLED"}
        for obj in objects:
            obj.c3rc.role = self.role
        self.report({"INFO"}, f"{len(objects)} object(s) set to {self.role.lower()}")
        return {"FINISHED"}


CLASSES = [C3RC_OT_set_role]
