"""Stability report of C3RC projection over the stiff cases, and the sphere-mirror accuracy table.

``run_stability`` builds random (camera, point) pairs per stiff case, each point from a known
(a, b, t) with a, b, c >= 1e-3 (strictly inside) and t >= 0, and measures how often projection
fails to recover it, in float32 and float64, against the float32 rounding floor.

Recovery rule (per dtype, the same for the solve and its floor): some valid slot has
max |bary - bary0| <= TOL and |t - t0| <= TOL (t0 + L), with TOL = 1e-3 for float32 and 1e-8
for float64, validity tested with bary_tol = TOL / 10 and the default t_min_rel.

The bar (checked by :func:`check_bar` and the tests):
  * no NaN or inf in any output, in any case, in either dtype;
  * float64 miss_rate == 0 in every case;
  * float32 miss_rate <= 2 * floor_miss_rate, where floor_miss_rate is the miss rate of the same
    inputs rounded to float32 and then solved in float64; only where the floor is exactly 0 a slack
    of 1 / 1000 (4 pairs in 4000) is allowed.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..core.c3rc import build_c3rcs, make_c3rcs
from ..core.projection import project, project_all
from .oracle import sphere_reflection_points

__all__ = ["TOL", "run_stability", "check_bar", "alhazen_table", "uv_sphere", "format_report"]

TOL = {"float32": 1e-3, "float64": 1e-8}
FLOOR_ZERO_SLACK = 1e-3
MARGIN = 1e-3


def _unit(x: np.ndarray) -> np.ndarray:
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def _rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    q = q * np.sign(np.diagonal(r, axis1=1, axis2=2))[:, None, :]
    det = np.linalg.det(q)
    q[:, :, 2] *= det[:, None]
    return q


def _place(
    rng: np.random.Generator, local: np.ndarray, scale: float = 1.0, offset: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Rotate local-frame triangles (n, 3, 3) randomly; return world v and the rotation."""
    n = local.shape[0]
    R = _rotations(rng, n)
    v = np.einsum("nij,nkj->nki", R, local) * scale + rng.normal(size=(n, 1, 3)) * offset * scale
    return v, R


def _good_local(rng: np.random.Generator, n: int) -> np.ndarray:
    x = rng.uniform(0.2, 0.8, n)
    y = rng.uniform(0.5, 1.0, n)
    z = np.zeros(n)
    return np.stack([np.zeros((n, 3)), np.stack([np.ones(n), z, z], -1), np.stack([x, y, z], -1)], 1)


def _face_normal(v: np.ndarray) -> np.ndarray:
    return _unit(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]))


def _generic_dirs(rng: np.random.Generator, v: np.ndarray, spread: float = 0.3) -> np.ndarray:
    nrm = _face_normal(v)
    return _unit(nrm[:, None, :] + spread * rng.normal(size=v.shape))


def _reflect(i: np.ndarray, n: np.ndarray) -> np.ndarray:
    return i - 2 * np.sum(i * n, -1, keepdims=True) * n


def _bary(rng: np.random.Generator, n: int) -> np.ndarray:
    b = rng.dirichlet([1.0, 1.0, 1.0], size=n)
    return MARGIN + (1 - 3 * MARGIN) * b


def _logu(rng: np.random.Generator, lo: float, hi: float, n: int) -> np.ndarray:
    return 10 ** rng.uniform(np.log10(lo), np.log10(hi), n)


