"""``c3rc compare``: the metric code on synthetic inputs, the Cycles geometry reference against the
mirror-image formula, and the whole command on a tiny procedural scene."""

import hashlib
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from compare_scene import example_scenes, sphere_and_box

from c3rc_reflections.addon.dev import console as cli


@pytest.fixture(scope="module")
def scene_files(tmp_path_factory):
    import bpy

    out = tmp_path_factory.mktemp("compare_scenes")
    paths = {"planar_mirror": example_scenes().build("planar_mirror", out), "sphere": sphere_and_box(out)}
    yield paths
    bpy.ops.wm.read_homefile(app_template="")


def sha256(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


# -- the metric code --------------------------------------------------------------------------------------
def test_identical_images_give_flip_zero_psnr_inf_ssim_one():
    from c3rc_reflections.addon.dev.compare import metrics

    rng = np.random.default_rng(1)
    img = rng.random((48, 40, 3))
    mask = np.zeros((48, 40), bool)
    mask[10:30, 8:30] = True
    m = metrics.image_metrics(img, img.copy(), mask)
    assert m["flip"] == 0.0 and m["psnr_db"] == math.inf and m["ssim"] == pytest.approx(1.0)
    noisy = np.clip(img + rng.normal(0, 0.05, img.shape), 0, 1)
    n = metrics.image_metrics(img, noisy, mask)
    assert 0.0 < n["flip"] < 1.0 and 20.0 < n["psnr_db"] < 32.0 and n["ssim"] < 0.99
    outside = img.copy()
    outside[~mask] = 0.0  # only the reflector region is compared
    assert metrics.image_metrics(img, outside, mask)["psnr_db"] == math.inf


def synthetic_geometry(h=40, w=50):
    """A reference that shows the plane z = 0 with x = 0.1 col, y = 0.1 row at pixel (row, col)."""
    from c3rc_reflections.addon.dev.compare import passes

    rows, cols = np.mgrid[0:h, 0:w].astype(np.float64)
    pos = np.stack([0.1 * cols, 0.1 * rows, np.zeros_like(rows)], -1)
    mask = np.zeros((h, w), bool)
    mask[5:35, 5:45] = True
    kind = np.where(mask, passes.KIND_OBJECT, passes.KIND_OUTSIDE).astype(np.int8)
    kind[5:35, 40:45] = passes.KIND_WORLD  # the mirror shows only the world here
    pos[kind != passes.KIND_OBJECT] = np.nan
    return passes.Geometry(mask=mask, position=pos, kind=kind), rows, cols


def test_geometric_error_in_pixels_recovers_a_known_sub_pixel_shift():
    from c3rc_reflections.addon.dev.compare import metrics

    ref, rows, cols = synthetic_geometry()
    dx, dy = 2.3, -1.2  # the test frame shows at p what the reference shows at p + (dx, dy)
    test = np.stack([0.1 * (cols + dx), 0.1 * (rows + dy), np.zeros_like(rows)], -1)
    test[~ref.mask] = np.nan
    test[10:12, 10:20] = np.nan  # 20 holes
    g = metrics.geometry_metrics(ref, test)
    assert g["geom_err_px_median"] == pytest.approx(math.hypot(dx, dy), abs=1e-6)
    assert g["geom_err_world_median"] == pytest.approx(0.1 * math.hypot(dx, dy), abs=1e-9)
    n_obj = 30 * 35
    assert g["reference_object_px"] == n_obj
    assert g["hole_rate"] == pytest.approx(20 / n_obj)
    assert g["spurious_rate"] == 1.0  # the test frame shows points in the whole world-only strip
    exact = metrics.geometry_metrics(ref, np.where(ref.mask[..., None], ref.position, np.nan))
    assert exact["geom_err_px_p95"] == 0.0 and exact["hole_rate"] == 0.0 and exact["spurious_rate"] == 0.0


def test_where_the_mirror_sees_itself_the_mirror_pixels_are_counted_apart():
    from c3rc_reflections.addon.dev.compare import metrics, passes

    ref, _rows, _cols = synthetic_geometry()
    ref.kind[5:15, 5:10] = passes.KIND_REFLECTOR  # 50 pixels where Cycles shows the mirror in itself
    ref.position[ref.kind != passes.KIND_OBJECT] = np.nan
    test = np.where(ref.mask[..., None], ref.position, np.nan)
    mirror = np.zeros(ref.mask.shape, bool)
    mirror[5:15, 5:9] = True  # shown as the mirror on 40 of them
    mirror[20, 41] = True  # and once where Cycles shows the world
    test[5:7, 9] = (0.0, 0.0, 0.0)  # an object on 2 of the other 10
    g = metrics.geometry_metrics(ref, test, mirror)
    assert g["reflector_occluded_px"] == 50 and g["self_reflection_px"] == 41
    assert g["reflector_occluded_wrong_rate"] == pytest.approx(10 / 50)  # objects and the world
    assert g["reflector_occluded_shown_rate"] == pytest.approx(2 / 50)  # objects only
    assert g["self_reflection_spurious_rate"] == pytest.approx(1 / 41)
    assert g["spurious_rate"] == 0.0  # a mirror pixel is not a reflected object


def test_a_self_seeing_pixel_is_unseen_only_where_its_area_lacks_what_is_shown():
    from c3rc_reflections.addon.dev.compare import metrics, passes

    ref, _rows, _cols = synthetic_geometry()
    ref.kind[5:15, 5:10] = passes.KIND_REFLECTOR
    ref.position[ref.kind != passes.KIND_OBJECT] = np.nan
    test = np.where(ref.mask[..., None], ref.position, np.nan)
    mirror = np.zeros(ref.mask.shape, bool)
    mirror[5:15, 5:9] = True  # the mirror on 40 of the 50
    test[5:7, 9] = (0.0, 0.0, 0.0)  # an object on 2, the world on the other 8
    coverage = np.eye(4)[ref.kind]  # every pixel's area all of its centre's kind...
    coverage[5, 9] = (0.0, 0.25, 0.0, 0.75)  # ...but one edge pixel holds an object too
    coverage[7, 9] = (0.0, 0.0, 0.5, 0.5)  # and one the world
    g = metrics.geometry_metrics(ref, test, mirror, coverage)
    assert g["reflector_occluded_wrong_rate"] == pytest.approx(10 / 50)
    assert g["reflector_occluded_unseen_rate"] == pytest.approx(8 / 50)
    assert math.isnan(metrics.geometry_metrics(ref, test, mirror)["reflector_occluded_unseen_rate"])


def test_kind_coverage_is_the_share_of_each_kind_among_a_pixels_samples():
    from c3rc_reflections.addon.dev.compare import passes

    offset = np.zeros(3)
    rgba = np.zeros((4, 6, 4))  # a 2 x 3 frame at 2 x 2 samples a pixel
    rgba[..., 3] = 1.0  # in the mask: the world unless coded
    rgba[0, 0] = (0.6, 0.6, 0.6, 1.0)  # an object sample in pixel (0, 0)
    rgba[:2, 2:4] = (passes.REFLECTOR_MARKER,) * 3 + (1.0,)  # pixel (0, 1): the mirror in itself
    rgba[2:, 4:, 3] = 0.0  # pixel (1, 2): outside the mask
    cov = passes.kind_coverage(rgba, offset, 2)
    assert cov.shape == (2, 3, 4) and np.allclose(cov.sum(-1), 1.0)
    assert np.allclose(cov[0, 0], (0.0, 0.25, 0.75, 0.0))
    assert np.allclose(cov[0, 1], (0.0, 0.0, 0.0, 1.0))
    assert np.allclose(cov[1, 2], (1.0, 0.0, 0.0, 0.0))


def test_the_coverage_pass_keeps_to_its_pixel_budget():
    from c3rc_reflections.addon.dev.compare import sweep

    assert sweep.coverage_factor((256, 256)) == sweep.coverage_factor((512, 512)) == 4
    assert sweep.coverage_factor((1000, 800)) == 2  # 4 x 4 would be 12.8 M pixels
    assert sweep.coverage_factor((1920, 1080)) == 1  # none: 2 x 2 would pass the budget
    for size in ((80, 80), (700, 500), (1024, 1024), (1920, 1080)):
        k = sweep.coverage_factor(size)
        assert k == 1 or k * k * size[0] * size[1] <= sweep.COVERAGE_MAX_PX


def test_a_point_the_reference_does_not_show_nearby_counts_as_the_cap():
    from c3rc_reflections.addon.dev.compare import metrics

    ref, rows, cols = synthetic_geometry()
    far = ref.position + np.array([0.0, 0.0, 5.0])  # off the plane: nowhere in the reference
    g = metrics.geometry_metrics(ref, far)
    assert g["geom_err_px_median"] == metrics.SEARCH_PX + 1


def test_a_missing_metric_package_names_it_and_the_make_target(monkeypatch):
    from c3rc_reflections.addon.dev.compare import deps

    monkeypatch.setitem(sys.modules, "flip_evaluator", None)  # makes the import fail
    with pytest.raises(cli.CLIError, match=r"flip-evaluator.*make venv"):
        deps.require("flip_evaluator")


def test_register_imports_no_plotting_or_metric_package():
    code = (
        "import os, sys, bpy, c3rc_reflections; c3rc_reflections.register(); "
        "print(sorted(m for m in ('matplotlib', 'skimage', 'flip_evaluator', 'scipy') if m in sys.modules)); "
        "sys.stdout.flush(); os._exit(0)"  # bpy 4.5 may crash on interpreter exit after register()
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip().splitlines()[-1] == "[]"


# -- the Cycles reference ---------------------------------------------------------------------------------
@pytest.mark.cycles
def test_position_coded_cycles_pass_matches_the_mirror_image_on_a_planar_mirror(scene_files, tmp_path):
    import bpy

    from c3rc_reflections.addon.core.views import to_pixels
    from c3rc_reflections.addon.dev.compare import passes, pipeline
    from c3rc_reflections.addon.dev.compare.scene_state import edits

    path = scene_files["planar_mirror"]
    before = sha256(path)
    bpy.ops.wm.open_mainfile(filepath=str(path))
    scene = bpy.context.scene
    slots = {o.name: [s.material.name for s in o.material_slots] for o in scene.objects if o.type == "MESH"}
    world, engine = scene.world.name, scene.render.engine
    view = pipeline.resolve_view(None, None, None, "80x64")
    assert [o.name for o in view.reflectors] == ["Mirror"] and [o.name for o in view.diffuse] == ["Box"]
    offset = passes.position_offset(view)
    with edits() as log, pytest.MonkeyPatch.context():
        passes.common_settings(log, view)
        passes.cycles_settings(log, 1, filter_width=0.01)
        passes.geometry_setup(log, view, offset, cycles=True)
        raw, seconds = passes.render_linear(tmp_path)
        cam = scene.camera
        deps = bpy.context.evaluated_depsgraph_get()
        view_proj = np.array(cam.calc_matrix_camera(deps, x=80, y=64)) @ np.array(cam.matrix_world.inverted())
    geo = passes.decode_geometry(raw, offset)
    assert raw.shape == (64, 80, 4) and seconds > 0
    obj = geo.kind == passes.KIND_OBJECT
    assert obj.sum() > 100 and geo.mask.sum() > obj.sum()
    X = geo.position[obj]
    assert np.all(np.abs(X) < 1.3) and np.all(X[:, 2] > -1e-4)  # points on the box, above the mirror
    rows, cols = np.nonzero(obj)
    seen = to_pixels(X * [1, 1, -1], view_proj, (80, 64))  # the mirror image of X through z = 0
    err = np.hypot(seen[:, 0] - (cols + 0.5), seen[:, 1] - (rows + 0.5))
    assert np.median(err) < 0.05 and err.max() < 0.1, (np.median(err), err.max())
    # everything swapped is back, nothing temporary is left, nothing was saved
    assert {
        o.name: [s.material.name for s in o.material_slots] for o in scene.objects if o.type == "MESH"
    } == slots
    assert (scene.world.name, scene.render.engine) == (world, engine)
    assert not [m.name for m in bpy.data.materials if m.name.startswith("_c3rc_compare")]
    assert sha256(path) == before


@pytest.mark.cycles
def test_exact_glossy_turns_filter_glossy_off_for_the_comparison_only(scene_files):
    import bpy

    from c3rc_reflections.addon.dev.compare import passes, pipeline
    from c3rc_reflections.addon.dev.compare.scene_state import edits

    bpy.ops.wm.open_mainfile(filepath=str(scene_files["planar_mirror"]))
    cy = bpy.context.scene.cycles
    cy.blur_glossy = 0.7
    view = pipeline.resolve_view(None, None, None, "32x32")
    with edits() as log:
        passes.common_settings(log, view)
        assert cy.blur_glossy == 0.0
    assert cy.blur_glossy == pytest.approx(0.7)  # the user's setting is back
    with edits() as log:
        passes.common_settings(log, view, exact_glossy=False)
        assert cy.blur_glossy == pytest.approx(0.7)


# -- the command ------------------------------------------------------------------------------------------
@pytest.mark.gpu
@pytest.mark.cycles
@pytest.mark.slow
def test_compare_writes_the_report_with_sane_metrics_and_leaves_the_file_alone(
    scene_files, gpu_info, tmp_path, capsys
):
    import bpy

    path = scene_files["sphere"]
    before = sha256(path)
    out = tmp_path / "report"
    argv = ["compare", str(path), "--out", str(out), "--resolution", "80x80", "--samples", "16", "--quick"]
    assert cli.run(argv) == 0, capsys.readouterr().err
    names = [
        "cycles.png",
        "c3rc.png",
        "flip.png",
        "geom_error.png",
        "side_by_side.png",
        "metrics.json",
        "metrics.csv",
        "sweep.csv",
        "error_vs_time.png",
        "report.md",
        "report.html",
    ]
    for name in names:
        assert (out / name).stat().st_size > 0, name
    m = json.loads((out / "metrics.json").read_text())
    c = m["c3rc"]
    assert c["mask_px"] > 500 and c["reference_object_px"] > 50
    assert c["geom_err_px_median"] < 2.0 and c["geom_err_px_p95"] < 4.0, c
    assert c["geom_err_world_median"] < 0.1
    assert c["hole_rate"] < 0.25 and c["spurious_rate"] < 0.25
    assert c["reflector_occluded_px"] == 0 and c["reflector_occluded_unseen_rate"] is None  # convex: NaN
    assert 0.0 < c["flip"] < 0.5 and 0.0 < c["ssim"] <= 1.0
    methods = {r["method"] for r in m["sweep"]}
    assert {"C3RC", "Cycles", "env"} <= methods
    env = next(r for r in m["sweep"] if r["method"] == "env")
    assert env["hole_rate"] == 1.0  # the world only: every reflected object is missing
    cycles = [r for r in m["sweep"] if r["method"] == "Cycles"]
    assert [r["spp"] for r in cycles] == [1, 2, 4]
    assert set(m["goal"]) >= {"geom_err_px_median", "flip", "under_1px", "holds"}
    # every Cycles render had Filter Glossy off; the scene keeps its own value (Blender's default 1)
    assert m["reference"]["filter_glossy"] == 0.0 and m["reference"]["scene_filter_glossy"] == 1.0
    assert bpy.context.scene.cycles.blur_glossy == 1.0
    header = (out / "sweep.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["method", "label", "frame_s", "cold_s"]
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") >= 2 and "EEVEE" in html  # skipped, and said so
    assert sha256(path) == before
    assert not [m.name for m in bpy.data.materials if m.name.startswith("_c3rc_compare")]
    assert "Sphere" in bpy.data.objects and not bpy.data.objects["Sphere"].modifiers


@pytest.mark.gpu
def test_compare_bad_input_exits_2_with_a_clear_message(scene_files, tmp_path, capsys):
    assert cli.run(["compare", str(tmp_path / "nope.blend"), "--out", str(tmp_path)]) == 2
    assert "no such file" in capsys.readouterr().err
    path = str(scene_files["sphere"])
    assert cli.run(["compare", path, "--out", str(tmp_path), "--reflectors", "Teapot"]) == 2
    assert "no object named 'Teapot'" in capsys.readouterr().err
    assert cli.run(["compare", path, "--out", str(tmp_path), "--camera", "Nobody"]) == 2
    assert "no object named 'Nobody'" in capsys.readouterr().err
    assert cli.run(["compare", path, "--out", str(tmp_path), "--samples", "0"]) == 2
    assert "--samples" in capsys.readouterr().err


def test_the_examples_table_states_the_cycles_filter_glossy(tmp_path):
    import json
    import subprocess
    import sys

    from conftest import ROOT

    folders = []
    for name, used in (("a", 0.0), ("b", 0.0)):
        folder = tmp_path / name
        folder.mkdir()
        row = {"method": "C3RC", "label": "scene settings", "flip": 0.1, "frame_s": 0.2}
        ref = {"filter_glossy": used, "scene_filter_glossy": 1.0}
        summary = {"scene": f"{name}.blend", "reference": ref, "sweep": [row]}
        (folder / "metrics.json").write_text(json.dumps(summary))
        folders.append(str(folder))
    out = tmp_path / "COMPARE.md"
    done = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "compare_table.py"), "--out", str(out), *folders],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    text = out.read_text()
    assert "with Filter Glossy 0 (an exact mirror;" in text and "here 1)" in text
    assert text.count("\n| a |") == 1 and text.count("\n| b |") == 1
