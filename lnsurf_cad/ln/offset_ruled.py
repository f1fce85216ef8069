"""Exact rational offsets of the cylinder elements of :mod:`.ruled`.

A cylinder element is x(u) = σ(s) + h(u)·ŵ with s = u_a (the apex's barycentric
coordinate), σ a planar cubic ⟂ ŵ and h linear (:mod:`.ruled`, (R1)); its normal field
N(s) = (1 − s)·A + s·B, A = ρ_r·m_r and B = ρ_a·m_a, depends on s only, so its offset

    x_d(u) = σ(s) + d·N(s)/|N(s)| + h(u)·ŵ

is not rational in u (|N| is a square root), but it is over a Duffy square whose second
parameter runs along the circle of normals.  Let n(y) = U(y)/W(y) be the standard-form
quadratic arc from m̂_r to m̂_a (:func:`.offset_chart.standard_arc`, the parametrisation
every exact offset edge of :mod:`.offset_shell` uses, so neighbours share curves) and
s(y) the base parameter where N(s) ∥ n(y):

    s(y) = P/(P + Q),   P = ŵ·(A × U),   Q = ŵ·(U × B),                          (O1)

quadratics with positive coefficients for ŵ = m_r × m_a/|m_r × m_a|.  With D = P + Q and
the square (x, y) ↦ u = (1 − s)·((1 − x)·e_r0 + x·e_r1) + s·e_a,

    x_d(x, y) = [W·Σ_k C(3,k) Q^(3−k) P^k σ_k + d·D³·U
                 + W·D²·(Q·((1 − x)·h_r0 + x·h_r1) + P·h_a)·ŵ] / (W·D³),          (O2)

a rational tensor face of bidegree (1, 8) with positive weights W·D³, collapsed at the
apex (y = 1).  Its sides: y = 0 the ruling edge r0 → r1 (translated by d·m̂_r, linear in
x), x = 1 the edge r1 → apex and x = 0 the edge r0 → apex, both in the arc's parameter y.
The numerator is A + d·Bd as for the Section 5 offsets, so one family gives every d.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from math import comb

import numpy as np

from ..bernstein import bernstein_1d, elevate_to, tri_basis
from .offset import PARABOLIC_DET, planar_elements, sub_patch_normal_dets
from .offset_chart import standard_arc

DEG_Y = 8  # (O2): W·D³ is 2 + 6


@cache
def _product_tensor(m: int, n: int) -> np.ndarray:
    """(m+1, n+1, m+n+1): Bernstein coefficients of B_i^m·B_j^n."""
    out = np.zeros((m + 1, n + 1, m + n + 1))
    for i in range(m + 1):
        for j in range(n + 1):
            out[i, j, i + j] = comb(m, i) * comb(n, j) / comb(m + n, i + j)
    return out


def _mul(f: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Product of 1D Bernstein polynomials along axis 1: f (K, m+1, ...), g (K, n+1, ...),
    the trailing axes broadcast against each other."""
    m, n = f.shape[1] - 1, g.shape[1] - 1
    nd = max(f.ndim, g.ndim)
    f = f.reshape(f.shape + (1,) * (nd - f.ndim))
    g = g.reshape(g.shape + (1,) * (nd - g.ndim))
    rest = np.broadcast_shapes(f.shape[2:], g.shape[2:])
    f = np.broadcast_to(f, f.shape[:2] + rest)
    g = np.broadcast_to(g, g.shape[:2] + rest)
    return np.einsum("ijc,ki...,kj...->kc...", _product_tensor(m, n), f, g)


def _power(f: np.ndarray, p: int) -> np.ndarray:
    out = np.ones((len(f), 1) + f.shape[2:])
    for _ in range(p):
        out = _mul(out, f)
    return out


