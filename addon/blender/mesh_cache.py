"""Evaluated meshes kept between viewport frames, so a frame reads only what changed.

Reading a mesh out of Blender (``scene_data.read_mesh``) costs about 25 ms for the 70k-triangle bunny;
the viewport would pay it every frame for every object. The depsgraph handler in ``live`` bumps an
object's version on each geometry or shading update (and a shared version for materials, images and
worlds), and a frame re-reads an object only when its version or its cheap fingerprint changed. The
matrix is read every frame, so moves stay free. Headless commands do not use this cache: without the
add-on's handlers nothing would tell it about edits.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import bpy
import numpy as np

from .scene_data import MeshData, read_mesh


@dataclass
class MeshCache:
    """MeshData by object name with the versions that invalidate them; ``reads``/``hits`` count use."""

    versions: dict[str, int] = field(default_factory=dict)
    shared_version: int = 0
    meshes: dict[str, tuple[tuple | None, MeshData]] = field(default_factory=dict)
    reads: int = 0
    hits: int = 0

    def bump(self, name: str | None = None) -> None:
        """Mark object ``name`` changed, or (None) everything that depends on materials and images."""
        if name is None:
            self.shared_version += 1
        else:
            self.versions[name] = self.versions.get(name, 0) + 1

    def _fingerprint(self, obj: bpy.types.Object) -> tuple:
        data = obj.data
        return (
            self.versions.get(obj.name, 0),
            self.shared_version,
            data.name,
            len(data.vertices),
            len(data.polygons),
            len(obj.modifiers),
            tuple(s.material.name if s.material else "" for s in obj.material_slots),
        )

    def read(self, obj: bpy.types.Object, depsgraph: bpy.types.Depsgraph) -> MeshData:
        """``read_mesh`` with reuse: the cached MeshData (with the current matrix) when nothing changed."""
        key = self._fingerprint(obj) if obj.type == "MESH" else None
        hit = self.meshes.get(obj.name)
        if key is not None and hit is not None and hit[0] == key:
            self.hits += 1
            hit[1].matrix_world = np.array(obj.matrix_world, np.float64)
            return hit[1]
        mesh = read_mesh(obj, depsgraph)  # raises SceneDataError for non-meshes and faceless meshes
        self.reads += 1
        self.meshes[obj.name] = (key, mesh)
        return mesh

    def clear(self) -> None:
        """Forget every mesh (file load, undo/redo, unregister)."""
        self.meshes.clear()
        self.versions.clear()
        self.shared_version = 0
