"""Culling on the real teapot + bunny (read from ../shared/data, skipped where absent) and on the
procedural stand-ins that a fresh clone always has (a teapot-like reflector, a bumpy sphere)."""

import pytest

from c3rc_reflections.addon.dev.bench_core import bench_culling

pytestmark = pytest.mark.slow


def test_culling_loses_no_valid_projection_on_teapot_and_bunny(shared_data):
    (row,) = bench_culling(str(shared_data), points=6000, leaf_sizes=(64,), repeats=1, check_points=400,
                           with_exact=False)  # fmt: skip
    assert row["scene"] == "teapot.obj welded, stanford-bunny.obj"
    assert row["cameras"] > 2000
    assert row["lost"] == 0  # brute force over every camera: each valid projection is a candidate
    assert row["valid_fraction"] >= 0.4  # the target at the default leaf size


def test_culling_loses_no_valid_projection_on_the_stand_ins():
    (row,) = bench_culling(None, points=6000, leaf_sizes=(64,), repeats=1, check_points=400, with_exact=False)
    assert row["scene"] == "procedural teapot-like reflector, procedural diffuse"
    assert row["cameras"] > 1000
    assert row["lost"] == 0
    assert row["valid_fraction"] >= 0.4
