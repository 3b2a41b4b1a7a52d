"""Track the mouse over 3D viewports so the debug view can show the hovered triangle's C3RC."""

from __future__ import annotations

import bpy

from ..addon.ui import debug_draw


class C3RC_OT_track_hover(bpy.types.Operator):
    """Follow the mouse in the 3D viewport for the construction-ray debug view (ends when it is off)"""

    bl_idname = "c3rc.track_hover"
    bl_label = "Track Hovered Triangle"
    bl_options = {"INTERNAL"}

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return context.window is not None

    def invoke(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        if debug_draw.hover_tracking():
            return {"CANCELLED"}  # one tracker is enough
        context.window_manager.modal_handler_add(self)
        debug_draw.set_hover_tracking(True)
        return {"RUNNING_MODAL"}

    def modal(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        settings = getattr(context.scene, "c3rc", None)
        if settings is None or not settings.debug_rays:
            debug_draw.set_hover_tracking(False)
            debug_draw.set_hover(None)
            return {"FINISHED"}
        if event.type == "MOUSEMOVE":
            region = context.region
            hit = None
            if context.area is not None and context.area.type == "VIEW_3D" and region is not None:
                hit = (region.as_pointer(), event.mouse_region_x, event.mouse_region_y)
            if hit != debug_draw.hover():
                debug_draw.set_hover(hit)
                if context.area is not None:
                    context.area.tag_redraw()
        return {"PASS_THROUGH"}  # never swallow an event: the artist keeps working


CLASSES = [C3RC_OT_track_hover]
