"""Step 1 of Algorithm LINNOR: curvature weights and the tangent constraints (4), (5).

At a data point P with unit normal N and neighbours P_1 .. P_k (normals N_i), the
boundary curve to P_i is the cubic (P, P + u_i, P_i + u_{i,P}, P_i) and the normal along
it is prescribed to be the linear blend n ~ (N, ω_i N_i) (Peters Sec. 2.1 and 5).  The
tangent constraints of Sec. 2.5 read, with the weights put in by N_i -> ω_i N_i:

* N u_i = 0                                        [vertex coplanarity]  (E_u^1)
* ω_i N_i u_i = 2/3 (P_i - P)(N + 2 ω_i N_i)       [boundary coplanarity] (E_u^2')
* ω_i N_i u_{i+1} = ω_{i+1} N_{i+1} u_i            [compatibility] (C), for every facet
  spanned by the boundaries i and i+1 at P.

(E_u^2') is Claim 2.2 (re-derived and checked in the tests: it is the sum of the
middle Bernstein coefficients of n·p_u with the end conditions).  (E_u^1) is imposed
exactly by writing u_i = x_i e1 + y_i e2 in an orthonormal frame of the tangent plane
(the paper's (4') of Sec. 4.1); the remaining 2k (interior) or 2k - 1 (boundary point
of an open mesh) equations are solved as (5):

    min ||U - U*||²  subject to  N U = R,   u_i* = 1/3 (P_i - P - ((P_i - P)·N) N),

through a batched SVD (rank threshold :data:`RANK_TOL`).  Where NU = R is inconsistent
(an even point with S^k ≠ 0, Theorem 4.2, or dependent normals without the planar or
cylindrical conditions (13), (14), Theorem 4.5) the result is the least-squares
solution closest to U*; its residual is returned so that the caller can report it.
For the least-squares case only, each (E_u^2') row is divided by ω_i and each (C) row
by sqrt(ω_i ω_{i+1}) (equivalent equations, comparable scales).

Curvature weights (Sec. 5): ω for the boundary from P^i to P^j is
shape(i, j) = N^i (P^i - P^j) / (N^j (P^j - P^i)) (Assumption 1.1, eq. (3)); the weight
seen from the other end is the reciprocal, so both ends prescribe the same normal
field along the curve up to a scalar factor.
"""

from __future__ import annotations

import contextlib

import numpy as np

#: singular values below RANK_TOL × the largest one count as zero in (5)
RANK_TOL = 1e-10
#: |N·(P_j - P_i)| <= FLAT_TOL |P_j - P_i|: the chord lies in the tangent plane
FLAT_TOL = 1e-9


@contextlib.contextmanager
def single_blas_thread():
    """Limit BLAS/LAPACK to one thread around many tiny batched solves."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover
        yield
        return
    with threadpool_limits(limits=1):
        yield


def shape_values(V, N, edges):
    """Signed end values of every edge and the weights.

    Returns:
        (sa, sb, omega, flat, half_flat) with sa = N_a·(P_b - P_a), sb = N_b·(P_b - P_a)
        per edge (a, b) = edges[e]; omega (E,) = shape(a, b) = -sa / sb (1 where flat or
        half flat); flat (E,) both ends in the tangent planes; half_flat (E,) exactly
        one end (shape 0 or ∞, a weight of 1 is used there).
    """
    a, b = edges[:, 0], edges[:, 1]
    d = V[b] - V[a]
    L = np.sqrt(np.einsum("ij,ij->i", d, d))
    sa = np.einsum("ij,ij->i", N[a], d)
    sb = np.einsum("ij,ij->i", N[b], d)
    za = np.abs(sa) <= FLAT_TOL * L
    zb = np.abs(sb) <= FLAT_TOL * L
    flat = za & zb
    half_flat = za ^ zb
    ok = ~(za | zb)
    omega = np.ones(len(edges))
    omega[ok] = -sa[ok] / sb[ok]
    return sa, sb, omega, flat, half_flat


def half_weights(omega_edge: np.ndarray) -> np.ndarray:
    """(2E,) weight of each half-edge: ω for h = 2e, 1/ω for the reverse h = 2e + 1."""
    w = np.empty(2 * len(omega_edge))
    w[0::2] = omega_edge
    w[1::2] = 1.0 / omega_edge
    return w


def tangent_frames(N: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal e1, e2 with e1 × e2 = N for unit normals N (V, 3)."""
    ax = np.argmin(np.abs(N), axis=1)
    helper = np.zeros_like(N)
    helper[np.arange(len(N)), ax] = 1.0
    e1 = np.cross(helper, N)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(N, e1)
    return e1, e2


