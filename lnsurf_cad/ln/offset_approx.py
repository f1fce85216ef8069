"""Approximate offsets of the elements without an exact rational one.

Fallback elements (:mod:`.fallback`) are not LN patches, and parabolic LN elements have no
Gramian ellipsoid (Section 5 needs linearly independent vertex normals), so their offsets
x + d·N̂ are not rational.  Each of their sub-patches gets one polynomial face of bidegree
(10, 10) -- the degree of the exact offsets, so that every edge of an offset body is a
degree-10 Bézier curve -- over the unit square mapped onto the sub-patch's triangle by

    (r, s, t) = ((1 − y)(1 − φ(x)), (1 − y) φ(x), y),

with the side y = 1 collapsed to the element centre (as the exact offset faces).  φ is
the identity, except on an outer edge shared with an element that has an exact offset:
there φ is that element's reparametrisation of the edge (the quadratic rational map of
its patch R, Jüttler–Sampoli (35)), so that the two faces use the same parameter along
the shared edge and the exact edge curve can serve both (within the fit error).

Fitting (least squares, constant matrices for all faces):

* every boundary curve is fitted once -- an inner edge for both its sub-patches, an outer
  edge for both elements on it -- with its end points exact (the offsets of the vertices
  along their normals and of the element centre), so approximate faces meet exactly;
* the interior poles are fitted with the boundary fixed.

The error is measured against x + d·N̂ at random points of every face (the same
parameters, so it bounds the distance between the two surfaces) and reported.

**Refinement to the tolerance.**  A face whose error is above the offset tolerance
(``--offset-tol``) becomes a degree-10 B-spline with 2, 4, 8 or 16 uniform spans per
direction (simple interior knots, the first count that meets it, else the best): its four
sides are the same degree-10 Bézier curves as before, written with the interior knots
(knot insertion is exact: the spline space holds every polynomial of degree 10), so it
still shares its edges with its neighbours; only its interior poles are fitted again, to
a denser sample grid.  Near a sub-patch corner where the fallback element's normal turns
fast the single (10, 10) face was 1e-5–1e-4 × size off; the spans bring it down by
several orders (measured in ``docs/real-meshes.md``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from ..bernstein import bernstein_1d, derivative_matrices, idx, tri_basis
from ..bspline import basis_matrix

DEG = 10
IDENTITY_PHI = np.array([[1.0, 0.0], [0.5, 0.5], [0.0, 1.0]])  # (ρ, σ): φ(x) = x
_N_FIT = 2 * DEG + 3  # samples per direction
_N_TEST = 8  # random test points per face and direction (measured error)
REFINE_SPANS = (2, 4, 8, 16)  # uniform spans per direction tried on a face above the tolerance


def _unit(x):
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-300)


def offset_points(patches: np.ndarray, rst: np.ndarray, distance: float) -> np.ndarray:
    """x + d·N̂ of quartic sub-patches (P, 15, 3) at barycentrics shared by all (M, 3) or
    per patch (P, M, 3)."""
    D1, D2, _ = derivative_matrices(4)
    d1 = np.einsum("ab,pbd->pad", D1, patches)
    d2 = np.einsum("ab,pbd->pad", D2, patches)
    if rst.ndim == 2:  # one basis for all patches: matrix products
        B4, B3 = tri_basis(4, rst), tri_basis(3, rst)
        x = np.matmul(B4, patches)
        x1, x2 = np.matmul(B3, d1), np.matmul(B3, d2)
    else:
        B4, B3 = tri_basis(4, rst), tri_basis(3, rst)
        x = np.einsum("pmn,pnd->pmd", B4, patches)
        x1 = np.einsum("pmn,pnd->pmd", B3, d1)
        x2 = np.einsum("pmn,pnd->pmd", B3, d2)
    return x + distance * _unit(np.cross(x1, x2))


def _samples(patches, x, y, phi_coeffs, distance):
    """(A, L, M, 3) offset samples at the square points (x, y) (M,) of every face, with
    the faces' outer-edge maps; faces with the identity map share one basis."""
    Aq, L = patches.shape[:2]
    flat_p = patches.reshape(Aq * L, 15, 3)
    flat_phi = phi_coeffs.reshape(Aq * L, 3, 2)
    ident = np.all(flat_phi == IDENTITY_PHI, axis=(1, 2))
    out = np.empty((Aq * L, len(x), 3))
    if ident.any():
        out[ident] = offset_points(flat_p[ident], duffy_rst(x, y), distance)
    if (~ident).any():
        rst = duffy_rst(x, y, _phi(flat_phi[~ident], x))
        out[~ident] = offset_points(flat_p[~ident], rst, distance)
    return out.reshape(Aq, L, len(x), 3)


