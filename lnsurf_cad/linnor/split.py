"""Split facets: LINNOR exactly G¹ where the tangent system (4) is inconsistent.

Peters (Sec. 1, Thm 4.2) keeps one patch per facet; at an *even* point (even valence,
the common case: 6 in triangle meshes, 4 in quad meshes) the constraints (4) then have a
solution only if the data satisfy S^k = 0, which sampled data do not.  This module
removes the obstruction by splitting facets, keeping cubic pieces and the same linearly
varying boundary normals, so that split and plain facets meet G¹ along every mesh edge.

Where the obstruction comes from.  The compatibility rows (C) of (4),
ω_i N_i·u_{i+1} = ω_{i+1} N_{i+1}·u_i, say that ONE twist of the patch at the corner
P serves both boundaries i and i+1 of the facet: the derivative of the G¹ condition
d(t)·n(t) = 0 at t = 0 along boundary i and along boundary i+1 share the scalar
N·x_uv(P).  Around an even point the k rows (C) form a cycle that closes only if
S^k = 0.  A facet whose corner twists are *independent* along its two sides adds no (C)
row at its corners: one such facet in the ring of P opens the cycle and (4) becomes a
path of equations, always solvable (the rows (E_u^1), (E_u^2') stay, so the boundary
cubics and their linear normals are as in the paper).

The split facet (parametric C¹ macro element, cubic pieces).  A triangle P_0 P_1 P_2 is
split at its centroid C into the Clough–Tocher pieces T_s = (P_s, P_{s+1}, C); a quad
P_0..P_3 (unit square) at its centre into the four pieces T_s = (P_s, P_{s+1}, C) of the
cross-cut split (Fraeijs de Veubeke–Sander).  Piece s, in barycentric indices
(P_s, P_{s+1}, C), has the Bézier coefficients

    b_300 = P_s,  b_210 = e_{s,s+1} = P_s + u_{s,s+1},  b_120 = e_{s+1,s},  b_030 = P_{s+1}
    b_201 = a_s,  b_111 = f_s,  b_021 = a_{s+1},  b_102 = g_s,  b_012 = g_{s+1},  b_003 = C

with, from the C¹ conditions across the inner edges (the coefficients of the two pieces
at each inner edge are related by the barycentric coordinates of the far corner):

    triangle:  a_i = P_i + (u_{i,i+1} + u_{i,i-1}) / 3,  g_i = (a_i + f_i + f_{i-1}) / 3,
               C = (g_0 + g_1 + g_2) / 3                                           (S1)
    quad:      a_i = P_i + (u_{i,i+1} + u_{i,i-1}) / 2,  g_i = (f_i + f_{i-1}) / 2,
               C = (g_0 + g_1 + g_2 + g_3) / 4   (= (g_0+g_2)/2 = (g_1+g_3)/2)       (S2)

so the facet is C¹ inside for any f_s (hence G¹ where regular), its corners are P_i with
tangent plane span(u_{i,i+1}, u_{i,i-1}) ⊥ N_i, and its sides are the boundary cubics.

G¹ with the linear boundary normal.  Along side s the cross derivative of T_s towards
C, D = ∂_C − ∂_{P_s}, is the quadratic with coefficients d_0 = a_s − P_s,
d_1 = f_s − e_{s,s+1}, d_2 = a_{s+1} − e_{s+1,s}; with n(t) = (1−t) N_s + t Ñ,
Ñ = ω_{s,s+1} N_{s+1}, the cubic D(t)·n(t) vanishes iff its two middle Bernstein
coefficients do (the end ones vanish by (E_u^1)):

    2 N_s·(f_s − e_{s,s+1}) + Ñ·(a_s − P_s) = 0
    2 Ñ·(f_s − e_{s,s+1}) + N_s·(a_{s+1} − e_{s+1,s}) = 0                           (S3)

two equations for the 3-vector f_s, solved by the correction of least norm from f*_s
(independent for every side: the two twists at a corner belong to two pieces).  For
triangles f*_s is the coefficient of the plain LINNOR patch (6) restricted to T_s, so a
split of a facet whose corners are compatible reproduces the plain patch exactly; for
quads (a bicubic is no cubic on the pieces) f*_s matches the cross derivative of the
plain bicubic (7) at the middle of the side.  (S3) needs N_s and Ñ independent,
the condition (6) and (7) already need.

Which facets.  :func:`choose_split` picks, over the vertices whose (4) is inconsistent,
few facets (a greedy cover by rounds of local maxima, triangles before quads so that
regular quad grids stay whole); a split facet also drops the (C) rows at its other
corners, which only removes equations there.
"""

from __future__ import annotations

import numpy as np

