"""The methods and parameter sweeps, each timed per frame on the same view and scored against the
reference: C3RC (density, leaf size, splat size, reflector tessellation), environment map only, EEVEE
with ray tracing and a sphere light probe, and Cycles at 1, 2, 4, ... samples.

Times are wall seconds per frame on this machine:
- C3RC ``frame_s`` (the better of two): a camera-move frame as the viewport pays it. ``render_scene``
  with the meshes read, the sampled points and kd-trees cached and the renderer kept (its GPU uploads
  survive camera moves) but the frame re-planned: C3RC construction, culling, projection, splatting,
  compositing and the scene backdrop, with a GPU sync. ``cold_s`` is the first frame: reading the
  meshes, sampling, the kd-tree build and a fresh renderer's uploads (as after a geometry edit).
  Shader compilation is excluded (warmed once).
- Cycles and EEVEE: ``bpy.ops.render.render`` wall time, scene sync included. EEVEE's first frame
  compiles shaders; ``frame_s`` is a second frame, ``cold_s`` the first.
- Environment map only: building the frame inputs and compositing the reflectors with no sources.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import bpy
import numpy as np

from . import metrics, passes
from .scene_state import SceneEdits, edits

CYCLES_SPP = (1, 2, 4, 8, 16, 32, 64, 128)
QUICK_CYCLES_SPP = (1, 2, 4)


@dataclass
class Reference:
    """Converged Cycles beauty (display sRGB), the point-sampled geometry pass of one scene state and
    what each pixel's area holds (passes.kind_coverage; None for views too large, coverage_factor)."""

    beauty: np.ndarray
    geometry: passes.Geometry
    beauty_s: float
    geometry_s: float
    coverage: np.ndarray | None = None


COVERAGE_SAMPLES = 4  # the coverage pass: up to 4 x 4 point samples a pixel (16 times the pixels)
COVERAGE_MAX_PX = 1 << 22  # ... and at most this many pixels (512 x 512 at 4 x 4; memory, time)


