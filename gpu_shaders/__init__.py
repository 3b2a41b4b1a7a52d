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


CREATE_INFOS: dict[str, Callable[[], object]] = {"flat_color": _flat_color}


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
