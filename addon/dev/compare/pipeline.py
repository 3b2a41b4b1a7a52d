"""The whole comparison for ``c3rc compare``: reference, C3RC frame, metrics, sweep, report."""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path

import bpy

from ...cli.main import CLIError
from ...ui import properties
from . import deps, passes, report, sweep
from .metrics import SEARCH_PX
from .scene_state import edits

DEFAULT_LONG_SIDE = 256  # default frame: the scene's aspect ratio, longest side this many pixels

METHOD_NOTES = [
    "- Beauty: Cycles renders the scene's own materials and lights; both images are compared as display "
    "values under the scene's view transform, look, exposure and gamma (one table made by Blender's own "
    "colour management, used by the C3RC composite and applied to Cycles' linear render). C3RC shades its "
    "points as Cycles' Principled BSDF: a diffuse base colour x (the world's irradiance: its colour, or "
    "an environment image in nine spherical harmonics; every sun, point, spot and area lamp with Cycles' "
    "units and falloff), with every lamp's shadows from depth maps of every object, under the material's "
    "GGX specular layer (its roughness, IOR and Specular IOR Level: each lamp's lobe, and the world "
    "through the layer's directional albedo), plus its emission (Emission Color x Strength, their values; "
    "an emitting surface lights nothing else here). The mirror shows the "
    "world and each lamp's highlight (the sun's disc, point and spot lamps' spheres, area lamps; on a rough "
    "mirror Cycles' GGX lobe of its roughness, where wider than the lamp and the pixel: its reflections "
    "stay sharp) through "
    "the Principled BSDF's Fresnel at roughness 0 (a metal's Schlick curve from its base colour; a "
    "dielectric's Fresnel of its IOR over a diffuse layer lit as the points: the world's irradiance, every "
    "lamp with its shadows), and itself where it reflects itself: on "
    "the compute path each pixel's second hit traced against the reflectors' triangles, and from there "
    "from mirror to mirror as Cycles' path goes, at most the scene's glossy bounce limit of scatters, the "
    "last hit showing the world and the lamps along its reflected ray (Cycles' direct light there; "
    "black where a reflector blocks it); on the vertex path the reflectors sampled into "
    "points coloured by what they reflect one bounce further. Not modelled: light bounced between "
    "diffuse objects, light the mirror throws onto them (a cube's underside lit by the sun's reflection "
    "in a planar mirror), a diffuse object seen after the second mirror hit (the world shows there). "
    "FLIP measures those differences too, not only geometry. Around the reflectors (not scored: FLIP is "
    "taken inside the reflector mask) the C3RC image shows the diffuse objects as the renderer draws them "
    "itself, lit as the points are, without their specular layer.",
    "- Every Cycles render here (reference and N spp) has Filter Glossy 0 unless --no-exact-glossy: "
    "Blender's default of 1 blurs a mirror for the rays after a diffuse bounce to cut noise, so the "
    "mirror throws light where an exact one cannot (the concave dish example: its cube's underside, "
    "which the dish shows magnified, takes the sun that way and is twice as bright). C3RC draws the "
    "exact mirror, as the comparison's geometry pass does.",
    "- Geometry: Cycles sees world-position-coded emission on the diffuse objects and perfect mirrors "
    "(Glossy, roughness 0); each mask pixel holds the world point the mirror shows (point-sampled at the "
    "pixel centre), compared with the C3RC position AOV.",
    "- Geometric error in px: where in the reference the point C3RC shows at pixel p appears (nearest "
    f"position within {SEARCH_PX} px, refined to sub-pixel with the local Jacobian); not found there "
    f"counts as {SEARCH_PX + 1} px.",
    "- Hole rate: of the mask pixels that reflect an object in the reference, the share where C3RC shows "
    "none. Spurious rate: of the mask pixels that reflect only the world, the share where C3RC shows a "
    "point. Pixels whose reflected ray meets a reflector first are counted apart: there C3RC should "
    "show the mirror: on the compute path its second hits traced against the reflectors' triangles, "
    "on the vertex path its own points (`reflector_occluded_wrong_rate`: the share where it shows anything "
    "else; `reflector_occluded_unseen_rate`: the share where it shows an object or the world that no "
    "sample of the pixel's area holds (the pass again at up to "
    f"{sweep.COVERAGE_SAMPLES} x {sweep.COVERAGE_SAMPLES} point samples a pixel, within "
    f"{sweep.COVERAGE_MAX_PX / 1e6:.1f} M pixels: fewer for larger views, none below 2 x 2; an edge "
    "pixel that also holds the world is not counted); "
    "`self_reflection_spurious_rate`: the share of its mirror pixels where Cycles shows no reflector).",
    "- Cycles at N spp: beauty timed with scene sync and scored against the converged reference (another "
    "seed). Its geometric error comes from the position-coded pass at N spp, point-sampled like the "
    "reference: a perfect-mirror path is deterministic, so Cycles' geometry is exact at any N and its 1 spp "
    "frame is the time to beat for < 1 px.",
    "- C3RC time: a camera-move frame as the viewport pays it (re-planned: construction and culling run "
    "again; the sampled points, kd-trees and GPU uploads kept); cold is the first frame: sampling, the "
    "kd-tree build and a fresh renderer's uploads. Environment only: the C3RC compositor without sources.",
    "- Tessellation rows are scored against a reference re-rendered with the same tessellated reflector.",
]


