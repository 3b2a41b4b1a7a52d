"""Slab hulls (core/slabs.py): where a camera's sweeping triangle turns over or narrows, and the leaf
pairs the slabs drop on a concave mirror, none of which holds a valid projection (float64 brute force)."""

import numpy as np
import pytest

from c3rc_reflections.addon.core import slabs
from c3rc_reflections.addon.core.c3rc import make_c3rcs, weld_vertex_normals
from c3rc_reflections.addon.core.frame import Reflector, Source, plan_frame
from c3rc_reflections.addon.core.kdtree import build_kdtree
from c3rc_reflections.addon.core.projection import project_all
from c3rc_reflections.addon.core.sampling import sample_mesh
from c3rc_reflections.addon.core.views import look_at, perspective
from c3rc_reflections.addon.dev import shapes

BASE = np.array([[[1.0, 0.0, 0.0], [-0.5, 0.8, 0.0], [-0.5, -0.8, 0.0]]])


def _times(d):
    return slabs.turn_over_times(BASE, np.asarray(d, np.float64)[None], np.array([10.0]))[0]


def test_where_the_sweeping_triangle_turns_over_or_narrows():
    # x converging to a line at t = 1 while y spreads: the triangle turns over there (n(t) . n(0) is
    # (1 - t)(1 + 0.1 t) |n(0)|^2), with no waist before it.
    line = BASE[0] * [-1.0, 0.1, 0.0] + [0.0, 0.0, 1.0]
    t = _times(line)
    assert t[0] == pytest.approx(1.0) and np.isnan(t[1:]).all()
    # All rays through one point at t = 2: the triangle shrinks to it and grows again, turned by half
    # a turn but not over (its normal keeps its side): the waist is there.
    focus = -0.5 * BASE[0] + [0.0, 0.0, 1.0]
    t = _times(focus)
    assert np.isfinite(t[0]) and t[np.isfinite(t)] == pytest.approx(2.0)
    # Diverging rays (a convex mirror's): the triangle only grows, no slab breaks.
    assert np.isnan(_times(BASE[0] + [0.0, 0.0, 1.0])).all()
    # Breaks beyond the rays' bound do not count.
    assert np.isnan(slabs.turn_over_times(BASE, line[None], np.array([0.9]))).all()
    cams, ends = slabs.slab_breaks(
        np.repeat(BASE, 2, 0), np.stack([line, BASE[0] + [0, 0, 1.0]]), np.full(2, 5.0)
    )
    assert (
        cams.tolist() == [0] and ends[0, :3] == pytest.approx([0.0, 1.0, 5.0]) and np.isnan(ends[0, 3:]).all()
    )


def _bowl_plan():
    v, f = shapes.bowl(2.0, 24, 8, 60.0)
    bowl = Reflector("bowl", v, f, weld_vertex_normals(v, f)[1])
    bv, bf = shapes.box((0.5, 0.5, 0.5))
    pts = sample_mesh(bv, bf, count=3000, seed=3).positions
    tree = build_kdtree(pts, leaf_size=16)
    m = np.eye(4)
    m[:3, 3] = (0.0, 1.5, 1.5)  # over the bowl's rim, seen through its focus
    src = Source("box", tree, m, pts[tree.order])
    eye = np.array([0.5, -3.0, 3.5])
    proj = perspective(np.radians(40.0), 1.0, 0.1, 100.0)
    return plan_frame([bowl], eye, proj @ look_at(eye, (0, 0, 0.5)), (256, 256), [src]), src


def test_a_concave_mirror_keeps_every_valid_projection_from_far_fewer_candidates(monkeypatch):
    plan, src = _bowl_plan()
    monkeypatch.setattr(slabs, "ENABLED", False)
    whole, _ = _bowl_plan()
    # Measured: 19.3k candidate points of 30.7k, 1,383 leaf pairs dropped.
    assert plan.stats.slab_dropped_pairs > 500 and whole.stats.slab_dropped_pairs == 0
    assert plan.stats.candidate_points < 0.75 * whole.stats.candidate_points
    assert np.array_equal(plan.cams.v, whole.cams.v)
    tree = src.tree
    every = np.arange(0, tree.n_points, 3)  # a third of the points, in tree order
    world = np.asarray(src.positions, np.float64)[every] + src.matrix_world[:3, 3]
    valid = project_all(make_c3rcs(plan.cams.v, plan.cams.d, dtype=np.float64), world).valid.any(axis=2)
    assert valid.sum() > 300
    pairs = plan.sources[0]
    have = np.zeros((plan.cams.count, tree.n_points), bool)
    for cam, start, count in zip(pairs.cam, pairs.start, pairs.leaf_count, strict=True):  # a test's check
        if start < tree.n_points:
            have[cam, start : start + count] = True
    assert not np.any(valid & ~have[:, every])
