"""Cycles' valid-reflection normal (core/valid_reflection.py)."""

import numpy as np

from c3rc_reflections.addon.core.valid_reflection import valid_reflection_normal


def _mirror(n, i):
    return 2.0 * np.sum(n * i, -1, keepdims=True) * n - i


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_a_normal_whose_mirror_clears_the_surface_is_kept():
    rng = np.random.default_rng(0)
    ng = np.tile([0.0, 0.0, 1.0], (500, 1))
    n = _unit(ng + 0.05 * rng.normal(size=(500, 3)))
    i = _unit(np.c_[rng.normal(size=(500, 2)), rng.uniform(0.5, 1.0, 500)])  # steep views
    keep = np.sum(ng * _mirror(n, i), -1) >= np.minimum(0.9 * i[:, 2], 0.01)
    assert keep.mean() > 0.9
    np.testing.assert_allclose(valid_reflection_normal(ng, i, n)[keep], n[keep])


def test_a_grazing_mirror_below_the_surface_is_lifted_just_above_it():
    rng = np.random.default_rng(1)
    ng = np.tile([0.0, 0.0, 1.0], (2000, 1))
    n = _unit(ng + 0.4 * np.c_[rng.normal(size=(2000, 2)), np.zeros(2000)])  # strongly smoothed
    i = _unit(np.c_[rng.normal(size=(2000, 2)), rng.uniform(0.02, 0.3, 2000)])  # grazing views
    threshold = np.minimum(0.9 * i[:, 2], 0.01)
    bad = np.sum(ng * _mirror(n, i), -1) < threshold
    assert bad.sum() > 200
    fixed = valid_reflection_normal(ng, i, n)
    np.testing.assert_allclose(np.linalg.norm(fixed, axis=-1), 1.0, atol=1e-9)
    z = np.sum(ng * _mirror(fixed, i), -1)
    assert np.all(z[bad] >= threshold[bad] - 1e-6)  # the mirror now leaves the surface...
    assert np.all(z[bad] <= threshold[bad] + 0.05)  # ...about as steeply as the threshold asks
    # Tilted within the plane of the smooth and the geometric normal, towards the latter.
    plane = np.cross(n[bad], ng[bad])
    np.testing.assert_allclose(np.sum(fixed[bad] * plane, -1), 0.0, atol=1e-9)
    assert np.all(fixed[bad, 2] >= n[bad, 2] - 1e-12)
