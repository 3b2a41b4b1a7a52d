"""The forward phase's GLSL solver, probed pair by pair, against the numpy reference it mirrors."""

import numpy as np
import pytest

from c3rc_reflections.addon.core.c3rc import make_c3rcs
from c3rc_reflections.addon.core.projection import project
from c3rc_reflections.addon.dev.stability import near_fold_pairs

pytestmark = pytest.mark.gpu


def generic_pairs(rng, n):
    v = rng.normal(size=(n, 3, 3))
    d = rng.normal(size=(n, 3, 3)) * 0.3 + np.array([0.0, 0.0, 1.0])
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    bary = rng.dirichlet([1.0, 1.0, 1.0], n)
    t = rng.uniform(0.1, 3.0, n)
    P = np.einsum("kj,kjx->kx", bary, v) + t[:, None] * np.einsum("kj,kjx->kx", bary, d)
    return v, d, P, bary, t


def numpy32(v, d, P):
    return project(
        make_c3rcs(v.astype(np.float32), d.astype(np.float32)), np.arange(len(P)), P.astype(np.float32)
    )


def test_the_shader_finds_what_numpy_finds(gpu_info):
    from c3rc_reflections.addon.gpu.probe import probe_projection

    rng = np.random.default_rng(7)
    v, d, P, bary, t = generic_pairs(rng, 4000)
    g, n = probe_projection(v, d, P), numpy32(v, d, P)
    assert np.mean(g.count == n.count) > 0.995
    # The constructed projection is among the shader's, with float32 accuracy, at numpy's t. (The
    # shader packs valid projections into the first slots; numpy keeps the cubic's root order.)
    rows = np.arange(len(P))

    def match(bary_k, valid):
        err = np.where(valid, np.abs(bary_k - bary[:, None]).max(-1), np.inf)
        k = np.argmin(err, 1)
        return k, err[rows, k]

    kg, eg = match(g.bary, g.valid)
    kn, en = match(n.bary, n.valid)
    assert np.mean(eg < 1e-3) > 0.99
    both = (eg < 1e-3) & (en < 1e-3)
    rel_t = np.abs(g.t[rows, kg] - n.t[rows, kn]) / (np.abs(n.t[rows, kn]) + 1.0)
    assert np.percentile(rel_t[both], 99) < 1e-4


def test_near_folds_lose_no_more_roots_on_the_gpu_than_in_numpy(gpu_info):
    """Pairs whose two roots are 1e-4..1e-3 L apart: the shader's near-double-root step keeps them.

    Without that step (a closed form and Newton only) the shader lost about twice numpy's share here.
    """
    from c3rc_reflections.addon.gpu.probe import probe_projection

    v, d, P, ref = near_fold_pairs(np.random.default_rng(3), 40000)
    assert len(P) > 1000
    lost_numpy = np.mean(numpy32(v, d, P).count < ref)
    lost_gpu = np.mean(probe_projection(v, d, P).count < ref)
    assert lost_numpy < 0.3
    assert lost_gpu <= 1.25 * lost_numpy + 0.02, (lost_gpu, lost_numpy)


def test_the_stability_suite_holds_for_the_shader(gpu_info):
    """`c3rc stability --gpu`: the shader's solver meets the float32 bar in every stiff case, slivers
    included. Before its error-free products were Dekker's (llvmpipe lowers GLSL fma to a multiply
    and an add, which zeroes the error term), slivers missed 0.3-1.3 % against a floor of 0.03-0.1 %.
    Offsets up to 1e6 meet it: pairs are moved near their camera first, as the renderer moves a frame
    to its reflectors."""
    from c3rc_reflections.addon.dev.stability import CASES, check_bar, run_stability

    rows = run_stability(n_pairs=2000, dtypes=("gpu",))
    assert len(rows) == len(CASES) and all(r["nan_count"] == 0 for r in rows)
    assert check_bar(rows) == []
    slivers = [r for r in rows if r["case"].startswith("sliver_")]
    assert len(slivers) >= 3 and all(r["p99_bary_error"] < 2e-4 for r in slivers)
