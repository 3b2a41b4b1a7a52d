"""The extension zip: built and validated by Blender's tool, clean, and installable headless."""

import json
import os
import subprocess
import sys
import zipfile

import pytest

from conftest import ROOT

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def built_zip(tmp_path_factory):
    out = tmp_path_factory.mktemp("dist")
    done = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "build_zip.py"), "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stdout + done.stderr  # build or validate failed
    assert "Success" in done.stdout  # the validator's verdict
    return out / "c3rc_reflections-0.1.0.zip"


def test_zip_holds_the_addon_and_nothing_else(built_zip):
    names = zipfile.ZipFile(built_zip).namelist()
    for needed in (
        "blender_manifest.toml",
        "__init__.py",
        "addon/registry.py",
        "addon/core/frame.py",
        "addon/gpu/renderer.py",
        "addon/blender/live.py",
        "addon/ui/viewport.py",
        "addon/cli/render.py",
        "operators/__init__.py",
        "gpu_shaders/__init__.py",
        "gpu_shaders/flat_color.vert.glsl",
    ):
        assert needed in names
    top = {n.split("/")[0] for n in names}
    assert top == {"blender_manifest.toml", "__init__.py", "addon", "operators", "gpu_shaders"}, top
    forbidden = (
        "__pycache__",
        ".pyc",
        "tests/",
        "examples/",
        "docs/",
        ".venv",
        ".ci",
        "conftest",
        ".egg-info",
        "addon/dev/",  # compare, bench, stability, oracles: developer tools only
    )
    assert not [n for n in names if any(f in n for f in forbidden)]


def test_zip_installs_enables_and_uninstalls_cleanly(built_zip, tmp_path):
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path))
    done = subprocess.run(
        [sys.executable, str(ROOT / "tests" / "_install_zip.py"), str(built_zip)],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=300,
    )
    line = [ln for ln in done.stdout.splitlines() if ln.startswith("C3RC_RESULT ")]
    assert done.returncode == 0 and line, done.stdout[-2000:] + done.stderr[-2000:]
    result = json.loads(line[0].split(" ", 1)[1])
    installed = result["installed"]
    assert installed["enabled"] and installed["addon_utils_enabled"]
    assert installed["package_file"].startswith(str(tmp_path))
    assert installed["operators"] == ["C3RC_OT_doctor", "C3RC_OT_set_role"]
    assert installed["scene_prop"] and installed["object_prop"]
    assert installed["bench_exit"] == 2 and "developer tool" in installed["bench_message"]
    mod = "bl_ext.user_default.c3rc_reflections.addon.registry"
    assert installed["load_handlers"] == [f"{mod}._on_load_post", f"{mod}._on_load_pre"]
    for stage in ("disabled", "uninstalled"):
        s = result[stage]
        assert not s["enabled"] and not s["operators"] and not s["scene_prop"] and not s["object_prop"]
        assert not s["load_handlers"]
    assert not (tmp_path / "extensions" / "user_default" / "c3rc_reflections").exists()
