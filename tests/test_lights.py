"""Lamps as Cycles lights a diffuse surface: the formulas against Cycles renders, the shaders against the
formulas, and a sun's highlight on a sphere mirror where Cycles puts it."""

import math
import tempfile
from pathlib import Path

import bpy
import numpy as np
import pytest
import raytrace
import scenes_numpy as S
from blend_helpers import make_mesh

from c3rc_reflections.addon.blender.lights import light_of, scene_lights
from c3rc_reflections.addon.core.frame import Occluder
from c3rc_reflections.addon.core.lights import Light, diffuse_irradiance
from c3rc_reflections.addon.dev import shapes

LAMPS = [
    ("POINT", (0.3, -0.2, 1.0), (0, 0, 0), {"energy": 100.0, "shadow_soft_size": 0.0}),
    ("POINT", (0.3, -0.2, 1.0), (0, 0, 0), {"energy": 100.0, "shadow_soft_size": 0.3}),
    (
        "SPOT",
        (0.3, -0.2, 1.5),
        (0.3, 0.2, 0),
        {"energy": 300.0, "spot_size": math.radians(60), "spot_blend": 0.5},
    ),
    (
        "AREA",
        (0.3, -0.2, 1.0),
        (0.4, 0, 0.3),
        {"energy": 100.0, "shape": "RECTANGLE", "size": 1.0, "size_y": 0.3},
    ),
    ("AREA", (0.3, -0.2, 1.0), (0.0, 0, 0.0), {"energy": 100.0, "shape": "DISK", "size": 0.8}),
    ("SUN", (0, 0, 3), (0.5, 0.2, 0), {"energy": 3.0}),
]


def _lit_plane(kind, loc, rot, props, size=16):
    """A white diffuse plane at z = 0 under one lamp, a black world, an orthographic camera above."""
    bpy.ops.wm.read_homefile(use_empty=True)
    sc = bpy.context.scene
    sc.world = bpy.data.worlds.new("W")
    if bpy.app.version < (5, 0, 0):
        sc.world.use_nodes = True
    sc.world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0
    me = bpy.data.meshes.new("plane")
    me.from_pydata([(-5, -5, 0), (5, -5, 0), (5, 5, 0), (-5, 5, 0)], [], [(0, 1, 2, 3)])
    mat = bpy.data.materials.new("white")
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    nt = mat.node_tree
    for node in [n for n in nt.nodes if n.type != "OUTPUT_MATERIAL"]:
        nt.nodes.remove(node)
    diffuse = nt.nodes.new("ShaderNodeBsdfDiffuse")
    diffuse.inputs["Color"].default_value = (1, 1, 1, 1)
    nt.links.new(diffuse.outputs[0], nt.nodes["Material Output"].inputs["Surface"])
    me.materials.append(mat)
    sc.collection.objects.link(bpy.data.objects.new("plane", me))
    cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
    cam.data.type, cam.data.ortho_scale, cam.location = "ORTHO", 4.0, (0, 0, 5)
    sc.collection.objects.link(cam)
    sc.camera = cam
    lamp = bpy.data.objects.new("lamp", bpy.data.lights.new("lamp", kind))
    for k, v in props.items():
        setattr(lamp.data, k, v)
    lamp.location, lamp.rotation_euler = loc, rot
    sc.collection.objects.link(lamp)
    sc.render.engine = "CYCLES"
    sc.cycles.samples, sc.cycles.use_denoising, sc.cycles.filter_width = 64, False, 0.01
    sc.render.resolution_x = sc.render.resolution_y = size
    bpy.context.view_layer.update()
    xs = (np.arange(size) + 0.5) / size * 4 - 2
    x, y = np.meshgrid(xs, -xs)  # row 0 at the top
    return lamp, np.stack([x.ravel(), y.ravel(), np.zeros(size * size)], 1)


