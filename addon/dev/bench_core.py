"""Benchmarks of the sampling / kd-tree / culling core (not tests): each returns rows of plain dicts.

Run ``python -m c3rc_reflections.addon.dev.bench_core [data_dir]`` to print them. The reference meshes
(teapot, Stanford bunny) are read from ``data_dir`` when present; otherwise a procedural mesh stands in
and the rows say so (``mesh`` column). Times are wall-clock medians on the machine that runs them.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable

import numpy as np

from ..core.culling import cull, expand_pairs, t_max_for_box
from ..core.kdtree import DEFAULT_LEAF_SIZE, build_kdtree
from ..core.sampling import sample_mesh
from .obj import read_obj, weld_by_position
from .shapes import teapot_like

__all__ = ["bench_kdtree", "bench_culling", "procedural_mesh", "DEFAULT_DATA_DIR", "PAPER_TABLE1"]

DEFAULT_DATA_DIR = os.path.join(
    os.path.dirname(os.path.realpath(__file__)), "..", "..", "..", "shared", "data"
)
#: Paper Table 1 (3.4 GHz Pentium 4): points -> (construction ms, average depth, points a leaf).
PAPER_TABLE1 = {
    10_000: (6.0, 3.4, 123),
    37_000: (25.0, 4.7, 121),
    100_000: (95.0, 5.7, 122),
    147_000: (190.0, 6.1, 121),
    437_000: (533.0, 7.2, 121),
    543_000: (577.0, 7.4, 122),
}


def _median_ms(fn: Callable[[], object], repeats: int) -> tuple[float, object]:
    times = []
    out = None
    for _ in range(max(int(repeats), 1)):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times)), out


def procedural_mesh(n_u: int = 160, n_v: int = 80) -> tuple[np.ndarray, np.ndarray]:
    """A bumpy closed sphere (unit radius, radial bumps) as a stand-in diffuse mesh: (V, 3), (F, 3)."""
    theta = np.linspace(0, np.pi, n_v + 1)[1:-1]
    phi = np.linspace(0, 2 * np.pi, n_u, endpoint=False)
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    r = 1.0 + 0.15 * np.sin(5 * ph) * np.sin(4 * th) ** 2
    ring = np.stack([r * np.sin(th) * np.cos(ph), r * np.cos(th), r * np.sin(th) * np.sin(ph)], -1)
    verts = np.concatenate([[[0.0, 1.0, 0.0]], ring.reshape(-1, 3), [[0.0, -1.0, 0.0]]])
    idx = 1 + np.arange((n_v - 1) * n_u).reshape(n_v - 1, n_u)
    nxt = np.roll(idx, -1, axis=1)
    quads_a = np.stack([idx[:-1], idx[1:], nxt[1:]], -1).reshape(-1, 3)
    quads_b = np.stack([idx[:-1], nxt[1:], nxt[:-1]], -1).reshape(-1, 3)
    top = np.stack([np.zeros(n_u, dtype=np.int64), idx[0], nxt[0]], -1)
    bottom = np.stack([np.full(n_u, len(verts) - 1), nxt[-1], idx[-1]], -1)
    faces = np.concatenate([top, quads_a, quads_b, bottom]).astype(np.int64)
    return verts, faces


def _load(data_dir: str | None, name: str) -> tuple[np.ndarray, np.ndarray] | None:
    if data_dir is None:
        return None
    path = os.path.join(data_dir, name)
    return read_obj(path) if os.path.isfile(path) else None


def bench_kdtree(
    sizes: tuple[int, ...] = (10_000, 37_000, 100_000, 147_000, 437_000, 543_000),
    repeats: int = 5,
    data_dir: str | None = DEFAULT_DATA_DIR,
    leaf_size: int = DEFAULT_LEAF_SIZE,
) -> list[dict]:
    """Time :func:`build_kdtree` on the bunny sampled to ``sizes`` points (median of ``repeats``).

    Rows: points, mesh, leaf_size, ms (median), paper_ms, depth_avg, depth_avg_points, paper_depth,
    points_per_leaf, paper_points_per_leaf, max_depth, nodes, leaves, faster_than_paper.
    """
    mesh = _load(data_dir, "stanford-bunny.obj")
    name = "stanford-bunny.obj"
    if mesh is None:
        mesh, name = procedural_mesh(), "procedural bumpy sphere"
    rows = []
    for n in sizes:
        pts = sample_mesh(*mesh, count=int(n), seed=1).positions
        ms, tree = _median_ms(lambda pts=pts: build_kdtree(pts, leaf_size=leaf_size), repeats)
        paper = PAPER_TABLE1.get(int(n), (float("nan"),) * 3)
        rows.append(
            {
                "points": int(n),
                "mesh": name,
                "leaf_size": leaf_size,
                "ms": round(ms, 2),
                "paper_ms": paper[0],
                "depth_avg": round(tree.depth_avg, 2),
                "depth_avg_points": round(tree.depth_avg_points, 2),
                "paper_depth": paper[1],
                "points_per_leaf": round(tree.points_per_leaf_avg, 1),
                "paper_points_per_leaf": paper[2],
                "max_depth": tree.max_depth,
                "nodes": tree.n_nodes,
                "leaves": int(len(tree.leaves)),
                "faster_than_paper": bool(ms < paper[0]) if np.isfinite(paper[0]) else None,
            }
        )
    return rows


def area_weighted_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit vertex normals, the sum of the incident faces' area-weighted normals: (V, 3) float64."""
    p = vertices[faces]
    fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])  # length = twice the area
    acc = np.zeros((len(vertices), 3))
    for k in range(3):
        np.add.at(acc, faces[:, k], fn)
    length = np.linalg.norm(acc, axis=1, keepdims=True)
    return acc / np.where(length > 0, length, 1.0)


