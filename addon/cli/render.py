"""``c3rc render``: render a scene camera's view headless with C3RC reflections composited."""

from __future__ import annotations

import argparse
import json
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .main import CLIError
from .outputs import OutputSet
from .png import write_png

# Around the reflectors: the renderer's own drawing of the diffuse meshes, or Blender's solid viewport.
BACKDROPS = ("c3rc", "blender")


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("render", help="render SCENE.blend's camera view with C3RC reflections, headless")
    p.add_argument("scene", help="the .blend file (opened read-only: it is never saved)")
    add_selection_args(p)
    p.add_argument("--out", default="out/render.png", help="PNG to write (default: out/render.png)")
    p.add_argument("--stats", help="write per-phase times and counts as JSON here")
    p.add_argument(
        "--aov", choices=["position"], help="also write an AOV: 'position' (world xyz, NaN elsewhere)"
    )
    p.add_argument("--aov-out", help="the .npy file for --aov (float32, shape (H, W, 3), row 0 at the top)")
    p.add_argument("--reflections-only", action="store_true", help="reflectors over the background only")
    p.add_argument(
        "--backdrop",
        choices=BACKDROPS,
        default="c3rc",
        help="what surrounds the reflectors: 'c3rc' (default) the diffuse objects C3RC reads (not "
        "those set to Ignore or left out of --diffuse), shaded as their reflections are (the world, "
        "every lamp, their shadows); 'blender' every object as Blender's solid viewport draws it "
        "(slower: Blender draws the whole viewport)",
    )
    p.set_defaults(func=run_render)


def add_selection_args(p: argparse.ArgumentParser) -> None:
    """Flags shared with ``c3rc compare``: camera, roles, resolution."""
    p.add_argument("--camera", help="camera object name (default: the scene camera)")
    p.add_argument("--reflectors", help="comma-separated reflector object names (default: by role/material)")
    p.add_argument("--diffuse", help="comma-separated diffuse source names (default: other visible meshes)")
    p.add_argument("--resolution", default=None, help="WxH in pixels (default: the scene's render size)")


def parse_resolution(text: str | None, scene: object) -> tuple[int, int]:
    if text is None:
        pct = scene.render.resolution_percentage / 100.0
        return max(1, int(scene.render.resolution_x * pct)), max(1, int(scene.render.resolution_y * pct))
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise CLIError(f"--resolution must look like 512x512, got {text!r}") from None
    if not (1 <= w <= 16384 and 1 <= h <= 16384):
        raise CLIError(f"--resolution {w}x{h} is outside 1..16384 pixels")
    return w, h


def scene_camera(name: str | None) -> object:
    """The camera object called ``name``, else the scene camera; CLIError says what is wrong."""
    import bpy

    scene = bpy.context.scene
    cam = scene.objects.get(name) if name else scene.camera
    if name and cam is None:
        raise CLIError(f"no object named {name!r} in scene '{scene.name}'")
    if cam is None:
        raise CLIError(f"scene '{scene.name}' has no camera: add one or pass --camera NAME")
    if cam.type != "CAMERA":
        raise CLIError(f"'{cam.name}' is a {cam.type.lower()}, not a camera")
    if cam.data.type not in {"PERSP", "ORTHO"}:
        kind = "panoramic" if cam.data.type == "PANO" else cam.data.type.lower()
        raise CLIError(
            f"camera '{cam.name}' is {kind}: C3RC renders perspective and orthographic cameras only; "
            "set its Type to Perspective or pass --camera NAME"
        )
    return cam


def _names(text: str | None) -> list[str] | None:
    return [n.strip() for n in text.split(",") if n.strip()] if text else None


def open_scene(path: str) -> None:
    import bpy

    p = Path(path)
    if not p.is_file():
        raise CLIError(f"no such file: {path}")
    if p.suffix.lower() != ".blend":
        raise CLIError(f"{path} is not a .blend file")
    if bpy.data.filepath and Path(bpy.data.filepath).resolve() == p.resolve():
        return  # already open (blender -b file.blend --command c3rc render file.blend)
    try:
        bpy.ops.wm.open_mainfile(filepath=str(p), load_ui=True)
    except RuntimeError as exc:
        raise CLIError(f"could not open {path}: {exc}") from None


