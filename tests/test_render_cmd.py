"""``c3rc render`` end to end on procedural .blend files, and its errors for bad input."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from c3rc_reflections.addon.cli import main as cli
from c3rc_reflections.addon.cli.png import read_png
from conftest import ROOT

pytestmark = pytest.mark.gpu
C3RC = str(Path(sys.executable).with_name("c3rc"))


@pytest.fixture(scope="module")
def example_files(tmp_path_factory):
    """The example scenes saved as .blend files (built in a child process: it resets the file)."""
    out = tmp_path_factory.mktemp("examples")
    done = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "scenes.py"), "--out", str(out), "planar_mirror",
         "teapot_like"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    return out


def test_render_writes_image_stats_and_position_aov(example_files, tmp_path):
    png, stats, aov = tmp_path / "r.png", tmp_path / "s.json", tmp_path / "p.npy"
    done = subprocess.run(
        [C3RC, "render", str(example_files / "planar_mirror.blend"), "--resolution", "96x64",
         "--out", str(png), "--stats", str(stats), "--aov", "position", "--aov-out", str(aov)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    assert read_png(png).shape == (64, 96, 4)
    s = json.loads(stats.read_text())
    for phase in (
        "construction",
        "culling",
        "upload",
        "projection_raster",
        "composite",
        "total",
        "preprocess",
        "backdrop",
    ):
        assert s["times_ms"][phase] >= 0
    # The frame's time splits into the CPU's own and the GPU's (its draws, dispatches and read-backs):
    # planning is CPU work, and the frame draws and reads back at least once.
    assert s["cpu_ms"] + s["gpu_ms"] == pytest.approx(s["times_ms"]["total"], abs=1e-6)
    assert s["gpu_ms"] > 0 and s["cpu_ms"] >= s["times_ms"]["cpu_plan"] - 1e-6
    assert s["reflectors"] == ["Mirror"] and s["diffuse"] == ["Box"]
    assert s["planar_cameras"] == s["cameras"] > 0
    assert 0 < s["valid_ratio"] <= 1  # sampled from the candidates, as in the paper's Table 2
    assert s["leave_out"]["planar_pinhole"] and s["leave_out"]["single_root"]
    p = np.load(aov)
    assert p.shape == (64, 96, 3) and p.dtype == np.float32
    shown = np.isfinite(p[..., 0])
    assert shown.sum() > 20
    # Every reflected point is the box (centre (0, 0, 0.8), half size 0.4), seen in the mirror's lower half.
    assert np.all(np.abs(p[shown] - [0, 0, 0.8]).max(axis=1) <= 0.4 + 1e-3)
    rows = np.nonzero(shown)[0]
    assert rows.min() > 64 // 3


def test_flags_pick_roles_camera_and_reflections_only(example_files, tmp_path, blank_file):
    out = tmp_path / "o.png"
    code = cli.run([
        "render", str(example_files / "teapot_like.blend"), "--reflectors", "Teapot", "--diffuse", "Box",
        "--resolution", "64x64", "--reflections-only", "--out", str(out), "--stats", str(tmp_path / "s.json"),
    ])  # fmt: skip
    assert code == 0
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["diffuse"] == ["Box"] and s["reflectors"] == ["Teapot"]


@pytest.mark.parametrize(
    "args, message",
    [
        (["render", "missing.blend"], "no such file"),
        (["render", "{f}", "--reflectors", "Nope"], "no object named 'Nope'"),
        (["render", "{f}", "--reflectors", "Sun"], "not a mesh"),
        (["render", "{f}", "--diffuse", "Nope"], "no object named 'Nope'"),
        (["render", "{f}", "--camera", "Nope"], "no object named 'Nope'"),
        (["render", "{f}", "--camera", "Box"], "not a camera"),
        (["render", "{f}", "--resolution", "big"], "--resolution must look like"),
        (["render", "{f}", "--aov", "position"], "needs --aov-out"),
    ],
)
def test_bad_input_exits_2_with_a_clear_message(example_files, blank_file, capsys, args, message):
    f = str(example_files / "planar_mirror.blend")
    assert cli.run([a.format(f=f) for a in args]) == 2
    assert message in capsys.readouterr().err


def test_scene_problems_are_explained(example_files, tmp_path, blank_file, capsys):
    import bpy

    bpy.ops.wm.open_mainfile(filepath=str(example_files / "planar_mirror.blend"))
    bpy.data.objects.remove(bpy.data.objects["Box"])
    no_diffuse = tmp_path / "no_diffuse.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(no_diffuse), copy=True)
    assert cli.run(["render", str(no_diffuse)]) == 2
    assert "nothing to reflect" in capsys.readouterr().err

    bpy.ops.wm.open_mainfile(filepath=str(example_files / "planar_mirror.blend"))
    empty_mesh = bpy.data.objects.new("Flat", bpy.data.meshes.new("Flat"))
    bpy.context.scene.collection.objects.link(empty_mesh)
    faceless = tmp_path / "faceless.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(faceless), copy=True)
    assert cli.run(["render", str(faceless), "--reflectors", "Flat"]) == 2
    assert "'Flat' has no faces" in capsys.readouterr().err

    bpy.context.scene.camera = None
    # Unlink rather than delete: deleting an object the UI still points at can crash a later draw.
    bpy.context.scene.collection.objects.unlink(bpy.data.objects["Camera"])
    no_cam = tmp_path / "no_cam.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(no_cam), copy=True)
    assert cli.run(["render", str(no_cam)]) == 2
    assert "has no camera" in capsys.readouterr().err


def test_render_never_changes_the_file_on_disk(example_files, tmp_path, blank_file):
    import hashlib

    f = example_files / "teapot_like.blend"
    before = hashlib.sha256(f.read_bytes()).hexdigest()
    assert cli.run(["render", str(f), "--resolution", "48x48", "--out", str(tmp_path / "x.png")]) == 0
    assert hashlib.sha256(f.read_bytes()).hexdigest() == before


def test_the_backdrop_draws_one_aa_sample_and_restores_the_preference(monkeypatch, blank_file):
    import bpy

    from c3rc_reflections.addon.cli import render

    system = bpy.context.preferences.system
    monkeypatch.setattr(system, "viewport_aa", "16")  # put back after the test, whatever happens
    space, _ = render._view3d()
    with render._clean_viewport(space):
        assert system.viewport_aa == render.BACKDROP_AA
        assert space.shading.type == "SOLID" and not space.overlay.show_overlays
    assert system.viewport_aa == "16"
    with pytest.raises(RuntimeError), render._clean_viewport(space):
        raise RuntimeError("a failed draw")
    assert system.viewport_aa == "16"


def test_rendering_leaves_the_preferences_as_they_were(example_files, tmp_path, blank_file):
    import bpy

    system = bpy.context.preferences.system
    before = system.viewport_aa
    assert cli.run(["render", str(example_files / "planar_mirror.blend"), "--resolution", "48x48",
                    "--backdrop", "blender", "--out", str(tmp_path / "x.png")]) == 0  # fmt: skip
    assert system.viewport_aa == before


def test_the_backdrop_is_the_renderers_own_unless_blenders_is_asked_for(example_files, tmp_path, blank_file):
    """By default the renderer draws the diffuse objects itself (lit: the red box shows red), inside its
    frame, so nothing is drawn outside it; --backdrop blender draws Blender's solid viewport first."""
    f = str(example_files / "teapot_like.blend")
    images, stats = {}, {}
    for label, extra in (
        ("own", []),
        ("none", ["--reflections-only"]),
        ("blender", ["--backdrop", "blender"]),
    ):
        out, js = tmp_path / f"{label}.png", tmp_path / f"{label}.json"
        assert (
            cli.run(["render", f, "--resolution", "64x64", "--out", str(out), "--stats", str(js), *extra])
            == 0
        )
        images[label], stats[label] = read_png(out)[..., :3].astype(int), json.loads(js.read_text())
    own, none = images["own"], images["none"]
    shown = np.abs(own - none).max(axis=-1) > 8  # the box and the ring, where only the background was
    assert shown.mean() > 0.04
    red = shown & (own[..., 0] > own[..., 1] + 60) & (own[..., 0] > own[..., 2] + 60)
    assert red.sum() > 20
    assert stats["own"]["times_ms"]["backdrop"] < 1.0 < stats["blender"]["times_ms"]["backdrop"]
    assert (np.abs(images["blender"] - none).max(axis=-1) > 8).mean() > 0.04  # Blender's drew it too