def _reflector_cameras(verts: np.ndarray, faces: np.ndarray, eye: np.ndarray):
    """Cameras of the front-facing teapot triangles: the other helper's build_c3rcs when importable."""
    try:
        from ..core.c3rc import build_c3rcs  # optional: written in parallel

        cams = build_c3rcs(verts, faces, eye)
        return cams, np.asarray(cams.v), np.asarray(cams.d), "c3rc.build_c3rcs"
    except ImportError:
        pass
    nrm = area_weighted_normals(verts, faces)
    p = verts[faces]
    fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    front = np.einsum("fj,fj->f", fn, eye - p[:, 0]) > 0
    v = p[front]
    i = eye - v
    i /= np.linalg.norm(i, axis=2, keepdims=True)
    n = nrm[faces[front]]
    d = 2 * np.einsum("fkj,fkj->fk", i, n)[..., None] * n - i
    return None, v, d, "bench (area-weighted normals)"


def bench_scene(data_dir: str | None = DEFAULT_DATA_DIR, points: int = 37_000, seed: int = 1) -> dict:
    """The teapot + bunny scene: welded teapot reflector, bunny scaled to a third of the teapot's size
    beside it, and an eye in front. Returns a dict of arrays (reflector and placed diffuse meshes, sampled
    points and their normals, eye) and labels (procedural stand-ins if absent). The teapot is y-up, as in
    the OBJ file."""
    teapot = _load(data_dir, "teapot.obj")
    bunny = _load(data_dir, "stanford-bunny.obj")
    labels = []
    if teapot is None:
        tv, tf = teapot_like()
        tv = tv[:, [0, 2, 1]] * [1.0, 1.0, -1.0] * 1.5 + [0.0, 1.2, 0.0]  # y up, as the OBJ
        labels.append("procedural teapot-like reflector")
    else:
        diag = float(np.linalg.norm(np.ptp(teapot[0], axis=0)))
        tv, tf = weld_by_position(teapot[0], teapot[1], 1e-6 * diag)
        labels.append("teapot.obj welded")
    if bunny is None:
        bunny = procedural_mesh()
        labels.append("procedural diffuse")
    else:
        labels.append("stanford-bunny.obj")
    bv, bf = bunny
    t_lo, t_hi = tv.min(axis=0), tv.max(axis=0)
    b_lo, b_hi = bv.min(axis=0), bv.max(axis=0)
    scale = (np.linalg.norm(t_hi - t_lo) / 3.0) / np.linalg.norm(b_hi - b_lo)
    # Bunny on the ground (y = teapot bottom), in front of and to the left of the teapot.
    place = np.array([t_lo[0] * 0.5, t_lo[1], t_hi[2] + 0.6 * (t_hi[2] - t_lo[2]) * 0.5])
    bv = (bv - [0.5 * (b_lo[0] + b_hi[0]), b_lo[1], 0.5 * (b_lo[2] + b_hi[2])]) * scale + place
    sampled = sample_mesh(bv, bf, count=int(points), seed=seed)
    pts = sampled.positions.astype(np.float64)
    centre = 0.5 * (t_lo + t_hi)
    eye = centre + np.array([0.6, 0.5, 1.0]) * 2.2 * np.linalg.norm(t_hi - t_lo)
    return {
        "reflector": (tv, tf),
        "diffuse": (bv, bf),
        "points": pts,
        "normals": sampled.normals.astype(np.float64),  # the face normals at the points
        "eye": eye,
        "labels": ", ".join(labels),
    }


