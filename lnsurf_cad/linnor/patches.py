"""Step 2 of Algorithm LINNOR: boundary nets and interior coefficients (6), (7).

Notation of Peters Fig. 3.2: u_ij is the tangent at P_i on the boundary to P_j and
b_ij = P_i + u_ij the Bézier coefficient next to P_i on that boundary; ω_ij the weight
of the normal blend n ~ (N_i, ω_ij N_j) along it.

Triangles (corners P_0, P_1, P_2 counter-clockwise, (r, s, t) = barycentric of P_0, P_1,
P_2): the centre coefficient t = b_111 solves the 3 × 3 system (6),

    N_i t = N_i P_i - 1/4 (ω_ij N_j u_il + ω_il N_l u_ij),   j = i+1, l = i-1,

i.e. (E_v3^2) of the boundary i -> j (cross tangent u_il) averaged with the same
condition of the boundary i -> l (cross tangent u_ij); the two agree by (C) at P_i, so
this is (6) exactly where the tangent constraints hold, and symmetric in the corners.

Quads (corners P_0..P_3 counter-clockwise at (0,0), (1,0), (1,1), (0,1)): the interior
coefficients t_i (next to P_i) solve (7), min ||T - T*|| subject to the 8 equations

    N_i t_i = N_i P_i - 1/6 (ω_ij N_j u_il + ω_il N_l u_ij)          (E_v4^2), 4 rows
    ω_ij N_j t_i + N_i t_j = ω_ij N_j b_ij + N_i b_ji                 (E_v4^3), 4 rows

with t_i* = P_i + u_i,i-1 + u_i,i+1 (the paper's linear blend).  (E_v4^4) and (E_v3^4)
follow from these and the tangent constraints (Claim 2.3).
"""

from __future__ import annotations

import numpy as np

from ..bernstein import idx
from .tangents import min_norm_solve, single_blas_thread

#: index (a, b) of the 16 control points of a bicubic net, row-major: net[a, b] is the
#: coefficient of B_a(u) B_b(v)
_TRI3 = {name: idx(3, *ijk) for name, ijk in {
    "300": (3, 0, 0), "030": (0, 3, 0), "003": (0, 0, 3), "210": (2, 1, 0), "201": (2, 0, 1),
    "120": (1, 2, 0), "021": (0, 2, 1), "102": (1, 0, 2), "012": (0, 1, 2), "111": (1, 1, 1),
}.items()}


def _dot(a, b):
    return np.einsum("...d,...d->...", a, b)


def corner_data(tangents, wh_half, half):
    """Per facet corner i: u_{i,i+1}, u_{i,i-1}, ω_{i,i+1}, ω_{i,i-1}.

    Args:
        half: (F, m) half-edge of side s (corner s -> corner s+1).
    """
    nxt = half  # corner i -> i+1
    prv = np.roll(half, 1, axis=1) ^ 1  # corner i -> i-1 is the reverse of side i-1
    return tangents[nxt], tangents[prv], wh_half[nxt], wh_half[prv]


def triangle_patches(P, Nc, u_next, u_prev, w_next, w_prev, chunk: int = 200000):
    """Cubic triangular nets (T, 10, 3) in :func:`~lnsurf_cad.bernstein.tri_indices` order.

    Args:
        P, Nc: (T, 3, 3) corner points and normals.
        u_next, u_prev: (T, 3, 3) u_{i,i+1}, u_{i,i-1}; w_next, w_prev: (T, 3) weights.

    Returns:
        (nets, residual (T,) of (6), rank (T,)).
    """
    T = len(P)
    nets = np.zeros((T, 10, 3))
    j = np.array([1, 2, 0])
    l_ = np.array([2, 0, 1])
    A = Nc  # rows N_i
    # N_i t = N_i P_i - 1/4 (ω_ij N_j u_il + ω_il N_l u_ij)
    r = _dot(Nc, P) - 0.25 * (
        w_next * _dot(Nc[:, j], u_prev) + w_prev * _dot(Nc[:, l_], u_next)
    )
    b = {"300": P[:, 0], "030": P[:, 1], "003": P[:, 2]}
    b["210"] = P[:, 0] + u_next[:, 0]
    b["201"] = P[:, 0] + u_prev[:, 0]
    b["021"] = P[:, 1] + u_next[:, 1]
    b["120"] = P[:, 1] + u_prev[:, 1]
    b["102"] = P[:, 2] + u_next[:, 2]
    b["012"] = P[:, 2] + u_prev[:, 2]
    # fallback target where (6) is singular (planar/cylindrical data, Theorem 4.7):
    # the centre of quadratic precision
    edge_pts = sum(b[k] for k in ("210", "201", "021", "120", "102", "012"))
    tstar = edge_pts / 4.0 - (P[:, 0] + P[:, 1] + P[:, 2]) / 6.0
    res = np.zeros(T)
    rank = np.zeros(T, dtype=np.int64)
    with single_blas_thread():
        for s in range(0, T, chunk):
            sl = slice(s, s + chunk)
            t, res[sl], rank[sl] = min_norm_solve(A[sl], r[sl], tstar[sl])
            b.setdefault("111", np.zeros((T, 3)))
            b["111"][sl] = t
    if T == 0:
        b["111"] = np.zeros((0, 3))
    for name, pos in _TRI3.items():
        nets[:, pos] = b[name]
    return nets, res, rank


