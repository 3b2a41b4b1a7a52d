"""The world's diffuse light on the reflected points: irradiance of an equirectangular world image in
nine spherical harmonics (Ramamoorthi and Hanrahan 2001, "An efficient representation for irradiance
environment maps"): the image's radiance is projected once per image, and irradiance at a normal is
three bands of a cosine-convolved expansion (about 1 % error for natural skies; exact for a uniform
world and for any linear gradient).

The image is mapped as Cycles maps an Environment Texture (equirectangular, +x at the centre column,
+z at the top row), with rows stored bottom first as Blender stores pixels (c3rc_environment.glsl).
"""

from __future__ import annotations

import numpy as np

# Real SH basis constants, l = 0..2 (order: Y00, Y1-1, Y10, Y11, Y2-2, Y2-1, Y20, Y21, Y22).
_C0, _C1, _C2, _C3, _C4 = 0.282095, 0.488603, 1.092548, 0.315392, 0.546274
# Cosine lobe convolution per band: A0 = pi, A1 = 2 pi / 3, A2 = pi / 4.
_BAND = np.array([np.pi, *(3 * [2 * np.pi / 3]), *(5 * [np.pi / 4])])


def sh_basis(directions: np.ndarray) -> np.ndarray:
    """(K, 9) real spherical harmonics up to l = 2 at unit ``directions`` (K, 3)."""
    d = np.asarray(directions, np.float64)
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    return np.stack(
        [
            np.full_like(x, _C0),
            _C1 * y,
            _C1 * z,
            _C1 * x,
            _C2 * x * y,
            _C2 * y * z,
            _C3 * (3 * z * z - 1),
            _C2 * x * z,
            _C4 * (x * x - y * y),
        ],
        axis=-1,
    )


def equirect_directions(height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) unit directions at the texel centres of an equirectangular image (row 0 at the
    bottom) and (H, W) their solid angles."""
    v = (np.arange(height) + 0.5) / height
    u = (np.arange(width) + 0.5) / width
    theta = (1.0 - v) * np.pi  # polar angle from +z: the top row (v = 1) looks up
    phi = (0.5 - u) * 2 * np.pi  # atan2(y, x): +x at the centre column
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    d = np.stack(
        [st * np.cos(phi)[None, :], st * np.sin(phi)[None, :], np.broadcast_to(ct, (height, width))], -1
    )
    omega = (2 * np.pi / width) * (np.pi / height) * np.broadcast_to(st, (height, width))
    return d, omega


def radiance_sh(image: np.ndarray) -> np.ndarray:
    """(9, 3) SH coefficients of the radiance of an (H, W, 3|4) linear equirectangular image."""
    img = np.asarray(image, np.float64)
    if img.ndim != 3 or img.shape[2] < 3 or min(img.shape[:2]) < 1:
        raise ValueError(f"the world image must be (H, W, 3 or 4), got {img.shape}")
    d, omega = equirect_directions(*img.shape[:2])
    rgb = np.nan_to_num(img[..., :3], nan=0.0, posinf=0.0, neginf=0.0)
    return np.einsum("hwk,hwc->kc", sh_basis(d) * omega[..., None], rgb)


def uniform_sh(radiance: tuple[float, float, float]) -> np.ndarray:
    """(9, 3) SH coefficients of a uniform world of ``radiance``."""
    out = np.zeros((9, 3))
    out[0] = np.asarray(radiance, np.float64) * 4 * np.pi * _C0
    return out


def irradiance_coefficients(radiance: np.ndarray) -> np.ndarray:
    """(9, 3) coefficients c with E(n) / pi = sum_k c_k Y_k(n): the diffuse radiance a white surface
    of normal n gives back (what the shaders add to the lamps)."""
    return np.asarray(radiance, np.float64) * _BAND[:, None] / np.pi


def eval_irradiance(coefficients: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(K, 3) E(n) / pi at unit ``normals`` from ``irradiance_coefficients``."""
    return sh_basis(normals) @ np.asarray(coefficients, np.float64)
