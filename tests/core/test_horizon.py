"""The bound on how high above its plane a reflector triangle sees a mirror (core/horizon.py): never
below what sampled points see (a ray it lets pass-by untraced would meet nothing), and low where the
mirror is convex (the skip is worth having)."""

import numpy as np
import pytest
import raytrace

from c3rc_reflections.addon.core.horizon import ACCEPT, elevation_bounds
from c3rc_reflections.addon.core.mirror_bvh import build_bvh
from c3rc_reflections.addon.dev import shapes


def _bounds(v, f, t_min_share=1e-4):
    v, f = np.asarray(v, float), np.asarray(f, np.int64)
    t_min = t_min_share * np.linalg.norm(np.ptp(v, axis=0))
    return elevation_bounds(v[f], build_bvh(v, f), v[f], t_min), v[f], t_min


@pytest.mark.parametrize("shape", ["torus", "bowl", "teapot_like"])
def test_the_bound_is_never_below_what_the_mirror_shows(shape):
    v, f = {
        "torus": lambda: shapes.torus(segments=24, sides=12),
        "bowl": lambda: shapes.bowl(segments=24, rings=8)[:2],
        "teapot_like": shapes.teapot_like,
    }[shape]()
    bound, corners, t_min = _bounds(v, f)
    some = np.linspace(0, len(corners) - 1, min(len(corners), 120)).astype(int)  # the truth is slow
    seen = raytrace.highest_elevation(corners[some], corners, t_min)
    # within rounding: a coplanar neighbour seen at 1e-14 (the trace's slack is 1e-5)
    assert np.all(bound[some] >= seen - 1e-9), np.max(seen - bound[some])
    if shape != "bowl":  # (seen from inside, all of it sees the rest of it)
        # the skip leaves something to skip: many triangles see nothing above a moderate elevation
        assert np.mean(bound < 0.5) > 0.1


def test_a_convex_mirror_is_low_everywhere():
    """Nothing of a sphere rises above its own tangent planes: every triangle's bound is at most the
    share a box is accepted at, and most are below zero (its leaves lie wholly below the plane)."""
    v, f = shapes.uv_sphere(1.0, 32, 16)
    bound, _, _ = _bounds(v, f)
    assert np.all(bound <= ACCEPT + 1e-9)
