"""The projection's magnification against finite differences of the projection itself."""

import numpy as np

from c3rc_reflections.addon.core.c3rc import make_c3rcs
from c3rc_reflections.addon.core.footprint import (
    disc_footprint_px,
    projection_jacobian,
    sigma_max,
    sphere_footprint_px,
)
from c3rc_reflections.addon.core.projection import project
from c3rc_reflections.addon.core.views import look_at, perspective, to_pixels

VIEW_PROJ = perspective(np.radians(40.0), 1.0, 0.1, 100.0) @ look_at((0.3, -6.0, 1.0), (0.0, 0.0, 0.0))
SIZE = (512, 512)


def cameras(n, seed=0):
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(n, 3, 3)) * 0.3
    d = rng.normal(size=(n, 3, 3)) * 0.2 + np.array([0.0, -1.0, 0.3])
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    bary = rng.dirichlet([2.0, 2.0, 2.0], n)
    t = rng.uniform(0.5, 3.0, n)
    P = np.einsum("kj,kjx->kx", bary, v) + t[:, None] * np.einsum("kj,kjx->kx", bary, d)
    return make_c3rcs(v, d), P


def image_px(cams, idx, P, want_b):
    """Pixel of the projection of P nearest the barycentrics ``want_b``."""
    r = project(cams, idx, P)
    err = np.where(r.valid, np.abs(r.bary - want_b[:, None]).sum(-1), np.inf)
    k = np.argmin(err, 1)
    rows = np.arange(len(P))
    return (
        to_pixels(r.position[rows, k], VIEW_PROJ, SIZE),
        r.bary[rows, k],
        r.t[rows, k],
        np.isfinite(err[rows, k]),
    )


def test_the_jacobian_is_the_derivative_of_the_projection():
    cams, P = cameras(400)
    idx = np.arange(len(P))
    px, bary, t, ok = image_px(cams, idx, P, np.full((len(P), 3), 1 / 3))
    J = projection_jacobian(cams, idx, bary, t, VIEW_PROJ, SIZE)
    h = 1e-6
    for axis in range(3):
        dP = np.zeros(3)
        dP[axis] = h
        px2, _, _, ok2 = image_px(cams, idx, P + dP, bary)
        px0, _, _, ok0 = image_px(cams, idx, P - dP, bary)
        fd = (px2 - px0) / (2 * h)  # central differences: exact to second order
        ok2 &= ok0
        # Next to a fold the magnification is huge and a finite step is no derivative: leave those out.
        good = ok & ok2 & (sigma_max(np.where(np.isfinite(J), J, 0.0)) < 1e4) & np.isfinite(J[:, 0, 0])
        assert good.mean() > 0.95
        np.testing.assert_allclose(J[good, :, axis], fd[good], rtol=1e-3, atol=1e-3 * np.abs(fd[good]).max())


def test_footprints_bound_what_offsets_do():
    cams, P = cameras(200, seed=1)
    idx = np.arange(len(P))
    px, bary, t, ok = image_px(cams, idx, P, np.full((len(P), 3), 1 / 3))
    J = projection_jacobian(cams, idx, bary, t, VIEW_PROJ, SIZE)
    rng = np.random.default_rng(2)
    r = 1e-4
    ball = sphere_footprint_px(J, r)
    n = np.tile([0.0, 0.0, 1.0], (len(P), 1))
    disc = disc_footprint_px(J, n, r)
    assert np.all(disc[ok] <= ball[ok] * (1 + 1e-9))  # a disc is inside its ball
    for _ in range(5):  # random offsets of length r move the image by at most the ball's bound
        u = rng.normal(size=(len(P), 3))
        u *= r / np.linalg.norm(u, axis=1, keepdims=True)
        px2, _, _, ok2 = image_px(cams, idx, P + u, bary)
        moved = np.linalg.norm(px2 - px, axis=1)
        good = ok & ok2
        assert np.all(moved[good] <= ball[good] * 1.01 + 1e-6)


def test_sigma_max_is_the_largest_singular_value():
    m = np.random.default_rng(3).normal(size=(50, 2, 3))
    np.testing.assert_allclose(sigma_max(m), np.linalg.svd(m, compute_uv=False)[:, 0], rtol=1e-10)
