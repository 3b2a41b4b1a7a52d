"""One frame: what it is drawn from (``FrameInputs``) and its CPU work before the GPU forward phase,
C3RC construction and the backward phase (``plan_frame``).

``plan_frame`` turns the reflectors (world space), the eye and the diffuse sources (kd-trees in object
space plus their matrices) into the cameras and the (camera, kd-tree leaf) candidate pairs the GPU
draws. Everything a scene does not need is left out here, and each left-out path is counted:
back-facing and off-screen reflector triangles make no camera, cameras smaller on screen than
``min_footprint_px`` fall back to the environment map, planar triangles use the closed-form mirror
pinhole, cameras that cannot have multiple projections draw one root, and a source no camera sees
yields no pairs.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from . import slabs
from .backdrop import SurfaceLook
from .c3rc import C3RCSet, make_c3rcs
from .construction import (
    NORMAL_FIXES,
    SKIP_KEYS,
    CameraMesh,
    Construction,
    Constructor,
    construct_cameras,
)
from .contract import self_gap
from .culling import CullResult, box_corners, box_within_reach, cull, to_object_space
from .facing import NodeCones, facing_away_test, node_cones
from .kdtree import KDTree
from .lights import Light
from .lod import (
    DEFAULT_LOD_PX,
    NodeSplats,
    build_node_splats,
    camera_bounds,
    node_magnification,
    pixels_per_bary,
)
from .planar import planar_cameras, project_planar
from .projection import project
from .refine import MAX_ERROR_PX, corner_normals, refine_cameras
from .reflector_lod import coarse_cameras_mesh
from .slabs import filter_leaf_pairs
from .specular import gloss_uniform
from .stats import FrameStats
from .sweeping import first_fold

__all__ = [
    "Reflector",
    "Source",
    "Occluder",
    "FrameInputs",
    "SourcePairs",
    "FramePlan",
    "plan_frame",
    "sample_valid_ratio",
    "reflector_occluder",
    "shape_of",
]


@dataclass
class Reflector:
    """A reflector mesh in world space with its metallic tint (linear RGBA)."""

    name: str
    vertices: np.ndarray  # (V, 3)
    faces: np.ndarray  # (F, 3) int
    normals: np.ndarray  # (V, 3) smooth vertex normals
    tint: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    key: object = None  # equal keys promise equal vertices, faces and normals (GPU batches are reused)
    # Open or inconsistently wound: each triangle mirrors on the eye's side, as Cycles shades it.
    two_sided: bool = False
    # Its material as Cycles' Principled BSDF at roughness 0: 1 a metal (Schlick from the tint), 0 a
    # dielectric of index ``ior`` over a diffuse layer of the tint; in between, a mix.
    metallic: float = 1.0
    ior: float = 1.5
    # Its Principled BSDF roughness: a lamp's highlight spreads by Cycles' GGX lobe once that lobe is
    # wider than the lamp and the pixel (the reflections themselves stay sharp).
    roughness: float = 0.0
    # Equal shape keys promise the same mesh up to a rigid motion: two reflectors with one shape key
    # have vertices and normals related by ``pose_b @ inv(pose_a)`` (rotation and translation), so
    # what only the shape decides (convexity, the mirrors' hierarchy) is kept through such moves.
    # None: ``key`` alone (vertices equal, pose unused).
    shape_key: object = None
    pose: np.ndarray | None = None  # (4, 4) where the shape is placed (its object's world matrix)


def shape_of(r: Reflector | Occluder) -> tuple[object, np.ndarray]:
    """(what stays through r's rigid moves, its placement): its shape key and pose, or else its key and
    the identity (equal keys: the same vertices). The key is None where neither is known."""
    sided = getattr(r, "two_sided", False)
    if r.shape_key is not None and r.pose is not None:
        return (r.shape_key, sided), np.asarray(r.pose, np.float64)
    return (None if r.key is None else (r.key, sided)), np.eye(4)


@dataclass
class Occluder:
    """A mesh that hides what is behind it (depth only), in its own coordinates with its matrix: a
    move changes the matrix alone, so its GPU copy stays."""

    vertices: np.ndarray  # (V, 3)
    faces: np.ndarray  # (F, 3) int
    key: object = None  # as Reflector.key, for its own vertices; None: uploaded every frame
    matrix: np.ndarray | None = None  # (4, 4) its coordinates to world; None: they are world
    # As Reflector's (a reflector's own depth): equal shape keys, vertices related by a rigid motion.
    shape_key: object = None
    pose: np.ndarray | None = None
    # A diffuse mesh's surface (core/backdrop.py), which the headless backdrop draws; None: depth only.
    look: SurfaceLook | None = field(default=None, compare=False, repr=False)

    def to_world(self) -> np.ndarray:
        """(4, 4) float64: its coordinates to world."""
        return np.eye(4) if self.matrix is None else np.asarray(self.matrix, np.float64)

    def world_vertices(self) -> np.ndarray:
        m = self.to_world()
        return np.asarray(self.vertices, np.float64) @ m[:3, :3].T + m[:3, 3]


def reflector_occluder(r: Reflector) -> Occluder:
    """r's own depth: its world-space arrays (the position AOV's mask draws them again over that depth
    and must meet it exactly), with its shape, so that its GPU copy stays through rigid moves."""
    return Occluder(r.vertices, r.faces, r.key, shape_key=r.shape_key, pose=r.pose)


@dataclass
class Source:
    """A diffuse object: its sampled points in kd-tree order (object space), the tree and its matrix."""

    name: str
    tree: KDTree
    matrix_world: np.ndarray  # (4, 4) object to world; the only thing a rigid move changes
    positions: np.ndarray  # (N, 3) float32, tree order
    colors: np.ndarray | None = None  # (N, 4) float32 linear RGBA, tree order
    normals: np.ndarray | None = None  # (N, 3) float32 object-space unit normals, tree order
    key: object = None  # changes when the geometry or sampling changes, never on moves; None: the name
    area: float | None = None  # object-space surface area the points sample; None: estimated
    # 0: a diffuse object; 1 or 2: a reflector's own points (core/mirror_points.py), one- or two-sided,
    # coloured by what they reflect (self-reflection).
    mirror: int = 0
    reflector: str | None = None  # a reflector's own points: that reflector's name
    # The Principled BSDF's specular layer (core/specular.py): (roughness, dielectric F0, metallic);
    # None: diffuse only.
    gloss: tuple[float, float, float] | None = None
    # The material's emitted radiance, added to every point's light (Cycles' Emission); black: none.
    emission: tuple[float, float, float] = (0.0, 0.0, 0.0)
    # Built on first use and shared by the copies dataclasses.replace makes (instances, moves, far-origin
    # shifts change the name or the matrix, never the points): one build per geometry, not per frame.
    lod_cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.key is None:
            self.key = self.name

    def gloss_uniform(self) -> tuple[float, float, float, float]:
        """The shaders' ``gloss`` (specular.gloss_uniform)."""
        return gloss_uniform(self.gloss)

    def node_splats(self) -> NodeSplats:
        """The kd-tree nodes' representatives (level of detail), built on first use and kept."""
        if "splats" not in self.lod_cache:
            self.lod_cache["splats"] = build_node_splats(self.tree, self.positions, self.normals, self.colors)
        return self.lod_cache["splats"]

    def node_cones(self, cull_backfacing: bool = False) -> NodeCones | None:
        """The kd-tree nodes' normal cones (``core/facing.py``) where the shaders drop the points'
        back faces, else None: a one-sided mirror's own points, and a diffuse object's where the
        frame culls back-facing points (``cull_backfacing``: FrameInputs.cull_backfacing_points).
        Only under a similarity (a shear would turn the normals, which the shaders transform by the
        matrix); the matrix is checked on every call, the cones are built once."""
        one_sided = self.mirror == 1 or (self.mirror == 0 and cull_backfacing)
        if not one_sided or self.normals is None or not len(self.positions):
            return None
        m = np.asarray(self.matrix_world, np.float64)[:3, :3]
        g = m.T @ m
        if not np.allclose(g, g[0, 0] * np.eye(3), rtol=1e-9, atol=1e-12 * abs(g[0, 0])):
            return None
        if "cones" not in self.lod_cache:
            self.lod_cache["cones"] = node_cones(self.tree, self.positions, self.normals)
        return self.lod_cache["cones"]

    def drawable(self) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None, np.ndarray, np.ndarray]:
        """What the GPU holds: the points then the node representatives (node ``j`` at ``N + j``).

        Returns (positions (N + M, 3), colours (N + M, 4) or None, normals or None, splat scale
        (N + M,): 1 for a point, sqrt(points it stands for) for a representative, and reach (N + M,):
        0 for a point, a representative's radius in sample spacings).
        """
        if "drawable" in self.lod_cache:
            return self.lod_cache["drawable"]
        rep = self.node_splats()
        pos = np.concatenate([np.asarray(self.positions, np.float32), rep.position])
        col = nrm = None
        if self.colors is not None:
            col = np.concatenate([np.asarray(self.colors, np.float32), rep.color])
        if self.normals is not None:
            nrm = np.concatenate([np.asarray(self.normals, np.float32), rep.normal])
        scale = np.concatenate([np.ones(len(self.positions), np.float32), rep.scale])
        radius = np.where(np.isfinite(rep.radius), rep.radius, 0.0) / max(self.spacing, 1e-300)
        reach = np.concatenate([np.zeros(len(self.positions), np.float32), radius.astype(np.float32)])
        self.lod_cache["drawable"] = (pos, col, nrm, scale, reach)
        return self.lod_cache["drawable"]

    @property
    def world_spacing(self) -> float:
        """``spacing`` in world units: the object's (uniform part of its) scale applies."""
        det = abs(np.linalg.det(np.asarray(self.matrix_world, np.float64)[:3, :3]))
        return self.spacing * float(np.cbrt(det))

    @property
    def spacing(self) -> float:
        """Mean distance between neighbouring samples, object space: sqrt(area / points).

        Without a known area, each leaf's points are taken to cover its box's two largest extents.
        """
        area = self.area
        if area is None:  # the estimate is kept: frames ask several times (about 1 ms each)
            if "leaf_area" not in self.lod_cache:
                leaves = self.tree.leaves
                ext = np.sort(self.tree.node_hi[leaves] - self.tree.node_lo[leaves], axis=1)
                self.lod_cache["leaf_area"] = float(np.sum(ext[:, 1] * ext[:, 2]))
            area = self.lod_cache["leaf_area"]
        return float(np.sqrt(max(area, 1e-300) / max(len(self.positions), 1)))


