"""Tests of the vectorised cubic solver (float32 and float64)."""

import numpy as np
import pytest

from c3rc_reflections.addon.core.cubic import max_root_magnitude, solve_cubic


def _from_roots(r, lead):
    c3 = lead
    c2 = -lead * r.sum(-1)
    c1 = lead * (r[..., 0] * r[..., 1] + r[..., 1] * r[..., 2] + r[..., 0] * r[..., 2])
    c0 = -lead * r.prod(-1)
    return c0, c1, c2, c3


def _well_separated_roots(rng, n):
    r = np.sort(rng.uniform(-3, 3, size=(n, 3)), axis=1)
    keep = np.min(np.diff(r, axis=1), axis=1) > 0.3
    return r[keep]


def test_three_known_roots_float64():
    rng = np.random.default_rng(0)
    r = _well_separated_roots(rng, 4000)
    lead = rng.choice([-1, 1], len(r)) * 10 ** rng.uniform(-3, 3, len(r))
    s, m = solve_cubic(*_from_roots(r, lead))
    assert s.dtype == np.float64 and s.shape == r.shape
    assert m.all()
    np.testing.assert_allclose(s, r, rtol=0, atol=1e-9)


def test_against_np_roots_random_coefficients():
    rng = np.random.default_rng(1)
    c = rng.normal(size=(300, 4))
    s, m = solve_cubic(c[:, 0], c[:, 1], c[:, 2], c[:, 3])
    for i in range(len(c)):  # reference only: np.roots is not vectorised
        ref = np.roots(c[i, ::-1])
        ref = np.sort(ref[np.abs(ref.imag) < 1e-9].real)
        got = np.sort(s[i][m[i]])
        if len(ref) != len(got):  # only a near-double root may flip between 1 and 3 real roots
            assert np.min(np.abs(np.diff(np.sort(np.roots(c[i, ::-1]).real)))) < 1e-3
            continue
        np.testing.assert_allclose(got, ref, atol=1e-8 * max(1.0, np.abs(ref).max()))


def test_float32_known_roots_and_dtype():
    rng = np.random.default_rng(2)
    r = _well_separated_roots(rng, 4000)
    c = [x.astype(np.float32) for x in _from_roots(r, np.ones(len(r)))]
    s, m = solve_cubic(*c)
    assert s.dtype == np.float32
    assert m.all()
    np.testing.assert_allclose(s, r, atol=2e-4)


def test_degree_drop_quadratic_linear_none():
    # Quadratic (t - 1)(t - 2) with a vanishing / exactly zero leading coefficient.
    for c3 in (0.0, 1e-30, -1e-18):
        s, m = solve_cubic(2.0, -3.0, 1.0, c3)
        small = m & (np.abs(s) < 1e3)  # a -1e-18 lead also has a legitimate root near 1e18
        np.testing.assert_allclose(np.sort(s[small]), [1.0, 2.0], atol=1e-12)
        assert np.count_nonzero(m & ~small) <= 1
    # Linear 2 t - 1.
    s, m = solve_cubic(-1.0, 2.0, 0.0, 0.0)
    assert m.sum() == 1 and abs(s[m][0] - 0.5) < 1e-15
    # Constant nonzero and all zero: no roots, no NaN.
    for c in ((3.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0)):
        s, m = solve_cubic(*c)
        assert not m.any() and np.all(s == 0)


def test_tiny_leading_coefficient_keeps_finite_roots_float32():
    # c3 tiny relative: the finite roots are those of the quadratic, the huge one is dropped or huge.
    c = [np.float32(x) for x in (2.0, -3.0, 1.0, 1e-9)]
    s, m = solve_cubic(*c)
    fin = np.sort(s[m & (np.abs(s) < 1e3)])
    np.testing.assert_allclose(fin, [1.0, 2.0], atol=1e-5)


def test_multiple_roots():
    s, m = solve_cubic(-2.0, 5.0, -4.0, 1.0)  # (t-1)^2 (t-2)
    assert m.sum() >= 2
    assert np.all(np.abs(s[m] - 1) < 1e-6) or np.any(np.abs(s[m] - 2) < 1e-9)
    assert np.min(np.abs(s[m] - 2)) < 1e-9 and np.min(np.abs(s[m] - 1)) < 1e-6
    s, m = solve_cubic(-1.0, 3.0, -3.0, 1.0)  # (t-1)^3
    assert m.sum() >= 1 and np.all(np.abs(s[m] - 1) < 1e-4)


def random_coefficients(seed, decades, zero_fraction, dt, n=20000):
    """(n, 4) coefficients of random sign, magnitudes 10^-decades..10^decades, some exactly zero."""
    rng = np.random.default_rng(seed)
    mag = 10 ** rng.uniform(-decades, decades, size=(n, 4))
    mag[rng.uniform(size=mag.shape) < zero_fraction] = 0
    return (rng.choice([-1, 1], size=mag.shape) * mag).astype(dt)


@pytest.mark.parametrize("dt", [np.float32, np.float64])
def test_never_nan_extreme_magnitudes(dt):
    c = random_coefficients(3, 30, 0.2, dt)
    s, m = solve_cubic(c[:, 0], c[:, 1], c[:, 2], c[:, 3])
    assert np.all(np.isfinite(s))
    assert np.all(np.abs(s[m]) <= max_root_magnitude(dt))
    assert np.all(s[~m] == 0)


