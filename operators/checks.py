"""What can be wrong with objects an operator is asked to use, as messages that say what to do.

Every check returns None when all is well, else one sentence naming the object. Operators gather the
messages first and change nothing when there is any (all or nothing).
"""

from __future__ import annotations

import bpy
import numpy as np

from ..addon.blender.scene_cache import auto_density, point_count
from ..addon.blender.scene_data import MeshData, SceneDataError, is_reflector, read_mesh
from ..addon.core.budget import GPU_BYTES_PER_POINT
from ..addon.core.c3rc import degenerate_triangles
from ..addon.ui import preferences

ROLE_NAMES = {"REFLECTOR": "reflector", "DIFFUSE": "diffuse source"}


def poll_scene_settings(cls: type, context: bpy.types.Context) -> bool:
    """Operator poll: the scene carries the add-on's settings (else a message says why not)."""
    if getattr(getattr(context, "scene", None), "c3rc", None) is None:
        cls.poll_message_set("No scene with C3RC settings (is the add-on enabled?)")
        return False
    return True


def selection_problem(objects: list[bpy.types.Object]) -> str | None:
    if not objects:
        return "Nothing is selected: select one or more mesh objects in the 3D viewport first"
    return None


def mesh_problem(obj: bpy.types.Object) -> str | None:
    """Why ``obj`` cannot take a role, or None when it can."""
    if obj.type != "MESH":
        return f"'{obj.name}' is a {obj.type.lower()}, not a mesh: C3RC roles take mesh objects only"
    if len(obj.data.polygons) == 0:
        return f"'{obj.name}' has no faces: add faces (or a modifier that makes them) first"
    return None


def usable_triangles(mesh: MeshData) -> int:
    """Triangles that make a C3RC camera: non-degenerate, with finite positions and normals."""
    p = mesh.vertices[mesh.faces]
    finite = np.isfinite(p).all(axis=(1, 2)) & np.isfinite(mesh.vertex_normals[mesh.faces]).all(axis=(1, 2))
    return int(np.count_nonzero(finite & ~degenerate_triangles(p)))  # the plan's rule (float64)


def reflector_problem(obj: bpy.types.Object, depsgraph: bpy.types.Depsgraph) -> str | None:
    """A reflector needs faces with an area and finite normals (its evaluated mesh, modifiers applied)."""
    try:
        mesh = read_mesh(obj, depsgraph)
    except SceneDataError as exc:
        return str(exc)
    if usable_triangles(mesh) == 0:
        return (
            f"'{obj.name}' has no usable normals: every face has zero area or its normals are not numbers. "
            "Merge by distance, apply the scale, or recalculate the normals (Mesh > Normals)"
        )
    return None


def view_of(context: bpy.types.Context) -> tuple[np.ndarray, float] | None:
    """(eye, focal length in px) of the 3D view the operator runs in, else of the scene camera."""
    rv3d, region = getattr(context, "region_data", None), getattr(context, "region", None)
    if rv3d is not None and region is not None and hasattr(rv3d, "view_matrix"):
        eye = np.linalg.inv(np.array(rv3d.view_matrix, np.float64))[:3, 3]
        return eye, 0.5 * region.height * float(np.array(rv3d.window_matrix)[1, 1])
    cam = context.scene.camera
    if cam is not None and cam.type == "CAMERA":
        render = context.scene.render
        height = render.resolution_y * render.resolution_percentage / 100
        width = render.resolution_x * render.resolution_percentage / 100
        sensor = cam.data.sensor_width if cam.data.sensor_fit != "VERTICAL" else cam.data.sensor_height
        size = width if cam.data.sensor_fit != "VERTICAL" else height
        return np.array(cam.matrix_world.translation), cam.data.lens / sensor * size
    return None


def estimated_density(context: bpy.types.Context, mesh: MeshData, reflectors: list[MeshData]) -> float:
    """The density the viewport would use: the scene's, else the automatic one for the current view."""
    settings = context.scene.c3rc
    if settings.density > 0:
        return float(settings.density)
    view = view_of(context)
    if view is None or not reflectors:
        return 0.0  # point_count then gives the minimum
    return auto_density(mesh, reflectors, view[0], view[1], float(settings.splat_size))


def budget_problem(
    context: bpy.types.Context, diffuse: list[MeshData], reflectors: list[MeshData], new: set[str]
) -> str | None:
    """Do the point clouds of ``diffuse`` fit the GPU memory budget? ``new`` names those being added."""
    budget = preferences.current(context).gpu_budget_mb * 2**20
    need = {
        m.name: point_count(m, estimated_density(context, m, reflectors)) * GPU_BYTES_PER_POINT
        for m in diffuse
    }
    total = sum(need.values())
    if total <= budget:
        return None
    worst = max((n for n in need if n in new), key=need.get, default=max(need, key=need.get))
    return (
        f"'{worst}' is too large for the GPU memory budget: its points need {need[worst] / 2**20:.0f} MiB, "
        f"all diffuse sources together {total / 2**20:.0f} MiB of {budget / 2**20:.0f} MiB. Lower the point "
        "density in the C3RC panel, or raise the GPU memory budget in the add-on preferences"
    )


def resolved_role(obj: bpy.types.Object) -> str:
    """REFLECTOR, DIFFUSE or IGNORE, with AUTO resolved from the material."""
    if obj.type != "MESH" or obj.c3rc.role == "IGNORE":
        return "IGNORE"
    return "REFLECTOR" if is_reflector(obj) else "DIFFUSE"