def quad_patches(P, Nc, u_next, u_prev, w_next, w_prev, chunk: int = 100000):
    """Bicubic nets (Q, 4, 4, 3), net[q, a, b] the coefficient of B_a(u) B_b(v).

    Args as :func:`triangle_patches` with 4 corners.

    Returns:
        (nets, residual (Q,) of (7), rank (Q,)).
    """
    Q = len(P)
    nets = np.zeros((Q, 4, 4, 3))
    # corner positions and the net positions of b_{i,i+1}, b_{i,i-1}, t_i
    cpos = [(0, 0), (3, 0), (3, 3), (0, 3)]
    npos = [(1, 0), (3, 1), (2, 3), (0, 2)]  # b_{i,i+1}
    ppos = [(0, 1), (2, 0), (3, 2), (1, 3)]  # b_{i,i-1}
    tpos = [(1, 1), (2, 1), (2, 2), (1, 2)]
    bn = P + u_next  # b_{i,i+1}
    bp = P + u_prev  # b_{i,i-1}
    for i in range(4):
        nets[:, cpos[i][0], cpos[i][1]] = P[:, i]
        nets[:, npos[i][0], npos[i][1]] = bn[:, i]
        nets[:, ppos[i][0], ppos[i][1]] = bp[:, i]
    # unknowns t_0..t_3 (12), rows: 4 corner rows then 4 edge rows
    A = np.zeros((Q, 8, 12))
    r = np.zeros((Q, 8))
    ii = np.arange(4)
    jj = (ii + 1) % 4
    ll = (ii - 1) % 4
    for i in range(4):
        j, l_ = jj[i], ll[i]
        A[:, i, 3 * i:3 * i + 3] = Nc[:, i]
        r[:, i] = _dot(Nc[:, i], P[:, i]) - (1.0 / 6.0) * (
            w_next[:, i] * _dot(Nc[:, j], u_prev[:, i])
            + w_prev[:, i] * _dot(Nc[:, l_], u_next[:, i])
        )
        # edge i -> j:  ω_ij N_j t_i + N_i t_j = ω_ij N_j b_ij + N_i b_ji
        w = w_next[:, i][:, None]
        A[:, 4 + i, 3 * i:3 * i + 3] = w * Nc[:, j]
        A[:, 4 + i, 3 * j:3 * j + 3] = Nc[:, i]
        r[:, 4 + i] = (w[:, 0] * _dot(Nc[:, j], bn[:, i]) + _dot(Nc[:, i], bp[:, j]))
    tstar = (P + u_next + u_prev).reshape(Q, 12)
    res = np.zeros(Q)
    rank = np.zeros(Q, dtype=np.int64)
    t = np.zeros((Q, 12))
    with single_blas_thread():
        for s in range(0, Q, chunk):
            sl = slice(s, s + chunk)
            t[sl], res[sl], rank[sl] = min_norm_solve(A[sl], r[sl], tstar[sl])
    t = t.reshape(Q, 4, 3)
    for i in range(4):
        nets[:, tpos[i][0], tpos[i][1]] = t[:, i]
    return nets, res, rank
