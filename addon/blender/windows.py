"""What Blender's windows show: redraw requests and which scenes are on screen (no-ops headless)."""

from __future__ import annotations

import bpy


def tag_redraw() -> None:
    """Ask every 3D viewport to redraw (no-op without a window manager, e.g. headless)."""
    wm = getattr(bpy.context, "window_manager", None)
    for window in getattr(wm, "windows", ()):
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                area.tag_redraw()


def scene_still_shown(name: str | None) -> bool:
    """Whether a window still shows scene ``name`` (two windows may show two scenes)."""
    if name is None:
        return False
    wm = getattr(bpy.context, "window_manager", None)
    windows = list(getattr(wm, "windows", ()))
    return any(w.scene is not None and w.scene.name == name for w in windows)
