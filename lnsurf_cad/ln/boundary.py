"""Cubic LN boundary curves of the mesh edges (Jüttler–Sampoli, Section 4.2).

Each edge (v1, m1) → (v2, m2) gets the cubic Bézier curve (24) whose inner control
points p1, p2 satisfy the four LN conditions (26) and minimise the control-polygon
length (27).  The curve depends only on the edge's own data, so both elements sharing
the edge get the identical curve (Proposition 8).
"""

from __future__ import annotations

import numpy as np

PARALLEL_SIN = 1e-9  # |m1 × m2| / (|m1||m2|) below this: parallel normals (Lemma 5)

# min F(p1, p2) (27):  F = xᵀ H x - 2 gᵀ x + const, x = (p1, p2) ∈ R^6,
# H = [[2I, -I], [-I, 2I]], g = (v1, v2) (= (0, c) with v1 at the origin).
_H = np.kron(np.array([[2.0, -1.0], [-1.0, 2.0]]), np.eye(3))


def _min_length_solution(A: np.ndarray, rhs: np.ndarray, c: np.ndarray) -> np.ndarray:
    """x (E, 6) minimising (27) subject to A x = rhs (26), by the null-space method.

    x = x₀ + N z with x₀ = A⁺ rhs (the SVD of A) and N an orthonormal basis of its null
    space; z solves the 2 × 2 system NᵀHN z = Nᵀ(g − H x₀).  The same solution as the
    KKT system [2H Aᵀ; A 0], but that system's multipliers grow like 1/sin² of the angle
    between the normals, and its solve left y'·m residuals of 1e-10 at sin ≈ 2e-7
    (estimated normals of an STL cylinder), which a thin corner (0.02°) turned into a
    vertex normal 7e-7 rad off; here the residual stays at rounding level.
    """
    U, S, Vt = np.linalg.svd(A)  # U (E, 4, 4), S (E, 4), Vt (E, 6, 6)
    full = S[:, 3] > 1e-14 * np.maximum(S[:, 0], 1e-300)
    Sg = np.where(full[:, None], S, 1.0)
    x0 = np.einsum("eik,ek->ei", np.transpose(Vt[:, :4], (0, 2, 1)),
                   np.einsum("eki,ek->ei", U, rhs) / Sg)
    N = np.transpose(Vt[:, 4:], (0, 2, 1))  # (E, 6, 2)
    g = np.concatenate([np.zeros_like(c), c], axis=1)
    M = np.einsum("eia,ij,ejb->eab", N, _H, N)
    r = np.einsum("eia,ei->ea", N, g - x0 @ _H.T)
    z = np.linalg.solve(M, r[..., None])[..., 0]
    x = x0 + np.einsum("eia,ea->ei", N, z)
    x[~full] = np.nan
    return x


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
    # Constraint rows (26) on x = (p1, p2), in coordinates with v1 at the origin
    # (c = v2 - v1, so the data enter only through c and the normals):
    #   m1·p1                          = 0
    #   (m2 - 2 m1)·p1 + 2 m1·p2       = 0
    #   -2 m2·p1 + (2 m2 - m1)·p2      = -m1·c
    #                    m2·p2         = m2·c
    E = len(v1)
    z = np.zeros_like(m1)
    c = v2 - v1
    A = np.stack(
        [
            np.concatenate([m1, z], axis=1),
            np.concatenate([m2 - 2 * m1, 2 * m1], axis=1),
            np.concatenate([-2 * m2, 2 * m2 - m1], axis=1),
            np.concatenate([z, m2], axis=1),
        ],
        axis=1,
    )  # (E, 4, 6)
    rhs_c = np.stack([0 * c[:, 0], 0 * c[:, 0], -np.einsum("ij,ij->i", m1, c),
                      np.einsum("ij,ij->i", m2, c)], axis=1)
    n1 = np.linalg.norm(m1, axis=1)
    n2 = np.linalg.norm(m2, axis=1)
    sin = np.linalg.norm(np.cross(m1, m2), axis=1) / (n1 * n2)
    parallel = sin < PARALLEL_SIN

    poles = np.empty((E, 4, 3))
    poles[:, 0] = v1
    poles[:, 3] = v2
    ok = ~parallel
    if ok.any():
        sol = _min_length_solution(A[ok], rhs_c[ok], c[ok])
        poles[ok, 1] = v1[ok] + sol[:, 0:3]  # NaN where (nearly parallel normals) A has
        poles[ok, 2] = v1[ok] + sol[:, 3:6]  # no full rank: not usable by LN elements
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
