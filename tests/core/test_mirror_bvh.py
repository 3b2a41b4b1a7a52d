"""The reflectors' triangle hierarchy (core/mirror_bvh.py): its rays against brute force, its tables."""

import numpy as np
import pytest

from c3rc_reflections.addon.core import mirror_bvh as B
from c3rc_reflections.addon.core.c3rc import weld_vertex_normals
from c3rc_reflections.addon.core.frame import Reflector
from c3rc_reflections.addon.core.views import look_at, perspective
from c3rc_reflections.addon.dev import shapes


def _brute(v, f, o, d, t_min=0.0, skip=None):
    """Every (ray, triangle) pair: the nearest t and its triangle."""
    n = len(o)
    r, t = np.repeat(np.arange(n), len(f)), np.tile(np.arange(len(f)), n)
    hit, _, _ = B.triangle_hits(o[r], d[r], v[f[t, 0]], v[f[t, 1]], v[f[t, 2]], np.full(len(r), t_min))
    hit = hit.reshape(n, len(f))
    if skip is not None:
        hit[np.arange(n), skip] = np.inf
    return hit.min(axis=1), np.where(np.isfinite(hit.min(axis=1)), hit.argmin(axis=1), -1)


@pytest.mark.parametrize(
    "shape",
    [shapes.torus(1.0, 0.35, 24, 12), shapes.bowl(2.0, 24, 8, 60.0), shapes.box((1.0, 2.0, 0.5))],
)
@pytest.mark.parametrize("leaf_size", [1, 4, 7])
def test_nearest_hits_match_every_pair(shape, leaf_size):
    v, f = shape
    bvh = B.build_bvh(v, f, leaf_size)
    rng = np.random.default_rng(leaf_size)
    # Rays from around the shape towards points on it (most hit), and random ones (most miss).
    o = rng.normal(size=(400, 3)) * 2.5
    target = v[rng.integers(0, len(v), 400)] + rng.normal(size=(400, 3)) * 0.05
    d = np.r_[target[:200] - o[:200], rng.normal(size=(200, 3))]
    t, tri, uv = B.intersect(bvh, v, f, o, d)
    want_t, want_tri = _brute(v, f, o, d)
    assert np.isfinite(want_t).sum() > 80
    assert np.array_equal(np.isfinite(t), np.isfinite(want_t))
    hit = np.isfinite(t)
    np.testing.assert_allclose(t[hit], want_t[hit], rtol=1e-12)
    assert (tri[hit] == want_tri[hit]).mean() > 0.99  # ties on shared edges may pick either
    assert np.all(tri[~hit] == -1)
    # The hit point from the barycentrics is the ray's point at t.
    a, b, c = v[f[tri[hit], 0]], v[f[tri[hit], 1]], v[f[tri[hit], 2]]
    x = a + uv[hit, :1] * (b - a) + uv[hit, 1:] * (c - a)
    np.testing.assert_allclose(x, o[hit] + t[hit, None] * d[hit], atol=1e-9)


def test_skip_and_t_min_find_the_next_surface():
    v, f = shapes.torus(1.0, 0.35, 24, 12)
    bvh = B.build_bvh(v, f)
    o = np.array([[-3.0, 0.0, 0.0], [-3.0, 0.05, 0.01]])
    d = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    t1, tri1, _ = B.intersect(bvh, v, f, o, d)
    x = o + t1[:, None] * d
    t2, tri2, _ = B.intersect(bvh, v, f, x, d, t_min=1e-9, skip=tri1)
    want, _ = _brute(v, f, x, d, 1e-9, tri1)
    np.testing.assert_allclose(t2, want, rtol=1e-12)
    assert np.all(t2 > 0.3)  # through the tube's wall, not its entry point again
    assert np.all(tri2 != tri1)


def test_an_empty_mesh_and_bad_faces():
    bvh = B.build_bvh(np.zeros((0, 3)), np.zeros((0, 3), np.int64))
    t, tri, _ = B.intersect(
        bvh, np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros((2, 3)), np.ones((2, 3))
    )
    assert np.all(np.isinf(t)) and np.all(tri == -1)
    with pytest.raises(ValueError, match="do not exist"):
        B.build_bvh(np.zeros((3, 3)), np.array([[0, 1, 3]]))
    with pytest.raises(ValueError, match="leaf_size"):
        B.build_bvh(np.zeros((3, 3)), np.array([[0, 1, 2]]), 0)


def test_every_node_box_holds_its_triangles():
    v, f = shapes.bowl(2.0, 32, 12, 60.0)
    bvh = B.build_bvh(v, f)
    assert len(bvh.lo) == 2 * bvh.n_leaves - 1 and bvh.n_leaves & (bvh.n_leaves - 1) == 0
    assert sorted(bvh.slots[bvh.slots >= 0].tolist()) == list(range(len(f)))
    leaf = np.arange(len(bvh.slots)) // bvh.leaf_size
    full = bvh.slots >= 0
    node = leaf[full] + bvh.n_leaves - 1
    tri = v[f[bvh.slots[full]]]
    for _ in range(bvh.depth + 1):  # each triangle inside its leaf and every ancestor
        assert np.all(bvh.lo[node] <= tri.min(axis=1) + 1e-12) and np.all(
            tri.max(axis=1) <= bvh.hi[node] + 1e-12
        )
        node = (node - 1) // 2 if node.max() > 0 else node


