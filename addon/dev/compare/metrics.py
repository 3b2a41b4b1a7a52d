"""Error of a test frame against the reference, inside the reflector mask.

Image metrics work on display sRGB in [0, 1]: FLIP (``flip-evaluator``, LDR, 67 pixels a degree) and
SSIM (scikit-image) look at a neighbourhood, so the test frame's pixels outside the mask are replaced
by the reference's first (only the reflector region differs), then the maps are averaged over the mask;
PSNR is over the mask pixels.

Geometric error compares what each mask pixel reflects:
- world: |X_test(p) - X_ref(p)| at the same pixel p, where both show an object.
- pixels: where on screen the reference shows the point that the test frame shows at p. Within a
  window of radius ``SEARCH_PX`` around p, the reference pixel q whose position is nearest to X_test(p)
  is refined to a sub-pixel location q + delta with the local Jacobian of the reference position map
  (least squares, |delta| <= 1 px); the error is |q + delta - p|. A point the reference does not show
  within the window (residual above two local pixel footprints) counts as SEARCH_PX + 1 px.
- holes: the reference reflects an object, the test frame shows nothing (rate among such pixels).
- spurious: the test frame shows a point where the reference reflects only the world (rate among those).
- reflector-occluded: the reflected ray meets a reflector first (C3RC, one bounce, does not model
  that); the share of those pixels where the test frame shows a point is reported on its own.
"""

from __future__ import annotations

import math

import numpy as np

from .deps import require
from .passes import KIND_OBJECT, KIND_REFLECTOR, KIND_WORLD, Geometry

SEARCH_PX = 6


def flip_map(ref: np.ndarray, test: np.ndarray) -> np.ndarray:
    """(H, W) FLIP error of two display-sRGB images in [0, 1]."""
    flip = require("flip_evaluator")
    err, _mean, _params = flip.evaluate(
        np.ascontiguousarray(np.clip(ref[..., :3], 0, 1), np.float32),
        np.ascontiguousarray(np.clip(test[..., :3], 0, 1), np.float32),
        "LDR",
        inputsRGB=True,
        applyMagma=False,
        computeMeanError=False,
    )
    err = np.asarray(err, np.float64)
    return err[..., 0] if err.ndim == 3 else err


def psnr(ref: np.ndarray, test: np.ndarray, mask: np.ndarray) -> float:
    """PSNR in dB over the mask pixels (RGB, data range 1); inf for identical pixels."""
    d = ref[..., :3][mask].astype(np.float64) - test[..., :3][mask].astype(np.float64)
    mse = float(np.mean(d * d)) if d.size else 0.0
    return math.inf if mse == 0.0 else 10.0 * math.log10(1.0 / mse)


def ssim_map(ref: np.ndarray, test: np.ndarray) -> np.ndarray:
    """(H, W) SSIM (mean over RGB) of two display images, data range 1."""
    metrics = require("skimage.metrics")
    a = np.clip(ref[..., :3], 0, 1).astype(np.float64)
    b = np.clip(test[..., :3], 0, 1).astype(np.float64)
    win = min(7, *(s - (1 - s % 2) for s in a.shape[:2]))  # odd, not larger than the image
    _, full = metrics.structural_similarity(a, b, channel_axis=2, data_range=1.0, full=True, win_size=win)
    return full.mean(axis=-1)


def image_metrics(ref: np.ndarray, test: np.ndarray, mask: np.ndarray) -> dict:
    ref = ref[..., :3]
    test = np.where(mask[..., None], test[..., :3], ref)  # the backdrop is not what is compared
    fmap = flip_map(ref, test)
    return {
        "flip": float(fmap[mask].mean()) if mask.any() else math.nan,
        "psnr_db": psnr(ref, test, mask),
        "ssim": float(ssim_map(ref, test)[mask].mean()) if mask.any() else math.nan,
        "_flip_map": fmap,
    }


