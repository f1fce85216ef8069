"""Measured exactness figures of a built surface (used by the CLI summary and the tests).

Every figure is measured on the surface's own Bézier data, independently of how it was
built: positions and normals at the mesh vertices, the normal angle across every shared
edge (mesh edges and the inner edges of the macro elements), and the angle between each
sub-patch's normal (from its derivatives) and its linear normal field.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .bernstein import derivative_matrices, tri_eval


@dataclass(frozen=True)
class Exactness:
    """Measured maxima (lengths relative to the model size, angles in radians)."""

    interpolation_error: float  # max |x(vertex) - v| / size
    normal_angle: float  # max angle between surface normal and given normal at vertices
    g1_angle: float  # max normal angle across shared edges (sampled)
    position_gap: float  # max |x_left - x_right| / size along shared edges
    ln_angle: float  # max angle between x_1 × x_2 and the linear normal field N
    samples_per_edge: int


def _points_normals(patches, rst):
    """Positions and derivative normals of selected patches at per-patch parameters.

    Args:
        patches: (P, 15, 3) control points.
        rst: (P, M, 3) barycentric parameters.
    """
    from .bernstein import tri_basis

    B4 = tri_basis(4, rst)  # (P, M, 15)
    B3 = tri_basis(3, rst)  # (P, M, 10)
    D1, D2, _ = derivative_matrices(4)
    x = np.einsum("pmn,pnd->pmd", B4, patches)
    x1 = np.einsum("pmn,pnd->pmd", B3, np.einsum("ab,pbd->pad", D1, patches))
    x2 = np.einsum("pmn,pnd->pmd", B3, np.einsum("ab,pbd->pad", D2, patches))
    n = np.cross(x1, x2)
    # a singular point gives NaN, which fails every bound it enters (the corners of a
    # planar region's flat facets can be singular: they are masked where measured)
    with np.errstate(invalid="ignore", divide="ignore"):
        return x, n / np.linalg.norm(n, axis=-1, keepdims=True)


def _angle(a, b):
    """Angle between unit vectors, accurate for tiny angles."""
    return 2 * np.arctan2(np.linalg.norm(a - b, axis=-1), np.linalg.norm(a + b, axis=-1))


def measure_ln(surface, samples_per_edge: int = 9) -> Exactness:
    """Measure the exactness of an :class:`~lnsurf_cad.ln.surface.LNSurface`."""
    P = surface.patches  # (T, 3, 15, 3)
    T = surface.n_elements
    size = max(surface.bbox_diagonal(), 1e-300)
    # interpolation and normals at the mesh vertices: corner r of sub-patch l is v[(l+1)%3]
    rst0 = np.broadcast_to([[1.0, 0.0, 0.0]], (3 * T, 1, 3))
    x, n = _points_normals(P.reshape(-1, 15, 3), rst0)
    corner = surface.faces[:, [1, 2, 0]].ravel()
    interp = np.linalg.norm(x[:, 0] - surface.vertices[corner], axis=1).max() / size
    cn = surface.corner_normals[:, [1, 2, 0]].reshape(-1, 3)  # each side its own normal
    cn = cn / np.linalg.norm(cn, axis=1, keepdims=True)
    # an element of a planar region is written as part of one trimmed plane face (its
    # normal is the plane's, exactly); its patches are not output geometry (a flat facet
    # bounded by crease curves may have a reflex corner that no triangular patch spans)
    patch_geometry = np.asarray(surface.region) < 0
    at = np.repeat(patch_geometry, 3)
    nang = _angle(n[at, 0], cn[at]).max(initial=0.0)

    u = (np.arange(samples_per_edge) + 0.5) / samples_per_edge
    g1, gap = 0.0, 0.0
    # shared mesh edges: sub-patch k of each adjacent element, edge t = 0
    from .mesh import edge_face_table

    ef = edge_face_table(surface.face_edges, len(surface.edges))
    both = (ef >= 0).all(axis=1)
    crease = np.asarray(surface.crease_edges, bool)
    if both.any():
        e = np.nonzero(both)[0]
        sides = []
        for c in range(2):
            t = ef[e, c]
            k = np.argmax(surface.face_edges[t] == e[:, None], axis=1)
            fwd = surface.face_edge_forward[t, k]
            uu = np.where(fwd[:, None], u[None, :], 1 - u[None, :])  # param from edge start
            rst = np.stack([1 - uu, uu, np.zeros_like(uu)], axis=-1)
            sides.append(_points_normals(P[t, k], rst))
        gap = max(gap, np.linalg.norm(sides[0][0] - sides[1][0], axis=-1).max() / size)
        smooth = ~crease[e]  # creases are C0 by design (each side its own normal)
        if smooth.any():
            g1 = max(g1, _angle(sides[0][1][smooth], sides[1][1][smooth]).max())
    # inner edges: r = 0 of sub-patch l against s = 0 of sub-patch l+1
    Pe = P[patch_geometry]  # (planar regions: one plane face each)
    for l in range(3):
        a = np.broadcast_to(np.stack([0 * u, 1 - u, u], axis=-1), (len(Pe), len(u), 3))
        b = np.broadcast_to(np.stack([1 - u, 0 * u, u], axis=-1), (len(Pe), len(u), 3))
        xa, na = _points_normals(Pe[:, l], a)
        xb, nb = _points_normals(Pe[:, (l + 1) % 3], b)
        gap = max(gap, np.linalg.norm(xa - xb, axis=-1).max(initial=0.0) / size)
        g1 = max(g1, _angle(na, nb).max(initial=0.0))
    # LN property inside: derivative normal parallel to the linear field
    rng = np.random.default_rng(0)
    rs = rng.dirichlet(np.ones(3), size=16)
    ex = np.asarray(surface.exact, bool) & patch_geometry
    ln = 0.0
    if ex.any():  # only LN elements have a linear normal field
        x1x2 = surface.surface_normal(rs)[ex]
        N = surface.normal_field(rs)[ex]
        ln = _angle(x1x2, N).max()
    return Exactness(float(interp), float(nang), float(g1), float(gap), float(ln), samples_per_edge)


def _triangle_rule(n: int = 6):
    """Collapsed Gauss–Legendre rule on the unit triangle: barycentric points (n², 3) and
    weights summing to 1/2 (exact for polynomials of degree 2n - 2)."""
    x, w = np.polynomial.legendre.leggauss(n)
    x, w = (x + 1) / 2, w / 2
    a, b = np.meshgrid(x, x, indexing="ij")
    wa, wb = np.meshgrid(w, w, indexing="ij")
    s = a.ravel()
    t = (b * (1 - a)).ravel()
    return np.stack([1 - s - t, s, t], axis=1), (wa * wb * (1 - a)).ravel()


def patch_areas(patches: np.ndarray, n: int = 6) -> np.ndarray:
    """(..., ) area of quartic triangular patches (..., 15, 3): ∫ |x_1 × x_2| (2)."""
    from .bernstein import tri_basis

    rst, w = _triangle_rule(n)
    D1, D2, _ = derivative_matrices(4)
    B3 = tri_basis(3, rst)  # (M, 10)
    x1 = np.einsum("ma,...ad->...md", B3, np.einsum("ab,...bd->...ad", D1, patches))
    x2 = np.einsum("ma,...ad->...md", B3, np.einsum("ab,...bd->...ad", D2, patches))
    return (np.linalg.norm(np.cross(x1, x2), axis=-1) * w).sum(axis=-1)


def sample_points(surface, n_per_patch: int = 4, seed: int = 0):
    """Random points on every sub-patch with their barycentric parameters."""
    rng = np.random.default_rng(seed)
    rst = rng.dirichlet(np.ones(3), size=n_per_patch)
    return rst, tri_eval(surface.patches, rst, 4)


def _bezier_curve_eval(poles, weights, t):
    from .bernstein import bernstein_1d

    n = poles.shape[-2] - 1
    B = bernstein_1d(n, t)  # (M, n+1)
    if weights is None:
        return np.einsum("mi,eid->emd", B, poles)
    hw = np.einsum("mi,ei,eid->emd", B, weights, poles)
    return hw / np.einsum("mi,ei->em", B, weights)[..., None]


def _bezier_surface_eval(poles, weights, uv):
    """Evaluate single-span Bézier tensor faces: poles (F, nu, nv, 3), uv (F, M, 2)."""
    from .bernstein import bernstein_1d

    nu, nv = poles.shape[1] - 1, poles.shape[2] - 1
    Bu = bernstein_1d(nu, uv[..., 0])  # (F, M, nu+1)
    Bv = bernstein_1d(nv, uv[..., 1])
    if weights is None:
        return np.einsum("fma,fmb,fabd->fmd", Bu, Bv, poles)
    hw = np.einsum("fma,fmb,fab,fabd->fmd", Bu, Bv, weights, poles)
    return hw / np.einsum("fma,fmb,fab->fm", Bu, Bv, weights)[..., None]


def block_surface_eval(blk, uv):
    """Evaluate the faces of a description block at uv (F, M, 2) -> (F, M, 3): single
    Bézier spans by Bernstein polynomials, other layouts (refined approximate offset
    faces, LINNOR's merged grids) by their B-spline basis."""
    from .bspline import basis_matrix

    lay = blk.layout
    if len(lay.knots_u) == 2 and len(lay.knots_v) == 2:
        return _bezier_surface_eval(blk.poles, blk.weights, uv)
    F, M = uv.shape[:2]
    Bu = basis_matrix(lay.knots_u, lay.mults_u, lay.degree_u, uv[..., 0].ravel())
    Bv = basis_matrix(lay.knots_v, lay.mults_v, lay.degree_v, uv[..., 1].ravel())
    Bu, Bv = Bu.reshape(F, M, -1), Bv.reshape(F, M, -1)
    if blk.weights is None:
        return np.einsum("fma,fmb,fabd->fmd", Bu, Bv, blk.poles)
    hw = np.einsum("fma,fmb,fab,fabd->fmd", Bu, Bv, blk.weights, blk.poles)
    return hw / np.einsum("fma,fmb,fab->fm", Bu, Bv, blk.weights)[..., None]


def pcurve_points(blk, t: np.ndarray) -> np.ndarray:
    """(F, L, M, 2) points of every loop slot's pcurve at edge parameters t (M,): the
    straight segments of ``pcurve_uv`` or the rational quadratics of ``pcurve_conic``."""
    if blk.pcurve_conic is not None:
        h = np.asarray(blk.pcurve_conic, float)  # (F, L, 3, 3)
        B = np.stack([(1 - t) ** 2, 2 * t * (1 - t), t ** 2], axis=1)  # (M, 3)
        q = np.einsum("mk,flkc->flmc", B, h)
        return q[..., :2] / q[..., 2:]
    a, b = blk.pcurve_uv[:, :, 0], blk.pcurve_uv[:, :, 1]  # (F, L, 2)
    return a[:, :, None, :] + (b - a)[:, :, None, :] * t[None, None, :, None]


def shell_edge_gap(desc, samples: int = 7) -> float:
    """Max distance between each face's boundary (surface at its pcurve) and the shared
    3D edge curve, over all faces and loop edges, relative to the model size.

    This is the distance at which adjacent faces meet along their common edges.
    """
    t = (np.arange(samples) + 0.5) / samples
    size = max(desc.bbox_diagonal(), 1e-300)
    worst = 0.0
    for blk in desc.blocks:
        F, L = blk.loop_edges.shape
        if F == 0:
            continue
        uv = pcurve_points(blk, t)  # (F, L, M, 2)
        xs = block_surface_eval(blk, uv.reshape(F, L * samples, 2))
        xs = xs.reshape(F, L, samples, 3)
        e = blk.loop_edges.ravel()
        w = None if desc.edge_weights is None else desc.edge_weights[e]
        xc = _bezier_curve_eval(desc.edge_poles[e], w, t).reshape(F, L, samples, 3)
        worst = max(worst, float(np.linalg.norm(xs - xc, axis=-1).max()))
    return worst / size