from ..bernstein import idx, subtriangle_matrix

#: positions of the named coefficients of a cubic triangle (tri_indices(3) order)
_POS = {name: idx(3, *map(int, name)) for name in
        ("300", "030", "003", "210", "120", "201", "021", "111", "102", "012")}


def _dot(a, b):
    return np.einsum("...d,...d->...", a, b)


def left_facets(topo) -> np.ndarray:
    """(2E,) facet (element id) to the left of every half-edge (-1 on the boundary):
    the facet between ring slots j and j+1 of a vertex is left_facets[ring_half[j]]."""
    out = np.full(2 * len(topo.edges), -1, dtype=np.int64)
    Q = topo.n_quads
    for E, F, base in ((topo.quad_edges, topo.quad_forward, 0),
                       (topo.tri_edges, topo.tri_forward, Q)):
        if len(E):
            h = 2 * E + (~F).astype(np.int64)
            out[h.ravel()] = base + np.repeat(np.arange(len(E)), E.shape[1])
    return out


def element_corners(topo) -> tuple[np.ndarray, np.ndarray]:
    """(F, 4) corner vertices of every element (quads, then triangles; -1 pads) and
    (F,) whether it is a triangle."""
    Q, T = topo.n_quads, topo.n_triangles
    out = np.full((Q + T, 4), -1, dtype=np.int64)
    out[:Q] = topo.quads
    out[Q:, :3] = topo.triangles
    is_tri = np.zeros(Q + T, dtype=bool)
    is_tri[Q:] = True
    return out, is_tri


def choose_split(topo, bad_vertices: np.ndarray, already: np.ndarray | None = None,
                 cover_from: np.ndarray | None = None, seed: int = 0) -> np.ndarray:
    """Elements to split so that every bad vertex has a split facet in its ring.

    Greedy cover in rounds: each facet scores the number of its still uncovered bad
    corners (triangles preferred at equal counts, then a fixed pseudo-random order); a
    facet is taken when no facet at any of its uncovered bad corners scores higher.
    The best facet of every round is always taken, so the loop ends.

    Args:
        topo: the :class:`~lnsurf_cad.linnor.topology.Topology`.
        bad_vertices: vertex ids whose tangent system needs an opened cycle.
        already: (F,) bool, elements split before (not chosen again).
        cover_from: (F,) bool, elements whose corners count as covered (facets split
            for another reason in the same round); a bad vertex that already has split
            facets and is still bad gets one more.

    Returns:
        (F,) bool mask of elements to split (``already`` included).
    """
    corners, is_tri = element_corners(topo)
    F = len(corners)
    split = np.zeros(F, dtype=bool) if already is None else already.copy()
    V = topo.n_vertices
    bad = np.zeros(V + 1, dtype=bool)  # index V: the -1 pad
    bad[np.asarray(bad_vertices, dtype=np.int64)] = True
    covered = np.zeros(V + 1, dtype=bool)
    if cover_from is not None:
        covered[corners[np.asarray(cover_from, bool)].ravel()] = True
    tie = np.random.default_rng(seed).permutation(F) / max(F, 1)
    while True:
        open_ = bad & ~covered
        open_[V] = False
        hits = open_[corners]  # (F, 4)
        score = hits.sum(axis=1).astype(float)
        cand = (score > 0) & ~split
        if not cand.any():
            return split
        key = np.where(cand, 2.0 * score + is_tri + tie, -np.inf)
        best = np.full(V + 1, -np.inf)
        np.maximum.at(best, corners.ravel(), np.repeat(key, 4))
        take = cand & np.all(~hits | (best[corners] <= key[:, None]), axis=1)
        split |= take
        covered[corners[take].ravel()] = True


def _solve_f(f_star, n_a, n_b, r_a, r_b):
    """Least-norm correction of f* (n, 3) to n_a·f = r_a, n_b·f = r_b (S3)."""
    M = np.stack([n_a, n_b], axis=1)  # (n, 2, 3)
    G = np.einsum("nid,njd->nij", M, M)
    rhs = np.stack([r_a, r_b], axis=1) - np.einsum("nid,nd->ni", M, f_star)
    det = G[:, 0, 0] * G[:, 1, 1] - G[:, 0, 1] * G[:, 1, 0]
    safe = np.where(np.abs(det) > 0, det, 1.0)
    z0 = (G[:, 1, 1] * rhs[:, 0] - G[:, 0, 1] * rhs[:, 1]) / safe
    z1 = (G[:, 0, 0] * rhs[:, 1] - G[:, 1, 0] * rhs[:, 0]) / safe
    return f_star + z0[:, None] * n_a + z1[:, None] * n_b


