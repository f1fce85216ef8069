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

from ..bernstein import idx as bz_idx
from ..bernstein import multinomials, tri_basis, tri_eval, tri_indices
from ..bernstein import tri_product as _prod
from .sphere import spherical_triangle_patches

DEG = 10
APPROX_TOL = 1e-6  # default tolerance of approximated offset faces (× the surface's size)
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
    """Offsets of an LN surface at every distance: exact rational data for its rational
    elements (LN elements with linearly independent vertex normals, Section 5); planar
    elements are translated (exact) and the others approximated
    (:mod:`.offset_approx`) when an offset is built.

    Attributes:
        surface: the base LNSurface.
        A: (R, 3, 2, 66, 3) W·X; Bd: (R, 3, 2, 66, 3) Σ⁴·U; D: (R, 3, 2, 66) W·Σ⁴ — the
            numerator of the offset at distance d is A + d·Bd, the denominator D
            (degree-10 triangular Bernstein coefficients; pieces 0 = R, 1 = B), for the
            R rational elements ``rational``.
        subst: (R, 3, 2, 6, 3) (ρ, σ, τ) of each piece; weight: (R, 3, 2, 6) its W.
        min_det: smallest |det(a1, a2, a3)| of the unit vertex normals (rational ones).
        base_error: max |x_0 - x| / size of the d = 0 self-check at sample points.
        rational: (R,) indices of the rational elements (all elements of a pure LN
            surface without parabolic ones).
    """

    surface: object
    A: np.ndarray
    Bd: np.ndarray
    D: np.ndarray
    subst: np.ndarray
    weight: np.ndarray
    min_det: float
    base_error: float
    rational: np.ndarray | None = None
    ruled: object = None  # :class:`.offset_ruled.RuledOffsets` of the cylinder elements

    def __post_init__(self):
        if self.rational is None:
            object.__setattr__(self, "rational", np.arange(self.D.shape[0]))

    @property
    def planar(self) -> np.ndarray:
        """(T,) bool: exact planar elements (a constant normal: offset = translation)."""
        return planar_elements(self.surface)

    @property
    def chart(self):
        """:class:`~.offset_chart.ChartFaces` of the rational sub-patches (3·R, in element
        order), computed once: the single-face form written to the shell."""
        cached = self.__dict__.get("_chart")
        if cached is None and len(self.rational):
            from .offset_chart import chart_faces

            s = self.surface
            cached = chart_faces(s.patches[self.rational].reshape(-1, 15, 3),
                                 s.patch_normals[self.rational].reshape(-1, 3, 3))
            object.__setattr__(self, "_chart", cached)
        return cached

    @property
    def approximate(self) -> np.ndarray:
        """(T,) bool: elements whose offset is approximated."""
        out = ~self.planar
        out[self.rational] = False
        if self.ruled is not None:
            out[self.ruled.elements] = False
        return out

    @property
    def ruled_elements(self) -> np.ndarray:
        """(K,) the cylinder elements with an exact offset (:mod:`.offset_ruled`)."""
        return np.zeros(0, np.int64) if self.ruled is None else self.ruled.elements

    def at(self, distance: float, approx_tol: float = APPROX_TOL) -> LNOffset:
        """The offset at ``distance`` (positive along the normals); ``approx_tol``: the
        tolerance of its approximated faces, relative to the surface's size."""
        return LNOffset(self, float(distance), float(approx_tol))


