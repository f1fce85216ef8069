"""Row-wise vector helpers on (..., 3) arrays: length, cross product, normalisation."""

from __future__ import annotations

import numpy as np


def _norm(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("...i,...i->...", x, x))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (N, 3) arrays (several times faster than np.cross)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def _unit(x: np.ndarray, tiny: float = 0.0) -> np.ndarray:
    """Rows of x divided by their length; rows with length <= tiny (or not finite) -> 0."""
    n = _norm(x)
    ok = np.isfinite(n) & (n > tiny)
    out = np.zeros_like(x, dtype=float)
    np.divide(x, n[..., None], out=out, where=ok[..., None])
    return out
