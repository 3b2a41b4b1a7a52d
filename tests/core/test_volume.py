"""Tests of the box / C3RC view-volume test: conservative against brute force, and tight."""

import numpy as np
import pytest

from c3rc_reflections.addon.core.c3rc import make_c3rcs
from c3rc_reflections.addon.core.projection import project
from c3rc_reflections.addon.core.sweeping import multi_projection_intervals
from c3rc_reflections.addon.core.volume import box_intersects_hull, box_intersects_view_volume


def _unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


BASE = np.array([[0, 0, 0], [1, 0, 0], [0.3, 0.9, 0.0]])


def _cams(rng, n, dtype=np.float64):
    v = BASE + 0.2 * rng.normal(size=(n, 3, 3))
    apex = np.array([0.4, 0.3, 1.5]) + 0.3 * rng.normal(size=(n, 1, 3))
    d = apex + 0.5 * rng.normal(size=(n, 3, 3)) - v  # converging, often folding
    h = n // 2
    d[:h] = _unit([0, 0, 1.0] + 0.5 * rng.normal(size=(h, 3, 3)))  # divergent / mixed
    return make_c3rcs(v.astype(dtype), d.astype(dtype))


def _boxes(rng, k):
    c = np.column_stack([rng.uniform(-1.5, 2.5, k), rng.uniform(-1.5, 2.5, k), rng.uniform(-0.5, 3.5, k)])
    hs = 10 ** rng.uniform(-2, 0, size=(k, 3))
    return c - hs, c + hs


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_conservative_against_brute_force(dtype):
    rng = np.random.default_rng(0)
    n, b, s = 30, 120, 100
    cams = _cams(rng, n, dtype)
    ci = np.repeat(np.arange(n), b)
    lo, hi = _boxes(rng, n * b)
    t_max = rng.uniform(0.5, 4.0, n * b)
    res = box_intersects_view_volume(cams, ci, lo, hi, t_max)
    hull = box_intersects_hull(cams, ci, lo, hi, t_max)
    assert not np.any(res & ~hull)
    P = lo[:, None] + rng.uniform(size=(n * b, s, 3)) * (hi - lo)[:, None]
    # Dense samples on the box faces too, where a thin intersection is most likely.
    r = project(cams, np.repeat(ci, s), P.reshape(-1, 3).astype(dtype))
    inside = (r.valid & (r.t <= np.repeat(t_max, s)[:, None])).any(axis=1).reshape(n * b, s).any(axis=1)
    assert inside.sum() > 100
    assert not np.any(inside & ~res), "a box with a validly projecting point was culled"
    assert not np.any(inside & ~hull)
    # The exact path is tighter than the hull where the camera does not fold.
    mp = multi_projection_intervals(cams)
    fold = np.any(mp.t_lo[ci] <= t_max[:, None], axis=1)
    assert np.count_nonzero(hull & ~res & ~fold) > 0


def test_special_boxes():
    v = BASE[None]
    cams = make_c3rcs(v, v - [0.4, 0.3, -1.0])  # divergent from a point behind the base
    mp = multi_projection_intervals(cams)
    assert not mp.possible[0]
    lo = np.array(
        [
            [-50, -50, -50],  # contains the whole truncated volume
            [0.2, 0.2, -0.01],  # holds part of the base, tiny
            [5.0, 5.0, 5.0],  # far away
            [0.2, 0.2, -1.0],  # behind the base
            [0.25, 0.2, 0.5],  # inside the volume, no corner outside
            [0.2, 0.2, 3.0],  # beyond t_max
        ]
    )
    hi = np.array(
        [[50, 50, 50], [0.21, 0.21, 0.01], [6, 6, 6], [0.4, 0.4, -0.5], [0.26, 0.21, 0.51], [0.3, 0.3, 3.5]]
    )
    res = box_intersects_view_volume(cams, np.zeros(6, np.int64), lo, hi, 1.5)
    assert res.tolist() == [True, True, False, False, True, False]


def test_thin_box_straddling_a_wall_without_corners_inside():
    # A long thin box crossing the volume sideways: no corner projects, only walls/edges catch it.
    v = BASE[None]
    d = np.tile([0, 0, 1.0], (1, 3, 1))
    cams = make_c3rcs(v, d)
    lo = np.array([[-2.0, 0.3, 0.5]])
    hi = np.array([[3.0, 0.301, 0.501]])
    assert box_intersects_view_volume(cams, np.zeros(1, np.int64), lo, hi, 1.0)[0]
    # The same box above t_max is out.
    assert not box_intersects_view_volume(cams, np.zeros(1, np.int64), lo + [0, 0, 2], hi + [0, 0, 2], 1.0)[0]


def test_malformed_inputs():
    cams = make_c3rcs(BASE[None], np.tile([0, 0, 1.0], (1, 3, 1)))
    with pytest.raises(ValueError):
        box_intersects_view_volume(cams, np.zeros(1, np.int64), np.zeros((1, 3)), -np.ones((1, 3)), 1.0)
    with pytest.raises(ValueError):
        box_intersects_view_volume(cams, np.zeros(1, np.int64), np.zeros((1, 3)), np.ones((1, 3)), -1.0)
    with pytest.raises(ValueError):
        box_intersects_view_volume(cams, np.ones(1, np.int64), np.zeros((1, 3)), np.ones((1, 3)), 1.0)
    with pytest.raises(ValueError):
        box_intersects_view_volume(cams, np.zeros(1, np.int64), np.zeros((1, 2)), np.ones((1, 2)), 1.0)
