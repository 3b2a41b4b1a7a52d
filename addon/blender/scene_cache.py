"""Per-object preprocessing cache: sample each diffuse mesh once, build its kd-tree once.

A source is keyed by its evaluated geometry and the sampling settings, never by its transform: the
kd-tree is in object space, so a rigid move reuses it (``rebuilds`` does not grow), while an edit of
the mesh or its modifiers resamples that object only.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import bpy
import numpy as np

from ..core.frame import Reflector, Source
from ..core.kdtree import build_kdtree
from ..core.magnification import needed_density
from ..core.sampling import density_for_splats, sample_mesh
from .scene_data import MeshData, read_mesh

MAX_POINTS_PER_OBJECT = 2_000_000
AUTO_MIN_POINTS = 2_000


# needed_density results by geometry, matrices and view (the viewport asks every frame)
_CURVED_CACHE: dict = {}
_CURVED_CACHE_SIZE = 64


def auto_density(
    mesh: MeshData, reflectors: list[MeshData], eye: np.ndarray, focal_px: float, splat: float
) -> float:
    """Points per unit area for ``mesh``: the larger of the paper's rule (sec. 3.1, see
    ``density_for_splats``, with Z, D measured from the bounding boxes) and what the reflectors'
    curvature asks (``core.magnification``: a concave mirror magnifies beyond the flat bound)."""
    obj = mesh.world_vertices()
    refl = np.concatenate([r.world_vertices() for r in reflectors]) if reflectors else obj
    z = float(np.min(np.linalg.norm(refl - eye, axis=1)))
    lo, hi = refl.min(0), refl.max(0)
    gap = np.maximum(np.maximum(lo - obj, obj - hi), 0.0)  # distance of each vertex to the reflector box
    d = float(np.min(np.linalg.norm(gap, axis=1)))
    flat = float(density_for_splats(splat, focal_px, max(z, 1e-6), d))
    return max(flat, curved_density(mesh, obj, reflectors, eye, focal_px, splat))


def curved_density(
    mesh: MeshData,
    world: np.ndarray,
    reflectors: list[MeshData],
    eye: np.ndarray,
    focal_px: float,
    splat: float,
) -> float:
    """``needed_density`` of the object's world box in each reflector (the largest), cached."""
    key = (
        mesh.geometry_key or mesh.name,
        np.asarray(mesh.matrix_world).tobytes(),
        tuple((r.geometry_key or r.name, np.asarray(r.matrix_world).tobytes()) for r in reflectors),
        np.asarray(eye, np.float64).tobytes(),
        float(focal_px),
        float(splat),
    )
    hit = _CURVED_CACHE.get(key)
    if hit is None:
        lo, hi = world.min(0), world.max(0)
        hit = max(
            (
                needed_density(
                    r.world_vertices(),
                    r.faces,
                    r.world_normals(),
                    eye,
                    focal_px,
                    lo,
                    hi,
                    splat,
                    two_sided=r.two_sided,
                )
                for r in reflectors
            ),
            default=0.0,
        )
        if len(_CURVED_CACHE) >= _CURVED_CACHE_SIZE:
            _CURVED_CACHE.pop(next(iter(_CURVED_CACHE)))
        _CURVED_CACHE[key] = hit
    return hit


CHUNK_POINTS = 200_000  # points sampled per step of a chunked (cancellable) resample


def mesh_area(mesh: MeshData) -> float:
    """Total surface area of the triangles (object space, square units)."""
    e1 = mesh.vertices[mesh.faces[:, 1]] - mesh.vertices[mesh.faces[:, 0]]
    e2 = mesh.vertices[mesh.faces[:, 2]] - mesh.vertices[mesh.faces[:, 0]]
    return float(0.5 * np.linalg.norm(np.cross(e1, e2), axis=1).sum())


def point_count(mesh: MeshData, density: float) -> int:
    """How many points ``SceneCache.source`` samples on ``mesh`` at ``density``."""
    return int(np.clip(round(mesh_area(mesh) * density), AUTO_MIN_POINTS, MAX_POINTS_PER_OBJECT))