#: Default ``FrameInputs.thin_px``: samples spaced closer on screen than this (pixels) are thinned.
#: At half a pixel FLIP on the eight examples is unchanged (docs/COMPARE.md); C3RC_THIN_PX=0 turns
#: thinning off, to compare.
THIN_PX: float | None = float(os.environ.get("C3RC_THIN_PX", "0.5")) or None
#: A thinned leaf keeps at least this many of its points (all of a smaller one): one point standing
#: for a whole leaf has a splat wider than the leaf and blurs its edge (forward_project's weights).
MIN_KEPT = 16


@dataclass
class FrameInputs:
    """Everything one frame depends on (world space, Blender's column-vector matrices)."""

    view_matrix: np.ndarray  # (4, 4)
    projection_matrix: np.ndarray  # (4, 4)
    viewport: tuple[int, int]  # (width, height) px
    reflectors: list[Reflector]
    sources: list[Source]
    occluders: list[Occluder] = field(default_factory=list)  # default: the reflectors
    background: tuple[float, float, float] = (0.05, 0.05, 0.05)
    # (H, W, 4) equirectangular world image, linear, row 0 at the bottom; equal keys, equal images
    environment: np.ndarray | None = None
    environment_key: object = None
    splat_px: float = 2.0
    hole_radius: int = 1
    multiple_projections: bool = True
    min_footprint_px: float = 0.5
    # Level of detail: a kd-tree node whose error bound through a camera is at most this many pixels is
    # drawn as its representative splat; None draws every point (the paper's method).
    lod_px: float | None = DEFAULT_LOD_PX
    srgb: bool = True  # composite writes display values: sRGB, or through ``view_lut``
    # The scene's view transform, look, exposure and gamma (core/view_lut.py); None: plain sRGB.
    view_lut: np.ndarray | None = None
    # Shading of the reflected points: a sun (unit direction towards it, and its radiance factor
    # strength / pi x colour) plus a uniform ambient and ``lights``; with no sun, no lamp and a zero
    # ambient the points keep their own colours.
    light_dir: np.ndarray | None = None
    # Cull reflected points whose normal faces away from the mirror (sources need normals; open
    # meshes then show their front side only).
    cull_backfacing_points: bool = False
    light_color: tuple[float, float, float] = (0.0, 0.0, 0.0)
    # A uniform world's radiance on the points; with ``environment`` its irradiance is used instead.
    ambient: tuple[float, float, float] = (0.0, 0.0, 0.0)
    # Lamps (any kind, suns included) lighting the points as Cycles' diffuse does (core/lights.py);
    # with lamps or a non-zero ambient the points are shaded even without light_dir.
    lights: list[Light] = field(default_factory=list)
    # The mirror in its own reflection: reflectors also sampled into points (core/mirror_points.py),
    # left out where no reflector can see one (a single convex one).
    self_reflection: bool = True
    # Cameras split where their rays may stray from the exact reflection by more than this many pixels
    # (core/refine.py); None: one camera per triangle.
    max_ray_error_px: float | None = MAX_ERROR_PX
    # Cycles' glossy bounce limit (the scene's Light Paths): where the mirror sees itself, the traced
    # hits follow the path from mirror to mirror scattering at most this often; the hit after the last
    # scatter shows the world and the lamps along its reflected ray, black where a reflector blocks it.
    glossy_bounces: int = 4
    # Compute path: where the mirror minifies a diffuse object, its samples are thinned to about one
    # per this many pixels on screen (a side; forward_project); None draws every sample.
    thin_px: float | None = THIN_PX
    # Every shadow-casting lamp shadows the points by every occluder (core/shadows.py).
    shadows: bool = True
    # Those points (core.mirror_points.mirror_sources); None: the renderer samples them when needed.
    mirror_sources: list[Source] | None = None
    # Where the frame's world origin lies in the scene: a view far from the scene's origin is drawn
    # relative to its eye (float32 on the GPU), so a position in this frame is scene position - offset.
    world_offset: np.ndarray | None = None

    @property
    def eye(self) -> np.ndarray:
        inv = np.linalg.inv(np.asarray(self.view_matrix, np.float64))
        if abs(self.projection_matrix[3, 3]) > 0.5:  # orthographic: a far eye along the view direction
            return inv[:3, 3] + inv[:3, 2] * 1e4 * max(1.0, float(np.abs(inv[:3, 3]).max()))
        return inv[:3, 3]

    @property
    def view_proj(self) -> np.ndarray:
        return np.asarray(self.projection_matrix, np.float64) @ np.asarray(self.view_matrix, np.float64)


