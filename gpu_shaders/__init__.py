"""GLSL sources of the add-on and the one place that turns them into GPU shaders.

Each shader is described by a ``GPUShaderCreateInfo`` (every input, output and uniform declared there,
never in the GLSL text, so Blender can cross-compile for OpenGL, Vulkan and Metal). Shaders are built
on first use and cached: building needs a GPU context, which does not exist at register time in
background mode.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache
from pathlib import Path

from .blocks import C3RC_FRAME

HERE = Path(__file__).resolve().parent

_cache: dict[str, object] = {}


@cache
def source(name: str) -> str:
    """Text of ``gpu_shaders/<name>`` (e.g. ``"flat_color.vert.glsl"``)."""
    path = HERE / name
    if not path.is_file():
        raise FileNotFoundError(f"no shader source {name!r} in {HERE}")
    return path.read_text()


def _flat_color() -> object:
    import gpu

    info = gpu.types.GPUShaderCreateInfo()
    info.vertex_in(0, "VEC2", "pos")
    info.push_constant("VEC4", "color")
    info.fragment_out(0, "VEC4", "fragColor")
    info.vertex_source(source("flat_color.vert.glsl"))
    info.fragment_source(source("flat_color.frag.glsl"))
    return info


def _projection_contract(info: object) -> None:
    """The numpy core's projection tolerances, as macros of the GLSL solver (``core.contract``)."""
    from ..addon.core.contract import glsl_defines

    for name, value in glsl_defines().items():
        info.define(name, value)


def _reflect_points(fragment: str) -> object:
    """Forward-phase points; ``fragment`` picks what they write: colour or world position."""
    import gpu

    iface = gpu.types.GPUStageInterfaceInfo(f"c3rc_points_{fragment}_iface")
    iface.smooth("VEC4", "v_color")
    iface.smooth("VEC3", "v_world")
    info = gpu.types.GPUShaderCreateInfo()
    _projection_contract(info)
    info.typedef_source(C3RC_FRAME.glsl())
    info.uniform_buf(0, C3RC_FRAME.name, "frame")
    info.push_constant("MAT4", "model")  # the source's object-to-world matrix
    info.push_constant("INT", "roots")  # root slots a pair draws: 3 where several projections may exist
    info.sampler(0, "FLOAT_2D", "points_tex")
    info.sampler(1, "FLOAT_2D", "colors_tex")
    info.sampler(2, "FLOAT_2D", "cams_tex")
    info.sampler(3, "FLOAT_2D", "pairs_tex")
    info.sampler(4, "FLOAT_2D", "normals_tex")
    info.vertex_in(0, "INT", "slot")
    info.vertex_out(iface)
    info.fragment_out(0, "VEC4", "fragColor")
    info.vertex_source(
        source("c3rc_lib.glsl") + source("c3rc_tables.glsl") + source("reflect_points.vert.glsl")
    )
    info.fragment_source(source(f"reflect_points_{fragment}.frag.glsl"))
    return info


def _probe_projection() -> object:
    """The forward phase's solver on explicit (camera, point) pairs, one pixel per pair and root slot."""
    import gpu

    iface = gpu.types.GPUStageInterfaceInfo("c3rc_probe_iface")
    iface.flat("VEC4", "v_out")
    info = gpu.types.GPUShaderCreateInfo()
    _projection_contract(info)
    info.sampler(0, "FLOAT_2D", "cams_tex")
    info.sampler(1, "FLOAT_2D", "points_tex")
    info.push_constant("INT", "root")
    info.push_constant("INT", "cams_shift")
    info.push_constant("INT", "points_shift")
    info.push_constant("INT", "out_shift")
    info.push_constant("IVEC2", "out_size")
    info.vertex_in(0, "INT", "pair")
    info.vertex_out(iface)
    info.fragment_out(0, "VEC4", "fragColor")
    info.vertex_source(
        source("c3rc_lib.glsl") + source("c3rc_tables.glsl") + source("probe_projection.vert.glsl")
    )
    info.fragment_source(source("probe_projection.frag.glsl"))
    return info


def _reflector_composite() -> object:
    import gpu

    iface = gpu.types.GPUStageInterfaceInfo("c3rc_composite_iface")
    iface.smooth("VEC3", "v_world")
    iface.smooth("VEC3", "v_normal")
    info = gpu.types.GPUShaderCreateInfo()
    info.vertex_in(0, "VEC3", "pos")
    info.vertex_in(1, "VEC3", "nrm")
    info.push_constant("MAT4", "viewproj")
    info.push_constant("VEC4", "tint")
    info.push_constant("VEC4", "env_color")  # w > 0.5: sample env_tex instead
    info.push_constant("VEC4", "eye")
    info.push_constant("VEC4", "params")  # x hole-fill radius, y linear->sRGB, w depth bias
    info.sampler(0, "FLOAT_2D", "reflection_tex")
    info.sampler(1, "FLOAT_2D", "env_tex")
    info.vertex_out(iface)
    info.fragment_out(0, "VEC4", "fragColor")
    info.vertex_source(source("reflector_composite.vert.glsl"))
    info.fragment_source(source("reflector_composite.frag.glsl"))
    return info


def _depth_only() -> object:
    import gpu

    info = gpu.types.GPUShaderCreateInfo()
    info.vertex_in(0, "VEC3", "pos")
    info.push_constant("MAT4", "viewproj")
    info.push_constant("VEC4", "color")
    info.fragment_out(0, "VEC4", "fragColor")
    info.vertex_source(source("depth_only.vert.glsl"))
    info.fragment_source(source("depth_only.frag.glsl"))
    return info


CREATE_INFOS: dict[str, Callable[[], object]] = {
    "flat_color": _flat_color,
    "reflect_points_color": lambda: _reflect_points("color"),
    "reflect_points_position": lambda: _reflect_points("position"),
    "probe_projection": _probe_projection,
    "reflector_composite": _reflector_composite,
    "depth_only": _depth_only,
}


def get(name: str) -> object:
    """The compiled ``gpu.types.GPUShader`` called ``name``, built once per process."""
    shader = _cache.get(name)
    if shader is None:
        if name not in CREATE_INFOS:
            raise KeyError(f"unknown shader {name!r}; known: {sorted(CREATE_INFOS)}")
        import gpu

        shader = gpu.shader.create_from_info(CREATE_INFOS[name]())
        _cache[name] = shader
    return shader


def clear_cache() -> None:
    """Forget compiled shaders (on unregister, so a reloaded add-on compiles its new sources)."""
    _cache.clear()