def test_stability_command_writes_rows(tmp_path):
    out, table = tmp_path / "st.json", tmp_path / "alhazen.json"
    done = subprocess.run(
        [C3RC, "stability", "--json", str(out), "--alhazen-json", str(table)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    rows = json.loads(out.read_text())
    assert isinstance(rows, list) and len(rows) >= 40
    assert {r["dtype"] for r in rows} == {"float32", "float64"}
    for r in rows:
        assert {
            "case",
            "dtype",
            "pairs",
            "miss_rate",
            "floor_miss_rate",
            "p99_bary_error",
            "nan_count",
        } <= set(r)
        assert r["nan_count"] == 0
        if r["dtype"] == "float64":
            assert r["miss_rate"] == 0
    assert done.returncode == 0, done.stdout[-3000:]  # the bar holds at the default 4000 pairs
    assert "Bar: met in every case." in done.stdout
    medians = [t["median_px"] for t in json.loads(table.read_text())]
    assert medians == sorted(medians, reverse=True)  # finer tessellation, smaller error
    assert "Sphere mirror" in done.stdout


def test_panel_background_colour_replaces_the_world(example_files, tmp_path, addon):
    import bpy

    bpy.ops.wm.open_mainfile(filepath=str(example_files / "planar_mirror.blend"))
    bpy.context.scene.c3rc.background = "COLOR"
    bpy.context.scene.c3rc.background_color = (1.0, 0.0, 0.0)
    f = tmp_path / "red.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(f), copy=True)
    out = tmp_path / "red.png"
    assert cli.run(["render", str(f), "--resolution", "64x64", "--reflections-only", "--out", str(out)]) == 0
    img = read_png(out)[..., :3].astype(int)
    mirror = img[48:60, 8:56]  # the lower part of the frame shows the mirror
    redish = (mirror[..., 0] > 200) & (mirror[..., 1] < 60) & (mirror[..., 2] < 60)
    assert redish.mean() > 0.5


def test_the_memory_check_counts_the_compute_paths_images(gpu_info):
    """``c3rc render`` refuses, before any work, a resolution whose images would not fit: on the compute
    path that counts its per-pixel images too (its sums alone are 32 bytes a pixel)."""
    from c3rc_reflections.addon.cli.main import CLIError
    from c3rc_reflections.addon.cli.render import MAX_TARGET_BYTES, TARGET_BYTES_PER_PIXEL, check_target_size
    from c3rc_reflections.addon.gpu.compute_forward import supported
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    if not supported():
        pytest.skip("the compute path needs Blender 5.0 or newer")
    extra = ReflectionRenderer(forward_path="compute").pixel_bytes()
    assert extra >= 4 * 8 + 4 * 16  # the sums and four RGBA32F images at least
    assert ReflectionRenderer(forward_path="vertex").pixel_bytes() == 0
    side = int(np.sqrt(MAX_TARGET_BYTES / (TARGET_BYTES_PER_PIXEL + extra / 2)))  # fits without them only
    check_target_size((side, side))
    with pytest.raises(CLIError, match="of GPU memory for its render targets"):
        check_target_size((side, side), extra)


def test_kept_meshes_render_the_same_frame_without_reading_them_again(example_files, blank_file):
    """``c3rc compare`` times its frames with the meshes kept between them (``MeshCache``, as the
    viewport does): a frame after the first reads no mesh, only matrices, and draws the same image."""
    from c3rc_reflections.addon.blender.mesh_cache import MeshCache
    from c3rc_reflections.addon.blender.scene_cache import SceneCache
    from c3rc_reflections.addon.cli.render import open_scene, render_scene
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    open_scene(str(example_files / "teapot_like.blend"))
    # Without Blender's backdrop: on Vulkan its first draw in a process differs from the later ones.
    args = {"resolution": "96x96", "cache": SceneCache(), "renderer": ReflectionRenderer()}
    args["reflections_only"] = True
    plain = render_scene(**args)["image"]
    meshes = MeshCache()
    first = render_scene(**args, meshes=meshes)["image"]
    reads = meshes.reads
    assert reads >= 3 and meshes.hits == 0  # the teapot, the box and the ring
    args["renderer"].forget_plan()
    again = render_scene(**args, meshes=meshes)["image"]
    assert meshes.reads == reads and meshes.hits == reads
    assert np.array_equal(first, plain) and np.array_equal(again, plain)
    args["renderer"].free()
