"""Tests of area-uniform mesh sampling, colour sources and the splat-density rule."""

from __future__ import annotations

import numpy as np
import pytest

from c3rc_reflections.addon.core.sampling import PointSet, density_for_splats, focal_length_px, sample_mesh


def _random_mesh(n_faces: int = 40, seed: int = 0):
    """Disjoint random triangles of widely varying area, plus one zero-area face (index 0)."""
    rng = np.random.default_rng(seed)
    scale = rng.uniform(0.05, 2.0, size=(n_faces, 1, 1))
    verts = (rng.normal(size=(n_faces, 3, 3)) * scale).reshape(-1, 3)
    verts[1] = verts[0]  # face 0 degenerate
    verts[2] = 2 * verts[0]
    faces = np.arange(3 * n_faces).reshape(n_faces, 3)
    return verts, faces


def _areas(verts, faces):
    p = verts[faces]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


def _bary(points, tri):
    """Barycentrics of points in their triangles (normal equations) and the distance to the plane."""
    e1 = tri[:, 1] - tri[:, 0]
    e2 = tri[:, 2] - tri[:, 0]
    w = points - tri[:, 0]
    a = np.stack([e1, e2], axis=2)  # (n, 3, 2)
    ata = np.einsum("nki,nkj->nij", a, a)
    atw = np.einsum("nki,nk->ni", a, w)
    uv = np.linalg.solve(ata, atw[..., None])[..., 0]
    resid = np.linalg.norm(w - np.einsum("nki,ni->nk", a, uv), axis=1)
    return np.stack([1 - uv.sum(1), uv[:, 0], uv[:, 1]], axis=1), resid


def test_points_lie_on_their_faces():
    verts, faces = _random_mesh()
    ps = sample_mesh(verts, faces, count=5000, seed=1)
    assert isinstance(ps, PointSet) and len(ps) == 5000
    assert ps.positions.dtype == np.float32 and ps.positions.shape == (5000, 3)
    assert ps.normals.dtype == np.float32 and ps.colors.shape == (5000, 4)
    assert ps.face_index.dtype == np.int64
    b, resid = _bary(ps.positions.astype(np.float64), verts[faces[ps.face_index]])
    scale = np.abs(verts).max()
    assert resid.max() < 1e-5 * scale
    assert b.min() > -1e-4 and b.max() < 1 + 1e-4
    np.testing.assert_allclose(np.linalg.norm(ps.normals, axis=1), 1.0, atol=1e-5)


def test_counts_per_face_follow_area():
    verts, faces = _random_mesh(50, seed=2)
    area = _areas(verts, faces)
    n = 200_000
    ps = sample_mesh(verts, faces, count=n, seed=5)
    counts = np.bincount(ps.face_index, minlength=len(faces))
    assert counts[0] == 0  # zero-area face never sampled
    expected = n * area / area.sum()
    live = expected > 0
    chi2 = float((((counts - expected) ** 2)[live] / expected[live]).sum())
    dof = int(live.sum()) - 1
    # Mean dof, standard deviation sqrt(2 dof): a 6-sigma bound.
    assert chi2 < dof + 6 * np.sqrt(2 * dof)


def test_uniform_inside_a_face():
    verts = np.array([[0.0, 0, 0], [3, 0, 0], [0, 1, 0]])
    ps = sample_mesh(verts, [[0, 1, 2]], count=40_000, seed=3)
    b, _ = _bary(ps.positions.astype(np.float64), verts[None].repeat(len(ps), 0))
    # The corner sub-triangles {b_i > 1/2} each hold a quarter of the area; the middle one holds a quarter.
    for i in range(3):
        assert abs(np.mean(b[:, i] > 0.5) - 0.25) < 0.01
    assert abs(np.mean(np.all(b < 0.5, axis=1)) - 0.25) < 0.01


def test_deterministic_and_seeded():
    verts, faces = _random_mesh()
    a = sample_mesh(verts, faces, count=1000, seed=7)
    b = sample_mesh(verts, faces, count=1000, seed=7)
    c = sample_mesh(verts, faces, count=1000, seed=8)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.face_index, b.face_index)
    assert not np.array_equal(a.positions, c.positions)


def test_density_gives_rounded_count():
    verts, faces = _random_mesh()
    total = _areas(verts, faces).sum()
    for dens in (0.0, 1.0, 37.3, 1000.0):
        assert len(sample_mesh(verts, faces, density=dens)) == int(round(total * dens))


