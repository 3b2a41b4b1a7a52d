"""``c3rc bench``: the paper's Table 1 and Table 2 reproduced on this machine, plus scaling rows.

Every number in docs/BENCHMARKS.md comes from one run of ``make bench`` (``c3rc bench --markdown
docs/BENCHMARKS.md --json out/bench.json``). Times are medians of ``--repeats`` runs; GPU phases are
measured with a GPU sync (a pixel read-back), so they include the work, not just its submission.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import time
from pathlib import Path

import numpy as np

from ..cli.outputs import OutputSet
from ..core.c3rc import build_c3rcs, weld_vertex_normals
from ..core.culling import cull, expand_pairs
from ..core.frame import sample_valid_ratio
from ..core.kdtree import build_kdtree
from ..core.lod import DEFAULT_LOD_PX
from ..core.projection import project
from ..core.views import look_at, perspective
from . import bench_core

PAPER_SIZES = (10_000, 37_000, 100_000, 147_000, 437_000, 543_000)
# Paper Table 2 (Quadro FX 3400): points -> (scene, total ms, culling ms, projection ms, valid %).
PAPER_TABLE2 = {
    543_000: ("Statue0", 650, 304, 346, 21),
    437_000: ("Dragon0", 588, 273, 315, 20),
    147_000: ("Bunny0", 264, 136, 128, 19),
    100_000: ("Dragon1", 250, 134, 116, 20),
    37_000: ("Bunny1", 121, 63, 58, 19),
    10_000: ("Dinosaur", 48, 25, 23, 19),
}
RESOLUTION = (512, 512)
FOV = np.radians(40.0)


def machine(gpu: bool) -> dict:
    """What ran the benchmark: CPU, cores, memory, Python, numpy, bpy and the GPU renderer."""
    info = {
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "cpu": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
    }
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                info["cpu"] = line.split(":", 1)[1].strip()
                break
        mem = Path("/proc/meminfo").read_text().split()
        info["memory_gib"] = round(int(mem[mem.index("MemTotal:") + 1]) / 2**20, 1)
    except (OSError, ValueError):
        pass
    if gpu:
        import bpy

        from ..gpu.init import ensure_gpu

        g = ensure_gpu()
        info["bpy"] = bpy.app.version_string
        info["gpu"] = f"{g.renderer} ({g.version})"
    return info


def _median(values: list[float]) -> float:
    return float(np.median(values))


def bench_projection(scene: dict, pairs: int = 200_000, repeats: int = 3) -> list[dict]:
    """Projections per second of the numpy core, float32 and float64, on teapot + bunny candidates."""
    tv, tf = scene["reflector"]
    _, tn = weld_vertex_normals(tv, tf)
    pts = scene["points"]
    tree = build_kdtree(pts)
    rows = []
    for dt in (np.float32, np.float64):
        cams = build_c3rcs(tv.astype(dt), tf, scene["eye"].astype(dt), tn.astype(dt))
        res = cull(tree, cams.v, cams.d)
        ci, pi = expand_pairs(res, tree)
        ci, world = ci[:pairs], pts[tree.order][pi[:pairs]].astype(dt)
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            r = project(cams, ci, world)
            times.append(time.perf_counter() - t0)
        rows.append(
            {
                "dtype": np.dtype(dt).name,
                "pairs": int(len(ci)),
                "ms": round(1000 * _median(times), 1),
                "pairs_per_s": round(len(ci) / _median(times)),
                "valid_fraction": round(float(np.mean(r.count > 0)), 3),
            }
        )
    return rows


def _frame_inputs(
    scene: dict, points: np.ndarray, reflector: tuple | None = None, normals: np.ndarray | None = None
) -> object:
    """The bench's frame; with the points' ``normals`` (N, 3) their back faces are culled, as in a
    Blender scene (view_inputs)."""
    from ..core.frame import FrameInputs, Reflector, Source

    tv, tf = reflector or scene["reflector"]
    _, tn = weld_vertex_normals(tv, tf)
    t0 = time.perf_counter()
    tree = build_kdtree(points.astype(np.float32))
    kd_ms = 1000 * (time.perf_counter() - t0)
    colors = np.tile(np.float32([0.8, 0.7, 0.6, 1.0]), (len(points), 1))
    nrm = None if normals is None else np.asarray(normals, np.float32)[tree.order]
    src = Source("bunny", tree, np.eye(4), points.astype(np.float32)[tree.order], colors, nrm)
    lo, hi = scene["reflector"][0].min(0), scene["reflector"][0].max(0)
    view = look_at(scene["eye"], 0.5 * (lo + hi), (0.0, 1.0, 0.0))
    proj = perspective(FOV, RESOLUTION[0] / RESOLUTION[1], 0.05, 100.0)
    # Keyed as a scene's reflector is (scene_cache.world_key): what depends on its geometry only (its
    # clustered copy, GPU batches) is kept between frames, so a frame costs what the viewport pays.
    key = ("bench reflector", hash((np.asarray(tv).tobytes(), np.asarray(tf).tobytes())))
    inputs = FrameInputs(view, proj, RESOLUTION, [Reflector("teapot", tv, tf, tn, key=key)], [src])
    inputs.cull_backfacing_points = normals is not None
    return inputs, kd_ms


def _render_times(renderer: object, inputs: object, repeats: int) -> dict:
    """Median per-phase times of full frames (planning forced every frame, as after a camera move)."""
    renderer.render(inputs)  # warm-up: shader JIT and uploads
    runs = []
    for _ in range(repeats):
        renderer.forget_plan()  # a moved camera: no candidate reuse
        runs.append(renderer.render(inputs)["stats"].to_dict())
    times = {k: round(_median([r["times_ms"][k] for r in runs]), 1) for k in runs[0]["times_ms"]}
    split = {k: _median([r[k] for r in runs]) for k in ("cpu_ms", "gpu_ms")}
    return {"times": times, "stats": runs[-1], **split}


def _valid_ratio(renderer: object, inputs: object) -> float:
    """Fraction of candidate (camera, point) pairs with a valid projection (paper Table 2): the
    panel's statistic (``core.frame.sample_valid_ratio``, float32 like the GPU) with enough samples
    that its standard error is below 0.2 %."""
    plan, _ = renderer.plan(inputs)
    sources = renderer.frame_sources(inputs)  # the diffuse ones, then the reflectors' own points
    ratio = sample_valid_ratio(
        plan,
        [s.drawable()[0] for s in sources],
        [s.matrix_world for s in sources],
        inputs.eye,
        samples=100_000,
    )
    return 0.0 if ratio is None else ratio


def cycles_frame_ms(scene: dict, points_mesh: tuple, repeats: int = 3, samples: int = 1) -> float:
    """Wall time of a Cycles frame (scene sync included) of the same view, teapot mirror + bunny."""
    _cycles_scene(scene, points_mesh, samples)
    return round(_median([_cycles_render_ms() for _ in range(repeats)]), 1)


def _cycles_render_ms() -> float:
    """One Cycles frame of the open file's scene (scene sync included), ms."""
    import bpy

    t0 = time.perf_counter()
    bpy.ops.render.render()
    return 1000 * (time.perf_counter() - t0)