def assemble(V, N, e1, e2, nb, wh, boundary: bool, scaled: bool = True, drop=None):
    """Tangent system of a batch of G vertices with k neighbours each.

    Args:
        V, N: (G, 3) the points and normals; e1, e2: (G, 3) tangent frames.
        nb: (G, k, 2, 3) neighbour points and normals ([..., 0, :] point, [..., 1, :]
            normal) in ring order.
        wh: (G, k) weights ω_i of the boundaries P -> P_i.
        boundary: the ring is open (facets between i and i+1 for i < k only).
        scaled: divide (E_u^2') by ω_i and (C) by sqrt(ω_i ω_{i+1}) (False: the rows
            exactly as in the paper with N_i -> ω_i N_i).
        drop: (G, k - boundary) bool or None: facets j (between i = j and j + 1) whose
            row (C) is left out, split facets (:mod:`lnsurf_cad.linnor.split`); their
            rows are zero.

    Returns:
        A (G, m, 2k), R (G, m), x* (G, 2k) with m = 2k (interior) or 2k - 1.
    """
    G, k = wh.shape
    P = nb[:, :, 0]
    Ni = nb[:, :, 1]
    D = P - V[:, None, :]
    n2 = np.stack([np.einsum("gkd,gd->gk", Ni, e1), np.einsum("gkd,gd->gk", Ni, e2)], -1)
    nf = k if not boundary else k - 1
    m = k + nf
    A = np.zeros((G, m, 2 * k))
    R = np.zeros((G, m))
    ar = np.arange(k)
    # (E_u^2'):  N_i u_i = 2/3 D_i (N/ω_i + 2 N_i)   (scaled) or × ω_i
    rhs = (2.0 / 3.0) * (np.einsum("gkd,gd->gk", D, N) / wh
                         + 2.0 * np.einsum("gkd,gkd->gk", D, Ni))
    rowscale = np.ones_like(wh) if scaled else wh
    A[:, ar, 2 * ar] = n2[..., 0] * rowscale
    A[:, ar, 2 * ar + 1] = n2[..., 1] * rowscale
    R[:, :k] = rhs * rowscale
    # (C) for facet j between j and j+1:  ω_j N_j u_{j+1} - ω_{j+1} N_{j+1} u_j = 0
    j = np.arange(nf)
    j1 = (j + 1) % k
    wj, wj1 = wh[:, j], wh[:, j1]
    if scaled:
        cj = np.sqrt(wj / wj1)
        cj1 = np.sqrt(wj1 / wj)
    else:
        cj, cj1 = wj, wj1
    rows = k + j
    A[:, rows, 2 * j1] += cj * n2[:, j, 0]
    A[:, rows, 2 * j1 + 1] += cj * n2[:, j, 1]
    A[:, rows, 2 * j] -= cj1 * n2[:, j1, 0]
    A[:, rows, 2 * j + 1] -= cj1 * n2[:, j1, 1]
    if drop is not None:
        A[:, rows] *= ~drop[..., None]
    xs = np.stack([np.einsum("gkd,gd->gk", D, e1), np.einsum("gkd,gd->gk", D, e2)], -1) / 3.0
    return A, R, xs.reshape(G, 2 * k)