@dataclass(frozen=True)
class SourcePairs:
    """Candidate pairs of one source: camera, leaf point range [start, start + count) in tree order.

    A representative pair has ``count`` 1 and ``start`` at its node's representative (past the points,
    see ``Source.drawable``). The first ``n_multi`` pairs belong to cameras that may have multiple
    projections (drawn with three root slots); the rest draw one.
    """

    cam: np.ndarray
    start: np.ndarray
    count: np.ndarray
    n_multi: int
    n_representatives: int = 0
    represented_points: int = 0
    # (K,) the points of each pair's leaf: ``count`` is a prefix of them where the leaf is thinned
    # (:func:`thinned_counts`); None: every pair draws its whole leaf.
    leaf_count: np.ndarray | None = None

    @property
    def n_pairs(self) -> int:
        return int(self.cam.shape[0])

    @property
    def n_candidate_points(self) -> int:
        return int(self.count.sum())


@dataclass
class FramePlan:
    """What the GPU needs for one frame (cameras in world space, float64) and what was left out."""

    cams: C3RCSet
    planar: np.ndarray  # (N,) bool
    multi: np.ndarray  # (N,) bool
    sources: list[SourcePairs]
    stats: FrameStats = field(default_factory=FrameStats)
    construction_ms: float = 0.0
    # (N,) the index of each camera's reflector (in the frame's order); None: every camera is the first's
    cam_reflector: np.ndarray | None = None
    culling_ms: float = 0.0


