"""Quartic Clough–Tocher LN macro elements (Jüttler–Sampoli, Sections 4.1 and 4.3).

Every mesh triangle (v0, v1, v2) with normals (m0, m1, m2) is split at an interior
point into three quartic LN sub-patches.  Sub-patch l (0-based; the paper's l+1) has

* barycentric corners r → v[(l+1)%3], s → v[(l+2)%3], t → centre,
* vertex normals n1 = m[(l+1)%3], n2 = m[(l+2)%3], n3 = c (centre normal), eq. (19),
* outer boundary (t = 0) = the degree-elevated edge cubic (24)–(27), eqs. (20)–(21),
* inner boundaries shared with its neighbours, b^(l)_{0,i,j} = b^(l+1)_{i,0,j}, eq. (23).

The 19 remaining control points (57 unknowns) satisfy the LN conditions (9) of Lemma 2;
among the 3-parameter family of solutions the one minimising the fairness functional
(33) is chosen.  The constraint pattern is the same for every element (only the normals
change), so it is assembled from static coefficient tensors (one GEMM) and solved for all
elements at once.  Of the 90 conditions, 60 are distinct and they have rank 54 (for a
centre normal that is an affine combination of the vertex normals, as the mean is).  With
the centre point C held as a parameter, a fixed choice of 54 rows determines the other 18
points (one batched 54 × 54 solve); the solution is affine in C and C minimises (33) (a
3 × 3 solve).  The fairness Hessian alone is only semidefinite (the piecewise-linear hat
at the centre has no second differences), but the LN conditions exclude that direction,
so the minimiser is unique.  The 6 other rows are checked on every element.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from ..bernstein import derivative_matrices, elevate_curve, idx, tri_indices

N_DEG = 4
N_CP = 15  # control points of a quartic triangular patch
N_UNK = 19  # free control points of the macro element (Figure 4)
N_FIX = 15  # outer-boundary control points (3 edges × 5)


def point_slot(l: int, i: int, j: int, k: int) -> tuple[str, int]:
    """Where control point b^(l)_{ijk} lives: ('f', fixed slot) or ('u', unknown slot).

    Unknown slots: 3*l + (k-1) for the inner edge r = 0 of patch l (points b_{0,4-k,k},
    k = 1..3), 9 + 3*l + q for the three interior points of patch l, 18 for the centre.
    Fixed slots: 5*l + j for b_{4-j,j,0} (the outer edge from the r- to the s-vertex).
    """
    if k == 0:
        return "f", 5 * l + j
    if k == N_DEG:
        return "u", 18
    if i == 0:
        return "u", 3 * l + (k - 1)
    if j == 0:  # b^(l)_{i,0,k} = b^(l-1)_{0,i,k}  (23)
        return "u", 3 * ((l - 1) % 3) + (k - 1)
    q = [(2, 1, 1), (1, 2, 1), (1, 1, 2)].index((i, j, k))
    return "u", 9 + 3 * l + q


@dataclass(frozen=True)
class _Tables:
    Cu: np.ndarray  # (R, 19, 4): row, unknown, normal slot
    Cf: np.ndarray  # (R, 15, 4)
    Mu: np.ndarray  # (3, 15, 19): patch points from unknowns
    Mf: np.ndarray  # (3, 15, 15): patch points from fixed points
    H57: np.ndarray  # (57, 57) fairness Hessian (semidefinite, see tables())
    Hf: np.ndarray  # (19, 15) linear fairness term
    Hf57: np.ndarray  # (57, 45) linear fairness term on flattened coordinates
    rows_all: int
    K: np.ndarray  # (12, R*57): normals -> constraint matrix in one GEMM
    Cf2: np.ndarray  # (R, 15*4)
    gather: np.ndarray  # (3, 15) index of each sub-patch point in [unknowns, fixed]


def _normal_slot(l: int, which: int) -> int:
    """Normal slot of n_which (1, 2, 3) of patch l in [m0, m1, m2, c]."""
    return [(l + 1) % 3, (l + 2) % 3, 3][which - 1]


@cache
def tables() -> _Tables:
    """Static coefficient tensors of the LN conditions (9) and the fairness (33)."""
    n = N_DEG
    rows_u, rows_f = [], []
    for l in range(3):
        for i, j, k in tri_indices(n):
            for direction in (1, 2):
                cu = np.zeros((N_UNK, 4))
                cf = np.zeros((N_FIX, 4))

                def add(a, b, c, coef, slot, l=l, cu=cu, cf=cf):
                    kind, s = point_slot(l, a, b, c)
                    (cu if kind == "u" else cf)[s, slot] += coef

                # sum over the three terms of (9): factor * n_w · Δ_dir b_{shifted}
                for w, (a, b, c), fac in (
                    (1, (i - 1, j, k), i),
                    (2, (i, j - 1, k), j),
                    (3, (i, j, k - 1), k),
                ):
                    if fac == 0 or min(a, b, c) < 0:
                        continue
                    slot = _normal_slot(l, w)
                    if direction == 1:  # Δ1 b = b_{a,b,c+1} - b_{a,b+1,c}
                        add(a, b, c + 1, fac, slot)
                        add(a, b + 1, c, -fac, slot)
                    else:  # Δ2 b = b_{a+1,b,c} - b_{a,b,c+1}
                        add(a + 1, b, c, fac, slot)
                        add(a, b, c + 1, -fac, slot)
                rows_u.append(cu)
                rows_f.append(cf)
    Cu, Cf = np.array(rows_u), np.array(rows_f)
    rows_all = len(Cu)
    # Drop rows without unknowns (satisfied by the edge cubics) and duplicate rows
    # (inner-edge conditions seen from both neighbouring sub-patches).
    keep = np.abs(Cu).sum(axis=(1, 2)) > 0
    Cu, Cf = Cu[keep], Cf[keep]
    # Rows whose unknown parts agree up to a factor state the same condition: their
    # fixed parts agree too because the edge cubics satisfy (26) (checked by the residual).
    flat = Cu.reshape(len(Cu), -1)
    first = np.argmax(np.abs(flat) > 0, axis=1)
    flat = flat / flat[np.arange(len(flat)), first][:, None]  # rows equal up to a factor
    _, uniq = np.unique(np.round(flat, 12), axis=0, return_index=True)
    uniq = np.sort(uniq)
    Cu, Cf = Cu[uniq], Cf[uniq]

    Mu = np.zeros((3, N_CP, N_UNK))
    Mf = np.zeros((3, N_CP, N_FIX))
    for l in range(3):
        for m, (i, j, k) in enumerate(tri_indices(n)):
            kind, s = point_slot(l, i, j, k)
            (Mu if kind == "u" else Mf)[l, m, s] = 1.0
    # Fairness (33): sum over sub-patches of |Δ_l² b_ijk|², l = 1, 2, 3 (the text repeats Δ2).
    D4 = derivative_matrices(4)
    D3 = derivative_matrices(3)
    H = np.zeros((N_UNK, N_UNK))
    Hf = np.zeros((N_UNK, N_FIX))
    for l in range(3):
        for d in range(3):
            S2 = D3[d] @ D4[d]
            Au, Af = S2 @ Mu[l], S2 @ Mf[l]
            H += Au.T @ Au
            Hf += Au.T @ Af
    scale = np.abs(H).max()
    H /= scale
    Hf /= scale
    # H is only semidefinite (the piecewise-linear "hat" at the centre has no second
    # differences); the constrained minimum is unique all the same because the hat
    # violates the LN conditions, which is what solve_elements relies on.
    rows = _row_choice(Cu)
    order = np.concatenate([rows, np.setdiff1d(np.arange(len(Cu)), rows)])
    Cu, Cf = Cu[order], Cf[order]  # solving rows first
    # K[(s, d'), (r, u, d)] = Cu[r, u, s] δ(d, d'): A_flat = N_flat @ K
    K = np.einsum("rus,de->sdrue", Cu, np.eye(3)).reshape(12, -1)
    gather = np.argmax(np.concatenate([Mu, Mf], axis=2), axis=2)  # (3, 15) point source
    out = _Tables(
        Cu, Cf, Mu, Mf, np.kron(H, np.eye(3)), Hf, np.kron(Hf, np.eye(3)), rows_all,
        K, Cf.reshape(len(Cf), -1), gather,
    )
    for a in (out.Cu, out.Cf, out.Mu, out.Mf, out.H57, out.Hf, out.K, out.gather):
        a.setflags(write=False)
    return out


def _row_choice(Cu: np.ndarray) -> np.ndarray:
    """54 of the distinct LN rows that determine all unknowns but the centre.

    The 60 distinct rows have rank 54 (6 identities among them hold for every element
    whose centre normal is an affine combination of the vertex normals), and so do the
    columns of the 18 non-centre points.  The rows are picked once by pivoted QR on a
    fixed generic element (sphere data); the choice is rotation invariant (each row is a
    scalar condition), and measured on random elements it is as well conditioned as the
    full row set.  solve_elements checks the 6 other rows on every element.
    """
    import scipy.linalg

    rng = np.random.default_rng(12345)
    c0 = np.array([0.2, -0.3, 1.0])
    m = c0 / np.linalg.norm(c0) + 0.3 * rng.normal(size=(3, 3))
    m /= np.linalg.norm(m, axis=1, keepdims=True)
    normals4 = np.concatenate([m, m.mean(axis=0, keepdims=True)])
    B = np.einsum("rus,sd->rud", Cu, normals4)[:, :18, :].reshape(len(Cu), 54)
    piv = scipy.linalg.qr(B.T, pivoting=True)[2][:54]
    return np.sort(piv)


def outer_fixed_points(edge_quartics: np.ndarray) -> np.ndarray:
    """(T, 15, 3) fixed slots from the three outer edges per element.

    Args:
        edge_quartics: (T, 3, 5, 3) degree-4 poles of the outer edge of sub-patch l,
            oriented from its r-vertex v[(l+1)%3] to its s-vertex v[(l+2)%3].
    """
    return edge_quartics.reshape(len(edge_quartics), N_FIX, 3)


def solve_elements(fixed: np.ndarray, normals4: np.ndarray):
    """Solve the LN macro elements for all triangles at once.

    With the centre point C held as a parameter, the 54 other unknowns are determined by
    54 of the LN conditions (9) (a static choice of rows, see :func:`tables`); the
    solution is affine in C, x = x0 + Z C, and C minimises the fairness (33) over the
    3-parameter family (a 3 × 3 system).  The 6 remaining LN rows are then checked: for
    consistent data their residual is round-off.

    Args:
        fixed: (T, 15, 3) outer boundary control points (see :func:`outer_fixed_points`).
        normals4: (T, 4, 3) normals [m0, m1, m2, c] of the element; c must be an affine
            combination of m0, m1, m2 for the 3-parameter family to exist.

    Returns:
        patches: (T, 3, 15, 3) control points of the three quartic sub-patches.
        residual: (T,) max |LN condition (9)| over all rows, relative to the element
            size and normal length (~1e-15 when the element is well defined).
    """
    T = len(fixed)
    patches = np.empty((T, 3, N_CP, 3))
    resid = np.empty(T)
    with _one_blas_thread():
        for a in range(0, T, CHUNK):
            sl = slice(a, min(a + CHUNK, T))
            patches[sl], resid[sl] = _solve_chunk(fixed[sl], normals4[sl])
    return patches, resid


CHUNK = 256  # elements per batch: keeps the working set in cache (measured best)


def _solve_chunk(fixed: np.ndarray, normals4: np.ndarray):
    tb = tables()
    T = len(fixed)
    R = len(tb.Cu)
    origin = fixed.mean(axis=1, keepdims=True)  # solve in centred, scaled coordinates
    size = np.linalg.norm(fixed.max(axis=1) - fixed.min(axis=1), axis=1)
    scale = np.maximum(size, 1e-300)[:, None, None]
    f = (fixed - origin) / scale
    # A[t, r, (u, d)] = sum_s Cu[r, u, s] N[t, s, d]: one GEMM for all elements; the
    # rows are stored with the 54 solving rows first (tables()).
    A = (normals4.reshape(T, 12) @ tb.K).reshape(T, R, 3 * N_UNK)
    # b[t, r] = -sum_{f, s} Cf[r, f, s] N[t, s, :]·F[t, f, :]
    NF = np.einsum("tsd,tfd->tfs", normals4, f).reshape(T, -1)  # (T, 15*4)
    b = -NF @ tb.Cf2.T  # (T, R)
    Bsel = A[:, :54, :54]
    rhs = np.concatenate([b[:, :54, None], A[:, :54, 54:]], axis=2)
    sol = _solve_or_nan(Bsel, rhs)
    # x(C) = x0 + Z C over all 19 unknown points (57 scalars); minimise (33) over C
    x0 = np.zeros((T, 57))
    x0[:, :54] = sol[:, :, 0]
    Z = np.zeros((T, 57, 3))
    Z[:, :54] = -sol[:, :, 1:]
    Z[:, 54:] = np.eye(3)
    h = (f.reshape(T, -1) @ tb.Hf57.T)  # (T, 57) linear fairness term
    HZ = np.tensordot(Z, tb.H57, axes=([1], [1]))  # (T, 3, 57) = (H Z)ᵀ
    ZHZ = np.einsum("tki,tij->tkj", HZ, Z)
    g = np.einsum("tki,ti->tk", HZ, x0) + np.einsum("tik,ti->tk", Z, h)
    C = _solve_or_nan(ZHZ, -g[..., None])[..., 0]
    x = x0 + np.einsum("tij,tj->ti", Z, C)
    res = np.abs(np.einsum("trk,tk->tr", A, x) - b).max(axis=1)
    pts = np.concatenate([x.reshape(T, N_UNK, 3), f], axis=1) * scale + origin
    patches = pts[:, tb.gather]  # (T, 3, 15, 3)
    nlen = np.linalg.norm(normals4, axis=2).max(axis=1)
    res = np.where(np.isfinite(res), res, np.inf)
    return patches, res / np.maximum(nlen, 1e-300)


def _solve_or_nan(M: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Batched solve; elements whose matrix is singular get NaN instead of an exception."""
    try:
        return np.linalg.solve(M, rhs)
    except np.linalg.LinAlgError:
        out = np.full(rhs.shape, np.nan)
        for t in range(len(M)):  # rare: degenerate data somewhere in the batch
            try:
                out[t] = np.linalg.solve(M[t], rhs[t])
            except np.linalg.LinAlgError:
                pass
        return out


_CONTROLLER: list = []  # threadpoolctl's controller, made once (scanning the loaded
# libraries costs 0.2-2 ms, more than a small batch's solve)


def _one_blas_thread():
    """Limit BLAS threads around small batched solves (they are 20-60× slower threaded)."""
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency (not in FreeCAD)
        import contextlib

        return contextlib.nullcontext()
    if not _CONTROLLER:
        _CONTROLLER.append(ThreadpoolController())
    return _CONTROLLER[0].limit(limits=1, user_api="blas")


def elevate_edges(cubics: np.ndarray) -> np.ndarray:
    """Degree-elevate cubic edge curves (..., 4, 3) to quartics (..., 5, 3)."""
    return elevate_curve(cubics)


def centre_index() -> int:
    """Position of the centre control point b_{0,0,4} in every sub-patch."""
    return idx(N_DEG, 0, 0, N_DEG)