def coverage_factor(size: tuple[int, int]) -> int:
    """Point samples a pixel, each way, of the coverage pass for a ``size`` view: COVERAGE_SAMPLES, fewer
    where that would pass COVERAGE_MAX_PX; 1 (no pass: one sample says nothing of an area) beyond."""
    fit = int(math.isqrt(COVERAGE_MAX_PX // max(size[0] * size[1], 1)))
    return min(COVERAGE_SAMPLES, fit) if fit >= 2 else 1


@dataclass
class Context:
    view: passes.View
    samples: int
    offset: np.ndarray
    scratch: Path
    render_args: dict  # camera, reflectors, diffuse, resolution for render_scene
    log: Callable[[str], None] = print
    reference: Reference | None = None
    rows: list[dict] = field(default_factory=list)


def reference(ctx: Context, seed: int = 17) -> Reference:
    """Render the converged beauty and the geometry pass (seed differs from the sweep's seed 0)."""
    with edits() as log:
        passes.cycles_settings(log, ctx.samples, seed=seed)
        linear, beauty_s = passes.render_linear(ctx.scratch)
    with edits() as log:
        passes.cycles_settings(log, 1, filter_width=0.01)
        passes.geometry_setup(log, ctx.view, ctx.offset, cycles=True)
        raw, geometry_s = passes.render_linear(ctx.scratch)
        k, coverage = coverage_factor(ctx.view.size), None
        if k > 1:
            render = bpy.context.scene.render
            log.set(render, "resolution_x", k * ctx.view.size[0])
            log.set(render, "resolution_y", k * ctx.view.size[1])
            coverage = passes.kind_coverage(passes.render_linear(ctx.scratch)[0], ctx.offset, k)
    geometry = passes.decode_geometry(raw, ctx.offset)
    return Reference(passes.display(linear), geometry, beauty_s, geometry_s, coverage)


def score(
    ref: Reference, image: np.ndarray, position: np.ndarray | None, mirror: np.ndarray | None = None
) -> dict:
    """Image and geometric metrics of one frame (``mirror``: where it shows the mirror's own points);
    returns the public values plus the maps ('_...')."""
    out = metrics.image_metrics(ref.beauty, image, ref.geometry.mask)
    pos = position if position is not None else np.full(image.shape[:2] + (3,), np.nan)
    out.update(metrics.geometry_metrics(ref.geometry, pos, mirror, ref.coverage))
    out.update(metrics.flip_by_kind(out["_flip_map"], ref.geometry))
    return out


# -- C3RC ----------------------------------------------------------------------------------------------
def c3rc_frame(ctx: Context) -> tuple[dict, float, float]:
    """(render result with AOV, frame_s, cold_s) of C3RC with the scene's current C3RC settings."""
    from ...blender.mesh_cache import MeshCache
    from ...blender.scene_cache import SceneCache
    from ...cli.render import render_scene
    from ...gpu.renderer import ReflectionRenderer

    # Nothing edits the scene between these frames: its meshes are read once, as the viewport's
    # MeshCache keeps them between frames (it reads only the matrices again).
    args = {**ctx.render_args, "cache": SceneCache(), "meshes": MeshCache()}
    renderer = ReflectionRenderer()
    t0 = time.perf_counter()
    render_scene(**args, renderer=renderer)
    cold_s = time.perf_counter() - t0
    frame_s = math.inf
    for _ in range(2):  # the better of two: the machine is shared
        # A camera move, as the viewport pays it: construction and culling again; the points, trees,
        # batches and images stay on the GPU (a fresh renderer uploads them: that is cold_s).
        renderer.forget_plan()
        t0 = time.perf_counter()
        timed = render_scene(**args, renderer=renderer)
        if time.perf_counter() - t0 < frame_s:
            frame_s, phases = time.perf_counter() - t0, timed["stats"].times_ms
    result = render_scene(**args, aov=True, renderer=renderer)
    result["frame_times_ms"] = phases  # of the timed frame (re-planned), not of the AOV frame
    renderer.free()
    return result, frame_s, cold_s


def effective_density(ctx: Context) -> float:
    """The largest automatic point density (points per unit^2) among the diffuse objects."""
    from ...blender.scene_cache import SceneCache
    from ...blender.view_inputs import frame_inputs_for_camera

    scene = bpy.context.scene
    inputs = frame_inputs_for_camera(
        scene,
        ctx.view.camera,
        ctx.view.size,
        ctx.render_args["reflectors"],
        ctx.render_args["diffuse"],
        SceneCache(),
    )
    best = 0.0
    for src, obj in zip(inputs.sources, ctx.render_args["diffuse"], strict=True):
        mesh = scene.objects[obj].data
        area = sum(p.area for p in mesh.polygons)
        best = max(best, len(src.positions) / max(area, 1e-12))
    return best


def add_row(
    ctx: Context, method: str, label: str, params: dict, frame_s: float, cold_s: float | None, scored: dict
) -> dict:
    row = {"method": method, "label": label, "frame_s": frame_s, "cold_s": cold_s, **params}
    row.update(metrics.public(scored))
    ctx.rows.append(row)
    ctx.log(
        f"  {method:6s} {label:24s} {frame_s * 1000:8.1f} ms  px median {row['geom_err_px_median']:.2f}  "
        f"holes {row['hole_rate']:.3f}  FLIP {row['flip']:.3f}"
    )
    return row


def c3rc_sweep(ctx: Context, quick: bool) -> None:
    scene = bpy.context.scene
    base = ctx.reference
    d_auto = effective_density(ctx)
    density = (0.5, 2.0) if quick else (0.25, 0.5, 1.0, 2.0, 4.0)
    leaves = () if quick else (16, 256)
    splats = (1.0,) if quick else (1.0, 3.0, 4.0)
    variants: list[tuple[str, dict, dict]] = []
    variants += [(f"density {f:g}x", {"density": f * d_auto}, {"density_factor": f}) for f in density]
    variants += [(f"leaf {n}", {"leaf_size": n}, {"leaf_size": n}) for n in leaves]
    variants += [(f"splat {s:g} px", {"splat_size": s}, {"splat_px": s}) for s in splats]
    # The paper's method, every point drawn: the level of detail's accuracy cost, in the same run.
    variants += [("LOD off", {"level_of_detail": False}, {"lod": False})]
    # One bounce only, as the paper: what the mirror's own points add where it sees itself.
    variants += [("self-reflection off", {"self_reflection": False}, {"self_reflection": False})]
    for label, props, params in variants:
        with edits() as log:
            for k, v in props.items():
                log.set(scene.c3rc, k, v)
            result, frame_s, cold_s = c3rc_frame(ctx)
        add_row(
            ctx,
            "C3RC",
            label,
            _c3rc_params(result, params),
            frame_s,
            cold_s,
            score(base, result["image"], result["position"], result.get("self_reflection")),
        )
    for label, mod in tessellations(quick):
        with edits() as log:
            tris = tessellate(log, ctx.view.reflectors, mod)
            ref = reference(ctx)  # the reflector changed: so does the truth
            result, frame_s, cold_s = c3rc_frame(ctx)
        scored = score(ref, result["image"], result["position"], result.get("self_reflection"))
        add_row(
            ctx, "C3RC", label, _c3rc_params(result, {"reflector_triangles": tris}), frame_s, cold_s, scored
        )


def _c3rc_params(result: dict, params: dict) -> dict:
    s = result["stats"]
    return {**params, "points": s.points, "cameras": s.cameras}


def tessellations(quick: bool) -> list[tuple[str, dict]]:
    subsurf = [("subsurf 1", {"type": "SUBSURF", "levels": 1})]
    return subsurf if quick else [("decimate 0.5", {"type": "DECIMATE", "ratio": 0.5}), *subsurf]


def tessellate(log: SceneEdits, reflectors: list[bpy.types.Object], spec: dict) -> int:
    """Add a temporary modifier to each reflector; returns the reflector triangle count."""
    spec = dict(spec)
    kind = spec.pop("type")
    for obj in reflectors:
        mod = obj.modifiers.new("_c3rc_compare_tessellation", kind)
        for k, v in spec.items():
            setattr(mod, k, v)
        if kind == "SUBSURF":
            mod.render_levels = mod.levels
        log.on_restore(lambda o=obj, m=mod: o.modifiers.remove(m))
    bpy.context.view_layer.update()
    return reflector_triangles(reflectors)


def reflector_triangles(reflectors: list[bpy.types.Object]) -> int:
    deps = bpy.context.evaluated_depsgraph_get()
    total = 0
    for obj in reflectors:
        ev = obj.evaluated_get(deps)
        mesh = ev.to_mesh()
        mesh.calc_loop_triangles()
        total += len(mesh.loop_triangles)
        ev.to_mesh_clear()
    return total


# -- environment map only --------------------------------------------------------------------------------
def env_only(ctx: Context) -> None:
    """The reflectors show only the world: the C3RC compositor with no diffuse sources and no
    self-reflection (the compute path's traced second hits need no diffuse source)."""
    from ...blender.mesh_cache import MeshCache
    from ...blender.scene_cache import SceneCache
    from ...blender.view_inputs import frame_inputs_for_camera
    from ...gpu.renderer import ReflectionRenderer

    scene = bpy.context.scene
    args = ctx.render_args
    renderer = ReflectionRenderer()
    cache, meshes = SceneCache(), MeshCache()  # as c3rc_frame's

    def frame(aov: bool) -> dict:
        inputs = frame_inputs_for_camera(
            scene, ctx.view.camera, ctx.view.size, args["reflectors"], args["diffuse"], cache, meshes.read
        )
        inputs.sources = []
        inputs.self_reflection = False
        return renderer.render(inputs, aov=aov)

    frame(False)
    t0 = time.perf_counter()
    frame(False)
    frame_s = time.perf_counter() - t0
    result = frame(True)
    renderer.free()
    add_row(ctx, "env", "environment only", {}, frame_s, None, score(ctx.reference, result["image"], None))


# -- Cycles at 1, 2, 4, ... samples ----------------------------------------------------------------------
def cycles_sweep(ctx: Context, quick: bool) -> None:
    """Beauty at N spp (timed, the scene's pixel filter) against the converged beauty, and the geometry
    pass at N spp, point-sampled like the reference. A perfect-mirror path is deterministic, so Cycles'
    geometry is exact at any N: the time it needs for < 1 px is its 1 spp frame. (Scored with its 1.5 px
    pixel filter instead, an average of positions across an edge is no position at all.)"""
    ref = ctx.reference
    for n in QUICK_CYCLES_SPP if quick else CYCLES_SPP:
        if n >= ctx.samples:
            break
        with edits() as log:
            passes.cycles_settings(log, n, seed=0)
            linear, frame_s = passes.render_linear(ctx.scratch)
        geometry = _geometry_pass(
            ctx, lambda log, n=n: passes.cycles_settings(log, n, seed=0, filter_width=0.01)
        )
        add_row(
            ctx, "Cycles", f"{n} spp", {"spp": n}, frame_s, None, score(ref, passes.display(linear), geometry)
        )


def _geometry_pass(ctx: Context, setup: Callable[[SceneEdits], None], cycles: bool = True) -> np.ndarray:
    """World positions a renderer shows through the mirrors, after ``setup`` picked and set it up."""
    with edits() as log:
        setup(log)
        passes.geometry_setup(log, ctx.view, ctx.offset, cycles=cycles)
        raw, _ = passes.render_linear(ctx.scratch)
    return passes.decode_geometry(raw, ctx.offset, mask=ctx.reference.geometry.mask).position


# -- EEVEE ------------------------------------------------------------------------------------------------
def eevee_setup(log: SceneEdits, ctx: Context, samples: int) -> None:
    """EEVEE with screen-space ray tracing and a sphere light probe around the reflectors."""
    scene = bpy.context.scene
    log.set(scene.render, "engine", passes.engine_name("EEVEE"))
    ee = scene.eevee
    log.set(ee, "taa_render_samples", int(samples))
    if hasattr(ee, "use_raytracing"):
        log.set(ee, "use_raytracing", True)
    pts = np.concatenate(
        [
            np.array([o.matrix_world @ __import__("mathutils").Vector(c) for c in o.bound_box])
            for o in ctx.view.reflectors
        ]
    )
    centre, radius = pts.mean(axis=0), float(np.linalg.norm(np.ptp(pts, axis=0)))
    kind = "SPHERE" if "SPHERE" in bpy.types.LightProbe.bl_rna.properties["type"].enum_items else "CUBE"
    probe = log.temp(bpy.data.lightprobes, bpy.data.lightprobes.new("_c3rc_compare_probe", kind))
    probe.influence_distance = 2.0 * radius
    obj = log.temp(bpy.data.objects, bpy.data.objects.new("_c3rc_compare_probe", probe))
    obj.location = centre.tolist()
    scene.collection.objects.link(obj)
    for o in ctx.view.reflectors:  # the probe sits inside the reflector: let it see past it
        if hasattr(o, "hide_probe_sphere"):
            log.set(o, "hide_probe_sphere", True)


def eevee(ctx: Context, samples: int = 4) -> None:
    ref = ctx.reference
    with edits() as log:
        eevee_setup(log, ctx, samples)
        _, cold_s = passes.render_linear(ctx.scratch)
        linear, frame_s = passes.render_linear(ctx.scratch)
    geometry = _geometry_pass(ctx, lambda log: eevee_setup(log, ctx, samples), cycles=False)
    label = f"ray tracing + probe, {samples} spp"
    add_row(
        ctx, "EEVEE", label, {"spp": samples}, frame_s, cold_s, score(ref, passes.display(linear), geometry)
    )


# -- the goal --------------------------------------------------------------------------------------------
def pareto(rows: list[dict], key: str) -> list[dict]:
    """Rows not beaten in both time and ``key`` by another row of the same list, by time."""
    pts = sorted((r for r in rows if math.isfinite(r.get(key, math.nan))), key=lambda r: r["frame_s"])
    front, best = [], math.inf
    for r in pts:
        if r[key] < best:
            front.append(r)
            best = r[key]
    return front


def goal(rows: list[dict]) -> dict:
    """Does C3RC have the lowest error at equal time, and reach < 1 px median faster than Cycles?"""
    out: dict = {}
    c3 = [r for r in rows if r["method"] == "C3RC"]
    for key in ("geom_err_px_median", "flip"):
        beaten = []
        for r in rows:
            if r["method"] == "C3RC" or not math.isfinite(r.get(key, math.nan)):
                continue
            within = [c[key] for c in c3 if c["frame_s"] <= r["frame_s"] and math.isfinite(c[key])]
            if not within or min(within) >= r[key]:
                beaten.append(f"{r['method']} {r['label']}")
        out[key] = {"holds": not beaten and bool(c3), "c3rc_not_lower_than": beaten}

    def first_under(method: str) -> float | None:
        ok = [r["frame_s"] for r in rows if r["method"] == method and r["geom_err_px_median"] < 1.0]
        return min(ok) if ok else None

    t_c3, t_cy = first_under("C3RC"), first_under("Cycles")
    out["under_1px"] = {
        "c3rc_s": t_c3,
        "cycles_s": t_cy,
        "holds": t_c3 is not None and (t_cy is None or t_c3 < t_cy),
    }
    out["holds"] = all(v["holds"] for v in out.values() if isinstance(v, dict))
    return out
