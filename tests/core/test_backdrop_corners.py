"""What the headless backdrop draws of a mesh (core/backdrop.py): its corners' positions, normals,
colours and texture coordinates, or its shared vertices past the corner limit."""

import numpy as np

from c3rc_reflections.addon.core.backdrop import SurfaceLook, corner_arrays

QUAD_V = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]])
QUAD_F = np.array([[0, 1, 2], [0, 2, 3]])


def test_corners_take_the_texture_then_the_colour_attribute_then_the_material():
    faces = np.array([[1.0, 0.0, 0.0, 1.0], [0.0, 1.0, 0.0, 1.0]])
    corners = np.arange(24, dtype=np.float64).reshape(2, 3, 4) / 24
    uvs = np.arange(12, dtype=np.float64).reshape(2, 3, 2) / 12
    tex = np.ones((2, 2, 4))
    plain = corner_arrays(QUAD_V, QUAD_F, SurfaceLook(faces))
    assert plain.positions.shape == (6, 3) and plain.positions.dtype == np.float32
    np.testing.assert_array_equal(plain.positions, QUAD_V[QUAD_F].reshape(6, 3))
    np.testing.assert_array_equal(plain.colors, np.repeat(faces, 3, axis=0))
    np.testing.assert_allclose(plain.normals, np.tile([0.0, 0.0, 1.0], (6, 1)))  # the faces' own
    assert not plain.uvs.any()
    attr = corner_arrays(QUAD_V, QUAD_F, SurfaceLook(faces, corner_colors=corners))
    np.testing.assert_allclose(attr.colors, corners.reshape(6, 4))
    textured = corner_arrays(QUAD_V, QUAD_F, SurfaceLook(faces, corners, uvs, tex))
    np.testing.assert_array_equal(textured.colors, np.ones((6, 4)))  # the texture colours it
    np.testing.assert_allclose(textured.uvs, uvs.reshape(6, 2))
    # Normals: Blender's corner normals first, then the vertex normals, unit; a zero one takes its face's.
    vn = np.tile([0.0, 3.0, 4.0], (4, 1))
    vn[2] = 0.0
    smooth = corner_arrays(QUAD_V, QUAD_F, SurfaceLook(faces, vertex_normals=vn))
    np.testing.assert_allclose(smooth.normals[[0, 1, 3, 5]], np.tile([0.0, 0.6, 0.8], (4, 1)), atol=1e-7)
    np.testing.assert_allclose(smooth.normals[[2, 4]], np.tile([0.0, 0.0, 1.0], (2, 1)))
    cn = np.tile([[1.0, 0.0, 0.0]], (2, 3, 1))
    sharp = corner_arrays(QUAD_V, QUAD_F, SurfaceLook(faces, corner_normals=cn, vertex_normals=vn))
    np.testing.assert_allclose(sharp.normals, np.tile([1.0, 0.0, 0.0], (6, 1)))


def test_a_mesh_past_the_corner_limit_is_drawn_on_its_shared_vertices():
    faces = np.array([[1.0, 0.0, 0.0, 1.0], [0.0, 1.0, 0.0, 1.0]])
    vn = np.tile([0.0, 0.0, 2.0], (4, 1))
    shared = corner_arrays(QUAD_V, QUAD_F, SurfaceLook(faces, vertex_normals=vn), max_triangles=1)
    np.testing.assert_array_equal(shared.indices, QUAD_F)
    assert shared.positions.shape == (4, 3) and shared.colors.shape == (4, 4)
    np.testing.assert_allclose(shared.normals, np.tile([0.0, 0.0, 1.0], (4, 1)))
    # Vertex 1 is only in the first triangle, 3 only in the second; 0 and 2 take one of the two.
    np.testing.assert_array_equal(shared.colors[[1, 3]], faces)
    assert all((shared.colors[k] == faces).all(axis=1).any() for k in (0, 2))
    uvs = np.arange(12, dtype=np.float64).reshape(2, 3, 2) / 12
    textured = corner_arrays(
        QUAD_V, QUAD_F, SurfaceLook(faces, None, uvs, np.ones((2, 2, 4))), max_triangles=1
    )
    np.testing.assert_allclose(textured.uvs[[1, 3]], [uvs[0, 1], uvs[1, 2]])
    assert corner_arrays(QUAD_V, QUAD_F, SurfaceLook(faces)).indices is None  # within the limit: corners
