"""The POST_VIEW draw handler draws reflections into the viewport's framebuffer (headless).

The drawing runs in a fresh interpreter (this file as a script): draw_view3d can crash on state that
earlier tests left in the process (objects deleted while a screen referenced them), and a test must
not depend on what ran before it.
"""

import json
import subprocess
import sys

import bpy
import numpy as np
import pytest
from blend_helpers import make_mesh
from mathutils import Matrix

from c3rc_reflections.addon.core.views import look_at, to_pixels
from c3rc_reflections.addon.dev import shapes

pytestmark = pytest.mark.gpu


def _object(name, verts, faces, color, metallic, roughness, location=(0, 0, 0)):
    return make_mesh(name, verts, faces, location, color=color, metallic=metallic, roughness=roughness)


def _draw(context, area, region, space, with_overlay):
    """draw_view3d into an offscreen, then (optionally) the add-on's callback over it, as Blender does."""
    import gpu

    from c3rc_reflections.addon.gpu.targets import read_pixels
    from c3rc_reflections.addon.ui import viewport

    rv3d = space.region_3d
    w, h = region.width, region.height
    off = gpu.types.GPUOffScreen(w, h)
    try:
        off.draw_view3d(
            context.scene, context.view_layer, space, region, rv3d.view_matrix, rv3d.window_matrix
        )
        with off.bind():
            if with_overlay:
                with context.temp_override(area=area, region=region, space_data=space):
                    viewport.draw_callback()
            return read_pixels(gpu.state.active_framebuffer_get(), w, h)[::-1]
    finally:
        off.free()


def measure() -> dict:
    """Build the scene, draw the viewport with and without the overlay, describe what changed."""
    import c3rc_reflections
    from c3rc_reflections.addon.blender import live, runtime
    from c3rc_reflections.addon.gpu.init import ensure_gpu
    from c3rc_reflections.addon.ui import viewport

    ensure_gpu()
    bpy.ops.wm.read_homefile(app_template="")
    c3rc_reflections.register()
    context = bpy.context
    bpy.data.objects.remove(bpy.data.objects["Cube"])
    pv, pf = shapes.plane(6.0, 4)
    _object("Mirror", pv, pf, (0.9, 0.9, 0.9), metallic=1.0, roughness=0.02)
    bv, bf = shapes.box((0.8, 0.8, 0.8))
    _object("Box", bv, bf, (0.05, 0.1, 0.9), metallic=0.0, roughness=0.6, location=(0, 0.6, 0.8))
    context.scene.c3rc.enabled = True
    context.scene.c3rc.density = 20000.0

    area = next(a for a in context.screen.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    space = area.spaces.active
    space.overlay.show_overlays = False
    space.region_3d.view_matrix = Matrix(look_at((0.0, -5.0, 2.5), (0.0, 0.4, 0.2)).tolist())

    context.evaluated_depsgraph_get()  # headless, nothing else evaluates the new objects before drawing
    before = _draw(context, area, region, space, with_overlay=False)
    # The first frame samples nothing inside the draw callback: it queues the sampling on a timer.
    _draw(context, area, region, space, with_overlay=True)
    first_frame_points = viewport.cache().total_points()
    queued = sorted(type(job).__name__ for _name, job in runtime.get().jobs)
    while live.step_jobs() is not None:  # what the timer does between frames
        pass
    after = _draw(context, area, region, space, with_overlay=True)
    changed = np.any(np.abs(after[..., :3] - before[..., :3]) > 2 / 255, axis=-1)
    blue = (after[..., 2] > after[..., 0] + 0.2) & changed
    rows, cols = np.nonzero(blue)
    # Screen bounds of the box's mirror image (the box mirrored in z = 0).
    proj = np.array(space.region_3d.window_matrix) @ np.array(space.region_3d.view_matrix)
    px = to_pixels((bv + [0.0, 0.6, 0.8]) * [1, 1, -1], proj, (region.width, region.height))
    return {
        "error": viewport.last_error(),
        "first_frame_points": first_frame_points,
        "queued": queued,
        "draws_mirror_points": runtime.get().renderer.draws_mirror_points,
        "cameras": viewport.last_stats().get("cameras", 0),
        "blue": int(blue.sum()),
        "rows": [int(rows.min()), int(rows.max())] if len(rows) else None,
        "cols": [int(cols.min()), int(cols.max())] if len(cols) else None,
        "image_rows": [float(px[:, 1].min()), float(px[:, 1].max())],
        "image_cols": [float(px[:, 0].min()), float(px[:, 0].max())],
    }


def test_draw_handler_draws_the_reflection_into_the_viewport(gpu_info):
    done = subprocess.run([sys.executable, __file__], capture_output=True, text=True, timeout=300)
    line = [ln for ln in done.stdout.splitlines() if ln.startswith("C3RC_RESULT ")]
    assert done.returncode == 0 and line, done.stdout[-2000:] + done.stderr[-3000:]
    r = json.loads(line[0].split(" ", 1)[1])
    assert r["error"] is None and r["cameras"] > 0
    # The box is sampled on a timer, and so is the view transform's table (the file's AgX): a draw
    # callback may not create the image Blender's colour management bakes it through.
    # The compute path traces the mirror's second hits: it queues only the test of which reflectors
    # can see themselves (the vertex path samples the mirror's points once diffuse points exist).
    mirror_job = [] if r["draws_mirror_points"] else ["MirrorPointsJob"]
    assert r["first_frame_points"] == 0
    assert r["queued"] == sorted(["SamplingJob", "ViewTableJob", *mirror_job])
    assert r["blue"] > 200  # the box's reflection appeared on the mirror ...
    (r0, r1), (c0, c1) = r["rows"], r["cols"]
    (i0, i1), (j0, j1) = r["image_rows"], r["image_cols"]
    assert i0 - 2 <= r0 and r1 <= i1 + 2 and j0 - 2 <= c0 and c1 <= j1 + 2  # ... inside the mirror image
    assert c1 - c0 > 0.5 * (j1 - j0)


if __name__ == "__main__":
    print("C3RC_RESULT " + json.dumps(measure()))
