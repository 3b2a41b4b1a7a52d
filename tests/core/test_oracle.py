"""Tests of the exact sphere-mirror reflection oracle (Alhazen's problem)."""

import numpy as np
import pytest

from c3rc_reflections.addon.dev.oracle import sphere_reflection_points


def _unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


C = np.array([0.3, -0.2, 0.5])
R = 1.3
EYE = np.array([0.5, 0.1, 6.0])


def _points(rng, n):
    q = _unit(rng.normal(size=(n, 3)))
    return C + q * rng.uniform(1.05 * R, 5 * R, (n, 1))


def test_reflection_law():
    rng = np.random.default_rng(0)
    P = _points(rng, 3000)
    X, ok = sphere_reflection_points(C, R, EYE, P)
    assert ok.sum() > 1000 and (~ok).sum() > 100
    X, P = X[ok], P[ok]
    n = (X - C) / R
    np.testing.assert_allclose(np.linalg.norm(X - C, axis=1), R, atol=1e-12)
    ie, ip = _unit(EYE - X), _unit(P - X)
    assert np.max(np.abs(np.sum(ie * n, 1) - np.sum(ip * n, 1))) < 1e-9  # angle in = angle out
    assert np.max(np.abs(np.sum(np.cross(ie, ip) * n, 1))) < 1e-9  # coplanar
    assert np.all(np.sum(ie * n, 1) >= -1e-12) and np.all(np.sum(ip * n, 1) >= -1e-12)  # visible side


def test_against_brute_force_ray_tracing():
    # Trace a dense fan of eye rays against the exact sphere, reflect, and keep the ray that passes
    # closest to each point: its hit point must agree with the oracle to the fan's resolution.
    rng = np.random.default_rng(1)
    P = _points(rng, 25)
    X, ok = sphere_reflection_points(C, R, EYE, P)
    fwd = _unit(C - EYE)
    half = np.arcsin(R / np.linalg.norm(C - EYE))
    g = np.linspace(-half, half, 701)
    ax = _unit(np.cross(fwd, [1.0, 0, 0]))
    ay = np.cross(fwd, ax)
    gx, gy = np.meshgrid(np.tan(g), np.tan(g))
    dirs = _unit(fwd + gx.reshape(-1, 1) * ax + gy.reshape(-1, 1) * ay)
    oc = EYE - C
    bq = dirs @ oc
    disc = bq**2 - (oc @ oc - R * R)
    hit = disc > 0
    dirs, bq, disc = dirs[hit], bq[hit], disc[hit]
    H = EYE + (-bq - np.sqrt(disc))[:, None] * dirs
    n = (H - C) / R
    refl = dirs - 2 * np.sum(dirs * n, 1, keepdims=True) * n
    step = 2 * half / 700 * np.linalg.norm(C - EYE)
    for k in np.flatnonzero(ok):  # a few points, test only
        w = P[k] - H
        along = np.sum(w * refl, 1)
        dist = np.linalg.norm(w - along[:, None] * refl, axis=1)
        dist = np.where(along > 0, dist, np.inf)
        j = np.argmin(dist)
        assert np.linalg.norm(H[j] - X[k]) < 5 * step


def test_invalid_cases_and_errors():
    axis = _unit(EYE - C)
    X, ok = sphere_reflection_points(C, R, EYE, np.array([C, C - 3 * R * axis, C + 2 * R * axis]))
    assert ok.tolist() == [False, False, True]  # inside; hidden behind; on the axis in front
    np.testing.assert_allclose(X[2], C + axis * R, atol=1e-12)
    assert np.all(np.isfinite(X))
    with pytest.raises(ValueError):
        sphere_reflection_points(C, R, C, np.zeros((1, 3)))
    with pytest.raises(ValueError):
        sphere_reflection_points(C, -1.0, EYE, np.zeros((1, 3)))
    with pytest.raises(ValueError):
        sphere_reflection_points(C, R, EYE, np.zeros((1, 2)))