def duffy_rst(x: np.ndarray, y: np.ndarray, phi: np.ndarray | None = None) -> np.ndarray:
    """Barycentrics (..., 3) of the square points (x, y) with the outer-edge map φ(x)."""
    p = x if phi is None else phi
    p, y = np.broadcast_arrays(p, y)
    return np.stack([(1 - y) * (1 - p), (1 - y) * p, y], axis=-1)


@cache
def _fit_matrices():
    """Sample grid, tensor basis and the boundary / interior split (constant)."""
    g = (np.arange(_N_FIT) + 0.5) / _N_FIT
    g = np.concatenate([[0.0], g, [1.0]])
    X, Y = np.meshgrid(g, g, indexing="ij")
    x, y = X.ravel(), Y.ravel()
    Bx, By = bernstein_1d(DEG, x), bernstein_1d(DEG, y)
    A = (Bx[:, :, None] * By[:, None, :]).reshape(len(x), -1)  # pole (i, j) = i*11 + j
    n = DEG + 1
    i, j = np.divmod(np.arange(n * n), n)
    boundary = (i == 0) | (i == DEG) | (j == 0) | (j == DEG)
    pinv_int = np.linalg.pinv(A[:, ~boundary])
    return x, y, A, boundary, pinv_int


@cache
def _curve_fit_matrices():
    g = np.linspace(0.0, 1.0, 2 * DEG + 3)
    B = bernstein_1d(DEG, g)
    return g, B, np.linalg.pinv(B[:, 1:-1])


def fit_curve(samples: np.ndarray) -> np.ndarray:
    """Degree-10 Bézier poles (P, 11, 3) through the end samples, least squares between;
    samples (P, 2·DEG+3, 3) at the parameters of :func:`_curve_fit_matrices`."""
    _g, B, pinv = _curve_fit_matrices()
    poles = np.empty(samples.shape[:1] + (DEG + 1, 3))
    poles[:, 0], poles[:, -1] = samples[:, 0], samples[:, -1]
    rest = samples - B[:, 0, None] * poles[:, None, 0] - B[:, -1, None] * poles[:, None, -1]
    poles[:, 1:-1] = np.matmul(pinv, rest)
    return poles


def curve_parameters() -> np.ndarray:
    return _curve_fit_matrices()[0]


@dataclass(frozen=True)
class RefinedFaces:
    """Approximate faces written as uniform B-splines of degree 10 (same sides).

    Attributes:
        spans: interior spans per direction (knots 0, 1/spans, ..., 1; simple inside).
        face: (n,) flat face indices 3·a + l into :class:`ApproxFaces`.
        poles: (n, 10 + spans, 10 + spans, 3) B-spline poles (i along x, j along y).
    """

    spans: int
    face: np.ndarray
    poles: np.ndarray

    @property
    def knots(self) -> tuple[np.ndarray, np.ndarray]:
        """Distinct knots and their multiplicities (the same in both directions)."""
        return _spline_knots(self.spans)


@dataclass(frozen=True)
class ApproxFaces:
    """Approximate offset faces, one per sub-patch of the given elements.

    Attributes:
        elements: (A,) element indices.
        poles: (A, 3, 11, 11, 3) tensor poles of sub-patch l's face (i along x, j along
            y; row j = 10 collapsed to the centre); its sides are those of every face.
        error: (A, 3) measured max |face − (x + d·N̂)| at random points (of the refined
            face where there is one).
        refined: faces above the tolerance written with interior knots instead.
    """

    elements: np.ndarray
    poles: np.ndarray
    error: np.ndarray
    refined: tuple[RefinedFaces, ...] = ()

    def bezier_faces(self) -> np.ndarray:
        """(k,) flat face indices 3·a + l of the faces written as single (10, 10) spans."""
        keep = np.ones(self.error.size, dtype=bool)
        for r in self.refined:
            keep[r.face] = False
        return np.nonzero(keep)[0]