def _cycles_scene(scene: dict, points_mesh: tuple, samples: int = 1) -> None:
    """A new file with the bench's view in Cycles (teapot mirror + bunny, a sun), its kernels loaded."""
    import bpy
    from mathutils import Matrix

    bpy.ops.wm.read_homefile(use_empty=True)
    sc = bpy.context.scene
    mirror = bpy.data.materials.new("mirror")
    if bpy.app.version < (5, 0, 0):
        mirror.use_nodes = True
    bsdf = mirror.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Metallic"].default_value = 1.0
    bsdf.inputs["Roughness"].default_value = 0.0
    for name, (v, f), mat in (("teapot", scene["reflector"], mirror), ("bunny", points_mesh, None)):
        me = bpy.data.meshes.new(name)
        me.from_pydata(np.asarray(v).tolist(), [], np.asarray(f).tolist())
        me.polygons.foreach_set("use_smooth", [True] * len(me.polygons))
        if mat:
            me.materials.append(mat)
        sc.collection.objects.link(bpy.data.objects.new(name, me))
    cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
    lo, hi = scene["reflector"][0].min(0), scene["reflector"][0].max(0)
    cam.matrix_world = Matrix(np.linalg.inv(look_at(scene["eye"], 0.5 * (lo + hi), (0, 1, 0))).tolist())
    cam.data.angle = float(FOV)
    sc.collection.objects.link(cam)
    sc.camera = cam
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
    sc.collection.objects.link(sun)
    sc.render.engine = "CYCLES"
    sc.cycles.device = "CPU"
    sc.cycles.samples = samples
    sc.cycles.use_denoising = False
    sc.cycles.use_adaptive_sampling = False
    sc.render.resolution_x, sc.render.resolution_y = RESOLUTION
    sc.render.resolution_percentage = 100
    bpy.ops.render.render()  # warm-up: kernel load


