"""Small input checks shared by every layer (one clear error per bad input)."""

from __future__ import annotations

import numpy as np

from .errors import InputError


def vector(x, size: int, name: str) -> np.ndarray:
    """Return ``x`` as a float vector of length ``size``; raise :class:`InputError` otherwise."""
    a = np.asarray(x, dtype=float)
    if a.ndim != 1 or a.shape[0] != size:
        raise InputError(f"{name} must be a vector of size {size}, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = np.flatnonzero(~np.isfinite(a))
        raise InputError(f"{name} has non-finite entries at indices {bad.tolist()}")
    return a


def finite(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} contains NaN or inf")
    return a


def matrix(x, shape: tuple[int, int], name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != shape:
        raise InputError(f"{name} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} contains NaN or inf")
    return a


def per_axis(x, n: int, name: str) -> np.ndarray:
    """A scalar broadcast to, or a vector of, size ``n``: finite and non-negative (gains, weights)."""
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise InputError(f"{name} must be a scalar or a vector of size {n}, got shape {a.shape}")
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise InputError(f"{name} must be finite and non-negative, got {a}")
    return a