def resolve_view(
    camera: str | None, reflectors: list[str] | None, diffuse: list[str] | None, resolution: str | None
) -> passes.View:
    from ...blender.scene_data import SceneDataError, scene_roles
    from ...cli.render import parse_resolution, scene_camera

    scene = bpy.context.scene
    cam = scene_camera(camera)
    if resolution is None:
        w, h = parse_resolution(None, scene)
        k = DEFAULT_LONG_SIDE / max(w, h)
        size = (max(1, round(w * k)), max(1, round(h * k)))
    else:
        size = parse_resolution(resolution, scene)
    try:
        refl, diff = scene_roles(scene, bpy.context.view_layer, reflectors, diffuse)
    except SceneDataError as exc:
        raise CLIError(str(exc)) from None
    if not refl:
        raise CLIError(
            "no reflector: give a mesh a metallic, low-roughness material or pass --reflectors NAME"
        )
    if not diff:  # (instances alone are not compared: the reference passes recolour scene objects only)
        raise CLIError("nothing to reflect: no other visible mesh; add one or pass --diffuse NAME")
    return passes.View(cam, size, refl, diff)


def run(
    scene_path: str,
    out: Path,
    camera: str | None = None,
    reflectors: list[str] | None = None,
    diffuse: list[str] | None = None,
    resolution: str | None = None,
    samples: int = 256,
    do_sweep: bool = True,
    eevee: bool = False,
    quick: bool = False,
    log: Callable[[str], None] = print,
    exact_glossy: bool = True,
) -> dict:
    """Run the comparison and write the report into ``out``; returns the summary (also metrics.json)."""
    if samples < 1:
        raise CLIError(f"--samples must be at least 1, got {samples}")
    deps.check_all()
    with properties.registered():  # the roles and settings saved in the file count, as in the viewport
        return _run(
            scene_path,
            out,
            camera,
            reflectors,
            diffuse,
            resolution,
            samples,
            do_sweep,
            eevee,
            quick,
            log,
            exact_glossy,
        )


