"""Tests of C3RC projection: recovery of known (a, b, t), multiple projections, chunking, degenerates."""

import numpy as np
import pytest

from c3rc_reflections.addon.core.c3rc import build_c3rcs, make_c3rcs
from c3rc_reflections.addon.core.projection import project, project_all


def _unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def _random_cams(rng, n, spread=0.4, dtype=np.float64):
    v = np.array([[0, 0, 0], [1, 0, 0], [0.3, 0.8, 0]]) + 0.15 * rng.normal(size=(n, 3, 3))
    d = _unit(np.array([0, 0, 1.0]) + spread * rng.normal(size=(n, 3, 3)))
    return make_c3rcs(v.astype(dtype), d.astype(dtype)), v, d


def _points(rng, v, d, n, t_lo=0.0, t_hi=4.0, margin=1e-3):
    b = margin + (1 - 3 * margin) * rng.dirichlet([1, 1, 1], size=n)
    t = rng.uniform(t_lo, t_hi, n)
    P = np.einsum("nj,njx->nx", b, v) + t[:, None] * np.einsum("nj,njx->nx", b, d)
    return b, t, P


def _best(r, b, t):
    err = np.max(np.abs(r.bary - b[:, None, :]), axis=-1) + np.abs(r.t - t[:, None]) / (1 + t[:, None])
    return np.where(r.valid, err, np.inf).min(axis=1)


def test_recovers_known_abt_float64():
    rng = np.random.default_rng(0)
    cams, v, d = _random_cams(rng, 3000)
    b, t, P = _points(rng, cams.v, cams.d, 3000)
    r = project(cams, np.arange(3000), P)
    assert np.max(_best(r, b, t)) < 1e-10
    # Landing position is the base point a v1 + b v2 + c v3.
    k = np.argmin(np.where(r.valid, np.abs(r.t - t[:, None]), np.inf), axis=1)
    pos = r.position[np.arange(3000), k]
    np.testing.assert_allclose(pos, np.einsum("nj,njx->nx", b, cams.v), atol=1e-10)


def test_recovers_known_abt_float32():
    rng = np.random.default_rng(1)
    cams64, v, d = _random_cams(rng, 3000)
    cams = make_c3rcs(v.astype(np.float32), d.astype(np.float32))
    b, t, P = _points(rng, cams64.v, cams64.d, 3000, margin=1e-2)
    r = project(cams, np.arange(3000), P.astype(np.float32))
    assert r.t.dtype == np.float32 and r.bary.dtype == np.float32
    assert np.quantile(_best(r, b, t), 0.999) < 1e-3


def test_planar_mirror_pinhole_exact():
    # Flat mirror z = 0, eye above the circumcentre (1, 1) of the base: the unit construction rays
    # then meet at the virtual eye at equal t, so the C3RC is an exact pinhole.
    v = np.array([[0.0, 0, 0], [2, 0, 0], [0, 2, 0]])
    eye = np.array([1.0, 1.0, 3.0])
    cams = build_c3rcs(v, np.array([[0, 1, 2]]), eye, np.tile([0, 0, 1.0], (3, 1)))
    rng = np.random.default_rng(2)
    b = rng.dirichlet([1, 1, 1], size=400)
    base = b @ v
    h = rng.uniform(0.1, 3, 400)
    # The point seen at base point X lies on the reflected ray from X.
    P = base + h[:, None] * _unit(_unit(base - eye) * [1, 1, -1])
    r = project(cams, np.zeros(400, np.int64), P)
    assert np.all(r.count == 1)
    k = np.argmax(r.valid, axis=1)
    np.testing.assert_allclose(r.position[np.arange(400), k], base, atol=1e-12)
    np.testing.assert_allclose(r.bary[np.arange(400), k], b, atol=1e-12)
    # The pinhole's double root at the virtual eye lies behind the base and is rejected.
    tau = np.linalg.norm(v[0] - eye * [1, 1, -1])
    assert np.all(r.valid | (r.t == 0) | (np.abs(r.t + tau) < 1e-6))
    assert np.all(np.where(r.valid, r.t, 0) >= 0)


