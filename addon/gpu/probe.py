"""What the GPU's projection computes, pair by pair: the forward phase's GLSL solver run on explicit
(camera, point) pairs and read back, so tests and the stability suite score the shader that draws.
"""

from __future__ import annotations

from dataclasses import dataclass

import gpu
import numpy as np
from gpu_extras.batch import batch_for_shader

from ... import gpu_shaders
from .targets import (
    CAMS_SHIFT,
    POINTS_SHIFT,
    RenderTarget,
    bind,
    camera_texture,
    saved_state,
    texture_rgba32f,
)

OUT_SHIFT = 12  # the read-back image is 2^12 pixels wide, a pair a pixel
MAX_PAIRS = 1 << 22  # the vertex shader splits instance indices in float32 (exact below 2^22)


@dataclass(frozen=True)
class ProbeResult:
    """Per pair and root slot (ascending t): t (K, 3), barycentrics (K, 3, 3), valid (K, 3)."""

    t: np.ndarray
    bary: np.ndarray
    valid: np.ndarray

    @property
    def count(self) -> np.ndarray:
        return self.valid.sum(axis=1)


def probe_projection(v: np.ndarray, d: np.ndarray, points: np.ndarray) -> ProbeResult:
    """Project ``points[k]`` through the camera (``v[k]``, ``d[k]``), k < K, with the shader's solver.

    v, d: (K, 3, 3) base vertices and unit construction-ray directions, world space; points (K, 3).
    Values are float32 as the GPU computes them.
    """
    k = len(points)
    if not 0 < k <= MAX_PAIRS:
        raise ValueError(f"probe_projection takes 1 to {MAX_PAIRS} pairs, not {k}")
    shader = gpu_shaders.get("probe_projection")
    cams_tex = camera_texture(v, d, np.zeros(k, bool))
    pts = np.c_[np.asarray(points, np.float32), np.ones(k, np.float32)]
    points_tex, _ = texture_rgba32f(pts, 1 << POINTS_SHIFT)
    width, height = 1 << OUT_SHIFT, -(-k // (1 << OUT_SHIFT))
    batch = batch_for_shader(shader, "POINTS", {"pair": np.arange(k, dtype=np.int32)})
    target = RenderTarget(width, height)
    slots = []
    with target.bind(), saved_state():
        gpu.state.depth_test_set("NONE")
        gpu.state.blend_set("NONE")
        gpu.state.program_point_size_set(True)
        ints = {"cams_shift": CAMS_SHIFT, "points_shift": POINTS_SHIFT, "out_shift": OUT_SHIFT}
        bind(
            shader,
            ints={**ints, "out_size": (width, height)},
            samplers={"cams_tex": cams_tex, "points_tex": points_tex},
        )
        for root in range(3):
            target.clear()
            shader.uniform_int("root", root)
            batch.draw(shader)
            img = target.read()[::-1].reshape(-1, 4)[:k]  # row 0 at the bottom: pair order
            slots.append(img)
    out = np.stack(slots, 1)  # (K, 3, 4): t, a, b, c
    valid = np.abs(out[..., 1:].sum(-1) - 1.0) < 0.5  # an empty slot is all zeros
    return ProbeResult(t=out[..., 0], bary=out[..., 1:], valid=valid)