# C3RC frames a turn, back to back as a camera move draws them in the viewport: the first after a
# Cycles frame meets caches Cycles emptied (measured: 10-20 % slower than the next ones).
C3RC_FRAMES_A_TURN = 3


def bench_head_to_head(data_dir: str | None, pairs: int) -> dict:
    """The 37k-point teapot + bunny frame (default paths, after a camera move) against Cycles 1 spp of
    the same view, in turns: ``pairs`` times a Cycles frame and then C3RC_FRAMES_A_TURN C3RC ones, the
    median of those taken. Both meet the same load, which on this shared machine swings by 2-3x between
    minutes, so the ratio of each pair is the reading; its median and range are reported."""
    from ..gpu.renderer import ReflectionRenderer

    scene = bench_core.bench_scene(data_dir, points=COMPARE_PATHS_AT)
    inputs, _ = _frame_inputs(scene, scene["points"])
    inputs.lod_px = DEFAULT_LOD_PX
    _cycles_scene(scene, scene["diffuse"])
    r = ReflectionRenderer(budget_mb=2048)
    try:
        r.render(inputs)  # warm-up: shader JIT and uploads
        rows = []
        for _ in range(pairs):
            cycles_ms = _cycles_render_ms()
            frames = []
            for _ in range(C3RC_FRAMES_A_TURN):
                r.forget_plan()  # a moved camera: no candidate reuse
                frames.append(r.render(inputs)["stats"])
            s = sorted(frames, key=lambda f: f.times_ms["total"])[len(frames) // 2]  # the median frame
            total = s.times_ms["total"]
            rows.append(
                {
                    "cycles_1spp_ms": round(cycles_ms, 1),
                    "total_ms": round(total, 1),
                    "cpu_ms": round(s.cpu_ms, 1),
                    "gpu_ms": round(s.gpu_ms, 1),
                    "ratio": round(total / cycles_ms, 3),
                }
            )
    finally:
        r.free()
    ratios = [x["ratio"] for x in rows]
    return {
        "points": COMPARE_PATHS_AT,
        "forward_path": s.forward_path,
        "cull_path": s.cull_path,
        "pairs": rows,
        "median_ratio": round(_median(ratios), 3),
        "min_ratio": min(ratios),
        "max_ratio": max(ratios),
        "median_cpu_ms": round(_median([x["cpu_ms"] for x in rows]), 1),
    }


COMPARE_PATHS_AT = 37_000  # points: the Table 2 row measured with both forward paths


def bench_render(data_dir: str | None, sizes: tuple[int, ...], repeats: int, cycles: bool) -> list[dict]:
    """Table 2: whole C3RC frames at 512x512 for the paper's point counts, teapot reflector."""
    from ..gpu.compute_forward import supported
    from ..gpu.renderer import ReflectionRenderer

    rows = []
    for n in sizes:
        scene = bench_core.bench_scene(data_dir, points=n)
        inputs, kd_ms = _frame_inputs(scene, scene["points"])
        cycles_ms = cycles_frame_ms(scene, scene["diffuse"]) if cycles else None
        # Every size on both forward paths with level of detail (the default) and on the vertex path
        # without it (the paper's method); the compute path without it at 37k points too.
        # Culling on the GPU where it runs compute (the default), and at 37k points in numpy too.
        runs = [("compute", DEFAULT_LOD_PX, "auto")] if supported() else []
        runs += [("vertex", DEFAULT_LOD_PX, "auto"), ("vertex", None, "auto")]
        if supported() and n == COMPARE_PATHS_AT:
            runs += [
                ("compute", None, "auto"),
                ("compute", DEFAULT_LOD_PX, "numpy"),
                ("vertex", DEFAULT_LOD_PX, "numpy"),
            ]
        for path, lod_px, cull_path in runs:
            inputs.lod_px = lod_px
            r = ReflectionRenderer(budget_mb=2048, forward_path=path, cull_path=cull_path)
            m = _render_times(r, inputs, repeats)
            t, st = m["times"], m["stats"]
            paper = PAPER_TABLE2.get(n, ("", None, None, None, None))
            rows.append(
                {
                    "scene": f"teapot + {scene['labels'].split(', ')[-1]}",
                    "paper_scene": paper[0],
                    "points": int(n),
                    "forward_path": st["forward_path"],
                    "cull_path": st["cull_path"],
                    "default_cull": cull_path == "auto",
                    "lod": lod_px is not None,
                    "reflector_triangles": int(len(scene["reflector"][1])),
                    "cameras": st["cameras"],
                    "kdtree_ms": round(kd_ms, 1),
                    "construction_ms": t["construction"],
                    "culling_ms": t["culling"],
                    "projection_ms": t["projection_raster"],
                    "composite_ms": t["composite"],
                    "total_ms": t["total"],
                    "cpu_ms": round(m["cpu_ms"], 1),
                    "gpu_ms": round(m["gpu_ms"], 1),
                    "candidate_pairs": st["candidate_pairs"],
                    "candidate_points": st["candidate_points"],
                    "representatives": st["representatives"],
                    "represented_points": st["represented_points"],
                    "multi_cameras": st["multi_cameras"],
                    "mirror_points": st["mirror_points"],  # the teapot in its own reflection (vertex path)
                    "second_hits": st["second_hits"],  # ... traced instead (compute path)
                    "valid_ratio": round(_valid_ratio(r, inputs), 3),
                    "cycles_1spp_ms": cycles_ms,
                    "paper_total_ms": paper[1],
                    "paper_culling_ms": paper[2],
                    "paper_projection_ms": paper[3],
                    "paper_valid_percent": paper[4],
                }
            )
            r.free()
    return rows


MOVES = ("camera", "mirror", "diffuse object")  # what moves between the frames of bench_moves


def _turn_about(centre: np.ndarray, angle: float) -> np.ndarray:
    """(4, 4) a turn by ``angle`` about the y axis through ``centre``."""
    c, s = np.cos(angle), np.sin(angle)
    m = np.eye(4)
    m[:3, :3] = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
    m[:3, 3] = np.asarray(centre) - m[:3, :3] @ np.asarray(centre)
    return m


def bench_moves(data_dir: str | None, repeats: int) -> list[dict]:
    """Frames of the 37k-point teapot + bunny while one thing moves a little each frame: the camera
    (orbiting), the mirror (turning about its centre) or the diffuse object (sliding), on the default
    paths, the bunny also an occluder. What each frame uploads: mesh batches built, reflector meshes
    sent to the construction, mirror hierarchies built (a rigid move should upload a matrix only)."""
    from dataclasses import replace

    from ..core.frame import Occluder, reflector_occluder
    from ..gpu.renderer import ReflectionRenderer

    scene = bench_core.bench_scene(data_dir, points=37_000)
    inputs, _ = _frame_inputs(scene, scene["points"])
    inputs.lod_px = DEFAULT_LOD_PX
    base, bunny = inputs.reflectors[0], inputs.sources[0]
    bv, bf = scene["diffuse"]
    centre = 0.5 * (base.vertices.min(0) + base.vertices.max(0))
    view = np.asarray(inputs.view_matrix, np.float64)
    rows = []
    for what in MOVES:
        r = ReflectionRenderer(budget_mb=2048)
        times, cpu, gpu_ms, uploads = [], [], [], 0
        hierarchy = stats = None
        for k in range(repeats + 2):  # two frames to warm up (shaders; the horizon bounds), then timed
            step = 0.01 * k
            turn = _turn_about(centre, step if what == "mirror" else 0.0)
            mirror = replace(
                base,
                vertices=base.vertices @ turn[:3, :3].T + turn[:3, 3],
                normals=base.normals @ turn[:3, :3].T,
                key=(base.key, k if what == "mirror" else 0),
                shape_key=base.key,
                pose=turn,
            )
            slide = np.eye(4)
            slide[0, 3] = step if what == "diffuse object" else 0.0
            inputs.reflectors = [mirror]
            bunny.matrix_world = slide  # the same source: its points stay on the GPU
            inputs.occluders = [
                Occluder(bv, bf, "bunny", slide),
                reflector_occluder(mirror),
            ]
            orbit = _turn_about(centre, step if what == "camera" else 0.0)  # the camera about the mirror
            inputs.view_matrix = view @ np.linalg.inv(orbit)
            before = r.batch_builds + r._constructor.uploads
            stats = r.render(inputs)["stats"]
            built = r._mirror_mesh[1] if r._mirror_mesh is not None else None
            if k >= 2:
                times.append(stats.times_ms["total"])
                cpu.append(stats.cpu_ms)
                gpu_ms.append(stats.gpu_ms)
                uploads += r.batch_builds + r._constructor.uploads - before + (built is not hierarchy)
            hierarchy = built
        r.free()
        rows.append(
            {
                "moving": what,
                "total_ms": round(_median(times), 1),
                "cpu_ms": round(_median(cpu), 1),
                "gpu_ms": round(_median(gpu_ms), 1),
                "uploads_per_frame": round(uploads / repeats, 2),
                "second_hits_skipped": stats.second_hits_skipped,
            }
        )
    return rows


def _paths() -> list[str]:
    from ..gpu.compute_forward import supported

    return ["compute", "vertex"] if supported() else ["vertex"]


def bench_reflector_scaling(data_dir: str | None, segments: tuple[int, ...], repeats: int) -> list[dict]:
    """Frame time against reflector triangle count: UV-sphere mirrors in place of the teapot, 37k
    points, each forward path."""
    from ..gpu.renderer import ReflectionRenderer
    from .shapes import uv_sphere

    scene = bench_core.bench_scene(data_dir, points=37_000)
    lo, hi = scene["reflector"][0].min(0), scene["reflector"][0].max(0)
    rows = []
    for seg in segments:
        sv, sf = uv_sphere(0.5 * float(np.min(hi - lo)), seg, seg // 2, center=tuple(0.5 * (lo + hi)))
        inputs, _ = _frame_inputs(scene, scene["points"], reflector=(sv, sf))
        for path in _paths():
            r = ReflectionRenderer(budget_mb=2048, forward_path=path)
            rows.append({"reflector_triangles": int(len(sf)), **_scaling_row(r, inputs, repeats)})
            r.free()
    return rows


def bench_point_scaling(data_dir: str | None, sizes: tuple[int, ...], repeats: int) -> list[dict]:
    """Frame time against point count beyond Table 2 (the teapot reflector), with level of detail,
    each forward path."""
    from ..gpu.renderer import ReflectionRenderer

    rows = []
    for n in sizes:
        scene = bench_core.bench_scene(data_dir, points=n)
        inputs, kd_ms = _frame_inputs(scene, scene["points"])
        inputs.lod_px = DEFAULT_LOD_PX
        for path in _paths():
            r = ReflectionRenderer(budget_mb=4096, forward_path=path)
            rows.append({"points": int(n), "kdtree_ms": round(kd_ms, 1), **_scaling_row(r, inputs, repeats)})
            r.free()
    return rows


def _scaling_row(renderer: object, inputs: object, repeats: int) -> dict:
    m = _render_times(renderer, inputs, repeats)
    t, st = m["times"], m["stats"]
    return {
        "forward_path": st["forward_path"],
        "cameras": st["cameras"],
        "coarse_reflectors": st["coarse_reflectors"],
        "candidate_pairs": st["candidate_pairs"],
        "candidate_points": st["candidate_points"],
        "construction_ms": t["construction"],
        "culling_ms": t["culling"],
        "projection_ms": t["projection_raster"],
        "total_ms": t["total"],
        "cpu_ms": round(m["cpu_ms"], 1),
        "gpu_ms": round(m["gpu_ms"], 1),
    }


#: The columns both scaling tables share (``_scaling_row``).
SCALING_COLUMNS = [
    ("candidate pairs", "candidate_pairs"),
    ("construction ms", "construction_ms"),
    ("culling ms", "culling_ms"),
    ("projection + raster ms", "projection_ms"),
    ("total ms", "total_ms"),
    ("CPU ms", "cpu_ms"),
    ("GPU ms", "gpu_ms"),
]


def _table(rows: list[dict], cols: list[tuple[str, str]]) -> str:
    head = "| " + " | ".join(h for h, _ in cols) + " |\n|" + "---:|" * len(cols) + "\n"
    body = "".join("| " + " | ".join(_fmt(r.get(k)) for _, k in cols) + " |\n" for r in rows)
    return head + body


def _fmt(x: object) -> str:
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return f"{x:.3g}" if abs(x) < 1 else f"{x:,.1f}"
    if isinstance(x, int):
        return f"{x:,}"
    return str(x)


def markdown(result: dict) -> str:
    m = result["machine"]
    out = [
        "# Benchmarks",
        "",
        "Regenerate with `make bench`, which runs",
        "`c3rc bench --markdown docs/BENCHMARKS.md --json out/bench.json`.",
        "Medians of repeated runs; GPU phases include a GPU sync. Paper figures: 3.4 GHz Pentium 4 with a",
        f"Quadro FX 3400 (2006-7), 4,000-triangle teapot. Meshes: {result.get('scene_labels', '')}.",
        "",
        "## Machine",
        "",
        *[f"- {k}: {v}" for k, v in m.items()],
        "",
        "## kd-tree construction (paper Table 1)",
        "",
        _table(
            result["kdtree"],
            [
                ("points", "points"),
                ("ms", "ms"),
                ("paper ms", "paper_ms"),
                ("avg depth", "depth_avg"),
                ("paper depth", "paper_depth"),
                ("points a leaf", "points_per_leaf"),
                ("paper points a leaf", "paper_points_per_leaf"),
                ("faster than paper", "faster_than_paper"),
            ],
        ),  # fmt: skip
        "Average depth counts each leaf once (root = 0). Our leaves hold fewer points than the paper's:",
        "midpoint splits stop at 64 points or fewer, so a leaf averages about 20.",
        "",
        "## Projection in numpy",
        "",
        _table(
            result["projection"],
            [("dtype", "dtype"), ("pairs", "pairs"), ("ms", "ms"), ("pairs/s", "pairs_per_s")],
        ),  # fmt: skip
        "## Culling, teapot + bunny at 37k points (backward phase)",
        "",
        _table(
            result["culling"],
            [
                ("leaf size", "leaf_size"),
                ("cameras", "cameras"),
                ("cull ms", "cull_ms"),
                ("leaf pairs", "leaf_pairs"),
                ("candidate pairs", "candidate_pairs"),
                ("valid fraction", "valid_fraction"),
                ("lost", "lost"),
                ("with exact test: ms", "exact_cull_ms"),
                ("valid fraction", "exact_valid_fraction"),
            ],
        ),  # fmt: skip
        "Targets: 40 % valid or more at the default leaf size (64) and under 60 ms (the paper: 63 ms, 19 %).",
        "`lost` counts valid projections missing from the candidates on a brute-force subset (must be 0).",
        "",
    ]
    if result.get("rows"):
        out += [
            f"## Whole frames at {RESOLUTION[0]}x{RESOLUTION[1]} (paper Table 2)",
            "",
            _table(
                result["rows"],
                [
                    ("points", "points"),
                    ("forward path", "forward_path"),
                    ("culling on", "cull_path"),
                    ("LOD", "lod"),
                    ("paper scene", "paper_scene"),
                    ("triangles", "reflector_triangles"),
                    ("cameras", "cameras"),
                    ("construction ms", "construction_ms"),
                    ("culling ms", "culling_ms"),
                    ("projection + raster ms", "projection_ms"),
                    ("composite ms", "composite_ms"),
                    ("total ms", "total_ms"),
                    ("CPU ms", "cpu_ms"),
                    ("GPU ms", "gpu_ms"),
                    ("points projected", "candidate_points"),
                    ("representatives", "representatives"),
                    ("valid ratio", "valid_ratio"),
                    ("Cycles 1 spp ms", "cycles_1spp_ms"),
                    ("paper total", "paper_total_ms"),
                    ("paper culling", "paper_culling_ms"),
                    ("paper projection", "paper_projection_ms"),
                    ("paper valid %", "paper_valid_percent"),
                ],
            ),  # fmt: skip
            "Projection + raster runs on Mesa llvmpipe (software OpenGL on the CPU cores above); the total",
            "is construction + culling + upload + projection + raster + composite. Cycles: CPU, 1 sample, no",
            "denoiser, scene sync included. The issue's target for teapot + bunny at 37k points is a whole",
            "frame under 150 ms here (the paper: 121 ms on its GPU). The rows are measured with both",
            "forward paths: `compute` (compute shaders with elliptical splats sized by the projection's",
            "magnification; the default on Blender 5.0+) and `vertex` (fixed splats; Blender 4.5).",
            "`LOD`: level of detail (the default, `core/lod.py`): a kd-tree node whose error bound through a",
            f"camera is under {DEFAULT_LOD_PX:g} px is drawn as one representative splat; without it every",
            "point is drawn (the paper's method). `points projected` counts (camera, point) pairs drawn, a",
            "representative once. `culling on`: the backward phase in compute shaders (`gpu`, the default",
            "where the forward phase is `compute`; `gpu/cull.py`: each camera's bounds, hull planes and",
            "level-of-detail bounds in one dispatch, then a dispatch a tree level) or in numpy",
            "(`core/culling.py`, the reference). `CPU ms` / `GPU ms`: the total split into Python and",
            "numpy, and time inside draws, dispatches and read-backs (llvmpipe runs them on the same cores).",
            "",
            *_lod_summary(result["rows"]),
            *_head_to_head_section(result.get("head_to_head")),
            "## Scaling with reflector triangles (UV-sphere mirror, 37k points)",
            "",
            _table(
                result["reflector_scaling"],
                [
                    ("triangles", "reflector_triangles"),
                    ("forward path", "forward_path"),
                    ("cameras", "cameras"),
                    ("coarse", "coarse_reflectors"),
                    *SCALING_COLUMNS,
                ],
            ),  # fmt: skip
            "`coarse`: 1 where the mirror's cameras were built on its clustered copy (its triangles are",
            "smaller than a camera needs on screen; `core/reflector_lod.py`).",
            "",
        ]
        if result.get("moves"):
            out += [
                "## Frames while something moves (teapot + bunny, 37k points)",
                "",
                _table(
                    result["moves"],
                    [
                        ("moving", "moving"),
                        ("total ms", "total_ms"),
                        ("CPU ms", "cpu_ms"),
                        ("GPU ms", "gpu_ms"),
                        ("uploads a frame", "uploads_per_frame"),
                        ("second-hit rays skipped", "second_hits_skipped"),
                    ],
                ),  # fmt: skip
                "Each frame moves one thing a little: the camera orbits the mirror, the mirror turns",
                "about its centre (a rigid move: its shape key stays) or the bunny slides (its matrix",
                "changes). The bunny is an occluder too. `uploads a frame`: mesh batches built (keyed",
                "geometry: the composite's, the depth's, the second hits' surface), reflector meshes sent",
                "to the construction and mirror hierarchies built. A turning mirror keeps them all (its",
                "batches move by their matrices; what its shape decides: construction mesh, hierarchy,",
                "horizon bounds, convexity).",
                "",
            ]
        if result.get("point_scaling"):
            out += [
                "## Scaling with points (teapot reflector, level of detail)",
                "",
                _table(
                    result["point_scaling"],
                    [
                        ("points", "points"),
                        ("forward path", "forward_path"),
                        ("kd-tree ms", "kdtree_ms"),
                        SCALING_COLUMNS[0],
                        ("points projected", "candidate_points"),
                        *SCALING_COLUMNS[1:],
                    ],
                ),  # fmt: skip
                "The kd-tree is built once per object (preprocessing), not per frame.",
                "",
            ]
    out += _compare_section()
    return "\n".join(out) + "\n"


COMPARE_MD = Path(__file__).resolve().parents[2] / "docs" / "COMPARE.md"


def _compare_section() -> list[str]:
    """The examples against Cycles (FLIP, geometry, self-reflection), from the last ``make
    compare-examples`` (docs/COMPARE.md), so this page carries the error beside the time."""
    if not COMPARE_MD.is_file():
        return []
    lines = COMPARE_MD.read_text().splitlines()
    table = [line for line in lines if line.startswith("|")]
    if not table:
        return []
    # The Cycles settings those figures depend on (Filter Glossy), as COMPARE.md states them.
    settings = [line for line in lines if line.startswith("Every Cycles render")]
    return [
        "",
        "## Against Cycles, every example (from docs/COMPARE.md, `make compare-examples`)",
        "",
        "FLIP inside the reflector mask against a converged Cycles reference, under the scene's view",
        "transform, in that run (its machine and times: docs/COMPARE.md).",
        *settings,
        "",
        *table,
    ]


def _lod_summary(rows: list[dict]) -> list[str]:
    """Lines with the largest row's total against the 37k row's and against Cycles, per path and LOD."""
    out = []
    for path in ("vertex", "compute"):
        for lod in (True, False):
            sel = {
                r["points"]: r
                for r in rows
                if r["forward_path"] == path and r["lod"] == lod and r.get("default_cull", True)
            }
            big = max(sel) if sel else None
            if COMPARE_PATHS_AT not in sel or big is None or big == COMPARE_PATHS_AT:
                continue
            a, b = sel[COMPARE_PATHS_AT], sel[big]
            vs = f"; Cycles 1 spp {b['cycles_1spp_ms']:,.0f} ms" if b.get("cycles_1spp_ms") else ""
            out.append(
                f"- {path}, LOD {'on' if lod else 'off'}: {big:,} points {b['total_ms']:,.0f} ms = "
                f"{b['total_ms'] / a['total_ms']:.2f}x the {COMPARE_PATHS_AT:,}-point frame{vs}"
            )
    return out + ([""] if out else [])


def _head_to_head_section(h: dict | None) -> list[str]:
    """The interleaved C3RC / Cycles pairs (bench_head_to_head) as a table and their ratio."""
    if not h:
        return []
    return [
        f"## C3RC against Cycles 1 spp in turns ({h['points']:,} points, {RESOLUTION[0]}x{RESOLUTION[1]})",
        "",
        "The table above measures each row apart; here a Cycles frame and then",
        f"{C3RC_FRAMES_A_TURN} C3RC frames back to back ({h['forward_path']} path, culling on",
        f"{h['cull_path']}, each after a camera move; their median is the row's) take turns",
        f"{len(h['pairs'])} times, so both meet the same load. The issue's bar: C3RC's total no",
        "slower than Cycles' (ratio <= 1; the goal 0.5).",
        "",
        _table(
            [{**p, "ratio": f"{p['ratio']:.2f}"} for p in h["pairs"]],  # two decimals: 1.04 is not 1.0
            [
                ("Cycles 1 spp ms", "cycles_1spp_ms"),
                ("C3RC total ms", "total_ms"),
                ("CPU ms", "cpu_ms"),
                ("GPU ms", "gpu_ms"),
                ("C3RC / Cycles", "ratio"),
            ],
        ),  # fmt: skip
        f"- C3RC / Cycles 1 spp: median {h['median_ratio']:.2f} (pairs {h['min_ratio']:.2f} to "
        f"{h['max_ratio']:.2f}); C3RC's CPU ms: median {h['median_cpu_ms']:.1f} (the bar: 5)",
        "",
    ]


def main(args: argparse.Namespace) -> int:
    data = args.data or bench_core.DEFAULT_DATA_DIR
    sizes = (10_000, 37_000) if args.quick else PAPER_SIZES
    gpu = not args.no_gpu
    outs = OutputSet()  # checked before minutes of benchmarks, written together after them
    outs.add(args.json, "--json")
    outs.add(args.markdown, "--markdown")
    result: dict = {"machine": machine(gpu)}
    scene = bench_core.bench_scene(data, points=37_000)
    result["scene_labels"] = scene["labels"]
    print("kd-tree ...", flush=True)
    result["kdtree"] = bench_core.bench_kdtree(sizes, repeats=args.repeats, data_dir=data)
    print("projection ...", flush=True)
    result["projection"] = bench_projection(scene, pairs=50_000 if args.quick else 200_000)
    print("culling ...", flush=True)
    result["culling"] = bench_core.bench_culling(
        data, leaf_sizes=(64,) if args.quick else (16, 32, 64, 128, 256), repeats=args.repeats,
        with_exact=not args.quick,
    )  # fmt: skip
    if gpu:
        print("rendering ...", flush=True)
        # Table 2 rows: the keys the issue names (scene, points, reflector_triangles, kdtree_ms, ...).
        result["rows"] = bench_render(data, sizes, args.repeats, cycles=True)
        print("head to head ...", flush=True)
        result["head_to_head"] = bench_head_to_head(
            data, max(args.repeats, 3) if args.quick else 2 * args.repeats + 1
        )
        print("reflector scaling ...", flush=True)
        segs = (16, 32) if args.quick else (16, 32, 64, 128, 256, 448)  # 448: 200k triangles
        result["reflector_scaling"] = bench_reflector_scaling(data, segs, args.repeats)
        print("moves ...", flush=True)
        result["moves"] = bench_moves(data, args.repeats)
        if not args.quick:
            print("point scaling ...", flush=True)
            result["point_scaling"] = bench_point_scaling(data, (1_000_000, 2_000_000), args.repeats)
    text = markdown(result)
    with outs:
        if args.json:
            outs.write_json(args.json, result)
        if args.markdown:
            outs.write_text(args.markdown, text)
    print(text)
    return 0
