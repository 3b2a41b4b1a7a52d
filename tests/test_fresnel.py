"""The reflector's Fresnel in the composite (Cycles' Principled BSDF at roughness 0), on the GPU."""

import numpy as np
import pytest
import raytrace
import scenes_numpy as S

from c3rc_reflections.addon.core.color import linear_to_srgb
from c3rc_reflections.addon.core.frame import Reflector
from c3rc_reflections.addon.core.lights import Light, diffuse_irradiance
from c3rc_reflections.addon.dev import shapes

pytestmark = pytest.mark.gpu

SKY = np.array([0.3, 0.5, 0.8])
BASE = (0.9, 0.5, 0.2, 1.0)


def schlick(f0, c):
    return f0 + (1 - f0) * (1 - c) ** 5


def fresnel_dielectric(c, eta):
    g = np.sqrt(eta**2 - 1 + c**2)
    a, b = (g - c) / (g + c), (c * (g + c) - 1) / (c * (g - c) + 1)
    return 0.5 * a**2 * (1 + b**2)


def _render(renderer_factory, reflector: Reflector, lights=()):
    box = shapes.box((0.2, 0.2, 0.2))
    src = S.source("box", *box, (0.5, 0.5, 0.5), 2000, S.translation(0.0, 30.0, 0.0))  # behind the sphere
    inp = S.inputs(
        (reflector.vertices, reflector.faces, reflector.normals), [(src, box)], eye=(0, -4, 0.5),
        target=(0, 0, 0), size=(128, 128), background=tuple(SKY), ambient=tuple(SKY), lights=list(lights),
        self_reflection=False,
    )  # fmt: skip
    inp.reflectors = [reflector]
    out = renderer_factory().render(inp, aov=True)
    o, d = raytrace.pixel_rays(inp.view_proj, inp.viewport)
    t = raytrace.hit_sphere(o, d, np.zeros(3), 1.0)
    hit = np.isfinite(t) & ~np.isfinite(out["position"][..., 0])  # the sphere, showing the sky
    x = o + np.where(np.isfinite(t), t, 0)[..., None] * d
    c = np.abs(np.sum(d * x / np.linalg.norm(x, axis=-1, keepdims=True), axis=-1))
    # Away from the rim, where a pixel's cosine is well defined (the faceted mesh's normals are smooth).
    use = hit & (c > 0.15)
    return out["image"][use][:, :3], c[use], x[use]


@pytest.fixture
def renderer(gpu_info):
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    made = []
    yield lambda: made.append(ReflectionRenderer(forward_path="vertex")) or made[-1]
    for r in made:
        r.free()


def _sphere(**kw):
    v, f, n = S.sphere_reflector()
    return Reflector("S", v, f, n, tint=BASE, **kw)


def test_a_metal_follows_schlick_from_its_base_colour(renderer):
    got, c, _ = _render(renderer, _sphere(metallic=1.0))
    want = linear_to_srgb(schlick(np.asarray(BASE[:3]), c[:, None]) * SKY)
    err = np.abs(got - want)
    assert np.percentile(err, 95) < 3 / 255, np.percentile(err, 95)
    # and the rim is brighter than the centre, as Cycles shows it (not a flat tint)
    assert got[np.argmin(c), 2] > got[np.argmax(c), 2] + 0.1


def test_a_dielectric_reflects_by_its_ior_over_a_lit_diffuse_layer(renderer):
    sun = Light("SUN", (3.0, 3.0, 3.0), np.zeros(3), np.array([0.0, 0.6, -0.8]))
    got, c, x = _render(renderer, _sphere(metallic=0.0, ior=1.45), lights=[sun])
    f = fresnel_dielectric(c, 1.45)[:, None]
    n = x / np.linalg.norm(x, axis=1, keepdims=True)
    e = np.pi * SKY + diffuse_irradiance([sun], x, n)  # a uniform sky of radiance L gives pi L
    want = linear_to_srgb(f * SKY + (1 - f) * np.asarray(BASE[:3]) * e / np.pi)
    err = np.abs(got - want)
    assert np.percentile(err, 95) < 3 / 255, np.percentile(err, 95)
    # A mirror tint alone (the old composite) would be far off: the dielectric reflects a few percent.
    assert np.abs(got - linear_to_srgb(np.asarray(BASE[:3]) * SKY)).mean() > 0.05
