"""Which side of a reflector is its mirror side, whatever way its faces were wound.

Cycles shades with the normal turned to face the ray, so a mesh whose normals were flipped still
mirrors the same scene. C3RC builds cameras on the side the face normal points to and culls the rest;
this module makes that side the one Cycles uses:

* a closed mesh is wound consistently (flips spread along shared edges) and outwards (positive signed
  volume per piece), so its outside is the mirror whatever its normals were, and its far side stays
  culled;
* an open mesh is two-sided: each frame turns every triangle towards the eye (``face_eye``), as Cycles
  does per hit.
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


def consistent_flips(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(flip, component) making a closed mesh's winding consistent, or None when it is not closed.

    ``flip`` (F,) bool reverses those triangles; ``component`` (F,) labels the connected pieces. Two
    triangles sharing an edge agree when they walk it in opposite directions; the flips spread from one
    seed per piece along shared edges, a numpy sweep per ring of neighbours (run once per geometry).
    None also when a piece cannot be oriented (a Moebius strip or Klein bottle).
    """
    f = np.asarray(faces, np.int64)
    n = len(f)
    e = _edges(f)
    forward = e[:, 0] < e[:, 1]
    key = np.sort(e, axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    ks = key[order]
    new_edge = np.r_[True, np.any(ks[1:] != ks[:-1], axis=1)]
    counts = np.diff(np.r_[np.flatnonzero(new_edge), len(ks)])
    if not len(counts) or np.any(counts != 2):
        return None
    start = np.flatnonzero(new_edge)
    a, b = order[start], order[start + 1]  # the two corners (3 * face + k) that share each edge
    differ = forward[a] == forward[b]  # same direction: the two triangles need opposite flips
    nbr = np.empty(3 * n, np.int64)  # the face across each corner's edge, and whether it must differ
    rel = np.empty(3 * n, bool)
    nbr[a], nbr[b] = b // 3, a // 3
    rel[a] = rel[b] = differ
    nbr, rel = nbr.reshape(n, 3), rel.reshape(n, 3)
    flip = np.zeros(n, bool)
    comp = np.full(n, -1, np.int64)
    label = 0
    while np.any(comp < 0):
        frontier = np.array([int(np.argmax(comp < 0))])
        comp[frontier] = label
        while len(frontier):  # one ring of neighbours per step: numpy over the ring, not per face
            cand = nbr[frontier].ravel()
            val = (flip[frontier][:, None] ^ rel[frontier]).ravel()
            unknown = comp[cand] < 0
            cand, first = np.unique(cand[unknown], return_index=True)
            flip[cand] = val[unknown][first]
            comp[cand] = label
            frontier = cand
        label += 1
    if np.any((flip[a // 3] ^ flip[b // 3]) != differ):
        return None  # not orientable
    return flip, comp


def orient(
    vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray
) -> tuple[np.ndarray, np.ndarray, bool, bool]:
    """(faces, normals, two_sided, closed): a closed mesh wound consistently and outwards; else two-sided.

    Vertex normals are negated where a whole piece was turned inside out; where only some triangles were
    reversed, C3RC construction turns each corner's normal to its face's side anyway.
    """
    f = np.asarray(faces, np.int64)
    if len(f) == 0:
        return f, normals, False, False
    found = consistent_flips(f)
    if found is None:
        return f, normals, True, False
    flip, comp = found
    f = np.where(flip[:, None], f[:, [0, 2, 1]], f)
    v = np.asarray(vertices, np.float64)
    p = v[f] - v.mean(axis=0)  # about the centroid: no cancellation far from the origin
    cross = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    vol = np.bincount(comp, np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])))
    inside_out = vol[comp] < 0
    f = np.where(inside_out[:, None], f[:, [0, 2, 1]], f)
    cross = np.where(inside_out[:, None], -cross, cross)
    normals = np.asarray(normals)
    partly = np.bincount(comp, flip) % np.bincount(comp) != 0  # pieces with some triangles reversed
    if np.any(partly):
        # Blender averaged vertex normals over faces pointing both ways: rebuild them from the oriented
        # faces (area-weighted, as Blender does), the normals the artist meant.
        acc = np.zeros((len(v), 3))
        np.add.at(acc, f.ravel(), np.repeat(cross, 3, axis=0))
        length = np.linalg.norm(acc, axis=1, keepdims=True)
        rebuilt = acc / np.where(length > 0, length, 1.0)
        on_partly = np.zeros(len(v), bool)
        on_partly[f[partly[comp]].ravel()] = True
        normals = np.where(on_partly[:, None], rebuilt, normals)
    elif np.any(inside_out):
        turned = np.zeros(len(normals), bool)
        turned[f[inside_out].ravel()] = True
        normals = np.where(turned[:, None], -normals, normals)
    return f, normals, False, True


def face_eye(vertices: np.ndarray, faces: np.ndarray, eye: np.ndarray) -> np.ndarray:
    """``faces`` with each triangle wound so that its normal points to the eye's side of its plane."""
    f = np.asarray(faces, np.int64)
    p = np.asarray(vertices, np.float64)[f]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    back = np.einsum("ij,ij->i", n, np.asarray(eye, np.float64) - p[:, 0]) < 0
    return np.where(back[:, None], f[:, [0, 2, 1]], f)
