"""The centre-normal LP of the fold repair, solved exactly for many elements at once.

The repair (``ln-regularity.md``, step 2) tilts an element's centre normal
n_c = Σ α_k m_k (Σ α = 1) so that the Jacobian J at the six outer corners of its
sub-patches, which is linear in α (``Jmat @ α``), becomes positive:

1. maximise the margin t subject to Jn α >= t, -1 <= α_k <= 2, t <= 1 (Jn: the rows of
   Jmat scaled to unit max-norm);
2. with half of that margin, the α closest to (1/3, 1/3, 1/3) in the L1 norm.

With α3 = 1 - α1 - α2 both are LPs in two or three unknowns.  Such an LP attains its
optimum at a vertex, the intersection of 3 (resp. 2) of its constraint lines — for the L1
objective the lines α_k = 1/3, where it kinks, join them.  So every candidate vertex is
computed with one batched small solve, the infeasible ones are dropped and the best is
taken: exact, like a simplex method, but vectorised over elements (scipy's ``linprog``
per element cost 1.4 ms, almost all of it call overhead).
"""

from __future__ import annotations

from itertools import combinations

import numpy as np

_FEAS = 1e-9  # constraint slack accepted at a vertex (the rows are normalised)
_BOX = (-1.0, 2.0)


def _reduced_rows(Jn: np.ndarray):
    """Jn α with α3 = 1 - α1 - α2: coefficients (B, 6, 2) and constants (B, 6)."""
    a = Jn[..., :2] - Jn[..., 2:3]
    return a, Jn[..., 2]


def _box_rows():
    """-1 <= α1, α2, α3 <= 2 as G x <= h in (α1, α2)."""
    lo, hi = _BOX
    G = np.array([[1, 0], [-1, 0], [0, 1], [0, -1], [-1, -1], [1, 1]], float)
    h = np.array([hi, -lo, hi, -lo, hi - 1, 1 - lo])
    return G, h


def _vertices(G: np.ndarray, h: np.ndarray, k: int):
    """All intersections of k (2 or 3) of the constraint hyperplanes G z = h (B, K, k):
    points (B, C, k) by Cramer's rule, and a mask of the non-singular ones."""
    idx = np.array(list(combinations(range(G.shape[1]), k)))  # (C, k)
    A = G[:, idx]  # (B, C, k, k): rows are the chosen constraints
    b = h[:, idx]  # (B, C, k)
    if k == 2:
        r0, r1 = A[..., 0, :], A[..., 1, :]
        det = r0[..., 0] * r1[..., 1] - r0[..., 1] * r1[..., 0]
        num = np.stack([b[..., 0] * r1[..., 1] - b[..., 1] * r0[..., 1],
                        r0[..., 0] * b[..., 1] - r1[..., 0] * b[..., 0]], axis=-1)
    else:
        r0, r1, r2 = A[..., 0, :], A[..., 1, :], A[..., 2, :]
        c12, c20, c01 = np.cross(r1, r2), np.cross(r2, r0), np.cross(r0, r1)
        det = np.einsum("...j,...j->...", r0, c12)
        num = b[..., 0:1] * c12 + b[..., 1:2] * c20 + b[..., 2:3] * c01
    scale = np.prod(np.linalg.norm(A, axis=-1), axis=-1)
    ok = np.abs(det) > 1e-12 * np.maximum(scale, 1e-300)
    z = num / np.where(ok, det, 1.0)[..., None]
    return z, ok


def lp_alphas(Jmat: np.ndarray) -> np.ndarray:
    """Centre weights α (B, 3) for corner-Jacobian matrices Jmat (B, 6, 3); NaN rows where
    no α in the box makes all six corner values positive (margin <= 1e-9)."""
    Jmat = np.asarray(Jmat, float)
    B = len(Jmat)
    out = np.full((B, 3), np.nan)
    if B == 0:
        return out
    s = np.maximum(np.abs(Jmat).max(axis=2), 1e-300)
    Jn = Jmat / s[..., None]
    a, c = _reduced_rows(Jn)  # Jn α = a·x + c
    Gb, hb = _box_rows()

    # 1) max t: -(a x) + t <= c, box, t <= 1; unknowns z = (x1, x2, t)
    G1 = np.concatenate([
        np.concatenate([-a, np.ones((B, 6, 1))], axis=2),
        np.broadcast_to(np.concatenate([Gb, np.zeros((6, 1))], axis=1), (B, 6, 3)),
        np.broadcast_to(np.array([[0.0, 0.0, 1.0]]), (B, 1, 3)),
    ], axis=1)
    h1 = np.concatenate([c, np.broadcast_to(hb, (B, 6)), np.ones((B, 1))], axis=1)
    z, ok = _vertices(G1, h1, 3)
    feas = ok & (np.matmul(G1, z.transpose(0, 2, 1)) <= h1[:, :, None] + _FEAS).all(axis=1)
    t = np.where(feas, z[..., 2], -np.inf)
    best = np.argmax(t, axis=1)
    tmax = t[np.arange(B), best]
    good = tmax > 1e-9
    if not good.any():
        return out
    x1 = z[np.arange(B), best, :2]

    # 2) min Σ|α - 1/3| subject to Jn α >= t/2 and the box, over the vertices of the
    # arrangement of the constraint lines and the kink lines α_k = 1/3
    margin = 0.5 * tmax
    G2 = np.concatenate([-a, np.broadcast_to(Gb, (B, 6, 2))], axis=1)
    h2 = np.concatenate([c - margin[:, None], np.broadcast_to(hb, (B, 6))], axis=1)
    kinks_G = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    kinks_h = np.array([1 / 3, 1 / 3, 2 / 3])
    L = np.concatenate([G2, np.broadcast_to(kinks_G, (B, 3, 2))], axis=1)
    Lh = np.concatenate([h2, np.broadcast_to(kinks_h, (B, 3))], axis=1)
    x, ok2 = _vertices(L, Lh, 2)
    feas2 = ok2 & (np.matmul(G2, x.transpose(0, 2, 1)) <= h2[:, :, None] + _FEAS).all(axis=1)
    alpha = np.concatenate([x, 1 - x.sum(axis=2, keepdims=True)], axis=2)
    cost = np.where(feas2, np.abs(alpha - 1 / 3).sum(axis=2), np.inf)
    j = np.argmin(cost, axis=1)
    has2 = np.isfinite(cost[np.arange(B), j])
    pick = np.where(has2[:, None], x[np.arange(B), j], x1)
    res = np.concatenate([pick, 1 - pick.sum(axis=1, keepdims=True)], axis=1)
    out[good] = res[good]
    return out
