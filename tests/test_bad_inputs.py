"""Hostile input, table-driven: every case exits with a clear message (or renders right), never a
traceback, and leaves the input files and earlier outputs byte for byte as they were."""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from c3rc_reflections.addon.cli import main as cli
from c3rc_reflections.addon.cli.png import read_png
from c3rc_reflections.addon.dev import console
from conftest import ROOT

pytestmark = pytest.mark.gpu
RES = ["--resolution", "32x32"]


def _build(folder: Path) -> dict[str, Path]:
    """Small scenes, each saved once for the module (built in this process, then the file is reset)."""
    import bpy

    sys.path.insert(0, str(ROOT / "examples"))
    import scenes

    from c3rc_reflections.addon.dev import shapes
    from c3rc_reflections.addon.ui import properties

    files: dict[str, Path] = {}

    def save(name: str) -> None:
        files[name] = folder / f"{name}.blend"
        bpy.ops.wm.save_as_mainfile(filepath=str(files[name]), copy=True)

    def flip(name: str, every: int = 1) -> None:
        import bmesh

        mesh = bpy.data.objects[name].data
        bm = bmesh.new()
        bm.from_mesh(mesh)
        bmesh.ops.reverse_faces(bm, faces=[f for i, f in enumerate(bm.faces) if i % every == 0])
        bm.to_mesh(mesh)
        bm.free()
        mesh.update()

    with properties.registered():
        scenes.planar_mirror()
        save("base")
        flip("Mirror")
        save("flipped_plane")

        scenes.planar_mirror()
        bpy.data.objects["Mirror"].data.materials[0] = scenes._material("Matte", (0.5, 0.5, 0.5))
        bpy.data.objects["Mirror"].c3rc.role = "REFLECTOR"
        gv, gf = shapes.box((0.3, 0.3, 0.3))
        scenes._mesh("Ghost", gv, gf, scenes._material("Red", (0.9, 0.1, 0.1)), False, loc=(1.2, 0.0, 0.4))
        bpy.data.objects["Ghost"].c3rc.role = "IGNORE"
        bpy.context.scene.c3rc.density = 400.0
        bpy.context.scene.c3rc.multiple_projections = False
        save("roles")

        scenes.planar_mirror()
        box = bpy.data.objects["Box"]
        for i in range(7):  # 8 boxes at the most points an object may get: 768 MiB, over the 512 MiB budget
            copy = box.copy()
            copy.location.x += 0.1 * (i + 1)
            bpy.context.scene.collection.objects.link(copy)
        bpy.context.scene.c3rc.density = 1e9
        save("over_budget")

        scenes.intersecting_sphere()
        save("sphere")
        flip("Sphere", every=3)  # inconsistent: Blender's vertex normals then average both ways
        save("sphere_partly_flipped")
        flip("Sphere", every=3)
        flip("Sphere")
        save("sphere_flipped")
        cam = bpy.data.objects["Camera"]
        cam.location = (0.0, 0.0, 0.2)
        save("inside")

        scenes.planar_mirror()
        bpy.data.objects["Camera"].data.type = "PANO"
        save("pano")

        scenes.planar_mirror()
        mesh = bpy.data.objects["Box"].data
        mesh.vertices[0].co = (float("nan"), 0.0, 0.0)
        save("nan")

        scenes.planar_mirror()
        for obj in bpy.context.scene.objects:
            obj.location.x += 1e7
        save("far")

        scenes.planar_mirror()  # the box only as a collection instance, beside the mirror's centre
        box = bpy.data.objects["Box"]
        coll = bpy.data.collections.new("Props")
        bpy.context.scene.collection.objects.unlink(box)
        coll.objects.link(box)
        box.location = (0.0, 0.0, 0.0)
        inst = bpy.data.objects.new("PropsInstance", None)
        inst.instance_type = "COLLECTION"
        inst.instance_collection = coll
        inst.location = (0.0, 0.0, 0.8)
        bpy.context.scene.collection.objects.link(inst)
        save("instance")

        scenes.planar_mirror()  # the box hidden, shown by geometry nodes: one instance on one point
        box = bpy.data.objects["Box"]
        box.hide_set(True)
        box.hide_render = True
        box.location = (0.0, 0.0, 0.0)
        holder = scenes._mesh(
            "Scatter",
            np.zeros((0, 3)),
            np.zeros((0, 3), int),
            scenes._material("Matte", (0.5, 0.5, 0.5)),
            False,
        )
        holder.location = (0.0, 0.0, 0.8)
        mod = holder.modifiers.new("Scatter", "NODES")
        mod.node_group = _instance_nodes(bpy, box)
        save("gn_instance")
    bpy.ops.wm.read_homefile(app_template="")
    return files