def test_concave_camera_has_triple_projections():
    # Converging, twisted cameras: rays cross near t ~ 1.5, so the sweeping triangle folds and some
    # points are swept three times.
    rng = np.random.default_rng(3)
    n, m = 60, 1500
    v = np.array([[0, 0, 0], [1, 0, 0], [0.3, 0.9, 0]]) + 0.2 * rng.normal(size=(n, 3, 3))
    apex = np.array([0.4, 0.3, 1.5]) + 0.3 * rng.normal(size=(n, 1, 3))
    cams = make_c3rcs(v, apex + 0.5 * rng.normal(size=(n, 3, 3)) - v)
    b = rng.dirichlet([1, 1, 1], size=(n, m))
    t = rng.uniform(0, 6, (n, m))
    P = np.einsum("nmj,njx->nmx", b, cams.v) + t[..., None] * np.einsum("nmj,njx->nmx", b, cams.d)
    P = (P + 0.05 * rng.normal(size=P.shape)).reshape(-1, 3)
    ci = np.repeat(np.arange(n), m)
    r = project(cams, ci, P)
    assert np.count_nonzero(r.count == 3) > 0
    # Every valid projection reproduces its point exactly on its ray.
    ray = np.einsum("ksj,kjx->ksx", r.bary, cams.v[ci])
    ray += r.t[..., None] * np.einsum("ksj,kjx->ksx", r.bary, cams.d[ci])
    err = np.where(r.valid, np.linalg.norm(ray - P[:, None], axis=-1), 0)
    assert np.max(err) < 1e-9
    # Distinct valid roots of one point really are distinct rays.
    multi = r.count >= 2
    tt = np.where(r.valid[multi], r.t[multi], np.nan)
    assert np.all(np.nanmax(tt, 1) - np.nanmin(tt, 1) > 0)


def test_chunk_independence():
    rng = np.random.default_rng(4)
    cams, _, _ = _random_cams(rng, 23)
    P = rng.normal(size=(37, 3)) * 2 + [0.3, 0.3, 2]
    a = project_all(cams, P, chunk_pairs=7)
    b = project_all(cams, P, chunk_pairs=1 << 20)
    for x, y in zip((a.t, a.bary, a.valid, a.position), (b.t, b.bary, b.valid, b.position), strict=True):
        np.testing.assert_array_equal(x, y)
    ci, pi = np.meshgrid(np.arange(23), np.arange(37), indexing="ij")
    c = project(cams, ci.ravel(), P[pi.ravel()])
    np.testing.assert_array_equal(c.t.reshape(23, 37, 3), a.t)
    np.testing.assert_array_equal(c.valid.reshape(23, 37, 3), a.valid)
    assert a.count.shape == (23, 37) and a.total == int(a.valid.sum())


@pytest.mark.parametrize("dt", [np.float32, np.float64])
def test_no_nan_on_degenerate_inputs(dt):
    rng = np.random.default_rng(5)
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])
    dirs = [
        np.tile([0, 0, 1.0], (3, 1)),  # exactly parallel
        _unit(v - [0.3, 0.3, -1]),  # concurrent (pinhole behind)
        _unit([0.3, 0.3, 1] - v),  # concurrent in front: the sweeping triangle collapses at the apex
        np.array([[1, 0, 0], [1, 0, 0], [1, 0, 0.0]]),  # grazing, in the base plane
    ]
    V = np.stack([v] * len(dirs))
    cams = make_c3rcs(V.astype(dt), np.stack(dirs).astype(dt))
    P = np.concatenate(
        [
            v,  # the vertices
            [[0.3, 0.3, 1.0]],  # the apex
            [[0.2, 0.2, 0.0], [0.2, 0.2, 1e-12]],  # on the base
            [[1e4, -1e4, 3e4]],  # far
            rng.normal(size=(20, 3)),
        ]
    )
    r = project_all(cams, P.astype(dt))
    for a in (r.t, r.bary, r.position):
        assert np.all(np.isfinite(a))
    # Vertices project onto themselves at t = 0 in every camera.
    assert np.all(r.count[:3, :3] >= 1)  # the in-plane camera (last) has a flat, empty volume


def test_malformed_inputs():
    rng = np.random.default_rng(6)
    cams, _, _ = _random_cams(rng, 3)
    with pytest.raises(ValueError):
        project(cams, np.array([0, 1]), np.zeros((3, 3)))
    with pytest.raises(ValueError):
        project(cams, np.array([0, 5]), np.zeros((2, 3)))
    with pytest.raises(ValueError):
        project(cams, np.array([0.0, 1.0]), np.zeros((2, 3)))
    with pytest.raises(ValueError):
        project(cams, np.array([0, 1]), np.array([[0, 0, np.nan], [0, 0, 0]]))
    with pytest.raises(ValueError):
        project_all(cams, np.zeros((2, 2)))
    with pytest.raises(ValueError):
        project(cams, np.array([0]), np.zeros((1, 3)), bary_tol=-1.0)
