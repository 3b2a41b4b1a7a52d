"""The gpu module works headless: a shader from gpu_shaders/ draws known pixels into an offscreen."""

import numpy as np
import pytest

pytestmark = pytest.mark.gpu


def test_backend_is_described(gpu_info):
    assert gpu_info.renderer and gpu_info.version
    assert gpu_info.method in {"gpu.init", "workbench-render", "interactive"}


def test_flat_color_shader_fills_exactly_the_left_half(gpu_info):
    import gpu
    from gpu_extras.batch import batch_for_shader

    from c3rc_reflections import gpu_shaders

    shader = gpu_shaders.get("flat_color")
    assert gpu_shaders.get("flat_color") is shader, "shaders are compiled once and cached"
    w, h = 16, 8
    color = (0.25, 0.5, 0.75, 1.0)
    quad = [(-1.0, -1.0), (0.0, -1.0), (0.0, 1.0), (-1.0, 1.0)]
    batch = batch_for_shader(shader, "TRIS", {"pos": quad}, indices=[(0, 1, 2), (0, 2, 3)])
    offscreen = gpu.types.GPUOffScreen(w, h)
    try:
        with offscreen.bind():
            fb = gpu.state.active_framebuffer_get()
            fb.clear(color=(0.0, 0.0, 0.0, 0.0), depth=1.0)
            shader.uniform_float("color", color)
            batch.draw(shader)
            pixels = np.array(fb.read_color(0, 0, w, h, 4, 0, "FLOAT").to_list(), dtype=np.float32)
    finally:
        offscreen.free()
    pixels = pixels.reshape(h, w, 4)
    np.testing.assert_allclose(pixels[:, : w // 2], np.broadcast_to(color, (h, w // 2, 4)), atol=1 / 255)
    np.testing.assert_array_equal(pixels[:, w // 2 :], 0.0)


def test_every_shader_compiles(gpu_info):
    # compute_forward.supported() takes a shader that fails to build for a GPU without compute
    # shaders, and the compute path's tests would then skip: a build error must fail here instead.
    import bpy

    from c3rc_reflections import gpu_shaders
    from c3rc_reflections.addon.gpu import compute_forward

    compute = bpy.app.version >= (5, 0, 0)  # 4.5's compute images are unusable (the vertex path draws)
    for name, spec in gpu_shaders.SPECS.items():
        if spec.is_compute and not compute:
            continue
        assert gpu_shaders.get(name) is not None, name
    assert compute_forward.supported() == compute
