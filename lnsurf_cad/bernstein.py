"""Triangular and univariate Bernstein–Bézier tools, vectorised over patches.

Index convention for a triangular patch of degree n (used everywhere in lnsurf_cad):
the multi-indices (i, j, k), i + j + k = n, are ordered with i descending, then j
descending (see :func:`tri_indices`); ``b[..., idx(i, j, k), :]`` is the control point
b_{i,j,k} of Jüttler–Sampoli (1), attached to the barycentric monomial r^i s^j t^k.

Barycentric parameters (r, s, t) relate to the tensor-product parameters (u, v) of the
B-spline faces by r = 1 - u - v, s = u, t = v.
"""

from __future__ import annotations

from functools import cache
from math import comb, factorial

import numpy as np


@cache
def tri_indices(n: int) -> np.ndarray:
    """Multi-indices (i, j, k) of degree n, shape (N, 3), N = (n+1)(n+2)/2."""
    out = [(i, j, n - i - j) for i in range(n, -1, -1) for j in range(n - i, -1, -1)]
    a = np.array(out, dtype=np.int64)
    a.setflags(write=False)
    return a


@cache
def _index_map(n: int) -> dict:
    return {tuple(int(x) for x in ijk): m for m, ijk in enumerate(tri_indices(n))}


def idx(n: int, i: int, j: int, k: int) -> int:
    """Position of b_{i,j,k} in the degree-n ordering."""
    return _index_map(n)[(i, j, k)]


@cache
def multinomials(n: int) -> np.ndarray:
    """n!/(i! j! k!) for each multi-index of degree n."""
    ijk = tri_indices(n)
    return np.array(
        [factorial(n) / (factorial(i) * factorial(j) * factorial(k)) for i, j, k in ijk]
    )


def tri_basis(n: int, rst: np.ndarray) -> np.ndarray:
    """Bernstein basis B^n_{ijk}(r,s,t) at points ``rst`` (..., 3) -> (..., N)."""
    ijk = tri_indices(n)
    r, s, t = rst[..., 0:1], rst[..., 1:2], rst[..., 2:3]
    return multinomials(n) * r ** ijk[:, 0] * s ** ijk[:, 1] * t ** ijk[:, 2]


def tri_eval(coeffs: np.ndarray, rst: np.ndarray, n: int) -> np.ndarray:
    """Evaluate triangular Bézier patches.

    Args:
        coeffs: (..., N, D) control points (N = number of degree-n coefficients).
        rst: (M, 3) barycentric parameters, shared by all patches.
        n: degree.

    Returns:
        (..., M, D) values.
    """
    B = tri_basis(n, np.asarray(rst, dtype=float))  # (M, N)
    return np.einsum("mn,...nd->...md", B, coeffs)


@cache
def product_tensor(n1: int, n2: int) -> np.ndarray:
    """P[g, a, b] with prod_g = sum_ab P[g,a,b] f_a g_b for Bernstein product (degrees n1, n2)."""
    i1, i2, i3 = tri_indices(n1), tri_indices(n2), tri_indices(n1 + n2)
    m1, m2, m3 = multinomials(n1), multinomials(n2), multinomials(n1 + n2)
    pos = _index_map(n1 + n2)
    P = np.zeros((len(i3), len(i1), len(i2)))
    for a, ia in enumerate(i1):
        for b, ib in enumerate(i2):
            g = pos[tuple(int(x) for x in ia + ib)]
            P[g, a, b] = m1[a] * m2[b] / m3[g]
    P.setflags(write=False)
    return P


@cache
def product_plan(nf: int, ng: int):
    """For each coefficient b of g: target indices and factors of f_a g_b in f·g."""
    P = product_tensor(nf, ng)  # (N, Nf, Ng), one nonzero per (a, b)
    tgt = np.argmax(P != 0, axis=0)  # (Nf, Ng)
    fac = P.max(axis=0)
    return [(tgt[:, b].copy(), fac[:, b].copy()) for b in range(P.shape[2])], P.shape[0]


def tri_product(f: np.ndarray, nf: int, g: np.ndarray, ng: int) -> np.ndarray:
    """Exact Bernstein product of triangular polynomials, coefficient-major layout.

    Args:
        f: (Nf, p, ...) coefficients of degree nf; g: (Ng, p, ...) of degree ng
            (trailing axes broadcast, e.g. a scalar times a vector-valued polynomial).

    Returns:
        (N, p, ...) coefficients of f·g: c_{α+β} = Σ C(α) C(β) / C(α+β) f_α g_β, done
        as one scaled, shifted copy of the larger factor per coefficient of the smaller
        one (the product tensor is sparse; measured 2-3× faster than a dense GEMM).
    """
    if len(f) < len(g):
        f, nf, g, ng = g, ng, f, nf
    plan, n_out = product_plan(nf, ng)
    shape = np.broadcast_shapes(f.shape[1:], g.shape[1:])
    out = np.zeros((n_out,) + shape)
    extra = (1,) * len(shape)
    for b, (tgt, fac) in enumerate(plan):
        out[tgt] += f * (fac.reshape((-1,) + extra) * g[b])
    return out


@cache
def elevation_matrix(n: int) -> np.ndarray:
    """E (N_{n+1}, N_n): degree elevation of a triangular patch from n to n+1."""
    P = product_tensor(n, 1)
    return P.sum(axis=2)  # multiply by r + s + t = 1 (all degree-1 coefficients 1)