def test_zero_count_is_empty():
    verts, faces = _random_mesh()
    ps = sample_mesh(verts, faces, count=0)
    assert ps.positions.shape == (0, 3) and ps.colors.shape == (0, 4)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({}, "exactly one"),
        ({"count": 10, "density": 1.0}, "exactly one"),
        ({"count": -1}, "non-negative"),
        ({"count": 2.5}, "non-negative"),
        ({"density": -1.0}, "density"),
        ({"count": 5, "face_colors": np.ones((3, 3))}, "face_colors"),
        ({"count": 5, "face_colors": np.ones((40, 2))}, "channels"),
        ({"count": 5, "texture": np.ones((4, 4, 3))}, "uvs"),
        ({"count": 5, "vertex_normals": np.ones((5, 3))}, "vertex_normals"),
    ],
)
def test_bad_arguments(kwargs, match):
    verts, faces = _random_mesh()
    with pytest.raises(ValueError, match=match):
        sample_mesh(verts, faces, **kwargs)


def test_empty_and_degenerate_meshes_raise():
    with pytest.raises(ValueError, match="positive area"):
        sample_mesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), count=10)
    with pytest.raises(ValueError, match="positive area"):
        sample_mesh(np.array([[0.0, 0, 0], [1, 1, 1], [2, 2, 2]]), [[0, 1, 2]], count=10)
    with pytest.raises(ValueError):
        sample_mesh(np.array([[0.0, 0, 0], [1, 0, 0], [np.nan, 1, 0]]), [[0, 1, 2]], count=10)
    with pytest.raises(ValueError):
        sample_mesh(np.zeros((3, 3)), [[0, 1, 3]], count=10)


def _square():
    verts = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    return verts, faces


def test_face_vertex_and_corner_colours():
    verts, faces = _square()
    fc = np.array([[1.0, 0, 0], [0, 0, 1]])
    ps = sample_mesh(verts, faces, count=500, face_colors=fc)
    np.testing.assert_allclose(ps.colors[:, :3], fc[ps.face_index], atol=1e-7)
    np.testing.assert_allclose(ps.colors[:, 3], 1.0)
    # A colour linear in position is reproduced exactly by interpolation.
    vc = np.concatenate([verts[:, :2], np.full((4, 1), 0.5), np.full((4, 1), 0.25)], axis=1)
    ps = sample_mesh(verts, faces, count=500, vertex_colors=vc, face_colors=fc)
    np.testing.assert_allclose(ps.colors[:, :2], ps.positions[:, :2], atol=1e-6)
    np.testing.assert_allclose(ps.colors[:, 2:], [[0.5, 0.25]] * 500, atol=1e-7)
    # Corner colours: face 1 is uniformly green at its corners, face 0 takes its vertex colours.
    cc = np.zeros((2, 3, 3))
    cc[0] = vc[faces[0], :3]
    cc[1] = [0, 1, 0]
    for kw in ({"corner_colors": cc}, {"vertex_colors": cc}):
        ps = sample_mesh(verts, faces, count=500, face_colors=fc, **kw)
        on1 = ps.face_index == 1
        np.testing.assert_allclose(ps.colors[on1, :3], [[0, 1, 0]] * on1.sum(), atol=1e-7)
        np.testing.assert_allclose(ps.colors[~on1, :2], ps.positions[~on1, :2], atol=1e-6)


def _uvs_planar(verts, faces):
    return verts[faces][..., :2]


def test_checker_texture_and_priority():
    verts, faces = _square()
    uvs = _uvs_planar(verts, faces)
    # 4 x 4 checker of 16-texel blocks, rows bottom to top.
    idx = np.arange(64) // 16
    checker = ((idx[:, None] + idx[None, :]) % 2).astype(float)
    tex = np.stack([checker, 1 - checker, np.full_like(checker, 0.5)], axis=2)
    ps = sample_mesh(
        verts,
        faces,
        count=4000,
        uvs=uvs,
        texture=tex,
        vertex_colors=np.zeros((4, 3)),
        face_colors=np.zeros((2, 3)),
    )
    u, v = ps.positions[:, 0].astype(float), ps.positions[:, 1].astype(float)
    expect = ((np.floor(u * 4) + np.floor(v * 4)) % 2).astype(float)
    # Away from block edges (more than one texel), bilinear filtering returns the block colour exactly.
    frac_u, frac_v = (u * 4) % 1, (v * 4) % 1
    away = (np.minimum(frac_u, 1 - frac_u) > 1.5 / 16) & (np.minimum(frac_v, 1 - frac_v) > 1.5 / 16)
    assert away.sum() > 1000
    np.testing.assert_allclose(ps.colors[away, 0], expect[away], atol=1e-6)
    np.testing.assert_allclose(ps.colors[away, 1], 1 - expect[away], atol=1e-6)
    np.testing.assert_allclose(ps.colors[:, 3], 1.0)


