"""Evaluated meshes kept between viewport frames, so a frame reads only what changed.

Reading a mesh out of Blender (``scene_data.read_mesh``) costs about 25 ms for the 70k-triangle bunny;
the viewport would pay it every frame for every object. The depsgraph handler in ``live`` bumps an
object's version on each geometry or shading update (and a shared version for materials, images and
worlds), and a frame re-reads an object only when its version or its cheap fingerprint changed. The
matrix is read every frame, so moves stay free. Headless commands do not use this cache: without the
add-on's handlers nothing would tell it about edits.
"""

from __future__ import annotations

import bpy
import numpy as np

from .scene_data import MeshData, read_mesh

_versions: dict[str, int] = {}
_shared_version = [0]
_meshes: dict[str, tuple[tuple, MeshData]] = {}
stats = {"reads": 0, "hits": 0}


def bump(name: str | None = None) -> None:
    """Mark object ``name`` changed, or (None) everything that depends on materials and images."""
    if name is None:
        _shared_version[0] += 1
    else:
        _versions[name] = _versions.get(name, 0) + 1


def _fingerprint(obj: bpy.types.Object) -> tuple:
    data = obj.data
    return (
        _versions.get(obj.name, 0),
        _shared_version[0],
        data.name,
        len(data.vertices),
        len(data.polygons),
        len(obj.modifiers),
        tuple(s.material.name if s.material else "" for s in obj.material_slots),
    )


def read(obj: bpy.types.Object, depsgraph: bpy.types.Depsgraph) -> MeshData:
    """``read_mesh`` with reuse: the cached MeshData (with the current matrix) when nothing changed."""
    key = _fingerprint(obj) if obj.type == "MESH" else None
    hit = _meshes.get(obj.name)
    if key is not None and hit is not None and hit[0] == key:
        stats["hits"] += 1
        hit[1].matrix_world = np.array(obj.matrix_world, np.float64)
        return hit[1]
    mesh = read_mesh(obj, depsgraph)  # raises SceneDataError for non-meshes and faceless meshes
    stats["reads"] += 1
    _meshes[obj.name] = (key, mesh)
    return mesh


def clear() -> None:
    """Forget every mesh (file load, undo/redo, unregister)."""
    _meshes.clear()
    _versions.clear()
    _shared_version[0] = 0
