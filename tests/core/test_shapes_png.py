"""Procedural meshes are closed/oriented as documented; PNG files round-trip."""

import numpy as np
import pytest

from c3rc_reflections.addon.cli import png
from c3rc_reflections.addon.dev import shapes


def _edge_counts(faces):
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    return counts


@pytest.mark.parametrize("make", [shapes.uv_sphere, shapes.torus, shapes.box])
def test_closed_shapes_are_watertight_and_point_outwards(make):
    v, f = make()
    assert np.all(_edge_counts(f) == 2)
    n = shapes.face_normals(v, f)
    # Divergence theorem: a closed, outward-oriented mesh has positive volume sum(c . n) / 6.
    volume = np.sum(np.einsum("ij,ij->i", v[f].mean(1), n)) / 6.0
    assert volume > 0


def test_sphere_area_and_radius():
    v, f = shapes.uv_sphere(radius=2.0, segments=64, rings=32, center=(1, 2, 3))
    np.testing.assert_allclose(np.linalg.norm(v - [1, 2, 3], axis=1), 2.0)
    area = 0.5 * np.linalg.norm(shapes.face_normals(v, f), axis=1).sum()
    assert abs(area - 16 * np.pi) / (16 * np.pi) < 0.01


def test_bowl_faces_its_centre_of_curvature():
    v, f = shapes.bowl(radius=1.5, center=(0, 0, 0))
    n = shapes.face_normals(v, f)
    to_centre = np.array([0.0, 0.0, 1.5]) - v[f].mean(1)
    assert np.all(np.einsum("ij,ij->i", n, to_centre) > 0)


def test_plane_faces_up():
    v, f = shapes.plane(size=3.0, subdivisions=4)
    n = shapes.face_normals(v, f)
    assert np.all(n[:, 2] > 0) and np.allclose(n[:, :2], 0)
    assert np.isclose(0.5 * n[:, 2].sum(), 9.0)


@pytest.mark.parametrize("channels", [1, 3, 4])
def test_png_round_trip(tmp_path, channels):
    rng = np.random.default_rng(channels)
    img = rng.integers(0, 256, size=(7, 5, channels), dtype=np.uint8)
    out = png.write_png(tmp_path / "x.png", img)
    np.testing.assert_array_equal(png.read_png(out), img)


def test_png_float_input_is_clipped_and_nan_safe(tmp_path):
    img = np.array([[[-1.0, 0.5, np.nan], [2.0, 1.0, 0.0]]])
    back = png.read_png(png.write_png(tmp_path / "f.png", img))
    np.testing.assert_array_equal(back, [[[0, 128, 0], [255, 255, 0]]])
    with pytest.raises(ValueError, match="shape"):
        png.write_png(tmp_path / "bad.png", np.zeros((2, 2, 2)))
