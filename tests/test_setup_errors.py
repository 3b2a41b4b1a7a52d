"""Set-up failures explain themselves: a missing Python, a GPU that will not start."""

import subprocess

import pytest

from conftest import ROOT


def test_missing_python_is_named_with_the_fix():
    done = subprocess.run([str(ROOT / "tools" / "find_python.sh"), "3.99"], capture_output=True, text=True)
    assert done.returncode == 1 and not done.stdout
    assert "Python 3.99 was not found" in done.stderr and "pyenv install 3.99" in done.stderr


def test_find_python_returns_an_interpreter_of_that_version():
    import sys

    want = f"{sys.version_info[0]}.{sys.version_info[1]}"
    done = subprocess.run([str(ROOT / "tools" / "find_python.sh"), want], capture_output=True, text=True)
    assert done.returncode == 0
    version = subprocess.run([done.stdout.strip(), "-c", "import sys; print(sys.version_info[:2])"],
                             capture_output=True, text=True).stdout  # fmt: skip
    assert version.strip() == str(sys.version_info[:2])


def test_gpu_failure_says_what_to_install(monkeypatch):
    import bpy
    import gpu

    from c3rc_reflections.addon.gpu import init as gpu_init

    def no_egl() -> None:
        raise SystemError("EGL: no display")

    monkeypatch.setattr(gpu_init, "_state", None)
    if hasattr(gpu, "init"):
        monkeypatch.setattr(gpu, "init", no_egl)
    else:
        monkeypatch.setattr(gpu_init, "_workbench_render", no_egl)
    assert bpy.app.background  # the bpy wheel runs as background Blender
    with pytest.raises(gpu_init.GPUUnavailableError, match="libegl-mesa0"):
        gpu_init.ensure_gpu()
