"""Small helpers around Blender's gpu module: textures from numpy, read-back, saved draw state."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager

import gpu
import numpy as np

from ... import gpu_shaders

MAX_TEXTURE = 16384  # llvmpipe's limit; long tables are laid out in 2-D rows of a fixed width
# Tables are 2^shift texels wide (the shaders address them with shifts and masks, c3rc_tables.glsl).
POINTS_SHIFT = 12
PAIRS_SHIFT = 12
CAMS_SHIFT = 10  # cameras a row, 8 texels a camera


def texture_rgba32f(data: np.ndarray, width: int) -> tuple[gpu.types.GPUTexture, int]:
    """Upload (N, 4) float32 rows as an RGBA32F texture ``width`` texels wide; returns (texture, bytes)."""
    rows = np.ascontiguousarray(data, np.float32).reshape(-1, 4)
    height = max(1, -(-len(rows) // width))
    if height > MAX_TEXTURE:
        raise MemoryError(f"{len(rows)} texels do not fit a {width} x {MAX_TEXTURE} texture")
    padded = np.zeros((height * width, 4), np.float32)
    padded[: len(rows)] = rows
    buf = gpu.types.Buffer("FLOAT", padded.size, padded.ravel())
    return gpu.types.GPUTexture((width, height), format="RGBA32F", data=buf), padded.nbytes


MAX_GROUPS_X = 32768  # work groups along x in one dispatch; the rest go along y


def work_groups(n: int, shader: str) -> tuple[int, int]:
    """Work groups (x, y) covering ``n`` invocations of the 1-D compute shader ``shader``."""
    g = max(1, -(-n // gpu_shaders.SPECS[shader].local_size[0]))
    gx = min(g, MAX_GROUPS_X)
    return gx, -(-g // gx)


def camera_texture(
    v: np.ndarray, d: np.ndarray, planar: np.ndarray, reflector: np.ndarray | None = None
) -> gpu.types.GPUTexture:
    """The camera table (c3rc_tables.glsl): per camera v1 (w: planar), v2 (w: the index of its
    reflector), v3, d1, d2, d3, 2 unused."""
    rows = np.zeros((max(len(v), 1), 8, 4), np.float32)
    if len(v):
        rows[:, 0:3, :3] = v
        rows[:, 3:6, :3] = d
        rows[:, 0, 3] = planar
        if reflector is not None:
            rows[:, 1, 3] = reflector
    return texture_rgba32f(rows.reshape(-1, 4), 8 << CAMS_SHIFT)[0]


def bind(
    shader: gpu.types.GPUShader,
    *,
    ints: dict[str, object] | None = None,
    floats: dict[str, object] | None = None,
    samplers: dict[str, gpu.types.GPUTexture] | None = None,
    images: dict[str, gpu.types.GPUTexture] | None = None,
    blocks: dict[str, gpu.types.GPUUniformBuf] | None = None,
) -> gpu.types.GPUShader:
    """Bind ``shader`` with its push constants, samplers, images and uniform blocks, by name."""
    shader.bind()
    for name, value in (blocks or {}).items():
        shader.uniform_block(name, value)
    for name, value in (ints or {}).items():
        shader.uniform_int(name, value)
    for name, value in (floats or {}).items():
        shader.uniform_float(name, value)
    for name, tex in (samplers or {}).items():
        shader.uniform_sampler(name, tex)
    for name, tex in (images or {}).items():
        shader.image(name, tex)
    return shader


class GPUClock:
    """Wall time inside the calls that run GPU work or wait for it (draws, dispatches, read-backs), so
    a frame's time splits into that and the CPU's own: Python and numpy (``FrameStats.cpu_ms``).
    Either way a driver works, it is counted: llvmpipe runs a draw's vertex stage and a dispatch inside
    the call, a hardware GPU makes the next read-back wait."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self._depth = 0  # nested uses count once, from the outermost

    def __enter__(self) -> GPUClock:
        if self._depth == 0:
            self._t0 = time.perf_counter()
        self._depth += 1
        return self

    def __exit__(self, *exc: object) -> None:
        self._depth -= 1
        if self._depth == 0:
            self.seconds += time.perf_counter() - self._t0


#: The process's clock: read-backs below and the renderer's draws and dispatches run under it; the
#: renderer reads it around a frame.
GPU_CLOCK = GPUClock()


def read_texture_data(tex: gpu.types.GPUTexture) -> object:
    """``tex.read()`` (a wait on the GPU), timed by GPU_CLOCK."""
    with GPU_CLOCK:
        return tex.read()


def read_pixels(framebuffer: gpu.types.GPUFrameBuffer, width: int, height: int) -> np.ndarray:
    """(H, W, 4) float32 with row 0 at the BOTTOM (OpenGL order) from the bound framebuffer."""
    with GPU_CLOCK:
        buf = framebuffer.read_color(0, 0, width, height, 4, 0, "FLOAT")
    # Some releases export the buffer with reversed strides; memory order is always row-major pixels.
    # A view of the buffer, which the array keeps alive (a copy cost 2 ms a 512 x 512 frame).
    return np.asarray(buf).ravel(order="K").reshape(height, width, 4)


@contextmanager
def saved_state() -> Iterator[None]:
    """Restore depth test, depth mask, blending, point size mode and colour mask after drawing."""
    depth_test = gpu.state.depth_test_get()
    depth_mask = gpu.state.depth_mask_get()
    blend = gpu.state.blend_get()
    try:
        yield
    finally:
        gpu.state.depth_test_set(depth_test)
        gpu.state.depth_mask_set(depth_mask)
        gpu.state.blend_set(blend)
        gpu.state.color_mask_set(True, True, True, True)
        gpu.state.program_point_size_set(False)


class RenderTarget:
    """A colour texture with a depth buffer, bound like an offscreen.

    Built from textures rather than ``GPUOffScreen``: creating an offscreen inside a draw callback
    unbinds the framebuffer Blender is drawing into, creating textures does not.
    """

    def __init__(self, width: int, height: int, format: str = "RGBA32F") -> None:
        self.size = (int(width), int(height))
        self.color = gpu.types.GPUTexture(self.size, format=format)
        self.depth = gpu.types.GPUTexture(self.size, format="DEPTH_COMPONENT32F")
        self.framebuffer = gpu.types.GPUFrameBuffer(depth_slot=self.depth, color_slots=self.color)

    def bind(self) -> object:
        return self.framebuffer.bind()

    def clear(self, color: tuple = (0.0, 0.0, 0.0, 0.0)) -> None:
        self.framebuffer.clear(color=color, depth=1.0)

    def read(self) -> np.ndarray:
        """(H, W, 4) float32, row 0 at the TOP; call while bound."""
        return read_pixels(self.framebuffer, *self.size)[::-1]
