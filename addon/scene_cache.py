"""Per-object preprocessing cache: sample each diffuse mesh once, build its kd-tree once.

A source is keyed by its evaluated geometry and the sampling settings, never by its transform: the
kd-tree is in object space, so a rigid move reuses it (``rebuilds`` does not grow), while an edit of
the mesh or its modifiers resamples that object only.
"""

from __future__ import annotations

import bpy
import numpy as np

from .core.kdtree import build_kdtree
from .core.sampling import density_for_splats, sample_mesh
from .renderer import Reflector, Source
from .scene_data import MeshData, read_mesh

MAX_POINTS_PER_OBJECT = 2_000_000
AUTO_MIN_POINTS = 2_000


def auto_density(
    mesh: MeshData, reflectors: list[MeshData], eye: np.ndarray, focal_px: float, splat: float
) -> float:
    """The paper's rule (sec. 3.1, see ``density_for_splats``) with Z, D measured from the bounding boxes."""
    obj = mesh.world_vertices()
    refl = np.concatenate([r.world_vertices() for r in reflectors]) if reflectors else obj
    z = float(np.min(np.linalg.norm(refl - eye, axis=1)))
    lo, hi = refl.min(0), refl.max(0)
    gap = np.maximum(np.maximum(lo - obj, obj - hi), 0.0)  # distance of each vertex to the reflector box
    d = float(np.min(np.linalg.norm(gap, axis=1)))
    return float(density_for_splats(splat, focal_px, max(z, 1e-6), d))


class SceneCache:
    """Holds the sampled, kd-tree-ordered sources between frames."""

    def __init__(self) -> None:
        self._sources: dict[str, tuple[tuple, Source]] = {}
        self.rebuilds = 0

    def clear(self) -> None:
        self._sources.clear()

    def source(self, mesh: MeshData, density: float, leaf_size: int, seed: int = 0) -> Source:
        """The Source for ``mesh``: cached unless geometry, density or leaf size changed."""
        key = (mesh.geometry_key, round(float(density), 6), int(leaf_size), seed)
        hit = self._sources.get(mesh.name)
        if hit is not None and hit[0] == key:
            src = hit[1]
            src.matrix_world = mesh.matrix_world
            return src
        area = (
            0.5
            * np.linalg.norm(
                np.cross(
                    *(mesh.vertices[mesh.faces[:, k]] - mesh.vertices[mesh.faces[:, 0]] for k in (1, 2))
                ),
                axis=1,
            ).sum()
        )
        count = int(np.clip(round(area * density), AUTO_MIN_POINTS, MAX_POINTS_PER_OBJECT))
        points = sample_mesh(
            mesh.vertices,
            mesh.faces,
            count=count,
            seed=seed,
            face_colors=mesh.face_colors,
            corner_colors=mesh.corner_colors,
            uvs=mesh.corner_uvs,
            texture=mesh.texture,  # both keep row 0 at v = 0 (the bottom), as Blender stores pixels
            vertex_normals=mesh.vertex_normals,
        )
        tree = build_kdtree(points.positions, leaf_size=leaf_size)
        src = Source(
            key=(mesh.name, key),
            name=mesh.name,
            positions=points.positions[tree.order],
            colors=points.colors[tree.order],
            tree=tree,
            matrix_world=mesh.matrix_world,
        )
        self._sources[mesh.name] = (key, src)
        self.rebuilds += 1
        return src

    def forget_missing(self, names: set[str]) -> None:
        """Drop objects that left the scene (deleted, renamed, hidden)."""
        for name in [n for n in self._sources if n not in names]:
            del self._sources[name]


def reflector_of(mesh: MeshData) -> Reflector:
    """World-space reflector with its metallic tint (the base colour of a metal)."""
    tint = tuple(float(c) for c in mesh.base_color[:3]) + (1.0,)
    return Reflector(mesh.name, mesh.world_vertices(), mesh.faces, mesh.world_normals(), tint)


def read_all(objs: list[bpy.types.Object], depsgraph: bpy.types.Depsgraph) -> list[MeshData]:
    return [read_mesh(o, depsgraph) for o in objs]
