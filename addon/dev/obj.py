"""Tiny Wavefront OBJ reader and a position welder, for benchmarks and examples (no bpy).

Only geometry is read: ``v`` lines (first three coordinates; an optional ``w`` or trailing vertex
colour is ignored) and ``f`` lines (``i``, ``i/j``, ``i//k`` and ``i/j/k`` corner forms, negative
indices relative to the vertices read so far). Polygons are triangulated as fans around their first
corner. Every other statement (``vt``, ``vn``, ``o``, ``g``, ``usemtl``, ``l``, ...) is skipped.
"""

from __future__ import annotations

import os

import numpy as np
from numpy.typing import ArrayLike

from ..core._arrays import as_float_array, as_index_array

__all__ = ["read_obj", "weld_by_position"]


def read_obj(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray]:
    """Read the triangles of a Wavefront OBJ file.

    Args:
        path: file to read (UTF-8, or Latin-1 bytes are tolerated).

    Returns:
        ``(vertices, faces)``: vertices (V, 3) float64 in the file's units; faces (F, 3) int64,
        zero-based indices into ``vertices``. An n-gon gives n - 2 fan triangles.

    Raises:
        ValueError: no vertex, an unparsable number, an index of 0 or out of range, or a face with
            fewer than 3 corners. The message names the line.
    """
    with open(path, "rb") as fh:
        text = fh.read().decode("utf-8", errors="replace")

    coords: list[list[str]] = []
    corners: list[str] = []  # every face corner's vertex token, flattened
    poly_sizes: list[int] = []
    poly_nverts: list[int] = []  # vertices defined before each face (resolves negative indices)
    poly_lines: list[int] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        parts = raw.split()
        if not parts:
            continue
        tag = parts[0]
        if tag == "v":
            if len(parts) < 4:
                raise ValueError(f"{path}:{lineno}: vertex needs 3 coordinates: {raw.strip()!r}")
            coords.append(parts[1:4])
        elif tag == "f":
            if len(parts) < 4:
                raise ValueError(f"{path}:{lineno}: face needs at least 3 corners: {raw.strip()!r}")
            corners.extend(p.split("/", 1)[0] for p in parts[1:])
            poly_sizes.append(len(parts) - 1)
            poly_nverts.append(len(coords))
            poly_lines.append(lineno)
    if not coords:
        raise ValueError(f"{path}: no vertices ('v' lines) found")

    try:
        vertices = np.array(coords, dtype=np.float64)
    except ValueError as exc:
        raise ValueError(f"{path}: unparsable vertex coordinate: {exc}") from exc
    if not np.all(np.isfinite(vertices)):
        raise ValueError(f"{path}: vertex coordinates contain NaN or infinity")
    if not corners:
        return vertices, np.zeros((0, 3), dtype=np.int64)

    try:
        idx = np.array(corners, dtype=np.int64)
    except ValueError as exc:
        raise ValueError(f"{path}: unparsable face index: {exc}") from exc
    sizes = np.array(poly_sizes, dtype=np.int64)
    nverts = np.repeat(np.array(poly_nverts, dtype=np.int64), sizes)
    if np.any(idx == 0):
        bad = int(np.repeat(np.array(poly_lines), sizes)[np.flatnonzero(idx == 0)[0]])
        raise ValueError(f"{path}:{bad}: face index 0 is invalid (OBJ indices start at 1)")
    # Positive indices are 1-based; negative ones count back from the last vertex read so far.
    idx = np.where(idx > 0, idx - 1, nverts + idx)
    bad_mask = (idx < 0) | (idx >= nverts)
    if np.any(bad_mask):
        bad = int(np.repeat(np.array(poly_lines), sizes)[np.flatnonzero(bad_mask)[0]])
        raise ValueError(f"{path}:{bad}: face index refers to a vertex not defined before the face")

    # Fan triangulation, vectorised: polygon p with corners c0..c(n-1) gives (c0, ck, ck+1), k=1..n-2.
    first = np.concatenate(([0], np.cumsum(sizes)[:-1]))
    ntri = sizes - 2
    tri_poly = np.repeat(np.arange(len(sizes)), ntri)
    k = np.arange(int(ntri.sum())) - np.repeat(np.cumsum(ntri) - ntri, ntri) + 1
    base = first[tri_poly]
    faces = np.stack([idx[base], idx[base + k], idx[base + k + 1]], axis=1)
    return vertices, faces