def thinned_counts(count: np.ndarray, spacing_px: np.ndarray, thin_px: float) -> np.ndarray:
    """How many of each leaf's ``count`` points to draw: the prefix of its progressive order
    (core/kdtree.py) that holds every sample the forward phase keeps.

    ``spacing_px`` bounds the leaf's sample spacing on screen through the pair's camera (the spacing
    times the magnification bound, inf where unbounded). The forward phase keeps a sample of screen
    area ``a`` (px^2) if its rank is below ``max(ceil(count x a / thin_px^2), min(count, MIN_KEPT))``,
    and ``a`` is at most ``spacing_px^2``: the prefix to that bound loses none of them.
    """
    count = np.asarray(count, np.int64)
    with np.errstate(invalid="ignore", over="ignore"):
        p = np.minimum((np.asarray(spacing_px, np.float64) / thin_px) ** 2, 1.0)
    p = np.where(np.isfinite(p), p, 1.0)  # inf or NaN (0 x inf): draw them all
    return np.clip(np.ceil(count * p), np.minimum(count, MIN_KEPT), count).astype(np.int64)


def plan_frame(
    reflectors: list[Reflector],
    eye: np.ndarray,
    view_proj: np.ndarray,
    viewport: tuple[int, int],
    sources: list[Source],
    *,
    min_footprint_px: float = 0.5,
    multiple_projections: bool = True,
    lod_px: float | None = None,
    culler: Culler | None = None,
    constructor: Constructor | None = None,
    max_ray_error_px: float | None = MAX_ERROR_PX,
    thin_px: float | None = None,
    cull_backfacing: bool = False,
    screen_share: Callable[..., tuple[float, float]] | None = None,
    camera_bounds: Callable[..., tuple[np.ndarray, np.ndarray]] | None = None,
) -> FramePlan:
    """Build the cameras and candidate pairs for one frame.

    reflectors: world-space meshes; eye: (3,) world; view_proj: (4, 4) projection @ view (column
    vectors); viewport: (width, height) px; sources: diffuse kd-trees with their matrices.
    min_footprint_px: cameras whose base covers less screen area (px^2) show the environment only.
    lod_px: level of detail (``core/lod.py``): a node whose representative's error bound through a
    camera is at most this many pixels is drawn as that representative; None draws every point.
    culler: the backward phase, :func:`cull_source` (numpy, the default) or one with its signature
    (``gpu/cull.py``).
    constructor: the cameras, :func:`core.construction.construct_cameras` (numpy, the default) or one
    with its signature (``gpu/construct.py``).
    max_ray_error_px: cameras whose rays may stray from the exact reflection by more than this many
    pixels split (``core/refine.py``); None keeps one camera per triangle (the paper's).
    screen_share: ``(mesh, view_proj, viewport, min_px) -> (area, of it in too small triangles)``,
    px^2, the coarsening test's sums (``GPUConstructor.screen_share``); None: reflector_lod sums them.
    camera_bounds: ``(cams, view_proj, viewport) -> (first folds, pixels per bary)`` of the refined
    pieces, bounds as the constructor's own (``GPUConstructor.camera_bounds``); None: numpy's
    first_fold and pixels_per_bary. Used only with a constructor that gives its cameras' bounds.
    cull_backfacing: the forward phase drops a diffuse point facing away from its base point
    (FrameInputs.cull_backfacing_points), so the culling drops the (camera, node) pairs whose every
    point it would drop (normal cones, ``core/facing.py``), as it does for a mirror's own points.
    """
    culler = culler or cull_source
    if lod_px is not None and not (np.isfinite(lod_px) and lod_px >= 0):
        raise ValueError(f"lod_px must be a finite number >= 0 or None, got {lod_px!r}")
    t0 = time.perf_counter()
    if not reflectors:
        raise ValueError("plan_frame needs at least one reflector")
    vp = np.asarray(view_proj, np.float64)
    # The meshes the cameras are built on: each reflector's own, or a coarser copy where its triangles
    # are too small on screen to hold a camera (core/reflector_lod.py).
    meshes, coarse = [], 0
    for r in reflectors:  # a handful of reflectors
        own = CameraMesh(r.vertices, r.faces, r.normals, r.two_sided, r.key, r.shape_key, r.pose)
        share = screen_share(own, vp, viewport, min_footprint_px) if screen_share is not None else None
        shaped = r.shape_key is not None and r.pose is not None
        copy = coarse_cameras_mesh(
            (r.shape_key, r.two_sided) if shaped else r.key,
            r.vertices, r.faces, r.normals, eye, vp, viewport, min_footprint_px, share,
            pose=r.pose if shaped else None,
        )  # fmt: skip
        coarse += copy is not None
        if copy is None:
            meshes.append(own)
        elif shaped:  # the copy moves with its shape: the GPU keeps it through rigid moves
            meshes.append(CameraMesh(*copy[:3], r.two_sided, shape_key=("coarse", copy[3]), pose=r.pose))
        else:  # the copy is cached (reflector_lod): the GPU knows it by identity
            meshes.append(CameraMesh(*copy[:3], two_sided=r.two_sided))
    kwargs = {} if constructor is None or not sources else {"reach_points": _reach_points(sources)}
    built = (constructor or construct_cameras)(
        meshes, np.asarray(eye, np.float64), vp, viewport, min_footprint_px, **kwargs
    )
    cams, normals, faces, owner = built.cams, built.normals, built.faces, built.owner

    def planar_of(c: C3RCSet) -> np.ndarray:
        """Planar cameras (core/planar.py): the constructor's per triangle, or per camera."""
        if built.planar is not None:
            return built.planar[c.tri]
        face = np.cross(c.v[:, 1] - c.v[:, 0], c.v[:, 2] - c.v[:, 0])
        return planar_cameras(normals[faces[c.tri]], face)

    n_refined = 0
    if max_ray_error_px is not None and cams.count and sources:
        # Smaller cameras where the interpolated construction rays stray from the mirror's exact ones
        # (core/refine.py): a coarse smooth reflector's tall triangles. Planar cameras project exactly.
        fixed = planar_of(cams)
        if built.screening is not None:  # the constructor screened them: the bound for the rest only
            screened = (built.screening > 0.5 * max_ray_error_px) & ~fixed
            some = np.flatnonzero(screened)
            corner, reach = np.zeros((cams.count, 3, 3)), np.zeros(cams.count)
            few = cams.subset(some)
            corner[some] = corner_normals(few, normals[faces[few.tri]])
            reach[some] = _reach(few, sources)
        else:
            screened = None
            corner = corner_normals(cams, normals[faces[cams.tri]])
            reach = _reach(cams, sources)
        cams, n_refined = refine_cameras(
            cams,
            corner,
            np.asarray(eye, np.float64),
            vp,
            viewport,
            reach,
            min_footprint_px=min_footprint_px,
            fixed=fixed,
            max_error_px=max_ray_error_px,
            screened=screened,
        )
    cam_reflector = owner[cams.tri]
    planar = planar_of(cams)
    folds = bool(multiple_projections and cams.count and sources)
    lod = bool(lod_px is not None and cams.count)
    fold, ppb = _per_camera(built, cams, n_refined, vp, viewport, folds, lod, camera_bounds)
    multi = np.zeros(cams.count, bool)
    spaces: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def in_object_space(k: int) -> tuple[np.ndarray, np.ndarray]:
        """The frame's cameras in source k's object space, once (the fold test and the culling)."""
        if k not in spaces:
            spaces[k] = to_object_space(cams.v, cams.d, sources[k].matrix_world)
        return spaces[k]

    if folds:
        # Only where a fold lies within the t-range the diffuse objects occupy: near-parallel cameras
        # fold far beyond every object (measured: 99.8 % of the flagged ones beyond 10 L). That
        # range is needed for the flagged cameras only (a few percent of them).
        flagged = np.flatnonzero(np.isfinite(fold) & ~planar)
        # A fold within an object's reach (fold <= t_max_for_box); the reach is never below 0.
        near = fold[flagged] <= 0.0
        for k, src in enumerate(sources):  # a handful of objects
            if src.mirror or not len(flagged):
                continue  # a reflector's own points: its box holds the cameras; their first root suffices
            v_obj, d_obj = in_object_space(k)
            lo, hi = src.tree.node_lo[0], src.tree.node_hi[0]
            near |= box_within_reach(v_obj[flagged], d_obj[flagged], lo, hi, fold[flagged])
        multi[flagged] = near
        stats_multi_far = int(len(flagged) - np.count_nonzero(multi))
    else:
        stats_multi_far = 0
    t1 = time.perf_counter()

    pairs: list[SourcePairs] = []
    untouched = 0
    prefilter = 0
    slab_dropped = 0
    thinned = 0
    for k, src in enumerate(sources):  # a handful of objects per scene, not a per-point loop
        tree = src.tree
        empty = np.zeros(0, np.int64)
        res_cam = res_start = res_count = empty
        n_rep = n_represented = 0
        if cams.count:
            v_obj, d_obj = in_object_space(k)
            v_base = v_obj
            if src.mirror:
                # A reflector's own points: the view volume starts the forward phase's self gap along
                # the rays (the same rays, so the same projections): the points of a camera's own
                # surface are no candidates. Starting farther (half an edge, as before) lost the
                # points a junction shows close to the base (the teapot's spout seeing its body: a
                # crack of holes once its own points lay closer than half an edge).
                gap = self_gap(cams.L, src.world_spacing)
                v_obj = v_obj + np.asarray(gap, v_obj.dtype)[:, None, None] * d_obj
            res = culler(src, v_obj, d_obj, v_base, ppb, lod_px, cull_backfacing=cull_backfacing)
            slab_dropped += res.stats.get("slab_dropped", 0)
            prefilter += res.stats["prefilter_pairs"]
            n_rep, n_represented = res.stats["representatives"], res.stats["represented_points"]
            res_cam = np.concatenate([res.cam, res.rep_cam])
            res_start = np.concatenate([tree.node_start[res.leaf], tree.n_points + res.rep_node])
            full = np.concatenate([tree.node_count[res.leaf], np.ones(len(res.rep_node), np.int64)])
            res_count = full
            if thin_px is not None and res.leaf_mag is not None and not src.mirror:
                kept = thinned_counts(tree.node_count[res.leaf], src.spacing * res.leaf_mag, thin_px)
                res_count = np.concatenate([kept, full[len(kept) :]])
                thinned += int(full.sum() - res_count.sum())
        else:
            full = res_count
        order = np.argsort(~multi[res_cam], kind="stable")
        untouched += int(len(res_cam) == 0)
        pairs.append(
            SourcePairs(
                cam=res_cam[order],
                start=res_start[order],
                count=res_count[order],
                n_multi=int(np.count_nonzero(multi[res_cam])),
                n_representatives=int(n_rep),
                represented_points=int(n_represented),
                leaf_count=full[order],
            )
        )
    t2 = time.perf_counter()
    stats = FrameStats(
        reflector_triangles=int(len(faces)),
        cameras=int(cams.count),
        skipped={k: int(cams.skipped.get(k, 0)) for k in SKIP_KEYS},
        normal_fixes={k: int(cams.skipped.get(k, 0)) for k in NORMAL_FIXES},
        planar_cameras=int(np.count_nonzero(planar)),
        multi_cameras=int(np.count_nonzero(multi)),
        multi_beyond_reach=stats_multi_far,
        single_root_cameras=int(cams.count - np.count_nonzero(multi)),
        sources=len(sources),
        sources_untouched=untouched,
        candidate_pairs=int(sum(p.n_pairs for p in pairs)),
        candidate_points=int(sum(p.n_candidate_points for p in pairs)),
        prefilter_pairs=int(prefilter),
        slab_dropped_pairs=slab_dropped,
        representatives=int(sum(p.n_representatives for p in pairs)),
        represented_points=int(sum(p.represented_points for p in pairs)),
        coarse_reflectors=int(coarse),
        refined_cameras=int(n_refined),
        thinned_points=thinned,
    )
    return FramePlan(
        cams=cams,
        planar=planar,
        multi=multi,
        sources=pairs,
        cam_reflector=cam_reflector,
        stats=stats,
        construction_ms=1000 * (t1 - t0),
        culling_ms=1000 * (t2 - t1),
    )


