"""The Principled BSDF's specular layer on a reflected (diffuse) point: the numpy reference of
``c3rc_shade`` in gpu_shaders/c3rc_shading.glsl.

Cycles' Principled BSDF puts a GGX specular layer (alpha = roughness^2) over the diffuse base: a
dielectric's Fresnel from its IOR (F0 = ((ior - 1) / (ior + 1))^2, scaled by 2 x Specular IOR Level),
a metal's from its base colour. Seen in a mirror, a box side at a grazing angle shows the sky in it
(measured on the teapot example: a tenth of the sky's colour on the box's reflection). Here:

* lamps: the GGX lobe, height-correlated Smith visibility, Schlick's Fresnel at the half vector,
  times each lamp's irradiance (its cosine, falloff and shadow already in it);
* the world: the layer's directional albedo E(n.v) (the split-sum table, ``albedo_table``) times
  the world's light along the mirrored view ray (its irradiance over pi: exact for a uniform world, a
  blurred environment otherwise, which suits rough layers);
* the diffuse base keeps what the layer lets through: (1 - metallic) (1 - E).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

__all__ = ["albedo_table", "env_brdf", "f0_of", "lamp_specular", "shade"]

MIN_ROUGHNESS = 0.05  # a sharper lobe than this is a sub-pixel highlight the points cannot resolve


def f0_of(ior: float, specular_level: float = 0.5) -> float:
    """A dielectric's reflectance at normal incidence: the Fresnel of its IOR, times 2 x the Principled
    BSDF's Specular IOR Level (0.5 leaves it, 0 removes it, 1 doubles it)."""
    return ((ior - 1.0) / (ior + 1.0)) ** 2 * 2.0 * float(np.clip(specular_level, 0.0, 1.0))


ALBEDO_ROUGHNESS = 16  # the directional-albedo table: roughness MIN_ROUGHNESS..1 across
ALBEDO_NV = 32  # and n.v 0..1 down; the shaders read it as brdf_tex (2 texels a row per entry pair)
ALBEDO_SAMPLES = 1024


@lru_cache(maxsize=1)
def albedo_table() -> np.ndarray:
    """(ALBEDO_ROUGHNESS, ALBEDO_NV, 2) (scale, bias) of the GGX layer's directional albedo
    E = F0 scale + bias (the split-sum table), integrated once by importance-sampling the lobe on a
    Hammersley set (the lamps' BRDF, ``lamp_specular``, with Schlick's Fresnel)."""
    k = np.arange(ALBEDO_SAMPLES)
    u1 = (k + 0.5) / ALBEDO_SAMPLES
    u2 = np.array([int(f"{i:032b}"[::-1], 2) for i in k]) / 2.0**32  # radical inverse base 2
    r = np.linspace(MIN_ROUGHNESS, 1.0, ALBEDO_ROUGHNESS)[:, None, None]
    nv = np.linspace(0.0, 1.0, ALBEDO_NV)[None, :, None].clip(1e-4, 1.0)
    a2 = r**4
    ct = np.sqrt((1 - u1) / (1 + (a2 - 1) * u1))  # half-vector cosines, GGX-distributed
    st = np.sqrt(1 - ct * ct)
    hx, hz = st * np.cos(2 * np.pi * u2), ct
    vx, vz = np.sqrt(1 - nv * nv), nv
    vh = hx * vx + hz * vz
    nl = 2 * vh * hz - vz
    smith = nl * np.sqrt(vz * vz * (1 - a2) + a2) + vz * np.sqrt(nl * nl * (1 - a2) + a2)
    g = np.where(nl > 0, 0.5 / np.maximum(smith, 1e-12) * 4 * nl * vh / hz, 0.0)
    fc = (1 - np.clip(vh, 0, 1)) ** 5
    return np.stack([np.mean((1 - fc) * g, -1), np.mean(fc * g, -1)], -1)


