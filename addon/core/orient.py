"""Which side of a reflector is its mirror side, whatever way its faces were wound.

Cycles shades with the normal turned to face the ray, so a mesh whose normals were flipped still
mirrors the same scene. C3RC builds cameras on the side the face normal points to and culls the rest;
this module makes that side the one Cycles uses:

* a closed, consistently wound mesh turned inside out (negative signed volume) is wound back, so its
  outside is the mirror again and its far side stays culled;
* an open mesh, or a closed one with inconsistent winding, is two-sided: each frame turns every
  triangle towards the eye (``face_eye``), as Cycles does per hit.
"""

from __future__ import annotations

import numpy as np


def _edges(faces: np.ndarray) -> np.ndarray:
    f = np.asarray(faces, np.int64)
    return np.stack([f, np.roll(f, -1, axis=1)], axis=-1).reshape(-1, 2)  # directed edges (3F, 2)


def is_closed(faces: np.ndarray) -> bool:
    """Every edge is shared by exactly two triangles (a watertight surface)."""
    e = np.sort(_edges(faces), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    return bool(len(counts) and np.all(counts == 2))


def is_consistent(faces: np.ndarray) -> bool:
    """Closed and wound consistently: each edge is walked once in each direction."""
    if not is_closed(faces):
        return False
    _, counts = np.unique(_edges(faces), axis=0, return_counts=True)
    return bool(np.all(counts == 1))


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Volume enclosed by a closed mesh, negative when its faces are wound inwards."""
    p = np.asarray(vertices, np.float64)[np.asarray(faces, np.int64)]
    p = p - p.reshape(-1, 3).mean(axis=0)  # about the centroid: no cancellation far from the origin
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)


def winding_number(vertices: np.ndarray, faces: np.ndarray, point: np.ndarray) -> float:
    """Generalised winding number of ``point`` (about +-1 inside a closed mesh, 0 outside)."""
    p = np.asarray(vertices, np.float64)[np.asarray(faces, np.int64)] - np.asarray(point, np.float64)
    a, b, c = p[:, 0], p[:, 1], p[:, 2]
    la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
    det = np.einsum("ij,ij->i", a, np.cross(b, c))
    den = (
        la * lb * lc
        + np.einsum("ij,ij->i", a, b) * lc
        + np.einsum("ij,ij->i", b, c) * la
        + np.einsum("ij,ij->i", c, a) * lb
    )
    return float(2.0 * np.arctan2(det, den).sum() / (4.0 * np.pi))  # van Oosterom-Strackee solid angles


def orient(
    vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray
) -> tuple[np.ndarray, np.ndarray, bool, bool]:
    """(faces, normals, two_sided, closed) with a closed inside-out mesh wound outwards again."""
    f = np.asarray(faces, np.int64)
    if len(f) == 0:
        return f, normals, False, False
    if not is_consistent(f):
        return f, normals, True, is_closed(f)
    if signed_volume(vertices, f) < 0:
        return f[:, [0, 2, 1]], -np.asarray(normals), False, True
    return f, normals, False, True


def face_eye(vertices: np.ndarray, faces: np.ndarray, eye: np.ndarray) -> np.ndarray:
    """``faces`` with each triangle wound so that its normal points to the eye's side of its plane."""
    f = np.asarray(faces, np.int64)
    p = np.asarray(vertices, np.float64)[f]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    back = np.einsum("ij,ij->i", n, np.asarray(eye, np.float64) - p[:, 0]) < 0
    return np.where(back[:, None], f[:, [0, 2, 1]], f)
