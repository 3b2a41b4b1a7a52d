"""Input checks shared by the numeric core: clear errors for malformed arrays."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, DTypeLike

FLOAT_DTYPES = (np.float32, np.float64)


def float_dtype(dtype: DTypeLike | None, *arrays: np.ndarray) -> np.dtype:
    """Return the working float dtype: ``dtype`` if given, else float32 only if every array is float32."""
    if dtype is not None:
        dt = np.dtype(dtype)
        if dt.type not in FLOAT_DTYPES:
            raise ValueError(f"dtype must be float32 or float64, got {dt}")
        return dt
    if arrays and all(np.asarray(a).dtype == np.float32 for a in arrays):
        return np.dtype(np.float32)
    return np.dtype(np.float64)


def as_float_array(
    value: ArrayLike,
    name: str,
    shape: tuple[int | None, ...],
    dtype: DTypeLike | None = None,
    allow_nan: bool = False,
) -> np.ndarray:
    """Convert ``value`` to a float array of the given shape (``None`` = any length) or raise ValueError.

    The message names the argument, the expected and the actual shape, so a caller knows what to fix.
    """
    try:
        arr = np.asarray(value)
    except Exception as exc:  # ragged lists and the like
        raise ValueError(f"{name} must be an array of shape {_fmt(shape)}: {exc}") from exc
    if arr.dtype.kind not in "fiub":
        raise ValueError(f"{name} must be numeric, got dtype {arr.dtype}")
    dt = float_dtype(dtype, arr) if dtype is not None or arr.dtype.kind == "f" else np.dtype(np.float64)
    arr = arr.astype(dt, copy=False)
    if arr.ndim != len(shape) or any(
        s is not None and s != a for s, a in zip(shape, arr.shape, strict=False)
    ):
        raise ValueError(f"{name} must have shape {_fmt(shape)}, got {arr.shape}")
    if not allow_nan and not np.all(np.isfinite(arr)):
        bad = int(np.count_nonzero(~np.isfinite(arr)))
        raise ValueError(f"{name} contains {bad} NaN or infinite value(s); clean the input first")
    return arr


def as_index_array(value: ArrayLike, name: str, shape: tuple[int | None, ...], upper: int) -> np.ndarray:
    """Convert ``value`` to an int64 index array of the given shape with entries in [0, upper)."""
    arr = np.asarray(value)
    if arr.dtype.kind not in "iu":
        raise ValueError(f"{name} must be an integer array, got dtype {arr.dtype}")
    arr = arr.astype(np.int64, copy=False)
    if arr.ndim != len(shape) or any(
        s is not None and s != a for s, a in zip(shape, arr.shape, strict=False)
    ):
        raise ValueError(f"{name} must have shape {_fmt(shape)}, got {arr.shape}")
    if arr.size and (arr.min() < 0 or arr.max() >= upper):
        raise ValueError(f"{name} has indices outside [0, {upper})")
    return arr


def _fmt(shape: tuple[int | None, ...]) -> str:
    return "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
