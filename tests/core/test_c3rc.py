"""Tests of C3RC construction: reflected rays, welded normals, degenerate triangles, coefficients."""

import numpy as np
import pytest

from c3rc_reflections.addon.core.c3rc import build_c3rcs, make_c3rcs, reflect_directions, weld_vertex_normals


def _unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def test_reflect_law():
    rng = np.random.default_rng(0)
    eye = np.array([0.3, -0.2, 5.0])
    pos = rng.normal(size=(500, 3))
    nrm = rng.normal(size=(500, 3)) * 3.0  # not unit on purpose
    r = reflect_directions(eye, pos, nrm)
    n = _unit(nrm)
    i = _unit(pos - eye)
    np.testing.assert_allclose(np.linalg.norm(r, axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(np.sum(r * n, 1), -np.sum(i * n, 1), atol=1e-14)  # angle in = angle out
    np.testing.assert_allclose(np.sum(np.cross(i, n) * r, 1), 0.0, atol=1e-14)  # coplanar


def test_reflect_degenerate_finite():
    r = reflect_directions(
        np.zeros(3), np.array([[0.0, 0, 0], [1.0, 0, 0]]), np.array([[0, 0, 1.0], [0, 0, 0.0]])
    )
    assert np.all(np.isfinite(r))
    np.testing.assert_allclose(r[1], [1, 0, 0])  # zero normal: unreflected
    np.testing.assert_allclose(r[0], [0, 0, 1])  # eye at the vertex: head-on


def _two_patch_grid():
    """A bumpy height field split into two patches whose seam vertices are duplicated (unwelded)."""
    xs = np.linspace(0, 1, 5)
    patches = []
    for x0, x1 in ((0.0, 0.5), (0.5, 1.0)):
        gx, gy = np.meshgrid(np.linspace(x0, x1, 3), xs, indexing="ij")
        z = 0.2 * np.sin(3 * gx) * np.cos(2 * gy)
        patches.append(np.stack([gx, gy, z], -1))
    verts, faces, off = [], [], 0
    for p in patches:
        nx, ny, _ = p.shape
        verts.append(p.reshape(-1, 3))
        idx = np.arange(nx * ny).reshape(nx, ny) + off
        a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
        faces += [np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)]
        off += nx * ny
    return np.concatenate(verts), np.concatenate(faces)


def test_weld_shares_normals_across_seam():
    v, f = _two_patch_grid()
    welded, n = weld_vertex_normals(v, f, tol=1e-6)
    assert welded.shape == (len(v),) and n.shape == (len(v), 3)
    seam = np.flatnonzero(np.isclose(v[:, 0], 0.5))
    assert len(seam) == 10  # 5 positions, each twice
    for i in seam:  # few fixed seam vertices, test-only loop
        twins = np.flatnonzero(np.all(np.abs(v - v[i]) < 1e-9, axis=1))
        assert len(twins) == 2
        assert welded[twins[0]] == welded[twins[1]] == twins.min()
        np.testing.assert_array_equal(n[twins[0]], n[twins[1]])
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    # Unwelded normals would differ at the seam: the welded ones are the area-weighted average.
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    acc = np.zeros_like(v)
    np.add.at(acc, welded[f].ravel(), np.repeat(fn, 3, axis=0))
    np.testing.assert_allclose(n[seam], _unit(acc[welded[seam]]), atol=1e-12)


def test_build_shares_construction_rays_across_seam():
    v, f = _two_patch_grid()
    eye = np.array([0.4, 0.3, 3.0])
    cams = build_c3rcs(v, f, eye)
    assert cams.count == len(f)
    pos = cams.v.reshape(-1, 3)
    dirs = cams.d.reshape(-1, 3)
    key = np.round(pos * 1e6).astype(np.int64)
    _, inv = np.unique(key, axis=0, return_inverse=True)
    inv = np.asarray(inv).reshape(-1)
    # Every corner at the same position has the same construction ray.
    ref = np.zeros((inv.max() + 1, 3))
    ref[inv] = dirs
    np.testing.assert_allclose(dirs, ref[inv], atol=1e-14)


def test_coefficients_match_determinant():
    rng = np.random.default_rng(1)
    v = rng.normal(size=(50, 3, 3))
    d = rng.normal(size=(50, 3, 3))
    cams = make_c3rcs(v, d)
    P = rng.normal(size=(50, 3)) * 3
    s = rng.uniform(-2, 2, size=50)
    w = (P - cams.v[:, 0]) / cams.L[:, None]
    c = np.einsum("nkx,nx->nk", cams.coef_a, w) + cams.coef_b
    poly = ((c[:, 3] * s + c[:, 2]) * s + c[:, 1]) * s + c[:, 0]
    u = cams.v + (s * cams.L)[:, None, None] * cams.d
    det = np.linalg.det(np.stack([u[:, 1] - u[:, 0], u[:, 2] - u[:, 0], P - u[:, 0]], axis=1))
    np.testing.assert_allclose(poly * cams.L**3, det, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(cams.d, axis=-1), 1.0)


@pytest.mark.parametrize("dt", [np.float32, np.float64])
def test_a_subset_derives_the_same_cubic_whether_or_not_its_parent_had(dt):
    """The cubic's arrays are derived on first use: a subset taken before its parent derived them and
    one taken after (which keeps the parent's rows) hold the same arrays, as a fresh set does."""
    rng = np.random.default_rng(5)
    v, d = rng.normal(size=(40, 3, 3)), rng.normal(size=(40, 3, 3))
    idx = rng.permutation(40)[:17]
    before = make_c3rcs(v, d, dtype=dt).subset(idx)
    parent = make_c3rcs(v, d, dtype=dt)
    _ = parent.coef_a
    after = parent.subset(idx)
    fresh = make_c3rcs(v[idx], d[idx], dtype=dt)
    for name in ("L", "coef_a", "coef_b", "n0", "n1", "n2"):
        want = getattr(fresh, name)
        for got in (before, after):
            assert getattr(got, name).dtype == dt
            np.testing.assert_array_equal(getattr(got, name), want, err_msg=name)


def test_degenerate_rules_and_counts():
    v = np.array(
        [
            [0, 0, 0], [1, 0, 0], [0, 1, 0],  # good, faces +z
            [2, 0, 0], [3, 0, 0], [4, 0, 0],  # collinear: zero area
            [0, 0, 0], [0, 1, 0], [1, 0, 0],  # back-facing (-z)
            [0, 0, 5], [1, 0, 5], [0, 1, 5],  # eye in its plane
        ],
        float,
    )  # fmt: skip
    f = np.arange(12).reshape(4, 3)
    eye = np.array([0.2, 0.2, 5.0])
    normals = np.tile([0.0, 0.0, 1.0], (12, 1))
    normals[0] = 0  # zero normal -> face normal
    normals[1] = [0, 0, -1]  # flipped -> flipped back
    cams = build_c3rcs(v, f, eye, normals)
    assert cams.count == 1 and cams.tri.tolist() == [0]
    assert cams.skipped["degenerate"] == 1
    assert cams.skipped["backfacing"] == 1
    assert cams.skipped["eye_on_plane"] == 1
    assert cams.skipped["zero_normal"] == 1 and cams.skipped["flipped_normal"] == 1
    for a in (cams.v, cams.d, cams.coef_a, cams.coef_b, cams.L):
        assert np.all(np.isfinite(a))
    # Planar mirror: every ray reflects about +z.
    i = _unit(cams.v[0] - eye)
    np.testing.assert_allclose(cams.d[0], i * [1, 1, -1], atol=1e-14)
    two = build_c3rcs(v, f, eye, normals, cull_backfacing=False)
    assert two.count == 2 and sorted(two.tri.tolist()) == [0, 2]
    # Two-sided: the back-facing triangle reflects towards the eye's side too.
    k = int(np.flatnonzero(two.tri == 2)[0])
    assert np.all(two.d[k][:, 2] > 0)


def test_build_float32_and_no_nan_on_degenerate_only():
    v = np.zeros((3, 3), np.float32)
    cams = build_c3rcs(v, np.array([[0, 1, 2]]), np.array([0, 0, 1], np.float32))
    assert cams.count == 0 and cams.skipped["degenerate"] == 1
    rng = np.random.default_rng(2)
    v = rng.normal(size=(30, 3)).astype(np.float32)
    f = rng.integers(0, 30, size=(40, 3))
    cams = build_c3rcs(v, f, np.array([0, 0, 6], np.float32))
    assert cams.v.dtype == np.float32 and cams.coef_a.dtype == np.float32
    assert all(np.all(np.isfinite(a)) for a in (cams.v, cams.d, cams.coef_a, cams.coef_b))
    assert (
        cams.count + cams.skipped["degenerate"] + cams.skipped["backfacing"] + cams.skipped["eye_on_plane"]
        == 40
    )


def test_malformed_inputs():
    v = np.eye(3)
    f = np.array([[0, 1, 2]])
    with pytest.raises(ValueError):
        build_c3rcs(v[:, :2], f, np.zeros(3))
    with pytest.raises(ValueError):
        build_c3rcs(v, np.array([[0, 1, 3]]), np.zeros(3))
    with pytest.raises(ValueError):
        build_c3rcs(v, f, np.array([0, 0, np.nan]))
    with pytest.raises(ValueError):
        build_c3rcs(v, f.astype(float), np.zeros(3))
    with pytest.raises(ValueError):
        make_c3rcs(np.zeros((2, 3, 3)), np.zeros((2, 3, 3)))
    with pytest.raises(ValueError):
        weld_vertex_normals(v, f, tol=0.0)
    with pytest.raises(ValueError):
        reflect_directions(np.zeros(3), np.ones((2, 3)), np.ones((3, 3)))


def test_construction_rays_never_point_into_their_triangle():
    """A grazing view of a smooth normal tilted away from the eye would mirror the eye ray into the
    triangle (the camera would show what lies behind the mirror); the construction ray is made as
    Cycles makes its mirror ray (core/valid_reflection.py): just above the triangle. Corners whose
    mirror already clears it keep the plain reflection."""
    from c3rc_reflections.addon.core.c3rc import build_c3rcs

    v = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    f = np.array([[0, 1, 2]])
    eye = np.array([0.3, -6.0, 0.4])  # low over the triangle (z up): a grazing view
    tilt = np.radians(25.0)
    n = np.array([[0.0, 0.0, 1.0], [0.0, np.sin(tilt), np.cos(tilt)], [0.0, 0.0, 1.0]])  # corner 1 leans away
    plain = build_c3rcs(v, f, eye, n, valid_reflection=False)
    valid = build_c3rcs(v, f, eye, n)
    assert plain.d[0, 1, 2] < 0.0  # mirrored about the leaning normal: into the triangle
    to_eye = (eye - v[1]) / np.linalg.norm(eye - v[1])
    assert valid.d[0, 1, 2] >= min(0.9 * to_eye[2], 0.01) - 1e-12  # just above it, as Cycles
    assert valid.skipped["tilted_normal"] == 1 and plain.skipped["tilted_normal"] == 0
    np.testing.assert_array_equal(valid.d[0, [0, 2]], plain.d[0, [0, 2]])  # the others untouched
    # The tilt stays within the plane of the two normals: the ray keeps its sideways component sign.
    assert np.sign(valid.d[0, 1, 1]) == np.sign(plain.d[0, 1, 1])
