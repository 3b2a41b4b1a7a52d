"""The ``c3rc`` command line, as a console script and as Blender's ``--command`` sub-command."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from c3rc_reflections.addon.cli import main as cli

C3RC = str(Path(sys.executable).with_name("c3rc"))


def run(*args):
    return subprocess.run([C3RC, *args], capture_output=True, text=True, timeout=300)


def test_version():
    done = run("--version")
    assert done.returncode == 0
    assert done.stdout.strip() == "c3rc_reflections 0.1.0"


def test_unknown_command_is_a_usage_error():
    done = run("frobnicate")
    assert done.returncode == 2
    assert "invalid choice" in done.stderr


@pytest.mark.gpu
def test_doctor_reports_blender_numpy_and_gpu(gpu_info):
    import bpy
    import numpy

    done = run("doctor", "--json")
    assert done.returncode == 0, done.stderr[-2000:]
    report = json.loads(done.stdout[done.stdout.index("{") :])
    assert report["bpy"] == bpy.app.version_string
    assert report["numpy"] == numpy.__version__
    assert report["gpu"]["renderer"] == gpu_info.renderer
    assert report["gpu"]["backend"] == gpu_info.backend  # the child got the backend this run selected
    if os.environ.get("C3RC_EXPECT_BACKEND"):
        assert report["gpu"]["backend"] == os.environ["C3RC_EXPECT_BACKEND"]
    # llvmpipe and lavapipe run compute shaders; Blender 4.5's compute images are unusable.
    assert report["gpu"]["compute_forward"] is (bpy.app.version >= (5, 0, 0))
    assert report["gpu"]["forward_path"] in ("vertex", "compute")
    assert report["gpu"]["cull_path"] == ("gpu" if report["gpu"]["compute_forward"] else "numpy")
    text = run("doctor").stdout
    assert f"GPU backend {gpu_info.backend}:" in text
    assert f"Forward phase: {report['gpu']['forward_path']} path" in text
    assert f"Backward phase (culling): {report['gpu']['cull_path']}" in text
    assert "EGL_BAD_MATCH" in text and "VK_ICD_FILENAMES" in text  # Blender's start-up noise, explained


def test_doctor_explains_a_missing_bpy():
    code = (
        "import sys; sys.modules['bpy'] = None\n"
        "from c3rc_reflections.addon.cli import doctor\n"
        "print(doctor.collect())"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0
    assert "bpy is not importable" in done.stdout


def test_blender_command_entry_point_runs_the_same_parser(addon, capsys):
    from c3rc_reflections.addon import registry

    assert registry.registered_state()["cli"] == 1
    assert cli.blender_command(["--version"]) == 0
    assert "c3rc_reflections 0.1.0" in capsys.readouterr().out
