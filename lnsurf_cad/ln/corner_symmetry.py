"""End tangents of the LN edge cubics chosen so that the macro elements' corners are
symmetric (``docs/real-meshes.md``, "Why LN elements still fold").

At a vertex v (normal m_v) of an element with outer edge tangents x_a, x_b (towards its
other corners a, b) and normal differences N_a = m_a − m_v, N_b = m_b − m_v, the LN
conditions (9) fix the inner-edge tangent x_w = β_a x_a + β_b x_b from the centre normal
weights α (N_w = α_a N_a + α_b N_b):  Sᵀβ = Sα with S = (x_i·N_j).  The corner is regular
iff β > 0.  If S is symmetric, β = α: the corner behaves like a Clough–Tocher corner and
the centre normal inside the triangle of normals makes it regular.  The asymmetry
a = x_a·N_b − x_b·N_a is a discretisation error (O(h³) against det S = O(h⁴K)), so on
sampled data it folds corners far from parabolic points already.

The LN cubic (26)–(27) of an edge v₁v₂ has one free parameter at each end: its inner
control point p₁ can move along w = m₁ × m₂ (and p₂ independently along the same line)
without breaking any of the four conditions (26) — (m₁·w = 0, (m₂ − 2m₁)·w = 0,
−2m₂·w = 0).  Moving p₁ by s·w changes x_a by 3s·w and the asymmetry of the two corners
at v on either side of that edge by 3s·(w·N_b) (= 3s·det(m_v, m_a, m_b)).  Every corner of
an element that can be LN gives one linear equation in the two end parameters of its
edges; around an interior vertex of valence k they form a cyclic k × k system, solvable
for odd k and, for even k, only when the alternating sum of its right-hand sides vanishes
(the even-point compatibility of Peters' LINNOR in another guise).  So the ends are
chosen by one sparse least-squares problem over the whole mesh,

    min Σ_corners (a_c + Σ ∂a_c/∂s · s)² / σ_c²  +  μ Σ_ends (3|w| s / |x⁰|)²,

σ_c = |x_a||N_b| + |x_b||N_a| making the equations scale free (solved directly through
its sparse normal equations), with each end's relative
tangent change then clipped to ``MAX_CHANGE``.  The curves stay LN edges for the same
normals, so both neighbouring elements (LN or fallback) still meet G¹ (Proposition 8).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spl

MU = 1e-2  # weight of the relative tangent change against the corner asymmetry
MAX_CHANGE = 0.5  # largest relative change |δx| / |x| of an end tangent


def corner_equations(V, faces, face_edges, edges, cubics, corner_m, elements):
    """Sparse rows of the corner asymmetries of ``elements`` in the end parameters.

    Args:
        V: (n, 3) vertices; faces, face_edges: (T, 3); edges: (E, 2).
        cubics: (E, 4, 3) LN edge cubics; corner_m: (t, 3, 3) scaled corner normals of
            ``elements``.
        elements: (t,) the elements whose corners are counted.

    Returns:
        A (3t, 2E) sparse matrix, b (3t,) so that the scaled asymmetries are A s − b,
        with s[2e + end] the parameter of end ``end`` of edge e.
    """
    F = faces[elements]
    FE = face_edges[elements]
    t = len(elements)
    rows, cols, vals, rhs = [], [], [], []
    for k in range(3):
        v = F[:, k]
        e_a, e_b = FE[:, (k + 2) % 3], FE[:, (k + 1) % 3]  # edges v→a, v→b
        m_v, m_a, m_b = corner_m[:, k], corner_m[:, (k + 1) % 3], corner_m[:, (k + 2) % 3]
        x_a, u_a = _near_tangent(V, edges, cubics, e_a, v)
        x_b, u_b = _near_tangent(V, edges, cubics, e_b, v)
        N_a, N_b = m_a - m_v, m_b - m_v
        asym = _dot(x_a, N_b) - _dot(x_b, N_a)
        sigma = (np.linalg.norm(x_a, axis=1) * np.linalg.norm(N_b, axis=1)
                 + np.linalg.norm(x_b, axis=1) * np.linalg.norm(N_a, axis=1))
        sigma = np.maximum(sigma, 1e-300)
        c_a = 3 * _dot(np.cross(m_v, m_a), N_b) / sigma  # ∂asym/∂s_a (w ⟂ m_v, m_a)
        c_b = -3 * _dot(np.cross(m_v, m_b), N_a) / sigma
        r = k * t + np.arange(t)
        rows += [r, r]
        cols += [u_a, u_b]
        vals += [c_a, c_b]
        rhs.append(-asym / sigma)
    A = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(3 * t, 2 * len(edges)))
    return A, np.concatenate(rhs)


def symmetric_cubics(V, faces, face_edges, edges, cubics, end_m, corner_m, elements,
                     movable, mu: float = MU, max_change: float = MAX_CHANGE):
    """LN edge cubics with their end tangents moved to make the corners of ``elements``
    as symmetric as the mesh allows (module docstring).

    Args:
        end_m: ((E, 3), (E, 3)) scaled normals at the two ends of every edge.
        movable: (E, 2) edge ends that may move (ends of usable LN edges).

    Returns:
        (E, 4, 3) cubics, and the mean scaled asymmetry before and after.
    """
    E = len(edges)
    if len(elements) == 0 or not np.any(movable):
        return cubics, 0.0, 0.0
    A, b = corner_equations(V, faces, face_edges, edges, cubics, corner_m, elements)
    m1, m2 = end_m
    w = np.cross(m1, m2)  # end 0: m₁ × m₂; end 1 moves along −w = m₂ × m₁ (same line)
    x0 = 3 * (cubics[:, 1] - cubics[:, 0])
    x1 = 3 * (cubics[:, 2] - cubics[:, 3])
    wn = 3 * np.linalg.norm(w, axis=1)
    reg = np.stack([wn / np.maximum(np.linalg.norm(x0, axis=1), 1e-300),
                    wn / np.maximum(np.linalg.norm(x1, axis=1), 1e-300)], axis=1).ravel()
    free = np.asarray(movable, bool).ravel() & (reg > 0) & np.isfinite(reg)
    cols = np.nonzero(free)[0]
    Af = A[:, cols].tocsc()
    # normal equations (AᵀA + μR²) s = Aᵀb: sparse SPD (every corner couples two ends,
    # the penalty makes it definite), one direct solve (lsqr needed ~20 s on bunny_ipc)
    N = (Af.T @ Af + sp.diags(mu * reg[cols] ** 2)).tocsc()
    s_f = spl.spsolve(N, Af.T @ b)
    rel = np.abs(s_f) * reg[cols]
    s_f = np.where(rel > max_change, s_f * max_change / np.maximum(rel, 1e-300), s_f)
    s = np.zeros(2 * E)
    s[cols] = s_f
    out = cubics.copy()
    out[:, 1] += s[0::2, None] * w
    out[:, 2] -= s[1::2, None] * w
    before = float(np.abs(b).mean())
    after = float(np.abs(A @ s - b).mean())
    return out, before, after


def _near_tangent(V, edges, cubics, e, v):
    """End tangent x = y'(at v) of edges e pointing away from v, and its end slot."""
    at0 = edges[e, 0] == v
    p = np.where(at0[:, None], cubics[e, 1], cubics[e, 2])
    return 3 * (p - V[v]), 2 * e + (~at0)


def _dot(a, b):
    return np.einsum("td,td->t", a, b)
