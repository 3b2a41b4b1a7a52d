"""Culling on generated stand-ins for the teapot + bunny scene (a teapot-like reflector with handle,
spout and knob, and a bumpy sphere), so every clone runs it. The real meshes (the benchmark data folder, not
in the repository) are checked by `make bench`, whose culling table reports the same `lost` count."""

import pytest

from c3rc_reflections.addon.dev.bench_core import bench_culling

pytestmark = pytest.mark.slow


def test_culling_loses_no_valid_projection_on_the_stand_ins():
    (row,) = bench_culling(None, points=6000, leaf_sizes=(64,), repeats=1, check_points=400, with_exact=False)
    assert row["scene"] == "procedural teapot-like reflector, procedural diffuse"
    assert row["cameras"] > 1000
    assert row["lost"] == 0
    assert row["valid_fraction"] >= 0.4
