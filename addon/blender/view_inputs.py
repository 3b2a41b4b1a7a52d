"""Turn a Blender scene and a view (a camera object or a viewport's region_data) into FrameInputs."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import bpy
import numpy as np

from ..core.backdrop import SurfaceLook
from ..core.budget import GPU_BYTES_PER_POINT, check_budget
from ..core.frame import FrameInputs, Occluder, Source, reflector_occluder
from ..core.lod import DEFAULT_LOD_PX
from ..core.mirror_points import MirrorPointsJob, mirror_sources, seeing_themselves
from ..core.orient import winding_number
from ..core.specular import f0_of
from . import prefs
from .lights import scene_lights
from .scene_cache import (
    CHUNK_POINTS,
    SamplingJob,
    SceneCache,
    auto_density,
    point_count,
    reflector_of,
)
from .scene_data import MeshData, SceneDataError, is_reflector, read_mesh, scene_roles, uses_nodes
from .view_transform import ViewTableJob, cached_lut, scene_lut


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
    camera_name: str | None = None,
    mirror_points: bool = True,
) -> FrameInputs:
    """FrameInputs for one view; raises SceneDataError for scenes C3RC cannot use.

    ``read`` turns an object into MeshData: ``read_mesh``, or the viewport's ``MeshCache.read``.
    ``defer``: where an object still needs sampling, hand its job there and leave the object out of
    this frame (the viewport samples in chunks on a timer, never inside its draw callback); None
    samples here and now (headless commands).
    ``camera_name``: a camera's view (render, compare), refused when the camera is inside a closed
    reflector; the viewport flies through mirrors and just sees none from inside.
    ``mirror_points``: whether the renderer draws the reflectors' own points (its
    ``draws_mirror_points``); without, the viewport defers only the test of which reflectors can see
    themselves, never their sampling.
    """
    depsgraph = bpy.context.evaluated_depsgraph_get()
    refl_objs, diff_objs = scene_roles(scene, view_layer, reflectors, diffuse)
    if not refl_objs:
        raise SceneDataError(
            "no reflector: give a mesh a metallic, low-roughness material, set its C3RC role to Reflector, "
            "or pass --reflectors NAME"
        )
    instances = instanced_sources(depsgraph, diffuse)
    if not diff_objs and not instances:
        raise SceneDataError("nothing to reflect: no other visible mesh; add one or pass --diffuse NAME")
    refl = [read(o, depsgraph) for o in refl_objs]
    diff: list[MeshData] = [read(o, depsgraph) for o in diff_objs]
    for obj in {o.name: o for o, _m, _n in instances if o.name not in {m.name for m in diff}}.values():
        diff.append(read(obj, depsgraph))  # an instanced mesh that is not in the scene itself
    settings = getattr(scene, "c3rc", None)
    leaf = int(settings.leaf_size) if settings else 64
    splat = float(settings.splat_size) if settings else 2.0
    dens_setting = float(settings.density) if settings else 0.0
    inv = np.linalg.inv(view_matrix)
    eye = inv[:3, 3]
    if camera_name is not None and abs(projection_matrix[3, 3]) < 0.5:  # perspective: the eye is a point
        check_eye_outside(eye, refl, camera_name)
    focal = _focal_px(projection_matrix, viewport)
    densities = {m.name: dens_setting or auto_density(m, refl, eye, focal, splat) for m in diff}
    if not dens_setting:
        densities = _fit_budget(diff, densities, prefs.current().gpu_budget_mb)
    # Before any sampling: a file or density over the budget is refused at once, not after minutes.
    check_budget(_points_needed(diff, densities, leaf, cache), prefs.current().gpu_budget_mb)
    by_name: dict[str, Source] = {}
    for m in diff:
        if defer is None:
            by_name[m.name] = _with_material(cache.source(m, densities[m.name], leaf), m)
            continue
        src = cache.cached(m, densities[m.name], leaf)
        if src is None:
            defer(cache.job(m, densities[m.name], leaf, chunk_points=CHUNK_POINTS))
        else:
            by_name[m.name] = _with_material(src, m)
    cache.forget_missing({m.name for m in diff})
    direct = {o.name for o in diff_objs}
    sources = [by_name[n] for n in by_name if n in direct]
    # Instances share their mesh's points and kd-tree (same Source.key: one GPU copy), with their matrix.
    sources += [
        replace(by_name[o.name], name=n, matrix_world=mw) for o, mw, n in instances if o.name in by_name
    ]
    shown = [m for m in diff if m.name in direct]
    meshes = {m.name: m for m in diff}
    shown += [replace(meshes[o.name], matrix_world=mw) for o, mw, _n in instances]
    background, env, env_key = world_background(scene, cache, world_version)
    if settings is not None and settings.background == "COLOR":  # the panel's own colour, no HDRI
        background, env, env_key = tuple(float(c) for c in settings.background_color), None, None
    lights, _left_out = scene_lights(scene, view_layer)
    # The diffuse meshes in object space with their matrices: nothing per frame until a mesh changes.
    occluders = [
        Occluder(m.vertices, m.faces, (m.name, m.geometry_key), m.matrix_world, look=surface_look(m))
        for m in shown
    ]
    reflectors = [reflector_of(m) for m in refl]
    view = np.asarray(view_matrix, np.float64)
    offset = None
    if np.abs(eye).max() > FAR_FROM_ORIGIN:  # float32 keeps ~7 digits: draw relative to the eye
        offset = eye.copy()
        move, back = np.eye(4), np.eye(4)
        move[:3, 3], back[:3, 3] = -offset, offset
        view = view @ back
        moved = offset.tobytes()  # the GPU batches of moved geometry are new ones
        reflectors = [
            replace(r, vertices=r.vertices - offset, key=(r.key, moved), pose=_moved(move, r.pose))
            for r in reflectors
        ]
        sources = [replace(src, matrix_world=move @ src.matrix_world) for src in sources]
        occluders = [replace(o, matrix=move @ o.to_world()) for o in occluders]
        lights = [replace(li, position=li.position - offset) for li in lights]
    # The reflectors as the reflectors' own world-space arrays: the position AOV's mask draws them
    # again over these depths and must meet them exactly (the same vertices, the same batch).
    occluders = [reflector_occluder(r) for r in reflectors] + occluders
    self_reflection = bool(getattr(settings, "self_reflection", True)) if settings else True
    mirror = None  # headless: the renderer samples the reflectors' own points when it needs them
    if self_reflection and defer is not None:  # the viewport: never inside the draw callback
        if mirror_points:
            mirror = mirror_sources(reflectors, sources, build=False)
        else:  # the second hits are traced: only which reflectors can see themselves is needed
            mirror = [] if seeing_themselves(reflectors, build=False) is not None else None
        if mirror is None:
            defer(MirrorPointsJob(reflectors, sources, points=mirror_points))
            mirror = []
    return FrameInputs(
        view_matrix=view,
        self_reflection=self_reflection,
        glossy_bounces=glossy_bounces(scene),
        view_lut=_view_table(scene, defer),
        shadows=bool(getattr(settings, "shadows", True)) if settings else True,
        mirror_sources=mirror,
        projection_matrix=np.asarray(projection_matrix, np.float64),
        viewport=tuple(int(x) for x in viewport),
        reflectors=reflectors,
        sources=sources,
        occluders=occluders,
        world_offset=offset,
        background=background,
        environment=env,
        environment_key=env_key,
        splat_px=splat,
        cull_backfacing_points=True,
        # Cycles' diffuse: the world's colour as a uniform ambient, plus every lamp.
        ambient=tuple(background),
        lights=lights,
        multiple_projections=bool(settings.multiple_projections) if settings else True,
        lod_px=_lod_px(settings),
    )


def surface_look(mesh: MeshData) -> SurfaceLook:
    """What colours the mesh's surface in the headless backdrop: its MeshData's arrays, as sampled."""
    return SurfaceLook(
        mesh.face_colors,
        mesh.corner_colors,
        mesh.corner_uvs,
        mesh.texture,
        mesh.corner_normals,
        mesh.vertex_normals,
        mesh_gloss(mesh),
        tuple(mesh.emission),
    )


def _view_table(scene: bpy.types.Scene, defer: Callable[[object], None] | None) -> np.ndarray | None:
    """The scene's view-transform table; the viewport (``defer``) bakes it on its timer, drawing
    plain sRGB until it is ready, since a draw callback may not create the image the bake saves."""
    if defer is None:
        return scene_lut(scene)
    ready, lut = cached_lut(scene)
    if not ready:
        defer(ViewTableJob(scene))
    return lut


def glossy_bounces(scene: bpy.types.Scene) -> int:
    """The glossy scatters a Cycles path may make: its glossy bounce limit, within the total one
    (Blender's defaults, 4 of 12, without the Cycles add-on's settings)."""
    cycles = getattr(scene, "cycles", None)
    if cycles is None:
        return 4
    return max(0, min(int(getattr(cycles, "glossy_bounces", 4)), int(getattr(cycles, "max_bounces", 12))))


def _lod_px(settings: object) -> float | None:
    """The level-of-detail threshold the scene's settings ask for (None: every point is drawn)."""
    if settings is None:
        return DEFAULT_LOD_PX
    if not bool(getattr(settings, "level_of_detail", True)):
        return None
    return float(getattr(settings, "lod_pixels", DEFAULT_LOD_PX))


