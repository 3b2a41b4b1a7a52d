"""The Principled BSDF's specular layer on reflected points (core/specular.py and c3rc_shade)."""

import math
from dataclasses import replace

import numpy as np
import pytest
import scenes_numpy as S

from c3rc_reflections.addon.core.frame import Occluder
from c3rc_reflections.addon.core.lights import Light, diffuse_irradiance
from c3rc_reflections.addon.core.specular import env_brdf, f0_of, lamp_specular, shade
from c3rc_reflections.addon.dev import shapes


def test_f0_follows_the_ior_and_the_specular_level():
    assert f0_of(1.5) == pytest.approx(0.04)
    assert f0_of(1.5, 0.0) == 0.0 and f0_of(1.5, 1.0) == pytest.approx(0.08)


@pytest.mark.parametrize("roughness", [0.3, 0.5, 0.8])
@pytest.mark.parametrize("nv", [0.2, 0.6, 0.95])
def test_the_albedo_fit_is_the_lobes_integral(roughness, nv):
    """The directional albedo table the world term reads against the hemisphere integral of the
    GGX lobe the lamps use, for a dielectric and a white metal."""
    rng = np.random.default_rng(1)
    u = rng.random((400_000, 2))
    z, phi = u[:, 0], 2 * np.pi * u[:, 1]  # uniform over the hemisphere: pdf 1 / (2 pi)
    l = np.stack([np.sqrt(1 - z * z) * np.cos(phi), np.sqrt(1 - z * z) * np.sin(phi), z], 1)
    n = np.tile([0.0, 0.0, 1.0], (len(l), 1))
    v = np.tile([math.sqrt(1 - nv * nv), 0.0, nv], (len(l), 1))
    scale, bias = env_brdf(np.array([roughness]), np.array([nv]))
    for f0 in (0.04, 1.0):
        integral = 2 * np.pi * np.mean(lamp_specular(n, v, l, roughness, np.full(3, f0))[:, 0] * z)
        assert f0 * scale[0] + bias[0] == pytest.approx(integral, rel=0.05, abs=0.003), (f0, integral)


@pytest.mark.gpu
@pytest.mark.parametrize("path", ["vertex", "compute"])
def test_the_shaders_specular_layer_is_the_formulas(gpu_info, path):
    """A glossy white square's underside seen in a floor mirror, lit by two point lamps and a uniform
    world: each reflected pixel's colour is core.specular.shade at the point the AOV shows, viewed
    from where the mirror shows it; and the layer changes the colours for real."""
    from c3rc_reflections.addon.gpu.compute_forward import supported
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    if path == "compute" and not supported():
        pytest.skip("Blender 4.5 draws with the vertex path only (its compute images store one channel)")
    pv, pf = shapes.plane(3.0, 2, center=(0.0, 0.0, 1.6))
    pf = pf[:, ::-1].copy()  # facing down, towards the mirror
    gloss = (0.35, 0.04, 0.0)
    src = replace(S.source("ceiling", pv, pf, (0.8, 0.8, 0.8), 60000), gloss=gloss)
    up = np.array([0.0, 0.0, 1.0])
    lights = [
        Light("POINT", (40.0, 30.0, 20.0), np.array([0.5, 0.2, 0.6]), -up, radius=0.2),
        Light("POINT", (20.0, 30.0, 40.0), np.array([-0.6, 0.9, 0.4]), -up, radius=0.2),
    ]
    ambient = np.array([0.05, 0.04, 0.03])
    eye = np.array([0.0, -4.0, 1.2])
    mirror = S.plane_reflector(6.0, 4)
    out = {}
    for label, source in (("glossy", src), ("diffuse", replace(src, gloss=None))):
        inp = S.inputs(mirror, [(source, (pv, pf))], eye=tuple(eye), target=(0, 0.6, 0.3), splat_px=1.0,
                       hole_radius=0, srgb=False, lights=lights, ambient=tuple(ambient))  # fmt: skip
        inp.occluders = [Occluder(*mirror[:2])]  # the square's own faces do not hide its points
        r = ReflectionRenderer(forward_path=path)
        out[label] = r.render(inp, aov=True)
        r.free()
    shown = np.isfinite(out["glossy"]["position"][..., 0])
    assert shown.sum() > 2000
    P = out["glossy"]["position"][shown].astype(np.float64)
    got = out["glossy"]["image"][shown][:, :3]
    mirrored = eye * [1.0, 1.0, -1.0]  # the eye's image under the floor: B lies on the line to it
    B = P + (P[:, 2] / (P[:, 2] - mirrored[2]))[:, None] * (mirrored - P)
    V = (B - P) / np.linalg.norm(B - P, axis=1, keepdims=True)
    n = np.tile(-up, (len(P), 1))
    dirs = [(li.position - P) / np.linalg.norm(li.position - P, axis=1, keepdims=True) for li in lights]
    irr = [diffuse_irradiance([li], P, n) for li in lights]
    want = shade(np.full((len(P), 3), 0.8), n, V, gloss, ambient, dirs, irr)
    rel = np.abs(got - want) / np.maximum(want, 1e-3)
    assert np.median(rel) < 0.01 and np.percentile(rel, 95) < 0.03, (np.median(rel), np.percentile(rel, 95))
    plain = out["diffuse"]["image"][shown][:, :3]
    assert np.median(np.abs(got - plain) / plain) > 0.05  # the layer is not a rounding difference