@pytest.mark.cycles
@pytest.mark.parametrize(
    "kind, loc, rot, props", LAMPS, ids=[f"{k.lower()}{i}" for i, (k, *_r) in enumerate(LAMPS)]
)
def test_lamp_formulas_match_cycles(blank_file, kind, loc, rot, props):
    from c3rc_reflections.addon.dev.compare.passes import render_linear

    lamp, points = _lit_plane(kind, loc, rot, props)
    image, _ = render_linear(Path(tempfile.mkdtemp()))
    got = image[..., 0].ravel()
    light = light_of(lamp)
    assert light is not None and light.kind == kind
    want = diffuse_irradiance([light], points, np.tile([0.0, 0.0, 1.0], (len(points), 1)))[:, 0] / math.pi
    lit = want > 0.05 * want.max()
    ratio = got[lit] / want[lit]
    assert lit.sum() > 20 and abs(np.median(ratio) - 1) < 0.01, np.median(ratio)
    assert np.abs(got - want).max() < 0.03 * want.max()  # unlit where Cycles is unlit, too


def test_scene_lights_reads_the_visible_lamps(blank_file):
    lamp, _ = _lit_plane("SPOT", (0, 0, 2), (0, 0, 0), {"energy": 50.0, "color": (1.0, 0.5, 0.25)})
    hidden = bpy.data.objects.new("off", bpy.data.lights.new("off", "POINT"))
    bpy.context.scene.collection.objects.link(hidden)
    hidden.hide_set(True)
    dark = bpy.data.objects.new("dark", bpy.data.lights.new("dark", "POINT"))
    dark.data.energy = 0.0
    bpy.context.scene.collection.objects.link(dark)
    lights, left_out = scene_lights(bpy.context.scene, bpy.context.view_layer)
    assert [li.kind for li in lights] == ["SPOT"] and left_out == 0
    assert np.allclose(lights[0].color, (50.0, 25.0, 12.5))
    assert np.allclose(lights[0].direction, (0, 0, -1)) and np.allclose(lights[0].position, (0, 0, 2))


@pytest.mark.gpu
def test_the_shaders_light_the_points_as_the_formulas_do(gpu_info):
    """A planar mirror shows a white square's underside lit by a point, a spot and an area lamp beneath
    it: every reflected pixel's colour is albedo x (ambient + E / pi) at the point the AOV says it shows."""
    pv, pf = shapes.plane(3.0, 2, center=(0.0, 0.0, 1.6))
    pf = pf[:, ::-1].copy()  # facing down, towards the mirror
    src = S.source("ceiling", pv, pf, (0.8, 0.8, 0.8), 60000)
    up = np.array([0.0, 0.0, 1.0])
    lights = [
        Light("POINT", (40.0, 30.0, 20.0), np.array([0.5, 0.2, 0.6]), -up, radius=0.4),
        Light("SPOT", (60.0, 60.0, 60.0), np.array([-0.6, 0.3, 0.5]), up, spot_size=1.2, spot_blend=0.3),
        Light("AREA", (30.0, 40.0, 50.0), np.array([0.0, -0.5, 0.9]), up, axis_u=np.array([1.0, 0, 0]),
              axis_v=np.array([0, -1.0, 0]), size=(0.4, 0.2)),
    ]  # fmt: skip
    ambient = (0.05, 0.04, 0.03)
    P, got = _seen_in_a_floor_mirror(src, (pv, pf), (0, 0.6, 0.3), lights=lights, ambient=ambient)
    normals = np.tile(-up, (len(P), 1))
    want = 0.8 * (np.asarray(ambient) + diffuse_irradiance(lights, P, normals) / math.pi)
    rel = np.abs(got - want) / np.maximum(want, 1e-3)
    assert np.median(rel) < 0.01 and np.percentile(rel, 95) < 0.03, (np.median(rel), np.percentile(rel, 95))
    assert want[:, 0].max() > 5 * want[:, 0].min()  # the lamps make a real gradient, not a flat colour