class SamplingJob:
    """Sampling and kd-tree building of one mesh in steps, so an operator can show progress and cancel.

    Nothing in the cache changes until the last step: a job dropped half-way (cancelled) leaves the
    previous Source in place. One chunk gives exactly what ``SceneCache.source`` gives.
    """

    def __init__(
        self,
        cache: SceneCache,
        mesh: MeshData,
        density: float,
        leaf_size: int,
        seed: int = 0,
        chunk_points: int | None = None,
        autocommit: bool = True,
    ) -> None:
        self.cache, self.mesh, self.density, self.leaf_size, self.seed = cache, mesh, density, leaf_size, seed
        self.autocommit = autocommit  # False: the caller installs with ``commit()`` (all-or-nothing jobs)
        self.key = cache.key(mesh, density, leaf_size, seed)
        self.count = point_count(mesh, density)
        chunk = max(1, int(chunk_points or self.count))
        self._chunks = [min(chunk, self.count - i) for i in range(0, self.count, chunk)]
        self._parts: list = []
        self.steps = len(self._chunks) + 1  # the chunks, then the kd-tree
        self.done_steps = 0
        self.result: Source | None = None

    @property
    def finished(self) -> bool:
        return self.result is not None

    def step(self) -> bool:
        """Do one step; True once the Source is built and in the cache."""
        if self.result is not None:
            return True
        m = self.mesh
        if len(self._parts) < len(self._chunks):
            i = len(self._parts)
            self._parts.append(
                sample_mesh(
                    m.vertices,
                    m.faces,
                    count=self._chunks[i],
                    seed=self.seed + 7919 * i,
                    face_colors=m.face_colors,
                    corner_colors=m.corner_colors,
                    uvs=m.corner_uvs,
                    texture=m.texture,  # both keep row 0 at v = 0 (the bottom), as Blender stores pixels
                    vertex_normals=m.vertex_normals,
                    corner_normals=m.corner_normals,
                )
            )
            self.done_steps += 1
            return False
        parts = self._parts
        positions = np.concatenate([p.positions for p in parts]) if len(parts) > 1 else parts[0].positions
        colors = np.concatenate([p.colors for p in parts]) if len(parts) > 1 else parts[0].colors
        normals = np.concatenate([p.normals for p in parts]) if len(parts) > 1 else parts[0].normals
        tree = build_kdtree(positions, leaf_size=self.leaf_size)
        src = Source(
            name=m.name,
            tree=tree,
            matrix_world=m.matrix_world,
            positions=positions[tree.order],
            colors=colors[tree.order],
            normals=normals[tree.order],
            key=(m.name, self.key),
            area=mesh_area(m),
        )
        self.done_steps += 1
        self.result = src
        self._parts = []
        if self.autocommit:
            self.commit()
        return True

    def commit(self) -> None:
        """Put the finished Source into the cache (replacing the previous one)."""
        if self.result is None:
            raise RuntimeError(f"sampling of '{self.mesh.name}' is not finished")
        self.cache.install(self.mesh.name, self.key, self.result)

    def run(self) -> Source:
        while not self.step():
            pass
        assert self.result is not None
        return self.result


