"""Turn a Blender scene and a view (a camera object or a viewport's region_data) into FrameInputs."""

from __future__ import annotations

from collections.abc import Callable

import bpy
import numpy as np

from ..core.frame import FrameInputs, Occluder
from .scene_cache import CHUNK_POINTS, SamplingJob, SceneCache, auto_density, reflector_of, world_key
from .scene_data import MeshData, SceneDataError, read_mesh, scene_roles, uses_nodes


def world_background(
    scene: bpy.types.Scene, cache: SceneCache, version: int = 0
) -> tuple[tuple[float, float, float], np.ndarray | None, object]:
    """The world's colour and, when an environment texture feeds its Background node, the image and
    its key. The pixels are read once per key (image, size, strength, ``version``: the live updates'
    count of image and world edits), not every frame."""
    world = scene.world
    if world is None:
        return (0.05, 0.05, 0.05), None, None
    color = tuple(world.color)
    if world.node_tree is not None and uses_nodes(world):
        for node in world.node_tree.nodes:
            if node.type == "BACKGROUND":
                inp = node.inputs["Color"]
                strength = float(node.inputs["Strength"].default_value)
                if inp.is_linked and inp.links[0].from_node.type == "TEX_ENVIRONMENT":
                    img = inp.links[0].from_node.image
                    if img is not None and img.size[0] > 0:
                        w, h = img.size
                        key = (img.name, w, h, strength, bool(img.is_dirty), version)

                        env = cache.environment(key, lambda img=img, k=strength: _pixels(img, k))
                        return color, env, key
                color = tuple(float(c) * strength for c in inp.default_value[:3])
                break
    return color[:3], None, None


def _pixels(img: bpy.types.Image, strength: float) -> np.ndarray:
    w, h = img.size
    px = np.empty(w * h * 4, np.float32)
    img.pixels.foreach_get(px)
    return px.reshape(h, w, 4) * strength  # row 0 at the bottom


def sun_light(
    scene: bpy.types.Scene, view_layer: bpy.types.ViewLayer
) -> tuple[np.ndarray | None, tuple[float, float, float]]:
    """Direction towards the first visible sun and its diffuse factor (strength / pi x colour).

    Lambert under a sun of irradiance S reflects albedo x S cos / pi, as Cycles' diffuse does
    (without shadows). No sun: (None, 0), and the points keep their own colours.
    """
    for obj in scene.objects:
        if obj.type == "LIGHT" and obj.data.type == "SUN" and obj.visible_get(view_layer=view_layer):
            m = np.array(obj.matrix_world, np.float64)
            direction = m[:3, 2] / np.linalg.norm(m[:3, 2])  # a sun shines along its local -Z
            k = float(obj.data.energy) / np.pi
            return direction, tuple(k * float(c) for c in obj.data.color)
    return None, (0.0, 0.0, 0.0)


def _focal_px(projection: np.ndarray, viewport: tuple[int, int]) -> float:
    return 0.5 * viewport[1] * float(projection[1, 1])


def build_inputs(
    scene: bpy.types.Scene,
    view_layer: bpy.types.ViewLayer,
    view_matrix: np.ndarray,
    projection_matrix: np.ndarray,
    viewport: tuple[int, int],
    cache: SceneCache,
    reflectors: list[str] | None = None,
    diffuse: list[str] | None = None,
    read: Callable[[bpy.types.Object, bpy.types.Depsgraph], MeshData] = read_mesh,
    defer: Callable[[SamplingJob], None] | None = None,
    world_version: int = 0,
) -> FrameInputs:
    """FrameInputs for one view; raises SceneDataError for scenes C3RC cannot use.

    ``read`` turns an object into MeshData: ``read_mesh``, or the viewport's ``MeshCache.read``.
    ``defer``: where an object still needs sampling, hand its job there and leave the object out of
    this frame (the viewport samples in chunks on a timer, never inside its draw callback); None
    samples here and now (headless commands).
    """
    depsgraph = bpy.context.evaluated_depsgraph_get()
    refl_objs, diff_objs = scene_roles(scene, view_layer, reflectors, diffuse)
    if not refl_objs:
        raise SceneDataError(
            "no reflector: give a mesh a metallic, low-roughness material, set its C3RC role to Reflector, "
            "or pass --reflectors NAME"
        )
    if not diff_objs:
        raise SceneDataError("nothing to reflect: no other visible mesh; add one or pass --diffuse NAME")
    refl = [read(o, depsgraph) for o in refl_objs]
    diff: list[MeshData] = [read(o, depsgraph) for o in diff_objs]
    settings = getattr(scene, "c3rc", None)
    leaf = int(settings.leaf_size) if settings else 64
    splat = float(settings.splat_size) if settings else 2.0
    dens_setting = float(settings.density) if settings else 0.0
    inv = np.linalg.inv(view_matrix)
    eye = inv[:3, 3]
    focal = _focal_px(projection_matrix, viewport)
    sources = []
    for m in diff:
        density = dens_setting or auto_density(m, refl, eye, focal, splat)
        if defer is None:
            sources.append(cache.source(m, density, leaf))
            continue
        src = cache.cached(m, density, leaf)
        if src is None:
            defer(cache.job(m, density, leaf, chunk_points=CHUNK_POINTS))
        else:
            sources.append(src)
    cache.forget_missing({m.name for m in diff})
    background, env, env_key = world_background(scene, cache, world_version)
    if settings is not None and settings.background == "COLOR":  # the panel's own colour, no HDRI
        background, env, env_key = tuple(float(c) for c in settings.background_color), None, None
    light_dir, light_color = sun_light(scene, view_layer)
    occluders = [Occluder(m.world_vertices(), m.faces, world_key(m)) for m in refl + diff]
    return FrameInputs(
        view_matrix=np.asarray(view_matrix, np.float64),
        projection_matrix=np.asarray(projection_matrix, np.float64),
        viewport=tuple(int(x) for x in viewport),
        reflectors=[reflector_of(m) for m in refl],
        sources=sources,
        occluders=occluders,
        background=background,
        environment=env,
        environment_key=env_key,
        splat_px=splat,
        light_dir=light_dir,
        cull_backfacing_points=True,
        light_color=light_color,
        ambient=tuple(background) if light_dir is not None else (0.0, 0.0, 0.0),
        multiple_projections=bool(settings.multiple_projections) if settings else True,
    )


def frame_inputs_for_camera(
    scene: bpy.types.Scene,
    camera: bpy.types.Object,
    size: tuple[int, int],
    reflectors: list[str] | None,
    diffuse: list[str] | None,
    cache: SceneCache,
) -> FrameInputs:
    """FrameInputs for a camera object's view at ``size`` pixels."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    view = np.array(camera.matrix_world.inverted(), np.float64)
    proj = np.array(camera.calc_matrix_camera(depsgraph, x=size[0], y=size[1]), np.float64)
    return build_inputs(scene, bpy.context.view_layer, view, proj, size, cache, reflectors, diffuse)
