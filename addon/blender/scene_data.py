"""Read what the C3RC core needs out of a Blender scene: triangles, normals, colours, roles.

The numeric core sees only numpy arrays; this module is the one place that walks bpy data. Meshes are
read from the evaluated depsgraph (modifiers applied) in object space, together with their world matrix,
so that a rigid move changes the matrix alone.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field

import bpy
import numpy as np

from ..core.orient import orient

METALLIC_MIN = 0.5  # AUTO role: a material at least this metallic ...
ROUGHNESS_MAX = 0.3  # ... and at most this rough is a mirror


class SceneDataError(ValueError):
    """The scene cannot be used as asked; the message says what to change."""


@dataclass
class MeshData:
    """One evaluated mesh object, triangulated, in object space (Blender units)."""

    name: str
    vertices: np.ndarray  # (V, 3) float64
    faces: np.ndarray  # (F, 3) int64, loop triangles
    vertex_normals: np.ndarray  # (V, 3) float64, unit, smooth (the reflector's construction rays)
    matrix_world: np.ndarray  # (4, 4) float64
    face_colors: np.ndarray  # (F, 4) linear RGBA: the base colour of each triangle's material
    corner_colors: np.ndarray | None = None  # (F, 3, 4) linear RGBA from the active colour attribute
    corner_uvs: np.ndarray | None = None  # (F, 3, 2) active UV map
    texture: np.ndarray | None = None  # (H, W, 4) linear RGBA image on the base colour, row 0 at the bottom
    metallic: float = 0.0
    roughness: float = 0.5
    ior: float = 1.5  # the Principled BSDF's IOR (a non-metallic reflector's Fresnel)
    specular_level: float = 0.0  # its Specular IOR Level (0.5 by default); 0: no specular layer
    emission: tuple[float, float, float] = (0.0, 0.0, 0.0)  # its emitted radiance (material_emission)
    base_color: tuple[float, float, float, float] = (0.8, 0.8, 0.8, 1.0)
    geometry_key: tuple = field(default=())  # changes when geometry or modifiers change, not on moves
    # (F, 3, 3) float64 normals at each triangle's corners as Blender shades them (flat faces, sharp
    # edges, custom normals): what sampled points carry. None: interpolate the vertex normals.
    corner_normals: np.ndarray | None = None
    two_sided: bool = False  # open or inconsistently wound (see core.orient)
    closed: bool = False  # watertight

    def world_vertices(self) -> np.ndarray:
        m = self.matrix_world
        return self.vertices @ m[:3, :3].T + m[:3, 3]

    def world_normals(self) -> np.ndarray:
        # Normals transform by the inverse transpose, which differs from the matrix under non-uniform scale.
        n = self.vertex_normals @ np.linalg.inv(self.matrix_world[:3, :3])
        return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def uses_nodes(idblock: bpy.types.ID) -> bool:
    """Whether a material or world shades with its node tree (always, from Blender 5.0 on, where
    ``use_nodes`` is deprecated)."""
    return bpy.app.version >= (5, 0, 0) or bool(idblock.use_nodes)


def _principled(material: bpy.types.Material | None) -> bpy.types.Node | None:
    if material is None or material.node_tree is None or not uses_nodes(material):
        return None
    for node in material.node_tree.nodes:
        if node.type == "BSDF_PRINCIPLED":
            return node
    return None


def material_params(material: bpy.types.Material | None) -> tuple[tuple[float, ...], float, float]:
    """(base colour RGBA, metallic, roughness) of a material: Principled BSDF inputs, else viewport values."""
    if material is None:
        return (0.8, 0.8, 0.8, 1.0), 0.0, 0.5
    node = _principled(material)
    if node is None:
        return tuple(material.diffuse_color), float(material.metallic), float(material.roughness)
    return (
        tuple(node.inputs["Base Color"].default_value),
        float(node.inputs["Metallic"].default_value),
        float(node.inputs["Roughness"].default_value),
    )


def material_ior(material: bpy.types.Material | None) -> float:
    """The Principled BSDF's IOR (1.5, Blender's default, without one)."""
    node = _principled(material)
    if node is None or "IOR" not in node.inputs:
        return 1.5
    return float(node.inputs["IOR"].default_value)


def material_emission(material: bpy.types.Material | None) -> tuple[float, float, float]:
    """The Principled BSDF's emitted radiance, Emission Color x Emission Strength as Cycles takes
    them (their values: a texture linked into either is not read); black without one."""
    node = _principled(material)
    if node is None or "Emission Color" not in node.inputs or "Emission Strength" not in node.inputs:
        return (0.0, 0.0, 0.0)
    strength = float(node.inputs["Emission Strength"].default_value)
    return tuple(float(c) * strength for c in node.inputs["Emission Color"].default_value[:3])


def material_specular_level(material: bpy.types.Material | None) -> float:
    """The Principled BSDF's Specular IOR Level (0.5 by default); 0 without a Principled BSDF (a plain
    diffuse shader has no specular layer)."""
    node = _principled(material)
    if node is None or "Specular IOR Level" not in node.inputs:
        return 0.0
    return float(node.inputs["Specular IOR Level"].default_value)


def base_color_image(material: bpy.types.Material | None) -> np.ndarray | None:
    """Pixels (H, W, 4) of an image texture linked straight into the Base Color, or None."""
    node = _principled(material)
    if node is None or not node.inputs["Base Color"].is_linked:
        return None
    src = node.inputs["Base Color"].links[0].from_node
    if src.type != "TEX_IMAGE" or src.image is None or src.image.size[0] == 0:
        return None
    w, h = src.image.size
    px = np.empty(w * h * 4, np.float32)
    src.image.pixels.foreach_get(px)
    return px.reshape(h, w, 4)


def is_reflector(obj: bpy.types.Object) -> bool:
    """The object's role, with AUTO resolved from its first material."""
    role = obj.c3rc.role if hasattr(obj, "c3rc") else "AUTO"
    if role != "AUTO":
        return role == "REFLECTOR"
    mats = [s.material for s in obj.material_slots if s.material]
    if not mats:
        return False
    _, metallic, roughness = material_params(mats[0])
    return metallic >= METALLIC_MIN and roughness <= ROUGHNESS_MAX


