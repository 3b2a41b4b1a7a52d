"""The forward phase in compute shaders (paper sec. 6, with high-quality splats).

Per source, pass 1a (forward_project) solves each candidate (camera, point) pair's cubic once and
appends a projection record per valid root that can show; pass 1b (forward_splats) turns each of
those into a splat record (pixel centre, push-back depth, footprint radius from the projection's
magnification) and writes its depth into a visibility image (atomicMin over the footprint). Where
the reflectors can see themselves, pass 1c (forward_self) traces each pixel's second hit on them and
adds it as a one-pixel record of their own (core/mirror_bvh.py). Then for
the frame, pass 2 (forward_accumulate) adds every splat near the front surface
into weighted fixed-point sums; pass 3 (forward_resolve) normalises them into the reflection image
and the position image. llvmpipe runs compute on every core (its vertex stage on one).
"""

from __future__ import annotations

import os
import time
import warnings
from dataclasses import dataclass

import gpu
import numpy as np

from ... import gpu_shaders
from ..core.frame import Source, SourcePairs
from .targets import (
    GPU_CLOCK,
    PAIRS_SHIFT,
    bind,
    read_pixels,
    read_texture_data,
    texture_rgba32f,
    work_groups,
)

PROFILE = bool(os.environ.get("C3RC_PROFILE_COMPUTE"))  # time each pass (syncs the GPU between them)
RECORD_SHIFT = 12  # the splat record images are 2^12 wide
MAX_GROUPS_X = 32768
DEPTH_CLEAR = 0x7F800000  # +inf as float bits: farther than any splat
MAX_PAIRS_PER_SOURCE = 1 << 24  # prefix sums are float32 texels: exact below 2^24


def supported() -> bool:
    """Whether this GPU runs compute shaders with image load/store (else the vertex path draws)."""
    import bpy

    if bpy.app.version < (5, 0, 0):
        # Blender 4.5's compute images store only the first channel of an RGBA32F texel (seen on
        # llvmpipe: every record reads back as four records' first values), so 4.5 draws with vertices.
        return False
    caps = gpu.capabilities
    try:
        with warnings.catch_warnings():  # 5.x: deprecated, every platform has both
            warnings.simplefilter("ignore", DeprecationWarning)
            ok = bool(caps.compute_shader_support_get()) and bool(caps.shader_image_load_store_support_get())
    except AttributeError:  # an API without them: building the shaders decides
        ok = True
    if not ok:
        return False
    try:
        for name in ("forward_project", "forward_splats", "forward_accumulate", "forward_resolve"):
            gpu_shaders.get(name)
    except Exception:
        return False
    return True


@dataclass
class ComputeFrame:
    """What the passes draw from: each source's share, the camera table, the frame block, the view,
    per source its object-to-relative matrix and its sample spacing in world units, and the lamps."""

    work: list[SourceWork]
    cams_tex: gpu.types.GPUTexture
    ubo: gpu.types.GPUUniformBuf
    viewport: tuple[int, int]
    models: list[object]
    spacing: list[float]
    lights_tex: gpu.types.GPUTexture
    env_tex: gpu.types.GPUTexture  # the world image (the reflectors' own points reflect it)
    shadow_tex: gpu.types.GPUTexture  # the lamps' shadow atlas (core/shadows.py)
    shadow_tab: gpu.types.GPUTexture  # its table
    brdf_tex: gpu.types.GPUTexture  # the specular layer's albedo table (core/specular.py)
    second_hits: SecondHits | None = None  # the mirror seen in itself, traced (forward_self)
    # The reflectors' screen rectangle (x, y, width, height; row 0 at the bottom): the composite reads
    # no pixel outside it, so pass 3 resolves only these (None: the whole viewport).
    rect: tuple[int, int, int, int] | None = None
    # The reflectors' nearest surface per pixel (mirror_gbuffer: position, normal, face normal): pass
    # 1b drops the splats whose base it hides. None where no reflector can hide another's camera.
    surface: tuple | None = None
    # The diffuse sources' leaves are thinned where the mirror minifies them (the frame block's
    # thin_px2): pass 0 (forward_probe) decides how many of each leaf's points pass 1a solves.
    thinning: bool = False
    # With thinning, a leaf whose points pass 0 finds within this many pixels of their mean draws
    # its representative instead (the frame's lod_px; None: never).
    rep_px: float | None = None
    # Whether the position image is read (the headless AOVs); without, pass 2 sums colours only.
    positions: bool = True


