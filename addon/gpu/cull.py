"""The backward phase on the GPU (paper sec. 8's next step): ``core.culling.cull`` in compute shaders.

The per-camera part runs first, one invocation a camera (cull_setup.comp.glsl: ``culling.cull_setup``'s
bounds and hull planes, with the root box's bound on the rays; the widened base triangles of
``facing``; the level of detail's binned bounds, ``lod.camera_bounds``, cull_lod_bounds.glsl). Then the
kd-tree traversal, one dispatch a tree level, one invocation per (camera, node) pair with the
reference's tests in float32. Every bound and comparison is widened by its rounding, so the GPU keeps
every pair the float64 reference keeps (and at most a few more); survivors go to three lists through
counters: representatives, leaves, and the next level's pairs. A read-back of the counters ends each
dispatch. ``core.culling.cull`` stays the reference and the fallback; ``gpu_cull_source`` has the
signature of ``core.frame.cull_source``.
"""

from __future__ import annotations

import numpy as np

from ... import gpu_shaders
from ..core.culling import CullResult, cull_result
from ..core.frame import Source
from ..core.kdtree import KDTree
from ..core.slabs import MAX_SLABS, turn_over_times
from .targets import GPU_CLOCK, bind, read_texture_data, texture_rgba32f

WIDTH = gpu_shaders.CULL_WIDTH  # the tables' layout lives with the shaders (gpu_shaders.culling_defines)
CAM_IN, CAM_TEXELS = gpu_shaders.CAM_IN, gpu_shaders.CAM_TEXELS
MAX_PLANES, LOD_TEXELS = gpu_shaders.MAX_PLANES, gpu_shaders.LOD_TEXELS
SLAB_TEXELS = gpu_shaders.SLAB_TEXELS

MAX_ROWS = 16384
MAX_GROUPS_X = 32768
LOCAL = 64


def _f32_down(x: np.ndarray) -> np.ndarray:
    """float32 no larger than x (bounds that must not shrink)."""
    f = np.asarray(x, np.float64).astype(np.float32)
    return np.where(f.astype(np.float64) > x, np.nextafter(f, np.float32(-np.inf)), f)


def _f32_up(x: np.ndarray) -> np.ndarray:
    f = np.asarray(x, np.float64).astype(np.float32)
    return np.where(f.astype(np.float64) < x, np.nextafter(f, np.float32(np.inf)), f)


def _tex(rows: np.ndarray) -> object:
    return texture_rgba32f(np.asarray(rows, np.float32).reshape(-1, 4), WIDTH)[0]