def check_finite(name: str, vertices: np.ndarray, matrix: np.ndarray) -> None:
    """SceneDataError naming the object when a vertex or its transform is NaN or infinite."""
    bad = int(np.count_nonzero(~np.isfinite(vertices).all(axis=1)))
    if bad:
        raise SceneDataError(
            f"'{name}' has {bad} vertices that are not finite numbers (NaN or inf): delete or fix them "
            "(e.g. Mesh > Clean Up, or undo the edit that made them), or set its C3RC role to Ignore"
        )
    if not np.isfinite(matrix).all():
        raise SceneDataError(
            f"'{name}' has a transform that is not finite (NaN or inf): reset its location, rotation and "
            "scale (Object > Clear), or set its C3RC role to Ignore"
        )


#: orient()'s results by mesh content (vertex count, triangle count, hashes of positions, triangles and
#: normals): the headless commands read a scene once per frame without the viewport's change
#: tracking, and orienting is most of a read (teapot example: 17 of 30 ms). Content keys cannot go
#: stale; a few meshes are kept, read-only.
_ORIENTED: OrderedDict[tuple, tuple] = OrderedDict()
ORIENTED_KEPT = 16


def _oriented(key: tuple, vertices: np.ndarray, tris: np.ndarray, normals: np.ndarray) -> tuple:
    hit = _ORIENTED.get(key)
    if hit is not None:
        _ORIENTED.move_to_end(key)
        return hit
    faces, vnormals, two_sided, closed = orient(vertices, tris.astype(np.int64), normals.astype(np.float64))
    for a in (faces, vnormals):
        a.flags.writeable = False
    _ORIENTED[key] = out = (faces, vnormals, two_sided, closed)
    while len(_ORIENTED) > ORIENTED_KEPT:
        _ORIENTED.popitem(last=False)
    return out


