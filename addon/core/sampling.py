"""Uniform surface sampling of the diffuse meshes into points (paper section 3.1), and the splat-density rule.

The reflected objects are rendered as points (Mei, Popescu and Sacks 2007, section 3.1): each diffuse
mesh is pre-sampled uniformly by area once, and the points, not the triangles, are projected through
the reflector's cameras every frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ._arrays import as_float_array, as_index_array

__all__ = ["PointSet", "sample_mesh", "density_for_splats", "focal_length_px"]


@dataclass(frozen=True)
class PointSet:
    """Points sampled on a mesh surface.

    Attributes:
        positions: (N, 3) float32, object space, same units as the mesh.
        normals: (N, 3) float32 unit normals (interpolated vertex normals if given, else face normals).
        colors: (N, 4) float32 linear RGBA.
        face_index: (N,) int64, the face each point lies on.
    """

    positions: np.ndarray
    normals: np.ndarray
    colors: np.ndarray
    face_index: np.ndarray

    def __len__(self) -> int:
        return int(self.positions.shape[0])


GOLDEN = 0.6180339887498949  # the golden ratio's fractional part: the Fibonacci lattice's second axis


def _stratified(area: np.ndarray, n: int, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """Stratified area sampling: (face index (n,), r1 (n,), r2 (n,)) for the square-root map.

    Faces are picked systematically along the area CDF (one random offset, n evenly spaced positions), so
    each face gets the floor or the ceiling of its expected count; inside a face its k points take a
    randomly shifted Fibonacci lattice ((j + 1/2) / k, j x golden) of the unit square. Pure random
    sampling leaves Poisson gaps (a pixel that no splat of a given size reaches, with probability
    exp(-points per splat)); this keeps the points about evenly spread at every scale.
    """
    cdf = np.cumsum(area)
    u = (np.arange(n) + rng.random()) * (cdf[-1] / max(n, 1))
    face = np.minimum(np.searchsorted(cdf, u, side="right"), len(area) - 1)
    counts = np.bincount(face, minlength=len(area))
    first = np.cumsum(counts) - counts
    j = np.arange(n) - first[face]  # faces come out in order: each point's rank inside its face
    k = counts[face]
    shift = rng.random((len(area), 2))
    r1 = np.mod((j + 0.5) / k + shift[face, 0], 1.0)
    r2 = np.mod(j * GOLDEN + shift[face, 1], 1.0)
    return face, r1, r2


def sample_mesh(
    vertices: ArrayLike,
    faces: ArrayLike,
    *,
    count: int | None = None,
    density: float | None = None,
    seed: int = 0,
    face_colors: ArrayLike | None = None,
    vertex_colors: ArrayLike | None = None,
    corner_colors: ArrayLike | None = None,
    uvs: ArrayLike | None = None,
    texture: ArrayLike | None = None,
    vertex_normals: ArrayLike | None = None,
    corner_normals: ArrayLike | None = None,
) -> PointSet:
    """Sample points uniformly by area on a triangle mesh.

    Stratified by area (see ``_stratified``): each face gets its share of the points (the floor or the
    ceiling of area x density), spread over it by a randomly shifted lattice mapped with the square-root
    trick (``b = (1 - sqrt(r1), sqrt(r1) (1 - r2), sqrt(r1) r2)``, which keeps the density uniform). The
    result depends only on the inputs and ``seed`` (``np.random.default_rng``). Zero-area faces are never
    sampled.

    Args:
        vertices: (V, 3) float positions.
        faces: (F, 3) integer vertex indices.
        count: exact number of points. Give exactly one of ``count`` and ``density``.
        density: points per unit area; the count is ``round(total_area * density)`` (no Poisson noise).
        seed: random seed.
        face_colors: (F, 3|4) per-face colour.
        vertex_colors: (V, 3|4) per-vertex colour, interpolated; a (F, 3, 3|4) array is taken as corner
            colours.
        corner_colors: (F, 3, 3|4) per-face-corner colour (Blender's face-corner attribute), interpolated.
        uvs: (F, 3, 2) per-corner UV coordinates, needed with ``texture``.
        texture: (H, W, 3|4) float image, linear values, rows ordered bottom to top as in Blender's
            ``Image.pixels`` (row 0 is v = 0). Sampled bilinearly at texel centres, wrapping (repeat).
        vertex_normals: (V, 3) normals to interpolate; face normals are used when absent.
        corner_normals: (F, 3, 3) normals at each face's corners (Blender's split normals: flat faces,
            sharp edges and custom normals as shaded); used instead of ``vertex_normals`` when given.

    Colour priority: texture > corner colours > vertex colours > face colours > white. Colours are taken
    as linear RGBA as given (convert sRGB data first); RGB inputs get alpha 1.

    Returns:
        A :class:`PointSet`.

    Raises:
        ValueError: malformed arrays, both or neither of ``count``/``density``, a negative count or
            density, texture without UVs, or a mesh with no face of positive area.
    """
    verts = as_float_array(vertices, "vertices", (None, 3), dtype=np.float64)
    tris = as_index_array(faces, "faces", (None, 3), len(verts))
    nf = len(tris)
    if (count is None) == (density is None):
        raise ValueError("give exactly one of count or density")

    # Fetch per-face geometry once; everything below is per face or per point.
    p0, p1, p2 = verts[tris[:, 0]], verts[tris[:, 1]], verts[tris[:, 2]]
    cross = np.cross(p1 - p0, p2 - p0)
    double_area = np.linalg.norm(cross, axis=1)
    area = 0.5 * double_area
    live = np.flatnonzero(area > 0)
    if live.size == 0:
        raise ValueError(f"mesh has no face of positive area ({len(verts)} vertices, {nf} faces)")
    total = float(area[live].sum())

    if count is not None:
        if isinstance(count, bool) or int(count) != count or count < 0:
            raise ValueError(f"count must be a non-negative integer, got {count!r}")
        n = int(count)
    else:
        dens = float(density)  # type: ignore[arg-type]
        if not np.isfinite(dens) or dens < 0:
            raise ValueError(f"density must be a finite number >= 0, got {density!r}")
        n = int(round(total * dens))

    # Optional attributes are validated before any sampling so errors do not depend on the draw.
    fcol = _colors(face_colors, "face_colors", (nf,))
    vcol = None
    ccol = _colors(corner_colors, "corner_colors", (nf, 3))
    if vertex_colors is not None:
        if np.ndim(vertex_colors) == 3:
            ccol = _colors(vertex_colors, "vertex_colors", (nf, 3)) if ccol is None else ccol
        else:
            vcol = _colors(vertex_colors, "vertex_colors", (len(verts),))
    tex = None
    uv = None
    if texture is not None:
        tex = as_float_array(texture, "texture", (None, None, None), dtype=np.float64)
        if tex.shape[2] not in (3, 4) or tex.shape[0] == 0 or tex.shape[1] == 0:
            raise ValueError(f"texture must have shape (H, W, 3|4) with H, W > 0, got {tex.shape}")
        if uvs is None:
            raise ValueError("texture given without uvs (per-corner UVs of shape (F, 3, 2))")
    if uvs is not None:
        uv = as_float_array(uvs, "uvs", (nf, 3, 2), dtype=np.float64)
    vnorm = cnorm = None
    if vertex_normals is not None:
        vnorm = as_float_array(vertex_normals, "vertex_normals", (len(verts), 3), dtype=np.float64)
    if corner_normals is not None:
        cnorm = as_float_array(corner_normals, "corner_normals", (nf, 3, 3), dtype=np.float64)

    rng = np.random.default_rng(seed)
    face, r1, r2 = _stratified(area[live], n, rng)
    face = live[face]
    s = np.sqrt(r1)
    bary = np.stack([1.0 - s, s * (1.0 - r2), s * r2], axis=1)  # (n, 3), uniform over the triangle

    pos = bary[:, 0:1] * p0[face] + bary[:, 1:2] * p1[face] + bary[:, 2:3] * p2[face]
    fn = cross[face] / double_area[face, None]
    if cnorm is not None or vnorm is not None:
        corners = cnorm[face] if cnorm is not None else vnorm[tris[face]]
        nrm = np.einsum("nk,nkj->nj", bary, corners)
        length = np.linalg.norm(nrm, axis=1, keepdims=True)
        # Opposing vertex normals can cancel: fall back to the face normal there.
        nrm = np.where(length > 1e-12, nrm / np.where(length > 0, length, 1.0), fn)
    else:
        nrm = fn

    if tex is not None and uv is not None:
        col = _sample_texture(tex, np.einsum("nk,nkj->nj", bary, uv[face]))
    elif ccol is not None:
        col = np.einsum("nk,nkj->nj", bary, ccol[face])
    elif vcol is not None:
        col = np.einsum("nk,nkj->nj", bary, vcol[tris[face]])
    elif fcol is not None:
        col = fcol[face]
    else:
        col = np.ones((n, 4))
    return PointSet(
        positions=pos.astype(np.float32),
        normals=nrm.astype(np.float32),
        colors=np.ascontiguousarray(col, dtype=np.float32),
        face_index=face.astype(np.int64),
    )


def _colors(value: ArrayLike | None, name: str, lead: tuple[int, ...]) -> np.ndarray | None:
    """Validate a colour array of shape ``lead + (3|4,)`` and return it as float64 RGBA."""
    if value is None:
        return None
    arr = as_float_array(value, name, lead + (None,), dtype=np.float64)
    if arr.shape[-1] not in (3, 4):
        raise ValueError(f"{name} must have 3 (RGB) or 4 (RGBA) channels, got shape {arr.shape}")
    if arr.shape[-1] == 3:
        arr = np.concatenate([arr, np.ones(arr.shape[:-1] + (1,))], axis=-1)
    return arr


def _sample_texture(tex: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear, wrapping lookup of (H, W, C) ``tex`` at (N, 2) ``uv``; texel (i, j) is centred at
    ((j + 0.5) / W, (i + 0.5) / H). Returns (N, 4) RGBA."""
    h, w = tex.shape[:2]
    x = uv[:, 0] * w - 0.5
    y = uv[:, 1] * h - 0.5
    x0 = np.floor(x)
    y0 = np.floor(y)
    fx = (x - x0)[:, None]
    fy = (y - y0)[:, None]
    i0 = np.mod(y0.astype(np.int64), h)
    j0 = np.mod(x0.astype(np.int64), w)
    i1 = np.mod(i0 + 1, h)
    j1 = np.mod(j0 + 1, w)
    col = (
        tex[i0, j0] * (1 - fx) * (1 - fy)
        + tex[i0, j1] * fx * (1 - fy)
        + tex[i1, j0] * (1 - fx) * fy
        + tex[i1, j1] * fx * fy
    )
    if col.shape[1] == 3:
        col = np.concatenate([col, np.ones((len(col), 1))], axis=1)
    return col


