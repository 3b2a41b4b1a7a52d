"""Lamp shadows on the reflected points: the views of a shadow-map atlas and the table the shaders read.

Every lamp that casts shadows (Blender's per-lamp switch) gets tiles in one atlas of depth maps of
every occluder (the diffuse objects and the reflectors, as in Cycles): a sun one orthographic tile
fitted to the scene's bounds, a spot with a cone up to SPOT_TILE_MAX_DEG one perspective tile, and
point, wider spot and area lamps the six faces of a cube around the lamp (an area lamp from its
centre). Lamps are served strongest first while tiles are left (MAX_TILES); the rest light without
shadows (counted). A perspective tile stores distances to the lamp, an orthographic one depth along
the light. The atlas is drawn again only when a lamp or an occluder changes, never on a camera move.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .lights import Light

TILE_PX = 1024  # each tile is TILE_PX x TILE_PX texels
MAX_TILES = 13  # a sun and two point lamps' cubes (the atlas is TILE_PX x 13 TILE_PX at most)
SHADOW_MARGIN = 0.02  # of the scene's extent around a sun's tile (no caster on its edge)
SPOT_TILE_MAX_DEG = 120.0  # a spot cone up to this wide fits one perspective tile
CUBE_FOV_MARGIN = 1.02  # cube faces a little over 90 degrees, so the faces' seams overlap
NEAR = 1e-3  # of the scene's extent: a perspective tile's near plane
ORTHO, PERSPECTIVE = 0, 1


@dataclass(frozen=True)
class ShadowTile:
    """One tile: which lamp, world (frame-relative) to clip, and its texel's size (world units for an
    orthographic tile; radians, so distance x texel at a distance, for a perspective one)."""

    lamp: int
    kind: int
    matrix: np.ndarray  # (4, 4)
    texel: float
    position: np.ndarray  # perspective: the lamp; orthographic: the light's direction
    depth_range: float = 1.0  # orthographic: world length of the clip depth range


def _look(forward: np.ndarray) -> np.ndarray:
    """(3, 3) rows: right, up, forward (unit), for a view along ``forward``."""
    f = forward / np.linalg.norm(forward)
    helper = np.array([0.0, 0.0, 1.0]) if abs(f[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(helper, f)
    u /= np.linalg.norm(u)
    return np.stack([u, np.cross(f, u), f])


def sun_projection(direction: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, float, float]:
    """(4, 4) orthographic world-to-clip matrix looking along the sun's ``direction`` (where it shines)
    that holds ``points`` (K, 3), with the world size of one texel and the depth range's length.
    Clip z grows along the light: a larger depth is farther from the sun."""
    basis = _look(np.asarray(direction, np.float64))
    p = np.asarray(points, np.float64) @ basis.T
    lo, hi = p.min(axis=0), p.max(axis=0)
    pad = SHADOW_MARGIN * max(float(np.max(hi - lo)), 1e-9)
    lo, hi = lo - pad, hi + pad
    side = float(max(hi[0] - lo[0], hi[1] - lo[1]))  # square texels
    centre = 0.5 * (lo + hi)
    scale = np.array([2.0 / side, 2.0 / side, 2.0 / (hi[2] - lo[2])])
    m = np.eye(4)
    m[:3, :3] = basis * scale[:, None]
    m[:3, 3] = -centre * scale
    return m, side / TILE_PX, float(hi[2] - lo[2])


def perspective_view(
    position: np.ndarray, forward: np.ndarray, fov: float, near: float, far: float
) -> np.ndarray:
    """(4, 4) world-to-clip of a square perspective view from ``position`` along ``forward``."""
    basis = _look(np.asarray(forward, np.float64))
    view = np.eye(4)
    view[:3, :3] = basis * np.array([1.0, 1.0, -1.0])[:, None]  # camera looks down its -z
    view[:3, 3] = -view[:3, :3] @ np.asarray(position, np.float64)
    f = 1.0 / np.tan(0.5 * fov)
    proj = np.zeros((4, 4))
    proj[0, 0] = proj[1, 1] = f
    proj[2, 2] = (far + near) / (near - far)
    proj[2, 3] = 2.0 * far * near / (near - far)
    proj[3, 2] = -1.0
    return proj @ view


# The cube's faces in this order: c3rc_light_terms.glsl picks a point's face by its dominant axis.
CUBE = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], np.float64)


def lamp_tiles(light: Light, index: int, points: np.ndarray) -> list[ShadowTile]:
    """The tiles lamp ``index`` needs to shadow ``points`` (K, 3), all in the same frame."""
    pts = np.asarray(points, np.float64)
    extent = float(np.linalg.norm(np.ptp(pts, axis=0))) or 1.0
    if light.kind == "SUN":
        m, texel, depth = sun_projection(light.direction, pts)
        return [ShadowTile(index, ORTHO, m, texel, np.asarray(light.direction, np.float64), depth)]
    pos = np.asarray(light.position, np.float64)
    far = float(np.max(np.linalg.norm(pts - pos, axis=1))) * 1.01 + NEAR * extent
    near = NEAR * extent
    if light.kind == "SPOT" and np.degrees(light.spot_size) <= SPOT_TILE_MAX_DEG:
        fov = min(light.spot_size * 1.05, np.radians(170.0))
        m = perspective_view(pos, light.direction, fov, near, far)
        return [ShadowTile(index, PERSPECTIVE, m, 2.0 * np.tan(0.5 * fov) / TILE_PX, pos)]
    fov = 2.0 * np.arctan(CUBE_FOV_MARGIN)
    texel = 2.0 * CUBE_FOV_MARGIN / TILE_PX
    return [
        ShadowTile(index, PERSPECTIVE, perspective_view(pos, d, fov, near, far), texel, pos) for d in CUBE
    ]


def shadow_tiles(lights: list[Light], points: np.ndarray) -> tuple[list[ShadowTile], int]:
    """Tiles of every shadow-casting lamp, strongest first, at most MAX_TILES; returns (tiles, lamps
    left without shadows for want of tiles). Suns rank by strength, the others by power."""
    order = sorted(
        (i for i, li in enumerate(lights) if li.shadow), key=lambda i: -float(np.max(lights[i].color))
    )
    order.sort(key=lambda i: lights[i].kind != "SUN")  # (stable) a sun first: it shadows everything
    tiles: list[ShadowTile] = []
    left = 0
    for i in order:  # a handful of lamps
        mine = lamp_tiles(lights[i], i, points)
        if len(tiles) + len(mine) > MAX_TILES:
            left += 1
            continue
        tiles += mine
    return tiles, left


TABLE_WIDTH = 8  # texels per row of the shadow table


def shadow_table(tiles: list[ShadowTile], n_lights: int) -> np.ndarray:
    """(n_lights + len(tiles), TABLE_WIDTH, 4) float32 rows the shaders read (c3rc_shading.glsl).

    Row i < n_lights, lamp i: texel 0 = (first tile, tile count, 0, 0). Row n_lights + k, tile k:
    texels 0-3 its matrix' columns, 4 = (lamp position or light direction, kind), 5 = (texel size,
    orthographic depth range, 0, 0).
    """
    rows = np.zeros((max(n_lights + len(tiles), 1), TABLE_WIDTH, 4), np.float32)
    for k, t in enumerate(tiles):  # at most MAX_TILES
        if rows[t.lamp, 0, 1] == 0:
            rows[t.lamp, 0, 0] = k
        rows[t.lamp, 0, 1] += 1
        r = n_lights + k
        rows[r, 0:4] = np.asarray(t.matrix, np.float32).T  # columns, as GLSL's mat4
        rows[r, 4] = (*np.asarray(t.position, np.float32), t.kind)
        rows[r, 5] = (t.texel, t.depth_range, 0.0, 0.0)
    return rows