def test_texture_bilinear_ramp_and_wrap():
    verts, faces = _square()
    uvs = _uvs_planar(verts, faces)
    w = 10
    ramp = (np.arange(w) + 0.5) / w
    tex = np.zeros((3, w, 4))
    tex[..., 0] = ramp[None, :]
    tex[..., 3] = 0.75
    ps = sample_mesh(verts, faces, count=3000, uvs=uvs, texture=tex, seed=2)
    u = ps.positions[:, 0].astype(float)
    inner = (u > 0.5 / w) & (u < 1 - 0.5 / w)
    np.testing.assert_allclose(ps.colors[inner, 0], u[inner], atol=1e-6)  # bilinear is exact on a ramp
    np.testing.assert_allclose(ps.colors[:, 3], 0.75, atol=1e-7)
    # Near u = 0 the lookup wraps to the last texel: a blend of the two end values.
    edge = u < 0.5 / w
    expect = ramp[-1] * (0.5 - u[edge] * w) + ramp[0] * (0.5 + u[edge] * w)
    np.testing.assert_allclose(ps.colors[edge, 0], expect, atol=1e-6)
    # Shifting all UVs by whole periods changes nothing.
    ps2 = sample_mesh(verts, faces, count=3000, uvs=uvs + [3.0, -2.0], texture=tex, seed=2)
    np.testing.assert_allclose(ps2.colors, ps.colors, atol=1e-5)


def test_vertex_normals_interpolated():
    verts, faces = _square()
    vn = np.array([[0.0, 0, 1], [1, 0, 1], [1, 0, 1], [0, 0, 1]]) / np.array(
        [[1.0], [2**0.5], [2**0.5], [1.0]]
    )
    ps = sample_mesh(verts, faces, count=500, vertex_normals=vn)
    n = ps.normals.astype(float)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-6)
    assert np.all(n[:, 1] == 0) and np.all(n[:, 2] > 0)
    # x component grows with x (interpolated towards the tilted right-hand normals).
    assert np.corrcoef(n[:, 0], ps.positions[:, 0])[0, 1] > 0.95
    # Without vertex normals: the face normal (+z for this counter-clockwise square).
    ps = sample_mesh(verts, faces, count=100)
    np.testing.assert_allclose(ps.normals, [[0, 0, 1]] * 100, atol=1e-7)


def test_density_rule_scaling():
    base = density_for_splats(2.0, 800.0, 5.0, 1.0)
    assert base > 0
    # Doubling the unfolded distance Z + D quarters the density; so does doubling the splat size.
    assert density_for_splats(2.0, 800.0, 10.0, 2.0) == pytest.approx(base / 4)
    assert density_for_splats(4.0, 800.0, 5.0, 1.0) == pytest.approx(base / 4)
    assert density_for_splats(2.0, 1600.0, 5.0, 1.0) == pytest.approx(base * 4)
    # Monotonic: farther needs fewer points; a stricter hole fraction needs more.
    d = density_for_splats(2.0, 800.0, 5.0, np.linspace(0, 10, 11))
    assert np.all(np.diff(d) < 0)
    assert density_for_splats(2.0, 800.0, 5.0, 1.0, hole_fraction=0.001) > base
    # Units: a grid spacing h = s (Z + D) / f with safety ln(1 / hole_fraction).
    h = 2.0 * 6.0 / 800.0
    assert base == pytest.approx(np.log(1 / 0.02) / h**2)


@pytest.mark.parametrize(
    "args, kw",
    [((0.0, 800.0, 5.0, 1.0), {}), ((2.0, -1.0, 5.0, 1.0), {}), ((2.0, 800.0, -5.0, 1.0), {}),
     ((2.0, 800.0, 0.0, 0.0), {}), ((2.0, 800.0, 5.0, 1.0), {"hole_fraction": 1.5})],
)  # fmt: skip
def test_density_rule_rejects_bad_input(args, kw):
    with pytest.raises(ValueError):
        density_for_splats(*args, **kw)


def test_density_rule_leaves_the_promised_holes():
    """Simulate the worst case (surface facing the reflected ray at distance Z + D) and count the pixels no
    splat covers: it must be close to the requested hole fraction."""
    s, f, z, d = 2, 500.0, 3.0, 1.0
    target = 0.05
    rho = density_for_splats(s, f, z, d, hole_fraction=target)
    side = 400 * (z + d) / f  # object-space side of a 400-pixel square
    rng = np.random.default_rng(0)
    n = rng.poisson(rho * side * side)
    pts = rng.uniform(0, side, size=(n, 2)) * f / (z + d)  # pixel coordinates
    cover = np.zeros((400, 400), dtype=bool)
    # A splat of s x s pixels centred on the point covers the pixels whose centres lie within s/2.
    lo = np.ceil(pts - s / 2 - 0.5).astype(int)
    for dx in range(s):
        for dy in range(s):
            ix, iy = lo[:, 0] + dx, lo[:, 1] + dy
            ok = (ix >= 0) & (ix < 400) & (iy >= 0) & (iy < 400)
            cover[ix[ok], iy[ok]] = True
    holes = 1 - cover[10:-10, 10:-10].mean()
    assert 0.6 * target < holes < 1.4 * target


def test_focal_length_px():
    assert focal_length_px(np.pi / 2, 1000) == pytest.approx(500.0)
    with pytest.raises(ValueError):
        focal_length_px(0.0, 100)