def _per_camera(
    built: Construction,
    cams: C3RCSet,
    n_refined: int,
    vp: np.ndarray,
    viewport: tuple,
    folds: bool,
    lod: bool,
    camera_bounds: Callable[..., tuple[np.ndarray, np.ndarray]] | None = None,
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(first_fold if ``folds``, pixels_per_bary if ``lod``, else None) of the frame's cameras: the
    constructor's where it gave them, ``camera_bounds``' or numpy's for the rest (the refined pieces,
    which follow the cameras that stayed, in order)."""
    if built.fold is None or built.ppb is None:
        return (
            first_fold(cams) if folds else None,
            pixels_per_bary(cams.v, vp, viewport) if lod else None,
        )
    if n_refined == 0:
        return built.fold if folds else None, built.ppb if lod else None
    stayed = built.cams.count - n_refined
    kept = np.isin(built.cams.tri, cams.tri[:stayed])  # a triangle's camera is unique before refinement
    pieces = cams.subset(np.arange(stayed, cams.count))
    if camera_bounds is not None and (folds or lod):
        piece_fold, piece_ppb = camera_bounds(pieces, vp, viewport)
    else:
        piece_fold = first_fold(pieces) if folds else None
        piece_ppb = pixels_per_bary(pieces.v, vp, viewport) if lod else None
    fold = np.concatenate([built.fold[kept], piece_fold]) if folds else None
    ppb = np.concatenate([built.ppb[kept], piece_ppb]) if lod else None
    return fold, ppb


def _reach_points(sources: list[Source]) -> np.ndarray:
    """(8 sources, 3) the corners of the sources' boxes, world: the farthest bounds a reflected point."""
    corners = []
    for src in sources:  # a handful of objects
        box = box_corners(src.tree.node_lo[0], src.tree.node_hi[0])
        m = np.asarray(src.matrix_world, np.float64)
        corners.append(box @ m[:3, :3].T + m[:3, 3])
    return np.concatenate(corners)