def read_mesh(
    obj: bpy.types.Object,
    depsgraph: bpy.types.Depsgraph,
    matrix_world: object | None = None,
    name: str | None = None,
) -> MeshData:
    """Triangulate the evaluated mesh of ``obj`` and read positions, normals, colours and UVs.

    ``matrix_world`` and ``name`` override the object's own for a depsgraph instance of it.
    """
    if obj.type != "MESH":
        raise SceneDataError(
            f"'{obj.name}' is a {obj.type.lower()}, not a mesh: give C3RC roles to meshes only"
        )
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        mesh.calc_loop_triangles()
        nv, nt = len(mesh.vertices), len(mesh.loop_triangles)
        if nt == 0:
            raise SceneDataError(f"'{obj.name}' has no faces: add faces or remove it from the C3RC roles")
        co = np.empty(nv * 3, np.float32)
        mesh.vertices.foreach_get("co", co)
        tris = np.empty(nt * 3, np.int32)
        mesh.loop_triangles.foreach_get("vertices", tris)
        loops = np.empty(nt * 3, np.int32)
        mesh.loop_triangles.foreach_get("loops", loops)
        mat_index = np.empty(nt, np.int32)
        mesh.loop_triangles.foreach_get("material_index", mat_index)
        normals = np.empty(nv * 3, np.float32)
        mesh.vertex_normals.foreach_get("vector", normals)
        corner = np.empty(len(mesh.loops) * 3, np.float32)
        mesh.corner_normals.foreach_get("vector", corner)  # Blender 4.1+: split normals, always current

        slots = [s.material for s in obj.material_slots] or [None]
        params = [material_params(m) for m in slots]
        palette = np.array([p[0] for p in params], np.float32).reshape(-1, 4)
        face_colors = palette[np.clip(mat_index, 0, len(palette) - 1)]
        base, metallic, roughness = params[0]

        corner_colors = _corner_colors(mesh, tris, loops)
        uvs = None
        if mesh.uv_layers.active is not None:
            uv = np.empty(len(mesh.loops) * 2, np.float32)
            mesh.uv_layers.active.uv.foreach_get("vector", uv)
            uvs = uv.reshape(-1, 2)[loops].reshape(nt, 3, 2).astype(np.float64)
        texture = base_color_image(slots[0])
        key = (nv, nt, hash(co.tobytes()), hash(tris.tobytes()))
        vertices = co.reshape(nv, 3).astype(np.float64)
        matrix = np.array(obj.matrix_world if matrix_world is None else matrix_world, np.float64)
        check_finite(obj.name, vertices, matrix)
        faces, vnormals, two_sided, closed = _oriented(
            (*key, hash(normals.tobytes())), vertices, tris.reshape(nt, 3), normals.reshape(nv, 3)
        )
        # Triangles that orient() re-wound swap their last two corners: per-corner data follows.
        swapped = faces[:, 1] != tris.reshape(nt, 3)[:, 1]
        corner_colors, uvs, corner_normals = (
            None if a is None else np.where(swapped[:, None, None], a[:, [0, 2, 1]], a)
            for a in (corner_colors, uvs, corner.reshape(-1, 3)[loops].reshape(nt, 3, 3).astype(np.float64))
        )
        if closed:  # shading normals on the outward side of their (now outward) face, as Cycles turns them
            p = vertices[faces]
            outward = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])[:, None, :]
            corner_normals = np.where(
                np.sum(corner_normals * outward, -1, keepdims=True) < 0, -corner_normals, corner_normals
            )
        return MeshData(
            name=obj.name if name is None else name,
            vertices=vertices,
            faces=faces,
            vertex_normals=vnormals,
            matrix_world=matrix,
            face_colors=face_colors,
            corner_colors=corner_colors,
            corner_uvs=uvs if texture is not None else None,
            texture=texture,
            metallic=metallic,
            roughness=roughness,
            ior=material_ior(slots[0]),
            specular_level=material_specular_level(slots[0]),
            emission=material_emission(slots[0]),
            base_color=tuple(base),
            geometry_key=key,
            two_sided=two_sided,
            closed=closed,
            corner_normals=corner_normals,
        )
    finally:
        evaluated.to_mesh_clear()


def _corner_colors(mesh: bpy.types.Mesh, tris: np.ndarray, loops: np.ndarray) -> np.ndarray | None:
    attr = mesh.color_attributes.active_color if hasattr(mesh, "color_attributes") else None
    if attr is None or attr.domain not in {"POINT", "CORNER"}:
        return None
    n = len(attr.data)
    col = np.empty(n * 4, np.float32)
    attr.data.foreach_get("color", col)  # linear scene colours for both byte and float attributes
    col = col.reshape(n, 4)
    index = tris if attr.domain == "POINT" else loops
    return col[index].reshape(-1, 3, 4)


def scene_roles(
    scene: bpy.types.Scene,
    view_layer: bpy.types.ViewLayer,
    reflectors: list[str] | None = None,
    diffuse: list[str] | None = None,
) -> tuple[list[bpy.types.Object], list[bpy.types.Object]]:
    """Reflector and diffuse objects: explicit names when given, else roles and materials decide.

    Raises SceneDataError for unknown names or non-mesh objects, naming them.
    """

    def named(names: list[str], what: str) -> list[bpy.types.Object]:
        missing = [n for n in names if n not in scene.objects]
        if missing:
            raise SceneDataError(
                f"no object named {', '.join(map(repr, missing))} in scene '{scene.name}' ({what})"
            )
        objs = [scene.objects[n] for n in names]
        bad = [o.name for o in objs if o.type != "MESH"]
        if bad:
            raise SceneDataError(f"{', '.join(map(repr, bad))} not a mesh ({what}): C3RC needs mesh objects")
        return objs

    visible = [o for o in scene.objects if o.type == "MESH" and o.visible_get(view_layer=view_layer)]
    visible = [o for o in visible if not (hasattr(o, "c3rc") and o.c3rc.role == "IGNORE")]
    refl = named(reflectors, "reflectors") if reflectors else [o for o in visible if is_reflector(o)]
    if diffuse:
        diff = named(diffuse, "diffuse sources")
        both = sorted({o.name for o in refl} & {o.name for o in diff})
        if both:
            how = (
                "in --reflectors and --diffuse"
                if reflectors
                else "a reflector (role or material) and in --diffuse"
            )
            raise SceneDataError(
                f"{', '.join(map(repr, both))} is {how}: an object cannot reflect itself; give it one role"
            )
    else:
        chosen = {o.name for o in refl}
        diff = [o for o in visible if o.name not in chosen and not is_reflector(o)]
        diff = [o for o in diff if not _instances_only(o)]  # its instances are read on their own
    return refl, diff


def _instances_only(obj: bpy.types.Object) -> bool:
    """A geometry-nodes object whose result is instances only (no faces of its own)."""
    if not any(m.type == "NODES" and m.show_viewport for m in obj.modifiers):
        return False
    evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    return len(evaluated.data.polygons) == 0