@pytest.mark.parametrize("dt", [np.float32, np.float64])
def test_reported_roots_are_roots(dt):
    c = random_coefficients(4, 3, 0.1, dt)
    s, m = solve_cubic(c[:, 0], c[:, 1], c[:, 2], c[:, 3])
    # Reported roots are roots: the residual is small relative to the size of the terms.
    cn = c.astype(np.float64) / np.max(np.abs(c.astype(np.float64)), axis=1, keepdims=True).clip(1e-300)
    x = s.astype(np.float64)
    res = np.abs(((cn[:, 3:] * x + cn[:, 2:3]) * x + cn[:, 1:2]) * x + cn[:, 0:1])
    size = ((np.abs(cn[:, 3:]) * np.abs(x) + np.abs(cn[:, 2:3])) * np.abs(x) + np.abs(cn[:, 1:2])) * np.abs(x)
    size += np.abs(cn[:, 0:1])
    ok = res <= 1e3 * np.finfo(dt).eps * size + 1e-300
    assert np.mean(ok[m]) > 0.999


def test_broadcast_and_sorted():
    s, m = solve_cubic(np.array([-6.0, 6.0]), 11.0, -6.0, 1.0)  # roots 1,2,3 for the first
    assert s.shape == (2, 3)
    np.testing.assert_allclose(s[0], [1, 2, 3], atol=1e-12)
    real = s[1][m[1]]
    assert np.all(np.diff(real) >= 0)


# -- solve_quadratic: the same contract, two slots ------------------------------------------------


def test_quadratic_known_roots_both_dtypes():
    from c3rc_reflections.addon.core.cubic import solve_quadratic

    rng = np.random.default_rng(5)
    r = np.sort(rng.uniform(-3, 3, size=(5000, 2)), axis=1)
    r = r[np.diff(r, axis=1)[:, 0] > 0.1]
    lead = rng.choice([-1, 1], len(r)) * 10 ** rng.uniform(-3, 3, len(r))
    c2, c1, c0 = lead, -lead * r.sum(1), lead * r.prod(1)
    s, m = solve_quadratic(c0, c1, c2)
    assert s.dtype == np.float64 and m.all()
    np.testing.assert_allclose(s, r, rtol=0, atol=1e-10)
    s32, m32 = solve_quadratic(*(x.astype(np.float32) for x in (c0, c1, c2)))
    assert s32.dtype == np.float32 and m32.all()
    np.testing.assert_allclose(s32, r, rtol=0, atol=2e-5 * 3)  # a few float32 ulps of |r| <= 3


def test_quadratic_agrees_with_the_cubic_solver_on_random_coefficients():
    from c3rc_reflections.addon.core.cubic import solve_quadratic

    rng = np.random.default_rng(6)
    c = rng.normal(size=(3, 20000)) * 10 ** rng.uniform(-4, 4, size=(3, 20000))
    s, m = solve_quadratic(c[0], c[1], c[2])
    sc, mc = solve_cubic(c[0], c[1], c[2], np.zeros(20000))
    assert np.array_equal(m.sum(1), mc.sum(1))
    both = m.sum(1) == 2
    np.testing.assert_allclose(s[both], sc[both][:, :2], rtol=1e-9, atol=1e-12)


def test_quadratic_stiff_cases():
    from c3rc_reflections.addon.core.cubic import solve_quadratic

    # Degree drop: a vanishing square term leaves the linear root; a huge one is dropped.
    s, m = solve_quadratic(np.array([2.0, 2.0, 1.0, 0.0]), np.array([-1.0, -1.0, 0.0, 0.0]),
                           np.array([0.0, 1e-40, 0.0, 0.0]))  # fmt: skip
    assert m[0].sum() == 1 and s[0][m[0]][0] == pytest.approx(2.0)
    assert m[1].sum() == 1 and s[1][m[1]][0] == pytest.approx(2.0)  # the other root, 1e40, is dropped
    assert not m[2].any() and not m[3].any()  # a nonzero constant; all zero (every t): no roots
    # A double root in both slots, exactly; complex roots none.
    s, m = solve_quadratic(np.array([1.0, 1.0]), np.array([-2.0, 0.0]), np.array([1.0, 1.0]))
    assert m[0].all() and np.array_equal(s[0], [1.0, 1.0]) and not m[1].any()
    # No overflow or NaN at extreme magnitudes, float32 included.
    for dt in (np.float32, np.float64):
        big = np.finfo(dt).max / 4
        s, m = solve_quadratic(
            np.array([-big / 2], dt), np.array([big / 2], dt), np.array([big], dt)
        )  # (t + 1)(t - 0.5)
        assert np.isfinite(s).all() and m.all()
        np.testing.assert_allclose(np.sort(s[0]), [-1.0, 0.5], rtol=1e-5)
    # Cancellation: roots 1e-8 and 1e8 both to full relative precision in float64.
    s, m = solve_quadratic(np.array([1.0]), np.array([-(1e8 + 1e-8)]), np.array([1.0]))
    np.testing.assert_allclose(s[0], [1e-8, 1e8], rtol=1e-14)