@dataclass(frozen=True)
class RuledOffsets:
    """The exact offsets (O2) of the cylinder elements of a surface, at every distance.

    Attributes:
        elements: (K,) the elements; apex: (K,) their apex corners.
        A: (K, 2, 9, 3) the numerator at d = 0 (x = 0 and x = 1 rows, y coefficients);
        Bd: (K, 9, 3) its part proportional to d; D: (K, 9) the denominator W·D³.
        phi: (K, 3, 2) the base parameter s(y) = P/(P + Q) as quadratic (Q, P)
            coefficients (the outer-edge map of :mod:`.offset_approx`, ρ = Q, σ = P).
    """

    elements: np.ndarray
    apex: np.ndarray
    A: np.ndarray
    Bd: np.ndarray
    D: np.ndarray
    phi: np.ndarray

    def take(self, keep: np.ndarray) -> RuledOffsets:
        """The offsets of the elements ``keep`` (a mask or indices) only."""
        return RuledOffsets(*(a[keep] for a in (self.elements, self.apex, self.A, self.Bd,
                                                  self.D, self.phi)))

    def positions(self, n_elements: int) -> np.ndarray:
        """(T,) the position of every element among these, −1 for the others."""
        out = np.full(n_elements, -1)
        out[self.elements] = np.arange(len(self.elements))
        return out

    def homogeneous(self, distance: float) -> tuple[np.ndarray, np.ndarray]:
        """Numerator (K, 2, 9, 3) and denominator (K, 2, 9) of the faces at ``distance``."""
        num = self.A + distance * self.Bd[:, None]
        return num, np.broadcast_to(self.D[:, None], num.shape[:3])

    def evaluate(self, distance: float, xy: np.ndarray) -> np.ndarray:
        """Points (K, M, 3) of the faces at square parameters (M, 2)."""
        num, den = self.homogeneous(distance)
        bx, by = bernstein_1d(1, xy[:, 0]), bernstein_1d(DEG_Y, xy[:, 1])
        h = np.einsum("mi,mj,kijd->kmd", bx, by, num)
        w = np.einsum("mi,mj,kij->km", bx, by, den)
        return h / w[..., None]

    def base_parameters(self, xy: np.ndarray) -> np.ndarray:
        """Barycentrics (K, M, 3) of the base element at square parameters (M, 2)."""
        by = bernstein_1d(2, xy[:, 1])
        q = by @ self.phi[..., 0].T  # (M, K)
        p = by @ self.phi[..., 1].T
        s = (p / (p + q)).T  # (K, M)
        x = xy[None, :, 0]
        K = len(self.elements)
        out = np.zeros((K, len(xy), 3))
        k = np.arange(K)[:, None]
        a = self.apex[:, None]
        out[k, np.arange(len(xy))[None], a] = s
        out[k, np.arange(len(xy))[None], (a + 1) % 3] = (1 - s) * (1 - x)
        out[k, np.arange(len(xy))[None], (a + 2) % 3] = (1 - s) * x
        return out


def ruled_offsets(surface, elements: np.ndarray, apex: np.ndarray) -> RuledOffsets:
    """(O1)–(O2) for the cylinder ``elements`` with their ``apex`` corners."""
    K = len(elements)
    t = np.asarray(elements, np.int64)
    apex = np.asarray(apex, np.int64)
    r0, r1 = (apex + 1) % 3, (apex + 2) % 3
    V3 = surface.vertices[surface.faces[t]]
    m = surface.corner_normals[t] * surface.normal_scale[t][..., None]
    k = np.arange(K)
    Am, Bm = m[k, r0], m[k, apex]
    w = np.cross(Am, Bm)
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    h = np.einsum("ktd,kd->kt", V3, w)  # (K, 3)
    hr0, hr1, ha = h[k, r0], h[k, r1], h[k, apex]
    # σ_k: a curved edge of the element (its LN edge cubic) minus its linear part along
    # ŵ -- the edge r0 → apex, or r1 → apex where that one is a crease: a crease curve
    # is LN for both sides and may stand off (R1) by the element's measured gap, and its
    # offset edge is the element's own, while a smooth edge's is shared
    crease = np.asarray(surface.crease_edges, bool)
    e0 = surface.face_edges[t, r1]  # the outer edge of sub-patch r1 runs apex → r0
    e1 = surface.face_edges[t, r0]  # the outer edge of sub-patch r0 runs r1 → apex
    c0 = surface.edge_cubics[e0]
    c0 = np.where(surface.face_edge_forward[t, r1][:, None, None], c0[:, ::-1], c0)
    c1 = surface.edge_cubics[e1]
    c1 = np.where(surface.face_edge_forward[t, r0][:, None, None], c1, c1[:, ::-1])
    use1 = (crease[e0] & ~crease[e1])[:, None, None]
    k3 = np.arange(4)[None] / 3.0
    lin0 = (hr0[:, None] + k3 * (ha - hr0)[:, None])[..., None] * w[:, None]
    lin1 = (hr1[:, None] + k3 * (ha - hr1)[:, None])[..., None] * w[:, None]
    sigma = np.where(use1, c1 - lin1, c0 - lin0)
    a_hat = Am / np.linalg.norm(Am, axis=1, keepdims=True)
    b_hat = Bm / np.linalg.norm(Bm, axis=1, keepdims=True)
    U, W = standard_arc(a_hat, b_hat)  # (K, 3, 3), (K, 3)
    P = np.einsum("kd,kjd->kj", w, np.cross(Am[:, None], U))
    Q = np.einsum("kd,kjd->kj", w, np.cross(U, Bm[:, None]))
    Dq = P + Q
    # W·Σ C(3,j) Q^(3-j) P^j σ_j  (degree 2 + 6)
    terms = sum(comb(3, j) * _mul(_mul(_power(Q, 3 - j), _power(P, j)), sigma[:, j][:, None])
                for j in range(4))
    base = _mul(W, terms)  # (K, 9, 3)
    D2W = _mul(W, _power(Dq, 2))  # (K, 5)
    along = [_mul(D2W, Q * hx[:, None] + P * ha[:, None]) for hx in (hr0, hr1)]  # (K, 9)
    A = np.stack([base + a[..., None] * w[:, None] for a in along], axis=1)
    Bd = _mul(_power(Dq, 3), U)  # (K, 9, 3)
    D = _mul(W, _power(Dq, 3))  # (K, 9)
    phi = np.stack([Q, P], axis=2)
    return RuledOffsets(t, apex, A, Bd, D, phi)