def focal_length_px(fov: float, size_px: int) -> float:
    """Focal length in pixels of a perspective camera: ``(size_px / 2) / tan(fov / 2)``.

    Args:
        fov: field of view across ``size_px``, radians, in (0, pi).
        size_px: image size in pixels along the same direction.
    """
    fov = float(fov)
    if not 0 < fov < np.pi or size_px <= 0:
        raise ValueError(f"need 0 < fov < pi and size_px > 0, got fov={fov}, size_px={size_px}")
    return 0.5 * float(size_px) / float(np.tan(0.5 * fov))


def density_for_splats(
    splat_px: ArrayLike,
    focal_px: ArrayLike,
    reflector_distance: ArrayLike,
    object_distance: ArrayLike,
    *,
    hole_fraction: float = 0.02,
) -> np.ndarray | float:
    """Sampling density (points per unit area) that leaves no holes between splats of ``splat_px`` pixels.

    Derivation (paper section 3.1). Let the reflector be at distance ``Z`` from the eye and the object at
    distance ``D`` from the reflector; the camera has focal length ``f`` pixels. A flat mirror shows the
    object as if it stood at the unfolded distance ``Z + D`` along the reflected ray, so a length ``h``
    on the object covers at most ``h f / (Z + D)`` pixels (equality when the surface faces the reflected
    ray; obliquity only shrinks it). A convex reflector only minifies, so the same bound holds, and the
    distance from the object to the reflector is what bounds the viewing distance from below. Requiring
    the on-screen spacing ``h f / (Z + D) <= s`` gives the largest object-space spacing
    ``h = s (Z + D) / f``; a regular grid of spacing ``h`` has density ``1 / h**2``.

    Points drawn uniformly at random are not a grid: with density ``rho`` the number falling in the
    object-space footprint ``h**2`` of one splat is Poisson with mean ``rho h**2``, so a pixel is left
    uncovered with probability ``exp(-rho h**2)``. Asking that probability to be ``hole_fraction`` gives
    the safety factor ``k = ln(1 / hole_fraction)`` (2 % -> k = 3.9; 5 % -> 3.0; 1 % -> 4.6), and

        density = k / h**2 = ln(1 / hole_fraction) * (f / (s (Z + D)))**2.

    ``sample_mesh`` now stratifies its points (each face its share, on a shifted lattice), which leaves
    far fewer gaps than this Poisson model, so the factor is conservative there.

    Doubling the distance quarters the density; doubling the splat size quarters it too. Concave
    reflectors magnify inside their quasi-convergence region, where this bound does not hold: objects
    placed there need a higher density or larger splats (the paper enlarges splats).

    Args:
        splat_px: splat side length, pixels (> 0).
        focal_px: focal length of the eye camera, pixels (> 0); see :func:`focal_length_px`.
        reflector_distance: ``Z``, distance from the eye to the nearest reflector point, scene units.
        object_distance: ``D``, smallest distance from the object to the reflector, scene units (>= 0).
        hole_fraction: accepted expected fraction of uncovered pixels inside the object, in (0, 1).

    Returns:
        Points per unit area (scene units**-2): a float for scalar inputs, else an array (broadcast).
    """
    s = np.asarray(splat_px, dtype=np.float64)
    f = np.asarray(focal_px, dtype=np.float64)
    z = np.asarray(reflector_distance, dtype=np.float64)
    d = np.asarray(object_distance, dtype=np.float64)
    for name, arr, strict in (("splat_px", s, True), ("focal_px", f, True)):
        if not np.all(np.isfinite(arr)) or np.any(arr <= 0 if strict else arr < 0):
            raise ValueError(f"{name} must be finite and > 0")
    if not (np.all(np.isfinite(z)) and np.all(np.isfinite(d)) and np.all(z >= 0) and np.all(d >= 0)):
        raise ValueError("reflector_distance and object_distance must be finite and >= 0")
    if np.any(z + d <= 0):
        raise ValueError("reflector_distance + object_distance must be > 0")
    if not 0 < hole_fraction < 1:
        raise ValueError(f"hole_fraction must be in (0, 1), got {hole_fraction}")
    k = np.log(1.0 / hole_fraction)
    h = s * (z + d) / f  # largest object-space spacing that stays within one splat on screen
    out = k / h**2
    return float(out) if out.ndim == 0 else out