FAR_FROM_ORIGIN = 1e4  # scene units; beyond, the eye's own coordinates eat float32 precision


def mesh_gloss(mesh: MeshData) -> tuple[float, float, float] | None:
    """The material's specular layer (core/specular.py): (roughness, dielectric F0, metallic), or None
    for a diffuse-only one."""
    if mesh.specular_level <= 0.0 and mesh.metallic <= 0.0:
        return None
    return (float(mesh.roughness), f0_of(mesh.ior, mesh.specular_level), float(mesh.metallic))


def _with_material(src: Source, mesh: MeshData) -> Source:
    """The source with its material's specular layer and emission; a material edit needs no
    resampling (the copy shares the points and kd-tree)."""
    gloss, emission = mesh_gloss(mesh), tuple(mesh.emission)
    if src.gloss == gloss and tuple(src.emission) == emission:
        return src
    return replace(src, gloss=gloss, emission=emission)


AUTO_BUDGET_SHARE = 0.5  # automatic densities use at most this share of the GPU budget


def _fit_budget(diff: list[MeshData], densities: dict[str, float], budget_mb: float) -> dict[str, float]:
    """Automatic densities scaled down together so their points fit a share of the GPU budget: a
    strongly magnifying mirror asks for many points, and an automatic choice must not refuse the frame."""
    need = GPU_BYTES_PER_POINT * sum(point_count(m, densities[m.name]) for m in diff)
    allowed = AUTO_BUDGET_SHARE * budget_mb * 2**20
    if need <= allowed:
        return densities
    scale = allowed / need
    return {name: value * scale for name, value in densities.items()}


