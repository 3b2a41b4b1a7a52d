"""Lamp shadows on the reflected points (core/shadows.py), checked on the GPU against exact rays."""

import numpy as np
import pytest
import scenes_numpy as S

from c3rc_reflections.addon.core import shadows
from c3rc_reflections.addon.core.frame import Occluder
from c3rc_reflections.addon.core.lights import Light
from c3rc_reflections.addon.dev import shapes

SUN = np.array([0.4, 0.3, -1.0]) / np.linalg.norm([0.4, 0.3, -1.0])
BOX_LO, BOX_HI = np.array([-0.5, 0.0, 0.3]), np.array([0.5, 1.0, 1.3])
AMBIENT = (0.1, 0.1, 0.1)


def _wall_mirror():
    """A vertical planar mirror at y = 2 facing -y."""
    v, f = shapes.plane(6.0, 4)
    v = np.c_[v[:, 0], np.full(len(v), 2.0), v[:, 1] + 2.5]
    return v, f, np.tile([0.0, -1.0, 0.0], (len(v), 1))


LAMP_AT = np.array([0.8, -0.4, 2.6])
SPOT_AIM = np.array([-0.5, 1.0, -2.6]) / np.linalg.norm([-0.5, 1.0, -2.6])
LAMPS = {
    "sun": Light("SUN", (3.0, 3.0, 3.0), np.zeros(3), SUN),
    # 400 W at about 2.7 m: the floor under the box is lit about as much as by the sun
    "point": Light("POINT", (400.0, 400.0, 400.0), LAMP_AT, np.array([0.0, 0.0, -1.0])),
    # a cone of 100 degrees towards the box: one perspective tile
    "spot": Light("SPOT", (400.0,) * 3, LAMP_AT, SPOT_AIM, spot_size=np.radians(100.0), spot_blend=0.2),
}  # fmt: skip


def _scene(lamp="sun", **kw):
    fv, ff = shapes.plane(8.0, 8)
    floor = S.source("floor", fv, ff, (0.8, 0.8, 0.8), 120000)
    bv, bf = shapes.box(tuple(BOX_HI - BOX_LO), tuple(0.5 * (BOX_LO + BOX_HI)))
    box = S.source("box", bv, bf, (0.8, 0.2, 0.2), 20000)
    mirror = _wall_mirror()
    inp = S.inputs(
        mirror, [(floor, (fv, ff)), (box, (bv, bf))], eye=(0.5, -3.0, 3.0), target=(0.0, 2.0, 1.0),
        splat_px=1.0, hole_radius=0, srgb=False, lights=[LAMPS[lamp]], ambient=AMBIENT, self_reflection=False,
        **kw,
    )  # fmt: skip
    inp.occluders = [Occluder(*mirror[:2]), Occluder(bv, bf)]  # the floor hides nothing from the eye here
    return inp


def _in_shadow(p, lamp="sun"):
    """Whether the segment from p towards the lamp meets the box (exact slab test)."""
    o = p
    d = np.broadcast_to(-SUN, p.shape) if lamp == "sun" else LAMP_AT - p
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (BOX_LO - o) / d, (BOX_HI - o) / d
    near = np.nanmax(np.minimum(t1, t2), axis=-1)
    far = np.nanmin(np.maximum(t1, t2), axis=-1)
    reach = np.inf if lamp == "sun" else 1.0
    return (far >= np.maximum(near, 0.0)) & (near <= reach)


def _lit(points, lamp):
    """Linear red of the lit floor: 0.8 x (ambient + E / pi), E from the lamp formulas."""
    from c3rc_reflections.addon.core.lights import diffuse_irradiance

    e = diffuse_irradiance([LAMPS[lamp]], points, np.tile([0.0, 0.0, 1.0], (len(points), 1)))[:, 0]
    return 0.8 * (AMBIENT[0] + e / np.pi)


