"""Shared fixtures: a reset .blend, the add-on registered, and a GPU context on Mesa llvmpipe.

In CI (CI=true) a GPU that cannot start fails the run loudly: GPU tests are never skipped there. With
C3RC_EXPECT_BACKEND set (the Makefile sets it), a GPU test on another backend fails.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
IN_CI = os.environ.get("CI", "").lower() == "true"
# OPENGL or VULKAN: the backend the run selected (VK_ICD_FILENAMES) and every GPU test must get.
EXPECT_BACKEND = os.environ.get("C3RC_EXPECT_BACKEND", "").upper()


@pytest.fixture(scope="session")
def gpu_info() -> object:
    """Initialise Blender's gpu module once (gpu.init or a Workbench render) and describe it."""
    import bpy  # noqa: F401  (gpu cannot be imported before bpy)

    from c3rc_reflections.addon.gpu.init import GPUUnavailableError, ensure_gpu

    try:
        info = ensure_gpu()
    except GPUUnavailableError as exc:
        if IN_CI or EXPECT_BACKEND:
            pytest.fail(f"the GPU could not start (CI or C3RC_EXPECT_BACKEND set): {exc}", pytrace=False)
        pytest.skip(f"no GPU context here: {exc}")
    if EXPECT_BACKEND and info.backend != EXPECT_BACKEND:
        pytest.fail(
            f"C3RC_EXPECT_BACKEND={EXPECT_BACKEND} but Blender started {info.backend} ({info.renderer}); "
            "check VK_ICD_FILENAMES (see the Makefile's test and test-vulkan targets)",
            pytrace=False,
        )
    return info


@pytest.fixture(autouse=True)
def _gpu_backend_checked(request: pytest.FixtureRequest) -> None:
    """Every gpu-marked test runs on the backend asked for (C3RC_EXPECT_BACKEND), or fails."""
    if request.node.get_closest_marker("gpu") is not None:
        request.getfixturevalue("gpu_info")


@pytest.fixture
def blank_file() -> Iterator[object]:
    """Start from Blender's factory startup file, and leave it that way for the next test."""
    import bpy

    bpy.ops.wm.read_homefile(app_template="")
    yield bpy.context
    bpy.ops.wm.read_homefile(app_template="")


@pytest.fixture
def addon(blank_file: object) -> Iterator[object]:
    """The add-on registered for one test (as the editable package ``c3rc_reflections``)."""
    import c3rc_reflections

    c3rc_reflections.register()
    try:
        yield c3rc_reflections
    finally:
        c3rc_reflections.unregister()


@pytest.fixture(params=["compute", "vertex"])
def path_renderer(request: pytest.FixtureRequest, gpu_info: object) -> Iterator[object]:
    """A ReflectionRenderer on each forward path (the compute path where this Blender has one: 5.0+)."""
    from c3rc_reflections.addon.gpu.compute_forward import supported
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    if request.param == "compute" and not supported():
        pytest.skip("Blender 4.5 draws with the vertex path only (its compute images store one channel)")
    r = ReflectionRenderer(forward_path=request.param)
    yield r
    r.free()