def _points_needed(diff: list[MeshData], densities: dict[str, float], leaf: int, cache: SceneCache) -> dict:
    """Points each diffuse mesh will hold: what is cached when it is reused, else what sampling makes."""
    need = {}
    for m in diff:
        entry = cache.entry(m.name)
        fresh = entry is not None and entry[0] == cache.key(m, densities[m.name], leaf)
        need[m.name] = len(entry[1].positions) if fresh else point_count(m, densities[m.name])
    return need


def instanced_sources(
    depsgraph: bpy.types.Depsgraph, diffuse: list[str] | None
) -> list[tuple[bpy.types.Object, np.ndarray, str]]:
    """(instanced mesh object, instance matrix, instance name) for every depsgraph instance to reflect.

    Collection instances and geometry-node instances of objects count as diffuse sources unless the
    instanced object is a reflector or ignored; with ``--diffuse`` only the named instancers or objects.
    Instances of a node tree's own geometry (no object behind them) are not read.
    """
    found = []
    count: dict[str, int] = {}
    for inst in depsgraph.object_instances:
        if not inst.is_instance or inst.object.type != "MESH":
            continue
        obj = inst.object.original
        parent = inst.parent.original if inst.parent is not None else None
        if obj == parent or obj.name not in bpy.data.objects:
            continue
        if diffuse is not None and obj.name not in diffuse and (parent is None or parent.name not in diffuse):
            continue
        if getattr(getattr(obj, "c3rc", None), "role", "AUTO") == "IGNORE" or is_reflector(obj):
            continue
        k = count[obj.name] = count.get(obj.name, 0) + 1
        label = f"{obj.name} (instance {k} in {parent.name if parent is not None else '?'})"
        found.append((obj, np.array(inst.matrix_world, np.float64), label))
    return found


def _moved(move: np.ndarray, pose: np.ndarray | None) -> np.ndarray | None:
    return None if pose is None else move @ pose


def check_eye_outside(eye: np.ndarray, reflectors: list[MeshData], camera: str) -> None:
    """SceneDataError when the eye is inside a closed reflector (its mirror side faces away from it)."""
    for m in reflectors:
        if not m.closed or m.two_sided:
            continue
        world = m.world_vertices()
        # Outside its box the eye is outside it: no winding number to sum (most frames).
        if np.any(eye < world.min(axis=0)) or np.any(eye > world.max(axis=0)):
            continue
        if abs(winding_number(world, m.faces, eye)) > 0.5:
            raise SceneDataError(
                f"the camera '{camera}' is inside the closed reflector '{m.name}', which mirrors outwards "
                "only: move the camera outside it, or pass --reflectors without it"
            )


def frame_inputs_for_camera(
    scene: bpy.types.Scene,
    camera: bpy.types.Object,
    size: tuple[int, int],
    reflectors: list[str] | None,
    diffuse: list[str] | None,
    cache: SceneCache,
    read: Callable[[bpy.types.Object, bpy.types.Depsgraph], MeshData] = read_mesh,
) -> FrameInputs:
    """FrameInputs for a camera object's view at ``size`` pixels (``read``: as build_inputs')."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    view = np.array(camera.matrix_world.inverted(), np.float64)
    proj = np.array(camera.calc_matrix_camera(depsgraph, x=size[0], y=size[1]), np.float64)
    return build_inputs(
        scene, bpy.context.view_layer, view, proj, size, cache, reflectors, diffuse, read=read,
        camera_name=camera.name,
    )  # fmt: skip
