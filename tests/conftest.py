"""Shared fixtures: a reset .blend, the add-on registered, and a GPU context on Mesa llvmpipe.

In CI (CI=true) a GPU that cannot start fails the run loudly: GPU tests are never skipped there.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHARED_DATA = ROOT.parent / "shared" / "data"
IN_CI = os.environ.get("CI", "").lower() == "true"


@pytest.fixture(scope="session")
def gpu_info() -> object:
    """Initialise Blender's gpu module once (gpu.init or a Workbench render) and describe it."""
    import bpy  # noqa: F401  (gpu cannot be imported before bpy)

    from c3rc_reflections.addon.gpu.init import GPUUnavailableError, ensure_gpu

    try:
        return ensure_gpu()
    except GPUUnavailableError as exc:
        if IN_CI:
            pytest.fail(f"CI=true and the GPU could not start: {exc}", pytrace=False)
        pytest.skip(f"no GPU context here: {exc}")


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


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data`` with the reference meshes; tests that need it skip cleanly where absent."""
    if not (SHARED_DATA / "teapot.obj").is_file():
        pytest.skip(f"reference meshes not found in {SHARED_DATA}")
    return SHARED_DATA