def _instance_nodes(bpy: object, obj: object) -> object:
    """A node tree putting one instance of ``obj`` (as an object instance) on one point at the origin."""
    ng = bpy.data.node_groups.new("Scatter", "GeometryNodeTree")
    ng.interface.new_socket(name="Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    out = ng.nodes.new("NodeGroupOutput")
    points = ng.nodes.new("GeometryNodePoints")
    info = ng.nodes.new("GeometryNodeObjectInfo")
    info.inputs["Object"].default_value = obj
    info.inputs["As Instance"].default_value = True
    place = ng.nodes.new("GeometryNodeInstanceOnPoints")
    ng.links.new(points.outputs[0], place.inputs["Points"])
    ng.links.new(info.outputs["Geometry"], place.inputs["Instance"])
    ng.links.new(place.outputs["Instances"], out.inputs[0])
    return ng


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory, gpu_info: object) -> dict[str, Path]:
    return _build(tmp_path_factory.mktemp("bad_inputs"))


def _hashes(folder: Path) -> dict[str, str]:
    return {
        p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir()) if p.is_file()
    }


def _read_only_folder(tmp_path: Path) -> Path:
    """A folder this process cannot create files in: chmod for a user; root ignores that, so /proc."""
    if os.geteuid() == 0:
        return Path("/proc/self")
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o555)
    return ro


def _render(scene: Path, *extra: str) -> int:
    return cli.run(["render", str(scene), *RES, *extra])


# (id, argv with {blend} {other} {dir} {prev} placeholders, scene, message)
REFUSED = [
    ("out_is_input", ["--out", "{blend}"], "base", "--out {blend} is the input file"),
    ("stats_is_input", ["--out", "{dir}/x.png", "--stats", "{blend}"], "base", "is the input file"),
    ("aov_is_input", ["--aov", "position", "--aov-out", "{blend}"], "base", "is the input file"),
    ("out_is_stats", ["--out", "{dir}/x.png", "--stats", "{dir}/x.png"], "base", "are the same file"),
    ("out_is_folder", ["--out", "{dir}"], "base", "is a folder"),
    ("out_under_file", ["--out", "{prev}/x.png"], "base", "is not a folder"),
    ("out_read_only_dir", ["--out", "{ro}/x.png"], "base", "is not writable"),
    ("stats_read_only_dir", ["--out", "{prev}", "--stats", "{ro}/s.json"], "base", "is not writable"),
    ("aov_without_out", ["--aov", "position"], "base", "needs --aov-out"),
    ("resolution_word", ["--resolution", "big"], "base", "--resolution must look like"),
    ("resolution_zero", ["--resolution", "0x32"], "base", "outside 1..16384"),
    ("resolution_huge", ["--resolution", "99999x32"], "base", "outside 1..16384"),
    ("targets_too_large", ["--resolution", "16384x16384"], "base", "of GPU memory for its render targets"),
    ("missing_file", [], "missing", "no such file"),
    ("not_blend", [], "text", "is not a .blend file"),
    ("unknown_reflector", ["--reflectors", "Nope"], "base", "no object named 'Nope'"),
    ("unknown_diffuse", ["--diffuse", "Nope"], "base", "no object named 'Nope'"),
    ("light_as_reflector", ["--reflectors", "Sun"], "base", "not a mesh"),
    ("camera_missing", ["--camera", "Nope"], "base", "no object named 'Nope'"),
    ("camera_is_mesh", ["--camera", "Box"], "base", "not a camera"),
    ("two_roles", ["--reflectors", "Mirror", "--diffuse", "Mirror,Box"], "base", "cannot reflect itself"),
    ("reflector_as_diffuse", ["--diffuse", "Mirror,Box"], "base", "a reflector (role or material)"),
    ("panoramic", [], "pano", "camera 'Camera' is panoramic"),
    ("nan_vertex", [], "nan", "'Box' has 1 vertices that are not finite"),
    ("inside_reflector", [], "inside", "is inside the closed reflector 'Sphere'"),
    ("over_budget_file", [], "over_budget", "over the 512 MiB budget"),
    (
        "ignored_only_diffuse",
        ["--reflectors", "Mirror", "--diffuse", "Ghost,Mirror"],
        "roles",
        "cannot reflect",
    ),
]