def _reach(cams: C3RCSet, sources: list[Source]) -> np.ndarray:
    """(N,) how far from each camera a source's world box reaches: the farthest a reflected point lies."""
    c = _reach_points(sources)
    centre = cams.v.mean(axis=1)
    radius = np.max(np.linalg.norm(cams.v - centre[:, None], axis=-1), axis=1)
    far = np.sqrt(np.max(((centre[:, None, :] - c[None]) ** 2).sum(-1), axis=1))
    return far + radius


#: ``f(source, v, d, v_base, ppb, lod_px) -> CullResult``: the backward phase for one source.
Culler = Callable[..., CullResult]


def cull_source(
    src: Source,
    v: np.ndarray,
    d: np.ndarray,
    v_base: np.ndarray,
    ppb: np.ndarray | None,
    lod_px: float | None,
    cull_backfacing: bool = False,
) -> CullResult:
    """The backward phase for one source, in numpy: its kd-tree against the cameras (v, d) in its
    object space (v may start along the rays: a mirror's own points skip its own surface), with the
    normal cones' test against the base triangles ``v_base`` where the source has cones (see
    Source.node_cones and ``cull_backfacing``), and the level of detail where ``ppb`` (pixels per
    barycentric unit, per camera) is given."""
    cones = src.node_cones(cull_backfacing)
    # Nodes whose every point faces away from the camera's base show nothing through it; a
    # reflector's own points (valid only beyond the self gap, t > 0) also where they face every ray.
    away = None if cones is None else facing_away_test(cones, v_base, d=d if src.mirror else None)
    lod = None if ppb is None or lod_px is None else _LevelOfDetail(src, v, d, ppb, lod_px)
    res = cull(src.tree, v, d, None, representable=lod, facing_away=away)
    if lod is not None and len(res):
        res = replace(res, leaf_mag=lod.magnification(res.cam, res.leaf))
    if slabs.ENABLED:  # where the sweeping triangle turns over, its slabs' hulls hold far less
        tree = src.tree
        res = filter_leaf_pairs(res, tree.node_lo[0], tree.node_hi[0], tree.node_lo, tree.node_hi, v, d)
    return res