@pytest.mark.parametrize("leaf_size", [1, 4, 7])
def test_every_node_splits_at_the_median_of_its_longest_axis(leaf_size):
    """A node's first child holds its half of the triangles lowest along the axis its triangles'
    centres spread most on (a Morton curve splits on fixed planes, whatever the spread), and the
    empty slots fill the last leaves only."""
    v, f = shapes.torus(1.0, 0.35, 40, 14)  # 1,120 triangles: some leaves stay empty
    bvh = B.build_bvh(v, f, leaf_size)
    centre = 0.5 * (v[f].min(axis=1) + v[f].max(axis=1))
    slots = bvh.slots.reshape(bvh.n_leaves, leaf_size)
    real = slots >= 0
    filled = real.any(axis=1)
    assert not filled.all() and np.all(np.diff(filled.astype(int)) <= 0)  # filled leaves first
    assert real[filled][:-1].all()  # one leaf at most is partly empty
    width = bvh.n_leaves
    checked = 0
    while width > 1:
        for first in range(0, bvh.n_leaves, width):
            group = slots[first : first + width]
            a, b = group[: width // 2].ravel(), group[width // 2 :].ravel()
            a, b = a[a >= 0], b[b >= 0]
            if len(a) == 0 or len(b) == 0:
                continue
            both = centre[np.r_[a, b]]
            axis = np.argmax(np.ptp(both, axis=0))
            assert centre[a, axis].max() <= centre[b, axis].min()
            assert len(a) == (width // 2) * leaf_size  # the first half is full
            checked += 1
        width //= 2
    assert checked > 10


def test_tables_lay_out_triangles_normals_tints_and_sides():
    a, b = shapes.bowl(2.0, 16, 6, 60.0), shapes.box((0.5, 0.5, 0.5))
    refl = [
        Reflector("A", a[0], a[1], weld_vertex_normals(*a)[1], tint=(0.9, 0.5, 0.1, 1.0), two_sided=True),
        Reflector("B", b[0] + 3.0, b[1], weld_vertex_normals(*b)[1]),
    ]
    mesh = B.MirrorMesh.of(refl)
    assert len(mesh.faces) == len(a[1]) + len(b[1])
    nodes, slots = mesh.tables()
    assert nodes.shape == (2 * len(mesh.bvh.lo), 4) and slots.shape == (6 * len(mesh.bvh.slots), 4)
    s = slots.reshape(-1, 6, 4)
    full = s[:, 0, 3] >= 0
    tri = s[full, 0, 3].astype(int)
    np.testing.assert_array_equal(tri, mesh.bvh.slots[mesh.bvh.slots >= 0])
    np.testing.assert_allclose(s[full, 0:3, :3], mesh.vertices[mesh.faces[tri]], atol=1e-6)
    np.testing.assert_allclose(s[full, 3:6, :3], mesh.normals[mesh.faces[tri]], atol=1e-6)
    in_a = tri < len(a[1])
    np.testing.assert_allclose(s[full][in_a, 3, 3], 0.9, rtol=1e-6)  # A's red, B's green
    np.testing.assert_allclose(s[full][~in_a, 4, 3], 1.0)
    assert np.all(s[full][in_a, 1, 3] == 1) and np.all(s[full][~in_a, 1, 3] == 0)
    assert np.all(s[~full, 0, 3] == -1)


def test_screen_rect_of_a_box():
    vp = perspective(np.radians(60.0), 1.0, 0.1, 100.0) @ look_at((0.0, -5.0, 0.0), (0.0, 0.0, 0.0))
    x, y, w, h = B.screen_rect(np.array([-0.5, -0.5, -0.5]), np.array([0.5, 0.5, 0.5]), vp, (200, 200))
    assert 0 < x < 100 < x + w < 200 and 0 < y < 100 < y + h < 200
    assert abs(w - h) <= 1 and 30 < w < 80
    # Around the eye: all of it. Off screen or empty: nothing.
    assert B.screen_rect(np.array([-1.0, -6.0, -1.0]), np.array([1.0, -4.0, 1.0]), vp, (200, 100)) == (
        0,
        0,
        200,
        100,
    )
    assert B.screen_rect(np.array([50.0, 0.0, 0.0]), np.array([51.0, 1.0, 1.0]), vp, (200, 200))[2] == 0
    assert B.screen_rect(np.full(3, B.EMPTY), np.full(3, -B.EMPTY), vp, (200, 200)) == (0, 0, 0, 0)


def test_no_shader_binds_more_images_or_samplers_than_blender_allows():
    """Blender binds at most 8 images a shader (GPU_MAX_IMAGE): a ninth left forward_self's
    dispatch doing nothing on llvmpipe, without an error."""
    from c3rc_reflections import gpu_shaders

    for name, spec in gpu_shaders.SPECS.items():
        assert len(spec.images) <= 8, name
        assert len(spec.samplers) <= 16, name
    defines = dict(gpu_shaders.SPECS["forward_self"].defines)
    assert defines["MIRROR_BVH_SHIFT"] == str(B.TABLE_SHIFT)
