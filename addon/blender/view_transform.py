"""The scene's colour management as a lookup table (core/view_lut.py), made by Blender itself.

A float image holding the table's grid of scene-linear colours is saved "as render" with the scene's
view settings (view transform, look, exposure, gamma, curves, display device) as a 16-bit PNG and read
back; Blender applies its own OpenColorIO transform on the way. Done once per set of settings.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from types import SimpleNamespace

import bpy
import numpy as np

from ..core import view_lut

_cache: dict[tuple, np.ndarray] = {}


def settings_key(scene: bpy.types.Scene) -> tuple:
    """Everything of the scene's colour management the display values depend on."""
    v, d = scene.view_settings, scene.display_settings
    curve = ()
    if v.use_curve_mapping:
        curve = tuple(tuple(tuple(p.location) for p in c.points) for c in v.curve_mapping.curves)
        curve += (tuple(v.curve_mapping.black_level), tuple(v.curve_mapping.white_level))
    return (d.display_device, v.view_transform, v.look, round(v.exposure, 6), round(v.gamma, 6), curve)


def is_standard(scene: bpy.types.Scene) -> bool:
    """Plain sRGB: the composite's own curve, no table needed."""
    v = scene.view_settings
    return (
        scene.display_settings.display_device == "sRGB"
        and v.view_transform == "Standard"
        and v.look in ("None", "")
        and v.exposure == 0.0
        and v.gamma == 1.0
        and not v.use_curve_mapping
    )


def scene_lut(scene: bpy.types.Scene) -> np.ndarray | None:
    """(S, S, S, 3) display values of the table's grid under the scene's view settings; None for
    plain sRGB (Standard, no look, exposure 0, gamma 1)."""
    if is_standard(scene):
        return None
    key = settings_key(scene)
    if key not in _cache:
        _cache[key] = _bake(scene)
    return _cache[key]


def cached_lut(scene: bpy.types.Scene) -> tuple[bool, np.ndarray | None]:
    """(ready, table) without making one: a draw callback may not create images (the viewport bakes
    the table on its timer with ``ViewTableJob`` and draws plain sRGB until then)."""
    if is_standard(scene):
        return True, None
    key = settings_key(scene)
    return (True, _cache[key]) if key in _cache else (False, None)


class ViewTableJob:
    """The viewport's deferred bake of the view table, one step on the live timer (blender/live)."""

    def __init__(self, scene: bpy.types.Scene) -> None:
        self.scene_name = scene.name
        self.mesh = SimpleNamespace(name="(view transform)")
        self.key = settings_key(scene)
        self.steps = 1

    def step(self) -> bool:
        scene = bpy.data.scenes.get(self.scene_name)
        if scene is not None:
            scene_lut(scene)
        return True


def _bake(scene: bpy.types.Scene) -> np.ndarray:
    size = view_lut.LUT_SIZE
    grid = view_lut.as_image(size)  # (size, size * size, 3), row 0 = the image's bottom row
    h, w = grid.shape[:2]
    img = bpy.data.images.new("_c3rc_view_lut", w, h, alpha=False, float_buffer=True)
    fmt = scene.render.image_settings
    old = (fmt.file_format, fmt.color_depth, fmt.color_mode)
    with tempfile.TemporaryDirectory(prefix="c3rc_view_") as tmp:
        path = Path(tmp) / "lut.png"
        loaded = None
        try:
            px = np.concatenate([grid, np.ones((h, w, 1))], axis=-1).astype(np.float32)
            img.pixels.foreach_set(px.ravel())
            fmt.file_format, fmt.color_mode, fmt.color_depth = "PNG", "RGB", "16"
            img.save_render(str(path), scene=scene)  # through the scene's view transform
            loaded = bpy.data.images.load(str(path))
            loaded.colorspace_settings.name = "Non-Color"  # the stored display values, untouched
            out = np.empty(w * h * 4, np.float32)
            loaded.pixels.foreach_get(out)
        finally:
            fmt.file_format = old[0]
            fmt.color_mode, fmt.color_depth = old[2], old[1]
            bpy.data.images.remove(img)
            if loaded is not None:
                bpy.data.images.remove(loaded)
    return view_lut.from_image(out.reshape(h, w, 4), size)
