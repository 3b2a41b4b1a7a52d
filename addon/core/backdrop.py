"""The backdrop of the headless commands: the diffuse meshes themselves, drawn on the GPU
(gpu/backdrop.py) with their surfaces coloured as their sampled points are (core/sampling.py) and
shaded as the reflected points are (Cycles' diffuse and the material's specular layer). Here, what a
mesh's triangles carry to the GPU: per corner, its position, shading normal, colour and texture
coordinate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .specular import gloss_uniform


@dataclass(frozen=True, eq=False)
class SurfaceLook:
    """What colours a diffuse mesh's surface (the arrays of its MeshData, not copies)."""

    face_colors: np.ndarray  # (F, 4) linear RGBA: each triangle's material base colour
    corner_colors: np.ndarray | None = None  # (F, 3, 4) the active colour attribute
    corner_uvs: np.ndarray | None = None  # (F, 3, 2) the active UV map
    texture: np.ndarray | None = None  # (H, W, 4) linear RGBA on the base colour, row 0 at the bottom
    corner_normals: np.ndarray | None = None  # (F, 3, 3) as Blender shades them
    vertex_normals: np.ndarray | None = None  # (V, 3) smooth
    gloss: tuple[float, float, float] | None = None  # its specular layer, as Source.gloss
    emission: tuple[float, float, float] = (0.0, 0.0, 0.0)  # its emitted radiance, as Source.emission

    def gloss_uniform(self) -> tuple[float, float, float, float]:
        """The shaders' ``gloss`` (specular.gloss_uniform)."""
        return gloss_uniform(self.gloss)

    @property
    def textured(self) -> bool:
        return self.texture is not None and self.corner_uvs is not None


# A mesh of more triangles than this is drawn on shared vertices instead of separate corners (a
# corner's 40 bytes on the GPU, and its arrays while they are built, would run to gigabytes for the
# multi-million-triangle scans users reflect): smooth vertex normals, and a vertex takes one of its
# triangles' colours and texture coordinates (flat shading, material borders and UV seams blur there).
MAX_CORNER_TRIANGLES = 1_000_000


@dataclass(frozen=True, eq=False)
class CornerArrays:
    """What a TRIS batch draws of a mesh (float32): its triangles' separate corners (3 F of each,
    ``indices`` None), or past MAX_CORNER_TRIANGLES its shared vertices and ``indices`` (F, 3)."""

    positions: np.ndarray  # (3 F | V, 3)
    normals: np.ndarray  # (3 F | V, 3) unit
    colors: np.ndarray  # (3 F | V, 4) linear RGBA; white where the texture colours the surface
    uvs: np.ndarray  # (3 F | V, 2); zeros without a texture
    indices: np.ndarray | None = None  # (F, 3) int32 into the shared vertices


def corner_arrays(
    vertices: np.ndarray, faces: np.ndarray, look: SurfaceLook, max_triangles: int = MAX_CORNER_TRIANGLES
) -> CornerArrays:
    """Per corner of each triangle: the sampled points' sources of colour in their order (the image
    texture, else the colour attribute, else the material's colour) and their normals (Blender's
    corner normals, else the smooth vertex normals, else the face's)."""
    faces = np.asarray(faces, np.int64)
    v32 = np.asarray(vertices, np.float32)
    nf = len(faces)
    shared = nf > max_triangles
    if shared:  # one value per vertex, from one of its triangles
        n = _vertex_normals(v32, faces, look)
        n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-30)
        colors, uvs = np.ones((len(v32), 4), np.float32), np.zeros((len(v32), 2), np.float32)
        per_corner = _corner_colors(look)
        for k in range(3):  # a triangle's three corners
            if look.textured:
                uvs[faces[:, k]] = look.corner_uvs[:, k]
            else:
                colors[faces[:, k]] = per_corner[:, k] if per_corner.ndim == 3 else per_corner
        return CornerArrays(v32, n.astype(np.float32), colors, uvs, faces.astype(np.int32))
    corners = v32[faces]  # (F, 3, 3)
    face_n = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    face_n /= np.maximum(np.linalg.norm(face_n, axis=-1, keepdims=True), 1e-30)
    if look.corner_normals is not None:
        n = np.asarray(look.corner_normals, np.float32)
    elif look.vertex_normals is not None:
        n = np.asarray(look.vertex_normals, np.float32)[faces]
    else:
        n = np.repeat(face_n[:, None], 3, axis=1)
    length = np.linalg.norm(n, axis=-1, keepdims=True)
    # A zero normal (degenerate corners) takes its face's, as the sampled points do.
    n = np.where(length > 1e-12, n / np.maximum(length, 1e-30), face_n[:, None])
    uvs = np.zeros((nf, 3, 2), np.float32)
    if look.textured:
        colors = np.ones((nf, 3, 4), np.float32)
        uvs = np.asarray(look.corner_uvs, np.float32)
    else:
        colors = _corner_colors(look)
        if colors.ndim == 2:
            colors = np.repeat(colors[:, None], 3, axis=1)
    return CornerArrays(
        *(np.ascontiguousarray(a.reshape(3 * nf, -1), np.float32) for a in (corners, n, colors, uvs))
    )


def _corner_colors(look: SurfaceLook) -> np.ndarray:
    """(F, 3, 4) the colour attribute's corners, else (F, 4) the material's colour, RGBA float32."""
    c = np.asarray(look.corner_colors if look.corner_colors is not None else look.face_colors, np.float32)
    if c.shape[-1] == 3:
        c = np.concatenate([c, np.ones((*c.shape[:-1], 1), np.float32)], axis=-1)
    return c


def _vertex_normals(v: np.ndarray, faces: np.ndarray, look: SurfaceLook) -> np.ndarray:
    """(V, 3) the smooth vertex normals, else the area-weighted sums of the faces' normals."""
    if look.vertex_normals is not None:
        return np.array(look.vertex_normals, np.float32)
    p = v[faces]
    face_n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    n = np.zeros_like(v)
    for k in range(3):  # a triangle's three corners
        np.add.at(n, faces[:, k], face_n)
    return n
