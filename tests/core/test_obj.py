"""Tests of the OBJ reader and the position welder."""

from __future__ import annotations

import numpy as np
import pytest

from c3rc_reflections.addon.dev.obj import read_obj, weld_by_position


def _write(tmp_path, text: str):
    path = tmp_path / "mesh.obj"
    path.write_text(text)
    return path


def test_read_polygons_and_index_forms(tmp_path):
    text = """# comment
o thing
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0 1.0
vt 0 0
vn 0 0 1
f 1/1/1 2/1/1 3/1/1 4/1/1
v 2 0 0
v 2 1 0
usemtl m
f -4//1 -2//1 -1//1 -3//1
f 1 2/1 5
"""
    verts, faces = read_obj(_write(tmp_path, text))
    assert verts.shape == (6, 3) and verts.dtype == np.float64
    assert faces.dtype == np.int64
    # Quad (0,1,2,3) fans into 2 triangles around corner 0; negative indices count back from 6.
    expected = [[0, 1, 2], [0, 2, 3], [2, 4, 5], [2, 5, 3], [0, 1, 4]]
    np.testing.assert_array_equal(faces, expected)
    np.testing.assert_allclose(verts[3], [0, 1, 0])


def test_fan_of_ngon_covers_the_area(tmp_path):
    n = 9
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    lines = [f"v {np.cos(a):.9f} {np.sin(a):.9f} 0" for a in ang]
    lines.append("f " + " ".join(str(i + 1) for i in range(n)))
    verts, faces = read_obj(_write(tmp_path, "\n".join(lines)))
    assert faces.shape == (n - 2, 3)
    p = verts[faces]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum()
    assert area == pytest.approx(0.5 * n * np.sin(2 * np.pi / n), rel=1e-7)


def test_no_faces_gives_empty_faces(tmp_path):
    verts, faces = read_obj(_write(tmp_path, "v 0 0 0\nv 1 0 0\n"))
    assert verts.shape == (2, 3) and faces.shape == (0, 3)


@pytest.mark.parametrize(
    "text, match",
    [
        ("# nothing\n", "no vertices"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "index 0"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", "not defined"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -4\n", "not defined"),
        ("v 0 0 0\nf 1 2 3\nv 1 0 0\nv 0 1 0\n", "not defined"),
        ("v 0 0 0\nv 1 0 0\nf 1 2\n", "at least 3"),
        ("v 0 x 0\n", "unparsable"),
        ("v 0 0\n", "3 coordinates"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 a\n", "unparsable"),
        ("v nan 0 0\n", "NaN"),
    ],
)
def test_malformed_files_raise(tmp_path, text, match):
    with pytest.raises(ValueError, match=match):
        read_obj(_write(tmp_path, text))


def _split_cube():
    """A cube whose 6 faces each carry their own 4 vertices (24 vertices, like an unwelded export)."""
    verts, faces = [], []
    for axis in range(3):
        for sign in (0.0, 1.0):
            base = len(verts)
            for a, b in ((0, 0), (1, 0), (1, 1), (0, 1)):
                p = [0.0, 0.0, 0.0]
                p[axis] = sign
                p[(axis + 1) % 3] = a
                p[(axis + 2) % 3] = b
                verts.append(p)
            faces += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    return np.array(verts), np.array(faces)


def test_weld_exact_duplicates():
    verts, faces = _split_cube()
    wv, wf = weld_by_position(verts, faces)
    assert wv.shape == (8, 3)
    assert wf.shape == faces.shape
    # Every face still has the same corner positions.
    np.testing.assert_array_equal(wv[wf], verts[faces])
    # Output vertices keep the order of first occurrence.
    first = [np.flatnonzero(np.all(verts == p, axis=1))[0] for p in wv]
    assert first == sorted(first)


def test_weld_tolerance_and_noise():
    rng = np.random.default_rng(3)
    verts, faces = _split_cube()
    noisy = verts + rng.uniform(-1e-7, 1e-7, verts.shape)
    wv0, _ = weld_by_position(noisy, faces, 0.0)
    assert len(wv0) == 24  # nothing identical
    wv, wf = weld_by_position(noisy, faces, 1e-5)
    assert len(wv) == 8
    assert np.abs(wv[wf] - noisy[faces]).max() < 1e-5
    # A tolerance below the noise merges less.
    wv_small, _ = weld_by_position(noisy, faces, 1e-9)
    assert len(wv_small) == 24


def test_weld_across_cell_boundary_and_chains():
    # Two points straddling a multiple of tol still merge; a chain of close points merges transitively.
    tol = 0.1
    verts = np.array([[0.0999, 0, 0], [0.1001, 0, 0], [5.0, 0, 0], [5.08, 0, 0], [5.16, 0, 0], [9, 9, 9]])
    faces = np.array([[0, 2, 5], [1, 3, 4]])
    wv, wf = weld_by_position(verts, faces, tol)
    assert len(wv) == 3
    assert wf[0, 0] == wf[1, 0]
    assert wf[0, 1] == wf[1, 1] == wf[1, 2]


def test_weld_drop_degenerate():
    verts = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1e-9, 0, 0]])
    faces = np.array([[0, 1, 2], [0, 3, 2]])
    _, wf = weld_by_position(verts, faces, 1e-6)
    assert len(wf) == 2
    _, wf = weld_by_position(verts, faces, 1e-6, drop_degenerate=True)
    np.testing.assert_array_equal(wf, [[0, 1, 2]])


def test_weld_malformed():
    verts, faces = _split_cube()
    with pytest.raises(ValueError):
        weld_by_position(verts[:, :2], faces)
    with pytest.raises(ValueError):
        weld_by_position(verts, faces + 100)
    bad = verts.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        weld_by_position(bad, faces)
    with pytest.raises(ValueError):
        weld_by_position(verts, faces, -1.0)