def env_brdf(roughness: np.ndarray, nv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(scale, bias) with directional albedo E = F0 scale + bias: ``albedo_table`` read bilinearly,
    as the shaders read brdf_tex."""
    t = albedo_table()
    x = (
        (np.clip(roughness, MIN_ROUGHNESS, 1.0) - MIN_ROUGHNESS)
        / (1 - MIN_ROUGHNESS)
        * (ALBEDO_ROUGHNESS - 1)
    )
    y = np.clip(nv, 0.0, 1.0) * (ALBEDO_NV - 1)
    x0 = np.minimum(np.floor(x).astype(int), ALBEDO_ROUGHNESS - 2)
    y0 = np.minimum(np.floor(y).astype(int), ALBEDO_NV - 2)
    fx, fy = (x - x0)[..., None], (y - y0)[..., None]
    v = (t[x0, y0] * (1 - fx) + t[x0 + 1, y0] * fx) * (1 - fy) + (
        t[x0, y0 + 1] * (1 - fx) + t[x0 + 1, y0 + 1] * fx
    ) * fy
    return v[..., 0], v[..., 1]


def lamp_specular(
    n: np.ndarray, v: np.ndarray, l: np.ndarray, roughness: float, f0: np.ndarray
) -> np.ndarray:
    """(K, 3) BRDF value of the GGX layer for unit normals, view and light directions (K, 3) each."""
    a2 = max(roughness, MIN_ROUGHNESS) ** 4
    h = v + l
    h /= np.maximum(np.linalg.norm(h, axis=-1, keepdims=True), 1e-300)
    nh = np.clip(np.sum(n * h, -1), 0.0, 1.0)
    nv = np.clip(np.sum(n * v, -1), 1e-4, 1.0)
    nl = np.clip(np.sum(n * l, -1), 0.0, 1.0)
    d = nh * nh * (a2 - 1.0) + 1.0
    ggx = a2 / (np.pi * d * d)
    smith = nl * np.sqrt(nv * nv * (1 - a2) + a2) + nv * np.sqrt(nl * nl * (1 - a2) + a2)
    vis = 0.5 / np.maximum(smith, 1e-12)
    vh = np.clip(np.sum(v * h, -1), 0.0, 1.0)
    fresnel = f0 + (1.0 - f0) * ((1.0 - vh) ** 5)[..., None]
    return np.where((nl > 0)[..., None], (ggx * vis)[..., None] * fresnel, 0.0)


def shade(
    albedo: np.ndarray,
    n: np.ndarray,
    v: np.ndarray,
    gloss: tuple[float, float, float],
    world: np.ndarray,
    lamp_dirs: list[np.ndarray],
    lamp_irradiance: list[np.ndarray],
) -> np.ndarray:
    """(K, 3) linear colour of points: albedo (K, 3), unit normals and view directions (K, 3), gloss
    (roughness, dielectric F0, metallic), a uniform world light (3,), and per lamp its unit directions
    (K, 3) and irradiance at the points (K, 3: cosine, falloff and shadow included)."""
    roughness, f0_d, metallic = gloss
    f0 = (1.0 - metallic) * f0_d + metallic * np.asarray(albedo, np.float64)
    nv = np.clip(np.sum(n * v, -1), 1e-4, 1.0)
    scale, bias = env_brdf(np.full(len(nv), max(roughness, MIN_ROUGHNESS)), nv)
    e = f0 * scale[:, None] + bias[:, None]
    diffuse = np.broadcast_to(np.asarray(world, np.float64), np.shape(albedo)).copy()
    spec = e * np.asarray(world, np.float64)
    for l, irr in zip(lamp_dirs, lamp_irradiance, strict=True):
        diffuse += irr / np.pi
        spec += lamp_specular(n, v, l, roughness, f0) * irr
    e_d = f0_d * scale + bias  # the dielectric layer's albedo: what the base does not get
    return albedo * (1.0 - metallic) * (1.0 - e_d)[:, None] * diffuse + spec


def gloss_uniform(gloss: tuple[float, float, float] | None) -> tuple[float, float, float, float]:
    """The shaders' ``gloss`` of a specular layer (roughness, dielectric F0, metallic) or None:
    (roughness, F0, metallic, 1 with a layer, else 0)."""
    return (0.5, 0.0, 0.0, 0.0) if gloss is None else (*(float(g) for g in gloss), 1.0)