def weld_by_position(
    vertices: ArrayLike, faces: ArrayLike, tol: float = 0.0, *, drop_degenerate: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Merge vertices closer than ``tol`` and re-index the faces.

    Vertices are clustered by single linkage: two vertices within ``tol`` (Euclidean, same units as
    ``vertices``) end up in one vertex, and so do chains of such pairs. ``tol = 0`` merges exact
    duplicates only. The welded vertex takes the position of the cluster's first vertex; welded
    vertices keep the order of their first occurrence, and unused vertices are kept.

    Args:
        vertices: (V, 3) float positions.
        faces: (F, 3) integer indices into ``vertices``.
        tol: merge distance, >= 0.
        drop_degenerate: also remove faces that repeat a vertex after welding (they have zero area).

    Returns:
        ``(vertices (V', 3), faces (F', 3) int64)``, vertices in the input float dtype.
    """
    verts = as_float_array(vertices, "vertices", (None, 3))
    tris = as_index_array(faces, "faces", (None, 3), len(verts))
    tol = float(tol)
    if not np.isfinite(tol) or tol < 0:
        raise ValueError(f"tol must be a finite number >= 0, got {tol}")
    n = len(verts)
    if n == 0:
        return verts.copy(), tris.copy()

    # Exact duplicates first: it bounds the neighbour search below to distinct positions.
    _, first_of, label = np.unique(verts, axis=0, return_index=True, return_inverse=True)
    label = label.reshape(-1)
    rep = first_of  # representative input vertex of each distinct position
    if tol > 0 and len(rep) > 1:
        root = _cluster_within(verts[rep], tol)
        label = root[label]
    # Relabel clusters by the first input vertex they contain, so the output order is stable.
    first_vertex = np.full(label.max() + 1, n, dtype=np.int64)
    np.minimum.at(first_vertex, label, np.arange(n))
    used = np.flatnonzero(first_vertex < n)
    order = np.argsort(first_vertex[used], kind="stable")
    new_id = np.empty(label.max() + 1, dtype=np.int64)
    new_id[used[order]] = np.arange(len(used))
    remap = new_id[label]
    out_verts = verts[first_vertex[used[order]]]
    out_faces = remap[tris]
    if drop_degenerate and len(out_faces):
        ok = (
            (out_faces[:, 0] != out_faces[:, 1])
            & (out_faces[:, 1] != out_faces[:, 2])
            & (out_faces[:, 0] != out_faces[:, 2])
        )
        out_faces = out_faces[ok]
    return out_verts, out_faces


def _cluster_within(points: np.ndarray, tol: float) -> np.ndarray:
    """Single-linkage cluster labels (root index per point) of distinct points closer than ``tol``.

    Points are hashed into cells of size ``tol``; neighbours are looked up in the 27 surrounding cells
    (hash collisions only add candidate pairs, which the distance check then rejects), and labels are
    propagated to the minimum over each connected component.
    """
    cell = np.floor(points / tol).astype(np.int64)
    primes = np.array([73856093, 19349663, 83492791], dtype=np.int64)

    def hash_cells(c: np.ndarray) -> np.ndarray:
        return (c * primes).sum(axis=1)  # int64 wrap-around is fine: collisions are re-checked

    keys = hash_cells(cell)
    sort = np.argsort(keys, kind="stable")
    sorted_keys = keys[sort]
    pi_list, pj_list = [], []
    offsets = np.stack(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1], indexing="ij"), -1).reshape(-1, 3)
    for off in offsets:  # 27 neighbour cells, not a loop over points
        nk = hash_cells(cell + off)
        lo = np.searchsorted(sorted_keys, nk, side="left")
        hi = np.searchsorted(sorted_keys, nk, side="right")
        cnt = hi - lo
        i = np.repeat(np.arange(len(points)), cnt)
        j = sort[np.repeat(lo, cnt) + (np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt))]
        keep = (j > i) & (np.linalg.norm(points[i] - points[j], axis=1) <= tol)
        pi_list.append(i[keep])
        pj_list.append(j[keep])
    pi = np.concatenate(pi_list)
    pj = np.concatenate(pj_list)
    root = np.arange(len(points))
    while True:  # min-label propagation plus pointer jumping; converges in O(log) rounds in practice
        m = np.minimum(root[pi], root[pj])
        new = root.copy()
        np.minimum.at(new, pi, m)
        np.minimum.at(new, pj, m)
        new = new[new]
        if np.array_equal(new, root):
            return root
        root = new
