"""Scenes for renderer tests, as numpy data (no .blend): reflector, sources, view."""

from __future__ import annotations

import numpy as np

from c3rc_reflections.addon.core.c3rc import weld_vertex_normals
from c3rc_reflections.addon.core.frame import FrameInputs, Occluder, Reflector, Source
from c3rc_reflections.addon.core.kdtree import build_kdtree
from c3rc_reflections.addon.core.sampling import sample_mesh
from c3rc_reflections.addon.core.views import look_at, perspective
from c3rc_reflections.addon.dev import shapes


def source(name, verts, faces, color, count, matrix=None, seed=0, vertex_normals=None, leaf_size=64):
    fc = np.tile(np.asarray([*color, 1.0], np.float32), (len(faces), 1))
    pts = sample_mesh(verts, faces, count=count, face_colors=fc, seed=seed, vertex_normals=vertex_normals)
    tree = build_kdtree(pts.positions, leaf_size=leaf_size)
    m = np.eye(4) if matrix is None else np.asarray(matrix, np.float64)
    p = np.asarray(verts, np.float64)[np.asarray(faces)]
    area = float(0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum())
    src = Source(name, tree, m, pts.positions[tree.order], pts.colors[tree.order], pts.normals[tree.order])
    src.area = area
    return src


def translation(x, y, z):
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def turned(angle, shift=(0.0, 0.0, 0.0)):
    """A turn by ``angle`` about the z axis, then ``shift``: a rigid 4 x 4."""
    c, s = np.cos(angle), np.sin(angle)
    m = np.eye(4)
    m[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    m[:3, 3] = shift
    return m


def torus_reflector(offset=0.0):
    """shapes.torus (32 x 16) with its exact smooth normals, shifted by ``offset``."""
    v, f = shapes.torus(segments=32, sides=16)
    c = np.asarray(v, float)
    ring = c.copy()
    ring[:, 2] = 0.0
    ring /= np.maximum(np.linalg.norm(ring, axis=1, keepdims=True), 1e-12)  # the tube's axis
    n = c - ring
    return c + offset, np.asarray(f, np.int64), n / np.linalg.norm(n, axis=1, keepdims=True)


def torus_beside_a_box():
    """A chrome torus beside a box: its inner wall sees itself, its outer wall does not."""
    box = shapes.box((0.5, 0.5, 0.5))
    src = source("box", *box, (0.9, 0.4, 0.05), 20000, translation(1.6, -0.6, 0.3))
    return inputs(
        torus_reflector(), [(src, box)], eye=(0.4, -3.2, 2.2), target=(0.0, 0.0, 0.0), size=(192, 160)
    )


def inputs(reflector, sources, eye, target, size=(256, 256), fov_deg=40.0, **kw):
    verts, faces, normals = reflector
    occ = [Occluder(verts, faces)] + [
        Occluder(s_verts @ s.matrix_world[:3, :3].T + s.matrix_world[:3, 3], s_faces)
        for s, (s_verts, s_faces) in sources
    ]
    return FrameInputs(
        view_matrix=look_at(eye, target),
        projection_matrix=perspective(np.radians(fov_deg), size[0] / size[1], 0.05, 100.0),
        viewport=size,
        reflectors=[Reflector("R", verts, faces, normals)],
        sources=[s for s, _ in sources],
        occluders=occ,
        **kw,
    )


def sphere_reflector(radius=1.0, segments=128, rings=64):
    v, f = shapes.uv_sphere(radius, segments, rings)
    return v, f, v / radius  # exact smooth normals


def plane_reflector(size=6.0, subdivisions=4):
    v, f = shapes.plane(size, subdivisions)
    return v, f, np.tile([0.0, 0.0, 1.0], (len(v), 1))


def bowl_reflector(radius=2.0):
    v, f = shapes.bowl(radius, 64, 24, 60.0)
    _, n = weld_vertex_normals(v, f)
    return v, f, n
