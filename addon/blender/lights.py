"""The scene's visible lamps as ``core.lights.Light`` (world space, Blender's units)."""

from __future__ import annotations

import bpy
import numpy as np

from ..core.lights import MAX_LIGHTS, Light


def light_of(obj: bpy.types.Object) -> Light | None:
    """The Light of a lamp object; None for a lamp that gives no light (zero power or colour)."""
    data = obj.data
    m = np.array(obj.matrix_world, np.float64)
    axes = m[:3, :3] / np.maximum(np.linalg.norm(m[:3, :3], axis=0), 1e-300)  # unit local X, Y, Z
    color = tuple(float(data.energy) * float(c) for c in data.color)
    if max(color) <= 0.0:
        return None
    kind = data.type
    common = {
        "kind": kind,
        "color": color,
        "position": m[:3, 3].copy(),
        "direction": -axes[:, 2],
        "shadow": bool(getattr(data, "use_shadow", True)),
    }
    if kind == "SUN":
        return Light(**common, angle=float(getattr(data, "angle", 0.00918)))
    if kind in ("POINT", "SPOT"):
        extra = (
            {"spot_size": float(data.spot_size), "spot_blend": float(data.spot_blend)}
            if kind == "SPOT"
            else {}
        )
        return Light(**common, radius=float(data.shadow_soft_size), **extra)
    if kind == "AREA":
        sx = float(data.size) * float(np.linalg.norm(m[:3, 0]))
        square = data.shape in ("SQUARE", "DISK")
        sy = (float(data.size) if square else float(data.size_y)) * float(np.linalg.norm(m[:3, 1]))
        return Light(
            **common,
            axis_u=axes[:, 0],
            axis_v=axes[:, 1],
            size=(sx, sy),
            disk=data.shape in ("DISK", "ELLIPSE"),
        )
    return None


def scene_lights(scene: bpy.types.Scene, view_layer: bpy.types.ViewLayer) -> tuple[list[Light], int]:
    """Every visible lamp (at most MAX_LIGHTS, the strongest first) and how many were left out."""
    lights = []
    for obj in scene.objects:
        if obj.type == "LIGHT" and obj.visible_get(view_layer=view_layer):
            light = light_of(obj)
            if light is not None:
                lights.append(light)
    lights.sort(key=lambda light: -max(light.color))
    return lights[:MAX_LIGHTS], max(0, len(lights) - MAX_LIGHTS)