@pytest.mark.gpu
@pytest.mark.cycles
def test_the_suns_highlight_is_where_cycles_puts_it(blank_file, gpu_info):
    from c3rc_reflections.addon.blender.scene_cache import SceneCache
    from c3rc_reflections.addon.blender.view_inputs import frame_inputs_for_camera
    from c3rc_reflections.addon.dev.compare.passes import render_linear
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)
    sv, sf = shapes.uv_sphere(1.0, 96, 48)
    sphere = make_mesh("Mirror", sv, sf, color=(0.9, 0.9, 0.9), metallic=1.0, roughness=0.0)
    sphere.data.polygons.foreach_set("use_smooth", [True] * len(sphere.data.polygons))
    sphere.data.update()
    make_mesh("Cube", *shapes.box((0.4, 0.4, 0.4)), location=(1.8, 1.5, -0.6), color=(0.8, 0.2, 0.1))
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy, sun.data.angle = 4.0, math.radians(3.0)
    sun.rotation_euler = (math.radians(50), 0.0, math.radians(-35))
    sc = bpy.context.scene
    sc.collection.objects.link(sun)
    cam = bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam"))
    cam.location, cam.rotation_euler = (0.0, -5.0, 0.0), (math.radians(90), 0.0, 0.0)
    sc.collection.objects.link(cam)
    sc.camera = cam
    size = (96, 96)
    sc.render.resolution_x, sc.render.resolution_y, sc.render.resolution_percentage = *size, 100
    sc.render.engine = "CYCLES"
    sc.cycles.samples, sc.cycles.use_denoising = 32, False
    sc.view_settings.view_transform = "Standard"
    bpy.context.view_layer.update()
    cycles, _ = render_linear(Path(tempfile.mkdtemp()))
    inputs = frame_inputs_for_camera(sc, cam, size, ["Mirror"], ["Cube"], SceneCache())
    inputs.srgb = False
    r = ReflectionRenderer()
    ours = r.render(inputs)["image"]
    r.free()
    lum = {
        name: img[..., :3] @ [0.2126, 0.7152, 0.0722] for name, img in (("cycles", cycles), ("c3rc", ours))
    }
    at = {name: np.array(np.unravel_index(np.argmax(v), v.shape)) for name, v in lum.items()}
    assert lum["c3rc"].max() > 10 * np.median(lum["c3rc"]), "no highlight"
    assert np.linalg.norm(at["cycles"] - at["c3rc"]) <= 2.0, at


@pytest.mark.gpu
def test_the_world_images_irradiance_lights_the_points(gpu_info):
    """A ball above a planar mirror under a world image that is warm towards +x and blue above: each
    reflected pixel is albedo x E(n) / pi of the image's nine SH terms at the ball's normal there."""
    from c3rc_reflections.addon.core.irradiance import (
        equirect_directions,
        eval_irradiance,
        irradiance_coefficients,
        radiance_sh,
    )

    d, _ = equirect_directions(64, 128)
    env = np.concatenate(
        [
            np.exp(3.0 * (d[..., :1] - 1.0)) * [2.0, 1.2, 0.4] + [0.05, 0.1, 0.3] * (1 + d[..., 2:]),
            np.ones((64, 128, 1)),
        ],
        axis=-1,
    ).astype(np.float32)
    bv, bf = shapes.uv_sphere(0.5, 48, 24)
    centre = np.array([0.0, 0.4, 0.9])
    src = S.source("ball", bv, bf, (0.8, 0.8, 0.8), 60000, S.translation(*centre), vertex_normals=bv / 0.5)
    P, got = _seen_in_a_floor_mirror(src, (bv, bf), (0, 0.6, 0.0), environment=env, environment_key="env")
    n = (P - centre) / np.linalg.norm(P - centre, axis=1, keepdims=True)
    want = 0.8 * eval_irradiance(irradiance_coefficients(radiance_sh(env)), n)
    rel = np.abs(got - want) / np.maximum(want, 1e-3)
    assert np.median(rel) < 0.01 and np.percentile(rel, 95) < 0.04, (np.median(rel), np.percentile(rel, 95))
    assert want[:, 0].max() > 3 * want[:, 0].min()  # the image lights the ball unevenly