@dataclass
class SecondHits:
    """The reflectors that can see themselves, for pass 1c: their hierarchy's tables (in its own
    coordinates, kept through rigid moves: ``to_bvh`` maps the frame's relative ones there), the
    screen rectangle they cover, clip to relative coordinates, the nearest second hit's distance and
    their rasterised nearest surface."""

    nodes_tex: gpu.types.GPUTexture
    slots_tex: gpu.types.GPUTexture
    leaf_size: int
    n_leaves: int
    rect: tuple[int, int, int, int]  # x, y, width, height in pixels
    inv_viewproj: object  # mathutils.Matrix
    to_bvh: object  # mathutils.Matrix, rigid: the frame's relative coordinates to the hierarchy's
    t_min: float
    glossy_bounces: int  # Cycles' limit: the scatters a path may make (FrameInputs)
    position_tex: gpu.types.GPUTexture  # the reflectors' nearest surface (mirror_gbuffer)
    normal_tex: gpu.types.GPUTexture
    face_tex: gpu.types.GPUTexture


@dataclass
class SourceWork:
    """One source's share of a frame: its GPU copy, candidate pairs and their point count."""

    source: Source
    cloud: object  # renderer._Cloud: points, colours, normals textures
    pairs: SourcePairs
    multi: np.ndarray  # (n_pairs,) bool: the pair's camera may show a point more than once
    mirror_of: int = -1  # a reflector's own points: that reflector's index (its cameras skip them nearby)


ACC_CHANNELS = 8  # the weighted sums of a pixel: weight, colour, position, the mirror's own weight
# GPU memory of the images a frame holds per viewport pixel: the visibility image and the sums (R32UI),
# the reflection, position and traced second-hit images and the second hits' two lists (RGBA32F).
PIXEL_BYTES = 4 + 4 * ACC_CHANNELS + 6 * 16


