"""Pass 1c's skip of the rays that leave too steeply to meet a mirror (core/horizon.py on the GPU,
mirror_horizon.comp.glsl; the test in forward_self.comp.glsl): its bound is never below what sampled
points see, and a frame drawn with the skip is the frame without it, bit for bit."""

import numpy as np
import pytest
import raytrace
import scenes_numpy as S

from c3rc_reflections.addon.core.frame import Reflector
from c3rc_reflections.addon.core.horizon import elevation_bounds
from c3rc_reflections.addon.core.mirror_bvh import TABLE_SHIFT, MirrorMesh

pytestmark = pytest.mark.gpu


def _needs_compute():
    from c3rc_reflections.addon.gpu.compute_forward import supported

    if not supported():
        pytest.skip("Blender 4.5 has no compute path (pass 1c runs there only)")


@pytest.mark.parametrize("offset", [0.0, 1e3])
def test_gpu_bounds_are_never_below_what_the_mirror_shows(gpu_info, offset):
    _needs_compute()
    from c3rc_reflections.addon.gpu.horizon import gpu_elevation_bounds
    from c3rc_reflections.addon.gpu.targets import texture_rgba32f

    v, f, n = S.torus_reflector(offset)
    mesh = MirrorMesh.of([Reflector("T", v - offset, f, n)])  # the frame's relative coordinates
    nodes, slots = mesh.tables()
    width = 1 << TABLE_SHIFT
    t_min = 1e-4 * np.linalg.norm(np.ptp(v, axis=0))
    corners = (v - offset)[f]
    gpu = gpu_elevation_bounds(
        corners,
        texture_rgba32f(nodes, width)[0],
        texture_rgba32f(slots, width)[0],
        mesh.bvh.leaf_size,
        mesh.bvh.n_leaves,
        t_min,
    )
    seen = raytrace.highest_elevation(corners, corners, t_min)
    assert np.all(gpu >= seen - 1e-9), np.max(seen - gpu)
    ref = elevation_bounds(corners, mesh.bvh, corners, t_min)
    # float32's slack costs little of the skip: the outer half of the torus sees nothing above it
    assert np.mean(gpu < 0.5) >= np.mean(ref < 0.5) - 0.05 and np.mean(gpu < 0.5) > 0.3


def test_a_frame_with_the_skip_is_the_frame_without_it(gpu_info, monkeypatch):
    """A chrome torus beside a box: its inner wall sees itself (traced), its outer wall's steep rays
    are skipped; the image and the second hits are the same either way."""
    _needs_compute()
    from c3rc_reflections.addon.gpu import renderer as R

    inp = S.torus_beside_a_box()
    inp.reflectors[0].key = "torus"  # the bounds are kept by key: made on the second frame that sees it
    out = {}
    for horizon in (False, True):
        monkeypatch.setattr(R, "HORIZON", horizon)
        r = R.ReflectionRenderer(forward_path="compute")
        try:
            out[horizon] = [r.render(inp) for _ in range(2)]
        finally:
            r.free()
    first, on, off = out[True][0]["stats"], out[True][1]["stats"], out[False][1]["stats"]
    assert first.second_hits_skipped == 0  # one frame of a geometry: every ray traced
    assert off.second_hits > 100 and off.second_hits_skipped == 0
    assert on.second_hits == off.second_hits and on.second_hits_skipped > 2000
    assert np.array_equal(out[True][1]["image"], out[False][1]["image"])