RULED_CHECK = 1e-9  # (O2) at d = 0 and d = size this far from x + d·N̂ (× size): not used


def cylinder_elements(surface, rational: np.ndarray):
    """The cylinder elements of :mod:`.ruled` whose offsets (O2) can be shared with their
    neighbours: (elements, apex corners).  Their ruling edge (straight, constant normal)
    must not border a rational element, whose exact edge curve has another parameter."""
    from ..mesh import edge_face_table
    from .ruled import ruled_apex, with_equal_lengths

    s = surface
    T = s.n_elements
    apex = with_equal_lengths(ruled_apex(s.vertices[s.faces], s.corner_normals),
                              s.normal_scale)
    det = sub_patch_normal_dets(s).reshape(-1, 3).min(axis=1)
    cand = (apex >= 0) & np.asarray(s.exact, bool) & (det < PARABOLIC_DET)
    cand &= ~planar_elements(s)
    if s.region is not None:
        cand &= np.asarray(s.region) < 0
    if not cand.any():
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    ef = edge_face_table(s.face_edges, len(s.edges))
    is_rat = np.zeros(T, bool)
    is_rat[rational] = True
    t = np.nonzero(cand)[0]
    e = s.face_edges[t, apex[t]]
    other = np.where(ef[e, 0] == t, ef[e, 1], ef[e, 0])
    crease = np.asarray(s.crease_edges, bool)[e]
    ok = (other < 0) | crease | ~is_rat[np.maximum(other, 0)]
    return t[ok], apex[t[ok]]


def cylinder_offsets(surface, rational) -> RuledOffsets | None:
    """The exact offsets (O2) of the cylinder elements that pass their self-check."""
    t, apex = cylinder_elements(surface, rational)
    if len(t) == 0:
        return None
    ro = ruled_offsets(surface, t, apex)
    size = max(surface.bbox_diagonal(), 1e-300)
    good = ruled_self_check(surface, ro, size) <= RULED_CHECK * size
    return ro.take(good) if good.any() else None


def ruled_self_check(surface, ro, size: float, samples: int = 6, seed: int = 2,
                     distances=None):
    """(K,) max |x_d − (x + d·N̂)| of the cylinder offsets (O2) at random square points,
    for d = 0 and d = size by default (the base patches' own normals: (R1) against the
    written base)."""
    xy = np.random.default_rng(seed).random((samples, 2)) * 0.98 + 0.01
    rst, sub = _sub_patch_parameters(ro.base_parameters(xy))
    K = len(ro.elements)
    P = surface.patches[ro.elements[:, None], sub]  # (K, M, 15, 3)
    x = np.einsum("kmn,kmnd->kmd", tri_basis(4, rst), P)
    N = np.einsum("kmj,kmjd->kmd", rst, surface.patch_normals[ro.elements[:, None], sub])
    n = N / np.linalg.norm(N, axis=-1, keepdims=True)  # the linear field (LN: the normal)
    err = np.zeros(K)
    for d in (0.0, size) if distances is None else distances:
        err = np.maximum(err, np.linalg.norm(ro.evaluate(d, xy) - (x + d * n), axis=-1)
                         .max(axis=1))
    return err


