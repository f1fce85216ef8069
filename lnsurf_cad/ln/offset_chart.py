"""One trimmed rational (10, 10) face per offset sub-patch, over a stereographic chart.

Jüttler–Sampoli make the offset x + d·N/|N| of an LN sub-patch rational by the
substitution (35) (r, s, t) = (ρ, σ, τ)/Σ with (ρ, σ, τ) = M⁻¹U, Σ = ρ + σ + τ, where U/W
is any rational parametrisation of the spherical triangle of its unit normals
a₁, a₂, a₃ with |U| = W (:mod:`.sphere`, (36)–(45)):

    x_d = [W·X(ρ, σ, τ) + d·Σ⁴·U] / (W·Σ⁴),                                    (45)

X the homogeneous quartic of the sub-patch.  :mod:`.offset` covers the spherical triangle
with two triangular quadratic patches (a regular patch and a biangle), each a tensor face
with a collapsed side: two faces per sub-patch, six collapsed corners.

Here the whole sphere minus one point is parametrised at once, by inverse stereographic
projection from −c (c the unit mean of a₁, a₂, a₃) onto the plane ⟂ c with an orthonormal
frame (e₁, e₂):

    U(α, β) = 2α·e₁ + 2β·e₂ + (1 − α² − β²)·c,   W(α, β) = 1 + α² + β²,          (S)

a polynomial of bidegree (2, 2) with |U| = W.  Over the chart rectangle [α₀, α₁] × [β₀, β₁]
(mapped affinely onto [0, 1]²) the offset (45) is a rational tensor-product Bézier face of
bidegree (10, 10) — W·X is (2, 2) + 4·(2, 2) — with no collapsed side.  The spherical
triangle is the chart region bounded by the stereographic images of its three great arcs,
which are circles: the face is trimmed by three rational quadratic pcurves.

Edges.  The offset's edge curves are those of :mod:`.offset_shell` (shared with the
neighbours): along the great arc from a to b they are x_d at the standard-form arc
n(t) = U_e(t)/W_e(t) (control points a, (a + b)/(2cos(θ/2)), b; weights 1, cos(θ/2), 1;
θ the arc's angle), which is the edge parametrisation of the regular patch R (its
vertex weights are 1).  Projection from −c is the linear map (U, W) ↦ (U·e₁, U·e₂, W + U·c)
of homogeneous coordinates, so the pcurve of that edge is the rational quadratic with
those homogeneous control points, and surface(pcurve(t)) = x_d(n(t)) = curve(t) exactly
(same parameter).

Weights.  W > 0 everywhere and Σ > 0 on the spherical triangle (barycentric coordinates
are positive there); the face's weights are the Bernstein coefficients of W·Σ⁴ over the
whole rectangle and must all be positive (OCCT and STEP require it).  A sub-patch whose
coefficients are not all positive (a rectangle reaching the great circle Σ = 0: normals
spread over a hemisphere) keeps the two-face form of :mod:`.offset_shell`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from math import comb

import numpy as np

from ..bernstein import tri_indices

DEG = 10
#: the chart rectangle is the bounding box of the trimmed region, widened by this
#: fraction of its size on every side (the box is found from samples of the arcs)
MARGIN = 0.02
#: samples per arc for the bounding box
ARC_SAMPLES = 48


@dataclass(frozen=True)
class ChartFaces:
    """Single-face offsets of some rational sub-patches (the pieces of an OffsetFamily
    that are written this way).

    Attributes:
        A: (P, 11, 11, 3) W·X; Bd: (P, 11, 11, 3) Σ⁴·U; D: (P, 11, 11) W·Σ⁴ — tensor
            Bernstein coefficients over [0, 1]²: the face at distance d has poles
            (A + d·Bd)/D and weights D.
        pcurves: (P, 3, 3, 3) homogeneous control points (u·w, v·w, w) of the rational
            quadratic pcurves of the sub-patch's arcs r→s, s→centre, r→centre (in that
            direction, parameter 0 → 1 like the edges' standard-form arcs).
        ok: (P,) bool, the weights are all positive (the others keep the two-face form).
        box: (P, 4) chart rectangle α₀, α₁, β₀, β₁; frame: (P, 3, 3) e₁, e₂, c.
    """

    A: np.ndarray
    Bd: np.ndarray
    D: np.ndarray
    pcurves: np.ndarray
    ok: np.ndarray
    box: np.ndarray
    frame: np.ndarray

    def at(self, distance: float):
        """(poles (P, 11, 11, 3), weights (P, 11, 11)) of the faces at ``distance``."""
        return (self.A + distance * self.Bd) / self.D[..., None], self.D


def _unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def chart_frames(a1, a2, a3):
    """(P, 3, 3) frames (e₁, e₂, c) with c the unit mean of the unit normals and the chart
    images of a₁, a₂, a₃ counter-clockwise (so the chart maps orientation-preservingly onto
    the sub-patch's (r, s), like the regular patch R)."""
    c = _unit(a1 + a2 + a3)
    e1 = a1 - np.einsum("pd,pd->p", a1, c)[:, None] * c
    tiny = np.linalg.norm(e1, axis=1) < 1e-12 * np.linalg.norm(a1, axis=1)
    if tiny.any():  # a₁ ∥ c cannot happen for a non-degenerate triangle; be safe
        alt = np.where(np.abs(c[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
        e1[tiny] = np.cross(c[tiny], alt[tiny])
    e1 = _unit(e1)
    e2 = np.cross(c, e1)
    A = [_stereo(a, e1, e2, c) for a in (a1, a2, a3)]
    area = ((A[1][:, 0] - A[0][:, 0]) * (A[2][:, 1] - A[0][:, 1])
            - (A[1][:, 1] - A[0][:, 1]) * (A[2][:, 0] - A[0][:, 0]))
    e2 = np.where((area < 0)[:, None], -e2, e2)
    return np.stack([e1, e2, c], axis=1)


def _stereo(a, e1, e2, c):
    den = 1.0 + np.einsum("pd,pd->p", a, c)
    return np.stack([np.einsum("pd,pd->p", a, e1), np.einsum("pd,pd->p", a, e2)], 1) / den[:, None]


def standard_arc(a, b):
    """Homogeneous standard-form quadratic arc of the great circle from a to b (unit):
    (U (P, 3, 3) control points times weights, W (P, 3) weights)."""
    cos_t = np.clip(np.einsum("pd,pd->p", a, b), -1.0, 1.0)
    w1 = np.sqrt((1.0 + cos_t) / 2.0)  # cos(θ/2)
    U = np.stack([a, (a + b) / (2.0 * w1[:, None]), b], axis=1)  # w1·m, m = (a+b)/(1+cos θ)
    W = np.stack([np.ones_like(w1), w1, np.ones_like(w1)], axis=1)
    return U, W


def _chart_arc(U, W, frame):
    """Homogeneous chart control points (x·w, y·w, w) (P, 3, 3) of a homogeneous arc."""
    e1, e2, c = frame[:, 0], frame[:, 1], frame[:, 2]
    return np.stack([np.einsum("pkd,pd->pk", U, e1), np.einsum("pkd,pd->pk", U, e2),
                     W + np.einsum("pkd,pd->pk", U, c)], axis=-1)


def _eval_conic(h, t):
    """Points (P, M, 2) of homogeneous quadratic Bézier curves h (P, 3, 3) at t (M,)."""
    B = np.stack([(1 - t) ** 2, 2 * t * (1 - t), t ** 2], axis=1)  # (M, 3)
    q = np.einsum("mk,pkc->pmc", B, h)
    return q[..., :2] / q[..., 2:]


@cache
def _scale(n: int) -> np.ndarray:
    return np.array([comb(n, i) for i in range(n + 1)], dtype=float)


def tensor_product(a, pa, b, pb):
    """Product of tensor Bernstein polynomials in coefficient-major layout,
    a (pa₀+1, pa₁+1, ...) and b (pb₀+1, pb₁+1, ...) (trailing batch axes broadcast):
    exact, by convolution of the binomially scaled coefficients."""
    (p0, p1), (q0, q1) = pa, pb
    sa = a * _grid_scale(p0, p1, a.ndim)
    sb = b * _grid_scale(q0, q1, b.ndim)
    shape = np.broadcast_shapes(sa.shape[2:], sb.shape[2:])
    out = np.zeros((p0 + q0 + 1, p1 + q1 + 1) + shape)
    if (p0 + 1) * (p1 + 1) > (q0 + 1) * (q1 + 1):
        sa, sb, (p0, p1), (q0, q1) = sb, sa, (q0, q1), (p0, p1)
    for i in range(p0 + 1):
        for j in range(p1 + 1):
            out[i:i + q0 + 1, j:j + q1 + 1] += sa[i, j] * sb
    return out / _grid_scale(out.shape[0] - 1, out.shape[1] - 1, out.ndim)


def _grid_scale(n0: int, n1: int, ndim: int) -> np.ndarray:
    return (_scale(n0)[:, None] * _scale(n1)[None, :]).reshape(
        (n0 + 1, n1 + 1) + (1,) * (ndim - 2))


def _sphere_chart(box, frame):
    """(S): U (P, 3, 3, 3) and W (P, 3, 3) as bidegree-(2, 2) Bernstein coefficients over
    the rectangle (u, v) ∈ [0, 1]² ↦ (α, β) = (α₀ + u(α₁ − α₀), β₀ + v(β₁ − β₀))."""
    a0, a1, b0, b1 = box.T
    lin_a = np.stack([a0, (a0 + a1) / 2, a1], 1)  # α in degree 2
    sq_a = np.stack([a0 * a0, a0 * a1, a1 * a1], 1)  # α²
    lin_b = np.stack([b0, (b0 + b1) / 2, b1], 1)
    sq_b = np.stack([b0 * b0, b0 * b1, b1 * b1], 1)
    e1, e2, c = frame[:, 0], frame[:, 1], frame[:, 2]
    U = (2 * lin_a[:, :, None, None] * e1[:, None, None, :]
         + 2 * lin_b[:, None, :, None] * e2[:, None, None, :]
         + (1 - sq_a[:, :, None] - sq_b[:, None, :])[..., None] * c[:, None, None, :])
    W = 1 + sq_a[:, :, None] + sq_b[:, None, :]
    return U, W


def _linear_combination(parts, deg, forms):
    """Σ_c forms[c] · parts[c] for (2, 2) forms and (deg) parts, coefficient-major: one
    scaled convolution for the three products."""
    n0, n1 = deg
    sp = [p * _grid_scale(n0, n1, p.ndim) for p in parts]
    sf = [f * _grid_scale(2, 2, f.ndim) for f in forms]
    out = np.zeros((n0 + 3, n1 + 3) + np.broadcast_shapes(sp[0].shape[2:], sf[0].shape[2:]))
    for i in range(3):
        for j in range(3):
            out[i:i + n0 + 1, j:j + n1 + 1] += (sf[0][i, j] * sp[0] + sf[1][i, j] * sp[1]
                                                + sf[2][i, j] * sp[2])
    return out / _grid_scale(n0 + 2, n1 + 2, out.ndim)


def _compose(b, rst):
    """X = Σ b_ijk B⁴_ijk(ρ, σ, τ) (9, 9, P, 3) and Σ⁴ (9, 9, P) for (2, 2) ρ, σ, τ
    (3, 3, P, 3), coefficient-major.

    By de Casteljau's algorithm with polynomial arguments: level m holds the degree-(4 − m)
    triangular net whose points are (2m, 2m) tensor polynomials, each the sum of ρ, σ, τ
    times three points of the level before (B⁴ is the 4-fold blossom of the linear forms).
    """
    r = [rst[..., c][..., None] for c in range(3)]  # (3, 3, P, 1)
    net = {tuple(ijk): b[:, m] for m, ijk in enumerate(tri_indices(4))}  # (P, 3) constants
    for m in range(1, 5):
        deg = (2 * (m - 1),) * 2
        nxt = {}
        for i, j, k in tri_indices(4 - m):
            parts = [net[(i + 1, j, k)], net[(i, j + 1, k)], net[(i, j, k + 1)]]
            if m == 1:  # constants times the (2, 2) forms
                nxt[(i, j, k)] = sum(rc * p for rc, p in zip(r, parts, strict=True))
            else:
                nxt[(i, j, k)] = _linear_combination(parts, deg, r)
        net = nxt
    sig = rst.sum(axis=-1)  # Σ, (2, 2)
    s2 = tensor_product(sig, (2, 2), sig, (2, 2))
    return net[(0, 0, 0)], tensor_product(s2, (4, 4), s2, (4, 4))


def chart_faces(patches, normals) -> ChartFaces:
    """Single-face offset data of LN sub-patches.

    Args:
        patches: (P, 15, 3) quartic control points (tri_indices(4) order, (r, s, t)).
        normals: (P, 3, 3) their vertex normals n₁ (r), n₂ (s), n₃ (centre), any length.
    """
    P = len(patches)
    a = _unit(normals)
    frame = chart_frames(a[:, 0], a[:, 1], a[:, 2])
    arcs = [standard_arc(a[:, i], a[:, j]) for i, j in ((0, 1), (1, 2), (0, 2))]
    chart = np.stack([_chart_arc(U, W, frame) for U, W in arcs], axis=1)  # (P, 3, 3, 3)
    t = np.linspace(0.0, 1.0, ARC_SAMPLES)
    pts = _eval_conic(chart.reshape(-1, 3, 3), t).reshape(P, -1, 2)
    lo, hi = pts.min(axis=1), pts.max(axis=1)
    pad = MARGIN * (hi - lo).max(axis=1, keepdims=True)
    lo, hi = lo - pad, hi + pad
    box = np.stack([lo[:, 0], hi[:, 0], lo[:, 1], hi[:, 1]], axis=1)
    # pcurves in face coordinates: (x·w, y·w, w) ↦ ((x − α₀)·w/Δα, (y − β₀)·w/Δβ, w)
    span = hi - lo
    h = chart.copy()
    h[..., 0] = (chart[..., 0] - lo[:, None, None, 0] * chart[..., 2]) / span[:, None, None, 0]
    h[..., 1] = (chart[..., 1] - lo[:, None, None, 1] * chart[..., 2]) / span[:, None, None, 1]
    U, W = _sphere_chart(box, frame)  # (P, 3, 3, 3), (P, 3, 3)
    Minv = np.linalg.inv(np.transpose(normals, (0, 2, 1)))  # M = [n1 n2 n3] (columns)
    Uc = np.ascontiguousarray(U.transpose(1, 2, 0, 3))  # coefficient-major (3, 3, P, 3)
    Wc = np.ascontiguousarray(W.transpose(1, 2, 0))
    rst = np.einsum("pij,abpj->abpi", Minv, Uc)  # (ρ, σ, τ) = M⁻¹U
    X, S4 = _compose(patches, rst)
    A = tensor_product(X, (8, 8), Wc[..., None], (2, 2))  # W·X
    Bd = tensor_product(S4[..., None], (8, 8), Uc, (2, 2))  # Σ⁴·U
    D = tensor_product(S4, (8, 8), Wc, (2, 2))  # W·Σ⁴
    A, Bd, D = (np.ascontiguousarray(np.moveaxis(x, 2, 0)) for x in (A, Bd, D))
    ok = (D > 0).all(axis=(1, 2)) & np.isfinite(A).all(axis=(1, 2, 3))
    return ChartFaces(A=A, Bd=Bd, D=D, pcurves=h, ok=ok, box=box, frame=frame)


def evaluate(faces: ChartFaces, distance: float, uv: np.ndarray) -> np.ndarray:
    """Points (P, M, 3) of the faces at face parameters uv (P, M, 2)."""
    from ..bernstein import bernstein_1d

    Bu = bernstein_1d(DEG, uv[..., 0])
    Bv = bernstein_1d(DEG, uv[..., 1])
    num = np.einsum("pma,pmb,pabd->pmd", Bu, Bv, faces.A + distance * faces.Bd)
    den = np.einsum("pma,pmb,pab->pm", Bu, Bv, faces.D)
    return num / den[..., None]


def pcurve_points(faces: ChartFaces, t: np.ndarray) -> np.ndarray:
    """(P, 3, M, 2) face parameters of the three arcs at t (M,)."""
    P = len(faces.pcurves)
    return _eval_conic(faces.pcurves.reshape(-1, 3, 3), t).reshape(P, 3, len(t), 2)


def face_parameters(faces: ChartFaces, normals: np.ndarray, rst: np.ndarray) -> np.ndarray:
    """(P, M, 2) face parameters of the offset points over base parameters rst (M, 3) (or
    (P, M, 3)) of sub-patches with vertex normals ``normals`` (P, 3, 3): the chart point of
    the unit normal N/|N|, N = r·n₁ + s·n₂ + t·n₃."""
    N = np.einsum("...mk,pkd->pmd", rst, normals)
    n = _unit(N)
    e1, e2, c = faces.frame[:, 0], faces.frame[:, 1], faces.frame[:, 2]
    den = 1.0 + np.einsum("pmd,pd->pm", n, c)
    al = np.einsum("pmd,pd->pm", n, e1) / den
    be = np.einsum("pmd,pd->pm", n, e2) / den
    a0, a1, b0, b1 = (faces.box[:, k:k + 1] for k in range(4))
    return np.stack([(al - a0) / (a1 - a0), (be - b0) / (b1 - b0)], axis=-1)
