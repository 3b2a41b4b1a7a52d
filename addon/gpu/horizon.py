"""``core.horizon.elevation_bounds`` on the GPU (mirror_horizon.comp.glsl): one invocation a reflector
triangle walks the mirrors' hierarchy, which the second hits' trace already holds as two tables. Run once
a geometry (its result goes into the reflectors' surface batches); the bound comes back to the CPU."""

from __future__ import annotations

import gpu
import numpy as np

from ... import gpu_shaders
from .targets import GPU_CLOCK, bind, read_texture_data, texture_rgba32f, work_groups

ROW = 1 << gpu_shaders.CONSTRUCT_TRI_SHIFT


def gpu_elevation_bounds(
    corners: np.ndarray, nodes_tex: object, slots_tex: object, leaf_size: int, n_leaves: int, t_min: float
) -> np.ndarray:
    """(T,) float64, for triangles ``corners`` (T, 3, 3) in the hierarchy's coordinates: the bound on
    the elevation at which each sees a mirror (1 where it could not be bounded)."""
    p = np.asarray(corners, np.float64).reshape(-1, 3, 3)
    n = len(p)
    if n == 0:
        return np.zeros(0)
    height = -(-n // ROW)
    rows = np.zeros((height * ROW, 3, 4), np.float32)
    rows[:n, :, :3] = p
    tris = texture_rgba32f(rows.reshape(-1, 4), 3 * ROW)[0]
    out = gpu.types.GPUTexture((ROW, height), format="RGBA32F")
    shader = gpu_shaders.get("mirror_horizon")
    bind(
        shader,
        ints={"n_tris": n, "leaf_size": int(leaf_size), "n_leaves": int(n_leaves)},
        floats={"t_min": float(t_min)},
        samplers={"tris_tex": tris, "bvh_nodes": nodes_tex, "bvh_slots": slots_tex},
        images={"bound_img": out},
    )
    with GPU_CLOCK:
        gpu.compute.dispatch(shader, *work_groups(n, "mirror_horizon"), 1)
    data = np.asarray(read_texture_data(out), np.float32).reshape(-1, 4)[:n, 0]
    return data.astype(np.float64)
