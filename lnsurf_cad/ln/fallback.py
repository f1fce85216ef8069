"""Fallback macro elements: G¹ quartic Clough–Tocher elements without the interior LN
conditions, for triangles where no regular LN element exists.

Jüttler–Sampoli's element (Sections 4.1–4.3) satisfies the LN conditions (9) everywhere
in its three sub-patches.  On real data that is often impossible (``real-mesh-folds.md``:
the inner-edge tangent at a mesh vertex is fixed by the compatibility (11) and falls
outside the corner).  The fallback element keeps what makes the spline G¹ and drops the
rest:

* the outer boundary is the shared edge curve (cubic, degree-elevated to 4), and along it
  the cross-boundary derivative is perpendicular to the edge's **shared normal field**
  n(u) — the linear field (1-u)·m_r + u·m_s of an LN edge (so the element is G¹ to an LN
  neighbour exactly, Proposition 8), or the cubic field of a non-LN edge
  (:mod:`lnsurf_cad.ln.edges`);
* inside, the three quartic sub-patches are **C¹ in the element's barycentric domain**
  (the classic Clough–Tocher conditions, split point = centroid), hence G¹ across the
  inner edges without any prescribed normal there.  That removes the corner
  compatibility (11) of LN elements: the inner-edge tangent at a vertex is the sum of
  the two outer tangents, which lies inside the corner whenever the corner is convex.

Construction (one sub-patch l has corners r = v[(l+1)%3], s = v[(l+2)%3], t = centre, as
in :mod:`lnsurf_cad.ln.macro`; its cross-boundary ribbon along the outer edge is
d(u) = Σ_{i+j=3} (b_{i,j,1} − b_{i+1,j,0}) B³_{ij}(u), the derivative towards the centre):

1. C¹ at each mesh vertex v (the CT condition with the centroid, barycentric (−1, −1, 3)):
   the first inner-edge point is b = (v + q_a + q_b)/3, q_a, q_b the quartic edge points
   next to v.  This fixes the ribbon's end coefficients d₀ and d₃.
2. The ribbon's middle coefficients d₁, d₂ (the twists) are the least-norm change of the
   linear interpolation (2d₀ + d₃)/3, (d₀ + 2d₃)/3 that makes d(u)·n(u) ≡ 0 (3 conditions
   for a linear field, 5 for a cubic one; the end conditions hold by step 1).
3. C¹ across the inner edge between sub-patches l and l+1,
   b^(l)_{1,j,k} = −b^(l+1)_{j+1,0,k} − b^(l+1)_{j,1,k} + 3 b^(l+1)_{j,0,k+1} (j + k = 3):
   (j, k) = (2, 1) gives the second inner-edge point, (1, 2) the interior points b_{112}
   from the third inner-edge points, (0, 3) the centre as the mean of those.
4. The three third inner-edge points (9 scalars) minimise the fairness functional (33).
   All of steps 3–4 is affine with constant matrices, the same for every element.

The element interpolates the vertices with their normals and is G¹ everywhere; it is not
an LN element, so its offset is not rational (``lnsurf_cad.ln.offset_approx``).  Its
regularity is certified like the LN elements', with J = (x₁ × x₂)·N where N is a linear
reference field (the sub-patch's corner normals): J > 0 everywhere proves the patch
regular and oriented like the data.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from ..bernstein import derivative_matrices, idx, tri_indices
from . import regularity as rg
from .macro import N_FIX, N_UNK, point_slot, tables

_B3 = np.array([1.0, 3.0, 3.0, 1.0])
_B6 = np.array([1.0, 6.0, 15.0, 20.0, 15.0, 6.0, 1.0])


def _fix(l: int, i: int, j: int) -> int:
    """Fixed slot of b^(l)_{i,j,0} (outer edge of sub-patch l)."""
    kind, s = point_slot(l, i, j, 0)
    assert kind == "f"
    return s


def _unk(l: int, i: int, j: int, k: int) -> int:
    kind, s = point_slot(l, i, j, k)
    assert kind == "u"
    return s


@cache
def _fairness_matrices():
    """H (19, 19) and Hf (19, 15): fairness (33) = Σ |S₂ P|² in the unknown slots."""
    tb = tables()
    D4 = derivative_matrices(4)
    D3 = derivative_matrices(3)
    H = np.zeros((N_UNK, N_UNK))
    Hf = np.zeros((N_UNK, N_FIX))
    for l in range(3):
        for d in range(3):
            S2 = D3[d] @ D4[d]
            Au, Af = S2 @ tb.Mu[l], S2 @ tb.Mf[l]
            H += Au.T @ Au
            Hf += Au.T @ Af
    return H, Hf


@cache
def _affine_map():
    """Unknowns U (19 slots) = K0 @ [W (19 slots, partially filled), F (3)] ...

    Returns (Lw, Lf): U = Lw @ W + Lf @ F where W holds the already known slots (first
    inner-edge points, twists, second inner-edge points) and F the three free third
    inner-edge points; the other slots (interior b_112, centre) follow from the C¹
    conditions (1, 2) and (0, 3).
    """
    Lw = np.eye(N_UNK)
    Lf = np.zeros((N_UNK, 3))
    for l in range(3):
        s3 = _unk(l, 0, 1, 3)  # third inner-edge point of the r=0 edge of patch l
        Lw[s3, s3] = 0.0
        Lf[s3, l] = 1.0
    # interior b_112: x_l = (s_l - s_{l+1} + s_{l+2}) / 2, s_l = 3 F_l - b^(l)_022
    for l in range(3):
        x = _unk(l, 1, 1, 2)
        Lw[x, x] = 0.0
        for m, sign in ((l, 1.0), ((l + 1) % 3, -1.0), ((l + 2) % 3, 1.0)):
            Lf[x, m] += 1.5 * sign
            Lw[x, _unk(m, 0, 2, 2)] += -0.5 * sign
    c = _unk(0, 0, 0, 4)
    Lw[c, c] = 0.0
    Lf[c, :] = 1.0 / 3.0
    return Lw, Lf


def _ribbon_system(d0, d3, n):
    """The G¹ conditions d(u)·n(u) ≡ 0 on x = (d₁, d₂): rows k = 1..5 of the degree-6
    product, A (P, 5, 6) x = b (P, 5), scaled by |n|."""
    P = len(d0)
    A = np.zeros((P, 5, 6))
    b = np.zeros((P, 5))
    d = [d0, None, None, d3]
    for k in range(1, 6):
        for i in range(4):
            j = k - i
            if not 0 <= j <= 3:
                continue
            c = _B3[i] * _B3[j] / _B6[k]
            if i in (1, 2):
                A[:, k - 1, 3 * (i - 1) : 3 * i] += c * n[:, j]
            else:
                b[:, k - 1] -= c * np.einsum("pd,pd->p", d[i], n[:, j])
    scale = np.linalg.norm(n, axis=2).max(axis=1)[:, None]
    return A / np.maximum(scale, 1e-300)[:, :, None], b / np.maximum(scale, 1e-300)


def _ribbon_twists(d0, d3, n):
    """Middle ribbon coefficients d₁, d₂ (least-norm change of the linear interpolation)
    with d(u)·n(u) ≡ 0.

    Args:
        d0, d3: (P, 3) end coefficients; n: (P, 4, 3) the edge normal field as a cubic.

    Returns:
        (P, 2, 3) d₁, d₂ and (P,) the residual of the conditions relative to |d|·|n|.

    The five conditions have rank 3 for a linear field (elevated to a cubic) and 5 for a
    cubic one; the least-norm step x₀ − Aᵀ(AAᵀ)⁺(Ax₀ − b) is taken on an orthonormal
    basis of the rows (a batched QR), which is exact in both cases.
    """
    P = len(d0)
    As, bs = _ribbon_system(d0, d3, n)
    x0 = np.concatenate([(2 * d0 + d3) / 3, (d0 + 2 * d3) / 3], axis=1)
    r = np.einsum("pki,pi->pk", As, x0) - bs
    # rows of A: Q R = Aᵀ (6 × 5); the rank is read off R's diagonal
    Q, Rm = np.linalg.qr(np.transpose(As, (0, 2, 1)))  # Q (P, 6, 5), Rm (P, 5, 5)
    diag = np.abs(np.diagonal(Rm, axis1=1, axis2=2))
    keep = diag > 1e-10 * np.maximum(diag.max(axis=1, keepdims=True), 1e-300)
    # solve Rmᵀ y = r on the kept rows (triangular, batched by masking the dropped ones)
    Rk = np.where(keep[:, :, None] & keep[:, None, :], Rm, np.eye(5))
    rk = np.where(keep, r, 0.0)
    y = np.linalg.solve(np.transpose(Rk, (0, 2, 1)), rk[..., None])[..., 0]
    y = np.where(keep, y, 0.0)
    x = x0 - np.einsum("pik,pk->pi", Q, y)
    res = np.abs(np.einsum("pki,pi->pk", As, x) - bs).max(axis=1)
    size = np.linalg.norm(np.concatenate([d0, d3], axis=1), axis=1)
    return x.reshape(P, 2, 3), res / np.maximum(size, 1e-300)


def build_fallback(fixed: np.ndarray, edge_normals: np.ndarray, corner_normals: np.ndarray):
    """Fallback elements for a batch of triangles.

    Args:
        fixed: (T, 15, 3) outer boundary control points (:func:`macro.outer_fixed_points`
            layout: fixed slot 5·l + j holds b^(l)_{4-j,j,0}).
        edge_normals: (T, 3, 4, 3) the shared normal field along the outer edge of each
            sub-patch, as a cubic in the edge parameter running from the sub-patch's
            r-vertex to its s-vertex.
        corner_normals: (T, 3, 3) the normals at the element's corners (orientation of
            the reference field of the certificate).

    Returns:
        patches (T, 3, 15, 3), reference normals (T, 3, 3, 3) of each sub-patch (corner
        r, corner s, centre), and the (T,) relative residual of the G¹ conditions.
    """
    W, resid = first_rows(fixed, edge_normals)
    patches = complete(W, fixed)
    return patches, reference_normals(patches, corner_normals), resid


def first_rows(fixed: np.ndarray, edge_normals: np.ndarray):
    """Steps 1–2: the unknown slots of the first inner rows (inner-edge points next to the
    vertices and the twists), (T, 19, 3) with the other slots zero, and the residual."""
    T = len(fixed)
    W = np.zeros((T, N_UNK, 3))
    for l in range(3):
        v = fixed[:, _fix(l, 0, 4)]
        qa = fixed[:, _fix(l, 1, 3)]
        qb = fixed[:, _fix((l + 1) % 3, 3, 1)]
        W[:, _unk(l, 0, 3, 1)] = (v + qa + qb) / 3.0
    resid = np.zeros(T)
    for l in range(3):
        d0, d3 = ribbon_ends(W, fixed, l)
        tw, res = _ribbon_twists(d0, d3, edge_normals[:, l])
        set_twists(W, fixed, l, tw)
        resid = np.maximum(resid, res)
    return W, resid


def ribbon_ends(W, fixed, l):
    """(d₀, d₃) of the ribbon of sub-patch l (fixed by the C¹ vertex condition)."""
    b301 = W[:, _unk((l - 1) % 3, 0, 3, 1)]  # = b^(l)_{3,0,1}
    d0 = b301 - fixed[:, _fix(l, 4, 0)]
    d3 = W[:, _unk(l, 0, 3, 1)] - fixed[:, _fix(l, 1, 3)]
    return d0, d3


def set_twists(W, fixed, l, tw):
    """Twists b_211, b_121 of sub-patch l from the ribbon coefficients d₁, d₂ (P, 2, 3)."""
    W[:, _unk(l, 2, 1, 1)] = fixed[:, _fix(l, 3, 1)] + tw[:, 0]
    W[:, _unk(l, 1, 2, 1)] = fixed[:, _fix(l, 2, 2)] + tw[:, 1]


def twists(W, fixed, l):
    """(P, 2, 3) ribbon coefficients d₁, d₂ of sub-patch l."""
    return np.stack([W[:, _unk(l, 2, 1, 1)] - fixed[:, _fix(l, 3, 1)],
                     W[:, _unk(l, 1, 2, 1)] - fixed[:, _fix(l, 2, 2)]], axis=1)


def complete(W: np.ndarray, fixed: np.ndarray, centred: np.ndarray | None = None) -> np.ndarray:
    """Steps 3–4: the rest of the element from its first rows; (T, 3, 15, 3) patches.

    ``centred`` (T,) bool selects elements whose three free points are not chosen by the
    fairness (33) but put halfway between the second inner-edge points and their centroid
    (F_l = (b_l + b̄)/2, so the centre is b̄): the centre then turns like the boundary,
    which keeps thin elements from folding there (the fair choice can turn it over).
    """
    tb = tables()
    W = W.copy()
    for l in range(3):
        W[:, _unk(l, 0, 2, 2)] = (
            W[:, _unk(l, 1, 2, 1)] + W[:, _unk(l, 0, 3, 1)] + W[:, _unk((l + 1) % 3, 2, 1, 1)]
        ) / 3.0
    Lw, Lf = _affine_map()
    H, Hf = _fairness_matrices()
    U0 = np.einsum("ij,tjd->tid", Lw, W)
    A = Lf.T @ H @ Lf  # (3, 3), constant
    g = np.einsum("ij,tjd->tid", Lf.T @ H, U0) + np.einsum("ij,tjd->tid", Lf.T @ Hf, fixed)
    F = -np.einsum("ij,tjd->tid", np.linalg.inv(A), g)
    if centred is not None and centred.any():
        b2 = np.stack([W[centred, _unk(l, 0, 2, 2)] for l in range(3)], axis=1)
        F[centred] = 0.5 * (b2 + b2.mean(axis=1, keepdims=True))
    U = U0 + np.einsum("ij,tjd->tid", Lf, F)
    return np.concatenate([U, fixed], axis=1)[:, tb.gather]  # (T, 3, 15, 3)


def reference_normals(patches: np.ndarray, corner_normals: np.ndarray) -> np.ndarray:
    """(T, 3, 3, 3): per sub-patch the reference normals (corner r, corner s, centre) of
    the linear field used by the certificate; the centre normal is the patches' own
    normal there, oriented like the mean corner normal."""
    c = idx(4, 0, 0, 4)
    Z = patches[:, 0, c]
    e0 = patches[:, 0, idx(4, 0, 1, 3)] - Z
    e1 = patches[:, 1, idx(4, 0, 1, 3)] - Z
    nz = np.cross(e0, e1)
    mean = corner_normals.sum(axis=1)
    nz *= np.sign(np.einsum("td,td->t", nz, mean))[:, None]
    nz /= np.maximum(np.linalg.norm(nz, axis=1, keepdims=True), 1e-300)
    cn = corner_normals / np.linalg.norm(corner_normals, axis=2, keepdims=True)
    order = np.array([[1, 2], [2, 0], [0, 1]])
    ref = np.empty(patches.shape[:2] + (3, 3))
    ref[:, :, 0] = cn[:, order[:, 0]]
    ref[:, :, 1] = cn[:, order[:, 1]]
    ref[:, :, 2] = nz[:, None]
    return ref


def certify_fallback(patches: np.ndarray, ref: np.ndarray):
    """Bernstein certificate of J = (x₁ × x₂)·N_ref: (T, 3) sub-patch status and min J."""
    J = rg.jacobian_coefficients(patches, ref).reshape(-1, 36)
    finite = np.isfinite(J).all(axis=1)
    scale = np.abs(np.nan_to_num(J)).max(axis=1)
    scale = np.maximum(scale, 1e-300)
    status = np.full(len(J), rg.FOLDED)
    jmin = np.full(len(J), -np.inf)
    if finite.any():
        status[finite], jmin[finite] = rg.certify(J[finite], scale[finite])
    T = len(patches)
    return status.reshape(T, 3), jmin.reshape(T, 3)


EDGE_ROW = np.array([m for m, (i, j, k) in enumerate(tri_indices(rg.DEG_J)) if k == 0])


def repair_ribbons(W, fixed, edge_normals, corner_normals, elements: np.ndarray) -> int:
    """Re-choose the twists of folded sub-patch edges: the ribbon coefficients d₁, d₂ that
    maximise the smallest Bernstein coefficient of J along the outer edge (which depends
    only on the boundary and the first row, linearly on d₁, d₂), subject to the G¹
    conditions d(u)·n(u) ≡ 0, within a box of |d₀| + |d₃| around the least-norm choice.
    A small LP per edge (scipy's HiGHS); W is edited in place for ``elements``.

    Returns the number of sub-patch edges changed.
    """
    from scipy.optimize import linprog

    if len(elements) == 0:
        return 0
    sub_W, sub_f = W[elements], fixed[elements]
    cn = corner_normals[elements]

    def edge_rows(Wx):
        p = complete(Wx, sub_f)
        return rg.jacobian_coefficients(p, reference_normals(p, cn))[..., EDGE_ROW]

    base = edge_rows(sub_W)  # (k, 3, 8)
    changed = 0
    for l in range(3):
        bad = np.nonzero((base[:, l] <= 0).any(axis=1))[0]
        if len(bad) == 0:
            continue
        x0 = twists(sub_W, sub_f, l).reshape(-1, 6)
        C = np.empty((len(sub_W), 8, 6))
        for q in range(6):
            Wq = sub_W.copy()
            dx = np.zeros((len(sub_W), 6))
            h = np.maximum(np.abs(x0).max(axis=1), 1e-300)
            dx[:, q] = h
            set_twists(Wq, sub_f, l, (x0 + dx).reshape(-1, 2, 3))
            C[:, :, q] = (edge_rows(Wq)[:, l] - base[:, l]) / h[:, None]
        d0, d3 = ribbon_ends(sub_W, sub_f, l)
        A, b = _ribbon_system(d0, d3, edge_normals[elements, l])
        R = np.linalg.norm(d0, axis=1) + np.linalg.norm(d3, axis=1)
        for i in bad.tolist():
            s = max(np.abs(base[i, l]).max(), 1e-300)
            # variables (x - x0) in [-R, R]^6 and t <= 1; maximise t
            A_ub = np.hstack([-C[i] / s, np.ones((8, 1))])
            b_ub = base[i, l] / s
            A_eq = np.hstack([A[i], np.zeros((5, 1))])
            b_eq = b[i] - A[i] @ x0[i]
            res = linprog(np.r_[np.zeros(6), -1.0], A_ub=A_ub, b_ub=b_ub, A_eq=A_eq,
                          b_eq=b_eq, bounds=[(-R[i], R[i])] * 6 + [(None, 1.0)],
                          method="highs")
            if res.status == 0 and -res.fun > 0:
                sub = sub_W[i : i + 1]
                set_twists(sub, sub_f[i : i + 1], l, (x0[i] + res.x[:6]).reshape(1, 2, 3))
                changed += 1
    W[elements] = sub_W
    return changed