def split_pieces(P, Nc, u_next, u_prev, w_next, plain=None):
    """Cubic pieces of split facets (S1)-(S3).

    Args:
        P, Nc: (n, m, 3) corner points and unit normals, m = 3 (triangles) or 4 (quads).
        u_next, u_prev: (n, m, 3) tangents u_{i,i+1}, u_{i,i-1}.
        w_next: (n, m) weights ω_{i,i+1} of the sides.
        plain: (n, 10, 3) plain cubic triangles or (n, 4, 4, 3) bicubics of LINNOR:
            f* from them (else the linear cross derivative).

    Returns:
        (n, m, 10, 3) nets of the pieces (P_s, P_{s+1}, C) in tri_indices(3) order.
    """
    n, m, _ = P.shape
    alpha = 1.0 / 3.0 if m == 3 else 0.5
    nxt = (np.arange(m) + 1) % m
    prv = (np.arange(m) - 1) % m
    e_next = P + u_next  # e_{i,i+1}
    e_prev = P + u_prev  # e_{i,i-1}
    a = P + alpha * (u_next + u_prev)
    # (S3) for side s: corner s, end s+1
    Nt = w_next[..., None] * Nc[:, nxt]
    d0 = a - P
    d2 = a[:, nxt] - e_prev[:, nxt]
    r_a = _dot(Nc, e_next) - 0.5 * _dot(Nt, d0)
    r_b = _dot(Nt, e_next) - 0.5 * _dot(Nc, d2)
    f_star = e_next + 0.5 * (d0 + d2)
    if m == 3 and plain is not None:
        e = np.eye(3)
        c = tuple([1.0 / 3.0] * 3)
        for s in range(3):
            S = subtriangle_matrix(3, (tuple(e[s]), tuple(e[(s + 1) % 3]), c))
            f_star[:, s] = np.einsum("k,nkd->nd", S[_POS["111"]], plain)
    elif plain is not None:
        f_star = _quad_f_star(plain, d0, d2, e_next)
    f = _solve_f(f_star.reshape(-1, 3), Nc.reshape(-1, 3), Nt.reshape(-1, 3),
                 r_a.ravel(), r_b.ravel()).reshape(n, m, 3)
    if m == 3:
        g = (a + f + f[:, prv]) / 3.0
    else:
        g = 0.5 * (f + f[:, prv])
    C = g.mean(axis=1)
    nets = np.empty((n, m, 10, 3))
    nets[:, :, _POS["300"]] = P
    nets[:, :, _POS["030"]] = P[:, nxt]
    nets[:, :, _POS["003"]] = C[:, None, :]
    nets[:, :, _POS["210"]] = e_next
    nets[:, :, _POS["120"]] = e_prev[:, nxt]
    nets[:, :, _POS["201"]] = a
    nets[:, :, _POS["021"]] = a[:, nxt]
    nets[:, :, _POS["111"]] = f
    nets[:, :, _POS["102"]] = g
    nets[:, :, _POS["012"]] = g[:, nxt]
    return nets


def _quad_f_star(plain, d0, d2, e_next):
    """f*_s of quad pieces from the plain bicubic (n, 4, 4, 3): the piece's cross
    derivative 3 Σ B²_i(t) d_i towards the centre equals the bicubic's derivative in the
    same direction, ((x_u + x_v) / 2 in the frame of corner s), at the side's midpoint
    (both agree at the ends): d_1 = (x_u + x_v) / 3 − (d_0 + d_2) / 2 there."""
    from .shell import rotate_nets
    from .surface import quad_derivatives

    n = len(plain)
    out = np.empty((n, 4, 3))
    mid = np.array([[0.5, 0.0]])
    for s in range(4):
        nets = rotate_nets(plain, np.full(n, s))
        _, xu, xv = quad_derivatives(nets, mid)
        out[:, s] = e_next[:, s] + (xu[:, 0] + xv[:, 0]) / 3.0 - 0.5 * (d0[:, s] + d2[:, s])
    return out


#: parameters of the piece corners (P_s, P_{s+1}, C) in the facet's own parameters:
#: barycentric of the triangle, uv of the unit square
def piece_corners(m: int) -> np.ndarray:
    """(m, 3, d) facet parameters of the corners of the m pieces (d = 3 barycentric for
    triangles, d = 2 uv for quads)."""
    if m == 3:
        e = np.eye(3)
        c = np.full(3, 1.0 / 3.0)
        return np.stack([np.stack([e[s], e[(s + 1) % 3], c]) for s in range(3)])
    q = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    c = np.array([0.5, 0.5])
    return np.stack([np.stack([q[s], q[(s + 1) % 4], c]) for s in range(4)])
