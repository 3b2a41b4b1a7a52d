"""Tests of the sweeping-triangle analysis: where multiple projections are possible."""

import numpy as np

from c3rc_reflections.addon.core.c3rc import make_c3rcs
from c3rc_reflections.addon.core.projection import project
from c3rc_reflections.addon.core.sweeping import multi_projection_intervals, ray_side_quadratics


def _unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


BASE = np.array([[0, 0, 0], [1, 0, 0], [0.3, 0.9, 0.0]])


def test_divergent_cameras_impossible():
    rng = np.random.default_rng(0)
    n = 200
    v = BASE + 0.1 * rng.normal(size=(n, 3, 3))
    apex = v.mean(1, keepdims=True) - [0, 0, 1.0] * rng.uniform(0.2, 3, (n, 1, 1))
    cams = make_c3rcs(v, v - apex)  # rays diverge from a point behind the base
    mp = multi_projection_intervals(cams)
    assert not mp.possible.any()
    assert np.all(np.isnan(mp.t_lo)) and np.all(mp.n_intervals == 0)


def test_converging_camera_interval():
    # Rays from a triangle towards a common apex at height h: each ray's side changes at the apex,
    # where the sweeping triangle collapses; with a twist the crossing spreads into an interval.
    v = BASE.copy()
    h = 2.0
    apex = np.array([0.4, 0.3, h])
    L = np.max(np.linalg.norm(v - np.roll(v, 1, axis=0), axis=1))
    exact = make_c3rcs(v[None], (apex - v)[None])
    q = ray_side_quadratics(exact)[0]
    # Pure convergence: no ray passes to the back side before the apex.
    t_apex = np.linalg.norm(apex - v, axis=1)  # unit rays reach the apex at different t
    assert np.all(q[:, 0] > 0)
    # Aim the rays at different heights above the apex: they cross pairwise at different t.
    twisted = make_c3rcs(v[None], (apex + np.array([[0, 0, 0.5], [0, 0, 0.0], [0, 0, -0.5]]) - v)[None])
    mp = multi_projection_intervals(twisted)
    assert mp.possible[0] and mp.n_intervals[0] >= 1
    lo, hi = mp.t_lo[0, 0], mp.t_hi[0, 0]
    assert 0 < lo < hi
    # The flip happens around the apex distance.
    assert lo < t_apex.max() * 1.5 and hi > t_apex.min() * 0.5
    # Inside the interval some ray is on the back side; just outside all are in front.
    qq = ray_side_quadratics(twisted)[0]
    g = lambda t: qq[:, 0] + (t / L) * qq[:, 1] + (t / L) ** 2 * qq[:, 2]  # noqa: E731
    assert g(0.5 * (lo + hi)).min() < 0
    assert g(lo * 0.99).min() > 0 and (not np.isfinite(hi) or g(hi * 1.01).min() > 0)


def test_brute_force_multi_projections_inside_intervals():
    rng = np.random.default_rng(1)
    n, m = 80, 1500
    v = BASE + 0.2 * rng.normal(size=(n, 3, 3))
    apex = np.array([0.4, 0.3, 1.5]) + 0.3 * rng.normal(size=(n, 1, 3))
    d = apex + 0.5 * rng.normal(size=(n, 3, 3)) - v
    d[: n // 4] = _unit([0, 0, 1.0] + 0.3 * rng.normal(size=(n // 4, 3, 3)))  # divergent-ish too
    cams = make_c3rcs(v, d)
    mp = multi_projection_intervals(cams)
    assert mp.possible.any() and not mp.possible.all()
    b = rng.dirichlet([1, 1, 1], size=(n, m)) * 1.04 - 0.013
    t = rng.uniform(0, 6, (n, m))
    P = np.einsum("nmj,njx->nmx", b, cams.v) + t[..., None] * np.einsum("nmj,njx->nmx", b, cams.d)
    P = (P + 0.05 * rng.normal(size=P.shape)).reshape(-1, 3)
    ci = np.repeat(np.arange(n), m)
    r = project(cams, ci, P)
    multi = r.count >= 2
    assert np.count_nonzero(multi) > 50
    # Cameras reported impossible never show two valid roots for one point.
    assert not np.any(multi & ~mp.possible[ci])
    # A point with >= 2 valid projections has a valid root inside a reported interval.
    inside = mp.contains(ci, r.t, rel_tol=1e-9) & r.valid
    assert np.all(inside.any(axis=1)[multi])


def test_twisted_camera_brute_force_multi_only_inside():
    v = BASE.copy()
    d = np.array([0.4, 0.3, 2.0]) + np.array([[0, 0, 0.5], [0, 0, 0.0], [0, 0, -0.5]]) - v
    cams = make_c3rcs(v[None], d[None])
    mp = multi_projection_intervals(cams)
    rng = np.random.default_rng(2)
    b = rng.dirichlet([1, 1, 1], size=40000)
    t = rng.uniform(0.0, 1.5 * mp.t_hi[0, 0], 40000)
    P = b @ cams.v[0] + t[:, None] * (b @ cams.d[0]) + 0.01 * rng.normal(size=(40000, 3))
    r = project(cams, np.zeros(len(P), np.int64), P)
    multi = r.count >= 2
    assert multi.sum() > 10
    inside = mp.contains(np.zeros(len(P), np.int64), r.t, rel_tol=1e-9) & r.valid
    assert np.all(inside.any(axis=1)[multi])
