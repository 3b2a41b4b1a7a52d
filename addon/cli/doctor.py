"""What the add-on runs on: Blender, Python, numpy and the GPU backend, or why the GPU failed."""

from __future__ import annotations

import os
import platform
import sys

from ..version import version


def collect(init_gpu: bool = True) -> dict:
    """Gather environment facts as a JSON-ready dict; never raises for a missing GPU or bpy."""
    import numpy

    report: dict = {
        "c3rc_reflections": version(),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "numpy": numpy.__version__,
    }
    try:
        import bpy
    except ImportError as exc:
        report["bpy"] = None
        report["gpu_error"] = f"bpy is not importable ({exc}); run inside Blender or `make test` venvs"
        return report
    report["bpy"] = bpy.app.version_string
    report["background"] = bool(bpy.app.background)
    report["vk_icd_filenames"] = os.environ.get("VK_ICD_FILENAMES")
    if not init_gpu and bpy.app.background:
        report["gpu"] = None
        return report
    from ..gpu.init import GPUUnavailableError, ensure_gpu

    try:
        info = ensure_gpu()
    except GPUUnavailableError as exc:
        report["gpu"] = None
        report["gpu_error"] = str(exc)
    else:
        report["gpu"] = {
            "backend": info.backend,
            "vendor": info.vendor,
            "renderer": info.renderer,
            "version": info.version,
            "initialised_by": info.method,
        }
        from ..gpu.compute_forward import supported
        from ..gpu.renderer import ReflectionRenderer

        report["gpu"]["compute_forward"] = supported()  # compute shaders with image atomics
        for key in ("forward_path", "cull_path"):  # what frames draw and plan with
            try:
                report["gpu"][key] = getattr(ReflectionRenderer(), key)
            except (RuntimeError, ValueError) as exc:  # C3RC_FORWARD_PATH / C3RC_CULL_PATH ask for too much
                report["gpu"][key] = None
                report["gpu_error"] = str(exc)
    return report


def format_lines(report: dict) -> list[str]:
    """Human-readable lines of a ``collect`` report."""
    lines = [
        f"C3RC Reflections {report['c3rc_reflections']}",
        f"Python {report['python']} on {report['platform']}",
        f"numpy {report['numpy']}",
        f"Blender (bpy) {report.get('bpy') or 'not available'}",
    ]
    gpu = report.get("gpu")
    if gpu:
        lines.append(
            f"GPU backend {gpu['backend']}: {gpu['renderer']} ({gpu['vendor']}, {gpu['version']}),"
            f" initialised by {gpu['initialised_by']}"
        )
        compute = "available" if gpu.get("compute_forward") else "not available"
        lines.append(
            f"Forward phase: {gpu.get('forward_path')} path (compute shaders with image atomics {compute}; "
            "C3RC_FORWARD_PATH=compute|vertex chooses)"
        )
        lines.append(
            f"Backward phase (culling): {gpu.get('cull_path')} (compute shaders, else numpy; "
            "C3RC_CULL_PATH=gpu|numpy chooses)"
        )
    elif report.get("gpu_error"):
        lines.append(f"GPU unavailable: {report['gpu_error']}")
    else:
        lines.append("GPU not initialised (background mode; `c3rc doctor` initialises it)")
    if report.get("bpy"):
        lines += BACKEND_NOTES
        if report.get("vk_icd_filenames"):
            lines.append(f"  VK_ICD_FILENAMES={report['vk_icd_filenames']}")
    return lines


BACKEND_NOTES = [
    "Backend choice: Blender 5.x draws with Vulkan wherever a Vulkan driver is found (Mesa's lavapipe:",
    "  Debian package mesa-vulkan-drivers), else OpenGL; VK_ICD_FILENAMES picks the driver (a missing",
    "  file forces OpenGL). Blender 4.5 draws with OpenGL.",
    "Start-up noise: the 'EGL Error (0x3009): EGL_BAD_MATCH' lines and the Vulkan warning Blender prints",
    "  when it starts come from Blender itself, on every command, and are harmless when this GPU line is.",
]