def _seen_in_a_floor_mirror(src, mesh, target, **kw):
    """(world points, linear colours) of ``src`` where a planar mirror at z = 0 shows it (vertex path)."""
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    mirror = S.plane_reflector(6.0, 4)
    inp = S.inputs(mirror, [(src, mesh)], eye=(0, -4, 1.2), target=target, splat_px=1.0, hole_radius=0,
                   srgb=False, **kw)  # fmt: skip
    inp.occluders = [Occluder(*mirror[:2])]  # the object's own faces do not hide its points
    r = ReflectionRenderer(forward_path="vertex")
    out = r.render(inp, aov=True)
    r.free()
    shown = np.isfinite(out["position"][..., 0])
    assert shown.sum() > 2000
    return out["position"][shown].astype(np.float64), out["image"][shown][:, :3]


@pytest.mark.gpu
def test_a_tiny_lamps_highlight_is_spread_by_cycles_pixel_filter(gpu_info):
    """A point lamp far smaller than a pixel, seen in a planar mirror: each pixel near its image holds
    the lamp's irradiance x the Blackman-Harris filter (1.5 px, Cycles' default) at the pixel's offset
    from the image, over the filter's integral, as Cycles' filtered samples give it."""
    from c3rc_reflections.addon.core.views import to_pixels
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    lamp_at, eye = np.array([0.3, 1.0, 2.0]), np.array([0.0, -3.0, 2.0])
    lamp = Light("POINT", (50.0, 50.0, 50.0), lamp_at, np.array([0.0, 0.0, -1.0]), radius=1e-4)
    box = shapes.box((0.2, 0.2, 0.2))
    src = S.source("box", *box, (0.5, 0.5, 0.5), 2000, S.translation(-2.0, 2.0, 0.3))
    size = (160, 160)
    inp = S.inputs(S.plane_reflector(6.0, 4), [(src, box)], eye=tuple(eye), target=(0.2, 0.9, -1.0),
                   size=size, fov_deg=40.0, srgb=False, lights=[lamp], background=(0.0, 0.0, 0.0),
                   self_reflection=False, shadows=False)  # fmt: skip
    r = ReflectionRenderer(forward_path="vertex")
    img = r.render(inp)["image"][..., 0].astype(np.float64)
    r.free()
    # Per pixel near the lamp's image: the reflected ray through its centre, its angle to the lamp
    # from the mirror point, in pixels (the angle between neighbouring pixels' rays).
    at = to_pixels((lamp_at * [1, 1, -1])[None], inp.view_proj, inp.viewport)[0]  # its mirror image
    row, col = int(at[1]), int(at[0])
    o, d = raytrace.pixel_rays(inp.view_proj, inp.viewport)
    rows, cols = np.meshgrid(np.arange(row - 3, row + 4), np.arange(col - 3, col + 4), indexing="ij")
    o, d = o[rows, cols], d[rows, cols]
    hit = o - (o[..., 2:] / d[..., 2:]) * d  # on z = 0
    refl = d * [1, 1, -1]
    to_lamp = lamp_at - hit
    dist2 = np.sum(to_lamp**2, axis=-1)
    angle = np.arccos(np.clip(np.sum(refl * to_lamp, -1) / np.sqrt(dist2), -1, 1))
    p = np.arccos(np.clip(np.dot(d[3, 3], d[3, 4]), -1, 1))
    x = angle / p
    u = 2 * np.pi * np.minimum(x, 0.75) / 1.5
    w = np.where(
        x < 0.75, 0.35875 + 0.48829 * np.cos(u) + 0.14128 * np.cos(2 * u) + 0.01168 * np.cos(3 * u), 0
    )
    want = 50.0 / (4 * np.pi * dist2) * w / (0.2833222 * p * p)  # irradiance facing it x the filter
    got = img[rows, cols]
    assert want.max() > 0 and got.max() > 0
    assert np.abs(got - want).max() < 0.05 * want.max(), (np.round(got[2:5, 2:5]), np.round(want[2:5, 2:5]))
    assert np.count_nonzero(img > 1e-3) == np.count_nonzero(want > 1e-3)  # nothing outside the filter