class _LevelOfDetail:
    """The culling's level-of-detail test for one source: radius x magnification bound <= lod_px.

    The cameras' bounds are built on the first call (the root level), for the cameras that reach it;
    ``magnification`` evaluates them for any (camera, node) pairs afterwards (the leaves' bounds).
    """

    def __init__(self, src: Source, v: np.ndarray, d: np.ndarray, ppb: np.ndarray, lod_px: float) -> None:
        self.src, self.v, self.d, self.ppb, self.lod_px = src, v, d, ppb, lod_px
        self.radius = src.node_splats().radius
        self.slot: np.ndarray | None = None
        self.bounds: object | None = None

    def _build(self, cam: np.ndarray) -> None:
        used = np.unique(cam)
        self.slot = np.full(len(self.v), -1, np.int64)
        self.slot[used] = np.arange(len(used))
        tree = self.src.tree
        self.bounds = camera_bounds(
            self.v[used], self.d[used], self.ppb[used], tree.node_lo[0], tree.node_hi[0]
        )

    def magnification(self, cam: np.ndarray, node: np.ndarray) -> np.ndarray:
        """(K,) pixels per object unit bound of each (camera, node) pair, cameras of the first call."""
        if self.bounds is None:
            self._build(cam)
        assert self.slot is not None
        tree = self.src.tree
        return node_magnification(self.bounds, self.slot[cam], tree.node_lo[node], tree.node_hi[node])

    def __call__(self, cam: np.ndarray, node: np.ndarray) -> np.ndarray:
        if self.bounds is None:
            self._build(cam)
        radius = self.radius[node]
        out = np.zeros(len(cam), bool)
        some = np.flatnonzero(np.isfinite(radius))
        if len(some):
            mag = self.magnification(cam[some], node[some])
            with np.errstate(invalid="ignore"):  # 0 x inf (a point-sized node at a fold): not representable
                out[some] = radius[some] * mag <= self.lod_px
        return out