def _glossy_plane(roughness, view_deg, size=8):
    """A grey Principled plane (IOR 1.5, Specular IOR Level 0.5) under a uniform white world, an
    orthographic camera looking at it ``view_deg`` off its normal."""
    import bpy
    from blend_helpers import material

    bpy.ops.wm.read_homefile(use_empty=True)
    sc = bpy.context.scene
    sc.world = bpy.data.worlds.new("W")
    if bpy.app.version < (5, 0, 0):
        sc.world.use_nodes = True
    sc.world.node_tree.nodes["Background"].inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    me = bpy.data.meshes.new("plane")
    me.from_pydata([(-50, -50, 0), (50, -50, 0), (50, 50, 0), (-50, 50, 0)], [], [(0, 1, 2, 3)])
    me.materials.append(material("grey", (0.5, 0.5, 0.5), 0.0, roughness))
    sc.collection.objects.link(bpy.data.objects.new("plane", me))
    cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
    a = math.radians(view_deg)
    cam.data.type, cam.data.ortho_scale = "ORTHO", 0.5
    cam.location, cam.rotation_euler = (0.0, -5 * math.sin(a), 5 * math.cos(a)), (a, 0.0, 0.0)
    sc.collection.objects.link(cam)
    sc.camera = cam
    sc.render.engine = "CYCLES"
    sc.cycles.samples, sc.cycles.use_denoising = 256, False
    sc.render.resolution_x = sc.render.resolution_y = size
    bpy.context.view_layer.update()


@pytest.mark.cycles
@pytest.mark.parametrize("roughness", [0.3, 0.6])
@pytest.mark.parametrize("view_deg", [30.0, 70.0])
def test_the_layer_matches_cycles_principled_bsdf(blank_file, roughness, view_deg):
    """Cycles' Principled BSDF seen under a uniform world against core.specular.shade: the specular
    layer's world term and the diffuse base it leaves, within 4 % (measured within 1.2 %; without the
    layer the plane would be 0.5, 3-13 % darker than Cycles)."""
    import tempfile
    from pathlib import Path

    from c3rc_reflections.addon.dev.compare.passes import render_linear

    _glossy_plane(roughness, view_deg)
    image, _ = render_linear(Path(tempfile.mkdtemp()))
    got = float(np.median(image[..., :3]))
    nv = math.cos(math.radians(view_deg))
    n, v = np.array([[0.0, 0.0, 1.0]]), np.array([[0.0, -math.sqrt(1 - nv * nv), nv]])
    want = shade(np.full((1, 3), 0.5), n, v, (roughness, f0_of(1.5), 0.0), np.ones(3), [], [])[0, 0]
    diffuse_only = 0.5
    assert got == pytest.approx(want, rel=0.04), (got, want)
    assert abs(want - diffuse_only) > 0.01  # the layer is there