def _run(
    scene_path: str,
    out: Path,
    camera: str | None,
    reflectors: list[str] | None,
    diffuse: list[str] | None,
    resolution: str | None,
    samples: int,
    do_sweep: bool,
    eevee: bool,
    quick: bool,
    log: Callable[[str], None],
    exact_glossy: bool,
) -> dict:
    from ...cli.render import open_scene
    from ...gpu.init import GPUUnavailableError, ensure_gpu

    open_scene(scene_path)
    view = resolve_view(camera, reflectors, diffuse, resolution)
    try:
        gpu = ensure_gpu()
    except GPUUnavailableError as exc:
        raise CLIError(str(exc)) from None
    render_args = {
        "camera": view.camera.name,
        "reflectors": [o.name for o in view.reflectors],
        "diffuse": [o.name for o in view.diffuse],
        "resolution": f"{view.size[0]}x{view.size[1]}",
    }
    with tempfile.TemporaryDirectory(prefix="c3rc_compare_") as tmp, edits() as state:
        scene_filter_glossy = float(bpy.context.scene.cycles.blur_glossy)
        passes.common_settings(state, view, exact_glossy)
        ctx = sweep.Context(view, samples, passes.position_offset(view), Path(tmp), render_args, log)
        log(f"reference: Cycles {samples} spp at {view.size[0]}x{view.size[1]} ...")
        ctx.reference = sweep.reference(ctx)
        sweep.c3rc_frame(ctx)  # warm-up: GPU, shader compilation
        result, frame_s, cold_s = sweep.c3rc_frame(ctx)
        scored = sweep.score(
            ctx.reference, result["image"], result["position"], result.get("self_reflection")
        )
        c3 = sweep.add_row(
            ctx, "C3RC", "scene settings", sweep._c3rc_params(result, {}), frame_s, cold_s, scored
        )
        phases = dict(result["frame_times_ms"])
        phases["outside_renderer"] = (
            1000 * frame_s - phases["total"] - phases.get("preprocess", 0.0) - phases.get("backdrop", 0.0)
        )
        c3["times_ms"] = {k: round(v, 2) for k, v in phases.items()}  # 'outside': scene reads, backdrop
        notes = []
        if do_sweep:
            log("sweep:")
            sweep.env_only(ctx)
            sweep.c3rc_sweep(ctx, quick)
            sweep.cycles_sweep(ctx, quick)
            if eevee:
                sweep.eevee(ctx)
            else:
                notes.append(
                    "EEVEE (ray tracing + sphere light probe) was skipped (--no-eevee or --quick): "
                    "pass --eevee (on Mesa llvmpipe it adds about 40 s, most of it shader compilation)."
                )
        skipped = result["stats"].skipped  # why the scene-settings frame left triangles out
        why = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in skipped.items() if v) or "none"
        for r in ctx.rows:
            if r["method"] == "C3RC" and r.get("cameras") == 0:
                notes.append(
                    f"C3RC '{r['label']}' made no camera, so it showed the environment only (reflector "
                    f"triangles left out in the scene-settings frame: {why})."
                )
        ref = ctx.reference
        geo_img = report.geometry_image(ref.geometry, scored["_px_map"], scored["_shows"])
        flip_img = report.flip_image(scored["_flip_map"], ref.geometry.mask)
        images = {
            "cycles.png": ref.beauty,
            "c3rc.png": result["image"],
            "flip.png": flip_img,
            "geom_error.png": geo_img,
            "side_by_side.png": report.side_by_side(ref.beauty, result["image"], flip_img, geo_img),
        }
    rows = ctx.rows if do_sweep else []
    summary = {
        "scene": Path(scene_path).name,
        "blender": bpy.app.version_string,
        "gpu": getattr(gpu, "renderer", str(gpu)),
        "view": {**render_args, "size": list(view.size)},
        "reference": {
            "samples": samples,
            "beauty_s": ref.beauty_s,
            "geometry_s": ref.geometry_s,
            # Cycles' Filter Glossy in every Cycles render of the comparison, and the scene's own
            "filter_glossy": 0.0 if exact_glossy else scene_filter_glossy,
            "scene_filter_glossy": scene_filter_glossy,
        },
        "c3rc": {k: v for k, v in c3.items() if k not in ("method", "label")},
        "goal": sweep.goal(rows) if rows else None,
        "notes": notes,
        "method_notes": METHOD_NOTES,
    }
    report.write_all(out, summary, images, rows)
    return summary