def run_render(args: argparse.Namespace) -> int:
    if args.aov and not args.aov_out:
        raise CLIError("--aov position needs --aov-out FILE.npy")
    # Every output is checked before the scene is opened, and written only once all of them are ready.
    outs = OutputSet(inputs=[args.scene])
    outs.add(args.out, "--out")
    outs.add(args.stats, "--stats")
    outs.add(args.aov_out if args.aov else None, "--aov-out")
    from ..ui import properties

    with properties.registered():  # roles and settings saved in the file count, as in the viewport
        open_scene(args.scene)
        result = render_scene(
            camera=args.camera,
            reflectors=_names(args.reflectors),
            diffuse=_names(args.diffuse),
            resolution=args.resolution,
            aov=bool(args.aov),
            reflections_only=args.reflections_only,
            backdrop=args.backdrop,
        )
    s = result["stats"]
    with outs:
        outs.write(args.out, lambda p: write_png(p, result["image"]))
        if args.aov:
            outs.write(args.aov_out, lambda p: _save_npy(p, result["position"]))
        if args.stats:
            outs.write_json(args.stats, s.to_dict())
    total = s.times_ms["total"]
    print(f"wrote {args.out}: {s.cameras} cameras, {s.candidate_pairs} candidate pairs, {total:.1f} ms")
    return 0


def _save_npy(path: Path, array: np.ndarray) -> None:
    with open(path, "wb") as f:  # a file object: np.save would append .npy to the temporary's name
        np.save(f, array)


# The backdrop's anti-aliasing: one sample with FXAA. The viewport accumulates its anti-aliasing
# samples over frames while the view stands still, so a redraw during a camera move costs one; an
# offscreen draw_view3d renders all of them at once (the preference's default 8: measured 6x the
# time of one on llvmpipe, 1.1 s against 0.18 s for a 70k-triangle figure at 256x256).
BACKDROP_AA = "FXAA"


@contextmanager
def _clean_viewport(space: object):
    """Solid shading without overlays, one anti-aliasing sample (BACKDROP_AA) for the backdrop, all
    restored afterwards (the UI and the preferences are never saved)."""
    import bpy

    system = bpy.context.preferences.system
    overlays = space.overlay.show_overlays
    shading = space.shading.type
    aa = system.viewport_aa
    try:
        space.overlay.show_overlays = False
        space.shading.type = "SOLID"
        system.viewport_aa = BACKDROP_AA
        yield
    finally:
        space.overlay.show_overlays = overlays
        space.shading.type = shading
        system.viewport_aa = aa


def _view3d() -> tuple[object, object] | None:
    """A 3D viewport of the window's own screen (drawing one that no window shows can crash)."""
    import bpy

    window = bpy.context.window
    screens = [window.screen] if window is not None and window.screen is not None else []
    for screen in screens:
        for area in screen.areas:
            if area.type == "VIEW_3D":
                region = next((r for r in area.regions if r.type == "WINDOW"), None)
                if region is not None:
                    return area.spaces.active, region
    return None


