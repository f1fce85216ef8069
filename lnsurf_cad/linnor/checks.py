"""Measured figures of a LINNOR surface (in the style of :func:`lnsurf_cad.checks.measure_ln`).

Everything is measured on the surface's own Bézier nets, independently of how they were
built: positions and normals at the data points, the normal angle across every shared
edge (sampled), the angle between the patch normal along every boundary and the
prescribed linear normal n ~ (N_a, ω N_b) (the LINNOR property), and the orientation of
the patch normals inside (a fold or cusp shows as a non-positive cosine).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..bernstein import bernstein_1d
from .split import piece_corners
from .surface import (
    QUAD_CORNER_UV,
    TRI_CORNER_RST,
    quad_derivatives,
    quad_points_normals,
    side_parameters,
    tri_derivatives,
    tri_points_normals,
)


@dataclass(frozen=True)
class LinnorExactness:
    """Measured maxima (lengths relative to the model size, angles in radians)."""

    interpolation_error: float  # max |x(vertex) - P| / size over all patch corners
    normal_angle: float  # max angle between patch normal and given normal at the vertices
    g1_angle: float  # max normal angle across shared edges (sampled)
    position_gap: float  # max |x_left - x_right| / size along shared edges
    boundary_normal_angle: float  # max angle between patch normal and linear blend n
    min_orientation: float  # min cos(patch normal, blend of corner normals), > 0: no fold
    samples_per_edge: int


def _norm(x):
    return np.sqrt(np.einsum("...d,...d->...", x, x))


def _angle(a, b):
    """Angle between unit vectors, accurate for tiny angles."""
    return 2 * np.arctan2(_norm(a - b), _norm(a + b))


def _unit(x):
    n = _norm(x)[..., None]
    return x / np.where(n > 0, n, 1.0)


def side_points_normals(surface, elem: np.ndarray, side: np.ndarray, reverse: np.ndarray,
                        tau: np.ndarray):
    """Points and unit normals on facets ``elem`` (element ids) along their side ``side``
    at the side parameters tau (M,) measured from the side's start corner, or from its
    end where ``reverse``.  Returns (n, M, 3) twice.  Patches are grouped by (kind,
    side, direction) so that each group shares one basis matrix; on a split facet side
    s is side 0 of its piece s."""
    Q = surface.n_quads
    n, M = len(elem), len(tau)
    x = np.empty((n, M, 3))
    nn = np.empty((n, M, 3))
    isq = elem < Q
    row = surface.piece_index()[elem] if surface.n_split else np.full(n, -1)
    pieces = row >= 0
    for quad, m in ((True, 4), (False, 3)):
        for sd in range(m):
            for rev in (False, True):
                sel = np.flatnonzero((isq == quad) & (side == sd) & (reverse == rev))
                if not len(sel):
                    continue
                t = (1.0 - tau) if rev else tau
                plain, cut = sel[~pieces[sel]], sel[pieces[sel]]
                if len(cut):
                    nets = (surface.quad_pieces if quad else surface.tri_pieces)[row[cut], sd]
                    par = side_parameters(np.array([0]), t[None, :], quad=False)[0]
                    x[cut], nn[cut] = tri_points_normals(nets, par)
                if not len(plain):
                    continue
                par = side_parameters(np.array([sd]), t[None, :], quad=quad)[0]
                if quad:
                    x[plain], nn[plain] = quad_points_normals(
                        surface.quad_patches[elem[plain]], par)
                else:
                    x[plain], nn[plain] = tri_points_normals(
                        surface.tri_patches[elem[plain] - Q], par)
    return x, nn


def inner_edge_g1(surface, samples_per_edge: int = 9):
    """Max normal angle and position gap across the inner edges P_s–C of the split
    facets (piece s side 2, C -> P_s, against piece s-1 side 1, P_s -> C)."""
    tau = (np.arange(samples_per_edge) + 0.5) / samples_per_edge
    ang, gap = 0.0, 0.0
    for nets in (surface.quad_pieces, surface.tri_pieces):
        if not len(nets):
            continue
        m = nets.shape[1]
        a = side_parameters(np.array([2]), tau[None, :], quad=False)[0]
        b = side_parameters(np.array([1]), (1.0 - tau)[None, :], quad=False)[0]
        xa, na = tri_points_normals(nets.reshape(-1, 10, 3), a)
        xb, nb = tri_points_normals(nets[:, (np.arange(m) - 1) % m].reshape(-1, 10, 3), b)
        ang = max(ang, float(_angle(na, nb).max()))
        gap = max(gap, float(_norm(xa - xb).max()))
    return ang, gap


def _side_forward(surface, elem, side):
    Q = surface.n_quads
    out = np.empty(len(elem), dtype=bool)
    q = elem < Q
    out[q] = surface.quad_forward[elem[q], side[q]]
    out[~q] = surface.tri_forward[elem[~q] - Q, side[~q]]
    return out


def edge_g1(surface, edge_ids=None, samples_per_edge: int = 9, chunk: int = 20000):
    """Per shared edge: max normal angle (rad) and max position gap (absolute) between
    its two facets at ``samples_per_edge`` interior points.

    Returns (edge ids (n,), angle (n,), gap (n,)) for the edges with two facets among
    ``edge_ids`` (all edges by default).
    """
    ef, es = surface.edge_faces, surface.edge_sides
    e = np.arange(len(ef)) if edge_ids is None else np.asarray(edge_ids, dtype=np.int64)
    e = e[ef[e, 1] >= 0]
    tau = (np.arange(samples_per_edge) + 0.5) / samples_per_edge
    ang = np.zeros(len(e))
    gap = np.zeros(len(e))
    for s in range(0, len(e), chunk):
        ee = e[s:s + chunk]
        sides = []
        for c in range(2):
            el, sd = ef[ee, c], es[ee, c]
            fwd = _side_forward(surface, el, sd)
            sides.append(side_points_normals(surface, el, sd, ~fwd, tau))
        ang[s:s + chunk] = _angle(sides[0][1], sides[1][1]).max(axis=1)
        gap[s:s + chunk] = _norm(sides[0][0] - sides[1][0]).max(axis=1)
    return e, ang, gap


def _boundary_normal_angle(surface, samples: int, chunk: int = 20000) -> float:
    """Max angle between the patch normal along each facet side and the prescribed linear
    normal (1 - τ) N_a + τ ω N_b of its edge (a, b)."""
    tau = np.linspace(0.0, 1.0, samples)
    worst = 0.0
    Q = surface.n_quads
    for quad, E, F in ((True, surface.quad_edges, surface.quad_forward),
                       (False, surface.tri_edges, surface.tri_forward)):
        nf, m = E.shape
        for s in range(0, nf, chunk):
            ids = np.arange(s, min(nf, s + chunk))
            elem = np.repeat(ids, m) + (0 if quad else Q)
            side = np.tile(np.arange(m), len(ids))
            e = E[ids].ravel()
            fwd = F[ids].ravel()
            _, n = side_points_normals(surface, elem, side, ~fwd, tau)
            a, b = surface.edges[e, 0], surface.edges[e, 1]
            w = surface.edge_weights[e]
            blend = ((1 - tau)[None, :, None] * surface.normals[a][:, None, :]
                     + (tau[None, :] * w[:, None])[..., None] * surface.normals[b][:, None, :])
            worst = max(worst, float(_angle(n, _unit(blend)).max()))
    return worst


def _rst_grid(n_side: int) -> np.ndarray:
    """Barycentric points (i, j, n - i - j) / n, n = n_side - 1, corners included."""
    pts = [(i, j, n_side - 1 - i - j) for i in range(n_side) for j in range(n_side - i)]
    return np.array(pts, float) / (n_side - 1)


def _piece_orientation(nets, corner_normals, n_side):
    """Min cosine of every piece (n, m, 10, 3) against the blend of its facet's corner
    normals (n, m, 3): barycentric (triangles) or bilinear (quads) at the piece's points
    mapped into the facet -> (n,)."""
    n, m = nets.shape[:2]
    if n == 0:
        return np.ones(0)
    rst = _rst_grid(n_side)
    _, xu, xv = tri_derivatives(nets.reshape(-1, 10, 3), rst)
    nrm = _unit(np.cross(xu, xv)).reshape(n, m, len(rst), 3)
    corners = piece_corners(m)  # (m, 3, d)
    par = np.einsum("mc,scd->smd", rst, corners)  # (pieces, M, d)
    if m == 3:
        bl = par
    else:
        u, v = par[..., 0], par[..., 1]
        bl = np.stack([(1 - u) * (1 - v), u * (1 - v), u * v, (1 - u) * v], -1)
    ref = _unit(np.einsum("smc,ncd->nsmd", bl, corner_normals))
    return np.einsum("nsmd,nsmd->nsm", nrm, ref).reshape(n, -1).min(axis=1)


def facet_orientation(surface, n_side: int = 5, chunk: int = 20000):
    """Per facet: min cosine between the patch normal and the blend (bilinear / barycentric)
    of its corner normals on an n_side × n_side grid of points including the boundary and
    the corners (of every piece on split facets).  A value <= 0 (or NaN: vanishing
    normal) means a fold or cusp.

    Returns (quads (Q,), triangles (T,))."""
    g = np.linspace(0.0, 1.0, n_side)
    qo = np.ones(surface.n_quads)
    to = np.ones(surface.n_triangles)
    U, W = np.meshgrid(g, g, indexing="ij")
    uv = np.stack([U.ravel(), W.ravel()], -1)
    bl = np.stack([(1 - uv[:, 0]) * (1 - uv[:, 1]), uv[:, 0] * (1 - uv[:, 1]),
                   uv[:, 0] * uv[:, 1], (1 - uv[:, 0]) * uv[:, 1]], -1)
    for s in range(0, surface.n_quads, chunk):
        nets = surface.quad_patches[s:s + chunk]
        _, xu, xv = quad_derivatives(nets, uv)
        n = _unit(np.cross(xu, xv))
        ref = _unit(np.einsum("mc,qcd->qmd", bl, surface.normals[surface.quads[s:s + chunk]]))
        qo[s:s + chunk] = np.einsum("qmd,qmd->qm", n, ref).min(axis=1)
    rst = _rst_grid(n_side)
    for s in range(0, surface.n_triangles, chunk):
        nets = surface.tri_patches[s:s + chunk]
        _, xu, xv = tri_derivatives(nets, rst)
        n = _unit(np.cross(xu, xv))
        ref = _unit(np.einsum("mc,tcd->tmd", rst,
                              surface.normals[surface.triangles[s:s + chunk]]))
        to[s:s + chunk] = np.einsum("tmd,tmd->tm", n, ref).min(axis=1)
    sq, st_ = surface.split_quads, surface.split_triangles
    qo[sq] = _piece_orientation(surface.quad_pieces, surface.normals[surface.quads[sq]], n_side)
    to[st_] = _piece_orientation(surface.tri_pieces,
                                 surface.normals[surface.triangles[st_]], n_side)
    return qo, to


def _min_orientation(*arrays) -> float:
    vals = np.concatenate([np.ravel(a) for a in arrays] + [[1.0]])
    return -1.0 if np.isnan(vals).any() else float(vals.min())


def measure_linnor(surface, samples_per_edge: int = 9) -> LinnorExactness:
    """Measure interpolation, normals, G¹ across every shared edge, the linear boundary
    normal and the orientation of a :class:`~lnsurf_cad.linnor.LinnorSurface`."""
    size = max(surface.bbox_diagonal(), 1e-300)
    interp, nang = 0.0, 0.0
    split = surface.split_mask()
    Q = surface.n_quads
    for nets, facets, corner_par, evaluate, keep in (
            (surface.quad_patches, surface.quads, QUAD_CORNER_UV, quad_points_normals,
             ~split[:Q]),
            (surface.tri_patches, surface.triangles, TRI_CORNER_RST, tri_points_normals,
             ~split[Q:]),
            (surface.quad_pieces.reshape(-1, 10, 3),
             surface.quads[surface.split_quads].reshape(-1, 1), TRI_CORNER_RST[:1],
             tri_points_normals, None),
            (surface.tri_pieces.reshape(-1, 10, 3),
             surface.triangles[surface.split_triangles].reshape(-1, 1), TRI_CORNER_RST[:1],
             tri_points_normals, None)):
        if keep is not None:
            nets, facets = nets[keep], facets[keep]
        if not len(nets):
            continue
        x, n = evaluate(nets, corner_par)
        interp = max(interp, float(np.linalg.norm(x - surface.vertices[facets],
                                                  axis=-1).max()))
        nang = max(nang, float(_angle(n, surface.normals[facets]).max()))
    _, ang, gap = edge_g1(surface, samples_per_edge=samples_per_edge)
    inner_ang, inner_gap = inner_edge_g1(surface, samples_per_edge)
    g1 = max(float(ang.max()) if len(ang) else 0.0, inner_ang)
    gp = max(float(gap.max()) if len(gap) else 0.0, inner_gap) / size
    bn = _boundary_normal_angle(surface, samples_per_edge)
    return LinnorExactness(
        interpolation_error=interp / size,
        normal_angle=nang,
        g1_angle=g1,
        position_gap=gp,
        boundary_normal_angle=bn,
        min_orientation=_min_orientation(*facet_orientation(surface)),
        samples_per_edge=samples_per_edge,
    )


# ---------------------------------------------------------------------- volume


def enclosed_volume(surface) -> float:
    """Exact volume enclosed by a closed LINNOR surface (divergence theorem):
    V = 1/3 Σ ∫∫ x · (x_u × x_v) du dv, by Gauss–Legendre rules that integrate the
    polynomial integrands exactly (bidegree (8, 8) for bicubics; total degree 7 for
    cubic triangles, through the collapsed square u = s, v = (1 - s) w)."""
    g, w = np.polynomial.legendre.leggauss(6)
    g = 0.5 * (g + 1.0)
    w = 0.5 * w
    total = 0.0
    split = surface.split_mask()
    Q = surface.n_quads
    quads = surface.quad_patches[~split[:Q]]
    if len(quads):
        U, W = np.meshgrid(g, g, indexing="ij")
        uv = np.stack([U.ravel(), W.ravel()], -1)
        wt = np.outer(w, w).ravel()
        x, xu, xv = quad_derivatives(quads, uv)
        total += float(np.einsum("m,qm->", wt, np.einsum("qmd,qmd->qm", x, np.cross(xu, xv))))
    tris = np.concatenate([surface.tri_patches[~split[Q:]],
                           surface.tri_pieces.reshape(-1, 10, 3),
                           surface.quad_pieces.reshape(-1, 10, 3)])
    if len(tris):
        S, W = np.meshgrid(g, g, indexing="ij")
        u = S.ravel()
        v = (1 - S.ravel()) * W.ravel()
        wt = (np.outer(w, w) * (1 - S)).ravel()
        rst = np.stack([1 - u - v, u, v], -1)
        x, xu, xv = tri_derivatives(tris, rst)
        total += float(np.einsum("m,tm->", wt, np.einsum("tmd,tmd->tm", x, np.cross(xu, xv))))
    return total / 3.0


# ---------------------------------------------------------------------- descriptions


def _span_eval(poles, layout, uv):
    """Evaluate polynomial B-spline faces whose interior knots all have multiplicity
    equal to the degree (piecewise Bézier): poles (F, nu, nv, 3), uv (F, M, 2) ->
    (F, M, 3)."""
    pu, pv = layout.degree_u, layout.degree_v
    ku, kv = np.asarray(layout.knots_u, float), np.asarray(layout.knots_v, float)
    iu = np.clip(np.searchsorted(ku, uv[..., 0], side="right") - 1, 0, len(ku) - 2)
    iv = np.clip(np.searchsorted(kv, uv[..., 1], side="right") - 1, 0, len(kv) - 2)
    lu = (uv[..., 0] - ku[iu]) / (ku[iu + 1] - ku[iu])
    lv = (uv[..., 1] - kv[iv]) / (kv[iv + 1] - kv[iv])
    Bu = bernstein_1d(pu, lu)  # (F, M, pu+1)
    Bv = bernstein_1d(pv, lv)
    a = pu * iu[..., None] + np.arange(pu + 1)  # (F, M, pu+1)
    b = pv * iv[..., None] + np.arange(pv + 1)
    f = np.arange(len(poles))[:, None, None, None]
    net = poles[f, a[..., :, None], b[..., None, :]]  # (F, M, pu+1, pv+1, 3)
    return np.einsum("fma,fmb,fmabd->fmd", Bu, Bv, net)


def description_edge_gap(desc, samples: int = 7) -> float:
    """Max distance, relative to the model size, between each face's boundary (surface at
    its pcurve) and the shared 3D edge curve, for polynomial descriptions whose faces
    are piecewise Bézier (interior knot multiplicity = degree), like LINNOR's merged
    grids.  (:func:`lnsurf_cad.checks.shell_edge_gap` handles single spans only.)"""
    t = (np.arange(samples) + 0.5) / samples
    size = max(desc.bbox_diagonal(), 1e-300)
    k = desc.edge_degree
    Bc = bernstein_1d(k, t)
    worst = 0.0
    for blk in desc.blocks:
        lay = blk.layout
        mu, mv = np.asarray(lay.mults_u), np.asarray(lay.mults_v)
        if np.any(mu[1:-1] != lay.degree_u) or np.any(mv[1:-1] != lay.degree_v):
            raise ValueError("description_edge_gap: interior knots must have multiplicity "
                             "equal to the degree")
        F, L = blk.loop_edges.shape
        a, b = blk.pcurve_uv[:, :, 0], blk.pcurve_uv[:, :, 1]
        uv = a[:, :, None, :] + (b - a)[:, :, None, :] * t[None, None, :, None]
        if F == 0:
            continue
        xc = np.einsum("mi,flid->flmd", Bc, desc.edge_poles[blk.loop_edges])
        xs = _span_eval(blk.poles, lay, uv.reshape(F, L * samples, 2)).reshape(F, L, samples, 3)
        worst = max(worst, float(np.linalg.norm(xs - xc, axis=-1).max()))
    return worst / size
