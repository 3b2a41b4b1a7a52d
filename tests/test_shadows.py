"""Sun shadows on the reflected points (core/shadows.py), checked on the GPU against exact rays."""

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


def _scene(**kw):
    fv, ff = shapes.plane(8.0, 8)
    floor = S.source("floor", fv, ff, (0.8, 0.8, 0.8), 120000)
    bv, bf = shapes.box(tuple(BOX_HI - BOX_LO), tuple(0.5 * (BOX_LO + BOX_HI)))
    box = S.source("box", bv, bf, (0.8, 0.2, 0.2), 20000)
    sun = Light("SUN", (3.0, 3.0, 3.0), np.zeros(3), SUN)
    mirror = _wall_mirror()
    inp = S.inputs(
        mirror, [(floor, (fv, ff)), (box, (bv, bf))], eye=(0.5, -3.0, 3.0), target=(0.0, 2.0, 1.0),
        splat_px=1.0, hole_radius=0, srgb=False, lights=[sun], ambient=AMBIENT, self_reflection=False, **kw,
    )  # fmt: skip
    inp.occluders = [Occluder(*mirror[:2]), Occluder(bv, bf)]  # the floor hides nothing from the eye here
    return inp


def _in_shadow(p):
    """Whether the ray from p towards the sun meets the box (exact slab test)."""
    o, d = p, -SUN
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (BOX_LO - o) / d, (BOX_HI - o) / d
    near = np.nanmax(np.minimum(t1, t2), axis=-1)
    far = np.nanmin(np.maximum(t1, t2), axis=-1)
    return far >= np.maximum(near, 0.0)


@pytest.mark.gpu
def test_the_box_shadows_the_floor_where_rays_to_the_sun_meet_it(path_renderer):
    out = path_renderer.render(_scene(), aov=True)
    off = path_renderer.render(_scene(shadows=False), aov=True)
    p = out["position"]
    floor = np.isfinite(p[..., 0]) & (np.abs(p[..., 2]) < 1e-3)
    pts = p[floor].astype(np.float64)
    dark = _in_shadow(pts)
    assert dark.sum() > 300 and (~dark).sum() > 300
    lit_value = 0.8 * (np.asarray(AMBIENT) + 3.0 * -SUN[2] / np.pi)
    shade_value = 0.8 * np.asarray(AMBIENT)
    got = out["image"][floor][:, 0]
    says_dark = np.abs(got - shade_value[0]) < np.abs(got - lit_value[0])
    assert (says_dark == dark).mean() > 0.99, (says_dark == dark).mean()
    # Away from the shadow's edge (map texels, splats blending) and the mirror's foot it is exact.
    edge = np.abs(pts[:, 1] - 2.0) < 0.05
    for dx, dy in ((-0.1, -0.1), (-0.1, 0.1), (0.1, -0.1), (0.1, 0.1)):
        edge |= _in_shadow(pts + [dx, dy, 0.0]) != dark
    err = np.abs(got[~edge] - np.where(dark[~edge], shade_value[0], lit_value[0]))
    assert np.percentile(err, 99.5) < 0.01, np.percentile(err, 99.5)
    # Without shadows the same floor is lit everywhere.
    q = off["position"]
    floor_off = np.isfinite(q[..., 0]) & (np.abs(q[..., 2]) < 1e-3)
    assert np.abs(off["image"][floor_off][:, 0] - lit_value[0]).max() < 0.01


def test_the_brightest_sun_casts_and_its_map_holds_the_scene():
    weak = Light("SUN", (1.0, 1.0, 1.0), np.zeros(3), np.array([0.0, 0.0, -1.0]))
    strong = Light("SUN", (5.0, 4.0, 3.0), np.zeros(3), SUN)
    lamp = Light("POINT", (900.0, 900.0, 900.0), np.ones(3), np.array([0.0, 0.0, -1.0]))
    assert shadows.shadow_sun([lamp, weak, strong]) == 2 and shadows.shadow_sun([lamp]) == -1
    pts = np.random.default_rng(0).normal(size=(500, 3)) * [3.0, 1.0, 0.5]
    m, texel, depth = shadows.sun_projection(SUN, pts)
    clip = np.c_[pts, np.ones(len(pts))] @ m.T
    assert np.abs(clip[:, :3]).max() < 1.0  # every point inside the map
    # Depth grows along the light: a point moved towards where the sun shines is deeper.
    deeper = np.c_[pts + SUN, np.ones(len(pts))] @ m.T
    assert np.all(deeper[:, 2] > clip[:, 2])
    assert texel > 0 and depth > 0