def _jacobian(ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel dX/dx and dX/dy (columns, rows) of the reference position map, one-sided on the side
    with the smaller step so that an occlusion edge on one side does not spoil it; NaN if neither."""

    def along(axis: int) -> np.ndarray:
        fwd = np.roll(ref, -1, axis=axis) - ref
        bwd = ref - np.roll(ref, 1, axis=axis)
        n = ref.shape[axis]
        idx = [slice(None)] * 3
        idx[axis] = slice(n - 1, n)
        fwd[tuple(idx)] = np.nan
        idx[axis] = slice(0, 1)
        bwd[tuple(idx)] = np.nan
        nf = np.where(np.isfinite(fwd[..., 0]), np.linalg.norm(np.nan_to_num(fwd), axis=-1), np.inf)
        nb = np.where(np.isfinite(bwd[..., 0]), np.linalg.norm(np.nan_to_num(bwd), axis=-1), np.inf)
        return np.where((nf <= nb)[..., None], fwd, bwd)

    return along(1), along(0)


def screen_error_px(
    ref: np.ndarray, test: np.ndarray, pixels: np.ndarray, radius: int = SEARCH_PX
) -> np.ndarray:
    """Screen distance (px) from each pixel (row, col) in ``pixels`` to where ``ref`` shows X_test(pixel)."""
    h, w = ref.shape[:2]
    rows, cols = pixels[:, 0], pixels[:, 1]
    x = test[rows, cols]  # (n, 3)
    off = np.array([(dy, dx) for dy in range(-radius, radius + 1) for dx in range(-radius, radius + 1)])
    qr = rows[:, None] + off[None, :, 0]
    qc = cols[:, None] + off[None, :, 1]
    inside = (qr >= 0) & (qr < h) & (qc >= 0) & (qc < w)
    cand = ref[np.clip(qr, 0, h - 1), np.clip(qc, 0, w - 1)]  # (n, k, 3)
    dist = np.linalg.norm(cand - x[:, None, :], axis=-1)
    dist = np.where(inside & np.isfinite(dist), dist, np.inf)
    best = np.argmin(dist, axis=1)
    found = np.isfinite(dist[np.arange(len(x)), best])
    br, bc = qr[np.arange(len(x)), best], qc[np.arange(len(x)), best]
    br, bc = np.clip(br, 0, h - 1), np.clip(bc, 0, w - 1)
    jx, jy = _jacobian(ref)
    J = np.stack([jx[br, bc], jy[br, bc]], axis=-1)  # (n, 3, 2): columns d/dcol, d/drow
    r = x - ref[br, bc]
    ok = found & np.isfinite(J).all(axis=(1, 2))
    Jz = np.where(ok[:, None, None], J, 0.0)
    JtJ = np.einsum("nki,nkj->nij", Jz, Jz) + 1e-30 * np.eye(2)
    Jtr = np.einsum("nki,nk->ni", Jz, np.where(ok[:, None], r, 0.0))
    det = JtJ[:, 0, 0] * JtJ[:, 1, 1] - JtJ[:, 0, 1] ** 2
    ok &= det > 1e-12 * np.maximum(JtJ[:, 0, 0] * JtJ[:, 1, 1], 1e-300)
    inv = np.stack([JtJ[:, 1, 1], -JtJ[:, 0, 1], -JtJ[:, 1, 0], JtJ[:, 0, 0]], -1).reshape(-1, 2, 2)
    delta = np.einsum("nij,nj->ni", inv, Jtr) / np.where(ok, det, 1.0)[:, None]
    delta = np.where(ok[:, None], np.clip(delta, -1.0, 1.0), 0.0)  # (dcol, drow)
    resid = np.linalg.norm(r - np.einsum("nki,ni->nk", Jz, delta), axis=-1)
    footprint = np.where(ok, np.linalg.norm(Jz, axis=1).max(axis=1), np.inf)
    found &= resid <= 2.0 * footprint
    err = np.hypot(bc + delta[:, 0] - cols, br + delta[:, 1] - rows)
    return np.where(found, err, radius + 1.0)


def _pct(values: np.ndarray, q: float) -> float:
    return float(np.percentile(values, q)) if len(values) else math.nan


def geometry_metrics(
    ref: Geometry, test_pos: np.ndarray, mirror: np.ndarray | None = None, coverage: np.ndarray | None = None
) -> dict:
    """Geometric error, hole and spurious rates of a position map (NaN = no diffuse point) against
    ``ref``; ``mirror`` (H, W) bool: where the test shows the mirror's own points (self-reflection);
    ``coverage`` (H, W, 4): the share of each KIND_* in each pixel's area (passes.kind_coverage)."""
    m = ref.mask
    shows = np.isfinite(test_pos[..., 0]) & m
    mirror = np.zeros(m.shape, bool) if mirror is None else (np.asarray(mirror, bool) & m & ~shows)
    obj = ref.kind == KIND_OBJECT
    both = obj & shows
    world = np.linalg.norm(test_pos[both] - ref.position[both], axis=-1)
    pix = np.argwhere(both)
    px = screen_error_px(ref.position, np.where(m[..., None], test_pos, np.nan), pix)
    px_map = np.full(m.shape, np.nan)
    px_map[both] = px
    n_obj, n_world, n_refl = (
        int(obj.sum()),
        int((ref.kind == KIND_WORLD).sum()),
        int((ref.kind == KIND_REFLECTOR).sum()),
    )
    return {
        "mask_px": int(m.sum()),
        "reference_object_px": n_obj,
        "matched_px": int(both.sum()),
        "geom_err_world_median": _pct(world, 50),
        "geom_err_world_p95": _pct(world, 95),
        "geom_err_px_median": _pct(px, 50),
        "geom_err_px_p95": _pct(px, 95),
        "hole_rate": float((obj & ~shows).sum() / n_obj) if n_obj else math.nan,
        "spurious_rate": float((shows & (ref.kind == KIND_WORLD)).sum() / n_world) if n_world else math.nan,
        "reflector_occluded_px": n_refl,
        "reflector_occluded_shown_rate": (
            float((shows & (ref.kind == KIND_REFLECTOR)).sum() / n_refl) if n_refl else math.nan
        ),
        # Where the mirror sees itself, anything but the mirror is wrong (an object, or the world).
        "reflector_occluded_wrong_rate": (
            float((~mirror & (ref.kind == KIND_REFLECTOR)).sum() / n_refl) if n_refl else math.nan
        ),
        # Of those, where what it shows is nowhere in the pixel's area (an edge pixel that Cycles' centre
        # sample gives to the mirror but that also holds the world or an object does not count).
        "reflector_occluded_unseen_rate": (
            _unseen_px(ref, shows, mirror, coverage) / n_refl if n_refl and coverage is not None else math.nan
        ),
        "self_reflection_px": int(mirror.sum()),
        # The mirror's own points where Cycles shows the world (its silhouettes grown) or an object.
        "self_reflection_spurious_rate": (
            float((mirror & (ref.kind != KIND_REFLECTOR)).sum() / max(int(mirror.sum()), 1))
        ),
        "_px_map": px_map,
        "_shows": shows,
    }


def _unseen_px(ref: Geometry, shows: np.ndarray, mirror: np.ndarray, coverage: np.ndarray) -> int:
    """How many pixels where Cycles' centre sample meets the mirror in itself the test shows as a kind
    (an object, the world) that no sample anywhere in the pixel holds."""
    absent = np.where(shows, coverage[..., KIND_OBJECT], coverage[..., KIND_WORLD]) == 0
    return int((absent & ~mirror & (ref.kind == KIND_REFLECTOR)).sum())


def flip_by_kind(fmap: np.ndarray, ref: Geometry) -> dict:
    """FLIP's share of the mask from the pixels that reflect an object, the world only, or a reflector
    first (the three add up to ``flip``): where the error comes from."""
    n = max(int(ref.mask.sum()), 1)
    kinds = {"object": KIND_OBJECT, "world": KIND_WORLD, "reflector": KIND_REFLECTOR}
    return {
        f"flip_from_{name}": float(fmap[ref.mask & (ref.kind == k)].sum() / n) for name, k in kinds.items()
    }


def public(metrics: dict) -> dict:
    """The metrics without the per-pixel maps (keys starting with '_')."""
    return {k: v for k, v in metrics.items() if not k.startswith("_")}
