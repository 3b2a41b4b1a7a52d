"""Give meshes a C3RC role: add the selection to the reflectors or diffuse sources, or remove it.

All operators are all-or-nothing: when any object cannot take the role, they report every problem and
change nothing. They carry UNDO, so Ctrl+Z brings the previous roles back.
"""

from __future__ import annotations

import bpy
from bpy.props import EnumProperty, StringProperty

from ..addon.blender.scene_cache import mesh_area
from ..addon.blender.scene_data import SceneDataError, read_mesh, scene_roles
from ..addon.ui.properties import ROLE_ITEMS
from . import checks
from .checks import mesh_problem

__all__ = ["mesh_problem"]

TARGET_ROLES = [
    ("REFLECTOR", "Reflectors", "The mirror-like meshes that show C3RC reflections"),
    ("DIFFUSE", "Diffuse Sources", "The meshes sampled into points that the reflectors show"),
]


def _selected(context: bpy.types.Context) -> list[bpy.types.Object]:
    return list(getattr(context, "selected_objects", None) or [])


def _poll_selection(cls: type, context: bpy.types.Context) -> bool:
    if getattr(context.scene, "c3rc", None) is None:
        return False
    if not _selected(context):
        cls.poll_message_set("Select one or more mesh objects first")
        return False
    return True


def _problems_for_role(context: bpy.types.Context, objects: list[bpy.types.Object], role: str) -> list[str]:
    """Every reason ``objects`` cannot become ``role`` (REFLECTOR or DIFFUSE), or []."""
    problem = checks.selection_problem(objects)
    if problem:
        return [problem]
    problems = [p for p in (mesh_problem(o) for o in objects) if p]
    if problems or role not in ("REFLECTOR", "DIFFUSE"):
        return problems
    depsgraph = context.evaluated_depsgraph_get()
    if role == "REFLECTOR":
        return [p for p in (checks.reflector_problem(o, depsgraph) for o in objects) if p]
    # DIFFUSE: something to sample, and the diffuse sources after the change must fit the GPU budget.
    names = {o.name for o in objects}
    try:
        new = [read_mesh(o, depsgraph) for o in objects]
    except SceneDataError as exc:
        return [str(exc)]
    flat = [m.name for m in new if mesh_area(m) <= 0.0]
    if flat:
        return [
            f"'{n}' has no surface area to sample: every face has zero area. "
            "Merge by distance or apply the scale"
            for n in flat
        ]
    refl_objs, diff_objs = scene_roles(context.scene, context.view_layer)
    try:
        refl = [read_mesh(o, depsgraph) for o in refl_objs if o.name not in names]
        diff = [read_mesh(o, depsgraph) for o in {o.name: o for o in [*diff_objs, *objects]}.values()]
    except SceneDataError as exc:
        return [str(exc)]
    budget = checks.budget_problem(context, diff, refl, names)
    return [budget] if budget else []


def _assign(op: bpy.types.Operator, context: bpy.types.Context, role: str) -> list | None:
    """Give the selected meshes ``role``, all or nothing; None (after reporting why) when refused."""
    objects = _selected(context)
    problems = _problems_for_role(context, objects, role)
    if problems:
        op.report({"ERROR"}, "; ".join(problems))
        return None
    for obj in objects:
        obj.c3rc.role = role
    return objects


class _AssignRole:
    """Give the selection ``self.role``, all or nothing, and report ``self.done(objects)``."""

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return _poll_selection(cls, context)

    def execute(self, context: bpy.types.Context) -> set[str]:
        objects = _assign(self, context, self.role)
        if objects is None:
            return {"CANCELLED"}
        self.report({"INFO"}, self.done(objects))
        return {"FINISHED"}


class C3RC_OT_set_role(_AssignRole, bpy.types.Operator):
    """Set the C3RC role of the selected mesh objects"""

    bl_idname = "c3rc.set_role"
    bl_label = "Set C3RC Role"
    bl_options = {"REGISTER", "UNDO"}

    role: EnumProperty(name="Role", description="The role to give", items=ROLE_ITEMS, default="REFLECTOR")

    def done(self, objects: list) -> str:
        return f"{len(objects)} object(s) set to {self.role.lower()}"


class C3RC_OT_add_selection(_AssignRole, bpy.types.Operator):
    """Add the selected meshes to the reflectors or the diffuse sources"""

    bl_idname = "c3rc.add_selection"
    bl_label = "Add Selection"
    bl_options = {"REGISTER", "UNDO"}

    role: EnumProperty(name="Role", description="Where to add the selection", items=TARGET_ROLES)

    @classmethod
    def description(cls, context: bpy.types.Context, properties: bpy.types.OperatorProperties) -> str:
        return f"Add the selected meshes to the {dict((i[0], i[1]) for i in TARGET_ROLES)[properties.role]}"

    def done(self, objects: list) -> str:
        return f"Added {', '.join(repr(o.name) for o in objects)} as {checks.ROLE_NAMES[self.role]}(s)"


class C3RC_OT_remove_selection(bpy.types.Operator):
    """Remove the selected meshes (or the named one) from the reflectors or the diffuse sources"""

    bl_idname = "c3rc.remove_selection"
    bl_label = "Remove Selection"
    bl_options = {"REGISTER", "UNDO"}

    role: EnumProperty(name="Role", description="Where to remove the objects from", items=TARGET_ROLES)
    name: StringProperty(
        name="Object", description="Remove this object instead of the selection (the list's X buttons)"
    )

    @classmethod
    def description(cls, context: bpy.types.Context, properties: bpy.types.OperatorProperties) -> str:
        what = dict((i[0], i[1]) for i in TARGET_ROLES)[properties.role]
        if properties.name:
            return f"Remove '{properties.name}' from the {what}"
        return f"Remove the selected meshes from the {what}"

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        if getattr(context.scene, "c3rc", None) is None:
            return False
        return True  # a named object needs no selection; execute explains an empty one

    def execute(self, context: bpy.types.Context) -> set[str]:
        if self.name:
            obj = context.scene.objects.get(self.name)
            if obj is None:
                self.report({"ERROR"}, f"No object named '{self.name}' in scene '{context.scene.name}'")
                return {"CANCELLED"}
            objects = [obj]
        else:
            objects = _selected(context)
        problems = [checks.selection_problem(objects)] if not objects else []
        problems += [p for p in (mesh_problem(o) for o in objects) if p]
        what = checks.ROLE_NAMES[self.role]
        if not problems:
            problems = [
                f"'{o.name}' is not a {what}" for o in objects if checks.resolved_role(o) != self.role
            ]
        if problems:
            self.report({"ERROR"}, "; ".join(problems))
            return {"CANCELLED"}
        other = "DIFFUSE" if self.role == "REFLECTOR" else "REFLECTOR"
        for obj in objects:
            obj.c3rc.role = "AUTO"
            if checks.resolved_role(obj) != other:  # AUTO would keep it where it was: leave it out
                obj.c3rc.role = "IGNORE"
        self.report({"INFO"}, f"Removed {', '.join(repr(o.name) for o in objects)} from the {what}s")
        return {"FINISHED"}


CLASSES = [C3RC_OT_set_role, C3RC_OT_add_selection, C3RC_OT_remove_selection]