@pytest.mark.parametrize("case, extra, scene, message", REFUSED, ids=[c[0] for c in REFUSED])
def test_refused_with_a_message_and_nothing_changes(
    files: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture, case, extra, scene, message
) -> None:
    work = tmp_path / "work"
    work.mkdir()
    blend = work / "scene.blend"
    if scene in files:
        blend.write_bytes(files[scene].read_bytes())
    elif scene == "text":
        blend = work / "scene.txt"
        blend.write_text("not a scene\n")
    else:
        blend = work / "missing.blend"
    prev = work / "prev.png"  # an earlier output: must survive every refusal
    prev.write_bytes(b"earlier output")
    ro = _read_only_folder(tmp_path)
    before = _hashes(work)
    subs = {"blend": str(blend), "dir": str(work), "prev": str(prev), "ro": str(ro)}
    argv = [a.format(**subs) for a in extra]
    if "--out" not in argv:
        argv += ["--out", str(prev)]
    t0 = time.perf_counter()
    try:
        code = _render(blend, *argv)
    finally:
        if ro.is_relative_to(tmp_path):
            os.chmod(ro, 0o755)
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    line = [x for x in err.splitlines() if x.startswith("c3rc render: error:")]
    assert len(line) == 1 and message.format(**subs) in line[0], err
    assert _hashes(work) == before  # the input and the earlier output unchanged, no temporaries left
    if case == "over_budget_file":
        assert time.perf_counter() - t0 < 20  # refused before sampling a billion points