@cache
def derivative_matrices(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """D_l (N_{n-1}, N_n) with x_l = D_l @ b, the directional derivatives of (2)-(3).

    x_1 = d/du x(r, s-u, t+u), x_2 = d/du x(r+u, s, t-u), x_3 = d/du x(r-u, s+u, t);
    x_l = n * sum Delta_l b_{ijk} B^{n-1}_{ijk} with
    Delta_1 b = b_{i,j,k+1} - b_{i,j+1,k}, Delta_2 b = b_{i+1,j,k} - b_{i,j,k+1},
    Delta_3 b = b_{i,j+1,k} - b_{i+1,j,k}  (equation (3)).
    """
    lo = tri_indices(n - 1)
    D = [np.zeros((len(lo), len(tri_indices(n)))) for _ in range(3)]
    for m, (i, j, k) in enumerate(lo):
        D[0][m, idx(n, i, j, k + 1)] += n
        D[0][m, idx(n, i, j + 1, k)] -= n
        D[1][m, idx(n, i + 1, j, k)] += n
        D[1][m, idx(n, i, j, k + 1)] -= n
        D[2][m, idx(n, i, j + 1, k)] += n
        D[2][m, idx(n, i + 1, j, k)] -= n
    for d in D:
        d.setflags(write=False)
    return D[0], D[1], D[2]


@cache
def subtriangle_matrix(n: int, corners: tuple) -> np.ndarray:
    """S (N, N): Bézier coefficients of the restriction to a sub-triangle.

    ``corners`` is a tuple of three barycentric points (tuples) of the parent domain;
    the sub-patch's (r', s', t') map to r' P + s' Q + t' R.  Exact up to round-off
    (solved on the domain points, which are unisolvent).
    """
    P = np.array(corners, dtype=float)  # (3, 3)
    pts = tri_indices(n) / n  # sub-domain points
    parent = pts @ P
    A = tri_basis(n, pts)
    B = tri_basis(n, parent)
    S = np.linalg.solve(A, B)
    S.setflags(write=False)
    return S


def midpoint_split_matrices(n: int) -> np.ndarray:
    """(4, N, N) sub-triangle matrices of the midpoint (1-to-4) subdivision."""
    e = np.eye(3)
    m01, m12, m20 = (e[0] + e[1]) / 2, (e[1] + e[2]) / 2, (e[2] + e[0]) / 2
    tris = [(e[0], m01, m20), (m01, e[1], m12), (m20, m12, e[2]), (m12, m20, m01)]
    return np.stack(
        [subtriangle_matrix(n, tuple(tuple(float(x) for x in c) for c in t)) for t in tris]
    )


# ---------------------------------------------------------------- univariate


def bernstein_1d(n: int, u: np.ndarray) -> np.ndarray:
    """Univariate Bernstein basis B^n_i(u), (..., n+1)."""
    u = np.asarray(u, dtype=float)[..., None]
    i = np.arange(n + 1)
    c = np.array([comb(n, k) for k in range(n + 1)], dtype=float)
    return c * u**i * (1 - u) ** (n - i)


def elevate_curve(poles: np.ndarray) -> np.ndarray:
    """Degree-elevate Bézier curves (..., n+1, D) -> (..., n+2, D)."""
    n = poles.shape[-2] - 1
    out = np.empty(poles.shape[:-2] + (n + 2, poles.shape[-1]))
    out[..., 0, :] = poles[..., 0, :]
    out[..., n + 1, :] = poles[..., n, :]
    for i in range(1, n + 1):
        a = i / (n + 1)
        out[..., i, :] = a * poles[..., i - 1, :] + (1 - a) * poles[..., i, :]
    return out


def elevate_to(poles: np.ndarray, degree: int) -> np.ndarray:
    """Degree-elevate Bézier curves (..., n+1, D) to ``degree`` (unchanged if n >= it);
    homogeneous rows (w·P, w) elevate rational curves exactly."""
    while poles.shape[-2] - 1 < degree:
        poles = elevate_curve(poles)
    return poles


@cache
def tri_to_tensor_matrix(n: int) -> np.ndarray:
    """T (n+1, n+1, N): tensor-product Bézier poles of bidegree (n, n) over [0,1]^2.

    With (r, s, t) = (1-u-v, u, v) the triangular patch is a polynomial of total degree n
    in (u, v), hence exactly a tensor-product polynomial of bidegree (n, n).  Exact
    rational entries: B^n_ijk = n!/(i!j!k!) (1-u-v)^i u^j v^k, and the tensor coefficient
    of B^n_a(u) B^n_b(v) is the blossom of that monomial at (u-args: a ones, v-args: b
    ones), computed by expanding (1-u-v)^i in the tensor Bernstein basis:
    u^j v^k (1-u-v)^i = Σ_{p+q<=i} i!/(p!q!(i-p-q)!) (-1)^{p+q} u^(j+p) v^(k+q), and
    u^m = Σ_a C(a, m)/C(n, m) B^n_a(u).
    """
    from math import comb, factorial

    ijk = tri_indices(n)
    mult = multinomials(n)
    T = np.zeros((n + 1, n + 1, len(ijk)))
    a = np.arange(n + 1)
    for col, (i, j, k) in enumerate(ijk):
        for p in range(i + 1):
            for q in range(i - p + 1):
                c = factorial(i) / (factorial(p) * factorial(q) * factorial(i - p - q))
                c *= (-1) ** (p + q) * mult[col]
                mu, mv = j + p, k + q  # monomial u^mu v^mv
                cu = np.array([comb(int(x), mu) for x in a]) / comb(n, mu)
                cv = np.array([comb(int(x), mv) for x in a]) / comb(n, mv)
                T[:, :, col] += c * np.outer(cu, cv)
    T.setflags(write=False)
    return T