def _pairs(tex: object, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(camera, node, magnification bound) of the first n pairs of a list image."""
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
    data = np.asarray(read_texture_data(tex), np.float32).reshape(-1, 4)[:n]
    return (
        np.rint(data[:, 0]).astype(np.int64),
        np.rint(data[:, 1]).astype(np.int64),
        data[:, 2].astype(np.float64),
    )


def node_tables(tree: KDTree, radius: np.ndarray | None, cones: object | None) -> tuple[object, object]:
    """The tree's node texture (lo + first child, hi + child count, representative radius) and its
    cones' (axis + sin half-angle, centre + radius, min axis . P), or the node texture again."""
    m = tree.n_nodes
    nodes = np.zeros((m, 3, 4), np.float32)
    nodes[:, 0, :3] = _f32_down(tree.node_lo)
    nodes[:, 0, 3] = tree.node_child_start
    nodes[:, 1, :3] = _f32_up(tree.node_hi)
    nodes[:, 1, 3] = tree.node_child_count
    nodes[:, 2, 0] = np.inf if radius is None else _f32_up(np.asarray(radius, np.float64))
    node_tex = _tex(nodes)
    if cones is None:
        return node_tex, node_tex
    c = np.zeros((m, 3, 4), np.float32)
    c[:, 0, :3] = cones.axis
    c[:, 0, 3] = _f32_up(cones.sin_half)
    c[:, 1, :3] = cones.centre
    c[:, 1, 3] = _f32_up(cones.radius)
    c[:, 2, 0] = _f32_down(cones.lo_along)
    return node_tex, _tex(c)


def lod_rows(bounds: object, n: int, cams: np.ndarray) -> np.ndarray:
    """(n, LOD_TEXELS, 4) the setup's level-of-detail rows from numpy's ``lod.camera_bounds`` of the
    cameras ``cams`` (float64, the table rounded up): the reference the GPU's rows are tested against."""
    rows = np.zeros((n, LOD_TEXELS, 4), np.float32)
    b = bounds
    rows[cams, 0, :3] = b.u
    rows[cams, 0, 3] = b.u_min
    rows[cams, 1, :] = np.stack([b.u_max, b.b_min, b.b_max, b.pixels], 1)
    rows[cams, 2, :3] = np.stack([b.t0, b.scale, b.log_ratio], 1)
    table = _f32_up(b.table.reshape(len(cams), -1))  # (levels x BINS) values, rounded up
    flat = np.zeros((len(cams), (LOD_TEXELS - 3) * 4), np.float32)
    flat[:, : table.shape[1]] = table
    rows[cams, 3:, :] = flat.reshape(len(cams), LOD_TEXELS - 3, 4)
    return rows


def _setup(
    pool: CullLists,
    tree: KDTree,
    va: np.ndarray,
    da: np.ndarray,
    v_base: np.ndarray,
    t_box: np.ndarray | None,
    ppb: np.ndarray | None = None,
    slabs: bool = True,
) -> tuple[int, int]:
    """``core.culling.cull_setup`` on the GPU (cull_setup.comp.glsl): each camera's bounds, hull planes
    and widened base into the pool's ``cam_img`` and ``planes_img``, the live cameras' root pairs into
    ``first_img``; with ``ppb`` (pixels per barycentric unit) the level of detail's bounds into
    ``lod_img`` (``lod.camera_bounds``); with ``slabs`` the hulls of the slabs of the cameras whose
    sweeping triangle turns over into ``slab_img`` (``core.slabs``). Returns the live and the unbounded
    camera counts."""
    import gpu

    n_cam = len(va)
    rows = np.zeros((n_cam, CAM_IN, 4), np.float32)
    # Each camera relative to its first vertex, rounded to float32, the differences taken in float64.
    c = va[:, 0].astype(np.float32)
    rows[:, 0, :3] = c
    rows[:, 0, 3] = -1.0 if t_box is None else np.where(np.isinf(t_box), np.inf, _f32_up(t_box))
    rows[:, 1:4, :3] = va - c[:, None, :].astype(np.float64)
    if ppb is not None:
        rows[:, 1, 3] = _f32_up(np.asarray(ppb, np.float64))
    rows[:, 4:7, :3] = da
    rows[:, 7:10, :3] = v_base
    n_split = 0
    rows[:, 5, 3] = -1.0
    if slabs:  # where each camera's sweeping triangle turns over or narrows (the shader keeps t < its bound)
        times = turn_over_times(va, da, np.full(n_cam, np.inf))
        rows[:, 2:5, 3] = np.where(np.isfinite(times), times, -1.0)
        split = np.isfinite(times[:, 0])
        n_split = int(np.count_nonzero(split))
        rows[split, 5, 3] = np.arange(n_split)  # its slabs' place in slab_img: only those are stored
    cams_in = _tex(rows)
    counters = gpu.types.GPUTexture((4, 1), format="R32UI")
    counters.clear(format="UINT", value=(0,))
    root_lo, root_hi = np.zeros(4, np.float32), np.zeros(4, np.float32)
    root_lo[:3], root_hi[:3] = _f32_down(tree.node_lo[0]), _f32_up(tree.node_hi[0])
    shader = gpu_shaders.get("cull_setup")
    bind(
        shader,
        samplers={"cams_in": cams_in},
        images={
            "cam_img": pool.get("cam_img", CAM_TEXELS * n_cam),
            "planes_img": pool.get("planes_img", MAX_PLANES * n_cam),
            "first_img": pool.get("first_img", n_cam),
            "lod_img": pool.get("lod_img", LOD_TEXELS * n_cam if ppb is not None else 1),
            "slab_img": pool.get("slab_img", SLAB_TEXELS * MAX_SLABS * max(n_split, 1)),
            "counters": counters,
        },
    )
    shader.uniform_int("n_cams", n_cam)
    shader.uniform_int("use_lod", int(ppb is not None))
    shader.uniform_int("use_slabs", int(slabs))
    shader.uniform_float("root_box_lo", root_lo)
    shader.uniform_float("root_box_hi", root_hi)
    groups = -(-n_cam // LOCAL)
    with GPU_CLOCK:
        gpu.compute.dispatch(shader, min(groups, MAX_GROUPS_X), -(-groups // MAX_GROUPS_X), 1)
    now = np.asarray(read_texture_data(counters), np.uint32).ravel()[:2].astype(np.int64)  # waits
    return int(now[0]), int(now[1])


def gpu_cull(
    tree: KDTree,
    v: np.ndarray,
    d: np.ndarray,
    *,
    v_base: np.ndarray | None = None,
    cones: object | None = None,
    node_radius: np.ndarray | None = None,
    ppb: np.ndarray | None = None,
    lod_px: float | None = None,
    tables: tuple[object, object] | None = None,
    lists: CullLists | None = None,
    t_box: np.ndarray | None = None,
    facing_rays: bool = False,
    slabs: bool = True,
) -> CullResult:
    """``core.culling.cull`` on the GPU, with its ``facing_away`` test from ``cones`` (against the
    base triangles ``v_base``, and with ``facing_rays`` against the construction rays ``d`` too: a
    reflector's own points, see core/facing.py) and its level of detail from ``node_radius``,
    ``ppb`` and ``lod_px`` (as ``core.frame`` builds them). ``tables``: :func:`node_tables` of this
    tree, when kept; ``lists``: the list images to reuse, else new ones; ``t_box``:
    ``t_max_for_box`` of the root box when the caller has it (else the setup shader computes it);
    ``slabs``: drop the leaf pairs no slab hull reaches, as ``core.slabs`` does (``stats["slab_dropped"]``
    counts them)."""
    pool = lists if lists is not None else CullLists()

    va = np.asarray(v, np.float64)
    da = np.asarray(d, np.float64)
    n_cam = len(va)
    empty = np.zeros(0, np.int64)
    if n_cam == 0:
        levels = [{"depth": -1, "tested": 0, "passed": 0}]
        res = cull_result(tree, empty, empty, empty, empty, levels, np.zeros(0, bool))
        res.stats["slab_dropped"] = 0
        return res
    facing = cones is not None and v_base is not None
    lod = lod_px is not None and ppb is not None and node_radius is not None
    base = va if v_base is None else v_base
    n_live, n_unbounded = _setup(pool, tree, va, da, base, t_box, ppb if lod else None, slabs)
    unbounded = np.ones(n_unbounded, bool)  # cull_result only counts them
    levels: list[dict] = [{"depth": -1, "tested": int(n_cam), "passed": n_live}]
    if n_live == 0:
        res = cull_result(tree, empty, empty, empty, empty, levels, unbounded)
        res.stats["slab_dropped"] = 0
        return res
    node_tex, cone_tex = tables or node_tables(tree, node_radius, cones if facing else None)
    # Without the level of detail the table is bound but never read (use_lod 0).
    samplers = {"lod_tex": pool.get("lod_img", 1), "node_tex": node_tex, "cone_tex": cone_tex}
    samplers |= {"cam_tex": pool.get("cam_img", 0), "planes_tex": pool.get("planes_img", 0)}
    samplers["slab_tex"] = pool.get("slab_img", 0)  # read only for cameras with slabs
    ints = {"use_lod": int(lod), "use_facing": (2 if facing_rays else 1) if facing else 0}
    lod_value = float(lod_px) if lod else 0.0
    capacity = max(pool.rows("leaf_img"), pool.rows("rep_img"), 1) * WIDTH
    for _attempt in range(2):  # a traversal that overflows the leaf or representative lists runs again
        first = pool.get("first_img", 0)
        out = _traverse(pool, first, n_live, samplers, ints, lod_value, capacity)
        levels_run, n_leaf, n_rep, n_slab = out
        if max(n_leaf, n_rep) <= capacity:
            break
        capacity = int(1.25 * max(n_leaf, n_rep)) + WIDTH
    levels += levels_run
    rc, rl, mag = _pairs(pool.get("leaf_img", n_leaf), n_leaf)
    pc, pn, _ = _pairs(pool.get("rep_img", n_rep), n_rep)
    res = cull_result(tree, rc, rl, pc, pn, levels, unbounded, leaf_mag=mag if lod else None)
    res.stats["slab_dropped"] = n_slab
    return res


class CullLists:
    """A traversal's list images, kept between levels and frames and grown when too small
    (``ReflectionRenderer`` owns one and frees it with itself)."""

    def __init__(self) -> None:
        self._tex: dict[str, object] = {}

    def rows(self, name: str) -> int:
        tex = self._tex.get(name)
        return 0 if tex is None else tex.height

    def get(self, name: str, n: int) -> object:
        import gpu

        need = max(1, -(-int(n) // WIDTH))
        if need > MAX_ROWS:
            raise MemoryError(f"{n:,} culling pairs exceed one image; lower the point density")
        tex = self._tex.get(name)
        if tex is None or tex.height < need:
            rows = min(MAX_ROWS, max(need, 2 * self.rows(name)))
            tex = self._tex[name] = gpu.types.GPUTexture((WIDTH, rows), format="RGBA32F")
        return tex

    def clear(self) -> None:
        self._tex.clear()


def _traverse(
    pool: CullLists, first: object, n: int, samplers: dict, ints: dict, lod_px: float, capacity: int
) -> tuple[list[dict], int, int, int]:
    """Every level from the (camera, root) pairs in ``first``; returns the levels' statistics, the
    leaf and representative pair counts (their lists hold the first ``capacity`` of each) and the
    leaf pairs no slab hull reached."""
    import gpu

    shader = gpu_shaders.get("cull_level")
    counters = gpu.types.GPUTexture((8, 1), format="R32UI")  # 5 used (cull_level.comp.glsl)
    counters.clear(format="UINT", value=(0,))
    leaf_img, rep_img = pool.get("leaf_img", capacity), pool.get("rep_img", capacity)
    levels: list[dict] = []
    pairs_img, before = first, np.zeros(5, np.int64)
    depth = 0
    while n:
        # The counters run on over the levels (no clear between dispatches): the next level's list
        # starts at next_base, and each level's statistics are differences.
        next_img = pool.get("next_a" if depth % 2 == 0 else "next_b", 8 * n)
        # Images before push constants: on OpenGL, Blender binds the image units through uniforms,
        # and a push constant set first was seen overwritten by an image's unit (n_pairs read 4).
        bind(
            shader,
            samplers=samplers,
            images={
                "pairs_img": pairs_img,
                "next_img": next_img,
                "leaf_img": leaf_img,
                "rep_img": rep_img,
                "counters": counters,
            },
        )
        for name, value in {
            **ints,
            "n_pairs": n,
            "next_base": int(before[0]),
            "out_capacity": capacity,
        }.items():
            shader.uniform_int(name, value)
        shader.uniform_float("lod_px", lod_px)
        groups = -(-n // LOCAL)
        with GPU_CLOCK:
            gpu.compute.dispatch(shader, min(groups, MAX_GROUPS_X), -(-groups // MAX_GROUPS_X), 1)
        now = np.asarray(read_texture_data(counters), np.uint32).ravel()[:5].astype(np.int64)  # waits
        levels.append({"depth": depth, "tested": int(n), "passed": int(now[3] - before[3])})
        pairs_img, n = next_img, int(now[0] - before[0])
        before = now
        depth += 1
    return levels, int(before[1]), int(before[2]), int(before[4])


def gpu_cull_source(
    src: Source,
    v_obj: np.ndarray,
    d_obj: np.ndarray,
    v_base: np.ndarray,
    ppb: np.ndarray | None,
    lod_px: float | None,
    lists: CullLists | None = None,
    cull_backfacing: bool = False,
) -> CullResult:
    """``core.frame.cull_source`` on the GPU: the same tests for one source; its node tables are kept
    with the source's other per-tree data, the list images in ``lists``."""
    from ..core import slabs

    cones = src.node_cones(cull_backfacing)
    radius = src.node_splats().radius if lod_px is not None and ppb is not None else None
    key = ("gpu cull tables", radius is not None, cones is not None)
    tables = src.lod_cache.get(key)
    if tables is None:
        tables = src.lod_cache[key] = node_tables(src.tree, radius, cones)
    return gpu_cull(
        src.tree,
        v_obj,
        d_obj,
        v_base=v_base if cones is not None else None,
        cones=cones,
        node_radius=radius,
        ppb=ppb,
        lod_px=lod_px,
        tables=tables,
        lists=lists,
        facing_rays=bool(src.mirror),
        slabs=slabs.ENABLED,
    )


def setup_tables(
    tree: KDTree, v: np.ndarray, d: np.ndarray, ppb: np.ndarray | None = None
) -> dict[str, np.ndarray]:
    """The setup's tables read back (for tests): ``cam`` (N, CAM_TEXELS, 4), ``planes`` (N, MAX_PLANES,
    4) of which ``cam[:, 0, 3]`` are used, ``live`` (sorted camera ids), and with ``ppb`` ``lod``
    (N, LOD_TEXELS, 4)."""
    pool = CullLists()
    va, da = np.asarray(v, np.float64), np.asarray(d, np.float64)
    n = len(va)
    n_live, _ = _setup(pool, tree, va, da, va, None, ppb)

    def read(name: str, texels: int) -> np.ndarray:
        data = np.asarray(read_texture_data(pool.get(name, 0)), np.float32).reshape(-1, 4)
        return data[: n * texels].reshape(n, texels, 4)

    out = {"cam": read("cam_img", CAM_TEXELS), "planes": read("planes_img", MAX_PLANES)}
    out["live"] = np.sort(_pairs(pool.get("first_img", 0), n_live)[0])
    if ppb is not None:
        out["lod"] = read("lod_img", LOD_TEXELS)
    pool.clear()
    return out
