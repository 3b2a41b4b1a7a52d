"""Reference renders of one camera view, read back as float arrays (row 0 at the top).

- beauty: the scene as the user set it up (own materials and lights), Cycles on the CPU, linear.
- geometry: position-coded emission. Each diffuse object emits ``world position + offset`` (all channels
  >= 1, so a code is never confused with black); reflectors become perfect mirrors (Glossy, roughness 0,
  white); the world is black and lights are off. A camera ray that meets a diffuse object is held out
  (alpha 0), so alpha marks exactly the pixels where a reflector is visible: the reflector mask. A
  reflected ray that meets a reflector again sees a grey marker (C3RC models one bounce), one that leaves
  the scene sees black. With one sample and a 0.01 px pixel filter every pixel is a point sample at its
  centre, which is what the C3RC position AOV holds.

All edits go through ``SceneEdits`` and are undone by the caller; nothing is saved.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import bpy
import numpy as np

from ...core.color import linear_to_srgb
from .scene_state import SceneEdits

REFLECTOR_MARKER = 0.25  # emitted by a reflector seen by a reflected ray: below any position code (>= 1)
KIND_OUTSIDE, KIND_OBJECT, KIND_WORLD, KIND_REFLECTOR = 0, 1, 2, 3


@dataclass
class View:
    """The compared view: camera, size, and the objects in each role."""

    camera: bpy.types.Object
    size: tuple[int, int]
    reflectors: list[bpy.types.Object]
    diffuse: list[bpy.types.Object]


@dataclass
class Geometry:
    """A decoded geometry pass."""

    mask: np.ndarray  # (H, W) bool: a reflector is visible in the camera
    position: np.ndarray  # (H, W, 3) float64 world position of what the mirror shows, NaN where nothing
    kind: np.ndarray  # (H, W) int8: KIND_* per pixel


def engine_name(kind: str) -> str:
    """The RNA name of 'CYCLES' or 'EEVEE' in this Blender (EEVEE Next is 'BLENDER_EEVEE_NEXT' in 4.x)."""
    items = bpy.types.RenderSettings.bl_rna.properties["engine"].enum_items.keys()
    if kind == "CYCLES":
        return "CYCLES"
    for name in ("BLENDER_EEVEE_NEXT", "BLENDER_EEVEE"):
        if name in items:
            return name
    raise RuntimeError(f"no EEVEE engine in {list(items)}")


def common_settings(log: SceneEdits, view: View, exact_glossy: bool = True) -> None:
    """Camera, size and output format shared by every reference render.

    ``exact_glossy``: Cycles' Filter Glossy off (0). At its default of 1 Cycles blurs a mirror for the
    rays after a diffuse bounce to cut noise, a bias: light the mirror reflects then reaches surfaces an
    exact mirror never lights (the concave dish example's cube underside takes the sun that way, twice
    as bright as with 0).
    """
    scene = bpy.context.scene
    if exact_glossy:
        log.set(scene.cycles, "blur_glossy", 0.0)
    r = scene.render
    log.set(scene, "camera", view.camera)
    log.set(r, "resolution_x", view.size[0])
    log.set(r, "resolution_y", view.size[1])
    log.set(r, "resolution_percentage", 100)
    log.set(r, "use_border", False)
    log.set(r, "use_compositing", False)  # C3RC has no compositor: compare what the renderers draw
    log.set(r, "use_sequencer", False)
    log.set(r, "use_motion_blur", False)


def cycles_settings(log: SceneEdits, samples: int, seed: int = 0, filter_width: float | None = None) -> None:
    scene = bpy.context.scene
    log.set(scene.render, "engine", "CYCLES")
    cy = scene.cycles
    log.set(cy, "device", "CPU")
    log.set(cy, "samples", int(samples))
    log.set(cy, "seed", int(seed))
    log.set(cy, "use_animated_seed", False)
    log.set(cy, "use_denoising", False)
    log.set(cy, "use_adaptive_sampling", False)
    if filter_width is not None:
        log.set(cy, "filter_width", float(filter_width))


def render_linear(scratch: Path) -> tuple[np.ndarray, float]:
    """Render the scene; returns ((H, W, 4) linear float32 RGBA, row 0 at the top; wall seconds).

    The time is ``bpy.ops.render.render`` alone: scene sync, BVH/shader compilation and sampling.
    The Render Result goes through a float EXR (linear, no view transform) to reach its pixels.
    """
    t0 = time.perf_counter()
    bpy.ops.render.render(write_still=False)
    seconds = time.perf_counter() - t0
    scene = bpy.context.scene
    fmt = scene.render.image_settings
    path = scratch / f"pass_{time.perf_counter_ns()}.exr"
    old = (fmt.file_format, fmt.color_depth, fmt.color_mode)
    try:
        fmt.file_format, fmt.color_depth, fmt.color_mode = "OPEN_EXR", "32", "RGBA"
        bpy.data.images["Render Result"].save_render(str(path), scene=scene)
    finally:
        fmt.file_format = old[0]
        fmt.color_depth, fmt.color_mode = old[1], old[2]
    img = bpy.data.images.load(str(path))
    try:
        img.colorspace_settings.name = "Non-Color"  # the stored values, untouched
        w, h = img.size
        px = np.empty(w * h * 4, np.float32)
        img.pixels.foreach_get(px)
    finally:
        bpy.data.images.remove(img)
        path.unlink(missing_ok=True)
    return px.reshape(h, w, 4)[::-1].copy(), seconds


def _new_material(log: SceneEdits, name: str) -> tuple[bpy.types.Material, object]:
    mat = log.temp(bpy.data.materials, bpy.data.materials.new(name))
    if bpy.app.version < (5, 0, 0):  # node trees are always on (and use_nodes deprecated) from 5.0
        mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    return mat, nt


def position_material(log: SceneEdits, offset: np.ndarray, holdout_camera: bool) -> bpy.types.Material:
    """Emission of (world position + offset); held out for camera rays when ``holdout_camera``."""
    mat, nt = _new_material(log, "_c3rc_compare_position")
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    geo = nt.nodes.new("ShaderNodeNewGeometry")
    add = nt.nodes.new("ShaderNodeVectorMath")
    add.operation = "ADD"
    add.inputs[1].default_value = tuple(float(x) for x in offset)
    em = nt.nodes.new("ShaderNodeEmission")
    em.inputs["Strength"].default_value = 1.0
    nt.links.new(geo.outputs["Position"], add.inputs[0])
    nt.links.new(add.outputs[0], em.inputs["Color"])
    if not holdout_camera:
        nt.links.new(em.outputs[0], out.inputs["Surface"])
        return mat
    _camera_ray_mix(nt, out, camera=nt.nodes.new("ShaderNodeHoldout"), other=em)
    return mat


def mirror_material(log: SceneEdits, marker: bool) -> bpy.types.Material:
    """A perfect white mirror for camera rays; with ``marker``, a grey emitter for every other ray."""
    mat, nt = _new_material(log, "_c3rc_compare_mirror")
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    glossy = nt.nodes.new("ShaderNodeBsdfGlossy")
    glossy.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    glossy.inputs["Roughness"].default_value = 0.0
    if not marker:
        nt.links.new(glossy.outputs[0], out.inputs["Surface"])
        return mat
    em = nt.nodes.new("ShaderNodeEmission")
    em.inputs["Color"].default_value = (REFLECTOR_MARKER, REFLECTOR_MARKER, REFLECTOR_MARKER, 1.0)
    _camera_ray_mix(nt, out, camera=glossy, other=em)
    return mat


def _camera_ray_mix(
    nt: bpy.types.NodeTree, out: bpy.types.Node, camera: bpy.types.Node, other: bpy.types.Node
) -> None:
    """Surface = ``camera`` for camera rays, ``other`` for every other ray."""
    path = nt.nodes.new("ShaderNodeLightPath")
    mix = nt.nodes.new("ShaderNodeMixShader")
    nt.links.new(path.outputs["Is Camera Ray"], mix.inputs[0])
    nt.links.new(other.outputs[0], mix.inputs[1])
    nt.links.new(camera.outputs[0], mix.inputs[2])
    nt.links.new(mix.outputs[0], out.inputs["Surface"])


def _assign(log: SceneEdits, obj: bpy.types.Object, mat: bpy.types.Material) -> None:
    if not obj.material_slots:
        obj.data.materials.append(mat)
        log.on_restore(lambda: obj.data.materials.pop())
        return
    for slot in obj.material_slots:
        log.set(slot, "material", mat)


def position_offset(view: View) -> np.ndarray:
    """Shift making every coded position >= 1 in each channel (so black means 'nothing')."""
    corners = [np.array(o.matrix_world) @ np.c_[np.array(o.bound_box), np.ones(8)].T for o in view.diffuse]
    lo = np.min(np.concatenate([c[:3].T for c in corners]), axis=0)
    return 1.0 - np.minimum(lo, 0.0)


def geometry_setup(log: SceneEdits, view: View, offset: np.ndarray, cycles: bool) -> None:
    """Swap in the position-coded materials, a black world, no lights, nothing else rendered."""
    scene = bpy.context.scene
    pos = position_material(log, offset, holdout_camera=cycles)
    mirror = mirror_material(log, marker=cycles)
    roles = {o.name for o in view.reflectors} | {o.name for o in view.diffuse}
    for obj in scene.objects:
        if obj.name in roles:
            _assign(log, obj, mirror if obj in view.reflectors else pos)
        elif obj.type not in {"CAMERA"} and not obj.hide_render:
            log.set(obj, "hide_render", True)  # lights, and meshes C3RC ignores
    world = log.temp(bpy.data.worlds, bpy.data.worlds.new("_c3rc_compare_black"))
    world.color = (0.0, 0.0, 0.0)
    if bpy.app.version < (5, 0, 0):
        world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    log.set(scene, "world", world)
    log.set(scene.render, "film_transparent", True)
    if cycles:
        cy = scene.cycles
        for attr, value in (
            ("max_bounces", 1),
            ("glossy_bounces", 1),
            ("diffuse_bounces", 0),
            ("transmission_bounces", 0),
            ("volume_bounces", 0),
            ("transparent_max_bounces", 0),
            ("caustics_reflective", True),
            ("blur_glossy", 0.0),
            ("sample_clamp_direct", 0.0),
            ("sample_clamp_indirect", 0.0),
        ):
            log.set(cy, attr, value)


def decode_geometry(rgba: np.ndarray, offset: np.ndarray, mask: np.ndarray | None = None) -> Geometry:
    """Pixels -> (mask, world position, kind). ``mask`` overrides the alpha (EEVEE has no holdout pass)."""
    rgb = rgba[..., :3].astype(np.float64)
    m = rgba[..., 3] > 0.5 if mask is None else mask
    obj = m & (rgb.min(axis=-1) >= 0.5)
    refl = m & ~obj & (np.abs(rgb - REFLECTOR_MARKER).max(axis=-1) < 0.1)
    kind = np.full(m.shape, KIND_OUTSIDE, np.int8)
    kind[m] = KIND_WORLD
    kind[refl] = KIND_REFLECTOR
    kind[obj] = KIND_OBJECT
    pos = np.where(obj[..., None], rgb - offset, np.nan)
    return Geometry(mask=m, position=pos, kind=kind)


def kind_coverage(rgba: np.ndarray, offset: np.ndarray, factor: int) -> np.ndarray:
    """(H, W, 4) float: the share of each KIND_* among the factor x factor point samples of every pixel,
    from a geometry pass rendered ``factor`` times larger each way (its pixel centres a uniform grid
    inside each pixel): what the pixel's whole area holds, where the pass itself samples its centre."""
    kind = decode_geometry(rgba, offset).kind
    h, w = kind.shape[0] // factor, kind.shape[1] // factor
    one_hot = np.eye(KIND_REFLECTOR + 1)[kind[: h * factor, : w * factor]]  # indexed by KIND_*
    return one_hot.reshape(h, factor, w, factor, -1).mean(axis=(1, 3))


def display(linear: np.ndarray) -> np.ndarray:
    """Linear -> display values under the scene's view transform, look, exposure and gamma, as the C3RC
    composite writes them (the same table, blender/view_transform.py; plain sRGB for 'Standard')."""
    from ...blender.view_transform import scene_lut
    from ...core.view_lut import apply

    lut = scene_lut(bpy.context.scene)
    if lut is None:
        return linear_to_srgb(linear)
    rgb = apply(lut, linear[..., :3])
    return np.concatenate([rgb, linear[..., 3:]], axis=-1) if linear.shape[-1] == 4 else rgb
