"""The "C3RC" tab of the 3D viewport's sidebar (N panel).

One main panel (on/off and the last error) and sub-panels for the objects, sampling, background, live
statistics and the debug views. Drawing reads only settings, object names and ``viewport.last_stats()``,
so it is cheap and cannot fail on a scene C3RC cannot use: those problems show as text.
"""

from __future__ import annotations

import textwrap

import bpy

from ..blender.scene_data import SceneDataError, scene_roles
from . import viewport

MAX_ROWS = 12  # objects listed per role before "... and N more"
WRAP = 38  # characters per line of a wrapped message


def _settings(context: bpy.types.Context) -> object | None:
    return getattr(getattr(context, "scene", None), "c3rc", None)


def wrapped_label(layout: bpy.types.UILayout, text: str, icon: str = "NONE") -> None:
    """A long message as several labels (the sidebar does not wrap text)."""
    lines = textwrap.wrap(text, WRAP) or [""]
    col = layout.column(align=True)
    for i, line in enumerate(lines):
        col.label(text=line, icon=icon if i == 0 else "BLANK1")


class _Base:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "C3RC"

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return _settings(context) is not None


class _Section(_Base):
    """A sub-panel of the main one; bl_idname is the class name (Blender's default)."""

    bl_parent_id = "C3RC_PT_main"


class _ClosedSection(_Section):
    bl_options = {"DEFAULT_CLOSED"}


class C3RC_PT_main(_Base, bpy.types.Panel):
    """C3RC reflections: on/off and the last error"""

    bl_label = "C3RC Reflections"
    bl_idname = "C3RC_PT_main"

    def draw(self, context: bpy.types.Context) -> None:
        layout = self.layout
        settings = _settings(context)
        on = bool(settings.enabled)
        row = layout.row()
        row.scale_y = 1.4
        row.operator(
            "c3rc.toggle",
            text="Reflections On" if on else "Reflections Off",
            icon="HIDE_OFF" if on else "HIDE_ON",
            depress=on,
        )
        error = viewport.last_error()
        if error:
            box = layout.box()
            box.alert = True
            wrapped_label(box, error, icon="ERROR")
            box.operator("c3rc.reset_error", icon="FILE_REFRESH")


class C3RC_PT_objects(_Section, bpy.types.Panel):
    """Which meshes reflect and which are reflected"""

    bl_label = "Objects"

    def draw(self, context: bpy.types.Context) -> None:
        layout = self.layout
        try:
            refl, diff = scene_roles(context.scene, context.view_layer)
        except SceneDataError as exc:
            wrapped_label(layout, str(exc), icon="ERROR")
            return
        for title, role, objs, icon in (
            ("Reflectors", "REFLECTOR", refl, "MATSPHERE"),
            ("Diffuse Sources", "DIFFUSE", diff, "POINTCLOUD_DATA"),
        ):
            box = layout.box()
            box.label(text=f"{title} ({len(objs)})", icon=icon)
            col = box.column(align=True)
            if not objs:
                col.label(text="None yet: select meshes, press Add", icon="INFO")
            for obj in objs[:MAX_ROWS]:
                row = col.row(align=True)
                auto = " (auto)" if obj.c3rc.role == "AUTO" else ""
                row.label(text=obj.name + auto, icon="OBJECT_DATA")
                op = row.operator("c3rc.remove_selection", text="", icon="X", emboss=False)
                op.role = role
                op.name = obj.name
            if len(objs) > MAX_ROWS:
                col.label(text=f"... and {len(objs) - MAX_ROWS} more")
            row = box.row(align=True)
            op = row.operator("c3rc.add_selection", text="Add Selection", icon="ADD")
            op.role = role
            op = row.operator("c3rc.remove_selection", text="Remove", icon="REMOVE")
            op.role = role
            op.name = ""
        obj = context.active_object
        if obj is not None and obj.type == "MESH" and hasattr(obj, "c3rc"):
            layout.use_property_split = True
            layout.prop(obj.c3rc, "role", text=f"Role of {obj.name}"[:40])