def accum_layout(width: int, height: int, limit: int) -> int:
    """How many columns (1, 2, 4 or 8) of the ACC_CHANNELS-channel block of sums a pixel gets, for a
    ``width`` x ``height`` viewport in images at most ``limit`` texels a side: 4 x 2 where it fits
    (up to 4096-wide viewports where the limit is 16384), else 2 x 4 (up to 8192), 8 x 1, 1 x 8.
    RuntimeError (as for any image the GPU cannot make) when none does."""
    fits = [c for c in (4, 2, 8, 1) if width * c <= limit and height * (ACC_CHANNELS // c) <= limit]
    if not fits:
        raise RuntimeError(
            f"a {width} x {height} view is too large for the compute path's sums on this GPU (its images "
            f"hold at most {limit} texels a side): make the viewport or --resolution smaller"
        )
    return fits[0]


SUMS_STEP = 32  # the sums' window is allocated in steps of this many pixels, so a moving view keeps it


def sums_window(
    rect: tuple[int, int, int, int] | None, viewport: tuple[int, int]
) -> tuple[int, int, int, int]:
    """(x, y, width, height): the pixels whose sums pass 3 (forward_resolve) reads, the reflectors'
    screen rectangle ``rect`` (None: the viewport) and its ring of neighbours, within the viewport.
    Pass 2 sums only those: a frame clears the window, not the viewport (the bench's frame: 0.5
    against 2.3 ms a clear on llvmpipe)."""
    w, h = viewport
    rx, ry, rw, rh = rect if rect is not None else (0, 0, w, h)
    x0, y0 = max(rx - 1, 0), max(ry - 1, 0)
    x1, y1 = min(rx + rw + 1, w), min(ry + rh + 1, h)
    return x0, y0, max(x1 - x0, 1), max(y1 - y0, 1)


def sums_size(window: tuple[int, int, int, int], viewport: tuple[int, int], cols: int) -> tuple[int, int]:
    """The sums' image for ``window``: its pixels rounded up to SUMS_STEP (at most the viewport's),
    ACC_CHANNELS texels each in the accum_layout of ``cols`` columns."""
    w, h = (min(-(-n // SUMS_STEP) * SUMS_STEP, full) for n, full in zip(window[2:], viewport, strict=True))
    return cols * w, ACC_CHANNELS // cols * h


class ComputeForward:
    """Runs the three passes; keeps its images between frames while they are large enough."""

    def __init__(self) -> None:
        self._images: dict[str, gpu.types.GPUTexture] = {}
        self._capacity = 0  # splat records the images hold (grows with the scene)
        # Per source, pass 0's answer for the pairs it was computed for (a reused plan keeps its
        # SourcePairs objects: the view and the objects have not moved) and how often it ran.
        self._probed: dict[int, tuple[object, object, tuple]] = {}
        self.probe_runs = 0
        # The traced images known clear but for the hits pass 1c last listed (self_hit), which the
        # next frame clears; None: clear them whole.
        self._traced_clear: tuple | None = None
        self._traced_hits = 0

    def _image(self, name: str, size: tuple[int, int], fmt: str, grow: bool = False) -> gpu.types.GPUTexture:
        """The image ``name`` of ``size`` (with ``grow``: at least that many rows), made when needed."""
        tex = self._images.get(name)
        fits = tex is not None and (
            (tex.width == size[0] and tex.height >= size[1]) if grow else (tex.width, tex.height) == size
        )
        if not fits:
            rows = size[1] if not grow else max(size[1], 2 * (tex.height if tex is not None else 0))
            tex = gpu.types.GPUTexture((size[0], min(rows, 16384) if grow else size[1]), format=fmt)
            self._images[name] = tex
        return tex

    def free(self) -> None:
        self._images.clear()
        self._probed.clear()
        self._traced_clear, self._traced_hits = None, 0

    def run(self, frame: ComputeFrame) -> tuple[gpu.types.GPUTexture, gpu.types.GPUTexture, dict]:
        """Splat every source; returns (reflection RGBA32F, relative position RGBA32F, stats).

        The positions written are relative and scaled as the frame block's pos_scale says. Valid
        splats are packed through a counter into record images sized from the last frames; a frame
        that overflows them is drawn once more with larger ones.
        """
        counts = [self._drawn(frame, k) for k in range(len(frame.work))]
        totals = [int(c[2].sum()) for c in counts]
        if any(t >= MAX_PAIRS_PER_SOURCE for t in totals):
            raise MemoryError(
                f"{max(totals):,} candidate points in one object exceed the compute path's "
                f"{MAX_PAIRS_PER_SOURCE:,}; lower the point density"
            )
        points = max((x.cloud.n_points for x in frame.work), default=0)
        if points >= MAX_PAIRS_PER_SOURCE:  # the projection records hold point ids in float32
            raise MemoryError(
                f"{points:,} points in one object exceed the compute path's {MAX_PAIRS_PER_SOURCE:,}; "
                "lower the point density"
            )
        # A pair has a valid projection about as often as not, rarely more than one (multiple roots);
        # a second hit is one record a pixel.
        hits = frame.second_hits
        capacity = max(self._capacity, sum(totals) // 2 + 4096 + (hits.rect[2] * hits.rect[3] if hits else 0))
        for _attempt in range(2):
            color, position, info = self._passes(frame, counts, capacity)
            info["probe_thinned"] = sum(int(x.pairs.count.sum()) for x in frame.work) - sum(totals)
            # pairs pass 0 turned into their leaf's representative (the plan's were reps already)
            info["probe_representatives"] = sum(
                int(np.count_nonzero(c[0] != x.pairs.start)) for c, x in zip(counts, frame.work, strict=True)
            )
            if info["splat_records"] <= capacity:
                break
            capacity = int(info["splat_records"] * 1.25) + 4096
        self._capacity = capacity
        return color, position, info

    @staticmethod
    def _rows(item: SourceWork, start: np.ndarray, full: np.ndarray, drawn: np.ndarray) -> np.ndarray:
        """The pairs' table: camera, first point, the leaf's count (negative: the camera may show a
        point more than once) and how many of its points are dispatched."""
        signed = np.where(item.multi, -full, full)
        return np.stack([item.pairs.cam, start, signed, drawn], 1).astype(np.float32)

    def _drawn(self, frame: ComputeFrame, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(first point, leaf count, points dispatched) per pair of source k: the plan's, or where the
        source's leaves are thinned, what pass 0 (forward_probe) finds they need (never more). A leaf
        whose points the probe puts within ``frame.rep_px`` pixels of their mean is drawn as its
        representative (the level of detail with the probes' exact magnification, not its bound)."""
        item = frame.work[k]
        pairs = item.pairs
        start = pairs.start
        full = pairs.count if pairs.leaf_count is None else pairs.leaf_count
        # Only leaves that may thin are probed: a pair of at most MIN_KEPT points draws them all.
        some = np.flatnonzero(pairs.count > gpu_shaders.MIN_KEPT)
        if not frame.thinning or item.source.mirror or len(some) == 0:
            return start, full, pairs.count
        known = self._probed.get(k)
        if known is not None and known[0] is pairs and known[1] == frame.rep_px:
            return known[2]  # the same pairs through the same view: pass 0 would find the same
        counts = self._probe(frame, k, some)
        self._probed[k] = (pairs, frame.rep_px, counts)
        return counts

    def _probe(
        self, frame: ComputeFrame, k: int, some: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pass 0 for the pairs ``some`` of source k (see _drawn)."""
        self.probe_runs += 1
        item = frame.work[k]
        pairs = item.pairs
        start = pairs.start
        full = pairs.count if pairs.leaf_count is None else pairs.leaf_count
        rows = self._rows(item, start, full, pairs.count)[some]
        pairs_tex = texture_rgba32f(rows, 1 << PAIRS_SHIFT)[0]
        out = self._image(
            "probe", (1 << PAIRS_SHIFT, -(-len(some) // (1 << PAIRS_SHIFT))), "RGBA32F", grow=True
        )
        probe = gpu_shaders.get("forward_probe")
        bind(
            probe,
            blocks={"frame": frame.ubo},
            ints={"pair_count": len(some)},
            floats={"model": frame.models[k], "spacing": float(frame.spacing[k])},
            samplers={
                "points_tex": item.cloud.points_tex,
                "normals_tex": item.cloud.normals_tex,
                "cams_tex": frame.cams_tex,
                "pairs_tex": pairs_tex,
            },
            images={"counts_img": out},
        )
        with GPU_CLOCK:
            gpu.compute.dispatch(probe, *work_groups(len(some), "forward_probe"), 1)
        est = np.asarray(read_texture_data(out), np.float32).reshape(-1, 4)[: len(some)]
        drawn = pairs.count.copy()
        drawn[some] = np.clip(np.rint(est[:, 0]).astype(np.int64), 1, pairs.count[some])
        if frame.rep_px is None:
            return start, full, drawn
        tree = item.source.tree
        leaves = tree.leaves
        node = leaves[np.clip(np.searchsorted(tree.node_start[leaves], start[some]), 0, len(leaves) - 1)]
        scale = item.source.world_spacing / max(item.source.spacing, 1e-300)  # object to world lengths
        radius = item.source.node_splats().radius[node] * scale
        # sqrt(2): the probes' largest magnification, with the margin their counts take (SAFETY 2)
        # on an area, on a length; inf radius (normals that disagree) is never represented.
        with np.errstate(invalid="ignore", over="ignore"):
            rep = np.isfinite(radius) & (radius * np.sqrt(2.0) * est[:, 1] <= frame.rep_px)
        if not rep.any():
            return start, full, drawn
        start, full = start.copy(), full.copy()
        at = some[rep]
        start[at], full[at], drawn[at] = tree.n_points + node[rep], 1, 1
        return start, full, drawn

    def _passes(
        self, frame: ComputeFrame, counts: list[tuple[np.ndarray, np.ndarray, np.ndarray]], capacity: int
    ) -> tuple[gpu.types.GPUTexture, gpu.types.GPUTexture, dict]:
        t0 = time.perf_counter()
        totals = [int(c[2].sum()) for c in counts]
        w, h = frame.viewport
        rec_size = (1 << RECORD_SHIFT, max(1, -(-capacity // (1 << RECORD_SHIFT))))
        if rec_size[1] > 16384:
            raise MemoryError(f"{capacity:,} splat records exceed one image; lower the point density")
        capacity = rec_size[0] * rec_size[1]
        rec = {k: self._image(k, rec_size, "RGBA32F", grow=True) for k in gpu_shaders.RECORD_IMAGES}
        proj = {k: self._image(k, rec_size, "RGBA32F", grow=True) for k in gpu_shaders.PROJECTION_IMAGES}
        capacity = min(capacity, *(t.width * t.height for t in (*rec.values(), *proj.values())))
        depth = self._image("depth", (w, h), "R32UI")
        cols = accum_layout(w, h, int(gpu.capabilities.max_texture_size_get()))
        window = sums_window(frame.rect, (w, h))
        accum = self._image("accum", sums_size(window, (w, h), cols), "R32UI")
        # records; (1, 0): the second hits among them; (2, 0): the second-hit rays not traced;
        # (3, 0): the pixels whose rays are traced (forward_self's list)
        counter = self._image("counter", (4, 1), "R32UI")
        color = self._image("color", (w, h), "RGBA32F")
        position = self._image("position", (w, h), "RGBA32F")
        traced = {k: self._image(k, (w, h), "RGBA32F") for k in ("self_color", "self_pos")}
        depth.clear(format="UINT", value=(DEPTH_CLEAR,))
        accum.clear(format="UINT", value=(0,))
        counter.clear(format="UINT", value=(0,))
        self._clear_traced(traced)

        project = gpu_shaders.get("forward_project")
        splats = gpu_shaders.get("forward_splats")
        records_ints = {"record_capacity": capacity, "record_shift": RECORD_SHIFT}
        proj_counter = self._image("proj_counter", (1, 1), "R32UI")
        for item, (start, full, drawn), total, model, spacing in zip(
            frame.work, counts, totals, frame.models, frame.spacing, strict=True
        ):
            if total == 0:
                continue
            pairs = item.pairs
            rows = self._rows(item, start, full, drawn)
            # Pass 1a's invocations: POINTS_PER_INVOCATION of a pair's points each.
            chunks = -(-drawn // gpu_shaders.POINTS_PER_INVOCATION)
            excl = np.cumsum(chunks) - chunks
            invocations = int(chunks.sum())
            # Channel 1, per work group of pass 1a: the pair of its first invocation, so each
            # invocation's binary search runs over its group's pairs. A leaf the kd-tree could not
            # split (coincident points) may need more invocations than a group has, so there may
            # be more groups than pairs: the table is as long as the longer of the two.
            step = gpu_shaders.SPECS["forward_project"].local_size[0]
            first = np.searchsorted(excl, np.arange(0, invocations, step), side="right") - 1
            prefix = np.zeros((max(pairs.n_pairs, len(first)), 4), np.float32)
            prefix[: pairs.n_pairs, 0] = excl
            prefix[: len(first), 1] = first
            # Kept in locals until the dispatch: a texture Python no longer references is freed.
            pairs_tex = texture_rgba32f(rows, 1 << PAIRS_SHIFT)[0]
            prefix_tex = texture_rgba32f(prefix, 1 << PAIRS_SHIFT)[0]
            common = {"points_tex": item.cloud.points_tex, "normals_tex": item.cloud.normals_tex}
            common["cams_tex"] = frame.cams_tex
            proj_counter.clear(format="UINT", value=(0,))
            bind(
                project,
                blocks={"frame": frame.ubo},
                ints={
                    "total": invocations,
                    "pair_count": pairs.n_pairs,
                    "mirror": item.source.mirror,
                    "mirror_of": item.mirror_of,
                    **records_ints,
                },
                floats={"model": model, "spacing": float(spacing)},
                samplers={**common, "pairs_tex": pairs_tex, "prefix_tex": prefix_tex},
                images={**proj, "proj_counter": proj_counter},
            )
            # The count read back also waits for pass 1a.
            with GPU_CLOCK:
                gpu.compute.dispatch(project, *work_groups(invocations, "forward_project"), 1)
            found = self._count(proj_counter, 0)
            if found > capacity:  # grow the images (run() draws again) before splatting any
                return color, position, {"splat_records": found, "invocations": int(sum(totals))}
            if found == 0:
                continue
            bind(
                splats,
                blocks={"frame": frame.ubo},
                ints={"total": found, "mirror": item.source.mirror, **records_ints},
                floats={
                    "model": model,
                    "spacing": float(spacing),
                    "gloss": item.source.gloss_uniform(),
                    "emission": (*item.source.emission, 0.0),
                },
                samplers={
                    **common,
                    "colors_tex": item.cloud.colors_tex,
                    "lights_tex": frame.lights_tex,
                    "env_tex": frame.env_tex,
                    "shadow_tex": frame.shadow_tex,
                    "shadow_tab": frame.shadow_tab,
                    "brdf_tex": frame.brdf_tex,
                    # bound, never read, without a surface to test against
                    "gbuf_position": frame.surface[0] if frame.surface is not None else frame.env_tex,
                    "gbuf_face": frame.surface[2] if frame.surface is not None else frame.env_tex,
                },
                images={"depth_img": depth, "counter_img": counter, **rec, **proj},
            )
            with GPU_CLOCK:
                gpu.compute.dispatch(splats, *work_groups(found, "forward_splats"), 1)
        hits = frame.second_hits
        if hits is not None and hits.rect[2] > 0 and hits.rect[3] > 0:
            self._second_hits(frame, hits, depth, counter, rec, traced, records_ints)
        records = self._count(counter, 0)  # also waits for pass 1
        t_splat = time.perf_counter()
        if records > capacity:
            return color, position, {"splat_records": records, "invocations": int(sum(totals))}

        accumulate(rec, depth, accum, counter, (capacity, records), cols, frame.positions, window)
        if PROFILE:
            sync(color)
            t_acc = time.perf_counter()

        rect = frame.rect if frame.rect is not None else (0, 0, w, h)
        if frame.positions and rect[2:] != (w, h):
            # Outside the rectangle the positions, read back whole, stay empty. The colour is read
            # at the reflectors' pixels only (the composite), all within it: not cleared (1.9 ms a
            # 512 x 512 frame on llvmpipe).
            position.clear(format="FLOAT", value=(0.0, 0.0, 0.0, 0.0))
        resolve(
            accum,
            cols,
            window,
            rect,
            (w, h),
            frame.positions,
            {"color_out": color, "position_out": position, **traced},
        )
        info = {"splat_records": records, "invocations": int(sum(totals))}
        if hits is not None:
            counts = np.asarray(read_texture_data(counter), np.uint32).ravel()
            info["second_hits"], info["second_hits_skipped"] = int(counts[1]), int(counts[2])
        if PROFILE:
            sync(color)
            info["pass_ms"] = [
                1000 * (t_splat - t0),
                1000 * (t_acc - t_splat),
                1000 * (time.perf_counter() - t_acc),
            ]
            print("compute passes ms", [round(x) for x in info["pass_ms"]])
        return color, position, info

    def _second_hits(
        self,
        frame: ComputeFrame,
        hits: SecondHits,
        depth: gpu.types.GPUTexture,
        counter: gpu.types.GPUTexture,
        rec: dict,
        traced: dict,
        records_ints: dict,
    ) -> None:
        """Pass 1c: list the rectangle's pixels whose reflected ray may meet a mirror, trace them, shade
        the hits."""
        rx, ry, rw, rh = hits.rect
        row = 1 << gpu_shaders.SELF_LIST_SHIFT
        pixels = rw * rh
        size = (row, -(-pixels // row))
        # Per listed pixel: where its ray starts and x; its direction and y (relative coordinates).
        lists = {k: self._image(k, size, "RGBA32F", grow=True) for k in ("self_list", "self_ray")}
        select = bind(
            gpu_shaders.get("forward_self_select"),
            blocks={"frame": frame.ubo},
            ints={"rect_x": rx, "rect_y": ry, "rect_w": rw, "rect_h": rh},
            floats={"inv_viewproj": hits.inv_viewproj},
            samplers={
                "gbuf_position": hits.position_tex,
                "gbuf_normal": hits.normal_tex,
                "gbuf_face": hits.face_tex,
            },
            images={"counter_img": counter, **lists},
        )
        with GPU_CLOCK:
            gpu.compute.dispatch(select, -(-rw // 8), -(-rh // 8), 1)
        # Each list is as long as its count read back (a dispatch waits for the one before anyway).
        n_rays = self._count(counter, 3)
        if n_rays == 0:
            return
        hit_lists = {k: self._image(k, size, "RGBA32F", grow=True) for k in ("self_hit", "self_hit_uv")}
        bvh = {
            "ints": {"leaf_size": hits.leaf_size, "n_leaves": hits.n_leaves},
            "floats": {"to_bvh": hits.to_bvh, "t_min": float(hits.t_min)},
        }
        bvh_tables = {"bvh_nodes": hits.nodes_tex, "bvh_slots": hits.slots_tex}
        trace = bind(
            gpu_shaders.get("forward_self"),
            ints={**bvh["ints"], "total": n_rays},
            floats=bvh["floats"],
            samplers={**bvh_tables, **lists},
            images={"counter_img": counter, **hit_lists},
        )
        with GPU_CLOCK:
            gpu.compute.dispatch(trace, *work_groups(n_rays, "forward_self"), 1)
        n_hits = self._count(counter, 1)
        if n_hits == 0:
            return
        self._traced_hits = n_hits  # the shading writes their pixels: the next frame clears them
        shade = bind(
            gpu_shaders.get("forward_self_shade"),
            blocks={"frame": frame.ubo},
            ints={**bvh["ints"], "total": n_hits, "glossy_bounces": hits.glossy_bounces, **records_ints},
            floats=bvh["floats"],
            samplers={
                **bvh_tables,
                "lights_tex": frame.lights_tex,
                "env_tex": frame.env_tex,
                **lists,  # samplers here: the eight image units are taken
                **hit_lists,
            },
            images={"depth_img": depth, "counter_img": counter, **rec, **traced},
        )
        with GPU_CLOCK:
            gpu.compute.dispatch(shade, *work_groups(n_hits, "forward_self_shade"), 1)

    def _clear_traced(self, traced: dict) -> None:
        """Clear the traced images: whole when new, else the pixels of the hits pass 1c last listed
        (forward_self_clear reads their list, which this frame's pass 1c has not yet rewritten)."""
        images = tuple(traced.values())
        if self._traced_clear is None or any(
            a is not b for a, b in zip(images, self._traced_clear, strict=True)
        ):
            for tex in images:
                tex.clear(format="FLOAT", value=(0.0, 0.0, 0.0, 0.0))
        elif self._traced_hits:
            clear = bind(
                gpu_shaders.get("forward_self_clear"),
                samplers={k: self._images[k] for k in ("self_list", "self_ray", "self_hit")},
                images=traced,
            )
            # After the images: on OpenGL a lone INT push constant set before them read an image's
            # unit (as gpu/cull.py's traversal found).
            clear.uniform_int("total", self._traced_hits)
            with GPU_CLOCK:
                gpu.compute.dispatch(clear, *work_groups(self._traced_hits, "forward_self_clear"), 1)
        self._traced_clear, self._traced_hits = images, 0

    @staticmethod
    def _count(counter: gpu.types.GPUTexture, k: int) -> int:
        """Entry ``k`` of the pass counter (waits for the dispatches before)."""
        return int(np.asarray(read_texture_data(counter), np.uint32).ravel()[k])


def accumulate(
    rec: dict[str, gpu.types.GPUTexture],
    depth: gpu.types.GPUTexture,
    accum: gpu.types.GPUTexture,
    counter: gpu.types.GPUTexture,
    records: tuple[int, int],
    cols: int,
    positions: bool,
    window: tuple[int, int, int, int],
) -> None:
    """Pass 2 (forward_accumulate): the splat records' weighted sums into ``accum`` (``cols`` columns,
    accum_layout), against the push-back depths in ``depth``, for the pixels of ``window`` (x, y,
    width, height; sums_window). ``records``: (the record images' capacity, the records in them; the
    shader reads their count from ``counter``); ``positions`` False sums the colour only."""
    capacity, n = records
    if n == 0:
        return
    shader = bind(
        gpu_shaders.get("forward_accumulate"),
        ints={
            "total": capacity,
            "record_shift": RECORD_SHIFT,
            "acc_cols": cols,
            "positions": int(positions),
            **dict(zip(("acc_x", "acc_y", "acc_w", "acc_h"), window, strict=True)),
        },
        images={**rec, "depth_img": depth, "accum_img": accum, "counter_img": counter},
    )
    with GPU_CLOCK:
        gpu.compute.dispatch(shader, *work_groups(n * gpu_shaders.ACCUMULATE_LANES, "forward_accumulate"), 1)


def resolve(
    accum: gpu.types.GPUTexture,
    cols: int,
    window: tuple[int, int, int, int],
    rect: tuple[int, int, int, int],
    viewport: tuple[int, int],
    positions: bool,
    images: dict[str, gpu.types.GPUTexture],
) -> None:
    """Pass 3 (forward_resolve): the sums of ``window`` (accumulate's) into the reflection and
    position images (``images``: color_out, position_out, self_color, self_pos) over ``rect``
    (x, y, width, height) of the ``viewport``; nothing else is written."""
    if rect[2] <= 0 or rect[3] <= 0:
        return
    shader = bind(
        gpu_shaders.get("forward_resolve"),
        ints={
            "width": viewport[0],
            "height": viewport[1],
            **dict(zip(("rect_x", "rect_y", "rect_w", "rect_h"), rect, strict=True)),
            "acc_x": window[0],
            "acc_y": window[1],
            "acc_cols": cols,
            "positions": int(positions),
        },
        images={"accum_img": accum, **images},
    )
    with GPU_CLOCK:
        gpu.compute.dispatch(shader, -(-rect[2] // 8), -(-rect[3] // 8), 1)


def sync(tex: gpu.types.GPUTexture) -> None:
    """Wait for the GPU (a one-pixel read of ``tex``), so timings include the dispatches."""
    fb = gpu.types.GPUFrameBuffer(color_slots=tex)
    with fb.bind():
        read_pixels(fb, 1, 1)


def read_texture(tex: gpu.types.GPUTexture) -> np.ndarray:
    """(H, W, 4) float32 of an RGBA32F texture, row 0 at the BOTTOM."""
    return np.asarray(read_texture_data(tex), np.float32).reshape(tex.height, tex.width, 4)
