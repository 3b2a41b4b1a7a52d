"""The C3RC forward phase and compositing on Blender's gpu module (paper sections 3.2 and 6).

One renderer with explicit inputs draws into whatever framebuffer is bound: the viewport draw handler
and the headless ``c3rc render`` are thin adapters around it. Point clouds are uploaded once per diffuse
object in object space and reused while only transforms change; per frame only camera data and the
candidate (camera, leaf) list go to the GPU.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field, replace
from functools import cache, partial

import gpu
import numpy as np
from gpu_extras.batch import batch_for_shader
from mathutils import Matrix

from ... import gpu_shaders
from ...gpu_shaders.blocks import C3RC_FRAME, C3RC_SURFACE
from ..core import view_lut
from ..core.budget import GPU_BYTES_PER_POINT, BudgetError
from ..core.color import linear_to_srgb
from ..core.culling import box_corners
from ..core.frame import (
    FrameInputs,
    FramePlan,
    Occluder,
    Reflector,
    Source,
    SourcePairs,
    plan_frame,
    reflector_occluder,
    sample_valid_ratio,
    shape_of,
)
from ..core.irradiance import irradiance_coefficients, radiance_sh, uniform_sh
from ..core.lights import pack_lights
from ..core.mirror_bvh import TABLE_SHIFT as MIRROR_TABLE_SHIFT
from ..core.mirror_bvh import MirrorMesh, screen_rect
from ..core.mirror_points import mirror_sources, seeing_themselves
from ..core.shadows import PERSPECTIVE, TILE_PX, shadow_table, shadow_tiles
from ..core.specular import albedo_table
from ..core.stats import FrameStats
from .backdrop import Backdrop
from .compute_forward import (
    PIXEL_BYTES,
    ComputeForward,
    ComputeFrame,
    SecondHits,
    SourceWork,
    read_texture,
    supported,
    sync,
)
from .construct import GPUConstructor
from .cull import CullLists, gpu_cull_source
from .horizon import gpu_elevation_bounds
from .targets import (
    CAMS_SHIFT,
    GPU_CLOCK,
    PAIRS_SHIFT,
    POINTS_SHIFT,
    RenderTarget,
    camera_texture,
    read_pixels,
    saved_state,
    texture_rgba32f,
)

DEPTH_BIAS = gpu_shaders.DEPTH_BIAS  # lets a reflector pass the depth test against its own depth
SLOT_STEP = 8  # leaf sizes are rounded up to this many point slots per instance (see draw_groups)


COMPUTE_SHADERS = ("forward_project", "forward_splats", "forward_accumulate", "forward_resolve")
FRAME_SHADERS = ("reflect_points_color", "reflect_points_position", "reflector_composite", "depth_only")


class _Cloud:
    """GPU copy of one source's points (object space, uploaded once)."""

    def __init__(self, src: Source) -> None:
        # The points, then the kd-tree nodes' representatives (level of detail); points' w: the splat's
        # size in sample spacings (1 for a point).
        positions, colors, normals, scale, reach = src.drawable()
        self.points_tex, n1 = texture_rgba32f(np.c_[positions, scale], 1 << POINTS_SHIFT)
        self.colors_tex, n2 = texture_rgba32f(colors, 1 << POINTS_SHIFT)
        nrm = np.zeros((len(positions), 4), np.float32)
        if normals is not None:
            nrm[:, :3] = normals
        nrm[:, 3] = reach  # a representative's radius in sample spacings (its depth spread)
        self.normals_tex, n3 = texture_rgba32f(nrm, 1 << POINTS_SHIFT)
        self.nbytes = n1 + n2 + n3
        self.n_points = len(positions)
        self.max_leaf = int(src.tree.node_count[src.tree.leaves].max())
        self.batches: dict[tuple[str, int], gpu.types.GPUBatch] = {}

    def batch(self, shader_name: str, slots: int) -> gpu.types.GPUBatch:
        """A batch of ``slots`` point slots (one vertex each) for leaves of up to that many points."""
        key = (shader_name, slots)
        if key not in self.batches:
            self.batches[key] = batch_for_shader(
                gpu_shaders.get(shader_name), "POINTS", {"slot": np.arange(slots, dtype=np.int32)}
            )
        return self.batches[key]


