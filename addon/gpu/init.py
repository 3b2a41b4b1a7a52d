"""Make Blender's ``gpu`` module usable, also in background mode (``blender -b`` or the bpy wheel)."""

from __future__ import annotations

from dataclasses import dataclass

_state: GPUInfo | None = None


class GPUUnavailableError(RuntimeError):
    """The gpu module could not be initialised; the message says what to install or set."""


@dataclass(frozen=True)
class GPUInfo:
    backend: str
    vendor: str
    renderer: str
    version: str
    method: str  # how it was initialised: "interactive", "gpu.init" or "workbench-render"


HINT = (
    "Blender draws headless through EGL. On Debian/Ubuntu install Mesa's software driver with "
    "`apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri`; in containers without a GPU that gives llvmpipe."
)


def ensure_gpu() -> GPUInfo:
    """Initialise the gpu module once per process and describe the backend.

    In the UI the module is ready already. In background mode Blender 5.2+ has ``gpu.init()``; older
    releases start the GPU context on their first render, so an 8x8 Workbench render of a throw-away
    scene does it without touching the user's scenes. Raises GPUUnavailableError with a hint on failure.
    """
    global _state
    if _state is not None:
        return _state
    import bpy
    import gpu

    method = "interactive"
    if bpy.app.background:
        try:
            if hasattr(gpu, "init"):
                gpu.init()
                method = "gpu.init"
            else:
                _workbench_render()
                method = "workbench-render"
            info = _describe(method)
        except (SystemError, RuntimeError) as exc:
            raise GPUUnavailableError(f"Could not initialise Blender's gpu module ({exc}). {HINT}") from exc
    else:
        info = _describe(method)
    _state = info
    return info


def _describe(method: str) -> GPUInfo:
    import gpu

    platform = gpu.platform
    backend = platform.backend_type_get() if hasattr(platform, "backend_type_get") else "OPENGL"
    return GPUInfo(
        backend=str(backend),
        vendor=platform.vendor_get(),
        renderer=platform.renderer_get(),
        version=platform.version_get(),
        method=method,
    )


def _workbench_render() -> None:
    """Render 8x8 pixels of a temporary scene with Workbench, then delete everything it made."""
    import bpy

    scene = bpy.data.scenes.new("c3rc_gpu_init")
    cam_data = bpy.data.cameras.new("c3rc_gpu_init")
    cam = bpy.data.objects.new("c3rc_gpu_init", cam_data)
    try:
        scene.collection.objects.link(cam)
        scene.camera = cam
        scene.render.engine = "BLENDER_WORKBENCH"
        scene.render.resolution_x = scene.render.resolution_y = 8
        scene.render.resolution_percentage = 100
        bpy.ops.render.render(scene=scene.name)
    finally:
        bpy.data.objects.remove(cam)
        bpy.data.cameras.remove(cam_data)
        bpy.data.scenes.remove(scene)