def _sub_patch_parameters(u: np.ndarray):
    """Clough–Tocher sub-patch l and its (r, s, t) for element barycentrics u (..., 3):
    sub-patch l has corners v[l+1], v[l+2] and the centre."""
    l = np.argmin(u, axis=-1)
    ul = np.take_along_axis(u, l[..., None], -1)[..., 0]
    a = np.take_along_axis(u, ((l + 1) % 3)[..., None], -1)[..., 0] - ul
    b = np.take_along_axis(u, ((l + 2) % 3)[..., None], -1)[..., 0] - ul
    return np.stack([a, b, 3 * ul], axis=-1), l



def outer_curves(ro: RuledOffsets, distance: float, pos: np.ndarray, l: np.ndarray):
    """Rational degree-8 curves (poles (n, 9, 3), weights (n, 9)) of the outer edges of
    sub-patches ``l`` of the cylinder elements at positions ``pos``, from the sub-patch's r
    to its s: the ruling edge (l = apex: y = 0), r1 → apex (l = r0: x = 1) and apex → r0
    (l = r1: x = 0, reversed)."""
    num, den = ro.homogeneous(distance)
    num, den = num[pos], den[pos]
    rel = (np.asarray(l) - ro.apex[pos]) % 3
    n = len(pos)
    poles = np.empty((n, DEG_Y + 1, 3))
    weights = np.ones((n, DEG_Y + 1))
    ruling = rel == 0
    if ruling.any():
        a = num[ruling, 0, 0] / den[ruling, 0, 0, None]
        b = num[ruling, 1, 0] / den[ruling, 1, 0, None]
        j = np.linspace(0.0, 1.0, DEG_Y + 1)[None, :, None]
        poles[ruling] = a[:, None] + j * (b - a)[:, None]  # linear in x (constant normal)
    for r, row, flip in ((1, 1, False), (2, 0, True)):
        k = rel == r
        if k.any():
            w = den[k, row]
            p = num[k, row] / w[..., None]
            poles[k], weights[k] = (p[:, ::-1], w[:, ::-1]) if flip else (p, w)
    return poles, weights


def edge_map(ro: RuledOffsets, pos: np.ndarray, l: np.ndarray) -> np.ndarray:
    """(n, 3, 2) the base fraction from r along the outer edge of sub-patch ``l`` of the
    cylinder elements ``pos``, in the parameter of :func:`outer_curves`, as quadratic
    (ρ, σ) coefficients with fraction σ/(ρ + σ) (the outer-edge maps φ of
    :mod:`.offset_approx`): s(y) = P/(P + Q) on the edge r1 → apex, 1 − s(1 − y) on the
    edge apex → r0, the identity on the ruling edge."""
    from .offset_approx import IDENTITY_PHI

    rel = (np.asarray(l) - ro.apex[pos]) % 3
    Q, P = ro.phi[pos, :, 0], ro.phi[pos, :, 1]
    out = np.broadcast_to(IDENTITY_PHI, (len(pos), 3, 2)).copy()
    k1, k2 = rel == 1, rel == 2
    out[k1] = np.stack([Q[k1], P[k1]], axis=2)
    out[k2] = np.stack([P[k2, ::-1], Q[k2, ::-1]], axis=2)
    return out


def neighbour_phi(ro: RuledOffsets, pos: np.ndarray, l: np.ndarray) -> np.ndarray:
    """(n, 3, 2) outer-edge maps φ (:mod:`.offset_approx`) of the faces across the outer
    edge of sub-patch ``l`` of cylinder elements ``pos``: the neighbour runs that edge the
    other way, so its fraction at x is 1 − ours at 1 − x: (ρ, σ) swapped and reversed."""
    return edge_map(ro, pos, l)[:, ::-1, ::-1]


def elevate_rational(poles: np.ndarray, weights: np.ndarray, degree: int):
    """Degree-elevate rational Bézier curves (n, m+1, 3), (n, m+1) to ``degree``."""
    hom = elevate_to(np.concatenate([poles * weights[..., None], weights[..., None]],
                                    axis=-1), degree)
    return hom[..., :3] / hom[..., 3:], hom[..., 3]