@dataclass(frozen=True)
class LNOffset:
    """The exact offset at one distance: rational degree-10 triangular Bézier patches."""

    family: OffsetFamily
    distance: float
    approx_tol: float = APPROX_TOL  # approximated faces refined to this × size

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
        """(r, s, t) of the base sub-patch for offset parameters (u, v, w) -> (R,3,2,M,3)."""
        rho = tri_eval(self.family.subst, uvw, 2)
        return rho / rho.sum(axis=-1, keepdims=True)

    def sample(self, rst: np.ndarray) -> np.ndarray:
        """x + d·N̂ of every sub-patch at base parameters rst (M, 3) -> (T, 3, M, 3): the
        offset by its definition (what the exact and the approximate faces represent)."""
        from .offset_approx import offset_points

        s = self.family.surface
        T = s.n_elements
        r = np.broadcast_to(np.asarray(rst, float), (3 * T,) + np.shape(rst))
        return offset_points(s.patches.reshape(-1, 15, 3), r, self.distance).reshape(
            T, 3, len(rst), 3)

    @property
    def approx_error(self) -> float:
        """Largest measured error of the approximated faces (0 when there are none)."""
        from .offset_shell import approximate_part

        part = approximate_part(self)
        return float(part.max_error) if part is not None else 0.0

    def to_shell_description(self, name: str | None = None, single_face: bool = True):
        """Kernel-neutral shell of (10, 10) faces: rational exact ones (one trimmed face
        per sub-patch, or two collapsed ones with ``single_face=False``), translated
        planar ones and approximate ones (see :mod:`.offset_shell`)."""
        from .offset_shell import offset_shell_description

        nm = name if name is not None else f"offset {self.distance:g}"
        return offset_shell_description(self, name=nm, single_face=single_face)

    def self_intersections(self, samples: int = 16, seed: int = 0) -> np.ndarray:
        """Elements where the offset is singular or reversed: 1 − d·κᵢ ≤ 0 for a principal
        curvature κᵢ somewhere (κ > 0 where the surface bends towards its normal, so an
        offset towards the centre of curvature by d ≥ 1/κ folds).

        Both principal curvatures are tested (the sign of the offset Jacobian alone,
        (1 − dκ₁)(1 − dκ₂), misses offsets beyond both radii).  The curvatures come from
        the exact first and second derivatives, sampled at random points of every
        sub-patch plus its corners (a sampled test, not a bound).
        """
        cache = self.__dict__.setdefault("_self_intersections", {})
        if (samples, seed) not in cache:  # (the shell's approximate faces ask too)
            s = self.family.surface
            rng = np.random.default_rng(seed)
            rst = np.vstack([rng.dirichlet(np.ones(3), size=samples),
                             np.eye(3) * 0.98 + 0.0066])
            k1, k2 = principal_curvatures(s.patches, rst)
            d = self.distance
            bad = ((1 - d * k1) <= 0) | ((1 - d * k2) <= 0)
            cache[(samples, seed)] = np.nonzero(bad.any(axis=(1, 2)))[0]
        return cache[(samples, seed)].copy()


    def global_overlaps(self, level: int = 3, neighbours: int = 4,
                        local: np.ndarray | None = None) -> np.ndarray:
        """Elements whose offset points come closer than |d| to the base surface (a global
        self-intersection: the surface bends back within |d| -- a thin blade, a narrow
        groove -- although 1 − d·κ > 0 everywhere, so :meth:`self_intersections` finds
        nothing).  The offset is still exact (x + d·N̂), but its points there are not at
        distance |d| from the part: a tool-centre surface needs trimming.

        Every offset point (a level-``level`` grid on every sub-patch) is projected onto
        the sub-patches of other elements whose samples are near it (Gauss–Newton from the
        nearest samples).  An element is reported only where a base point closer than
        |d| − (1e-9·|d| + 1e-11·size) was found, so never without proof; an overlap can be
        missed only where the projection misses it.  Elements where the offset is locally
        singular (:meth:`self_intersections`, reported by that; pass its result as
        ``local`` where it is at hand) are left out.
        """
        from scipy.spatial import cKDTree

        s = self.family.surface
        d = abs(float(self.distance))
        T = s.n_elements
        if d == 0 or T == 0:
            return np.zeros(0, dtype=np.int64)
        rst = _grid_barycentrics(level)
        M = len(rst)
        base = s.evaluate(rst).reshape(-1, 3)  # (T·3·M, 3), sample j on patch j // M
        q = self.sample(rst).reshape(-1, 3)
        owner = np.arange(3 * T * M) // (3 * M)  # element of each sample / offset point
        corners = s.patches.reshape(3 * T, 15, 3)[:, [bz_idx(4, 4, 0, 0), bz_idx(4, 0, 4, 0),
                                                      bz_idx(4, 0, 0, 4)]]
        h = np.linalg.norm(corners - corners[:, [1, 2, 0]], axis=2).max(axis=1) / level
        k = min(neighbours, len(base))
        r, idx = cKDTree(base).query(q, k=k)
        r, idx = r.reshape(len(q), k), idx.reshape(len(q), k)
        margin = 1e-9 * d + 1e-11 * max(s.bbox_diagonal(), 1e-300)
        close = (r < d - margin).any(axis=1)
        # candidates: samples of other elements near enough that their patch may hold a
        # point closer than |d| (the samples cover a patch within ~0.6 h); within its own
        # element an offset is regular where 1 − d·κ > 0 (:meth:`self_intersections`)
        local = self.self_intersections() if local is None else np.asarray(local, np.int64)
        open_ = ~np.isin(owner, owner[close]) & ~np.isin(owner, local)
        cand = (owner[idx] != owner[:, None]) & (r < d + 0.6 * h[idx // M]) & open_[:, None]
        pi, pk = np.nonzero(cand)  # (k columns by distance: the first per patch is nearest)
        j = idx[pi, pk]
        _, first = np.unique(pi * (3 * T) + j // M, return_index=True)  # one per patch
        pi, j = pi[first], j[first]
        if len(pi):
            dist = _project_distance(s.patches.reshape(-1, 15, 3)[j // M], q[pi], rst[j % M])
            np.logical_or.at(close, pi, dist < d - margin)
        return np.setdiff1d(np.unique(owner[close]), local)


def _project_distance(patches: np.ndarray, points: np.ndarray, rst: np.ndarray,
                      iterations: int = 5) -> np.ndarray:
    """Distance from each point (n, 3) to a point of its quartic sub-patch (n, 15, 3)
    found by Gauss–Newton from ``rst`` (n, 3), kept inside the triangle: an upper bound
    of the distance to the patch (exact at an interior foot point)."""
    from ..bernstein import derivative_matrices

    D1, D2, _ = derivative_matrices(4)
    d1 = np.einsum("ab,pbd->pad", D1, patches)
    d2 = np.einsum("ab,pbd->pad", D2, patches)
    e1, e2 = np.array([0.0, -1.0, 1.0]), np.array([1.0, 0.0, -1.0])  # directions of x_1, x_2
    w = np.asarray(rst, float).copy()
    best = np.full(len(points), np.inf)
    for _ in range(iterations + 1):
        x = np.einsum("pn,pnd->pd", tri_basis(4, w), patches)
        res = x - points
        best = np.minimum(best, np.linalg.norm(res, axis=1))
        B3 = tri_basis(3, w)
        x1 = np.einsum("pn,pnd->pd", B3, d1)
        x2 = np.einsum("pn,pnd->pd", B3, d2)
        a11, a12, a22 = (x1 * x1).sum(1), (x1 * x2).sum(1), (x2 * x2).sum(1)
        g1, g2 = (x1 * res).sum(1), (x2 * res).sum(1)
        det = a11 * a22 - a12 * a12
        ok = np.abs(det) > 1e-300
        det = np.where(ok, det, 1.0)
        du = np.where(ok, -(a22 * g1 - a12 * g2) / det, 0.0)
        dv = np.where(ok, -(a11 * g2 - a12 * g1) / det, 0.0)
        w = w + du[:, None] * e1 + dv[:, None] * e2
        w = np.clip(w, 0.0, None)
        w /= np.maximum(w.sum(axis=1, keepdims=True), 1e-300)
    return best


def _grid_barycentrics(n: int) -> np.ndarray:
    """(M, 3) barycentrics (i, j, k)/n of the level-n grid of a triangle."""
    return np.array([(i, j, n - i - j) for i in range(n + 1) for j in range(n + 1 - i)],
                    float) / n


def principal_curvatures(patches: np.ndarray, rst: np.ndarray):
    """Principal curvatures (..., 3, M) twice (κ₁ ≤ κ₂) of quartic sub-patches
    (..., 3, 15, 3) at barycentrics rst (M, 3), signed against the derivative normal
    x_1 × x_2 (κ > 0: bending towards it)."""
    from ..bernstein import derivative_matrices

    D1, D2, _ = derivative_matrices(4)
    E1, E2, _ = derivative_matrices(3)
    B3, B2 = tri_basis(3, rst), tri_basis(2, rst)
    d1 = np.einsum("ab,...bd->...ad", D1, patches)
    d2 = np.einsum("ab,...bd->...ad", D2, patches)
    x1 = np.einsum("mn,...nd->...md", B3, d1)
    x2 = np.einsum("mn,...nd->...md", B3, d2)
    x11 = np.einsum("mn,nb,...bd->...md", B2, E1, d1)
    x12 = np.einsum("mn,nb,...bd->...md", B2, E2, d1)
    x22 = np.einsum("mn,nb,...bd->...md", B2, E2, d2)
    n = np.cross(x1, x2)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    E = np.sum(x1 * x1, -1)
    F = np.sum(x1 * x2, -1)
    G = np.sum(x2 * x2, -1)
    L = np.sum(x11 * n, -1)
    M = np.sum(x12 * n, -1)
    N = np.sum(x22 * n, -1)
    det = E * G - F * F
    H = (E * N - 2 * F * M + G * L) / (2 * det)  # mean curvature
    K = (L * N - M * M) / det
    disc = np.sqrt(np.maximum(H * H - K, 0.0))
    return H - disc, H + disc


def planar_elements(surface) -> np.ndarray:
    """(T,) bool: exact elements whose three corner normals are parallel (flat patches)."""
    cn = surface.corner_normals
    a = np.linalg.norm(np.cross(cn[:, 0], cn[:, 1]), axis=1)
    b = np.linalg.norm(np.cross(cn[:, 0], cn[:, 2]), axis=1)
    return np.asarray(surface.exact, bool) & (a < 1e-12) & (b < 1e-12)


def rational_elements(surface) -> np.ndarray:
    """(T,) bool: LN elements with an exact rational offset (no parabolic sub-patch)."""
    det = sub_patch_normal_dets(surface).reshape(-1, 3).min(axis=1)
    return np.asarray(surface.exact, bool) & (det >= PARABOLIC_DET) & ~planar_elements(surface)


def sub_patch_normal_dets(surface) -> np.ndarray:
    """|det| of the unit vertex normals of every sub-patch, (3T,): below PARABOLIC_DET
    there is no Gramian ellipsoid, so no exact offset."""
    pn = surface.patch_normals.reshape(-1, 3, 3)
    unit = pn / np.linalg.norm(pn, axis=-1, keepdims=True)
    return np.abs(np.linalg.det(unit))


def offset_family(surface, ruled: bool = True) -> OffsetFamily:
    """Build the offset family of an LN surface: exact rational data for every rational
    element (both pieces of every sub-patch) and, with ``ruled``, for the cylinder elements
    (:mod:`.offset_ruled`); planar elements are translated and the rest (fallback and
    other parabolic elements, Remark 1 after Corollary 7) approximated when an offset is
    built."""
    rat = np.nonzero(rational_elements(surface))[0]
    R = len(rat)
    pn = surface.patch_normals[rat].reshape(-1, 3, 3)  # (3R, 3, 3): n1, n2, n3
    det = np.abs(np.linalg.det(pn / np.linalg.norm(pn, axis=-1, keepdims=True))) if R else \
        np.zeros(0)
    P = len(pn)
    A = np.empty((P, 2, 66, 3))
    Bd = np.empty((P, 2, 66, 3))
    D = np.empty((P, 2, 66))
    subst = np.empty((P, 2, 6, 3))
    weight = np.empty((P, 2, 6))
    b = surface.patches[rat].reshape(-1, 15, 3)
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
        A=A.reshape(R, 3, 2, 66, 3),
        Bd=Bd.reshape(R, 3, 2, 66, 3),
        D=D.reshape(R, 3, 2, 66),
        subst=subst.reshape(R, 3, 2, 6, 3),
        weight=weight.reshape(R, 3, 2, 6),
        min_det=float(det.min()) if len(det) else 1.0,
        base_error=0.0,
        rational=rat,
    )
    object.__setattr__(fam, "base_error", _base_self_check(fam) if R else 0.0)
    if ruled:
        from .offset_ruled import cylinder_offsets

        object.__setattr__(fam, "ruled", cylinder_offsets(surface, rat))
    return fam


def forward_error(off: LNOffset, samples: int = 6, seed: int = 1):
    """Max |x_d(u,v,w) - (x + d N̂)(r,s,t)| over random parameters, relative to the model
    size (and the same relative to max(size, |d|)).  Returns (rel_size, abs)."""
    rng = np.random.default_rng(seed)
    uvw = rng.dirichlet(np.ones(3), size=samples)
    xd = off.evaluate(uvw)  # (T, 3, 2, M, 3)
    rst = off.base_parameters(uvw)
    s = off.family.surface
    rat = off.family.rational
    from ..bernstein import tri_basis

    B = tri_basis(4, rst)  # (R, 3, 2, M, 15)
    x = np.einsum("tlqmn,tlnd->tlqmd", B, s.patches[rat])
    N = np.einsum("tlqmk,tlkd->tlqmd", rst, s.patch_normals[rat])
    ref = x + off.distance * N / np.linalg.norm(N, axis=-1, keepdims=True)
    err = float(np.abs(xd - ref).max()) if xd.size else 0.0
    size = max(s.bbox_diagonal(), 1e-300)
    ruled = getattr(off.family, "ruled", None)
    if ruled is not None:  # the cylinder elements' faces (O2) at this distance
        from .offset_ruled import ruled_self_check

        err = max(err, float(ruled_self_check(s, ruled, size, samples, seed + 1,
                                              distances=(off.distance,)).max()))
    return err / max(size, abs(off.distance)), err


def _base_self_check(fam: OffsetFamily, limit: int = 2048) -> float:
    """d = 0 must reproduce the base (the Remark after (45)): max relative deviation on a
    spread subset of the elements (the tests check every element)."""
    T = fam.D.shape[0]
    pick = np.unique(np.linspace(0, T - 1, min(T, limit)).astype(int))
    sub = OffsetFamily(fam.surface, fam.A[pick], fam.Bd[pick], fam.D[pick], fam.subst[pick],
                       fam.weight[pick], fam.min_det, 0.0)
    object.__setattr__(sub, "surface", _SubSurface(fam.surface, fam.rational[pick]))
    return forward_error(sub.at(0.0), samples=3)[0]


class _SubSurface:
    """The few attributes of an LNSurface that forward_error needs, for some elements."""

    def __init__(self, surface, pick):
        self.patches = surface.patches[pick]
        self.patch_normals = surface.patch_normals[pick]
        self._size = surface.bbox_diagonal()

    def bbox_diagonal(self):
        return self._size


def offset_surface(surface, distance: float, approx_tol: float = APPROX_TOL) -> LNOffset:
    """Exact offset of ``surface`` at ``distance`` (builds the family once); the elements
    without a rational offset are approximated within ``approx_tol`` × size where the
    offset is regular (:mod:`.offset_approx`)."""
    return offset_family(surface).at(distance, approx_tol)
