"""What one frame did, as typed fields: the plan's counts, the renderer's times, the leave-out paths.

``plan_frame`` fills the counts, the renderer the times and GPU work, the commands the scene facts;
``to_dict()`` is the JSON of ``c3rc render --stats`` and the panel's source.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field


@dataclass
class FrameStats:
    """Counts, times (ms) and leave-out paths of one frame."""

    reflector_triangles: int = 0
    cameras: int = 0
    # Triangles that made no camera, by reason: degenerate, eye_on_plane, backfacing, off_screen,
    # small_footprint (the environment shows there).
    skipped: dict[str, int] = field(default_factory=dict)
    normal_fixes: dict[str, int] = field(default_factory=dict)  # zero_normal, flipped_normal, tilted_normal
    planar_cameras: int = 0
    multi_cameras: int = 0
    multi_beyond_reach: int = 0  # cameras that could fold, but only beyond every diffuse object
    single_root_cameras: int = 0
    sources: int = 0
    sources_untouched: int = 0  # sources no camera sees: their GPU buffers stay untouched
    candidate_pairs: int = 0  # (camera, leaf) pairs the backward phase kept
    candidate_points: int = 0  # (camera, point) pairs those stand for, a representative counted once
    representatives: int = 0  # level of detail: (camera, node) pairs drawn as the node's representative
    represented_points: int = 0  # the (camera, point) pairs those representatives stand for
    # (camera, point) pairs left out where the mirror minifies a leaf (core/frame.thinned_counts)
    thinned_points: int = 0
    prefilter_pairs: int = 0
    # leaf pairs culling kept that no slab hull of their camera reaches (core/slabs.py): dropped
    slab_dropped_pairs: int = 0
    valid_ratio: float | None = None  # sampled fraction of candidate points with a valid projection
    # What computes valid_ratio when to_dict() first needs it: a sampled diagnostic of the plan (about
    # 15 ms of numpy), so a frame nobody reads the statistics of does not pay for it.
    valid_ratio_source: Callable[[], float | None] | None = field(default=None, repr=False, compare=False)
    # construction, culling, upload, cpu_plan, projection_raster, composite, total, shader_compile,
    # preprocess: whichever the path that drew the frame measured.
    times_ms: dict[str, float] = field(default_factory=dict)
    # The frame's total split: the CPU's own wall time (Python and numpy) and the time inside calls
    # that run GPU work or wait for it (draws, dispatches, read-backs; gpu/targets.GPUClock).
    cpu_ms: float | None = None
    gpu_ms: float | None = None
    shader_vertices: int = 0  # vertex path: vertices run; compute path: (camera, point) invocations
    forward_path: str = ""  # "compute" or "vertex": which forward phase drew the frame
    cull_path: str = ""  # "gpu" or "numpy": which backward phase planned it
    splat_records: int = 0  # compute path: root slots written (3 per candidate point)
    second_hits: int = 0  # compute path: pixels where a reflector's traced second hit met a reflector
    # compute path: pixels whose reflected ray leaves too steeply to meet a mirror (core/horizon.py)
    second_hits_skipped: int = 0
    points: int = 0  # sampled points of the sources drawn
    # reflectors whose cameras were built on a coarser copy (their triangles too small on screen)
    coarse_reflectors: int = 0
    # cameras split because their interpolated rays strayed from the exact reflection (core/refine.py)
    refined_cameras: int = 0
    mirror_points: int = 0  # the reflectors' own points (self-reflection; 0 where left out)
    mirror_points_over_budget: int = 0  # reflectors whose own points did not fit the GPU budget
    unshadowed_lamps: int = 0  # shadow-casting lamps the shadow atlas had no tiles left for
    self_reflection_px: int | None = None  # pixels where the mirror shows itself (headless render)
    leave_out: dict[str, bool] = field(default_factory=dict)  # which leave-out paths fired
    uploads_total: int = 0  # point-cloud uploads by this renderer so far
    resolution: list[int] | None = None
    reflectors: list[str] = field(default_factory=list)
    diffuse: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        """A JSON-ready copy (``valid_ratio`` computed here the first time it is asked for)."""
        if self.valid_ratio is None and self.valid_ratio_source is not None:
            self.valid_ratio = self.valid_ratio_source()
        out = asdict(self)
        del out["valid_ratio_source"]
        return out