def bench_culling(
    data_dir: str | None = DEFAULT_DATA_DIR,
    points: int = 37_000,
    leaf_sizes: tuple[int, ...] = (16, 32, 64, 128, 256),
    repeats: int = 5,
    check_points: int = 1500,
    with_exact: bool = True,
) -> list[dict]:
    """Culling on the teapot + bunny scene for several leaf sizes.

    Rows: leaf_size, cameras, build_ms, cull_ms (median, includes the hull planes), leaf_pairs,
    candidate_pairs (camera, point), candidate_points (distinct points), valid_pairs, valid_fraction,
    lost (valid projections of ``check_points`` random points missing from the candidates; must be 0),
    exact_* (the same after the other helper's exact box / view-volume test, when ``with_exact`` and
    importable), camera_source, valid_source. Validity needs the projection module; without it the
    valid columns are None.
    """
    scene = bench_scene(data_dir, points)
    tv, tf = scene["reflector"]
    pts = scene["points"]
    cams, v, d, cam_src = _reflector_cameras(tv, tf, scene["eye"])
    try:
        from ..core.projection import project, project_all  # optional: written in parallel
    except ImportError:
        project = project_all = None
    have_proj = project is not None and cams is not None
    try:
        from ..core.volume import box_intersects_view_volume  # optional: written in parallel
    except ImportError:
        box_intersects_view_volume = None
    # A brute-force reference on a subset: every valid projection must survive the culling.
    ref = None
    if have_proj and check_points:
        sub = np.random.default_rng(0).choice(len(pts), size=min(check_points, len(pts)), replace=False)
        ref = (sub, project_all(cams, pts[sub]).valid.any(axis=2))  # (cams, sub) bool
    rows = []
    for ls in leaf_sizes:
        build_ms, tree = _median_ms(lambda ls=ls: build_kdtree(pts, leaf_size=ls), repeats)
        cull_ms, res = _median_ms(lambda tree=tree: cull(tree, v, d), repeats)
        ci, pi = expand_pairs(res, tree)
        row = {
            "leaf_size": ls,
            "cameras": int(len(v)),
            "points": int(len(pts)),
            "build_ms": round(build_ms, 2),
            "cull_ms": round(cull_ms, 2),
            "leaf_pairs": len(res),
            "candidate_pairs": int(len(ci)),
            "candidate_points": int(len(np.unique(pi))),
            "valid_pairs": None,
            "valid_fraction": None,
            "lost": None,
            "exact_cull_ms": None,
            "exact_candidate_pairs": None,
            "exact_valid_fraction": None,
            "exact_lost": None,
            "camera_source": cam_src,
            "valid_source": "projection.project" if have_proj else "missing (no projection module)",
            "scene": scene["labels"],
        }
        if have_proj:
            ok = np.zeros(len(ci), dtype=bool)
            ordered = pts[tree.order]
            for s in range(0, len(ci), 1 << 18):  # memory chunks
                ok[s : s + (1 << 18)] = project(
                    cams, ci[s : s + (1 << 18)], ordered[pi[s : s + (1 << 18)]]
                ).valid.any(axis=1)
            if with_exact and box_intersects_view_volume is not None:
                # The other helper's exact box / view-volume test on the surviving leaves.
                t_cam = t_max_for_box(v, d, tree.node_lo[0], tree.node_hi[0])

                def exact(
                    c: np.ndarray, lo: np.ndarray, hi: np.ndarray, t_cam: np.ndarray = t_cam
                ) -> np.ndarray:
                    return box_intersects_view_volume(cams, c, lo, hi, t_cam[c])

                ex_ms, ex = _median_ms(
                    lambda tree=tree: cull(tree, v, d, exact_test=exact), max(repeats // 2, 1)
                )
                eci, epi = expand_pairs(ex, tree)
                keep = np.isin(ci * len(pts) + pi, eci * len(pts) + epi)  # candidates the exact test kept
                row["exact_cull_ms"] = round(ex_ms, 2)
                row["exact_candidate_pairs"] = int(len(eci))
                row["exact_valid_fraction"] = round(float(ok[keep].sum() / max(len(eci), 1)), 4)
                row["exact_lost"] = int(np.count_nonzero(ok & ~keep))
            row["valid_pairs"] = int(ok.sum())
            row["valid_fraction"] = round(float(ok.mean()) if len(ok) else 0.0, 4)
            if ref is not None:
                sub, vis = ref
                rank = np.empty(len(pts), dtype=np.int64)
                rank[tree.order] = np.arange(len(pts))  # input index -> reordered index
                cand = np.zeros((len(v), len(pts)), dtype=bool) if len(v) * len(pts) <= 2e8 else None
                if cand is not None:
                    cand[ci, pi] = True
                    row["lost"] = int(np.count_nonzero(vis & ~cand[:, rank[sub]]))
        rows.append(row)
    return rows


def _print_rows(rows: list[dict]) -> None:
    if not rows:
        return
    keys = list(rows[0])
    print("\t".join(keys))
    for r in rows:
        print("\t".join(str(r[k]) for k in keys))


if __name__ == "__main__":
    data = sys.argv[1] if len(sys.argv) > 1 else DEFAULT_DATA_DIR
    _print_rows(bench_kdtree(data_dir=data))
    _print_rows(bench_culling(data_dir=data))
