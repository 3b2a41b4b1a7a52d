"""The mirror in its own reflection: reflectors sampled into points that join the push-back visibility.

C3RC shows one bounce; where a mirror sees itself (a teapot's body in its spout, a torus' inner wall, a
concave dish) that bounce ends on the mirror, so Cycles shows the mirror and C3RC would show what lies
behind it. A reflector's own points take part in the forward phase as a ``Source`` with ``mirror`` set:
they hide what is behind them, and the shaders colour each with what it reflects one bounce further
(the world along its own reflected direction and the lamps' highlights, times its tint).

A scene whose only reflector is convex can never show it in itself: it gets no points (left out).
Sampling is preprocessing, as for the diffuse objects: the points are kept by reflector geometry and
spacing (a few entries), so a new frame or a new renderer reuses them.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import replace
from types import SimpleNamespace

import numpy as np

from .frame import Reflector, Source, shape_of
from .kdtree import build_kdtree
from .sampling import sample_mesh

MIRROR_MAX_POINTS = 30_000  # per reflector: the frame pays about 3x on the teapot bench at 30k (9x at 200k)
MIRROR_MIN_POINTS = 2_000
# Leaves of a mirror's own points hold half the diffuse objects' (64): most of its candidates have no
# projection (its hulls keep much of its own surface), and smaller leaves drop more of them (the bench
# teapot frame: 459k candidates to 292k, the compute frame about 12 % faster; 16 costs more culling).
MIRROR_LEAF_SIZE = 32
CONVEX_TOL = 1e-4  # of the mesh's diagonal: a vertex this far outside a face's plane makes it non-convex
CONVEX_FACES = 20_000  # faces and vertices the convexity test checks at most (a strided subset)
CONVEX_VERTICES = 4_000


def is_convex(
    vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray | None = None, two_sided: bool = False
) -> bool:
    """Whether every vertex lies on the inner side of every face's plane (a convex closed mesh or a
    plane), so no reflected ray from the mesh can meet it again.

    The face normals are oriented by ``normals`` (the shading normals) when given. A ``two_sided``
    mirror (an open mesh: both sides reflect, core/orient.py) has no inner side: only a plane is
    safe, as a tube's or a cap's far side sees its near side from within. Large meshes are checked
    on strided subsets of faces and vertices: a dent smaller than the strides may be missed, which
    only leaves that dent's self-reflection out.
    """
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    if len(f) == 0:
        return True
    diag = float(np.linalg.norm(np.ptp(v, axis=0)))
    fs = f[:: max(1, len(f) // CONVEX_FACES)]
    vs = v[:: max(1, len(v) // CONVEX_VERTICES)]
    a = v[fs[:, 0]]
    n = np.cross(v[fs[:, 1]] - a, v[fs[:, 2]] - a)
    if normals is not None:  # the side the mirror faces: along its shading normals
        sn = np.asarray(normals, np.float64)[fs].sum(axis=1)
        n *= np.where(np.einsum("ij,ij->i", n, sn) < 0, -1.0, 1.0)[:, None]
    length = np.linalg.norm(n, axis=1)
    keep = length > 0
    n, a = n[keep] / length[keep, None], a[keep]
    tol = CONVEX_TOL * max(diag, 1e-300)
    for lo in range(0, len(n), 512):  # chunks of faces bound the (faces x vertices) memory
        h = np.einsum("fk,fvk->fv", n[lo : lo + 512], vs[None, :, :] - a[lo : lo + 512, None, :])
        if np.any((np.abs(h) if two_sided else h) > tol):
            return False
    return True


def needs_mirror_points(reflectors: list[Reflector]) -> list[bool]:
    """Per reflector: whether its points can show (another reflector, or a non-convex one, exists)."""
    if len(reflectors) > 1:
        return [True] * len(reflectors)
    return [not is_convex(r.vertices, r.faces, r.normals, two_sided=r.two_sided) for r in reflectors]


def mirror_spacing(sources: list[Source]) -> float | None:
    """The finest world-space sample spacing of the diffuse sources, rounded down to a power of
    sqrt(2) (the viewport's automatic density moves a little with every view: that must not resample
    the mirror); None without any."""
    spacings = [s.world_spacing for s in sources if not s.mirror and len(s.positions)]
    spacings = [x for x in spacings if np.isfinite(x) and x > 0]
    if not spacings:
        return None
    return float(2.0 ** (np.floor(2.0 * np.log2(min(spacings))) / 2.0))


def mirror_source(
    reflector: Reflector, spacing: float, leaf_size: int = MIRROR_LEAF_SIZE, seed: int = 0
) -> Source:
    """``reflector`` sampled into points at about ``spacing`` (world units; the count is clamped to
    [MIRROR_MIN_POINTS, MIRROR_MAX_POINTS]), coloured by its tint, with its smooth normals."""
    v = np.asarray(reflector.vertices, np.float64)
    f = np.asarray(reflector.faces, np.int64)
    area = float(
        0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum()
    )
    if not (np.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing must be a positive number, got {spacing!r}")
    count = int(np.clip(round(area / spacing**2), MIRROR_MIN_POINTS, MIRROR_MAX_POINTS))
    tint = np.asarray(reflector.tint, np.float64)[:3]
    pts = sample_mesh(
        v,
        f,
        count=count,
        seed=seed,
        face_colors=np.broadcast_to(np.r_[tint, 1.0], (len(f), 4)),
        vertex_normals=reflector.normals,
    )
    tree = build_kdtree(pts.positions, leaf_size=leaf_size)
    return Source(
        name=f"{reflector.name} (own points)",
        tree=tree,
        matrix_world=np.eye(4),
        positions=pts.positions[tree.order],
        colors=pts.colors[tree.order],
        normals=pts.normals[tree.order],
        key=("mirror points", _shape_key(reflector), count, seed),
        area=area,
        mirror=2 if reflector.two_sided else 1,
        reflector=reflector.name,
    )


def _geometry_key(r: Reflector) -> object:
    """Equal for equal geometry: the reflector's key, or without one its arrays' bytes."""
    if r.key is not None:
        return r.key
    return hash((r.name, np.asarray(r.vertices).tobytes(), np.asarray(r.faces).tobytes(), r.tint))


def _shape_key(r: Reflector) -> object:
    """Equal for reflectors equal up to a rigid move (their shape and tint), else their geometry's."""
    shape = shape_of(r)[0]
    return _geometry_key(r) if shape is None else (shape, tuple(r.tint))


