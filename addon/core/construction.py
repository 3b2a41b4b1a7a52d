"""The frame's C3RC construction: every reflector mesh's cameras, with the screen tests (paper sec. 5).

``construct_cameras`` is the float64 reference and the fallback; ``gpu/construct.py`` does the same in
one compute dispatch a mesh and has this signature. Both keep a camera per triangle that is neither
degenerate, nor edge-on or back-facing to the eye, nor off screen, nor under ``min_px`` of screen area.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .c3rc import C3RCSet, build_c3rcs
from .orient import face_eye

__all__ = ["CameraMesh", "Construction", "Constructor", "construct_cameras", "screen_filter", "SKIP_KEYS"]

# The counts of triangles that made no camera, in the order the tests apply.
SKIP_KEYS = ("degenerate", "eye_on_plane", "backfacing", "off_screen", "small_footprint")
NORMAL_FIXES = ("zero_normal", "flipped_normal", "tilted_normal")


@dataclass(frozen=True)
class CameraMesh:
    """A mesh the cameras are built on (world space): a reflector's own or its coarser copy."""

    vertices: np.ndarray  # (V, 3)
    faces: np.ndarray  # (F, 3) int
    normals: np.ndarray  # (V, 3)
    two_sided: bool = False  # each triangle turns to the eye's side (core/orient.py)
    key: object = None  # equal keys promise equal arrays (the GPU keeps the mesh); None: compared by identity
    # As Reflector's: equal shape keys promise the same mesh moved by pose_b @ inv(pose_a) (rigid).
    shape_key: object = None
    pose: np.ndarray | None = None


@dataclass(frozen=True)
class Construction:
    """The cameras of all meshes, and the meshes concatenated as the cameras index them."""

    cams: C3RCSet  # ``tri`` indexes ``faces``; ``skipped`` counts SKIP_KEYS and NORMAL_FIXES
    vertices: np.ndarray  # (V, 3) float64, every mesh's in turn
    normals: np.ndarray  # (V, 3) float64
    faces: np.ndarray  # (F, 3) into ``vertices``, wound as the cameras are (two-sided: to the eye)
    owner: np.ndarray  # (F,) which mesh each triangle is from
    # (N,) per camera, a bound of core/refine.py's screening (its longest edge's error, px): the
    # cameras under half the threshold need no refinement; None: refine screens them itself.
    screening: np.ndarray | None = None
    planar: np.ndarray | None = None  # (F,) core/planar.py's verdict per triangle; None: per camera
    # (N,) per camera, at most core/sweeping.py's first_fold (inf: no fold) and at least core/lod.py's
    # pixels_per_bary; None: the frame computes them.
    fold: np.ndarray | None = None
    ppb: np.ndarray | None = None


#: ``f(meshes, eye, view_proj, viewport, min_px) -> Construction``.
Constructor = Callable[..., Construction]


def concatenated(meshes: list[CameraMesh]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(vertices, normals, faces offset into them, owner) of ``meshes`` in turn; faces as given."""
    offs = np.cumsum([0] + [len(m.vertices) for m in meshes])
    vertices = np.concatenate([np.asarray(m.vertices, np.float64) for m in meshes])
    normals = np.concatenate([np.asarray(m.normals, np.float64) for m in meshes])
    faces = np.concatenate([np.asarray(m.faces, np.int64) + o for m, o in zip(meshes, offs, strict=False)])
    owner = np.repeat(np.arange(len(meshes)), [len(m.faces) for m in meshes])
    return vertices, normals, faces, owner


def screen_filter(v: np.ndarray, view_proj: np.ndarray, viewport: tuple[int, int], min_px: float) -> tuple:
    """Masks (off_screen, too_small) of base triangles ``v`` (N, 3, 3) from their clip coordinates."""
    v = v.reshape(-1, 3)
    clip = (np.c_[v, np.ones(len(v))] @ view_proj.T).reshape(-1, 3, 4)
    x, y, z, w = clip[..., 0], clip[..., 1], clip[..., 2], clip[..., 3]
    # Off screen: all three vertices beyond one clip plane.
    beyond = (x > w, x < -w, y > w, y < -w, z < -w, w <= 0)
    off = np.any([np.all(b, axis=1) for b in beyond], axis=0)
    in_front = np.all(w > 0, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ndc = clip[..., :2] / np.where(w > 0, w, 1)[..., None]
    px = ndc * (0.5 * np.asarray(viewport, np.float64))
    e1, e2 = px[:, 1] - px[:, 0], px[:, 2] - px[:, 0]
    area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    small = in_front & ~off & (area < min_px)
    return off, small


def build_screened(
    vertices: np.ndarray,
    faces: np.ndarray,
    normals: np.ndarray,
    eye: np.ndarray,
    view_proj: np.ndarray,
    viewport: tuple[int, int],
    min_px: float,
) -> C3RCSet:
    """build_c3rcs in float64, then the screen tests: the cameras kept, every count in ``skipped``."""
    built = build_c3rcs(vertices, faces, np.asarray(eye, np.float64), normals, dtype=np.float64)
    off, small = screen_filter(built.v, np.asarray(view_proj, np.float64), viewport, min_px)
    cams = built.subset(~off & ~small)
    cams.skipped["off_screen"] = int(np.count_nonzero(off))
    cams.skipped["small_footprint"] = int(np.count_nonzero(small))
    return cams


def construct_cameras(
    meshes: list[CameraMesh], eye: np.ndarray, view_proj: np.ndarray, viewport: tuple[int, int], min_px: float
) -> Construction:
    """Every mesh's cameras (numpy, float64): the reference."""
    vertices, normals, faces, owner = concatenated(meshes)
    two_sided = np.repeat([m.two_sided for m in meshes], [len(m.faces) for m in meshes])
    if two_sided.any():
        faces = np.where(two_sided[:, None], face_eye(vertices, faces, eye), faces)
    cams = build_screened(vertices, faces, normals, eye, view_proj, viewport, min_px)
    return Construction(cams, vertices, normals, faces, owner)
