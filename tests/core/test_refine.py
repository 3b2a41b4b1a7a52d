"""Construction-ray refinement (core/refine.py): where a coarse smooth reflector's interpolated rays stray
from the exact reflection, its cameras split into pieces that tile them and follow the exact field."""

import numpy as np

from c3rc_reflections.addon.core import refine as RF
from c3rc_reflections.addon.core.c3rc import build_c3rcs
from c3rc_reflections.addon.core.valid_reflection import valid_reflection_normal
from c3rc_reflections.addon.core.views import look_at, perspective
from c3rc_reflections.addon.dev import shapes

EYE = np.array([0.2, -4.5, 2.8])
VIEWPORT = (256, 256)


def _view_proj():
    return perspective(np.radians(40.0), 1.0, 0.05, 100.0) @ look_at(EYE, (0.0, 0.0, 0.5))


def _refined(v, f, n, reach=10.0, **kw):
    cams = build_c3rcs(v, f, EYE, n)
    normals = RF.corner_normals(cams, n[f[cams.tri]])
    out, split = RF.refine_cameras(
        cams, normals, EYE, _view_proj(), VIEWPORT, np.full(cams.count, reach), min_footprint_px=0.5, **kw
    )
    return cams, out, split


def _exact(p, w, tri_normals, ng):
    """Cycles' reflected ray at points p (M, 3) with barycentrics w (M, 3) of triangles with corner
    normals (M, 3, 3) and unit face normals ng (M, 3)."""
    nn = np.einsum("mi,mij->mj", w, tri_normals)
    nn /= np.linalg.norm(nn, axis=1, keepdims=True)
    i = EYE - p
    i /= np.linalg.norm(i, axis=1, keepdims=True)
    nn = valid_reflection_normal(ng, i, nn)
    r = -i + 2 * np.einsum("ij,ij->i", i, nn)[:, None] * nn
    return r / np.linalg.norm(r, axis=1, keepdims=True)


def _worst_angle(cams, tri_normals, ng, parent_v):
    """The largest angle between a camera's interpolated ray and the exact one at 10 points inside it."""
    rng = np.random.default_rng(0)
    w = rng.dirichlet(np.ones(3), size=(cams.count, 10))
    p = np.einsum("nki,nij->nkj", w, cams.v)
    lin = np.einsum("nki,nij->nkj", w, cams.d)
    lin /= np.linalg.norm(lin, axis=-1, keepdims=True)
    # The points' barycentrics in their triangle (the parent the normals belong to).
    e1, e2 = parent_v[:, 1] - parent_v[:, 0], parent_v[:, 2] - parent_v[:, 0]
    g = np.stack([e1, e2], axis=-1)  # (N, 3, 2)
    uv = np.einsum("nij,nkj->nki", np.linalg.pinv(g), p - parent_v[:, None, 0])
    wt = np.concatenate([1 - uv.sum(-1, keepdims=True), uv], axis=-1)
    ex = _exact(
        p.reshape(-1, 3), wt.reshape(-1, 3), np.repeat(tri_normals, 10, axis=0), np.repeat(ng, 10, axis=0)
    )
    cos = np.clip(np.einsum("ij,ij->i", ex, lin.reshape(-1, 3)), -1.0, 1.0)
    return float(np.degrees(np.arccos(cos)).max())


def test_a_coarse_tubes_cameras_split_into_pieces_that_tile_them_and_follow_the_exact_rays():
    v, f, n = shapes.tube()
    cams, out, split = _refined(v, f, n)
    assert split > 0.8 * cams.count and out.count > 4 * cams.count
    assert out.v.dtype == cams.v.dtype and np.all(np.diff(out.tri) >= 0)  # pieces follow their camera
    # The pieces tile each triangle: their areas sum to its area, their corners lie in its plane.
    area = 0.5 * np.linalg.norm(np.cross(out.v[:, 1] - out.v[:, 0], out.v[:, 2] - out.v[:, 0]), axis=1)
    parent_area = 0.5 * np.linalg.norm(
        np.cross(cams.v[:, 1] - cams.v[:, 0], cams.v[:, 2] - cams.v[:, 0]), axis=1
    )
    assert np.allclose(np.bincount(np.searchsorted(cams.tri, out.tri), weights=area), parent_area)
    p = np.asarray(v, np.float64)[f[out.tri]]
    fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    assert np.abs(np.einsum("nij,nj->ni", out.v - p[:, :1], fn)).max() < 1e-9
    # Their rays: the worst angle from the exact reflection inside a camera falls several times over.
    ng = fn / np.linalg.norm(fn, axis=1, keepdims=True)
    whole = _worst_angle(cams, n[f[cams.tri]], ng[np.searchsorted(out.tri, cams.tri)], v[f[cams.tri]])
    pieces = _worst_angle(out, n[f[out.tri]], ng, p)
    assert pieces < whole / 3, (whole, pieces)  # measured 6.6 and 1.7 degrees


def test_a_fine_sphere_splits_no_camera():
    v, f = shapes.uv_sphere(1.0, 96, 48)
    cams, out, split = _refined(v, f, v.copy())
    assert split == 0 and out is cams


def test_nothing_far_to_reflect_splits_nothing():
    v, f, n = shapes.tube()
    _, out, split = _refined(v, f, n, reach=0.0)
    assert split == 0


def test_the_new_cameras_stay_within_the_budget(monkeypatch):
    monkeypatch.setattr(RF, "EXTRA_FLOOR", 30)
    monkeypatch.setattr(RF, "EXTRA_PER_CAMERA", 0)
    v, f, n = shapes.tube()
    cams, out, split = _refined(v, f, n)
    assert 0 < split <= 10 and out.count - cams.count <= 30


def test_fixed_cameras_never_split():
    v, f, n = shapes.tube()
    cams = build_c3rcs(v, f, EYE, n)
    fixed = np.zeros(cams.count, bool)
    fixed[::2] = True
    out, split = RF.refine_cameras(
        cams, RF.corner_normals(cams, n[f[cams.tri]]), EYE, _view_proj(), VIEWPORT,
        np.full(cams.count, 10.0), min_footprint_px=0.5, fixed=fixed,
    )  # fmt: skip
    pieces = np.bincount(np.searchsorted(cams.tri, out.tri), minlength=cams.count)
    assert np.all(pieces[fixed] == 1) and np.all(pieces[~fixed] > 1) and split == (~fixed).sum()


def test_the_bound_grows_with_the_rays_straying_and_with_reach():
    v, f, n = shapes.tube()
    cams = build_c3rcs(v, f, EYE, n)
    mid = np.stack([0.5 * (cams.d[:, a] + cams.d[:, b]) for a, b in RF._EDGES], axis=1)
    mid /= np.linalg.norm(mid, axis=-1, keepdims=True)
    vp, reach = _view_proj(), np.full(cams.count, 10.0)
    assert np.allclose(RF.ray_error_px(cams.v, cams.d, mid, vp, VIEWPORT, reach), 0.0)  # no straying
    bent = mid + 0.01 * np.cross(mid, [0.0, 0.0, 1.0])
    bent /= np.linalg.norm(bent, axis=-1, keepdims=True)
    near = RF.ray_error_px(cams.v, cams.d, bent, vp, VIEWPORT, reach / 10)
    far = RF.ray_error_px(cams.v, cams.d, bent, vp, VIEWPORT, reach)
    assert np.all(far > 0) and np.all(far >= near)
