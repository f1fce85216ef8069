"""Vectorised evaluation of tensor-product (rational) B-spline surfaces with first derivatives.

Used to sample CAD faces fast (:mod:`lnsurf_cad.occ.sampling` hands over the poles, weights
and knots of B-spline and Bézier faces once; every point is then numpy work instead of one
OCCT call).  Algorithms: the Cox–de Boor recursion for the non-zero basis functions and
their first derivatives (Piegl & Tiller, *The NURBS Book*, A2.3), batched over points, and
the quotient rule for rational surfaces (ibid., eq. 4.8 / A4.4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["BSplineSurface", "basis_matrix"]


def _flat_knots(knots: np.ndarray, mults: np.ndarray) -> np.ndarray:
    return np.repeat(np.asarray(knots, float), np.asarray(mults, int))


def _basis_d1(flat: np.ndarray, degree: int, t: np.ndarray):
    """Spans and the non-zero basis functions and first derivatives at t (at a knot: the
    span to its right; OCCT's convention too).

    Returns:
        (span (M,), N (M, p+1), dN (M, p+1)): N[:, j] is N_{span-p+j, p}(t).
    """
    p = degree
    n_ctrl = len(flat) - p - 1
    # outside [flat[p], flat[n_ctrl]] the end spans' polynomials are extended (as OCCT does)
    span = np.searchsorted(flat, t, side="right") - 1
    span = np.clip(span, p, n_ctrl - 1)
    M = len(t)
    # ndu[j][r]: basis of degree j (Piegl–Tiller A2.3, without the triangular table)
    N = np.ones((M, 1))
    left = np.empty((M, p + 1))
    right = np.empty((M, p + 1))
    Nprev = N
    for j in range(1, p + 1):
        left[:, j] = t - flat[span + 1 - j]
        right[:, j] = flat[span + j] - t
        Nj = np.zeros((M, j + 1))
        saved = np.zeros(M)
        for r in range(j):
            den = right[:, r + 1] + left[:, j - r]
            temp = np.divide(N[:, r], den, out=np.zeros(M), where=den != 0)
            Nj[:, r] = saved + right[:, r + 1] * temp
            saved = left[:, j - r] * temp
        Nj[:, j] = saved
        Nprev, N = N, Nj
    # first derivatives from the degree p-1 functions (NURBS Book eq. 2.9)
    dN = np.zeros((M, p + 1))
    if p > 0:
        for r in range(p + 1):
            if r > 0:
                i = span - p + r
                den = flat[i + p] - flat[i]
                dN[:, r] += np.divide(p * Nprev[:, r - 1], den, out=np.zeros(M), where=den != 0)
            if r < p:
                i = span - p + r + 1
                den = flat[i + p] - flat[i]
                dN[:, r] -= np.divide(p * Nprev[:, r], den, out=np.zeros(M), where=den != 0)
    return span, N, dN


def basis_matrix(knots: np.ndarray, mults: np.ndarray, degree: int, t: np.ndarray) -> np.ndarray:
    """(M, n) dense matrix of all B-spline basis functions of the knot vector at t."""
    flat = _flat_knots(knots, mults)
    span, N, _dN = _basis_d1(flat, degree, np.asarray(t, float))
    out = np.zeros((len(t), len(flat) - degree - 1))
    cols = span[:, None] - degree + np.arange(degree + 1)
    np.put_along_axis(out, cols, N, axis=1)
    return out


@dataclass(frozen=True)
class BSplineSurface:
    """A tensor-product B-spline surface (rational when ``weights`` is given).

    Attributes:
        poles: (nu, nv, 3) control points.
        weights: (nu, nv) positive weights, or None.
        knots_u, mults_u, knots_v, mults_v: distinct knots and multiplicities.
        degree_u, degree_v: degrees.
    """

    poles: np.ndarray
    weights: np.ndarray | None
    knots_u: np.ndarray
    mults_u: np.ndarray
    knots_v: np.ndarray
    mults_v: np.ndarray
    degree_u: int
    degree_v: int

    def d1(self, uv: np.ndarray, chunk: int = 20000):
        """Points and first partial derivatives at uv (M, 2): three (M, 3) arrays."""
        uv = np.asarray(uv, float).reshape(-1, 2)
        out = [np.empty((len(uv), 3)) for _ in range(3)]
        fu = _flat_knots(self.knots_u, self.mults_u)
        fv = _flat_knots(self.knots_v, self.mults_v)
        p, q = self.degree_u, self.degree_v
        P = np.asarray(self.poles, float)
        W = None if self.weights is None else np.asarray(self.weights, float)
        H = P if W is None else np.concatenate([P * W[..., None], W[..., None]], axis=-1)
        ai = np.arange(p + 1)
        bj = np.arange(q + 1)
        for lo in range(0, len(uv), chunk):
            s = slice(lo, lo + chunk)
            su, Nu, dNu = _basis_d1(fu, p, uv[s, 0])
            sv, Nv, dNv = _basis_d1(fv, q, uv[s, 1])
            rows = (su - p)[:, None] + ai  # (m, p+1)
            cols = (sv - q)[:, None] + bj  # (m, q+1)
            C = H[rows[:, :, None], cols[:, None, :]]  # (m, p+1, q+1, k)
            m, k = len(su), C.shape[-1]
            # contract u with (N, N'), then v with (N, N'): batched matrix products
            T = np.matmul(np.stack([Nu, dNu], axis=1), C.reshape(m, p + 1, -1))
            T = T.reshape(m, 2, q + 1, k)
            x = np.matmul(Nv[:, None, :], T[:, 0])[:, 0]
            xu = np.matmul(Nv[:, None, :], T[:, 1])[:, 0]
            xv = np.matmul(dNv[:, None, :], T[:, 0])[:, 0]
            if W is not None:  # quotient rule: S = A / w, S_u = (A_u - w_u S) / w
                w, wu, wv = x[:, 3:], xu[:, 3:], xv[:, 3:]
                x = x[:, :3] / w
                xu = (xu[:, :3] - wu * x) / w
                xv = (xv[:, :3] - wv * x) / w
            out[0][s], out[1][s], out[2][s] = x, xu, xv
        return out[0], out[1], out[2]
