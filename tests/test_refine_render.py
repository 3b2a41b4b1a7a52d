"""Construction-ray refinement in the drawn frame: a coarse smooth tube's reflection lands where exact
rays put it on both forward paths (core/refine.py)."""

from dataclasses import replace

import numpy as np
import pytest
import raytrace
import scenes_numpy as S

from c3rc_reflections.addon.core.frame import FrameInputs, Occluder, Reflector
from c3rc_reflections.addon.core.mirror_bvh import build_bvh, intersect
from c3rc_reflections.addon.core.valid_reflection import valid_reflection_normal
from c3rc_reflections.addon.core.views import look_at, perspective
from c3rc_reflections.addon.dev import shapes

pytestmark = pytest.mark.gpu

BOX = shapes.box((0.4, 0.4, 0.4))
BOX_AT = np.array([0.6, -1.0, 0.2])


def _inputs(size=(256, 256)) -> FrameInputs:
    v, f, n = shapes.tube()
    src = S.source("box", *BOX, (0.85, 0.3, 0.1), 30000, S.translation(*BOX_AT))
    return FrameInputs(
        view_matrix=look_at((0.2, -4.5, 2.8), (0.0, 0.0, 0.5)),
        projection_matrix=perspective(np.radians(35.0), size[0] / size[1], 0.05, 100.0),
        viewport=size,
        reflectors=[Reflector("Tube", v, f, n)],
        sources=[src],
        occluders=[Occluder(v, f), Occluder(BOX[0] + BOX_AT, BOX[1])],
        background=(0.2, 0.4, 0.9),
        hole_radius=0,
    )


def _exact_positions(inp: FrameInputs) -> np.ndarray:
    """(H, W, 3) in float64, row 0 at the top: where each pixel's exact reflected ray (the flat
    triangle hit, the interpolated smooth normal, Cycles' tilt) meets the box; NaN elsewhere."""
    r = inp.reflectors[0]
    v, f, n = (np.asarray(x, np.float64) for x in (r.vertices, r.faces, r.normals))
    f = f.astype(np.int64)
    o, d = raytrace.pixel_rays(inp.view_proj, inp.viewport)
    shape = o.shape[:2]
    o, d = o.reshape(-1, 3), d.reshape(-1, 3)
    t, tri, uv = intersect(build_bvh(v, f), v, f, o, d)
    lo, hi = BOX_AT - 0.2, BOX_AT + 0.2
    out = np.full((len(o), 3), np.nan)
    i = np.flatnonzero(np.isfinite(t) & (t < raytrace.hit_box(o, d, lo, hi)))
    p = v[f[tri[i]]]
    ng = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    ng /= np.linalg.norm(ng, axis=1, keepdims=True)
    front = np.einsum("ij,ij->i", ng, d[i]) < 0
    i, ng = i[front], ng[front]
    w = np.c_[1 - uv[i].sum(1), uv[i]]
    nn = np.einsum("ij,ijk->ik", w, n[f[tri[i]]])
    nn = valid_reflection_normal(ng, -d[i], nn / np.linalg.norm(nn, axis=1, keepdims=True))
    x = o[i] + t[i, None] * d[i]
    rr = d[i] - 2 * np.einsum("ij,ij->i", d[i], nn)[:, None] * nn
    tb = raytrace.hit_box(x, rr, lo, hi)
    hit = np.isfinite(tb)
    out[i[hit]] = x[hit] + tb[hit, None] * rr[hit]
    return out.reshape(*shape, 3)


def test_a_coarse_tubes_reflection_lands_where_exact_rays_put_it(path_renderer):
    inp = _inputs()
    exact = _exact_positions(inp)
    errors = {}
    for refine in (True, False):
        out = path_renderer.render(replace(inp, max_ray_error_px=0.5 if refine else None), aov=True)
        pos = out["position"]
        both = np.isfinite(exact[..., 0]) & np.isfinite(pos[..., 0])
        assert both.sum() > 150
        errors[refine] = float(np.median(np.linalg.norm(pos[both] - exact[both], axis=-1)))
        if refine:
            assert out["stats"].refined_cameras > 0
            assert out["stats"].cameras > out["stats"].refined_cameras
        else:
            assert out["stats"].refined_cameras == 0
    if path_renderer.forward_path == "compute":  # measured 0.0022 against 0.0126 (world units)
        assert errors[True] < 0.5 * errors[False], errors
    else:  # the fixed 2-px splats' own error (0.05) hides it; never worse
        assert errors[True] < 1.1 * errors[False], errors
