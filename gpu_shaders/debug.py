"""Create-infos of the debug views (construction rays, kd-tree leaf boxes, candidate heat map).

Importing this module adds them to ``gpu_shaders.CREATE_INFOS``; ``addon/debug_draw.py`` imports it, so
``gpu_shaders.get("debug_color")`` works once the debug views were used (or this module imported).
"""

from __future__ import annotations

from . import CREATE_INFOS, source


def debug_color() -> object:
    """World-space positions with a colour per vertex; for LINES and TRIS."""
    import gpu

    iface = gpu.types.GPUStageInterfaceInfo("c3rc_debug_iface")
    iface.smooth("VEC4", "v_color")
    info = gpu.types.GPUShaderCreateInfo()
    info.vertex_in(0, "VEC3", "pos")
    info.vertex_in(1, "VEC4", "color")
    info.push_constant("MAT4", "viewproj")
    info.push_constant("FLOAT", "depth_bias")
    info.vertex_out(iface)
    info.fragment_out(0, "VEC4", "fragColor")
    info.vertex_source(source("debug_color.vert.glsl"))
    info.fragment_source(source("debug_color.frag.glsl"))
    return info


DEBUG_CREATE_INFOS = {"debug_color": debug_color}
CREATE_INFOS.update(DEBUG_CREATE_INFOS)
