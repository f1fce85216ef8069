"""Exact rational offsets of LN surfaces (Jüttler–Sampoli, Section 5).

For every quartic LN sub-patch x(r, s, t) with normal field N = r n1 + s n2 + t n3 and
each of the two quadratic patches (R, B) of :mod:`.sphere` covering its spherical
triangle, the substitution (35) r = ρ/Σ, s = σ/Σ, t = τ/Σ with (ρ, σ, τ) = M⁻¹U and
Σ = ρ + σ + τ turns |N| into the rational function W/Σ (44), so the offset (45)

    x_d = [W X(ρ, σ, τ) + d Σ⁴ U] / (W Σ⁴)

is a rational triangular Bézier patch of degree 2(n + 1) = 10 in (u, v, w), with
X the homogeneous quartic form of the patch and U = N(ρ, σ, τ).  All products are exact
Bernstein products (no sampling or fitting).  The three parts A = W X, Bd = Σ⁴ U and
D = W Σ⁴ do not depend on d, so one :class:`OffsetFamily` gives every distance.

At d = 0 the patch reduces to X / Σ⁴ (degree 2n = 8): the base surface — a self-check
measured on construction.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from math import comb

import numpy as np

from ..bernstein import multinomials, tri_eval, tri_indices
from ..bernstein import tri_product as _prod
from ..errors import ConstructionError
from .sphere import spherical_triangle_patches

DEG = 10
PARABOLIC_DET = 1e-9  # |det(a1, a2, a3)| of the unit vertex normals below this: no ellipsoid
CHUNK = 1024


def compose_quartic(b: np.ndarray, rst: np.ndarray):
    """Homogeneous composition X(ρ, σ, τ) and Σ⁴ for quadratic ρ, σ, τ.

    Args:
        b: (p, 15, 3) quartic control points.
        rst: (6, p, 3) quadratic Bézier coefficients of (ρ, σ, τ), coefficient-major.

    Returns:
        X (45, p, 3) and S4 = (ρ+σ+τ)⁴ (45, p), degree 8, coefficient-major.
    """
    p = rst.shape[1]
    powers = []  # powers[c][a] = c-th coordinate to the a-th power, degree 2a
    for c in range(3):
        rc = np.ascontiguousarray(rst[:, :, c])
        pw = [np.ones((1, p)), rc]
        for a in range(2, 5):
            pw.append(_prod(pw[-1], 2 * (a - 1), rc, 2))
        powers.append(pw)
    mult = multinomials(4)
    monos = np.empty((p, 45, 15))
    for m, (i, j, k) in enumerate(tri_indices(4)):
        mono = _prod(powers[0][i], 2 * i, powers[1][j], 2 * j)
        monos[:, :, m] = (mult[m] * _prod(mono, 2 * (i + j), powers[2][k], 2 * k)).T
    X = np.matmul(monos, b).transpose(1, 0, 2)  # Σ b_ijk B⁴_ijk(ρ, σ, τ)
    S4 = monos.sum(axis=2).T  # (ρ + σ + τ)⁴ = Σ B⁴_ijk(ρ, σ, τ)
    return X, S4


@cache
def duffy_matrix(n: int) -> np.ndarray:
    """T (n+1, n+1, N): exact tensor Bernstein coefficients of a triangular patch under
    (u, v, w) = ((1-y)(1-x), (1-y)x, y), which collapses the square side y = 1 to the
    w-vertex.  B^n_ijk = n!/(i!j!k!) (1-x)^i x^j (1-y)^(i+j) y^k, and
    (1-x)^i x^j = Σ_a C(n-i-j, a-j)/C(n, a) B^n_a(x),  (1-y)^(i+j) y^k = B^n_k(y)/C(n, k).
    """
    ijk = tri_indices(n)
    mult = multinomials(n)
    T = np.zeros((n + 1, n + 1, len(ijk)))
    for m, (i, j, k) in enumerate(ijk):
        mm = i + j
        for a in range(j, j + n - mm + 1):
            T[a, k, m] = mult[m] * comb(n - mm, a - j) / comb(n, a) / comb(n, k)
    T.setflags(write=False)
    return T


@dataclass(frozen=True)
class OffsetFamily:
    """Exact offsets of an LN surface at every distance.

    Attributes:
        surface: the base LNSurface.
        A: (T, 3, 2, 66, 3) W·X; Bd: (T, 3, 2, 66, 3) Σ⁴·U; D: (T, 3, 2, 66) W·Σ⁴ — the
            numerator of the offset at distance d is A + d·Bd, the denominator D
            (degree-10 triangular Bernstein coefficients; pieces 0 = R, 1 = B).
        subst: (T, 3, 2, 6, 3) (ρ, σ, τ) of each piece; weight: (T, 3, 2, 6) its W.
        min_det: smallest |det(a1, a2, a3)| of the unit vertex normals.
        base_error: max |x_0 - x| / size of the d = 0 self-check at sample points.
    """

    surface: object
    A: np.ndarray
    Bd: np.ndarray
    D: np.ndarray
    subst: np.ndarray
    weight: np.ndarray
    min_det: float
    base_error: float

    def at(self, distance: float) -> LNOffset:
        """The offset at ``distance`` (positive along the normals)."""
        return LNOffset(self, float(distance))


@dataclass(frozen=True)
class LNOffset:
    """The exact offset at one distance: rational degree-10 triangular Bézier patches."""

    family: OffsetFamily
    distance: float

    @property
    def numerator(self) -> np.ndarray:
        """Homogeneous numerator A + d·Bd (computed once per offset)."""
        cached = self.__dict__.get("_numerator")
        if cached is None:
            f = self.family
            cached = f.A + self.distance * f.Bd
            object.__setattr__(self, "_numerator", cached)
        return cached

    @property
    def denominator(self) -> np.ndarray:
        return self.family.D

    def evaluate(self, uvw: np.ndarray) -> np.ndarray:
        """Points of every piece at barycentric (u, v, w) (M, 3) -> (T, 3, 2, M, 3)."""
        num = tri_eval(self.numerator, uvw, DEG)
        den = tri_eval(self.denominator[..., None], uvw, DEG)
        return num / den

    def base_parameters(self, uvw: np.ndarray) -> np.ndarray:
        """(r, s, t) of the base sub-patch for offset parameters (u, v, w) -> (T,3,2,M,3)."""
        rho = tri_eval(self.family.subst, uvw, 2)
        return rho / rho.sum(axis=-1, keepdims=True)

    def to_shell_description(self, name: str | None = None):
        """Kernel-neutral shell of rational (10, 10) faces (see :mod:`.offset_shell`)."""
        from .offset_shell import offset_shell_description

        nm = name if name is not None else f"offset {self.distance:g}"
        return offset_shell_description(self, name=nm)

    def self_intersections(self, samples: int = 12, seed: int = 0) -> np.ndarray:
        """Elements where the offset is singular or reversed (1 + d·κ ≤ 0 somewhere).

        Tests the sign of the offset's Jacobian against the base normal at sample points
        of every sub-patch (x_d = x + d N̂, ∂N̂ = (∂N - (N̂·∂N) N̂)/|N|).
        """
        s = self.family.surface
        rng = np.random.default_rng(seed)
        rst = np.vstack([rng.dirichlet(np.ones(3), size=samples), np.eye(3) * 0.98 + 0.0066])
        x1, x2 = s.tangents(rst)
        N = np.einsum("mk,tlkd->tlmd", rst, s.patch_normals)
        nl = np.linalg.norm(N, axis=-1, keepdims=True)
        Nh = N / nl
        pn = s.patch_normals
        dN1 = (pn[:, :, 2] - pn[:, :, 1])[:, :, None, :]  # ∂ along direction 1: n3 - n2
        dN2 = (pn[:, :, 0] - pn[:, :, 2])[:, :, None, :]  # direction 2: n1 - n3
        d = self.distance

        def dunit(dN):
            return (dN - np.sum(Nh * dN, axis=-1, keepdims=True) * Nh) / nl

        y1 = x1 + d * dunit(dN1)
        y2 = x2 + d * dunit(dN2)
        J0 = np.sum(np.cross(x1, x2) * Nh, axis=-1)
        Jd = np.sum(np.cross(y1, y2) * Nh, axis=-1)
        bad = (Jd * np.sign(J0) <= 0).any(axis=(1, 2))
        return np.nonzero(bad)[0]


def sub_patch_normal_dets(surface) -> np.ndarray:
    """|det| of the unit vertex normals of every sub-patch, (3T,): below PARABOLIC_DET
    there is no Gramian ellipsoid, so no exact offset."""
    pn = surface.patch_normals.reshape(-1, 3, 3)
    unit = pn / np.linalg.norm(pn, axis=-1, keepdims=True)
    return np.abs(np.linalg.det(unit))


def offset_family(surface) -> OffsetFamily:
    """Build the exact offset family of an LN surface (all sub-patches, both pieces).

    Raises:
        ConstructionError: sub-patches whose vertex normals are (nearly) linearly
            dependent (parabolic, Remark 1 after Corollary 7): no Gramian ellipsoid.
    """
    T = surface.n_elements
    pn = surface.patch_normals.reshape(-1, 3, 3)  # (3T, 3, 3): n1, n2, n3
    det = sub_patch_normal_dets(surface)
    bad = np.nonzero(det < PARABOLIC_DET)[0]
    if len(bad):
        els = np.unique(bad // 3)
        parts = [f"element {e} (vertices {', '.join(map(str, surface.faces[e]))})" for e in els[:6]]
        raise ConstructionError(
            f"no exact offset: {len(els)} element(s) are parabolic (vertex normals linearly "
            f"dependent, |det| < {PARABOLIC_DET:g}, min {det.min():.1e}): "
            + "; ".join(parts) + (" ..." if len(els) > 6 else ""),
            elements=els,
        )
    P = len(pn)
    A = np.empty((P, 2, 66, 3))
    Bd = np.empty((P, 2, 66, 3))
    D = np.empty((P, 2, 66))
    subst = np.empty((P, 2, 6, 3))
    weight = np.empty((P, 2, 6))
    b = surface.patches.reshape(-1, 15, 3)
    for a in range(0, P, CHUNK):
        sl = slice(a, min(a + CHUNK, P))
        n1, n2, n3 = pn[sl, 0], pn[sl, 1], pn[sl, 2]
        Minv = np.linalg.inv(np.stack([n1, n2, n3], axis=2))  # M = [n1 n2 n3]
        pieces = spherical_triangle_patches(n1, n2, n3)
        for q, key in enumerate(("R", "B")):
            U, W = pieces[key]
            rst = np.einsum("pij,pmj->pmi", Minv, U)  # (ρ, σ, τ) = M⁻¹ U
            Uc = np.ascontiguousarray(U.transpose(1, 0, 2))  # coefficient-major
            Wc = np.ascontiguousarray(W.T)
            X, S4 = compose_quartic(b[sl], np.ascontiguousarray(rst.transpose(1, 0, 2)))
            A[sl, q] = _prod(X, 8, Wc[:, :, None], 2).transpose(1, 0, 2)  # W·X
            Bd[sl, q] = _prod(Uc, 2, S4[:, :, None], 8).transpose(1, 0, 2)  # Σ⁴·U
            D[sl, q] = _prod(S4, 8, Wc, 2).T  # W·Σ⁴
            subst[sl, q] = rst
            weight[sl, q] = W
    fam = OffsetFamily(
        surface=surface,
        A=A.reshape(T, 3, 2, 66, 3),
        Bd=Bd.reshape(T, 3, 2, 66, 3),
        D=D.reshape(T, 3, 2, 66),
        subst=subst.reshape(T, 3, 2, 6, 3),
        weight=weight.reshape(T, 3, 2, 6),
        min_det=float(det.min()) if len(det) else 1.0,
        base_error=0.0,
    )
    object.__setattr__(fam, "base_error", _base_self_check(fam))
    return fam


def forward_error(off: LNOffset, samples: int = 6, seed: int = 1):
    """Max |x_d(u,v,w) - (x + d N̂)(r,s,t)| over random parameters, relative to the model
    size (and the same relative to max(size, |d|)).  Returns (rel_size, abs)."""
    rng = np.random.default_rng(seed)
    uvw = rng.dirichlet(np.ones(3), size=samples)
    xd = off.evaluate(uvw)  # (T, 3, 2, M, 3)
    rst = off.base_parameters(uvw)
    s = off.family.surface
    from ..bernstein import tri_basis

    B = tri_basis(4, rst)  # (T, 3, 2, M, 15)
    x = np.einsum("tlqmn,tlnd->tlqmd", B, s.patches)
    N = np.einsum("tlqmk,tlkd->tlqmd", rst, s.patch_normals)
    ref = x + off.distance * N / np.linalg.norm(N, axis=-1, keepdims=True)
    err = float(np.abs(xd - ref).max()) if xd.size else 0.0
    size = max(s.bbox_diagonal(), 1e-300)
    return err / max(size, abs(off.distance)), err


def _base_self_check(fam: OffsetFamily, limit: int = 2048) -> float:
    """d = 0 must reproduce the base (the Remark after (45)): max relative deviation on a
    spread subset of the elements (the tests check every element)."""
    T = fam.D.shape[0]
    pick = np.unique(np.linspace(0, T - 1, min(T, limit)).astype(int))
    sub = OffsetFamily(fam.surface, fam.A[pick], fam.Bd[pick], fam.D[pick], fam.subst[pick],
                       fam.weight[pick], fam.min_det, 0.0)
    object.__setattr__(sub, "surface", _SubSurface(fam.surface, pick))
    return forward_error(sub.at(0.0), samples=3)[0]


class _SubSurface:
    """The few attributes of an LNSurface that forward_error needs, for some elements."""

    def __init__(self, surface, pick):
        self.patches = surface.patches[pick]
        self.patch_normals = surface.patch_normals[pick]
        self._size = surface.bbox_diagonal()

    def bbox_diagonal(self):
        return self._size


def offset_surface(surface, distance: float) -> LNOffset:
    """Exact offset of ``surface`` at ``distance`` (builds the family once)."""
    return offset_family(surface).at(distance)
