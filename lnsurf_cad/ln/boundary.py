"""Cubic LN boundary curves of the mesh edges (Jüttler–Sampoli, Section 4.2).

Each edge (v1, m1) → (v2, m2) gets the cubic Bézier curve (24) whose inner control
points p1, p2 satisfy the four LN conditions (26) and minimise the control-polygon
length (27).  The curve depends only on the edge's own data, so both elements sharing
the edge get the identical curve (Proposition 8).
"""

from __future__ import annotations

import numpy as np

from .macro import _solve_or_nan

PARALLEL_SIN = 1e-9  # |m1 × m2| / (|m1||m2|) below this: parallel normals (Lemma 5)

# Constant KKT part of  min F(p1, p2) (27):  F = xᵀ H x - 2 gᵀ x + const,
# x = (p1, p2) ∈ R^6, H = [[2I, -I], [-I, 2I]].
_H = np.kron(np.array([[2.0, -1.0], [-1.0, 2.0]]), np.eye(3))


def edge_cubics(v1: np.ndarray, v2: np.ndarray, m1: np.ndarray, m2: np.ndarray):
    """Boundary cubics of (26)–(27) for a batch of edges.

    Args:
        v1, v2: (E, 3) end points.
        m1, m2: (E, 3) normals at v1 and v2 (any length; the length matters, Fig. 3).

    Returns:
        poles: (E, 4, 3) cubic Bézier control points (v1, p1, p2, v2).
        parallel: (E,) bool, edges whose normals are parallel; for those the curve is the
            straight segment (valid only when the chord is perpendicular to the normals,
            which the mesh validation checks — Lemma 5).
    """
    E = len(v1)
    # Constraint rows (26) on x = (p1, p2):
    #   m1·p1                          = m1·v1
    #   (m2 - 2 m1)·p1 + 2 m1·p2       = m2·v1
    #   -2 m2·p1 + (2 m2 - m1)·p2      = -m1·v2
    #                    m2·p2         = m2·v2
    z = np.zeros_like(m1)
    A = np.stack(
        [
            np.concatenate([m1, z], axis=1),
            np.concatenate([m2 - 2 * m1, 2 * m1], axis=1),
            np.concatenate([-2 * m2, 2 * m2 - m1], axis=1),
            np.concatenate([z, m2], axis=1),
        ],
        axis=1,
    )  # (E, 4, 6)
    rhs_c = np.stack(
        [
            np.einsum("ij,ij->i", m1, v1),
            np.einsum("ij,ij->i", m2, v1),
            -np.einsum("ij,ij->i", m1, v2),
            np.einsum("ij,ij->i", m2, v2),
        ],
        axis=1,
    )
    g = np.concatenate([v1, v2], axis=1)  # gradient part: F = xᵀHx - 2 gᵀx
    # KKT: [2H Aᵀ; A 0] [x; λ] = [2g; c]   (10 × 10, det ∝ |m1 × m2|^4, Lemma 5)
    K = np.zeros((E, 10, 10))
    K[:, :6, :6] = 2 * _H
    K[:, :6, 6:] = np.transpose(A, (0, 2, 1))
    K[:, 6:, :6] = A
    rhs = np.concatenate([2 * g, rhs_c], axis=1)

    n1 = np.linalg.norm(m1, axis=1)
    n2 = np.linalg.norm(m2, axis=1)
    sin = np.linalg.norm(np.cross(m1, m2), axis=1) / (n1 * n2)
    parallel = sin < PARALLEL_SIN

    poles = np.empty((E, 4, 3))
    poles[:, 0] = v1
    poles[:, 3] = v2
    ok = ~parallel
    if ok.any():
        sol = _solve_or_nan(K[ok], rhs[ok][..., None])[..., 0]
        poles[ok, 1] = sol[:, 0:3]  # NaN where (nearly parallel normals) K is singular:
        poles[ok, 2] = sol[:, 3:6]  # such an edge is not usable by LN elements
    if parallel.any():
        d = v2[parallel] - v1[parallel]
        poles[parallel, 1] = v1[parallel] + d / 3
        poles[parallel, 2] = v1[parallel] + 2 * d / 3
    return poles, parallel


def ln_residual(poles: np.ndarray, m1: np.ndarray, m2: np.ndarray) -> np.ndarray:
    """Max |coefficient| of y'(u)·((1-u) m1 + u m2) (25), relative to |chord|·|m|."""
    d = np.diff(poles, axis=1)  # (E, 3, 3)
    c = np.stack(
        [
            np.einsum("ij,ij->i", d[:, 0], m1),
            2 * np.einsum("ij,ij->i", d[:, 1], m1) + np.einsum("ij,ij->i", d[:, 0], m2),
            np.einsum("ij,ij->i", d[:, 2], m1) + 2 * np.einsum("ij,ij->i", d[:, 1], m2),
            np.einsum("ij,ij->i", d[:, 2], m2),
        ],
        axis=1,
    )
    scale = np.linalg.norm(poles[:, 3] - poles[:, 0], axis=1) * np.maximum(
        np.linalg.norm(m1, axis=1), np.linalg.norm(m2, axis=1)
    )
    return np.abs(c).max(axis=1) / np.maximum(scale, 1e-300)