@pytest.mark.gpu
@pytest.mark.parametrize("lamp", ["sun", "point", "spot"])
def test_the_box_shadows_the_floor_where_rays_to_the_lamp_meet_it(path_renderer, lamp):
    out = path_renderer.render(_scene(lamp), aov=True)
    off = path_renderer.render(_scene(lamp, shadows=False), aov=True)
    p = out["position"]
    floor = np.isfinite(p[..., 0]) & (np.abs(p[..., 2]) < 1e-3)
    pts = p[floor].astype(np.float64)
    dark = _in_shadow(pts, lamp)
    lit_value, shade_value = _lit(pts, lamp), 0.8 * AMBIENT[0]
    assert dark.sum() > 300 and (~dark & (lit_value > shade_value + 0.1)).sum() > 300
    got = out["image"][floor][:, 0]
    says_dark = np.abs(got - shade_value) < np.abs(got - lit_value)
    lamp_reaches = lit_value > shade_value + 0.1  # inside a spot's cone: lit and shadowed differ
    assert lamp_reaches.sum() > 1000
    assert (says_dark == dark)[lamp_reaches].mean() > 0.99, (says_dark == dark)[lamp_reaches].mean()
    # Away from the shadow's edge (map texels, splats blending) and the mirror's foot it is exact.
    edge = np.abs(pts[:, 1] - 2.0) < 0.05
    for dx, dy in ((-0.1, -0.1), (-0.1, 0.1), (0.1, -0.1), (0.1, 0.1)):
        edge |= _in_shadow(pts + [dx, dy, 0.0], lamp) != dark
    err = np.abs(got[~edge] - np.where(dark[~edge], shade_value, lit_value[~edge]))
    assert np.percentile(err, 99.5) < 0.01 * max(1.0, lit_value.max()), np.percentile(err, 99.5)
    # Without shadows the same floor is lit everywhere.
    q = off["position"]
    floor_off = np.isfinite(q[..., 0]) & (np.abs(q[..., 2]) < 1e-3)
    lit_off = _lit(q[floor_off].astype(np.float64), lamp)
    assert np.percentile(np.abs(off["image"][floor_off][:, 0] - lit_off), 99.5) < 0.01 * max(
        1.0, lit_off.max()
    )


def test_each_lamp_gets_its_tiles_and_each_tile_holds_the_scene():
    pts = np.random.default_rng(0).normal(size=(500, 3)) * [3.0, 1.0, 0.5]
    weak = Light("SUN", (1.0, 1.0, 1.0), np.zeros(3), np.array([0.0, 0.0, -1.0]))
    off = Light(
        "POINT", (90.0, 90.0, 90.0), np.array([0.0, 0.0, 4.0]), np.array([0.0, 0.0, -1.0]), shadow=False
    )
    wide = Light("SPOT", (300.0, 300.0, 300.0), LAMP_AT, SPOT_AIM, spot_size=np.radians(150.0))
    tiles, left = shadows.shadow_tiles([LAMPS["point"], weak, off, LAMPS["sun"], wide], pts)
    # Suns first, the strongest first; a point lamp's cube; a spot wider than a tile's cone is a cube too.
    assert [t.lamp for t in tiles] == [3, 1, *[0] * 6] and left == 1  # the wide spot's cube did not fit
    sun = tiles[0]
    clip = np.c_[pts, np.ones(len(pts))] @ sun.matrix.T
    assert np.abs(clip[:, :3]).max() < 1.0  # every point inside the sun's tile
    deeper = np.c_[pts + SUN, np.ones(len(pts))] @ sun.matrix.T
    assert np.all(deeper[:, 2] > clip[:, 2])  # depth grows along the light
    # Every direction from the point lamp falls in one of its six faces.
    cube = tiles[2:]
    c = np.stack([np.c_[pts, np.ones(len(pts))] @ t.matrix.T for t in cube])
    inside = (c[..., 3] > 0) & (np.abs(c[..., 0] / c[..., 3]) <= 1) & (np.abs(c[..., 1] / c[..., 3]) <= 1)
    assert np.all(inside.any(axis=0))
    narrow = Light("SPOT", (9.0, 9.0, 9.0), LAMP_AT, np.array([0.0, 0.0, -1.0]), spot_size=np.radians(60.0))
    assert len(shadows.lamp_tiles(narrow, 0, pts)) == 1
    table = shadows.shadow_table(tiles, 5)
    assert table[3, 0, :2].tolist() == [0, 1] and table[0, 0, :2].tolist() == [2, 6] and table[2, 0, 1] == 0


@pytest.mark.gpu
def test_an_occluder_moves_by_its_matrix_alone(path_renderer):
    """The box as an occluder in its own coordinates with its matrix: moved (turned and shifted, with
    its points), its GPU copy stays and the frame is the frame of its world-space vertices; the point
    lamp's shadow tiles move with it."""
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    centre = 0.5 * (BOX_LO + BOX_HI)
    bv, bf = shapes.box(tuple(BOX_HI - BOX_LO))  # about its own centre
    inp = _scene("point")
    world = []
    for k, pose in enumerate([S.turned(0.0, centre), S.turned(0.5, centre + [0.3, -0.2, 0.0])]):
        inp.sources[1].matrix_world = pose
        inp.occluders[1] = Occluder(bv, bf, "box", pose)
        out = path_renderer.render(inp)
        if k == 0:
            builds = path_renderer.batch_builds
        fresh = ReflectionRenderer(forward_path=path_renderer.forward_path)
        try:
            placed = bv @ pose[:3, :3].T + pose[:3, 3]
            inp.occluders[1] = Occluder(placed, bf)  # world-space vertices, no key: uploaded anew
            world.append(fresh.render(inp)["image"])
        finally:
            fresh.free()
        assert np.abs(out["image"] - world[-1]).max() < 2e-3
    assert path_renderer.batch_builds == builds  # the move uploaded no mesh
    assert np.abs(world[0] - world[1]).max() > 0.2  # and it moved what the frame shows