def _needs_key(reflectors: list[Reflector]) -> tuple:
    """The key of ``needs_mirror_points``' answer: the reflectors' shapes where known, since
    convexity stays through a rigid move (else their geometry)."""
    return ("needs", tuple(shape_of(r)[0] or _geometry_key(r) for r in reflectors))


CACHE_ENTRIES = 8  # reflector geometries whose points are kept (each at most MIRROR_MAX_POINTS)
_cache: OrderedDict = OrderedDict()


def _cached(key: object, make: object) -> object:
    if key in _cache:
        _cache.move_to_end(key)
        return _cache[key]
    if make is None:
        return None
    value = _cache[key] = make()
    while len(_cache) > CACHE_ENTRIES:
        _cache.popitem(last=False)
    return value


def mirror_sources(
    reflectors: list[Reflector], sources: list[Source], build: bool = True
) -> list[Source] | None:
    """The reflectors' own points for a frame of ``sources``: for each reflector that can show in a
    reflector, sampled at the diffuse sources' finest spacing; [] without diffuse sources. With
    ``build`` False, None when some still need sampling (the viewport samples them on a timer)."""
    spacing = mirror_spacing(sources)
    if spacing is None or not reflectors:
        return []
    needs = _cached(_needs_key(reflectors), (lambda: needs_mirror_points(reflectors)) if build else None)
    if needs is None:
        return None
    out = []
    for r, need in zip(reflectors, needs, strict=True):
        if need:
            # Sampled once per shape, in the pose it was first seen in: a rigid move since is the
            # source's matrix (its points and kd-tree stay, on the GPU too: the same Source.key).
            pose = shape_of(r)[1]
            made = (lambda r=r, pose=pose: (mirror_source(r, spacing), pose)) if build else None
            hit = _cached(("points", _shape_key(r), spacing), made)
            if hit is None:
                return None
            src, then = hit
            if not np.array_equal(pose, then):
                src = replace(src, matrix_world=pose @ np.linalg.inv(then) @ src.matrix_world)
            out.append(src)
    return out


def seeing_themselves(reflectors: list[Reflector], build: bool = True) -> list[Reflector] | None:
    """The reflectors that can show in a reflector (another one exists, or it is not convex); the
    convexity test is cached by shape (geometry up to a rigid move). With ``build`` False, None while it
    is not cached yet."""
    needs = _cached(_needs_key(reflectors), (lambda: needs_mirror_points(reflectors)) if build else None)
    if needs is None:
        return None
    return [r for r, need in zip(reflectors, needs, strict=True) if need]


MIRROR_JOB_NAME = "(reflectors' own points)"


class MirrorPointsJob:
    """The viewport's deferred sampling of the reflectors' own points, one step (see blender/live).
    With ``points`` False only the convexity test runs (the compute path traces the mirror's second
    hits from it and draws no points of the mirror)."""

    def __init__(self, reflectors: list[Reflector], sources: list[Source], points: bool = True) -> None:
        self.reflectors, self.sources, self.points = reflectors, sources, points
        self.mesh = SimpleNamespace(name=MIRROR_JOB_NAME)
        spacing = mirror_spacing(sources) if points else None
        self.key = (tuple(_geometry_key(r) for r in reflectors), spacing, points)
        self.steps = 1

    def step(self) -> bool:
        if self.points:
            mirror_sources(self.reflectors, self.sources)
        else:
            seeing_themselves(self.reflectors)
        return True