def render_scene(
    camera: str | None = None,
    reflectors: list[str] | None = None,
    diffuse: list[str] | None = None,
    resolution: str | None = None,
    aov: bool = False,
    reflections_only: bool = False,
    renderer: object | None = None,
    cache: object | None = None,
    meshes: object | None = None,
    backdrop: str = "c3rc",
) -> dict:
    """Render the open file's scene camera view; returns the renderer's result dict plus timings.

    ``backdrop`` (BACKDROPS): around the reflectors, the renderer's own drawing of the diffuse meshes
    ("c3rc") or Blender's solid viewport ("blender"); ``reflections_only``: the background colour.

    ``meshes``: a ``MeshCache`` that keeps the meshes read between calls, as the viewport's does
    between frames; only for callers that do not edit the scene between them (its handlers are not
    installed here)."""
    import bpy
    import gpu

    from ..blender import prefs
    from ..blender.scene_cache import SceneCache
    from ..blender.scene_data import SceneDataError, read_mesh
    from ..blender.view_inputs import frame_inputs_for_camera
    from ..core.budget import BudgetError
    from ..gpu.init import GPUUnavailableError, ensure_gpu
    from ..gpu.renderer import ReflectionRenderer

    try:
        ensure_gpu()
    except GPUUnavailableError as exc:
        raise CLIError(str(exc)) from None
    scene = bpy.context.scene
    cam = scene_camera(camera)
    size = parse_resolution(resolution, scene)
    r = renderer or ReflectionRenderer(budget_mb=prefs.current().gpu_budget_mb)
    check_target_size(size, r.pixel_bytes())
    t0 = time.perf_counter()
    try:
        inputs = frame_inputs_for_camera(
            scene, cam, size, reflectors, diffuse, cache or SceneCache(),
            read=meshes.read if meshes is not None else read_mesh,
        )  # fmt: skip
    except (SceneDataError, BudgetError) as exc:
        raise CLIError(str(exc)) from None
    t_prep = time.perf_counter()
    if backdrop not in BACKDROPS:
        raise CLIError(f"backdrop must be one of {', '.join(BACKDROPS)}, not {backdrop!r}")
    scene_image = None
    view = None if reflections_only or backdrop != "blender" else _view3d()
    if view is not None:
        space, region = view
        off = _offscreen(size)
        try:
            view = np.asarray(inputs.view_matrix, np.float64)
            if inputs.world_offset is not None:  # the backdrop is drawn in scene coordinates
                back = np.eye(4)
                back[:3, 3] = -inputs.world_offset
                view = view @ back
            with _clean_viewport(space):
                off.draw_view3d(
                    scene, bpy.context.view_layer, space, region,
                    _matrix(view), _matrix(inputs.projection_matrix),
                    do_color_management=True,
                )  # fmt: skip
            with off.bind():
                from ..gpu.targets import read_pixels

                scene_image = read_pixels(gpu.state.active_framebuffer_get(), *size)[::-1]
        finally:
            off.free()
    t_backdrop = time.perf_counter()  # Blender's own drawing of the scene (the viewport draws it anyway)
    own = backdrop == "c3rc" and not reflections_only  # drawn by the renderer, within its frame
    try:
        result = r.render(inputs, scene_image=scene_image, aov=aov, backdrop=own)
    except BudgetError as exc:
        raise CLIError(str(exc)) from None
    except (SystemError, RuntimeError) as exc:  # a render target the GPU cannot make
        raise CLIError(
            f"the GPU could not render {size[0]}x{size[1]} pixels ({exc}): lower --resolution"
        ) from None
    if result.get("position") is not None and inputs.world_offset is not None:
        result["position"] = (result["position"] + inputs.world_offset).astype(
            np.float32
        )  # scene coordinates
    stats = result["stats"]
    stats.times_ms["preprocess"] = 1000 * (t_prep - t0)
    stats.times_ms["backdrop"] = 1000 * (t_backdrop - t_prep)
    stats.resolution = list(size)
    stats.points = int(sum(len(s.positions) for s in inputs.sources))
    stats.reflectors = [x.name for x in inputs.reflectors]
    stats.diffuse = [x.name for x in inputs.sources]
    return result


TARGET_BYTES_PER_PIXEL = 64  # backdrop, reflection, output and AOV targets with their depth buffers
MAX_TARGET_BYTES = 4 * 2**30


def check_target_size(size: tuple[int, int], forward_bytes: int = 0) -> None:
    """CLIError before any work when the frame's render targets cannot exist on this GPU;
    ``forward_bytes``: what the forward phase holds per pixel besides (ReflectionRenderer.pixel_bytes)."""
    import gpu

    limit = int(gpu.capabilities.max_texture_size_get())
    if max(size) > limit:
        raise CLIError(f"--resolution {size[0]}x{size[1]}: this GPU's largest image side is {limit} pixels")
    need = size[0] * size[1] * (TARGET_BYTES_PER_PIXEL + forward_bytes)
    if need > MAX_TARGET_BYTES:
        raise CLIError(
            f"--resolution {size[0]}x{size[1]} needs about {need / 2**30:.1f} GiB of GPU memory for its "
            f"render targets (at most {MAX_TARGET_BYTES / 2**30:.0f} GiB): lower --resolution"
        )


def _offscreen(size: tuple[int, int]) -> object:
    """A GPUOffScreen of ``size``, or CLIError when the GPU cannot make one that large."""
    import gpu

    try:
        return gpu.types.GPUOffScreen(*size)
    except (SystemError, RuntimeError, ValueError) as exc:
        raise CLIError(
            f"the GPU cannot make a {size[0]}x{size[1]} image ({exc}): lower --resolution"
        ) from None


def _matrix(m: np.ndarray) -> object:
    from mathutils import Matrix

    return Matrix(np.asarray(m, np.float64).tolist())


def dump(stats: dict) -> str:
    return json.dumps(stats, indent=2)