class C3RC_PT_sampling(_Section, bpy.types.Panel):
    """How the diffuse sources are sampled and drawn"""

    bl_label = "Sampling"

    def draw(self, context: bpy.types.Context) -> None:
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        settings = _settings(context)
        col = layout.column()
        col.prop(settings, "density")
        if settings.density == 0.0:
            col.label(text="Automatic from the splat size", icon="INFO")
        col.prop(settings, "leaf_size")
        col.prop(settings, "splat_size")
        col.prop(settings, "multiple_projections")
        col.prop(settings, "self_reflection")
        col.prop(settings, "shadows")
        col.prop(settings, "level_of_detail")
        sub = col.row()
        sub.active = settings.level_of_detail
        sub.prop(settings, "lod_pixels")
        layout.operator("c3rc.resample", icon="FILE_REFRESH")


class C3RC_PT_background(_ClosedSection, bpy.types.Panel):
    """What reflected rays that miss every diffuse object show"""

    bl_label = "Background"

    def draw(self, context: bpy.types.Context) -> None:
        layout = self.layout
        settings = _settings(context)
        layout.row().prop(settings, "background", expand=True)
        if settings.background == "COLOR":
            layout.prop(settings, "background_color", text="")


def stats_lines(stats: dict) -> list[tuple[str, str]]:
    """(label, value) rows of the statistics panel, from ``viewport.last_stats()``."""
    if not stats:
        return []
    rows = [
        (f"{name.replace('_', ' ').title()}", f"{ms:.1f} ms")
        for name, ms in stats.get("times_ms", {}).items()
    ]
    fps = stats.get("fps") or 0.0
    rows.append(("Frames per Second", f"{fps:.1f}" if fps else "-"))
    rows.append(("Cameras", f"{stats.get('cameras', 0):,}"))
    rows.append(("Candidate Pairs", f"{stats.get('candidate_pairs', 0):,}"))
    ratio = stats.get("valid_ratio")
    rows.append(("Valid Ratio", f"{100 * ratio:.0f} %" if ratio is not None else "not measured"))
    rows.append(("Points", f"{stats.get('points', 0):,}"))
    if stats.get("representatives"):  # level of detail: node splats standing for many points
        reps, stood = stats["representatives"], stats.get("represented_points", 0)
        rows.append(("LOD Splats", f"{reps:,} for {stood:,} points"))
    skipped = stats.get("skipped") or {}
    if any(skipped.values()):
        rows.append(("Skipped", ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in skipped.items() if v)))
    return rows


class C3RC_PT_stats(_ClosedSection, bpy.types.Panel):
    """Live timings and counts of the last frame drawn"""

    bl_label = "Statistics"

    def draw(self, context: bpy.types.Context) -> None:
        layout = self.layout
        rows = stats_lines(viewport.last_stats())
        if not rows:
            layout.label(text="No frame drawn yet", icon="INFO")
            return
        col = layout.column(align=True)
        for label, value in rows:
            split = col.split(factor=0.55)
            split.label(text=label)
            split.label(text=value)


class C3RC_PT_debug(_ClosedSection, bpy.types.Panel):
    """Views into how C3RC builds the reflection"""

    bl_label = "Debug Views"

    def draw(self, context: bpy.types.Context) -> None:
        layout = self.layout
        settings = _settings(context)
        col = layout.column()
        col.prop(settings, "debug_rays")
        sub = col.column()
        sub.active = settings.debug_rays
        sub.use_property_split = True
        sub.prop(settings, "debug_ray_length")
        col.prop(settings, "debug_leaves")
        col.prop(settings, "debug_heatmap")


CLASSES = [C3RC_PT_main, C3RC_PT_objects, C3RC_PT_sampling, C3RC_PT_background, C3RC_PT_stats, C3RC_PT_debug]
