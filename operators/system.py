"""Report on the environment: Blender, numpy and the GPU backend the add-on will draw with."""

from __future__ import annotations

import bpy

from ..addon.cli import doctor


class C3RC_OT_doctor(bpy.types.Operator):
    """Report Blender, Python, numpy and GPU details to the info area"""

    bl_idname = "c3rc.doctor"
    bl_label = "C3RC Doctor"

    def execute(self, context: bpy.types.Context) -> set[str]:
        report = doctor.collect(init_gpu=False)
        for line in doctor.format_lines(report):
            self.report({"INFO"}, line)
        return {"FINISHED"}


CLASSES = [C3RC_OT_doctor]
