"""Tests of the stability report: the bar over every stiff case, and the sphere-mirror trend."""

import numpy as np
import pytest

from c3rc_reflections.addon.dev.stability import (
    CASES,
    alhazen_table,
    check_bar,
    format_report,
    run_stability,
    uv_sphere,
)


@pytest.fixture(scope="module")
def rows():
    return run_stability(n_pairs=4000, seed=0)


def test_every_case_in_both_dtypes(rows):
    # Far from the origin the float64 inputs are rounded before any solver runs: float32 rows only.
    want = {
        (c, d)
        for c in CASES
        for d in ("float32", "float64")
        if not (d == "float64" and c.startswith("offset_"))
    }
    assert {(r["case"], r["dtype"]) for r in rows} == want
    for r in rows:
        assert r["pairs"] == 4000
        assert 0 <= r["miss_rate"] <= 1 and 0 <= r["floor_miss_rate"] <= 1


def test_bar(rows):
    assert all(r["nan_count"] == 0 for r in rows)
    assert all(r["miss_rate"] == 0 for r in rows if r["dtype"] == "float64")
    assert check_bar(rows) == []


def test_bar_detects_failures(rows):
    bad = [dict(rows[0], miss_rate=0.5, floor_miss_rate=0.1, dtype="float32"), dict(rows[1], nan_count=1)]
    assert len(check_bar(bad)) == 2


def test_float32_is_worse_than_float64_but_finite(rows):
    by = {(r["case"], r["dtype"]): r for r in rows}
    for c in (c for c in CASES if not c.startswith("offset_")):
        assert by[(c, "float32")]["p99_bary_error"] >= by[(c, "float64")]["p99_bary_error"]
        assert by[(c, "float64")]["p99_bary_error"] < 1e-8


def test_uv_sphere_is_closed_and_outward():
    v, f, n = uv_sphere(12, 6)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    assert np.all(np.sum(fn * v[f].mean(1), 1) > 0)
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2)


def test_alhazen_error_falls_with_tessellation(rows):
    table = alhazen_table(tessellations=(8, 16, 32), n_points=80)
    assert [t["tessellation"] for t in table] == [8, 16, 32]
    med = [t["median_px"] for t in table]
    p95 = [t["p95_px"] for t in table]
    assert med[0] > med[1] > med[2] and p95[0] > p95[1] > p95[2]
    assert med[2] < 0.5 * med[0]
    assert all(t["missing"] <= 0.05 * t["points"] for t in table)
    text = format_report(rows, table)
    assert "| case |" in text and "Sphere mirror" in text and "met in every case" in text