def fit_faces(patches: np.ndarray, distance: float, phi_coeffs: np.ndarray,
              boundary: dict) -> ApproxFaces:
    """Fit the faces of sub-patches with given boundary curves.

    Args:
        patches: (A, 3, 15, 3) quartic sub-patches.
        distance: offset distance d.
        phi_coeffs: (A, 3, 3, 2) outer-edge maps φ of every face, as quadratic rational
            (ρ, σ) coefficients: φ = σ/(ρ+σ) with ρ, σ quadratic Bézier in x (the
            identity is ρ = (1, ½, 0), σ = (0, ½, 1)).
        boundary: ``outer`` (A, 3, 11, 3), ``inner_s`` (A, 3, 11, 3) (side x = 1, from the
            s-vertex up to the centre), ``inner_r`` (A, 3, 11, 3) (side x = 0, from the
            r-vertex up to the centre) and ``centre`` (A, 3).
    """
    x, y, A, bnd, pinv_int = _fit_matrices()
    Aq, L = patches.shape[:2]
    n = DEG + 1
    P = np.zeros((Aq, L, n, n, 3))
    P[:, :, :, 0] = boundary["outer"]
    P[:, :, n - 1, :] = boundary["inner_s"]
    P[:, :, 0, :] = boundary["inner_r"]
    P[:, :, :, n - 1] = boundary["centre"][:, None, None, :]
    samples = _samples(patches, x, y, phi_coeffs, distance)
    flat = P.reshape(Aq, L, n * n, 3)
    rest = samples - np.matmul(A[:, bnd], flat[:, :, bnd])
    flat[:, :, ~bnd] = np.matmul(pinv_int, rest)
    P = flat.reshape(Aq, L, n, n, 3)
    return ApproxFaces(np.arange(Aq), P, _measure(patches, distance, phi_coeffs, P))


def _spline_knots(spans: int) -> tuple[np.ndarray, np.ndarray]:
    knots = np.linspace(0.0, 1.0, spans + 1)
    mults = np.ones(spans + 1, dtype=np.int64)
    mults[[0, -1]] = DEG + 1
    return knots, mults


@cache
def _spline_matrices(spans: int):
    """Sample grid, tensor basis, boundary split and the Bézier-to-spline map of a side."""
    knots, mults = _spline_knots(spans)
    n = DEG + spans
    m = 2 * n + 3
    g = np.concatenate([[0.0], (np.arange(m) + 0.5) / m, [1.0]])
    X, Y = np.meshgrid(g, g, indexing="ij")
    x, y = X.ravel(), Y.ravel()
    A = (basis_matrix(knots, mults, DEG, x)[:, :, None]
         * basis_matrix(knots, mults, DEG, y)[:, None, :]).reshape(len(x), -1)
    i, j = np.divmod(np.arange(n * n), n)
    boundary = (i == 0) | (i == n - 1) | (j == 0) | (j == n - 1)
    pinv_int = np.linalg.pinv(A[:, ~boundary])
    tc = np.linspace(0.0, 1.0, 4 * n)
    to_spline = np.linalg.lstsq(basis_matrix(knots, mults, DEG, tc), bernstein_1d(DEG, tc),
                                rcond=None)[0]  # (n, 11): exact (knot insertion)
    return x, y, A, boundary, pinv_int, to_spline


def refine_faces(patches: np.ndarray, distance: float, phi_coeffs: np.ndarray,
                 faces: ApproxFaces, tol: float, elements: np.ndarray | None = None
                 ) -> ApproxFaces:
    """Faces with an error above ``tol`` (absolute) written with interior knots.

    Each such face (of the ``elements`` mask (A,), default all) is fitted again with
    REFINE_SPANS uniform spans per direction, its sides fixed (the Bézier sides of
    ``faces``, knot-inserted), until it is within ``tol``; a face that never is keeps its
    best fit.  Returns the new faces."""
    flat_err = faces.error.reshape(-1).copy()
    allowed = np.ones(faces.error.shape, dtype=bool)
    if elements is not None:
        allowed[~np.asarray(elements, bool)] = False
    todo = np.nonzero((flat_err > tol) & allowed.reshape(-1))[0]
    if len(todo) == 0:
        return faces
    flat_P = faces.poles.reshape(-1, DEG + 1, DEG + 1, 3)
    flat_patch = patches.reshape(-1, 15, 3)
    flat_phi = phi_coeffs.reshape(-1, 3, 2)
    best_spans = np.zeros(len(flat_err), dtype=np.int64)
    fits = {}  # spans -> (faces tried, their poles), faces ascending
    for spans in REFINE_SPANS:
        if len(todo) == 0:
            break
        poles = _fit_spline(flat_patch[todo], distance, flat_phi[todo], flat_P[todo], spans)
        err = _measure(flat_patch[todo, None], distance, flat_phi[todo, None],
                       poles[:, None], spans)[:, 0]
        better = err < flat_err[todo]
        best_spans[todo[better]] = spans
        flat_err[todo[better]] = err[better]
        fits[spans] = (todo, poles)
        todo = todo[flat_err[todo] > tol]
    refined = []
    for spans, (tried, poles) in fits.items():
        sel = np.nonzero(best_spans == spans)[0]
        if len(sel):
            refined.append(RefinedFaces(spans, sel, poles[np.searchsorted(tried, sel)]))
    return ApproxFaces(faces.elements, faces.poles, flat_err.reshape(faces.error.shape),
                       tuple(refined))


