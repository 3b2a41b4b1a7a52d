"""The compute path's accumulation pass (forward_accumulate.comp.glsl) against the float64 kernel: every
pixel whose centre lies in a splat's ellipse gets its weight, over ellipses of every size, shape and
angle, some off the image's edges (the pass visits each ellipse's row spans, not its bounding box)."""

import numpy as np
import pytest

pytestmark = pytest.mark.gpu

FIXED = 65536.0  # forward_accumulate.comp.glsl's fixed point of the weights


def _ellipses(n: int, size: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(n, 2) centres (px) and (n, 3) inverse covariances (xx, xy, yy): semi-axes 0.2-20 px, aspect
    up to 50, any angle; some centres past the image's edges."""
    xy = rng.uniform(-6.0, size + 6.0, (n, 2))
    major = 10.0 ** rng.uniform(-0.7, 1.3, n)
    minor = major / 10.0 ** rng.uniform(0.0, 1.7, n)
    angle = rng.uniform(0.0, np.pi, n)
    c, s = np.cos(angle), np.sin(angle)
    a, b = 1.0 / major**2, 1.0 / minor**2  # S^-1 = R diag(a, b) R^T
    return xy, np.c_[a * c * c + b * s * s, (a - b) * c * s, a * s * s + b * c * c]


def _kernel_sums(xy: np.ndarray, si: np.ndarray, size: int) -> np.ndarray:
    """(size, size) float64, row 0 at the bottom: per pixel the sum of (1 - d2)^2 over the ellipses
    whose d2 at its centre is below 1."""
    y, x = np.mgrid[0:size, 0:size] + 0.5
    qx, qy = x[None] - xy[:, 0, None, None], y[None] - xy[:, 1, None, None]
    a, b, c = (si[:, k, None, None] for k in range(3))
    d2 = a * qx * qx + 2.0 * b * qx * qy + c * qy * qy
    return np.where(d2 < 1.0, (1.0 - d2) ** 2, 0.0).sum(axis=0)


def _accumulate(xy: np.ndarray, si: np.ndarray, size: int) -> np.ndarray:
    """(size, size) the weight sums the pass makes of these splats (weight 1, all on the front
    surface), row 0 at the bottom."""
    import gpu

    from c3rc_reflections import gpu_shaders
    from c3rc_reflections.addon.gpu.compute_forward import RECORD_SHIFT, supported
    from c3rc_reflections.addon.gpu.targets import bind, texture_rgba32f, work_groups

    if not supported():
        pytest.skip("the compute path needs Blender 5.0 or newer")
    n = len(xy)
    width = 1 << RECORD_SHIFT
    assert n <= width
    depth = 0.5  # float bits 0x3F000000: the kind bit (the lowest) 0, a diffuse point's
    ones = np.ones(n)

    def records(rows: np.ndarray) -> object:
        return texture_rgba32f(rows, width)[0]

    rec = {
        "rec_geo": records(np.c_[xy, depth * ones, ones]),
        "rec_ell": records(np.c_[si, ones]),
        "rec_col": records(np.c_[0.5 * ones, 0.5 * ones, 0.5 * ones, 0.0 * ones]),
        "rec_pos": records(np.c_[0.5 * ones, 0.5 * ones, 0.5 * ones, ones]),
    }
    depth_img = gpu.types.GPUTexture((size, size), format="R32UI")
    depth_img.clear(format="UINT", value=(int(np.float32(depth).view(np.uint32)),))
    counter = gpu.types.GPUTexture((1, 1), format="R32UI")
    counter.clear(format="UINT", value=(n,))
    accum = gpu.types.GPUTexture((size, 8 * size), format="R32UI")  # acc_cols 1: a pixel's 8 in a column
    accum.clear(format="UINT", value=(0,))
    shader = bind(
        gpu_shaders.get("forward_accumulate"),
        ints={
            "total": width,
            "record_shift": RECORD_SHIFT,
            "acc_cols": 1,
            "positions": 0,
            "width": size,
            "height": size,
        },
        images={**rec, "depth_img": depth_img, "accum_img": accum, "counter_img": counter},
    )
    gpu.compute.dispatch(shader, *work_groups(n * gpu_shaders.ACCUMULATE_LANES, "forward_accumulate"), 1)
    sums = np.asarray(accum.read(), np.uint32).reshape(8 * size, size)
    return sums[0::8].astype(np.float64) / FIXED  # channel 0: the weights


def test_every_pixel_in_a_splats_ellipse_gets_its_weight(gpu_info):
    size = 64
    xy, si = _ellipses(400, size, np.random.default_rng(7))
    got = _accumulate(xy, si, size)
    want = _kernel_sums(xy, si, size)
    assert want.max() > 2.0 and np.count_nonzero(want) > 0.9 * size * size  # the splats overlap
    # Each weight rounds to 1 / FIXED and float32's d2 moves it by about 1e-6: a pixel missed inside
    # an ellipse loses (1 - d2)^2, far more unless its d2 is within 3 % of the edge.
    assert np.abs(got - want).max() < 1e-3