def _ggx_lobe_on_floor(inp, lamp_at, radius, power, roughness):
    """Per pixel of ``inp``'s view, the point x on the floor z = 0 that its ray meets (where ``on``)
    and the lamp's light there through Cycles' GGX lobe (height-correlated Smith) towards the pixel,
    alpha widened by the lamp's angular radius; a white metal's Fresnel is 1."""
    o, d = raytrace.pixel_rays(inp.view_proj, inp.viewport)
    on = d[..., 2] < 0
    x = o - (o[..., 2:] / np.where(on, d[..., 2], -1.0)[..., None]) * d  # on z = 0
    to = lamp_at - x
    dist2 = np.sum(to**2, -1)
    lv, vv = to / np.sqrt(dist2)[..., None], -d
    alpha = roughness**2 + 0.5 * np.arcsin(radius / np.sqrt(dist2))
    a2 = alpha**2
    h = (lv + vv) / np.linalg.norm(lv + vv, axis=-1, keepdims=True)
    nh, nl, nv = h[..., 2], lv[..., 2], vv[..., 2]
    ggx = a2 / (np.pi * (nh**2 * (a2 - 1) + 1) ** 2)
    vis = 0.5 / (nl * np.sqrt(nv**2 * (1 - a2) + a2) + nv * np.sqrt(nl**2 * (1 - a2) + a2))
    return x, on, ggx * vis * power * nl / (4 * np.pi * (dist2 + radius**2))


@pytest.mark.gpu
def test_a_rough_mirrors_lamp_spreads_by_cycles_ggx_lobe(gpu_info):
    """A planar metal mirror of roughness 0.3 under a small point lamp: each pixel holds the lamp's
    irradiance x Cycles' GGX lobe for the pixel's view and the lamp's direction."""
    from c3rc_reflections.addon.core.frame import Reflector
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    lamp_at, eye, radius, power = np.array([0.3, 1.0, 2.0]), np.array([0.0, -3.0, 2.0]), 0.02, 50.0
    lamp = Light("POINT", (power,) * 3, lamp_at, np.array([0.0, 0.0, -1.0]), radius=radius)
    v, f, n = S.plane_reflector(6.0, 4)
    inp = S.inputs((v, f, n), [], eye=tuple(eye), target=(0.2, 0.9, -1.0), size=(128, 128),
                   srgb=False, lights=[lamp], background=(0.0, 0.0, 0.0), self_reflection=False,
                   shadows=False)  # fmt: skip
    inp.reflectors = [Reflector("R", v, f, n, roughness=0.3)]
    r = ReflectionRenderer(forward_path="vertex")
    img = r.render(inp)["image"][..., 0].astype(np.float64)
    r.free()
    x, on, lobe_light = _ggx_lobe_on_floor(inp, lamp_at, radius, power, 0.3)
    want = np.where(on & (np.abs(x[..., :2]) < 2.9).all(-1), lobe_light, 0.0)
    lobe = want > 0.02 * want.max()
    assert lobe.sum() > 200  # many pixels wide, not a point
    rel = np.abs(img[lobe] - want[lobe]) / want[lobe]
    assert np.median(rel) < 0.01 and np.percentile(rel, 95) < 0.03, (np.median(rel), np.percentile(rel, 95))
    peak = [np.array(np.unravel_index(np.argmax(a), a.shape)) for a in (img, want)]
    assert np.abs(peak[0] - peak[1]).max() <= 1, peak