def draw_groups(pairs: SourcePairs, max_leaf: int) -> tuple[np.ndarray, list[tuple[int, int, int, int]]]:
    """Order of the pairs for drawing, and groups (roots, slots, first pair, pair count).

    Every instance runs ``slots`` vertices, so pairs are grouped by their leaf size rounded up to a
    multiple of SLOT_STEP: a slot past the leaf's end costs a vertex that does nothing, and this keeps
    those below SLOT_STEP a pair for a few more draw calls. Multi-root cameras come first and draw
    three root slots.
    """
    multi = np.arange(pairs.n_pairs) < pairs.n_multi
    slots = -(-np.maximum(pairs.count, 1) // SLOT_STEP) * SLOT_STEP
    order = np.lexsort((slots, ~multi))
    key = np.stack([multi[order], slots[order]], 1)
    starts = np.flatnonzero(np.r_[True, np.any(key[1:] != key[:-1], axis=1)])
    ends = np.r_[starts[1:], len(order)]
    groups = [
        (3 if key[a, 0] else 1, int(key[a, 1]), int(a), int(b - a)) for a, b in zip(starts, ends, strict=True)
    ]
    return order, groups


def _mat(m: np.ndarray) -> Matrix:
    return Matrix(np.asarray(m, np.float64).tolist())


FORWARD_PATHS = ("auto", "compute", "vertex")
# With GPU culling, the cameras are built in compute too (gpu/construct.py); C3RC_GPU_CONSTRUCTION=0
# builds them in numpy, to compare.
GPU_CONSTRUCTION = os.environ.get("C3RC_GPU_CONSTRUCTION", "1") != "0"
# Pass 1c skips the rays that leave too steeply to meet a mirror (core/horizon.py); C3RC_HORIZON=0
# traces them all, to compare.
HORIZON = os.environ.get("C3RC_HORIZON", "1") != "0"
CULL_PATHS = ("auto", "gpu", "numpy")
SPLAT_RADIUS_PX = (0.5, 12.0)  # compute path: splat radius clamp (a centre within 0.5 px of a pixel's)
FOOTPRINT_SPACINGS = 2.5  # compute path: splat radius in sample spacings (see docs/BENCHMARKS.md)
# Compute path: trace the mirror's second hits (pass 1c) instead of drawing its own points; the
# environment C3RC_SECOND_HITS=0 draws the points instead, to compare.
SECOND_HITS = os.environ.get("C3RC_SECOND_HITS", "1") != "0"
GBUFFER_PIXEL_BYTES = 3 * 16 + 4  # _mirror_surface: position, normal, face (RGBA32F) and depth
SECOND_HIT_T_MIN = 1.0e-4  # of the scene's diagonal: nearer hits are the mirror's own neighbourhood


@dataclass
class _Shadow:
    """The shadow atlas of the frame's lamps and its table (core/shadows.py); no tiles: no shadows."""

    tiles: int = 0
    texture: object = None  # the atlas, TILE_PX x (tiles x TILE_PX)
    table: object = None  # shadow_table's rows
    left_out: int = 0  # shadow-casting lamps that got no tiles
    target: object = None  # keeps the atlas' framebuffer alive with its texture


@dataclass
class _FrameSetup:
    origin: np.ndarray  # world position of the frame's origin (the reflectors' centre)
    cams_tex: object
    work: list[SourceWork]
    models: list[Matrix]  # per work item: object to frame-relative coordinates
    ubo: object
    pos_scale: float  # relative position to [-0.5, 0.5] for the compute path's sums
    lights_tex: object = None  # the lamps table (core.lights.pack_lights), frame-relative positions
    upload_ms: float = 0.0
    env_tex: object = None  # the world image for the reflectors' own points (self-reflection)
    shadow_tex: object = None  # the lamps' shadow atlas (core/shadows.py)
    shadow_tab: object = None  # its table: each lamp's tiles, each tile's view
    shadow_tiles: int = 0  # tiles in shadow_tex; 0: no shadows
    sh: np.ndarray | None = None  # (9, 3) the world's light on the points (_world_light)
    brdf_tex: object = None  # the specular layer's directional albedo (core/specular.albedo_table)
    spacing: list[float] = field(default_factory=list)  # per work item: sample spacing, world units
    rect: tuple[int, int, int, int] | None = None  # the reflectors' screen rectangle (core/mirror_bvh.py)
    hidden_test: bool = False  # one reflector can hide another's cameras (_may_hide): test each base


class ReflectionRenderer:
    """Plans and draws C3RC reflections. Keep one per viewport (or per headless render) and reuse it."""

    def __init__(self, budget_mb: float = 512.0, forward_path: str = "auto", cull_path: str = "auto") -> None:
        """``forward_path``: "compute" (where the GPU runs compute shaders with image atomics),
        "vertex", or "auto" (compute where supported, else vertex; the environment variable
        C3RC_FORWARD_PATH overrides "auto")."""
        if forward_path not in FORWARD_PATHS:
            raise ValueError(f"forward_path must be one of {FORWARD_PATHS}, not {forward_path!r}")
        self._asked_path = forward_path
        if cull_path not in CULL_PATHS:
            raise ValueError(f"cull_path must be one of {CULL_PATHS}, not {cull_path!r}")
        self._asked_cull = cull_path
        self._cull_path: str | None = None
        self._cull_lists = CullLists()  # the GPU culling's list images, kept between frames
        self._constructor = GPUConstructor()  # with GPU culling: the reflector meshes, kept on the GPU
        self._forward_path: str | None = None
        self._compute: ComputeForward | None = None
        self._origin = np.zeros(3)
        self._pos_scale = 1.0
        self.budget_bytes = int(budget_mb * 2**20)
        self._clouds: dict[object, _Cloud] = {}
        self._targets: dict[str, RenderTarget] = {}
        self._plan_key: tuple | None = None
        self._plan: FramePlan | None = None
        self._plan_sources: list[Source] = []  # the plan's sources: the diffuse ones, then mirror points
        self.uploads = 0  # point-cloud uploads so far (tests count them)
        self.last_stats: FrameStats | None = None
        self._ubo: gpu.types.GPUUniformBuf | None = None
        self._surface_ubos: list[gpu.types.GPUUniformBuf] = []  # the composite's, a reflector each
        self._backdrop = Backdrop()  # the headless backdrop's batches (render(backdrop=True))
        # Reflector and occluder meshes by shader and shape (frame.shape_of), with the pose each was built at
        self._batches: dict[tuple, tuple[gpu.types.GPUBatch, np.ndarray]] = {}
        self._batches_used: set[tuple] = set()
        self._gbuffer_batches: dict[object, tuple] = {}  # mirror_gbuffer's, by shape: (bounds, batch, pose)
        self._boxes: dict[object, np.ndarray] = {}  # the reflectors' bounding boxes, by key
        self._gbuffer_batches_used: set[object] = set()
        self.batch_builds = 0  # mesh batches built for keyed geometry (tests count them)
        self._env: tuple[object, gpu.types.GPUTexture] | None = None
        self._world_sh: tuple[object, np.ndarray] | None = None  # the world image's SH, by its key
        self._shadow: tuple[object, _Shadow] | None = None  # the sun's shadow map, by what it shows
        self._frame_setup: _FrameSetup | None = None  # the last frame's (its atlas, world light, origin)
        self._view_lut: tuple[np.ndarray, gpu.types.GPUTexture] | None = None  # the scene's view table
        self._brdf: gpu.types.GPUTexture | None = None  # the specular layer's albedo table
        # [key, MirrorMesh, its two tables, the reflectors' elevation bounds or None, the frame it
        # was made in] for pass 1c
        self._mirror_mesh: list | None = None
        self._frames = 0  # frames drawn (the elevation bounds wait for a second one)
        self._memo: dict = {}  # one frame's shared values, cleared by _setup
        self._gbuffer: tuple | None = None  # pass 1c's reflector surface: (size, framebuffer, textures)
        self._lights: dict[str, tuple[bytes, gpu.types.GPUTexture]] = {}  # lamp tables, by space

    @property
    def forward_path(self) -> str:
        """The forward phase this renderer draws with: "compute" or "vertex" (decided on first use).
        "auto" (and C3RC_FORWARD_PATH) takes the compute path where the GPU has it (sub-pixel splats:
        on the teapot example FLIP 0.024 against the vertex path's 0.067, the latter measured before the
        specular layer), else the vertex path."""
        if self._forward_path is None:
            self._forward_path = _choose_path(
                self._asked_path, "C3RC_FORWARD_PATH", FORWARD_PATHS, "use the vertex path"
            )
        return self._forward_path

    @property
    def cull_path(self) -> str:
        """The backward phase this renderer plans with: "gpu" (gpu/cull.py) or "numpy" (core.culling,
        the reference); "auto" (and C3RC_CULL_PATH) takes the GPU's where it runs compute shaders."""
        if self._cull_path is None:
            self._cull_path = _choose_path(
                self._asked_cull, "C3RC_CULL_PATH", CULL_PATHS, "use numpy culling"
            )
        return self._cull_path

    # -- GPU memory ---------------------------------------------------------------------------------
    @property
    def gpu_bytes(self) -> int:
        return sum(c.nbytes for c in self._clouds.values())

    def _cloud(self, src: Source, live: set) -> _Cloud:
        cloud = self._clouds.get(src.key)
        if cloud is None:
            need = GPU_BYTES_PER_POINT * (len(src.positions) + src.tree.n_nodes)  # points + representatives
            others = sum(c.nbytes for k, c in self._clouds.items() if k in live)
            if others + need > self.budget_bytes:
                raise BudgetError(
                    f"'{src.name}' needs {need / 2**20:.1f} MiB of GPU memory for {len(src.positions)} "
                    "points; "
                    f"with the other objects that exceeds the {self.budget_bytes / 2**20:.0f} MiB budget. "
                    "Lower the point density or raise the budget in the add-on preferences."
                )
            cloud = _Cloud(src)
            self._clouds[src.key] = cloud
            self.uploads += 1
        return cloud

    def free(self) -> None:
        """Drop every GPU buffer (on unregister, file load, or when the overlay turns off)."""
        self._clouds.clear()
        self._targets.clear()
        self._ubo = None
        self._surface_ubos = []
        self._backdrop.free()
        self._batches.clear()
        self._gbuffer_batches.clear()
        self._env = None
        self._shadow = None
        self._frame_setup = None
        self._view_lut = None
        self._brdf = None
        self._mirror_mesh = None
        self._gbuffer = None
        self._lights.clear()
        self._cull_lists.clear()
        self._constructor.free()
        if self._compute is not None:
            self._compute.free()
        self._plan = self._plan_key = None
        self._plan_sources = []

    def forget_plan(self) -> None:
        """Plan the next frame again, as after a camera move: construction and culling run, while what
        the GPU holds (point clouds, kd-tree tables, batches, images) stays, as in the viewport."""
        self._plan = self._plan_key = None

    def pixel_bytes(self) -> int:
        """GPU memory the forward phase holds per viewport pixel besides the render targets: the
        compute path's images and the reflectors' G-buffer (its three RGBA32F targets and depth)."""
        return 0 if self.forward_path != "compute" else PIXEL_BYTES + GBUFFER_PIXEL_BYTES

    # -- CPU phase ----------------------------------------------------------------------------------
    @property
    def draws_mirror_points(self) -> bool:
        """Whether self-reflection draws the reflectors' own points (the vertex path); the compute
        path traces the mirror's second hits instead (frame_sources)."""
        return not (self.forward_path == "compute" and SECOND_HITS)

    def frame_sources(self, inputs: FrameInputs) -> list[Source]:
        """The diffuse sources, then the reflectors' own points where a reflector can see one
        (self-reflection; core/mirror_points.py). The compute path traces the mirror's second hits
        instead (pass 1c): exact, where the points spread thin near a focus of the reflected rays
        and grow the mirror's silhouette (measured on the teapot example: of its mirror pixels,
        12.6 % where Cycles sees the world, 0.2 % traced; the bench's frame 0.6x the time)."""
        if not inputs.self_reflection or not self.draws_mirror_points:
            return list(inputs.sources)
        mirror = inputs.mirror_sources
        if mirror is None:
            mirror = mirror_sources(inputs.reflectors, inputs.sources)
        return [*inputs.sources, *mirror]

    def plan(self, inputs: FrameInputs) -> tuple[FramePlan, bool]:
        """The frame plan, reused when nothing that it depends on changed; returns (plan, reused)."""
        key = (
            np.asarray(inputs.view_proj, np.float64).tobytes(),
            inputs.eye.tobytes(),
            tuple(inputs.viewport),
            inputs.multiple_projections,
            inputs.min_footprint_px,
            inputs.lod_px,
            inputs.max_ray_error_px,
            inputs.thin_px,
            inputs.cull_backfacing_points,
            # A key promises the same vertices and normals: only keyless reflectors are compared whole.
            tuple(
                (r.name, r.key) if r.key is not None else (r.name, r.vertices.tobytes(), r.normals.tobytes())
                for r in inputs.reflectors
            ),
            tuple((s.key, np.asarray(s.matrix_world).tobytes()) for s in inputs.sources),
            inputs.self_reflection,
            None if inputs.mirror_sources is None else tuple(m.key for m in inputs.mirror_sources),
        )
        if key == self._plan_key and self._plan is not None:
            return self._plan, True
        sources = self.frame_sources(inputs)
        gpu_built = self.cull_path == "gpu" and GPU_CONSTRUCTION
        plan = plan_frame(
            inputs.reflectors,
            inputs.eye,
            inputs.view_proj,
            inputs.viewport,
            sources,
            min_footprint_px=inputs.min_footprint_px,
            multiple_projections=inputs.multiple_projections,
            lod_px=inputs.lod_px,
            max_ray_error_px=inputs.max_ray_error_px,
            thin_px=inputs.thin_px,
            cull_backfacing=inputs.cull_backfacing_points,
            culler=partial(gpu_cull_source, lists=self._cull_lists) if self.cull_path == "gpu" else None,
            # The GPU's backward phase implies compute shaders: the cameras are built there too.
            constructor=self._constructor if gpu_built else None,
            screen_share=self._constructor.screen_share if gpu_built else None,
            camera_bounds=self._constructor.camera_bounds if gpu_built else None,
        )
        plan.stats.cull_path = self.cull_path
        plan.stats.valid_ratio_source = cache(
            partial(
                sample_valid_ratio,
                plan,
                [s.drawable()[0] for s in sources],
                [s.matrix_world for s in sources],
                inputs.eye.copy(),
            )
        )
        plan.stats.mirror_points = int(sum(len(s.positions) for s in sources if s.mirror))
        self._plan, self._plan_key, self._plan_sources = plan, key, sources
        return plan, False

    # -- GPU phase ----------------------------------------------------------------------------------
    def _depth_scale(self, inputs: FrameInputs) -> float:
        if "depth_scale" in self._memo:  # asked twice a frame (the frame block, pass 1c's t_min)
            return self._memo["depth_scale"]
        allp = np.concatenate(
            [self._reflector_box(r) for r in inputs.reflectors] + [_world_box(s) for s in inputs.sources]
        )
        self._memo["depth_scale"] = 1.0 / max(float(np.linalg.norm(np.ptp(allp, axis=0))), 1e-9)
        return self._memo["depth_scale"]

    def _reflector_box(self, r: object) -> np.ndarray:
        """(2, 3) the reflector's bounding box, kept by its key (a dense mirror's 200k vertices cost
        9 ms a frame to span again)."""
        hit = self._boxes.get(r.key) if r.key is not None else None
        if hit is None:
            v = np.asarray(r.vertices, np.float64)
            hit = np.stack([v.min(axis=0), v.max(axis=0)]) if len(v) else np.zeros((2, 3))
            if r.key is not None:
                if len(self._boxes) > 64:
                    self._boxes.clear()
                self._boxes[r.key] = hit
        return hit

    def _current_materials(self, inputs: FrameInputs) -> list[Source]:
        """The plan's sources with this frame's materials: a material edit (a specular layer, an
        emission) keeps the plan, whose points and pairs it does not change, but shows at once."""
        now = {(s.key, s.name): s for s in inputs.sources}
        out = []
        for s in self._plan_sources:  # a handful of objects
            new = now.get((s.key, s.name))
            same = new is None or (new.gloss == s.gloss and tuple(new.emission) == tuple(s.emission))
            out.append(s if same else replace(s, gloss=new.gloss, emission=new.emission))
        return out

    def _setup(self, inputs: FrameInputs, plan: FramePlan) -> _FrameSetup:
        """What both forward paths draw from: the camera table, the frame block and each source's share.

        Everything is shifted to the reflectors' centre (in float64, before float32): the shaders work
        near their own origin, so a scene far from the world origin keeps float32's accuracy.
        """
        t0 = time.perf_counter()
        self._memo = {}  # what this frame's steps share (_depth_scale, _mirror_tables)
        boxes = np.stack([self._reflector_box(r) for r in inputs.reflectors])  # kept by key
        lo, hi = boxes[:, 0].min(axis=0), boxes[:, 1].max(axis=0)
        origin = 0.5 * (lo + hi)
        shift = np.eye(4)
        shift[:3, 3] = -origin
        back = np.eye(4)
        back[:3, 3] = origin
        cams = plan.cams
        owner = plan.cam_reflector if plan.cam_reflector is not None else np.zeros(cams.count, np.int64)
        cams_tex = camera_texture(cams.v - origin, cams.d, plan.planar, owner)
        index = {r.name: i for i, r in enumerate(inputs.reflectors)}
        sources = self._current_materials(inputs) if plan is self._plan else self.frame_sources(inputs)
        live = {s.key for s in sources}
        for k in [k for k in self._clouds if k not in live]:
            del self._clouds[k]  # objects gone from the scene release their GPU memory
        work = []
        over_budget = 0
        for src, pairs in zip(sources, plan.sources, strict=True):
            if pairs.n_pairs == 0:
                continue  # no camera sees this object: its buffers stay untouched
            multi = plan.multi[pairs.cam]
            mirror_of = index.get(src.reflector, -1) if src.mirror else -1
            try:
                cloud = self._cloud(src, live)
            except BudgetError:
                if not src.mirror:
                    raise
                over_budget += 1  # the diffuse objects keep the budget; this mirror draws one bounce
                continue
            work.append(SourceWork(src, cloud, pairs, multi, mirror_of))
        plan.stats.mirror_points_over_budget = over_budget
        depth_scale = self._depth_scale(inputs)
        hidden = self._may_hide(inputs)
        shade = (
            inputs.light_dir is not None
            or bool(inputs.lights)
            or any(inputs.ambient)
            or inputs.environment is not None
        )
        lights_tex = self._lights_texture(inputs.lights, origin)
        env_tex = self._environment_texture(inputs)
        sh = self._world_light(inputs)
        shadow = self._shadow_map(inputs, origin)
        plan.stats.unshadowed_lamps = shadow.left_out
        block = C3RC_FRAME.pack(
            shadow_tiles=shadow.tiles,
            **{f"sh{k}": (*sh[k], 0.0) for k in range(9)},
            env_color=(*inputs.background, 1.0 if env_tex is not None else 0.0),
            viewproj=inputs.view_proj @ back,
            eye=(*(inputs.eye - origin), 1.0),
            light_dir=(*inputs.light_dir, 0.0) if inputs.light_dir is not None else (0.0, 0.0, 0.0, 0.0),
            light_color=(*inputs.light_color, 1.0),
            splat_px=inputs.splat_px,
            depth_scale=depth_scale,
            points_shift=POINTS_SHIFT,
            cams_shift=CAMS_SHIFT,
            pairs_shift=PAIRS_SHIFT,
            shade=int(shade),
            cull_backfacing=int(inputs.cull_backfacing_points),
            width=inputs.viewport[0],
            height=inputs.viewport[1],
            r_min_px=SPLAT_RADIUS_PX[0],
            r_max_px=SPLAT_RADIUS_PX[1],
            footprint_k=FOOTPRINT_SPACINGS,
            pos_scale=0.5 * depth_scale,
            lod_px=inputs.lod_px or 0.0,
            n_lights=len(inputs.lights),
            hidden_test=int(hidden),
            thin_px2=0.0 if inputs.thin_px is None else float(inputs.thin_px) ** 2,
        )
        models = [_mat(shift @ np.asarray(w.source.matrix_world, np.float64)) for w in work]
        setup = _FrameSetup(
            origin, cams_tex, work, models, self._frame_ubo(block), 0.5 * depth_scale, lights_tex
        )
        setup.env_tex = env_tex if env_tex is not None else lights_tex  # bound, never read, without one
        setup.shadow_tex = shadow.texture if shadow.texture is not None else lights_tex
        setup.shadow_tab = shadow.table if shadow.table is not None else lights_tex
        setup.shadow_tiles, setup.sh = shadow.tiles, sh
        setup.brdf_tex = self._brdf_texture()
        setup.spacing = [w.source.world_spacing for w in work]
        setup.rect = screen_rect(lo, hi, inputs.view_proj, inputs.viewport)
        setup.hidden_test = hidden
        setup.upload_ms = 1000 * (time.perf_counter() - t0)
        self._frame_setup = setup  # the composite lights a non-metallic layer as the points
        return setup

    def draw_points(self, inputs: FrameInputs, plan: FramePlan, what: str = "color") -> dict:
        """Vertex path: draw the reflected points of every source into the bound framebuffer.

        ``what``: "color" (point colours) or "position" (positions relative to the frame's origin,
        for the AOV). The caller clears the target; depth test LESS with depth writes (push-back) is
        used and restored afterwards.
        """
        shader_name = f"reflect_points_{what}"
        shader = gpu_shaders.get(shader_name)
        setup = self._setup(inputs, plan)
        t1 = time.perf_counter()
        draws = []
        for item in setup.work:
            pairs = item.pairs
            order, groups = draw_groups(pairs, item.cloud.max_leaf)
            rows = np.stack([pairs.cam, pairs.start, pairs.count, np.zeros_like(pairs.cam)], 1)[order]
            draws.append((groups, texture_rgba32f(rows.astype(np.float32), 1 << PAIRS_SHIFT)[0]))
        surface = self._reflector_surface(inputs, setup)
        upload_ms = setup.upload_ms + 1000 * (time.perf_counter() - t1)
        vertices = 0
        with saved_state():
            gpu.state.depth_test_set("LESS")
            gpu.state.depth_mask_set(True)
            gpu.state.blend_set("NONE")
            gpu.state.program_point_size_set(True)
            shader.bind()
            shader.uniform_block("frame", setup.ubo)
            for item, model, spacing, (groups, pairs_tex) in zip(
                setup.work, setup.models, setup.spacing, draws, strict=True
            ):
                shader.uniform_float("model", model)
                shader.uniform_sampler("points_tex", item.cloud.points_tex)
                shader.uniform_sampler("colors_tex", item.cloud.colors_tex)
                shader.uniform_sampler("cams_tex", setup.cams_tex)
                shader.uniform_sampler("pairs_tex", pairs_tex)
                shader.uniform_sampler("normals_tex", item.cloud.normals_tex)
                shader.uniform_sampler("lights_tex", setup.lights_tex)
                shader.uniform_sampler("env_tex", setup.env_tex)
                shader.uniform_sampler("shadow_tex", setup.shadow_tex)
                shader.uniform_sampler("shadow_tab", setup.shadow_tab)
                shader.uniform_sampler("brdf_tex", setup.brdf_tex)
                shader.uniform_int("mirror", item.source.mirror)
                shader.uniform_int("mirror_of", item.mirror_of)
                # bound, never read, without a surface to test against
                shader.uniform_sampler("gbuf_position", surface[0] if surface is not None else setup.env_tex)
                shader.uniform_sampler("gbuf_face", surface[2] if surface is not None else setup.env_tex)
                shader.uniform_float("spacing", spacing)
                if what == "color":  # the position pass does not shade (its compiler drops the uniform)
                    shader.uniform_float("gloss", item.source.gloss_uniform())
                    shader.uniform_float("emission", (*item.source.emission, 0.0))
                # Cameras that may show a point more than once draw three root slots, the others one.
                for roots, slots, first, n in groups:
                    shader.uniform_int("roots", roots)
                    batch = item.cloud.batch(shader_name, slots)
                    with GPU_CLOCK:
                        batch.draw_instanced(shader, instance_start=first * roots, instance_count=n * roots)
                    vertices += n * roots * slots
        self._origin = setup.origin
        return {"upload_ms": upload_ms, "shader_vertices": int(vertices), "forward_path": "vertex"}

    def forward_compute(
        self, inputs: FrameInputs, plan: FramePlan, positions: bool = True
    ) -> tuple[object, object, dict]:
        """Compute path: (reflection texture, relative-position texture, stats) of the frame; with
        ``positions`` False the position texture holds no positions (nothing reads them)."""
        setup = self._setup(inputs, plan)
        if self._compute is None:
            self._compute = ComputeForward()
        t0 = time.perf_counter()
        surface = self._reflector_surface(inputs, setup)
        second_hits = self._second_hits(inputs, plan, setup, surface)
        setup.upload_ms += 1000 * (time.perf_counter() - t0)
        color, position, info = self._compute.run(
            ComputeFrame(
                setup.work,
                setup.cams_tex,
                setup.ubo,
                inputs.viewport,
                setup.models,
                setup.spacing,
                setup.lights_tex,
                setup.env_tex,
                setup.shadow_tex,
                setup.shadow_tab,
                setup.brdf_tex,
                second_hits,
                setup.rect,
                surface,
                thinning=inputs.thin_px is not None,
                rep_px=inputs.lod_px,
                positions=positions,
            )
        )
        self._origin, self._pos_scale = setup.origin, setup.pos_scale
        stats = {"upload_ms": setup.upload_ms, "shader_vertices": info["invocations"]}
        stats["forward_path"] = "compute"
        return (
            color,
            position,
            {
                **stats,
                "splat_records": info["splat_records"],
                "second_hits": info.get("second_hits", 0),
                "second_hits_skipped": info.get("second_hits_skipped", 0),
                "probe_thinned": info.get("probe_thinned", 0),
                "probe_representatives": info.get("probe_representatives", 0),
            },
        )

    @staticmethod
    def _may_hide(inputs: FrameInputs) -> bool:
        """Whether one reflector can hide another's cameras, or a part of itself: several
        reflectors, a two-sided one (its far wall faces the eye from inside), or one that is not
        convex (the viewport: until its cached convexity test is known). Not one convex one-sided
        mirror: its back faces make no cameras."""
        refl = inputs.reflectors
        # The viewport never tests convexity in its draw callback: its points' job caches it.
        mirrors = seeing_themselves(refl, build=inputs.mirror_sources is None)
        return not (len(refl) == 1 and not refl[0].two_sided and mirrors == [])

    def _reflector_surface(self, inputs: FrameInputs, setup: _FrameSetup) -> tuple | None:
        """The reflectors' nearest surface per pixel (_mirror_surface) where one can hide another's
        cameras (the frame's hidden_test, from _may_hide), else None."""
        return self._mirror_surface(inputs, setup.origin) if setup.hidden_test else None

    def _second_hits(
        self, inputs: FrameInputs, plan: FramePlan, setup: _FrameSetup, surface: tuple | None
    ) -> SecondHits | None:
        """Pass 1c's inputs: the reflectors that can show in a reflector as one hierarchy (kept
        through their rigid moves, _mirror_tables) and their nearest surface per pixel (``surface``,
        from _reflector_surface); None without any (or with self-reflection off)."""
        tables = self._mirror_tables(inputs, setup.origin)
        if tables is None or surface is None:
            return None
        mesh, nodes_tex, slots_tex, _, to_bvh = tables
        view_proj = np.asarray(inputs.view_proj, np.float64) @ _translation(setup.origin)
        rect = screen_rect(mesh.bvh.lo[0], mesh.bvh.hi[0], view_proj @ np.linalg.inv(to_bvh), inputs.viewport)
        t_min = SECOND_HIT_T_MIN / self._depth_scale(inputs)
        # Every reflector is one of them (another exists, or the one is not convex): the surface is theirs.
        position, normal, face = surface
        return SecondHits(
            nodes_tex,
            slots_tex,
            mesh.bvh.leaf_size,
            mesh.bvh.n_leaves,
            rect,
            _mat(np.linalg.inv(view_proj)),
            _mat(to_bvh),
            t_min,
            int(inputs.glossy_bounces),
            position,
            normal,
            face,
        )

    def _mirror_tables(self, inputs: FrameInputs, origin: np.ndarray) -> tuple | None:
        """(MirrorMesh, its nodes' and slots' textures, per reflector its triangles' bounds on the
        elevation at which they see a mirror, the map from the frame's relative coordinates to the
        hierarchy's) of the reflectors that can show in a reflector. Made again only when a
        reflector's shape or their placement relative to each other changes: a rigid move of them
        all (one mirror moving, the frame's origin moving with it) changes the map alone. None without
        any, or where no second hit is traced (self-reflection off)."""
        if not inputs.self_reflection or not SECOND_HITS:
            return None
        memo = ("mirror_tables", origin.tobytes())
        if memo not in self._memo:  # asked twice a frame (the G-buffer, pass 1c)
            self._memo[memo] = self._make_mirror_tables(inputs, origin)
        return self._memo[memo]

    def _make_mirror_tables(self, inputs: FrameInputs, origin: np.ndarray) -> tuple | None:
        mirrors = seeing_themselves(inputs.reflectors, build=inputs.mirror_sources is None)
        if not mirrors:
            return None
        shapes = [shape_of(r) for r in inputs.reflectors]
        first = shapes[0][1]
        key = (
            tuple((k, r.tint) for (k, _), r in zip(shapes, inputs.reflectors, strict=True)),
            tuple(any(r is m for m in mirrors) for r in inputs.reflectors),
            _relative_poses([p for _, p in shapes]),
            HORIZON,
        )
        if self._mirror_mesh is None or self._mirror_mesh[0] != key or any(k is None for k, _ in shapes):
            shifted = [replace(r, vertices=np.asarray(r.vertices, np.float64) - origin) for r in mirrors]
            mesh = MirrorMesh.of(shifted)
            nodes, slots = mesh.tables()
            width = 1 << MIRROR_TABLE_SHIFT
            nodes_tex, slots_tex = texture_rgba32f(nodes, width)[0], texture_rgba32f(slots, width)[0]
            # Built in the relative coordinates of this frame and this placement of the first reflector.
            self._mirror_mesh = [key, mesh, nodes_tex, slots_tex, None, self._frames, first, origin.copy()]
        entry = self._mirror_mesh
        # relative now -> world now -> (the first reflector's move undone) world then -> relative then
        to_bvh = _translation(-entry[7]) @ entry[6] @ np.linalg.inv(first) @ _translation(origin)
        if entry[4] is None and HORIZON and entry[5] < self._frames:
            # The bounds pay off over frames, not in one (the bench's teapot: 39 ms once, about 20 a
            # frame saved): made on the second frame that sees these reflectors' shapes, so a single
            # headless frame traces every ray instead.
            mesh, nodes_tex, slots_tex = entry[1:4]
            # The trace skips hits nearer than SECOND_HIT_T_MIN of the scene's diagonal, which holds
            # the reflectors': their own diagonal's share is never more.
            allv = np.concatenate([np.asarray(r.vertices, np.float64) for r in inputs.reflectors])
            t_min = SECOND_HIT_T_MIN * float(np.linalg.norm(np.ptp(allv, axis=0)))
            entry[4] = [
                gpu_elevation_bounds(
                    _apply(to_bvh, np.asarray(r.vertices, np.float64) - origin)[np.asarray(r.faces)],
                    nodes_tex,
                    slots_tex,
                    mesh.bvh.leaf_size,
                    mesh.bvh.n_leaves,
                    t_min,
                )
                for r in inputs.reflectors
            ]
        mesh, nodes_tex, slots_tex, bounds = entry[1:5]
        return mesh, nodes_tex, slots_tex, bounds or [None] * len(inputs.reflectors), to_bvh

    def _gbuffer_batch(self, r: Reflector, elev: np.ndarray | None) -> tuple[gpu.types.GPUBatch, np.ndarray]:
        """The reflector's triangles for mirror_gbuffer, unindexed: each corner carries its triangle's
        elevation bound (``elev``; None: 1, always traced) and its sidedness. Kept while its shape
        (frame.shape_of) and bounds stay: (the batch, the rigid motion to this frame's vertices). By
        name too: copies of one shape (linked duplicates) see the mirrors from elsewhere, so their
        bounds differ."""
        shape, pose = shape_of(r)
        shape = None if shape is None else (shape, r.name)
        hit = self._gbuffer_batches.get(shape) if shape is not None else None
        if hit is not None and hit[0] is elev:
            self._gbuffer_batches_used.add(shape)
            return hit[1], pose @ np.linalg.inv(hit[2])
        f = np.asarray(r.faces, np.int64).ravel()
        e = np.ones(len(f) // 3, np.float32) if elev is None else np.asarray(elev, np.float32)
        batch = batch_for_shader(
            gpu_shaders.get("mirror_gbuffer"),
            "TRIS",
            {
                "pos": np.ascontiguousarray(np.asarray(r.vertices, np.float32)[f]),
                "nrm": np.ascontiguousarray(np.asarray(r.normals, np.float32)[f]),
                "elev": np.ascontiguousarray(np.repeat(e, 3)),
                "sided": np.full(len(f), 1.0 if r.two_sided else 0.0, np.float32),
            },
        )
        if shape is not None:
            self._gbuffer_batches[shape] = (elev, batch, pose)
            self._gbuffer_batches_used.add(shape)
            self.batch_builds += 1
        return batch, np.eye(4)

    def _mirror_surface(
        self, inputs: FrameInputs, origin: np.ndarray
    ) -> tuple[gpu.types.GPUTexture, gpu.types.GPUTexture, gpu.types.GPUTexture]:
        """The reflectors' nearest surface per pixel, rasterised (mirror_gbuffer): relative position
        (w 1 from the front, 2 from behind, 0 none), smooth normal (w 1 two-sided) and the
        triangle's own normal."""
        w, h = inputs.viewport
        if self._gbuffer is None or self._gbuffer[0] != (w, h):
            position, normal, face = (gpu.types.GPUTexture((w, h), format="RGBA32F") for _ in range(3))
            depth = gpu.types.GPUTexture((w, h), format="DEPTH_COMPONENT32F")
            fb = gpu.types.GPUFrameBuffer(depth_slot=depth, color_slots=(position, normal, face))
            self._gbuffer = ((w, h), fb, position, normal, face, depth)
        _, fb, position, normal, face, _ = self._gbuffer
        shader = gpu_shaders.get("mirror_gbuffer")
        viewport = gpu.state.viewport_get()
        # Only the position's w says where a reflector is: the normal and face targets are read
        # only there, where this frame's fragment wrote all three, so they keep last frame's
        # elsewhere (clearing all three cost 3-5 ms a 512 x 512 frame, one about 1).
        position.clear(format="FLOAT", value=(0.0, 0.0, 0.0, 0.0))
        with fb.bind(), saved_state():
            fb.clear(depth=1.0)
            gpu.state.viewport_set(0, 0, w, h)
            gpu.state.depth_test_set("LESS_EQUAL")
            gpu.state.depth_mask_set(True)
            gpu.state.blend_set("NONE")
            shader.bind()
            view_proj = np.asarray(inputs.view_proj, np.float64)
            tables = self._mirror_tables(inputs, origin)
            for k, r in enumerate(inputs.reflectors):
                batch, motion = self._gbuffer_batch(r, None if tables is None else tables[3][k])
                shader.uniform_float("viewproj", _mat(view_proj @ motion))
                shader.uniform_float("model", _mat(_translation(-origin) @ motion))  # to relative
                with GPU_CLOCK:
                    batch.draw(shader)
        gpu.state.viewport_set(*viewport)
        return position, normal, face

    def _brdf_texture(self) -> gpu.types.GPUTexture:
        """The specular layer's albedo table, ALBEDO_NV texels wide, a row per roughness (made once)."""
        if self._brdf is None:
            table = albedo_table()
            rows = np.zeros(table.shape[:2] + (4,), np.float32)
            rows[..., :2] = table
            self._brdf = texture_rgba32f(rows.reshape(-1, 4), table.shape[1])[0]
        return self._brdf

    def _surface_ubo(self, k: int, block: np.ndarray) -> gpu.types.GPUUniformBuf:
        """The composite's block for the frame's k-th reflector, updated in place (one buffer each: on
        Vulkan an update may land before the frame's earlier draws run)."""
        data = gpu.types.Buffer("FLOAT", block.size, block)
        while len(self._surface_ubos) <= k:
            self._surface_ubos.append(gpu.types.GPUUniformBuf(data))
        self._surface_ubos[k].update(data)
        return self._surface_ubos[k]

    def _frame_ubo(self, block: np.ndarray) -> gpu.types.GPUUniformBuf:
        """The one frame uniform buffer, updated in place (made once per renderer)."""
        data = gpu.types.Buffer("FLOAT", block.size, block)
        if self._ubo is None:
            self._ubo = gpu.types.GPUUniformBuf(data)
        else:
            self._ubo.update(data)
        return self._ubo

    def _mesh_batch(
        self,
        shader_name: str,
        mesh: Reflector | Occluder,
        normals: np.ndarray | None = None,
    ) -> tuple[gpu.types.GPUBatch, np.ndarray]:
        """A TRIS batch of ``mesh``'s vertices (and ``normals``), kept while frames name the same shape
        (frame.shape_of: its key, or its shape key through rigid moves; None: built for this draw
        only): (the batch, the rigid motion from the vertices it holds to this frame's, identity
        unless the shape moved since it was built)."""
        shape, pose = shape_of(mesh)
        key = None if shape is None else (shader_name, shape)
        hit = self._batches.get(key) if key is not None else None
        if hit is not None:
            self._batches_used.add(key)
            return hit[0], pose @ np.linalg.inv(hit[1])
        attrs = {"pos": np.ascontiguousarray(mesh.vertices, np.float32)}
        if normals is not None:
            attrs["nrm"] = np.ascontiguousarray(normals, np.float32)
        batch = batch_for_shader(
            gpu_shaders.get(shader_name), "TRIS", attrs, indices=np.ascontiguousarray(mesh.faces, np.int32)
        )
        if key is not None:
            self._batches[key] = (batch, pose)
            self._batches_used.add(key)
            self.batch_builds += 1
        return batch, np.eye(4)

    def _end_frame(self) -> None:
        self._frames += 1
        # Batches no frame used since the last end are of moved, edited or deleted objects: let them go.
        for k in [k for k in self._batches if k not in self._batches_used]:
            del self._batches[k]
        self._batches_used = set()
        self._backdrop.end_frame()
        for k in [k for k in self._gbuffer_batches if k not in self._gbuffer_batches_used]:
            del self._gbuffer_batches[k]
        self._gbuffer_batches_used = set()

    def _environment_texture(self, inputs: FrameInputs) -> gpu.types.GPUTexture | None:
        """The world image as a texture, uploaded again only when its key changes."""
        env = inputs.environment
        if env is None:
            return None
        key = inputs.environment_key
        if key is None or self._env is None or self._env[0] != key:
            h, w = env.shape[:2]
            tex = gpu.types.GPUTexture(
                (w, h),
                format="RGBA32F",
                data=gpu.types.Buffer("FLOAT", env.size, env.astype(np.float32).ravel()),
            )
            self._env = (key, tex) if key is not None else None
            return tex
        return self._env[1]

    def _shadow_map(self, inputs: FrameInputs, origin: np.ndarray) -> _Shadow:
        """The shadow atlas of every shadow-casting lamp over every occluder (frame-relative), drawn
        again only when the lamps, the occluders or the frame's origin change (not on a camera move)."""
        lights = [replace(li, position=np.asarray(li.position, np.float64) - origin) for li in inputs.lights]
        if not inputs.shadows or not any(li.shadow for li in lights):
            return _Shadow()
        occluders = inputs.occluders or _reflector_occluders(inputs)
        keys = tuple(o.key for o in occluders)
        placed = tuple(o.to_world().tobytes() for o in occluders)
        key = (pack_lights(lights).tobytes(), origin.tobytes(), keys, placed)
        if self._shadow is not None and self._shadow[0] == key and None not in keys:
            return self._shadow[1]
        # What receives shadows (every source's box) lies inside the tiles too.
        pts = [o.world_vertices() for o in occluders] + [_world_box(s) for s in self.frame_sources(inputs)]
        tiles, left = shadow_tiles(lights, np.concatenate(pts) - origin)
        if not tiles:
            return _Shadow(left_out=left)
        shift = np.eye(4)
        shift[:3, 3] = -origin
        target = RenderTarget(TILE_PX * len(tiles), TILE_PX, format="R32F")
        shader = gpu_shaders.get("shadow_depth")
        viewport = gpu.state.viewport_get()
        with target.bind(), saved_state():
            target.clear((3.0e38, 3.0e38, 3.0e38, 1.0))  # farther than anything
            gpu.state.depth_test_set("LESS")
            gpu.state.depth_mask_set(True)
            gpu.state.blend_set("NONE")
            shader.bind()
            for k, tile in enumerate(tiles):  # at most MAX_TILES
                gpu.state.viewport_set(k * TILE_PX, 0, TILE_PX, TILE_PX)
                # The lamp in world space: distances are taken to the shifted-back lamp position.
                lamp = (*(tile.position + origin), 1.0) if tile.kind == PERSPECTIVE else (0.0, 0.0, 0.0, 0.0)
                shader.uniform_float("lamp", lamp)
                for o in occluders:
                    batch, motion = self._mesh_batch("shadow_depth", o)
                    m = o.to_world() @ motion
                    shader.uniform_float("viewproj", _mat(tile.matrix @ shift @ m))
                    for axis, name in enumerate(("model_x", "model_y", "model_z")):  # its world position
                        shader.uniform_float(name, tuple(m[axis]))
                    with GPU_CLOCK:
                        batch.draw(shader)
        gpu.state.viewport_set(*viewport)
        rows = shadow_table(tiles, len(lights))
        table = texture_rgba32f(rows.reshape(-1, 4), rows.shape[1])[0]
        shadow = _Shadow(len(tiles), target.color, table, left, target)
        self._shadow = (key, shadow)
        return shadow

    def _world_light(self, inputs: FrameInputs) -> np.ndarray:
        """(9, 3) the world's diffuse light on the points (core.irradiance): an environment image's
        irradiance (projected once per image key), else the uniform ``ambient``."""
        if inputs.environment is None:
            return irradiance_coefficients(uniform_sh(inputs.ambient))
        key = inputs.environment_key
        if key is not None and self._world_sh is not None and self._world_sh[0] == key:
            return self._world_sh[1]
        sh = irradiance_coefficients(radiance_sh(inputs.environment))
        self._world_sh = (key, sh) if key is not None else None
        return sh

    def composite(
        self, inputs: FrameInputs, reflection_tex: gpu.types.GPUTexture, path: str = "vertex"
    ) -> None:
        """Draw the reflectors into the bound framebuffer, depth-tested against what it holds.

        The vertex path's fixed splats leave gaps that the composite fills from neighbours; the compute
        path's splats close them by their footprint, so nothing is filled (silhouettes do not grow)."""
        hole_radius = inputs.hole_radius if path == "vertex" else 0
        env_tex = self._environment_texture(inputs)
        lights_tex = self._lights_texture(inputs.lights)
        lit = self._composite_light(inputs, lights_tex)
        with saved_state():
            gpu.state.depth_test_set("LESS_EQUAL")
            gpu.state.depth_mask_set(False)
            gpu.state.blend_set("NONE")
            for k, r in enumerate(inputs.reflectors):
                shader = gpu_shaders.get(composite_shader(inputs, r, path))  # compiled for what it shows
                batch, motion = self._mesh_batch("reflector_composite", r, r.normals)
                shader.bind()
                # Its batch moved rigidly to where it is: clip coordinates as depth_only's (the same
                # matrix product, so the depths meet), world ones for the shading.
                shader.uniform_float("viewproj", _mat(np.asarray(inputs.view_proj, np.float64) @ motion))
                shader.uniform_float("model", _mat(motion))
                surface = C3RC_SURFACE.pack(
                    tint=(*r.tint[:3], r.metallic),
                    env_color=(*inputs.background, 0.0),
                    eye=(*inputs.eye, r.ior),
                    params=(float(hole_radius), float(r.roughness), float(len(inputs.lights)), DEPTH_BIAS),
                    **lit["block"],
                )
                shader.uniform_block("surface", self._surface_ubo(k, surface))
                # Every declared sampler is bound, used or not (Vulkan draws need them all).
                shader.uniform_sampler("view_lut_tex", self._view_lut_texture(inputs.view_lut) or lights_tex)
                shader.uniform_sampler("reflection_tex", reflection_tex)
                shader.uniform_sampler("lights_tex", lights_tex)
                shader.uniform_sampler("env_tex", env_tex if env_tex is not None else reflection_tex)
                shader.uniform_sampler("shadow_tex", lit["shadow_tex"])
                shader.uniform_sampler("shadow_tab", lit["shadow_tab"])
                with GPU_CLOCK:
                    batch.draw(shader)

    def _composite_light(self, inputs: FrameInputs, lights_tex: gpu.types.GPUTexture) -> dict:
        """What lights a non-metallic reflector's diffuse layer and a rough mirror's lamps: this frame's
        shadow atlas, its origin and the world's SH light, as the forward phase lit the points (its
        _setup); without one, the world alone, unshadowed."""
        setup = self._frame_setup
        if setup is None or setup.sh is None:
            sh, origin, tiles, tex, tab = self._world_light(inputs), np.zeros(3), 0, lights_tex, lights_tex
        else:
            sh, origin, tiles = setup.sh, setup.origin, setup.shadow_tiles
            tex, tab = setup.shadow_tex, setup.shadow_tab
        block = {f"sh{k}": (*sh[k], 0.0) for k in range(9)}
        block["origin"] = (*np.asarray(origin, np.float64), float(tiles))
        return {"block": block, "shadow_tex": tex, "shadow_tab": tab}

    def _view_lut_texture(self, lut: np.ndarray | None) -> gpu.types.GPUTexture | None:
        """The scene's view table (core/view_lut.py) as a texture, uploaded when it changes."""
        if lut is None:
            return None
        if self._view_lut is None or self._view_lut[0] is not lut:  # one array per view setting
            size = lut.shape[0]
            img = np.asarray(lut, np.float32).transpose(1, 0, 2, 3).reshape(size, size * size, 3)
            rgba = np.concatenate([img, np.ones((size, size * size, 1), np.float32)], axis=-1)
            tex = gpu.types.GPUTexture(
                (size * size, size), format="RGBA32F", data=gpu.types.Buffer("FLOAT", rgba.size, rgba.ravel())
            )
            self._view_lut = (lut, tex)
        return self._view_lut[1]

    def _lights_texture(self, lights: list, origin: np.ndarray | None = None) -> gpu.types.GPUTexture:
        """The lamp table (core.lights.pack_lights), positions relative to ``origin`` (default: world);
        uploaded when the table changes (the forward phase's and the composite's are kept apart)."""
        if origin is not None:
            lights = [replace(li, position=np.asarray(li.position, np.float64) - origin) for li in lights]
        rows = pack_lights(lights).reshape(-1, 4) if lights else np.zeros((4, 4), np.float32)
        slot = "world" if origin is None else "frame"
        cached = self._lights.get(slot)
        if cached is None or cached[0] != rows.tobytes():
            cached = (rows.tobytes(), texture_rgba32f(rows, 4)[0])
            self._lights[slot] = cached
        return cached[1]

    def draw_depth(self, inputs: FrameInputs, meshes: list[Occluder], color: bool) -> None:
        """Depth (and, if ``color``, white) of ``meshes`` into the bound framebuffer."""
        shader = gpu_shaders.get("depth_only")
        with saved_state():
            gpu.state.depth_test_set("LESS_EQUAL")
            gpu.state.depth_mask_set(True)
            gpu.state.color_mask_set(color, color, color, color)
            shader.bind()
            view_proj = np.asarray(inputs.view_proj, np.float64)
            shader.uniform_float("color", (1.0, 1.0, 1.0, 1.0))
            for m in meshes:
                batch, motion = self._mesh_batch("depth_only", m)
                shader.uniform_float("viewproj", _mat(view_proj @ m.to_world() @ motion))
                with GPU_CLOCK:
                    batch.draw(shader)

    def draw_backdrop(self, inputs: FrameInputs, occluders: list[Occluder]) -> int:
        """The diffuse meshes (occluders with a look) into the bound framebuffer, which holds their
        depth (draw_depth), shaded as this frame's points are (after the forward phase: its frame
        block, lamps and shadow atlas), over the world's image where it has one; returns how many."""
        setup = self._frame_setup
        if setup is None:
            return 0
        lut_tex = self._view_lut_texture(inputs.view_lut) or setup.lights_tex  # bound, read or not
        if inputs.environment is not None:  # the world's image where no surface is, as Cycles' camera
            # rays see it: the frame's own upload of it (setup.env_tex)
            inv = np.linalg.inv(np.asarray(inputs.view_proj, np.float64))
            world = {"env_tex": setup.env_tex, "view_lut_tex": lut_tex, "lights_tex": setup.lights_tex}
            self._backdrop.draw_world(inv, display_output(inputs), world, _mat)
        samplers = {
            "lights_tex": setup.lights_tex,
            "shadow_tex": setup.shadow_tex,
            "shadow_tab": setup.shadow_tab,
            "brdf_tex": setup.brdf_tex,
            "view_lut_tex": lut_tex,
        }
        to_frame = _translation(-np.asarray(setup.origin, np.float64))
        view_proj, output = inputs.view_proj, display_output(inputs)
        return self._backdrop.draw(occluders, view_proj, to_frame, output, setup.ubo, samplers, _mat)

    # -- whole frames -------------------------------------------------------------------------------
    def draw(self, inputs: FrameInputs) -> dict:
        """Viewport path: composite reflections into the bound framebuffer, which holds the scene depth."""
        t0 = time.perf_counter()
        plan, reused = self.plan(inputs)
        if self.forward_path == "compute":
            reflection, _position, gpu_stats = self.forward_compute(inputs, plan, positions=False)
        else:
            target = self._target(inputs.viewport)
            with target.bind():
                target.clear()
                gpu_stats = self.draw_points(inputs, plan)
            reflection = target.color
        self.composite(inputs, reflection, gpu_stats["forward_path"])
        stats = self._stats(plan, reused, gpu_stats, t0)
        self.last_stats = stats
        self._end_frame()
        return stats

    def _target(self, size: tuple[int, int], name: str = "reflection", fmt: str = "RGBA16F") -> RenderTarget:
        """A render target kept between frames while the view keeps its size: the viewport's reflection,
        a headless frame's image and reflection (making them cost about a millisecond a frame)."""
        target = self._targets.get(name)
        if target is None or target.size != tuple(size):
            target = self._targets[name] = RenderTarget(*size, format=fmt)
        return target

    def warm_up(self, inputs: FrameInputs | None = None, backdrop: bool = False) -> float:
        """Compile every shader now (ms spent), so frame timings do not include shader compilation;
        with ``inputs``, the composite's variants that frame draws with too, and with ``backdrop``
        the backdrop's."""
        t0 = time.perf_counter()
        compute = COMPUTE_SHADERS if self.forward_path == "compute" else ()
        names = FRAME_SHADERS + compute + (("cull_level",) if self.cull_path == "gpu" else ())
        if inputs is not None:
            names += tuple({composite_shader(inputs, r, self.forward_path) for r in inputs.reflectors})
        if inputs is not None and backdrop:
            looks = {o.look.textured for o in inputs.occluders if o.look is not None}
            names += tuple(gpu_shaders.backdrop_name(display_output(inputs), t) for t in looks)
            if inputs.environment is not None:
                names += (gpu_shaders.backdrop_name(display_output(inputs), world=True),)
        for name in names:
            gpu_shaders.get(name)
        return 1000 * (time.perf_counter() - t0)

    def render(
        self,
        inputs: FrameInputs,
        scene_image: np.ndarray | None = None,
        aov: bool = False,
        backdrop: bool = False,
    ) -> dict:
        """Headless path: returns {"image": (H, W, 4) display RGBA, "position": (H, W, 3) or None
        (NaN where no diffuse point shows), "self_reflection": (H, W) bool or None (the mirror shows
        its own points there), "stats": FrameStats}, rows with row 0 at the TOP; the last two with
        ``aov``. ``scene_image`` (H, W, 4, display values, row 0 at the top) is the backdrop; else,
        with ``backdrop``, the renderer draws the diffuse meshes (draw_backdrop) over the background
        colour; else the background colour alone."""
        compile_ms = self.warm_up(inputs, backdrop=backdrop and scene_image is None)
        t0 = time.perf_counter()
        waited0 = GPU_CLOCK.seconds
        plan, reused = self.plan(inputs)
        w, h = inputs.viewport
        occluders = inputs.occluders or _reflector_occluders(inputs)
        final = self._target((w, h), "frame", "RGBA32F")
        position_tex = None
        if self.forward_path == "compute":
            reflection, position_tex, gpu_stats = self.forward_compute(inputs, plan, positions=aov)
            sync(reflection)  # GPU sync, so the projection time is honest
        else:
            refl = self._target((w, h), "frame reflection", "RGBA32F")
            with refl.bind():
                refl.clear()
                gpu_stats = self.draw_points(inputs, plan)
                read_pixels(refl.framebuffer, 1, 1)  # GPU sync, so the projection time is honest
            reflection = refl.color
        t_proj = time.perf_counter()
        with final.bind():
            bg = _display(np.asarray(inputs.background), inputs.srgb, inputs.view_lut)
            final.clear((*bg, 1.0))
            if scene_image is not None:
                _draw_image(scene_image)
            self.draw_depth(inputs, occluders, color=False)
            if scene_image is None and backdrop:  # over the depth: each pixel shaded once
                self.draw_backdrop(inputs, occluders)
            self.composite(inputs, reflection, gpu_stats["forward_path"])
            image = final.read()
        t_comp = time.perf_counter()
        waited = GPU_CLOCK.seconds - waited0
        position = mirror = None
        if aov:  # read back only when asked: about 30 ms a frame on llvmpipe
            position, mirror = self._position_aov(inputs, plan, occluders, position_tex)
        stats = self._stats(plan, reused, gpu_stats, t0)
        stats.self_reflection_px = int(np.count_nonzero(mirror)) if mirror is not None else None
        stats.times_ms["projection_raster"] = 1000 * (t_proj - t0) - stats.times_ms["cpu_plan"]
        stats.times_ms["composite"] = 1000 * (t_comp - t_proj)
        stats.times_ms["total"] = 1000 * (t_comp - t0)
        stats.times_ms["shader_compile"] = compile_ms
        # The frame's wall time split: in calls that run or wait for GPU work, and the CPU's own.
        stats.gpu_ms = 1000 * waited
        stats.cpu_ms = stats.times_ms["total"] - stats.gpu_ms
        self.last_stats = stats
        self._end_frame()
        return {
            "image": image,
            "position": position if aov else None,
            "self_reflection": mirror if aov else None,
            "stats": stats,
        }

    def _position_aov(
        self, inputs: FrameInputs, plan: FramePlan, occluders: list, computed: object | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(world positions of the diffuse points shown, NaN elsewhere; where the mirror's own points
        show), both within the visible reflectors, row 0 at the top."""
        w, h = inputs.viewport
        if computed is not None:  # the compute path's resolved sums: relative and scaled
            p = read_texture(computed)[::-1]
            p = np.concatenate([(p[..., :3] - 0.5) / self._pos_scale, p[..., 3:]], axis=-1)
        else:
            pos = RenderTarget(w, h)
            with pos.bind():
                pos.clear()
                self.draw_points(inputs, plan, what="position")
                p = pos.read()
        mask = RenderTarget(w, h)
        with mask.bind():
            mask.clear()
            self.draw_depth(inputs, occluders, color=False)
            self.draw_depth(inputs, _reflector_occluders(inputs), color=True)
            m = mask.read()
        visible = m[..., 3] > 0
        mirror = visible & (p[..., 3] > 1.5)  # alpha / w: 1 a diffuse point, 2 a reflector's own point
        shown = visible & (p[..., 3] > 0) & ~mirror
        world = p[..., :3].astype(np.float64) + self._origin  # the forward phase works relative to it
        return np.where(shown[..., None], world, np.nan).astype(np.float32), mirror

    def _stats(self, plan: FramePlan, reused: bool, gpu_stats: dict, t0: float) -> FrameStats:
        s = replace(plan.stats, skipped=dict(plan.stats.skipped))
        times = {
            "construction": 0.0 if reused else plan.construction_ms,
            "culling": 0.0 if reused else plan.culling_ms,
            "upload": gpu_stats["upload_ms"],
        }
        times["cpu_plan"] = times["construction"] + times["culling"]
        times["total"] = 1000 * (time.perf_counter() - t0)
        s.times_ms = times
        s.shader_vertices = gpu_stats["shader_vertices"]
        s.forward_path = gpu_stats["forward_path"]
        s.splat_records = gpu_stats.get("splat_records", 0)
        s.thinned_points += gpu_stats.get("probe_thinned", 0)
        s.representatives += gpu_stats.get("probe_representatives", 0)
        s.second_hits = gpu_stats.get("second_hits", 0)
        s.second_hits_skipped = gpu_stats.get("second_hits_skipped", 0)
        s.leave_out = {
            "reused_candidates": reused,
            "backfacing": s.skipped.get("backfacing", 0) > 0,
            "off_screen": s.skipped["off_screen"] > 0,
            "environment_fallback": s.skipped["small_footprint"] > 0,
            "coarse_reflector": s.coarse_reflectors > 0,  # cameras on clustered patches (reflector_lod)
            "planar_pinhole": s.planar_cameras > 0,
            "single_root": s.single_root_cameras > 0,
            "untouched_sources": s.sources_untouched > 0,
            "no_mirror_points": s.mirror_points == 0,  # none drawn (compute path: traced instead)
            "no_second_hits": s.second_hits == 0,  # none traced (vertex path, or none seen)
        }
        s.uploads_total = self.uploads
        return s


def _choose_path(asked: str, env: str, paths: tuple[str, ...], instead: str) -> str:
    """``paths`` is ("auto", the compute shaders' choice, the fallback): what ``asked`` (or, for
    "auto", the environment variable ``env``) picks on this GPU."""
    if asked == "auto":
        asked = os.environ.get(env, "auto")
        if asked not in paths:
            raise ValueError(f"{env} must be one of {paths}, not {asked!r}")
    if asked == paths[1] and not supported():
        raise RuntimeError(f"this GPU has no compute shaders with image atomics: {instead}")
    if asked == "auto":
        asked = paths[1] if supported() else paths[2]
    return asked


def _world_box(src: Source) -> np.ndarray:
    """(8, 3) the corners of ``src``'s kd-tree root box in world space."""
    box = box_corners(src.tree.node_lo[0], src.tree.node_hi[0])
    return box @ np.asarray(src.matrix_world, np.float64)[:3, :3].T + np.asarray(src.matrix_world)[:3, 3]


def _translation(offset: np.ndarray) -> np.ndarray:
    """The 4 x 4 matrix that adds ``offset`` (frame-relative to world coordinates)."""
    m = np.eye(4)
    m[:3, 3] = offset
    return m


def _apply(m: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N, 3) ``points`` mapped by the affine 4 x 4 ``m``."""
    return points @ m[:3, :3].T + m[:3, 3]


# The reflectors' placements relative to each other are compared to 1e-6 (scene units): Blender keeps
# matrices in float32, so reflectors moving together change them by about 1e-7.
POSE_DIGITS = 6


def _relative_poses(poses: list[np.ndarray]) -> bytes:
    """Each placement relative to the first's, rounded (a rounding that changes between two frames
    only costs a rebuild): equal while the reflectors move together rigidly."""
    inv = np.linalg.inv(poses[0])
    # + 0.0: a rounding to -0.0 must compare equal to 0.0 (their bytes differ)
    return (np.round(np.stack([p @ inv for p in poses])[:, :3], POSE_DIGITS) + 0.0).tobytes()


def _reflector_occluders(inputs: FrameInputs) -> list[Occluder]:
    return [reflector_occluder(r) for r in inputs.reflectors]


def composite_shader(inputs: FrameInputs, r: Reflector, path: str) -> str:
    """The composite's variant (gpu_shaders.composite_name) for reflector r in this frame on forward
    path ``path``: its output (linear, sRGB or the view table), the world image, a non-metallic layer,
    the vertex path's gap filling, a rough mirror's lamp lobes (rough_lobes)."""
    output = display_output(inputs)
    fill = path == "vertex" and inputs.hole_radius > 0
    rough = rough_lobes(inputs, r)
    return gpu_shaders.composite_name(output, inputs.environment is not None, r.metallic < 1.0, fill, rough)


def display_output(inputs: FrameInputs) -> str:
    """What the composite and the backdrop write (gpu_shaders.COMPOSITE_OUTPUTS): linear values, sRGB,
    or the scene's view table."""
    return "linear" if not inputs.srgb else ("view" if inputs.view_lut is not None else "srgb")


def rough_lobes(inputs: FrameInputs, r: Reflector) -> bool:
    """Whether some lamp on reflector r may spread by its GGX lobe this frame: the lobe (about twice
    alpha = roughness^2 around the reflected ray) wider than half the view's pixel angle, the narrowest
    cone of reflected rays short of a concave mirror's focus (the composite blends the lobe in from
    0.75 pixel; lamps' discs, which widen the sharp highlight, are left to it)."""
    if not inputs.lights or r.roughness <= 0.0:
        return False
    proj = np.asarray(inputs.projection_matrix, np.float64)
    if proj[3, 3] != 0.0:  # orthographic: parallel view rays, a flat mirror's cone is no wider than 0
        return True
    pixel = 2.0 / (abs(float(proj[1, 1])) * inputs.viewport[1])
    return 2.0 * r.roughness**2 > 0.75 * pixel * 0.5


def _display(rgb: np.ndarray, srgb: bool, lut: np.ndarray | None = None) -> np.ndarray:
    """What the composite writes for linear ``rgb``: linear, sRGB, or the scene's view table."""
    if not srgb:
        return rgb
    return linear_to_srgb(rgb) if lut is None else view_lut.apply(lut, rgb)


def _draw_image(image: np.ndarray) -> None:
    """Blit a (H, W, 4) image (row 0 at the top) over the whole bound framebuffer."""
    h, w = image.shape[:2]
    data = np.ascontiguousarray(image[::-1], np.float32)
    tex = gpu.types.GPUTexture(
        (w, h), format="RGBA32F", data=gpu.types.Buffer("FLOAT", data.size, data.ravel())
    )
    shader = gpu.shader.from_builtin("IMAGE")
    batch = batch_for_shader(
        shader,
        "TRIS",
        {"pos": [(-1, -1), (1, -1), (1, 1), (-1, 1)], "texCoord": [(0, 0), (1, 0), (1, 1), (0, 1)]},
        indices=[(0, 1, 2), (0, 2, 3)],
    )
    with saved_state():
        gpu.state.depth_test_set("NONE")
        gpu.state.depth_mask_set(False)
        with gpu.matrix.push_pop(), gpu.matrix.push_pop_projection():
            gpu.matrix.load_identity()
            gpu.matrix.load_projection_matrix(Matrix.Identity(4))
            shader.bind()
            shader.uniform_sampler("image", tex)
            batch.draw(shader)
