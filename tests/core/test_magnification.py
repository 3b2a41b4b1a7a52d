"""core.magnification: the density a curved reflector's magnification asks for."""

import numpy as np
import pytest

from c3rc_reflections.addon.core.magnification import needed_density
from c3rc_reflections.addon.core.sampling import density_for_splats
from c3rc_reflections.addon.dev import shapes

FOCAL, SPLAT = 400.0, 2.0


def plane(size=8.0, n=40):
    v, f = shapes.plane(size, n)
    return v, f, np.tile([0.0, 0.0, 1.0], (len(v), 1))


def test_a_flat_mirror_gives_the_papers_rule():
    # Eye 5 above a flat mirror, a small box 2 above its centre: the unfolded distance is 5 + 2.
    v, f, n = plane()
    eye = np.array([0.0, 0.0, 5.0])
    lo, hi = np.array([-0.01, -0.01, 2.0]), np.array([0.01, 0.01, 2.02])
    got = needed_density(v, f, n, eye, FOCAL, lo, hi, SPLAT)
    want = density_for_splats(SPLAT, FOCAL, 5.0, 2.0)
    assert got == pytest.approx(want, rel=0.03)


def test_a_concave_mirror_magnifies_and_a_convex_one_minifies():
    lo, hi = np.array([-0.1, -0.1, 1.4]), np.array([0.1, 0.1, 1.6])
    eye = np.array([0.0, -0.5, 12.0])
    flat = needed_density(*plane(), eye, FOCAL, lo, hi, SPLAT)
    v, f = shapes.bowl(3.0, 96, 32, 40.0)
    concave = needed_density(v, f, (np.array([0.0, 0.0, 3.0]) - v) / 3.0, eye, FOCAL, lo, hi, SPLAT)
    assert concave > 20 * flat  # the box sits at the dish's focus
    s, sf = shapes.uv_sphere(1.0, 64, 32)
    convex = needed_density(s - [0, 0, 1.0], sf, s, eye, FOCAL, lo, hi, SPLAT)
    assert 0 < convex < flat


def test_the_quantile_orders_the_needs():
    v, f = shapes.bowl(3.0, 96, 32, 40.0)
    n = (np.array([0.0, 0.0, 3.0]) - v) / 3.0
    args = (v, f, n, np.array([0.0, -0.5, 12.0]), FOCAL, [-0.1, -0.1, 1.0], [0.1, 0.1, 1.2], SPLAT)
    low, mid, high = (needed_density(*args, quantile=q) for q in (0.1, 0.5, 0.9))
    assert low <= mid <= high and low < high


def test_an_object_no_ray_reaches_needs_nothing():
    v, f, n = plane()
    eye = np.array([0.0, 0.0, 5.0])
    assert needed_density(v, f, n, eye, FOCAL, [-1, -1, -3], [1, 1, -2], SPLAT) == 0.0  # behind it
    below = np.array([0.0, 0.0, -5.0])  # the eye behind the mirror: its triangles face away
    assert needed_density(v, f, -n, below, FOCAL, [-1, -1, -3], [1, 1, -2], SPLAT) == 0.0
    assert needed_density(v, f, -n, below, FOCAL, [-1, -1, -3], [1, 1, -2], SPLAT, two_sided=True) > 0


@pytest.mark.parametrize("bad", [dict(focal_px=0.0), dict(splat_px=-1.0), dict(quantile=0.0)])
def test_bad_arguments_are_refused(bad):
    v, f, n = plane()
    kw = dict(focal_px=FOCAL, splat_px=SPLAT) | bad
    with pytest.raises(ValueError, match="must be"):
        needed_density(v, f, n, [0, 0, 5], box_lo=[0, 0, 1], box_hi=[1, 1, 2], **kw)
