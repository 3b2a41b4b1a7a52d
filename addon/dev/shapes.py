"""Procedural triangle meshes for examples, tests and benchmarks (no external files needed).

All return ``(vertices (V, 3) float64, faces (F, 3) int64)`` with counter-clockwise faces seen from
outside (outward normals by the right-hand rule), in Blender units.
"""

from __future__ import annotations

import numpy as np


def _grid_faces(rows: int, cols: int, wrap_cols: bool) -> np.ndarray:
    """Two triangles per cell of a (rows+1) x cols' vertex grid laid out row-major."""
    ncols = cols if wrap_cols else cols + 1
    r, c = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    a = r * ncols + c
    b = r * ncols + (c + 1) % ncols if wrap_cols else a + 1
    d = a + ncols
    e = b + ncols
    return np.concatenate([np.stack([a, b, e], -1).reshape(-1, 3), np.stack([a, e, d], -1).reshape(-1, 3)])


def uv_sphere(
    radius: float = 1.0, segments: int = 32, rings: int = 16, center: tuple = (0.0, 0.0, 0.0)
) -> tuple[np.ndarray, np.ndarray]:
    """A UV sphere with poles on the z axis; pole rings are welded to single vertices."""
    if segments < 3 or rings < 2:
        raise ValueError("uv_sphere needs segments >= 3 and rings >= 2")
    theta = np.linspace(0.0, np.pi, rings + 1)[1:-1]
    phi = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    ring = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1).reshape(-1, 3)
    verts = np.concatenate([[[0.0, 0.0, 1.0]], ring, [[0.0, 0.0, -1.0]]]) * radius + np.asarray(center)
    body = (_grid_faces(rings - 2, segments, wrap_cols=True) + 1)[:, ::-1]
    j = np.arange(segments)
    top = np.stack([np.zeros(segments, np.int64), 1 + j, 1 + (j + 1) % segments], -1)
    last = 1 + (rings - 2) * segments
    south = len(verts) - 1
    bottom = np.stack([np.full(segments, south), last + (j + 1) % segments, last + j], -1)
    return verts, np.concatenate([top, body, bottom]).astype(np.int64)


def torus(
    major: float = 1.0, minor: float = 0.3, segments: int = 48, sides: int = 16, center: tuple = (0, 0, 0)
) -> tuple[np.ndarray, np.ndarray]:
    """A torus around the z axis."""
    u = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    v = np.linspace(0.0, 2.0 * np.pi, sides, endpoint=False)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    r = major + minor * np.cos(vv)
    verts = np.stack([r * np.cos(uu), r * np.sin(uu), minor * np.sin(vv)], -1).reshape(-1, 3)
    n = sides
    i, j = np.meshgrid(np.arange(segments), np.arange(sides), indexing="ij")
    a = i * n + j
    b = ((i + 1) % segments) * n + j
    c = ((i + 1) % segments) * n + (j + 1) % n
    d = i * n + (j + 1) % n
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return verts + np.asarray(center), faces.astype(np.int64)


def box(size: tuple = (1.0, 1.0, 1.0), center: tuple = (0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """An axis-aligned box (8 vertices, 12 triangles)."""
    corners = np.array([[x, y, z] for z in (-0.5, 0.5) for y in (-0.5, 0.5) for x in (-0.5, 0.5)])
    verts = corners * np.asarray(size) + np.asarray(center)
    quads = np.array([[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]])
    faces = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    return verts, faces.astype(np.int64)


def tube(
    segments: int = 24, radius: float = 0.5, height: float = 1.6
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A cylinder along +z without caps (open: both sides reflect), one quad of two tall triangles a
    segment, wound outwards; with its exact smooth (radial) normals."""
    a = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    ring = np.c_[radius * np.cos(a), radius * np.sin(a)]
    verts = np.r_[np.c_[ring, np.zeros(segments)], np.c_[ring, np.full(segments, height)]]
    i = np.arange(segments)
    j = (i + 1) % segments
    faces = np.r_[np.c_[i, j, segments + j], np.c_[i, segments + j, segments + i]]
    normals = np.c_[verts[:, :2] / radius, np.zeros(len(verts))]
    return verts, faces.astype(np.int64), normals


def plane(size: float = 2.0, subdivisions: int = 1, center: tuple = (0.0, 0.0, 0.0)) -> tuple:
    """A square in the xy plane facing +z, split into subdivisions^2 cells."""
    s = np.linspace(-0.5, 0.5, subdivisions + 1) * size
    x, y = np.meshgrid(s, s, indexing="ij")
    verts = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], -1) + np.asarray(center)
    # Rows run along x here, so flip the winding of the generic grid to face +z.
    faces = _grid_faces(subdivisions, subdivisions, wrap_cols=False)[:, ::-1]
    return verts, np.ascontiguousarray(faces).astype(np.int64)


def bowl(
    radius: float = 1.0,
    segments: int = 48,
    rings: int = 16,
    opening_deg: float = 70.0,
    center: tuple = (0, 0, 0),
) -> tuple[np.ndarray, np.ndarray]:
    """A spherical cap seen from inside (a concave mirror) opening towards +z, centre of curvature at
    ``center + (0, 0, radius)``; faces point to the centre of curvature."""
    theta = np.radians(np.linspace(0.0, opening_deg, rings + 1))[1:]
    phi = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    ring = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), -np.cos(th)], -1).reshape(-1, 3)
    verts = np.concatenate([[[0.0, 0.0, -1.0]], ring]) * radius + np.asarray(center) + [0.0, 0.0, radius]
    j = np.arange(segments)
    cap = np.stack([np.zeros(segments, np.int64), 1 + j, 1 + (j + 1) % segments], -1)
    body = (_grid_faces(rings - 1, segments, wrap_cols=True) + 1)[:, ::-1]
    return verts, np.concatenate([cap, body]).astype(np.int64)


def teapot_like() -> tuple[np.ndarray, np.ndarray]:
    """A teapot-like reflector, z up, about 2.6 x 2 x 1.7: round body, handle, spout, knob.

    Four closed parts that touch and overlap, so it has concave corners, seams and self-occlusion
    as the Utah teapot has; it stands in for it where ../shared/data is absent.
    """
    body_v, body_f = uv_sphere(1.0, 64, 32)
    body_v[:, 2] *= 0.75
    handle_v, handle_f = torus(0.45, 0.09, 48, 12)
    handle_v = handle_v[:, [0, 2, 1]] + [-1.05, 0.0, 0.1]
    spout_v, spout_f = uv_sphere(0.22, 32, 16)
    spout_v = spout_v * [2.2, 1.0, 1.0] + [1.15, 0.0, 0.25]
    knob_v, knob_f = uv_sphere(0.14, 24, 12, center=(0.0, 0.0, 0.82))
    parts = [(body_v, body_f), (handle_v, handle_f), (spout_v, spout_f), (knob_v, knob_f)]
    offs = np.cumsum([0] + [len(v) for v, _ in parts])
    verts = np.concatenate([v for v, _ in parts])
    faces = np.concatenate([f + o for (_, f), o in zip(parts, offs, strict=False)])
    return verts, faces


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unnormalised face normals (length = twice the area), (F, 3)."""
    v = np.asarray(vertices)[np.asarray(faces)]
    return np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