def _cholesky_solve(G, y):
    """Batched Cholesky solve of SPD systems G z = y, vectorised over the batch (no
    exceptions: failing pivots are reported).  Returns (z, pivot ratio min d_j / max G_jj)."""
    B, m, _ = G.shape
    L = np.zeros_like(G)
    piv = np.empty((B, m))
    for j in range(m):
        d = G[:, j, j] - np.einsum("bk,bk->b", L[:, j, :j], L[:, j, :j])
        piv[:, j] = d
        ljj = np.sqrt(np.maximum(d, 1e-300))
        L[:, j, j] = ljj
        if j + 1 < m:
            low = np.einsum("bik,bk->bi", L[:, j + 1:, :j], L[:, j, :j])
            L[:, j + 1:, j] = (G[:, j + 1:, j] - low) / ljj[:, None]

    def solve(rhs):
        w = np.empty_like(rhs)
        for j in range(m):
            w[:, j] = (rhs[:, j] - np.einsum("bk,bk->b", L[:, j, :j], w[:, :j])) / L[:, j, j]
        z = np.empty_like(rhs)
        for j in range(m - 1, -1, -1):
            z[:, j] = (w[:, j] - np.einsum("bk,bk->b", L[:, j + 1:, j], z[:, j + 1:])) / L[:, j, j]
        return z

    scale = np.maximum(np.max(np.einsum("bii->bi", G), axis=1), 1e-300)
    return solve, piv.min(axis=1) / scale


#: normal-equation pivots below FAST_PIVOT × the largest diagonal entry send a system to
#: the SVD (rank-deficient or ill-conditioned: even points, dependent normals)
FAST_PIVOT = 1e-8


def min_norm_solve(A, R, x0, rank_tol: float = RANK_TOL, try_fast: bool = True):
    """x = argmin ||x - x0|| among the least-squares solutions of A x = R (batched).

    Systems with full row rank and a well-conditioned A Aᵀ are solved by the normal
    equations x = x0 + Aᵀ (A Aᵀ)⁻¹ (R - A x0) (vectorised Cholesky, one step of
    refinement); the others (rank-deficient: even points, dependent normals) by an SVD
    with relative rank threshold ``rank_tol`` (only the SVD when ``try_fast`` is False,
    for systems known to be rank-deficient).

    Returns (x, residual ||A x - R||, rank)."""
    G_, m, n = A.shape
    y = R - np.einsum("gmn,gn->gm", A, x0)
    x = np.empty_like(x0)
    res = np.empty(G_)
    rank = np.empty(G_, dtype=np.int64)
    slow = np.ones(G_, dtype=bool)
    if try_fast and m <= n and G_:
        G = np.einsum("gik,gjk->gij", A, A)
        solve, ratio = _cholesky_solve(G, y)
        fast = ratio > FAST_PIVOT
        if fast.any():
            z = solve(y)
            r1 = y - np.einsum("gij,gj->gi", G, z)
            z += solve(r1)
            xf = x0 + np.einsum("gmn,gm->gn", A, z)
            rv = R - np.einsum("gmn,gn->gm", A, xf)
            x[fast] = xf[fast]
            res[fast] = np.sqrt(np.einsum("gm,gm->g", rv, rv))[fast]
            rank[fast] = m
            slow = ~fast
    if slow.any():
        As, ys, xs = A[slow], y[slow], x0[slow]
        U, s, Vt = np.linalg.svd(As, full_matrices=False)
        smax = s[:, :1]
        keep = s > rank_tol * np.maximum(smax, 1e-300)
        inv = np.where(keep, 1.0 / np.where(keep, s, 1.0), 0.0)
        c = np.einsum("gmr,gm->gr", U, ys)
        x[slow] = xs + np.einsum("grn,gr->gn", Vt, inv * c)
        res_vec = ys - np.einsum("gmr,gr->gm", U, np.where(keep, c, 0.0))
        res[slow] = np.sqrt(np.einsum("gm,gm->g", res_vec, res_vec))
        rank[slow] = keep.sum(axis=1)
    return x, res, rank


