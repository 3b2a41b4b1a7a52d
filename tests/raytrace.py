"""Exact ray-traced references for renderer tests: pixel rays, sphere mirror, axis-aligned boxes."""

from __future__ import annotations

import numpy as np


def pixel_rays(view_proj, viewport):
    """Unit world directions (H, W, 3) through pixel centres (row 0 at the top) and the eye."""
    w, h = viewport
    x = (np.arange(w) + 0.5) / w * 2 - 1
    y = 1 - (np.arange(h) + 0.5) / h * 2
    xx, yy = np.meshgrid(x, y)
    inv = np.linalg.inv(view_proj)
    near = np.stack([xx, yy, -np.ones_like(xx), np.ones_like(xx)], -1) @ inv.T
    far = np.stack([xx, yy, np.ones_like(xx), np.ones_like(xx)], -1) @ inv.T
    near = near[..., :3] / near[..., 3:]
    far = far[..., :3] / far[..., 3:]
    d = far - near
    return near, d / np.linalg.norm(d, axis=-1, keepdims=True)


def hit_sphere(o, d, center, radius):
    """First hit distance of rays on a sphere (inf where missed)."""
    oc = o - center
    b = np.sum(oc * d, -1)
    c = np.sum(oc * oc, -1) - radius**2
    disc = b * b - c
    t = -b - np.sqrt(np.maximum(disc, 0))
    return np.where((disc >= 0) & (t > 0), t, np.inf)


def hit_box(o, d, lo, hi):
    """Entry distance of rays into an axis-aligned box (inf where missed)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo - o) / d
        t2 = (hi - o) / d
    tmin = np.nanmax(np.minimum(t1, t2), -1)
    tmax = np.nanmin(np.maximum(t1, t2), -1)
    return np.where((tmax >= np.maximum(tmin, 0)), np.maximum(tmin, 0), np.inf)


def sphere_reflections(view_proj, viewport, center, radius, boxes):
    """(mirror, hits), bool (H, W) each: where the exact sphere mirror is, and where it reflects one of
    the axis-aligned ``boxes`` ((lo, hi) pairs)."""
    o, d = pixel_rays(view_proj, viewport)
    t = hit_sphere(o, d, np.asarray(center), radius)
    mirror = np.isfinite(t)
    p = o + np.where(mirror, t, 0)[..., None] * d
    n = (p - center) / radius
    r = d - 2 * np.sum(d * n, -1, keepdims=True) * n
    seen = np.zeros(mirror.shape, bool)
    for lo, hi in boxes:  # a few boxes, each over every pixel at once
        seen |= np.isfinite(hit_box(p + 1e-9 * n, r, np.asarray(lo), np.asarray(hi)))
    return mirror, mirror & seen


def sphere_reflection_hits(view_proj, viewport, center, radius, lo, hi):
    """Bool (H, W): the exact sphere mirror reflects the box [lo, hi] at this pixel."""
    return sphere_reflections(view_proj, viewport, center, radius, [(lo, hi)])[1]


def cap_reflection_points(view_proj, viewport, radius, opening_deg, lo, hi):
    """(points (H, W, 3), mirror (H, W)) for the inside of a spherical cap around (0, 0, radius) with its
    bottom at the origin (shapes.bowl): the box [lo, hi] point each pixel's reflected ray meets first
    (NaN where none), and where the pixel sees the mirror at all."""
    o, d = pixel_rays(view_proj, viewport)
    c = np.array([0.0, 0.0, radius])
    oc = o - c
    b = np.sum(oc * d, -1)
    disc = b * b - (np.sum(oc * oc, -1) - radius**2)
    p = o + (-b + np.sqrt(np.maximum(disc, 0)))[..., None] * d  # the far side: the cap's inside
    mirror = (disc > 0) & (p[..., 2] <= radius * (1 - np.cos(np.radians(opening_deg))))
    n = (c - p) / radius
    r = d - 2 * np.sum(d * n, -1, keepdims=True) * n
    t = hit_box(p + 1e-9 * n, r, np.asarray(lo), np.asarray(hi))
    hit = mirror & np.isfinite(t)
    return np.where(hit[..., None], p + np.where(hit, t, 0)[..., None] * r, np.nan), mirror


def highest_elevation(corners, targets, t_min, samples=6, seed=0):
    """(T,) a sampled lower bound of the sine of the highest elevation above triangle T's plane (its
    winding's side) at which a point of it sees a point of the triangles ``targets`` at least t_min
    away: corners and a few random points of each, against the targets' vertices and random points."""
    rng = np.random.default_rng(seed)
    p, q = np.asarray(corners, float), np.asarray(targets, float)
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    on_t = np.einsum("fsk,fkj->fsj", rng.dirichlet([1, 1, 1], (len(p), samples)), p)
    B = np.concatenate([p, on_t], axis=1)
    on_q = np.einsum("fsk,fkj->fsj", rng.dirichlet([1, 1, 1], (len(q), samples)), q).reshape(-1, 3)
    X = np.concatenate([q.reshape(-1, 3), on_q])
    out = np.full(len(p), -1.0)
    for a in range(0, len(p), 8):
        d = X[None, None] - B[a : a + 8, :, None]
        dist = np.linalg.norm(d, axis=-1)
        sin = np.einsum("tbpj,tj->tbp", d, n[a : a + 8]) / np.maximum(dist, 1e-300)
        out[a : a + 8] = np.where(dist >= t_min, sin, -1.0).max(axis=(1, 2))
    return out