def _case(name: str, rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    """(v, d, bary, t) in float64 for one case; t in scene units."""
    t_rel = _logu(rng, 1e-2, 1e1, n)
    scale = 1.0
    if name == "generic":
        v, _ = _place(rng, _good_local(rng, n))
        d = _generic_dirs(rng, v)
    elif name == "planar_mirror":
        v, _ = _place(rng, _good_local(rng, n))
        nrm = _face_normal(v)
        eye = v.mean(1) + nrm * rng.uniform(2, 10, (n, 1)) + rng.normal(size=(n, 3))
        d = _unit(_reflect(_unit(v - eye[:, None]), nrm[:, None]))
    elif name == "concurrent_apex":
        v, _ = _place(rng, _good_local(rng, n))
        apex = v.mean(1) - _face_normal(v) * _logu(rng, 1e-2, 1.0, n)[:, None]
        d = _unit(v - apex[:, None])
    elif name == "converging":
        v, _ = _place(rng, _good_local(rng, n))
        apex = v.mean(1) + _face_normal(v) * rng.uniform(1, 3, (n, 1))
        d = _unit(apex[:, None] + 0.3 * rng.normal(size=v.shape) - v)
        t_rel = rng.uniform(0, 5, n)
    elif name.startswith("parallel_"):
        spread = 0.0 if name == "parallel_exact" else float(name.split("_")[1])
        v, _ = _place(rng, _good_local(rng, n))
        nrm = _face_normal(v)
        d0 = _unit(nrm + 0.8 * rng.normal(size=(n, 3)))
        d0 = np.where(np.sum(d0 * nrm, -1, keepdims=True) < 0.2, nrm, d0)
        d = _unit(d0[:, None] + spread * rng.normal(size=v.shape))
    elif name.startswith("sliver_"):
        h = float(name.split("_")[1])
        x = rng.uniform(0, 1, n)
        z = np.zeros(n)
        local = np.stack([np.zeros((n, 3)), np.stack([np.ones(n), z, z], -1), np.stack([x, h + z, z], -1)], 1)
        v, _ = _place(rng, local)
        d = _generic_dirs(rng, v)
    elif name == "near_base":
        v, _ = _place(rng, _good_local(rng, n))
        d = _generic_dirs(rng, v)
        t_rel = np.where(rng.uniform(size=n) < 0.25, 0.0, _logu(rng, 1e-9, 1e-3, n))
    elif name == "far_1e4":
        v, _ = _place(rng, _good_local(rng, n))
        d = _generic_dirs(rng, v)
        t_rel = _logu(rng, 1e3, 1e4, n)
    elif name.startswith("grazing_"):
        elev = np.radians(float(name.split("_")[1].removesuffix("deg")))
        v, R = _place(rng, _good_local(rng, n))
        nrm = _face_normal(v)
        az = rng.uniform(0, 2 * np.pi, n)
        tang = R[:, :, 0] * np.cos(az)[:, None] + R[:, :, 1] * np.sin(az)[:, None]
        tang = _unit(tang - np.sum(tang * nrm, -1, keepdims=True) * nrm)
        view = _unit(np.cos(elev) * tang + np.sin(elev) * nrm)
        eye = v.mean(1) + view * _logu(rng, 10, 100, n)[:, None]
        vn = _unit(nrm[:, None] + 0.2 * elev * rng.normal(size=v.shape))
        d = _unit(_reflect(_unit(v - eye[:, None]), vn))
    elif name.startswith("offset_"):  # a scene far from the world origin
        v, _ = _place(rng, _good_local(rng, n))
        v = v + float(name.split("_")[1]) * _unit(rng.normal(size=(n, 1, 3)))
        d = _generic_dirs(rng, v)
    elif name.startswith("scale_"):
        scale = float(name.split("_")[1])
        v, _ = _place(rng, _good_local(rng, n), scale=scale, offset=3.0)
        d = _generic_dirs(rng, v)
    else:
        raise ValueError(f"unknown stability case {name!r}")
    L = np.max(np.linalg.norm(v - np.roll(v, 1, axis=1), axis=-1), axis=-1)
    return v, d, _bary(rng, n), t_rel * L, L


CASES: tuple[str, ...] = (
    "generic",
    "planar_mirror",
    "concurrent_apex",
    "converging",
    "parallel_1e-2",
    "parallel_1e-4",
    "parallel_1e-6",
    "parallel_1e-8",
    "parallel_exact",
    "sliver_1e-2",
    "sliver_1e-3",
    "sliver_1e-4",
    "sliver_1e-5",
    "sliver_1e-6",
    "near_base",
    "far_1e4",
    "grazing_10deg",
    "grazing_1deg",
    "grazing_0.1deg",
    "scale_1e-4",
    "scale_1e-2",
    "scale_1e2",
    "scale_1e4",
    "offset_1e2",
    "offset_1e4",
    "offset_1e6",
)


def _metrics(
    t: np.ndarray,
    bary: np.ndarray,
    valid: np.ndarray,
    bary0: np.ndarray,
    t0: np.ndarray,
    L: np.ndarray,
    tol: float,
) -> dict:
    """Miss rate and errors of projections (K, 3) slots against the constructed (bary0, t0)."""
    be = np.max(np.abs(bary.astype(np.float64) - bary0[:, None, :]), axis=-1)
    te = np.abs(t.astype(np.float64) - t0[:, None]) / (t0 + L)[:, None]
    hit = valid & (be <= tol) & (te <= tol)
    best = np.where(valid, be, np.inf)
    k = np.argmin(best, axis=1)
    rows = np.arange(len(t))
    found = np.isfinite(best[rows, k])
    return {
        "miss": float(np.mean(~np.any(hit, axis=1))),
        "p99_bary_error": float(np.percentile(np.where(found, be[rows, k], 1.0), 99)),
        "max_t_rel_error": float(np.max(np.where(found, te[rows, k], 0.0))),
        "mean_valid": float(np.mean(valid.sum(axis=1))),
    }


def _nan_count(*arrays: np.ndarray) -> int:
    return sum(int(np.count_nonzero(~np.isfinite(x))) for x in arrays)


def _score(
    v: np.ndarray,
    d: np.ndarray,
    P: np.ndarray,
    bary0: np.ndarray,
    t0: np.ndarray,
    L: np.ndarray,
    dt: np.dtype | type,
    tol: float,
) -> dict:
    cams = make_c3rcs(v.astype(dt), d.astype(dt))
    r = project(cams, np.arange(v.shape[0]), P.astype(dt), bary_tol=tol / 10)
    nan = _nan_count(r.t, r.bary, r.position, cams.coef_a, cams.coef_b)
    return {**_metrics(r.t, r.bary, r.valid, bary0, t0, L, tol), "nan": nan}


def _score_gpu(
    v: np.ndarray, d: np.ndarray, P: np.ndarray, bary0: np.ndarray, t0: np.ndarray, L: np.ndarray, tol: float
) -> dict:
    """The forward phase's GLSL solver (gpu.probe), scored as ``_score`` scores numpy. Each pair is
    moved to its camera's first base vertex in float64 first, as the renderer moves a frame to the
    reflectors (its shaders never see world coordinates far from their origin)."""
    from ..gpu.probe import probe_projection

    o = v[:, :1]
    r = probe_projection(v - o, d, P - o[:, 0])
    return {**_metrics(r.t, r.bary, r.valid, bary0, t0, L, tol), "nan": _nan_count(r.t, r.bary)}


def run_stability(
    n_pairs: int = 4000,
    seed: int = 0,
    dtypes: Sequence[str] = ("float32", "float64"),
    cases: Sequence[str] = CASES,
) -> list[dict]:
    """One row per (case, dtype): see the module docstring for the rule and the bar. dtype "gpu"
    scores the shader's float32 solver (needs Blender's gpu module) against the float32 floor.

    Row keys: case, dtype, pairs, n_cameras (one camera per pair), miss_rate, floor_miss_rate,
    p99_bary_error (of the best valid slot; 1 where none), max_t_rel_error, nan_count, mean_valid
    (valid projections per pair), tol.
    """
    rows = []
    for ci, name in enumerate(cases):  # loop over stability cases, not over pairs
        rng = np.random.default_rng([seed, ci])
        v, d, bary0, t0, L = _case(name, rng, int(n_pairs))
        du = _unit(d)
        P = np.einsum("nj,njx->nx", bary0, v) + t0[:, None] * np.einsum("nj,njx->nx", bary0, du)
        for dts in dtypes:
            if dts == "float64" and name.startswith("offset_"):
                continue  # float64 inputs far out are rounded before any solver runs: no exact answer
            dt = np.dtype("float32" if dts == "gpu" else dts)
            tol = TOL[dt.name]
            if dts == "gpu":
                res = _score_gpu(v, d, P, bary0, t0, L, tol)
            else:
                res = _score(v, d, P, bary0, t0, L, dt, tol)
            if dt == np.float32:
                r64 = lambda x: x.astype(np.float32).astype(np.float64)  # noqa: E731
                floor = _score(r64(v), r64(d), r64(P), bary0, t0, L, np.float64, tol)
            else:
                floor = res
            rows.append(
                {
                    "case": name,
                    "dtype": "gpu-float32" if dts == "gpu" else dt.name,
                    "pairs": int(n_pairs),
                    "n_cameras": int(n_pairs),
                    "miss_rate": res["miss"],
                    "floor_miss_rate": floor["miss"],
                    "p99_bary_error": res["p99_bary_error"],
                    "max_t_rel_error": res["max_t_rel_error"],
                    "nan_count": res["nan"] + floor["nan"],
                    "mean_valid": res["mean_valid"],
                    "tol": tol,
                }
            )
    return rows


def check_bar(rows: Sequence[dict]) -> list[str]:
    """The rows that miss the bar (module docstring), as readable strings; empty when all pass."""
    bad = []
    for r in rows:
        tag = f"{r['case']}/{r['dtype']}"
        if r["nan_count"]:
            bad.append(f"{tag}: {r['nan_count']} NaN/inf")
        if r["dtype"] == "float64" and r["miss_rate"] != 0:
            bad.append(f"{tag}: float64 miss_rate {r['miss_rate']:.4g} != 0")
        if r["dtype"] in ("float32", "gpu-float32"):
            fl = r["floor_miss_rate"]
            limit = 2 * fl + (FLOOR_ZERO_SLACK if fl == 0 else 0.0)
            if r["miss_rate"] > limit:
                bad.append(f"{tag}: float32 miss_rate {r['miss_rate']:.4g} > {limit:.4g} (floor {fl:.4g})")
    return bad


def near_fold_pairs(
    rng: np.random.Generator, n: int, sep_lo: float = 1e-4, sep_hi: float = 1e-3
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(camera, point) pairs next to a fold of the view volume: two valid roots sep_lo..sep_hi L apart.

    Built exactly: at a random s* the conditions f(s*) = f'(s*) = 0 on the sweeping determinant are
    two linear equations in the point, so a double root lies on a line in the sweeping triangle at s*;
    the point of that line nearest the triangle's centroid, moved off it so that f(s*) = -f''(s*)
    sep^2 / 8, has two roots sep apart. Returns (v, d, P, ref_count): float64 cameras and points of
    the pairs whose float64 projection confirms two valid roots in the range, and that count.
    """
    v = rng.normal(size=(n, 3, 3))
    nrm = _face_normal(v)
    apex = v.mean(1) + nrm * rng.uniform(0.5, 2.0, (n, 1))
    d = _unit(apex[:, None] + 0.5 * rng.normal(size=v.shape) - v)
    L = np.max(np.linalg.norm(v - np.roll(v, 1, axis=1), axis=-1), axis=-1)
    r2, r3 = (v[:, 1] - v[:, 0]) / L[:, None], (v[:, 2] - v[:, 0]) / L[:, None]
    d1, D1, D2 = d[:, 0], d[:, 1] - d[:, 0], d[:, 2] - d[:, 0]
    n0, n1, n2 = np.cross(r2, r3), np.cross(r2, D2) + np.cross(D1, r3), np.cross(D1, D2)
    s = rng.uniform(0.2, 3.0, n)[:, None]
    ns, nps = n0 + s * n1 + s**2 * n2, n1 + 2 * s * n2  # n(s*) and n'(s*)
    dot = lambda a, b: np.sum(a * b, -1)  # noqa: E731
    A = np.stack([ns, nps], 1)
    b = np.stack([s[:, 0] * dot(ns, d1), s[:, 0] * dot(nps, d1) + dot(ns, d1)], 1)
    w0 = np.einsum("kij,ki->kj", A, np.linalg.solve(A @ A.transpose(0, 2, 1), b[..., None])[..., 0])
    m = _unit(np.cross(ns, nps))
    centroid = (s * d1 + r2 + s * d[:, 1] + r3 + s * d[:, 2]) / 3
    w = w0 + dot(centroid - w0, m)[:, None] * m
    fpp = 2 * dot(n2, w - s * d1) - 2 * dot(nps, d1)
    sep = np.exp(rng.uniform(np.log(sep_lo), np.log(sep_hi), n))
    w = w + (-fpp * sep**2 / 8 / dot(ns, ns))[:, None] * ns
    P = v[:, 0] + L[:, None] * w
    r = project(make_c3rcs(v, d), np.arange(n), P)
    ts = np.sort(np.where(r.valid, r.t, np.inf), axis=1)
    with np.errstate(invalid="ignore"):  # pairs with fewer than two roots: inf - inf
        gap = (ts[:, 1] - ts[:, 0]) / L
    keep = (r.count >= 2) & (gap >= 0.5 * sep_lo) & (gap <= 2 * sep_hi)
    return v[keep], d[keep], P[keep], r.count[keep]


def uv_sphere(
    segments: int, rings: int, center: ArrayLike = (0.0, 0.0, 0.0), radius: float = 1.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """UV sphere: (vertices (V, 3), faces (F, 3) int64, exact normals (V, 3)), counter-clockwise outward.

    segments >= 3 around the axis (z), rings >= 2 from pole to pole; float64, scene units.
    """
    if segments < 3 or rings < 2:
        raise ValueError("a UV sphere needs segments >= 3 and rings >= 2")
    c = np.asarray(center, dtype=np.float64)
    th = np.pi * np.arange(1, rings) / rings
    ph = 2 * np.pi * np.arange(segments) / segments
    T, PH = np.meshgrid(th, ph, indexing="ij")
    ring = np.stack([np.sin(T) * np.cos(PH), np.sin(T) * np.sin(PH), np.cos(T)], -1).reshape(-1, 3)
    nrm = np.concatenate([[[0, 0, 1.0]], ring, [[0, 0, -1.0]]])
    top, bot = 0, nrm.shape[0] - 1
    j = np.arange(segments)
    jn = (j + 1) % segments
    faces = [np.stack([np.full(segments, top), 1 + j, 1 + jn], -1)]
    r = np.arange(rings - 2)[:, None]
    a = 1 + r * segments + j
    b = 1 + r * segments + jn
    a2 = a + segments
    b2 = b + segments
    faces.append(np.stack([a, a2, b2], -1).reshape(-1, 3))
    faces.append(np.stack([a, b2, b], -1).reshape(-1, 3))
    last = 1 + (rings - 2) * segments
    faces.append(np.stack([last + j, np.full(segments, bot), last + jn], -1))
    f = np.concatenate(faces).astype(np.int64)
    return c + radius * nrm, f, nrm


def _pixels(
    x: np.ndarray, eye: np.ndarray, fwd: np.ndarray, right: np.ndarray, up: np.ndarray, focal: float, res: int
) -> np.ndarray:
    dirs = x - eye
    z = dirs @ fwd
    z = np.where(np.abs(z) > 1e-12, z, 1e-12)  # unused slots may sit at the eye's depth 0
    return np.stack([dirs @ right / z, dirs @ up / z], -1) * focal + 0.5 * res


def alhazen_table(
    tessellations: Sequence[int] = (8, 16, 32, 64),
    resolution: int = 512,
    fov_deg: float = 32.0,
    n_points: int = 200,
    seed: int = 0,
    eye_distance: float = 4.0,
    max_incidence_deg: float = 70.0,
    dtype: str = "float64",
) -> list[dict]:
    """Sphere-mirror accuracy of C3RC projection against the exact Alhazen reflection point.

    A unit sphere at the origin, tessellated as a UV sphere with ``n`` segments and ``n / 2``
    rings (exact vertex normals), is seen from an eye on +z at ``eye_distance`` through a pinhole
    camera aimed at the centre (vertical field of view ``fov_deg``, square ``resolution`` pixels).
    Random points 1.5 to 4 radii from the centre whose exact reflection is visible with an angle
    of incidence below ``max_incidence_deg`` are projected through every camera (brute force);
    the landing position a v1 + b v2 + c v3 of the projection nearest to the exact reflection
    point is compared on screen. Rows: tessellation, triangles, cameras, points, missing (points
    with no valid projection), mean_projections, median_px, p95_px, max_px.
    """
    rng = np.random.default_rng(seed)
    eye = np.array([0.0, 0.0, float(eye_distance)])
    q = rng.normal(size=(8 * n_points, 3))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q = q[q[:, 2] > -0.2]
    pts = q * rng.uniform(1.5, 4.0, (q.shape[0], 1))
    X, ok = sphere_reflection_points(np.zeros(3), 1.0, eye, pts)
    n = np.where(ok[:, None], X, 0.0)
    ie = eye - X
    cosi = np.sum(n * ie, 1) / np.maximum(np.linalg.norm(ie, axis=1), 1e-300)
    ok &= cosi > np.cos(np.radians(max_incidence_deg))
    pts, X = pts[ok][:n_points], X[ok][:n_points]
    fwd = -eye / np.linalg.norm(eye)
    right = np.array([1.0, 0.0, 0.0])
    up = np.cross(right, fwd)
    focal = 0.5 * resolution / np.tan(np.radians(fov_deg) / 2)
    truth = _pixels(X, eye, fwd, right, up, focal, resolution)
    rows = []
    for nseg in tessellations:  # loop over report rows
        vtx, faces, nrm = uv_sphere(int(nseg), max(2, int(nseg) // 2))
        cams = build_c3rcs(vtx, faces, eye, nrm, dtype=dtype)
        r = project_all(cams, pts)
        pos = r.position.astype(np.float64)  # (N, P, 3, 3)
        pix = _pixels(pos.reshape(-1, 3), eye, fwd, right, up, focal, resolution).reshape(
            pos.shape[:-1] + (2,)
        )
        err = np.linalg.norm(pix - truth[None, :, None, :], axis=-1)
        err = np.where(r.valid, err, np.inf).min(axis=(0, 2))
        found = np.isfinite(err)
        e = err[found]
        rows.append(
            {
                "tessellation": int(nseg),
                "triangles": int(faces.shape[0]),
                "cameras": cams.count,
                "points": int(pts.shape[0]),
                "missing": int(np.count_nonzero(~found)),
                "mean_projections": float(r.valid.sum() / max(1, pts.shape[0])),
                "median_px": float(np.median(e)) if e.size else float("nan"),
                "p95_px": float(np.percentile(e, 95)) if e.size else float("nan"),
                "max_px": float(np.max(e)) if e.size else float("nan"),
            }
        )
    return rows


def format_report(rows: Sequence[dict], table: Sequence[dict] | None = None) -> str:
    """Markdown report: the stability rows, the bar verdict, and the sphere-mirror table."""
    out = ["# C3RC projection stability", ""]
    out.append(
        f"Recovery tolerance: float32 {TOL['float32']:g}, float64 {TOL['float64']:g} "
        f"(barycentrics, and t relative to t + L). Floor: float32-rounded inputs solved in float64."
    )
    out.append("")
    out.append("| case | dtype | pairs | miss rate | floor | p99 bary err | max t rel err | NaN/inf |")
    out.append("|---|---|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        out.append(
            f"| {r['case']} | {r['dtype']} | {r['pairs']} | {r['miss_rate']:.4%} "
            f"| {r['floor_miss_rate']:.4%} | {r['p99_bary_error']:.2e} | {r['max_t_rel_error']:.2e} "
            f"| {r['nan_count']} |"
        )
    bad = check_bar(rows)
    out += ["", "Bar: " + ("met in every case." if not bad else "MISSED: " + "; ".join(bad)), ""]
    if table:
        out += ["# Sphere mirror vs exact Alhazen reflection (pixels)", ""]
        out.append("| segments | triangles | cameras | points | missing | proj/point | median | p95 | max |")
        out.append("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for t in table:
            out.append(
                f"| {t['tessellation']} | {t['triangles']} | {t['cameras']} | {t['points']} "
                f"| {t['missing']} | {t['mean_projections']:.2f} | {t['median_px']:.3f} "
                f"| {t['p95_px']:.3f} | {t['max_px']:.3f} |"
            )
        out.append("")
    return "\n".join(out)
