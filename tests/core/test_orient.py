"""Reflector orientation: closed meshes wound outwards whatever their normals, open ones two-sided."""

import numpy as np

from c3rc_reflections.addon.core.orient import (
    consistent_flips,
    face_eye,
    is_closed,
    is_consistent,
    orient,
    signed_volume,
    winding_number,
)
from c3rc_reflections.addon.dev import shapes


def _face_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    p = v[f]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def _box():
    v, f = shapes.box((1.0, 1.0, 1.0))  # 12 triangles, no degenerate poles
    return v, f


def test_closed_mesh_is_wound_outwards_from_any_winding():
    v, f = _box()
    assert is_closed(f) and is_consistent(f) and signed_volume(v, f) > 0
    want = _face_normals(v, f)
    rng = np.random.default_rng(0)
    for flips in (np.ones(len(f), bool), rng.random(len(f)) < 0.4, np.arange(len(f)) % 3 == 0):
        bad = np.where(flips[:, None], f[:, ::-1], f)
        assert not is_consistent(bad) or flips.all()
        faces, normals, two_sided, closed = orient(v, bad, -v)
        assert closed and not two_sided
        assert np.allclose(_face_normals(v, faces), want)  # every face outwards again
        assert np.all(np.einsum("ij,ij->i", normals, v) > 0)  # vertex normals outwards too


def test_two_pieces_are_oriented_each_on_their_own():
    v, f = _box()
    v2, f2 = np.r_[v, v + [5.0, 0, 0]], np.r_[f, f[:, ::-1] + len(v)]  # the second one inside out
    flip, comp = consistent_flips(f2)
    assert set(comp) == {0, 1}
    faces, _n, _two, closed = orient(v2, f2, np.zeros_like(v2))
    assert closed and np.allclose(_face_normals(v2, faces), np.r_[_face_normals(v, f), _face_normals(v, f)])


def test_open_mesh_is_two_sided_and_faces_the_eye():
    v, f = shapes.plane(2.0, 2)
    faces, _n, two_sided, closed = orient(v, f, np.tile([0, 0, 1.0], (len(v), 1)))
    assert two_sided and not closed and consistent_flips(f) is None
    for eye in ([0, 0, 3.0], [0, 0, -3.0]):
        n = _face_normals(v, face_eye(v, f[:, ::-1], np.array(eye)))
        assert np.all(np.sign(n[:, 2]) == np.sign(eye[2]))


def test_winding_number_inside_and_outside():
    v, f = _box()
    assert abs(winding_number(v, f, np.zeros(3)) - 1) < 1e-9
    assert abs(winding_number(v, f[:, ::-1], np.zeros(3)) + 1) < 1e-9
    assert abs(winding_number(v, f, np.array([3.0, 0.2, 0.1]))) < 1e-9


def test_far_from_the_origin_keeps_its_sign():
    v, f = _box()
    assert signed_volume(v + 1e7, f) > 0 and signed_volume(v + 1e7, f[:, ::-1]) < 0