@pytest.mark.gpu
def test_a_rough_mirrors_lamp_lobe_is_shadowed_where_rays_to_the_lamp_meet_a_box(path_renderer):
    """The same lobe with a box between the lamp and part of it: through the frame's shadow atlas,
    the lobe is dark where the ray from the mirror to the lamp meets the box (exact rays decide) and
    as before elsewhere."""
    from c3rc_reflections.addon.core.frame import Reflector

    lamp_at, eye, radius, power = np.array([0.3, 1.0, 2.0]), np.array([0.0, -3.0, 2.0]), 0.02, 50.0
    lamp = Light("POINT", (power,) * 3, lamp_at, np.array([0.0, 0.0, -1.0]), radius=radius)
    lo, hi = np.array([0.25, -1.0, 0.45]), np.array([0.9, -0.2, 0.55])  # shades the lobe's +x side
    box = shapes.box(tuple(hi - lo), tuple(0.5 * (lo + hi)))
    v, f, n = S.plane_reflector(6.0, 4)
    inp = S.inputs((v, f, n), [(S.source("box", *box, (0.8, 0.2, 0.2), 20000), box)], eye=tuple(eye),
                   target=(0.2, 0.9, -1.0), size=(128, 128), srgb=False, lights=[lamp],
                   background=(0.0, 0.0, 0.0), self_reflection=False)  # fmt: skip
    inp.reflectors = [Reflector("R", v, f, n, roughness=0.3)]
    out = path_renderer.render(inp, aov=True)
    img = out["image"][..., 0].astype(np.float64)
    x, on, lobe_light = _ggx_lobe_on_floor(inp, lamp_at, radius, power, 0.3)
    o, d = raytrace.pixel_rays(inp.view_proj, inp.viewport)
    t = np.linalg.norm(x - o, axis=-1)
    mirror = on & (np.abs(x[..., :2]) < 2.9).all(-1) & (raytrace.hit_box(o, d, lo, hi) > t)
    # The lobe where the mirror shows no reflected point of the box (those add their own colour).
    use = mirror & ~np.isfinite(out["position"][..., 0]) & (lobe_light > 0.02 * lobe_light[mirror].max())

    def shadowed(p):
        to = lamp_at - p
        dist = np.linalg.norm(to, axis=-1)
        return raytrace.hit_box(p, to / dist[..., None], lo, hi) < dist

    dark = shadowed(x)
    edge = np.zeros(dark.shape, bool)
    for dx, dy in ((-0.06, -0.06), (-0.06, 0.06), (0.06, -0.06), (0.06, 0.06)):
        edge |= shadowed(x + [dx, dy, 0.0]) != dark
    lit, shade = use & ~dark & ~edge, use & dark & ~edge
    assert lit.sum() > 200 and shade.sum() > 100, (lit.sum(), shade.sum())
    rel = np.abs(img[lit] - lobe_light[lit]) / lobe_light[lit]
    assert np.median(rel) < 0.01 and np.percentile(rel, 95) < 0.03, (np.median(rel), np.percentile(rel, 95))
    # Unshadowed, these pixels would hold the lobe's light: at least 2 % of its peak.
    assert img[shade].max() < 1e-3 * lobe_light[use].max(), (img[shade].max(), lobe_light[use].max())


def test_the_lobe_variant_is_compiled_only_where_a_lobe_can_show(gpu_info):
    """rough_lobes: a mirror of roughness 0.02 (the examples') keeps the sharp composite at 256 px; 0.2
    needs the lobes; no lamps or roughness 0, never; an orthographic view whenever rough."""
    from c3rc_reflections.addon.core.frame import Reflector
    from c3rc_reflections.addon.gpu.renderer import rough_lobes

    lamp = Light("POINT", (50.0,) * 3, np.array([0.0, 0.0, 3.0]), np.array([0.0, 0.0, -1.0]), radius=0.1)
    v, f, n = S.plane_reflector()
    inp = S.inputs(
        (v, f, n), [], eye=(0, -4, 2), target=(0, 0, 0), size=(256, 256), fov_deg=40.0, lights=[lamp]
    )

    def lobes(roughness, **kw):
        for k, value in kw.items():
            setattr(inp, k, value)
        return rough_lobes(inp, Reflector("R", v, f, n, roughness=roughness))

    assert not lobes(0.0) and not lobes(0.02) and lobes(0.2)
    assert lobes(0.02, viewport=(4096, 4096))  # a pixel of 0.17 mrad: the lobe spans pixels
    assert not lobes(0.2, lights=[])
    ortho = np.diag([0.2, 0.2, -0.1, 1.0])
    assert lobes(0.02, lights=[lamp], viewport=(256, 256), projection_matrix=ortho)