def even_point_S(V, N, e1, e2, nb, wh):
    """S^k of Theorem 4.2 (weighted normals ω_i N_i) for interior points, k even.

    S^k = -Σ_{i=1..k} (-1)^i κ_i r_i,  κ_i = det(N, N_{i-1}, N_{i+1}) /
    (det(N, N_{i-1}, N_i) det(N, N_i, N_{i+1})),  r_i = 2/3 (P_i - P)(N + 2 ω_i N_i).
    (4) is solvable iff S^k = 0 when all D_i = det(N, N_i, N_{i+1}) ≠ 0; NaN is returned
    where some D_i vanishes (Theorem 4.5 applies there).
    """
    G, k = wh.shape
    P, Ni = nb[:, :, 0], nb[:, :, 1] * wh[..., None]
    n2 = np.stack([np.einsum("gkd,gd->gk", Ni, e1), np.einsum("gkd,gd->gk", Ni, e2)], -1)
    nm, npl = np.roll(n2, 1, axis=1), np.roll(n2, -1, axis=1)

    def det(p, q):
        return p[..., 0] * q[..., 1] - p[..., 1] * q[..., 0]

    Dm, Di, B = det(nm, n2), det(n2, npl), det(nm, npl)
    D = P - V[:, None, :]
    r = (2.0 / 3.0) * (np.einsum("gkd,gd->gk", D, N) + 2.0 * np.einsum("gkd,gkd->gk", D, Ni))
    scale = np.max(np.abs(n2), axis=(1, 2)) ** 2
    sing = (np.abs(Dm) <= 1e-12 * scale[:, None]).any(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        kappa = B / (Dm * Di)
        sign = (-1.0) ** np.arange(1, k + 1)
        S = -np.sum(sign * kappa * r, axis=1)
    S[sing] = np.nan
    return S


def solve_tangents(topo, V, N, wh_half, *, split=None, progress=None):
    """Tangents of every half-edge and per-vertex residuals (batched by valence).

    Args:
        topo: :class:`~lnsurf_cad.linnor.topology.Topology`.
        V, N: (V, 3) points and unit normals.
        wh_half: (2E,) half-edge weights ω.
        split: (Q + T,) bool or None: split elements, whose (C) rows are left out.

    Returns:
        (tangents (2E, 3), residual (V,) of (4) in length units, rank_deficit (V,),
        S (V,) of Theorem 4.2 for interior even points (NaN elsewhere)).
    """
    nV = len(V)
    H = 2 * len(topo.edges)
    tangents = np.zeros((H, 3))
    residual = np.zeros(nV)
    deficit = np.zeros(nV, dtype=np.int64)
    S_all = np.full(nV, np.nan)
    e1, e2 = tangent_frames(N)
    val = topo.valence
    bnd = topo.ring_boundary
    used = val > 0
    keys = val * 2 + bnd.astype(np.int64)
    if split is not None and split.any():
        from .split import left_facets

        left = left_facets(topo)
        split_x = np.append(np.asarray(split, dtype=bool), False)  # index -1: none
    else:
        left = None
    groups = np.unique(keys[used])
    with single_blas_thread():
        for key in groups.tolist():
            k, boundary = key // 2, bool(key % 2)
            verts = np.flatnonzero(used & (keys == key))
            for chunk in np.array_split(verts, max(1, len(verts) // 50000 + 1)):
                if not len(chunk):
                    continue
                slots = topo.ring_start[chunk][:, None] + np.arange(k)[None, :]
                hh = topo.ring_half[slots]  # (G, k)
                to = topo.half_to(hh)
                nb = np.stack([V[to], N[to]], axis=2)
                wh = wh_half[hh]
                drop = None
                if left is not None:
                    drop = split_x[left[hh[:, :k - boundary]]]
                    drop = drop if drop.any() else None
                A, R, xs = assemble(V[chunk], N[chunk], e1[chunk], e2[chunk], nb, wh, boundary,
                                    drop=drop)
                # interior even points: (4) is rank-deficient (Theorem 4.1), straight to SVD;
                # so are rings with dropped rows
                fast = (boundary or k % 2 == 1) and drop is None
                x, res, rank = min_norm_solve(A, R, xs, try_fast=fast)
                x = x.reshape(len(chunk), k, 2)
                u = (x[..., 0:1] * e1[chunk][:, None, :] + x[..., 1:2] * e2[chunk][:, None, :])
                tangents[hh.ravel()] = u.reshape(-1, 3)
                residual[chunk] = res
                deficit[chunk] = A.shape[2] - rank
                if not boundary and k % 2 == 0:
                    S_all[chunk] = even_point_S(V[chunk], N[chunk], e1[chunk], e2[chunk], nb, wh)
    return tangents, residual, deficit, S_all