def test_failed_write_keeps_every_earlier_output(files, tmp_path, monkeypatch, capsys) -> None:
    """A full disk while writing the statistics: neither the PNG nor the JSON is replaced."""
    png, stats = tmp_path / "r.png", tmp_path / "s.json"
    png.write_bytes(b"old png")
    stats.write_text("old stats")
    real = Path.write_text

    def full_disk(self, text, *args, **kwargs):
        if self.name.startswith(".s.json."):  # the temporary of --stats
            self.write_bytes(text[:10].encode())
            raise OSError(28, "No space left on device")  # what a write on a full disk raises
        return real(self, text, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", full_disk)
    code = _render(files["base"], "--out", str(png), "--stats", str(stats))
    err = capsys.readouterr().err
    assert code == 2 and "No space left on device" in err and "Traceback" not in err
    assert png.read_bytes() == b"old png" and stats.read_text() == "old stats"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.png", "s.json"]  # no temporaries left


def test_a_half_written_png_never_replaces_the_old_one(files, tmp_path, monkeypatch, capsys) -> None:
    from c3rc_reflections.addon.cli import render

    png = tmp_path / "r.png"
    png.write_bytes(b"old png")

    def half(path, image):
        Path(path).write_bytes(b"\x89PNG half")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(render, "write_png", half)
    assert _render(files["base"], "--out", str(png)) == 2
    assert png.read_bytes() == b"old png"
    assert [p.name for p in tmp_path.iterdir()] == ["r.png"]
    assert "No space left" in capsys.readouterr().err


def test_good_render_replaces_outputs_atomically(files, tmp_path) -> None:
    png, stats, aov = tmp_path / "r.png", tmp_path / "s.json", tmp_path / "p.npy"
    png.write_bytes(b"old")
    assert _render(files["base"], "--out", str(png), "--stats", str(stats), "--aov", "position",
                   "--aov-out", str(aov)) == 0  # fmt: skip
    assert read_png(png).shape == (32, 32, 4)
    assert json.loads(stats.read_text())["cameras"] > 0
    assert np.load(aov).shape == (32, 32, 3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.npy", "r.png", "s.json"]


def _stats(scene: Path, tmp: Path, *extra: str) -> dict:
    out = tmp / f"{scene.stem}.json"
    assert _render(scene, "--out", str(tmp / f"{scene.stem}.png"), "--stats", str(out), *extra) == 0
    return json.loads(out.read_text())


def test_saved_roles_and_settings_count_in_render(files, tmp_path, blank_file) -> None:
    """A matte plane with the Reflector role is the reflector; Ignore is left out; the saved density and
    the multiple-projection switch apply (the add-on itself is not registered here)."""
    import bpy

    from c3rc_reflections.addon.blender.scene_cache import point_count
    from c3rc_reflections.addon.blender.scene_data import read_mesh
    from c3rc_reflections.addon.ui import properties

    assert not hasattr(bpy.types.Object, "c3rc")
    s = _stats(files["roles"], tmp_path)
    assert s["reflectors"] == ["Mirror"] and s["diffuse"] == ["Box"]  # Ghost is ignored
    assert s["multi_cameras"] == 0
    with properties.registered():
        bpy.ops.wm.open_mainfile(filepath=str(files["roles"]))
        box = read_mesh(bpy.data.objects["Box"], bpy.context.evaluated_depsgraph_get())
        assert s["points"] == point_count(box, 400.0)
    assert not hasattr(bpy.types.Object, "c3rc")  # registered for the command only


def test_saved_roles_count_in_compare_views(files, blank_file) -> None:
    from c3rc_reflections.addon.cli.render import open_scene
    from c3rc_reflections.addon.dev.compare.pipeline import resolve_view
    from c3rc_reflections.addon.ui import properties

    with properties.registered():
        open_scene(str(files["roles"]))
        view = resolve_view(None, None, None, "32x32")
    assert [o.name for o in view.reflectors] == ["Mirror"] and [o.name for o in view.diffuse] == ["Box"]


@pytest.mark.parametrize(
    "good, flipped",
    [("base", "flipped_plane"), ("sphere", "sphere_flipped"), ("sphere", "sphere_partly_flipped")],
)
def test_flipped_normals_reflect_like_the_correct_mesh(files, tmp_path, good, flipped) -> None:
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    pa, pb = tmp_path / "a.npy", tmp_path / "b.npy"
    for scene, png, aov in ((files[good], a, pa), (files[flipped], b, pb)):
        argv = ["render", str(scene), "--resolution", "128x128", "--out", str(png)]
        assert cli.run([*argv, "--aov", "position", "--aov-out", str(aov)]) == 0
    shown_a, shown_b = np.isfinite(np.load(pa)[..., 0]), np.isfinite(np.load(pb)[..., 0])
    assert shown_a.sum() > 10
    both = shown_a & shown_b
    diff = np.abs(np.load(pa)[both] - np.load(pb)[both]).max(axis=1)
    img = np.abs(read_png(a).astype(int) - read_png(b).astype(int)).max(axis=-1)
    # The flipped plane's triangles are wound the other way round, so a few ties between neighbouring
    # points go the other way; the reflected geometry is the same (all-backfacing made no camera at all).
    assert (shown_a ^ shown_b).sum() <= 0.03 * shown_a.sum()
    # The shown point moves by under a sample spacing (0.02 here, about 0.6 px): the box's top is
    # parallel to the mirror, so its stratified points tie in push-back depth and the winner (vertex
    # path) or the weighted mean (compute path) follows the cameras' rounding (0.015 and 0.007 measured).
    assert np.median(diff) < 0.02 and np.percentile(diff, 90) < 0.08
    assert np.percentile(img, 99) <= 8


@pytest.mark.parametrize("scene, parent", [("instance", "PropsInstance"), ("gn_instance", "Scatter")])
def test_instances_are_reflected(files, tmp_path, scene, parent) -> None:
    s = _stats(files[scene], tmp_path, "--aov", "position", "--aov-out", str(tmp_path / "p.npy"))
    assert s["diffuse"] == [f"Box (instance 1 in {parent})"]
    p = np.load(tmp_path / "p.npy")
    shown = np.isfinite(p[..., 0])
    assert shown.sum() > 10
    # The box drawn at the instance's place (centre (0, 0, 0.8)), not at its own origin.
    assert np.all(np.abs(p[shown] - [0, 0, 0.8]).max(axis=1) <= 0.4 + 1e-3)


def test_far_from_the_origin_renders_like_near_it(files, tmp_path, capsys) -> None:
    """Everything moved by 1e7: no traceback (the valid-ratio statistic) and the same reflection (the frame
    is drawn relative to the eye; in scene coordinates float32 kept about 1 in 7 of the reflected pixels)."""
    masks = []
    for name in ("base", "far"):
        aov = tmp_path / f"{name}.npy"
        argv = ["render", str(files[name]), "--resolution", "64x64", "--out", str(tmp_path / f"{name}.png")]
        code = cli.run(
            [*argv, "--aov", "position", "--aov-out", str(aov), "--stats", str(tmp_path / "s.json")]
        )
        err = capsys.readouterr().err
        assert code == 0 and "Traceback" not in err, err
        masks.append(np.isfinite(np.load(aov)[..., 0]))
        if name == "far":
            p = np.load(aov)[masks[-1]]
            assert np.all(np.abs(p[:, 0] - 1e7) <= 0.4 + 2.0)  # the box's x, within float32's 1-unit steps
    near, far = masks
    assert near.sum() > 100 and (near ^ far).sum() <= 0.02 * near.sum()


def test_stability_json_into_a_read_only_folder_is_refused_at_once(tmp_path, capsys) -> None:
    ro = _read_only_folder(tmp_path)
    try:
        t0 = time.perf_counter()
        code = console.run(["stability", "--json", str(ro / "s.json"), "--pairs", "4000"])
    finally:
        if ro.is_relative_to(tmp_path):
            os.chmod(ro, 0o755)
    err = capsys.readouterr().err
    assert code == 2 and "is not writable" in err and "Traceback" not in err
    assert time.perf_counter() - t0 < 5  # before the run (tens of seconds), not after it
    assert not (ro / "s.json").exists()


def test_compare_out_that_is_a_file_is_refused(files, tmp_path, capsys) -> None:
    f = tmp_path / "report"
    f.write_text("keep")
    assert console.run(["compare", str(files["base"]), "--out", str(f), "--quick"]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    assert f.read_text() == "keep"


def test_nan_vertices_in_operators_give_a_message(files, addon, capsys) -> None:
    import bpy

    bpy.ops.wm.open_mainfile(filepath=str(files["nan"]))
    box = bpy.data.objects["Box"]
    for o in bpy.context.scene.objects:
        o.select_set(o is box)
    bpy.context.view_layer.objects.active = box
    for role in ("DIFFUSE", "REFLECTOR"):
        with pytest.raises(RuntimeError, match="'Box' has 1 vertices that are not finite"):
            bpy.ops.c3rc.add_selection(role=role)
    with pytest.raises(RuntimeError, match="'Box' has 1 vertices that are not finite"):
        bpy.ops.c3rc.resample()
    assert box.c3rc.role == "AUTO"  # nothing changed


def test_instances_share_one_sampling(files, blank_file) -> None:
    """Two instances of one mesh: sampled once, drawn twice with their own matrices, one GPU copy."""
    import bpy

    from c3rc_reflections.addon.blender.scene_cache import SceneCache
    from c3rc_reflections.addon.blender.view_inputs import frame_inputs_for_camera
    from c3rc_reflections.addon.ui import properties

    with properties.registered():
        bpy.ops.wm.open_mainfile(filepath=str(files["instance"]))
        second = bpy.data.objects["PropsInstance"].copy()
        second.location = (1.0, 0.5, 0.8)
        bpy.context.scene.collection.objects.link(second)
        scene, cache = bpy.context.scene, SceneCache()
        inputs = frame_inputs_for_camera(scene, scene.camera, (32, 32), None, None, cache)
    assert len(inputs.sources) == 2 and cache.rebuilds == 1
    a, b = inputs.sources
    assert a.key == b.key and a.tree is b.tree
    assert np.allclose(b.matrix_world[:3, 3] - a.matrix_world[:3, 3], [1.0, 0.5, 0.0])


def test_raising_the_density_is_checked_before_sampling(files, blank_file, monkeypatch) -> None:
    """The viewport's path (build_inputs): a density over the budget is refused with nothing sampled."""
    import bpy

    from c3rc_reflections.addon.blender import prefs
    from c3rc_reflections.addon.blender.scene_cache import SceneCache
    from c3rc_reflections.addon.blender.view_inputs import frame_inputs_for_camera
    from c3rc_reflections.addon.core.budget import BudgetError
    from c3rc_reflections.addon.ui import properties

    monkeypatch.setattr(prefs, "current", lambda context=None: prefs.Prefs(gpu_budget_mb=8.0))
    with properties.registered():
        bpy.ops.wm.open_mainfile(filepath=str(files["base"]))
        scene, cache = bpy.context.scene, SceneCache()
        frame_inputs_for_camera(scene, scene.camera, (32, 32), None, None, cache)
        assert cache.rebuilds == 1
        scene.c3rc.density = 1e6  # 2 M points on the box: 92 MiB
        t0 = time.perf_counter()
        with pytest.raises(BudgetError, match="'Box' 2,000,000 points.*over the 8 MiB budget"):
            frame_inputs_for_camera(scene, scene.camera, (32, 32), None, None, cache)
        assert time.perf_counter() - t0 < 2 and cache.rebuilds == 1  # nothing was sampled