def _fit_spline(patches, distance, phi, bezier, spans):
    """(n, 10+spans, 10+spans, 3) poles: sides from the Bézier poles, interior fitted."""
    x, y, A, bnd, pinv_int, C = _spline_matrices(spans)
    n = DEG + spans
    Q = np.zeros((len(patches), n, n, 3))
    Q[:, :, 0] = np.einsum("ab,fbd->fad", C, bezier[:, :, 0])
    Q[:, :, n - 1] = np.einsum("ab,fbd->fad", C, bezier[:, :, DEG])
    Q[:, 0, :] = np.einsum("ab,fbd->fad", C, bezier[:, 0, :])
    Q[:, n - 1, :] = np.einsum("ab,fbd->fad", C, bezier[:, DEG, :])
    samples = _samples(patches[:, None], x, y, phi[:, None], distance)[:, 0]
    flat = Q.reshape(len(patches), n * n, 3)
    rest = samples - np.matmul(A[:, bnd], flat[:, bnd])
    flat[:, ~bnd] = np.matmul(pinv_int, rest)
    return flat.reshape(len(patches), n, n, 3)


def _phi(phi_coeffs, x):
    """φ(x) = σ/(ρ + σ) of quadratic (ρ, σ) Bézier coefficients (..., 3, 2)."""
    B2 = bernstein_1d(2, x)  # (M, 3)
    rho = np.einsum("mk,...k->...m", B2, phi_coeffs[..., 0])
    sig = np.einsum("mk,...k->...m", B2, phi_coeffs[..., 1])
    return sig / (rho + sig)




def _measure(patches, distance, phi_coeffs, P, spans: int = 1):
    """(A, L) max |face − (x + d·N̂)| at random points of tensor faces P (A, L, n, n, 3)
    of degree 10 with ``spans`` uniform spans (1: the Bézier faces)."""
    rng = np.random.default_rng(7)
    xt, yt = rng.random(_N_TEST**2), rng.random(_N_TEST**2)
    exact = _samples(patches, xt, yt, phi_coeffs, distance)
    if spans == 1:
        Bx, By = bernstein_1d(DEG, xt), bernstein_1d(DEG, yt)
    else:
        knots, mults = _spline_knots(spans)
        Bx, By = basis_matrix(knots, mults, DEG, xt), basis_matrix(knots, mults, DEG, yt)
    T2 = (Bx[:, :, None] * By[:, None, :]).reshape(len(xt), -1)
    n = P.shape[2]
    fit = np.matmul(T2, P.reshape(P.shape[:2] + (n * n, 3)))
    return np.linalg.norm(fit - exact, axis=-1).max(axis=2)


def centre_offsets(patches: np.ndarray, distance: float) -> np.ndarray:
    """(A, 3) offset of every element centre (sub-patch 0's t-vertex)."""
    return offset_points(patches[:, 0], np.array([[0.0, 0.0, 1.0]]), distance)[:, 0]


def inner_edge_samples(patches: np.ndarray, distance: float, l: int) -> np.ndarray:
    """(A, M, 3) offset samples of the inner edge r = 0 of sub-patch l, from its s-vertex
    (y = 0) to the centre (y = 1) -- the x = 1 side of sub-patch l's face."""
    g = curve_parameters()
    return offset_points(patches[:, l], np.stack([0 * g, 1 - g, g], axis=1), distance)


def outer_edge_samples(patches_l: np.ndarray, distance: float, phi_coeffs) -> np.ndarray:
    """(A, M, 3) offset samples along the outer edges (r-vertex → s-vertex, parameter x
    mapped by φ) of sub-patches (A, 15, 3)."""
    g = curve_parameters()
    samples = _samples(patches_l[:, None], g, np.zeros_like(g), phi_coeffs[:, None], distance)
    return samples[:, 0]


def centre_index() -> int:
    return idx(4, 0, 0, 4)
