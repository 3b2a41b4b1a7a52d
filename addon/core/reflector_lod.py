"""Screen-space level of detail over the reflector mesh: coarser patches for cameras where its triangles
are too small on screen.

A camera whose base covers less than ``min_footprint_px`` shows the environment (it cannot hold a
reflected point). A dense reflector seen small (a 200k-triangle sphere at 128 px) would then show no
reflection at all. Where most of a reflector's on-screen area lies in such triangles, its cameras are
built on a vertex-clustered copy instead (Rossignac and Borrel's clustering: vertices merged per cell
of a grid about ``TARGET_EDGE_PX`` pixels wide at the reflector's nearest point, positions and normals
averaged, collapsed triangles dropped). The composite still draws the full mesh; only the cameras that
fill its reflection are coarser. Clustered copies are kept per reflector geometry and cell size.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

TARGET_EDGE_PX = 4.0  # a coarse patch's edge on screen at the reflector's nearest point
SMALL_SHARE = 0.5  # coarsen when this share of the reflector's screen area lies in too-small triangles
CACHE_ENTRIES = 8
_cache: OrderedDict = OrderedDict()


def screen_areas(
    vertices: np.ndarray, faces: np.ndarray, view_proj: np.ndarray, viewport: tuple
) -> np.ndarray:
    """(F,) each triangle's area in pixels^2 (0 where a corner is behind the eye)."""
    v = np.asarray(vertices, np.float64)
    clip = np.c_[v, np.ones(len(v))] @ np.asarray(view_proj, np.float64).T
    w = clip[:, 3]
    ok = w > 0
    px = clip[:, :2] / np.where(ok, w, 1.0)[:, None] * (0.5 * np.asarray(viewport, np.float64))
    p = px[np.asarray(faces, np.int64)]
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    return np.where(ok[faces].all(axis=1), area, 0.0)


def needs_coarsening(areas: np.ndarray, min_footprint_px: float) -> bool:
    """Whether most of the on-screen area lies in triangles below the camera footprint threshold."""
    total = float(areas.sum())
    if total <= 0.0 or min_footprint_px <= 0.0:
        return False
    return float(areas[areas < min_footprint_px].sum()) > SMALL_SHARE * total


def cell_size(vertices: np.ndarray, eye: np.ndarray, view_proj: np.ndarray, viewport: tuple) -> float:
    """World size of TARGET_EDGE_PX pixels at the reflector's nearest vertex (anywhere, for an
    orthographic view), rounded down to a power of sqrt(2): small view changes keep the same copy."""
    vp = np.asarray(view_proj, np.float64)
    # Rows of P @ V keep the view's axes: row 1's norm is the projection's y scale (f / 1 for a
    # perspective, 2 / height for an orthographic view); row 3 is the depth (zero for orthographic).
    focal_px = 0.5 * float(viewport[1]) * float(np.linalg.norm(vp[1, :3]))
    dist = 1.0
    if np.linalg.norm(vp[3, :3]) > 1e-12:  # perspective: pixels per unit fall with distance
        v = np.asarray(vertices, np.float64)
        dist = float(np.min(np.linalg.norm(v - np.asarray(eye, np.float64), axis=1)))
    h = TARGET_EDGE_PX * max(dist, 1e-9) / max(focal_px, 1e-12)
    return float(2.0 ** (np.floor(2.0 * np.log2(h)) / 2.0))


def cluster(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray, cell: float) -> tuple:
    """(vertices, faces, normals) merged per grid cell of size ``cell``: mean position, normalised
    mean normal; triangles with two corners in one cell go, duplicates keep their first winding."""
    v = np.asarray(vertices, np.float64)
    n = np.asarray(normals, np.float64)
    f = np.asarray(faces, np.int64)
    keys = np.floor((v - v.min(axis=0)) / cell).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    m = len(counts)
    pos = np.zeros((m, 3))
    nrm = np.zeros((m, 3))
    np.add.at(pos, inverse, v)
    np.add.at(nrm, inverse, n)
    pos /= counts[:, None]
    length = np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm = np.where(length > 0, nrm / np.maximum(length, 1e-300), 0.0)  # zero: build_c3rcs uses the face's
    g = inverse[f]
    keep = (g[:, 0] != g[:, 1]) & (g[:, 1] != g[:, 2]) & (g[:, 0] != g[:, 2])
    g = g[keep]
    _, first = np.unique(np.sort(g, axis=1), axis=0, return_index=True)
    return pos, g[np.sort(first)], nrm


def coarse_cameras_mesh(
    key: object,
    vertices: np.ndarray,
    faces: np.ndarray,
    normals: np.ndarray,
    eye: np.ndarray,
    view_proj: np.ndarray,
    viewport: tuple,
    min_footprint_px: float,
    share: tuple[float, float] | None = None,
    pose: np.ndarray | None = None,
) -> tuple | None:
    """The clustered copy to build this reflector's cameras on, (vertices, faces, normals, its key),
    or None when its own triangles do.

    ``key``: equal keys promise equal geometry (None: the copy is not kept). With ``pose``, ``key``
    is a shape key (Reflector.shape_key): the copy is clustered once in the first pose's coordinates
    and moved rigidly to the others (its key then stands for it up to that motion, as the shape's).
    ``share``: (screen area, of it in triangles under the footprint) if the caller summed them (the
    GPU), else summed here."""
    if share is None:
        coarse = needs_coarsening(screen_areas(vertices, faces, view_proj, viewport), min_footprint_px)
    else:
        coarse = min_footprint_px > 0.0 and share[0] > 0.0 and share[1] > SMALL_SHARE * share[0]
    if not coarse:
        return None
    cell = cell_size(vertices, eye, view_proj, viewport)
    k = (key, cell)
    now = None if pose is None else np.asarray(pose, np.float64)
    if key is not None and k in _cache:
        _cache.move_to_end(k)
        (pos, f, nrm), then = _cache[k]
        if now is None or np.array_equal(now, then):
            return pos, f, nrm, k
        t = now @ np.linalg.inv(then)  # rigid: the shape's promise
        return pos @ t[:3, :3].T + t[:3, 3], f, nrm @ t[:3, :3].T, k
    mesh = cluster(vertices, faces, normals, cell)
    if len(mesh[1]) == 0:
        return None
    if key is not None:
        _cache[k] = (mesh, now)
        while len(_cache) > CACHE_ENTRIES:
            _cache.popitem(last=False)
    return (*mesh, None if key is None else k)
