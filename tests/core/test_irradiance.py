"""The world image's irradiance in nine spherical harmonics (core/irradiance.py) against brute force."""

import numpy as np
import pytest

from c3rc_reflections.addon.core import irradiance as I


def _brute(image, normals):
    d, omega = I.equirect_directions(*image.shape[:2])
    cos = np.maximum(np.einsum("hwk,nk->nhw", d, normals), 0.0)
    return np.einsum("nhw,hw,hwc->nc", cos, omega, image[..., :3]) / np.pi


def _normals(n=64, seed=0):
    v = np.random.default_rng(seed).normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _image(fn, h=96, w=192):
    d, _ = I.equirect_directions(h, w)
    return fn(d)


def test_a_uniform_world_gives_its_radiance_everywhere():
    img = np.ones((32, 64, 4)) * [0.2, 0.5, 1.5, 1.0]
    c = I.irradiance_coefficients(I.radiance_sh(img))
    got = I.eval_irradiance(c, _normals())
    assert np.allclose(got, [0.2, 0.5, 1.5], rtol=2e-3)
    assert np.allclose(I.irradiance_coefficients(I.uniform_sh((0.2, 0.5, 1.5))), c, atol=5e-3)


def test_a_linear_sky_gradient_is_exact():
    # L = a + b z (brighter up): bands 0 and 1 hold it all, so nine terms are exact up to the texels.
    img = _image(lambda d: np.stack([0.5 + 0.4 * d[..., 2]] * 3, -1))
    n = _normals()
    got = I.eval_irradiance(I.irradiance_coefficients(I.radiance_sh(img)), n)
    assert np.allclose(got, _brute(img, n), rtol=5e-3, atol=1e-4)
    up, down = I.eval_irradiance(
        I.irradiance_coefficients(I.radiance_sh(img)), np.array([[0, 0, 1.0], [0, 0, -1.0]])
    )
    assert up[0] > down[0] + 0.3  # the mapping's +z is the top row, as Cycles maps it


def test_a_bright_region_is_within_the_nine_term_bound():
    # A broad warm glow towards +x (the image's centre column in Cycles' mapping) over a blue sky.
    glow = lambda d: np.exp(4.0 * (d[..., 0] - 1.0))[..., None] * [3.0, 2.0, 1.0]  # noqa: E731
    img = _image(lambda d: glow(d) + [0.1, 0.2, 0.4])
    n = _normals(128)
    want = _brute(img, n)
    got = I.eval_irradiance(I.irradiance_coefficients(I.radiance_sh(img)), n)
    err = np.abs(got - want).max(axis=1) / want.max(axis=1)
    assert np.percentile(err, 95) < 0.06, np.percentile(err, 95)
    toward, away = I.eval_irradiance(
        I.irradiance_coefficients(I.radiance_sh(img)), np.array([[1.0, 0, 0], [-1.0, 0, 0]])
    )
    assert toward[0] > 3 * away[0]


def test_bad_images_are_refused_and_non_finite_texels_ignored():
    with pytest.raises(ValueError, match="world image"):
        I.radiance_sh(np.ones((4, 8)))
    img = np.ones((16, 32, 3))
    img[3, 4] = np.inf
    img[5, 6] = np.nan
    assert np.all(np.isfinite(I.radiance_sh(img)))
