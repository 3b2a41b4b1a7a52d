"""``c3rc bench --quick`` runs end to end and writes the rows and the Markdown the docs are made of."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.gpu, pytest.mark.slow, pytest.mark.cycles]
C3RC = str(Path(sys.executable).with_name("c3rc"))
ROW_KEYS = {"scene", "points", "reflector_triangles", "kdtree_ms", "culling_ms", "projection_ms", "total_ms",
            "valid_ratio", "cycles_1spp_ms", "forward_path"}  # fmt: skip


def test_quick_bench_writes_table_rows(tmp_path, gpu_info):
    out, md = tmp_path / "bench.json", tmp_path / "BENCH.md"
    # An empty data folder: the generated stand-in meshes, the same on every clone (the benchmark
    # data may be absent).
    no_meshes = tmp_path / "no-meshes"
    no_meshes.mkdir()
    done = subprocess.run(
        [C3RC, "bench", "--quick", "--repeats", "1", "--json", str(out), "--markdown", str(md),
         "--data", str(no_meshes)],
        capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads(out.read_text())
    assert result["machine"]["cores"] >= 1 and result["machine"]["gpu"]  # the machine is described
    assert "procedural" in result["scene_labels"]  # the stand-ins, not the benchmark meshes
    rows = result["rows"]
    # Every size on both forward paths with level of detail (the compute path where Blender has it: 5.0
    # and newer) and on the vertex path without it; the compute path without it at 37k too.
    import bpy

    compute = bpy.app.version >= (5, 0, 0)
    runs = [(10_000, "compute", True)] * compute + [(10_000, "vertex", True), (10_000, "vertex", False)]
    runs += [(37_000, "compute", True)] * compute + [(37_000, "vertex", True), (37_000, "vertex", False)]
    runs += [(37_000, "compute", False)] * compute
    # ...and at 37k both paths with numpy culling, where the default culls on the GPU.
    runs += [(37_000, "compute", True), (37_000, "vertex", True)] * compute
    assert [(r["points"], r["forward_path"], r["lod"]) for r in rows] == runs
    assert [r["cull_path"] for r in rows] == ["gpu" if compute else "numpy"] * (len(runs) - 2 * compute) + [
        "numpy"
    ] * (2 * compute)
    by = {(r["points"], r["forward_path"], r["lod"]): r for r in rows if r["default_cull"]}
    for n, path, lod in runs:
        if lod:  # representatives stand for many points: fewer (camera, point) pairs are projected
            off = by[(n, "vertex", False)]  # both paths draw the same plan
            assert by[(n, path, True)]["candidate_points"] < off["candidate_points"]
            assert by[(n, path, True)]["representatives"] > 0 and off["representatives"] == 0
    assert "x the 37,000-point frame" not in md.read_text()  # no larger size in a quick run
    for r in rows:
        assert ROW_KEYS <= set(r)
        assert r["total_ms"] > 0 and r["cycles_1spp_ms"] > 0 and 0 < r["valid_ratio"] <= 1
        assert r["total_ms"] >= r["culling_ms"] and r["total_ms"] >= r["projection_ms"]
        assert r["cpu_ms"] > 0 and r["gpu_ms"] > 0 and r["cpu_ms"] + r["gpu_ms"] <= 1.5 * r["total_ms"]
    # The 37k frame and Cycles in turns: each pair's ratio is its own C3RC total over its Cycles frame.
    h2h = result["head_to_head"]
    assert len(h2h["pairs"]) == 3 and h2h["points"] == 37_000
    for p in h2h["pairs"]:
        assert p["total_ms"] > 0 and p["cycles_1spp_ms"] > 0 and p["cpu_ms"] > 0
        assert p["ratio"] == pytest.approx(p["total_ms"] / p["cycles_1spp_ms"], rel=0.01)
    assert h2h["min_ratio"] <= h2h["median_ratio"] <= h2h["max_ratio"]
    assert "## C3RC against Cycles 1 spp in turns" in md.read_text()
    scaling = result["reflector_scaling"]  # each size on each forward path
    assert [r["forward_path"] for r in scaling] == (["compute", "vertex"] if compute else ["vertex"]) * 2
    assert all(r["cpu_ms"] > 0 and r["gpu_ms"] > 0 for r in scaling)
    assert all(k["faster_than_paper"] is not None for k in result["kdtree"])
    # A move uploads matrices, not meshes: none for the camera, the bunny or the turning mirror (its
    # batches move with it); its horizon bounds stay (rays skipped).
    moves = {r["moving"]: r for r in result["moves"]}
    assert list(moves) == ["camera", "mirror", "diffuse object"]
    assert all(m["uploads_per_frame"] == 0 for m in moves.values()), moves
    if compute:
        assert moves["mirror"]["second_hits_skipped"] > 0
    assert "## Frames while something moves" in md.read_text()
    text = md.read_text()
    assert "paper Table 1" in text and "paper Table 2" in text and "## Machine" in text


def test_the_comparison_section_carries_the_tables_rows_and_cycles_settings(tmp_path, monkeypatch):
    from c3rc_reflections.addon.dev import bench

    page = tmp_path / "COMPARE.md"
    monkeypatch.setattr(bench, "COMPARE_MD", page)
    assert bench._compare_section() == []  # no page yet: no section
    settings = "Every Cycles render (reference and 1 spp) with Filter Glossy 0."
    page.write_text(f"# t\n\n{settings}\n\n| a |\n|---:|\n| 1 |\n")
    section = bench._compare_section()
    assert settings in section
    assert section[-3:] == ["| a |", "|---:|", "| 1 |"]
    page.write_text("# t\n\nno table\n")
    assert bench._compare_section() == []