class SceneCache:
    """Holds the sampled, kd-tree-ordered sources between frames, by object name (never a bpy reference).

    ``density_tolerance`` (>= 1) lets a cached source be reused while the asked density stays within that
    factor of the sampled one: the viewport sets it above 1 for automatic density, which changes a
    little with every view or object move. ``hold(name)`` keeps serving an object's old points while its
    geometry is being edited (the live-update debounce); ``release`` ends that.
    """

    def __init__(self) -> None:
        self._sources: dict[str, tuple[tuple, Source]] = {}
        self._held: set[str] = set()
        self.rebuilds = 0
        self.density_tolerance = 1.0
        self._environment: tuple[object, np.ndarray] | None = None

    def clear(self) -> None:
        self._sources.clear()
        self._held.clear()
        self._environment = None

    def __contains__(self, name: str) -> bool:
        return name in self._sources

    def names(self) -> list[str]:
        return list(self._sources)

    def entry(self, name: str) -> tuple[tuple, Source] | None:
        """(key, Source) cached for ``name``; key = (geometry key, density, leaf size, seed)."""
        return self._sources.get(name)

    def total_points(self) -> int:
        return sum(len(src.positions) for _key, src in self._sources.values())

    @staticmethod
    def key(mesh: MeshData, density: float, leaf_size: int, seed: int = 0) -> tuple:
        return (mesh.geometry_key, round(float(density), 6), int(leaf_size), seed)

    def install(self, name: str, key: tuple, src: Source) -> None:
        self._sources[name] = (key, src)
        self._held.discard(name)
        self.rebuilds += 1

    def forget(self, name: str) -> None:
        self._sources.pop(name, None)
        self._held.discard(name)

    def hold(self, name: str) -> None:
        if name in self._sources:
            self._held.add(name)

    def release(self, name: str) -> bool:
        """End a hold; True if ``name`` was held."""
        was = name in self._held
        self._held.discard(name)
        return was

    @property
    def held(self) -> set[str]:
        return set(self._held)

    def _reusable(self, old: tuple, new: tuple, held: bool) -> bool:
        if old == new:
            return True
        same_geometry = old[0] == new[0] or held
        if not (same_geometry and old[2:] == new[2:]):
            return False
        if old[1] == new[1]:
            return True
        lo, hi = sorted((max(old[1], 1e-12), max(new[1], 1e-12)))
        return hi / lo <= self.density_tolerance

    def _adopt_renamed(self, name: str, key: tuple) -> Source | None:
        # A renamed object keeps its geometry: take over the entry of a name that no longer exists.
        for old_name, (old_key, src) in list(self._sources.items()):
            if old_key == key and old_name != name and old_name not in bpy.data.objects:
                del self._sources[old_name]
                self._held.discard(old_name)
                src = replace(src, name=name)  # same Source.key: the GPU copy is reused too
                self._sources[name] = (key, src)
                return src
        return None

    def job(
        self, mesh: MeshData, density: float, leaf_size: int, *args: object, **options: object
    ) -> SamplingJob:
        """A stepwise resample of ``mesh`` (SamplingJob's arguments); installs into this cache when done."""
        return SamplingJob(self, mesh, density, leaf_size, *args, **options)

    def environment(self, key: object, load: Callable[[], np.ndarray]) -> np.ndarray:
        """The world image for ``key``, loaded once while the key stays the same."""
        if self._environment is None or self._environment[0] != key:
            self._environment = (key, load())
        return self._environment[1]

    def source(self, mesh: MeshData, density: float, leaf_size: int, seed: int = 0) -> Source:
        """The Source for ``mesh``: cached unless geometry, density or leaf size changed."""
        src = self.cached(mesh, density, leaf_size, seed)
        return src if src is not None else self.job(mesh, density, leaf_size, seed).run()

    def cached(self, mesh: MeshData, density: float, leaf_size: int, seed: int = 0) -> Source | None:
        """The cached Source for ``mesh`` (with its current matrix), or None if it needs sampling."""
        key = self.key(mesh, density, leaf_size, seed)
        hit = self._sources.get(mesh.name)
        if hit is not None and self._reusable(hit[0], key, mesh.name in self._held):
            src = hit[1]
            src.matrix_world = mesh.matrix_world
            return src
        if hit is None:
            src = self._adopt_renamed(mesh.name, key)
            if src is not None:
                src.matrix_world = mesh.matrix_world
                return src
        return None

    def forget_missing(self, names: set[str]) -> None:
        """Drop objects that left the scene (deleted, renamed, hidden)."""
        for name in [n for n in self._sources if n not in names]:
            self.forget(name)


def world_key(mesh: MeshData) -> tuple:
    """Equal for equal world-space geometry: the object, its geometry and its matrix."""
    return (mesh.name, mesh.geometry_key, np.asarray(mesh.matrix_world, np.float64).tobytes())


def shape_key(mesh: MeshData) -> tuple:
    """Equal for meshes equal up to a rigid motion: the object's geometry and its matrix' linear part up
    to a rotation (L^T L, to 6 digits: Blender keeps matrices in float32, so a rotation alone moves
    L^T L by about 1e-7; one that falls the other side of a rounding step only costs a rebuild)."""
    lin = np.asarray(mesh.matrix_world, np.float64)[:3, :3]
    gram = lin.T @ lin
    scale = max(float(np.abs(gram).max()), 1e-300)
    shape = (np.round(gram / scale, 6) + 0.0).tobytes()  # + 0.0: -0.0 and 0.0 alike
    return (mesh.name, mesh.geometry_key, shape, f"{scale:.6g}", bool(np.linalg.det(lin) < 0))


def reflector_of(mesh: MeshData) -> Reflector:
    """World-space reflector with its metallic tint (the base colour of a metal)."""
    tint = tuple(float(c) for c in mesh.base_color[:3]) + (1.0,)
    faces = mesh.faces
    if np.linalg.det(mesh.matrix_world[:3, :3]) < 0:  # a mirroring scale reverses the winding in world space
        faces = faces[:, [0, 2, 1]]
    return Reflector(
        mesh.name,
        mesh.world_vertices(),
        faces,
        mesh.world_normals(),
        tint,
        world_key(mesh),
        mesh.two_sided,
        metallic=float(np.clip(mesh.metallic, 0.0, 1.0)),
        ior=float(mesh.ior),
        roughness=float(np.clip(mesh.roughness, 0.0, 1.0)),
        shape_key=shape_key(mesh),
        pose=np.asarray(mesh.matrix_world, np.float64),
    )


def read_all(objs: list[bpy.types.Object], depsgraph: bpy.types.Depsgraph) -> list[MeshData]:
    return [read_mesh(o, depsgraph) for o in objs]