def sample_valid_ratio(
    plan: FramePlan,
    positions: list[np.ndarray],
    matrices: list[np.ndarray],
    eye: np.ndarray,
    samples: int = 1024,
    seed: int = 0,
) -> float | None:
    """Estimated fraction of candidate (camera, point) pairs with a valid projection (paper Table 2).

    ``positions``: per source, its object-space points in kd-tree order then its node representatives
    (``Source.drawable``), with its object-to-world
    ``matrices`` (4, 4); only the sampled points are transformed. ``samples`` pairs are
    drawn uniformly from all candidates and projected in float32 as the GPU does (about 2.5 us a pair),
    so the statistic costs a few milliseconds whatever the scene. None when there are no candidates.
    """
    counts = np.array([p.n_candidate_points for p in plan.sources], np.int64)
    total = int(counts.sum())
    if total == 0:
        return None
    rng = np.random.default_rng(seed)
    flat = np.sort(rng.integers(0, total, size=int(samples)))  # with replacement
    src = np.searchsorted(np.cumsum(counts), flat, side="right")
    cam_all, pts_all = [], []
    for s in np.unique(src):  # a handful of sources
        pairs = plan.sources[s]
        local = flat[src == s] - (counts[:s].sum())
        ends = np.cumsum(pairs.count)
        k = np.searchsorted(ends, local, side="right")
        point = pairs.start[k] + (local - (ends[k] - pairs.count[k]))
        cam_all.append(pairs.cam[k])
        m = np.asarray(matrices[s], np.float64)
        pts_all.append(np.asarray(positions[s], np.float64)[point] @ m[:3, :3].T + m[:3, 3])
    cam, pts = np.concatenate(cam_all), np.concatenate(pts_all)
    # Only the sampled pairs' cameras, in float32: one camera per pair, moved (with its point) to its first
    # base vertex, since a scene far from the origin would round its base edges to zero in float32.
    origin = plan.cams.v[cam, 0]
    v32 = (plan.cams.v[cam] - origin[:, None]).astype(np.float32)
    usable = np.linalg.norm(np.cross(v32[:, 1] - v32[:, 0], v32[:, 2] - v32[:, 0]), axis=1) > 0
    if not np.any(usable):
        return None
    cam, pts, origin, v32 = cam[usable], pts[usable], origin[usable], v32[usable]
    c32 = make_c3rcs(v32, plan.cams.d[cam].astype(np.float32))
    own = np.arange(len(cam))
    valid = project(c32, own, (pts - origin).astype(np.float32)).count > 0
    planar = plan.planar[cam]
    if np.any(planar):  # one eye for all: the planar test runs in the plan's float64
        c64 = make_c3rcs(plan.cams.v[cam[planar]], plan.cams.d[cam[planar]])
        _, pv, _ = project_planar(c64, np.arange(int(planar.sum())), pts[planar], np.asarray(eye, np.float64))
        valid[planar] = pv
    return float(valid.mean())
