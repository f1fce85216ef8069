"""Vertex normals estimated from the faces (angle-weighted)."""

from __future__ import annotations

import numpy as np

from .vectors import _cross, _norm, _unit

NOTE_ESTIMATED = "normals estimated (angle-weighted) from faces"


def estimate_normals(vertices, faces) -> np.ndarray:
    """Angle-weighted vertex normals (V, 3): each face's unit normal weighted by its angle
    at the vertex.  Vertices without faces (or whose faces cancel) get a zero vector."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    V = len(v)
    if len(f) == 0:
        return np.zeros((V, 3))
    p = v[f]  # (F, 3, 3)
    with np.errstate(invalid="ignore", divide="ignore"):
        fn = _unit(_cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]))
        acc = np.zeros((V, 3))
        for k in range(3):
            a = p[:, (k + 1) % 3] - p[:, k]
            b = p[:, (k + 2) % 3] - p[:, k]
            ang = np.arctan2(_norm(_cross(a, b)), np.einsum("ij,ij->i", a, b))
            w = fn * ang[:, None]
            for c in range(3):
                acc[:, c] += np.bincount(f[:, k], weights=w[:, c], minlength=V)
    return _unit(acc)
