"""The reflectors' own points (self-reflection): which reflectors need them, and how they are sampled."""

import numpy as np
import pytest

from c3rc_reflections.addon.core import mirror_points as M
from c3rc_reflections.addon.core.c3rc import weld_vertex_normals
from c3rc_reflections.addon.core.frame import Reflector
from c3rc_reflections.addon.dev import shapes


def _reflector(v, f, name="R", **kw):
    _, n = weld_vertex_normals(v, f)
    return Reflector(name, v, f, n, **kw)


@pytest.mark.parametrize(
    ("shape", "convex"),
    [
        (shapes.uv_sphere(1.0, 32, 16), True),
        (shapes.box((1.0, 2.0, 0.5)), True),
        (shapes.plane(4.0, 3), True),
        (shapes.bowl(2.0, 32, 12, 60.0), False),
        (shapes.torus(1.0, 0.3, 32, 16), False),
    ],
)
def test_convexity_decides_who_can_see_itself(shape, convex):
    v, f = shape
    assert M.is_convex(v, f) is convex
    assert M.needs_mirror_points([_reflector(v, f)]) == [not convex]


def test_a_two_sided_mirror_sees_itself_unless_it_is_flat():
    # Its far side (the tube's inside, seen through the opening) faces its near side: every vertex lies
    # behind every face's plane, yet its inside sees itself, as in Cycles. A flat one cannot.
    v, f, _ = shapes.tube()
    assert M.is_convex(v, f)  # from the outside only
    assert not M.is_convex(v, f, two_sided=True)
    assert M.needs_mirror_points([_reflector(v, f, two_sided=True)]) == [True]
    assert M.needs_mirror_points([_reflector(v, f)]) == [False]
    pv, pf = shapes.plane(4.0, 3)
    assert M.is_convex(pv, pf, two_sided=True)
    assert M.needs_mirror_points([_reflector(pv, pf, two_sided=True)]) == [False]


def test_two_convex_mirrors_see_each_other():
    a = _reflector(*shapes.uv_sphere(1.0, 16, 8), name="A")
    b = _reflector(shapes.uv_sphere(1.0, 16, 8)[0] + 3.0, shapes.uv_sphere(1.0, 16, 8)[1], name="B")
    assert M.needs_mirror_points([a, b]) == [True, True]


def test_a_dent_makes_a_sphere_non_convex():
    v, f = shapes.uv_sphere(1.0, 32, 16)
    v = v.copy()
    v[len(v) // 2] *= 0.8  # one vertex pushed in
    assert not M.is_convex(v, f)


def test_points_lie_on_the_mirror_with_its_tint_and_normals():
    v, f = shapes.uv_sphere(1.0, 48, 24)
    r = Reflector("S", v, f, v.copy(), tint=(0.9, 0.6, 0.3, 1.0))
    src = M.mirror_source(r, spacing=0.03)
    assert src.mirror == 1 and M.MIRROR_MIN_POINTS <= len(src.positions) <= M.MIRROR_MAX_POINTS
    radius = np.linalg.norm(src.positions, axis=1)
    assert np.abs(radius - 1.0).max() < 5e-3  # on the faceted sphere
    assert np.allclose(src.colors[:, :3], (0.9, 0.6, 0.3))
    cos = np.sum(src.normals * src.positions / radius[:, None], axis=1)
    assert cos.min() > 0.999  # the smooth normals, pointing out
    # The count follows the spacing: area / spacing^2, within the clamp.
    assert abs(len(src.positions) - 4 * np.pi / 0.03**2) < 0.02 * len(src.positions)
    two = M.mirror_source(Reflector("T", v, f, v.copy(), two_sided=True), spacing=0.05)
    assert two.mirror == 2


def test_points_are_kept_between_frames_and_follow_the_geometry():
    v, f = shapes.torus(1.0, 0.3, 24, 12)
    src = M.mirror_sources([_reflector(v, f, key="torus-1")], [_diffuse(0.05)])
    again = M.mirror_sources([_reflector(v, f, key="torus-1")], [_diffuse(0.05)])
    assert len(src) == 1 and again[0] is src[0]  # sampled once
    moved = M.mirror_sources([_reflector(v + 1.0, f, key="torus-2")], [_diffuse(0.05)], build=False)
    assert moved is None  # new geometry: not sampled yet, and nothing sampled without build
    assert M.mirror_sources([_reflector(v, f)], []) == []  # nothing to reflect: no points


def test_spacing_bad_input_is_refused():
    v, f = shapes.uv_sphere(1.0, 8, 4)
    with pytest.raises(ValueError, match="spacing"):
        M.mirror_source(Reflector("S", v, f, v.copy()), spacing=0.0)


def _diffuse(spacing):
    from c3rc_reflections.addon.core.frame import Source
    from c3rc_reflections.addon.core.kdtree import build_kdtree

    pts = np.random.default_rng(0).random((1000, 3))
    tree = build_kdtree(pts, leaf_size=64)
    return Source("d", tree, np.eye(4), pts[tree.order], area=1000 * spacing**2)


def test_seeing_themselves_lists_the_reflectors_that_can_and_caches_the_test():
    bowl, ball = shapes.bowl(2.3, 17, 9, 55.0), shapes.uv_sphere(1.1, 19, 11)  # shapes no other test caches
    a, b = _reflector(*bowl, name="bowl"), _reflector(*ball, name="ball")
    assert M.seeing_themselves([b], build=False) is None  # not tested yet: the viewport waits
    assert M.seeing_themselves([b]) == []  # a lone convex mirror never sees itself
    assert [r.name for r in M.seeing_themselves([a])] == ["bowl"]
    assert [r.name for r in M.seeing_themselves([a, b])] == ["bowl", "ball"]  # each sees the other
    assert M.seeing_themselves([a, b], build=False) is not None  # cached now
