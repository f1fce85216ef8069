"""An offset → kernel-neutral shell: exact rational faces, translated planar faces and
approximate faces, sharing their edges.

Three kinds of element (:class:`~lnsurf_cad.ln.offset.OffsetFamily`):

* **rational** LN elements: one trimmed rational (10, 10) face per sub-patch over the
  stereographic chart of its normals, bounded by its three edges with conic pcurves and
  no collapsed side (:mod:`.offset_chart`, the default).  Where the chart's weights are
  not all positive (99.9-100 % of real sub-patches are fine), or with
  ``single_face=False``, the two-face form below:
  each rational triangular offset piece (degree 10) is rewritten
  exactly over the unit square by (u, v, w) = ((1-y)(1-x), (1-y)x, y)
  (:func:`.offset.duffy_matrix`): positive triangular weights give positive tensor
  weights (OCCT rejects others); the faces are untrimmed, their boundaries iso-lines with
  straight pcurves, so shared edges are exact; the price is one collapsed side per piece
  (y = 1) and the biangle's own collapsed side (Jüttler–Sampoli, Remark in 5.3).  Two
  faces per sub-patch.
* **planar** elements (constant normal n): the base sub-patches translated by d·n, one
  trimmed (4, 4) face each, exactly as the base (:mod:`.shell`).
* **approximate** elements (fallback and parabolic ones): one polynomial (10, 10) face
  per sub-patch over the same square, collapsed at the centre (:mod:`.offset_approx`).

Chart face of sub-patch l (corners r, s, t = v[(l+1)%3], v[(l+2)%3], centre): loop outer
mesh edge r→s | inner edge s→centre | inner edge r→centre (traversed backwards).

Square sides (CCW loop y=0, x=1, y=1, x=0) of the two-face form:

    R:      y=0 outer mesh edge r→s | x=1 inner edge s→centre | y=1 collapsed at centre |
            x=0 small circle edge r→centre (traversed backwards)
    B:      y=0 collapsed at r | x=1 small circle edge r→centre | y=1 collapsed at centre |
            x=0 inner edge r→centre (traversed backwards)
    approx: y=0 outer mesh edge r→s | x=1 inner edge s→centre | y=1 collapsed at centre |
            x=0 inner edge r→centre (traversed backwards)

Every edge is a degree-10 Bézier curve.  An outer edge between a rational and an
approximate element uses the exact curve; the approximate face follows it in the same
parameter (its map φ) within the fit error, which is recorded as the edge's tolerance.
Between approximate or planar faces the curves are the same poles on both sides.  Along
a crease the two sides' offsets are different curves: each side has its own edge there
(the offset body is open along creases; the summary says so).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..bernstein import elevate_to, idx, tri_to_tensor_matrix
from ..faces import BSplineLayout, FaceBlock, ShellDescription, compact
from . import offset_approx as oa
from . import offset_ruled as ofr
from .offset import DEG, duffy_matrix

_TRI2_EDGE = [0, 1, 3]  # degree-2 triangular indices 200, 110, 020 (the side w = 0)


def _edge_coeff_index(side: str) -> np.ndarray:
    """Indices of the degree-10 triangular coefficients along an edge, in order."""
    n = DEG
    if side == "uv":  # w = 0, from u to v
        return np.array([idx(n, n - j, j, 0) for j in range(n + 1)])
    if side == "vw":  # u = 0, from v to w
        return np.array([idx(n, 0, n - k, k) for k in range(n + 1)])
    if side == "uw":  # v = 0, from u to w
        return np.array([idx(n, n - k, 0, k) for k in range(n + 1)])
    raise ValueError(side)


@dataclass(frozen=True)
class _Topology:
    """Element classes and edge ids shared by the parts of one offset body."""

    rational: np.ndarray  # (T,) bool
    planar: np.ndarray
    approx: np.ndarray
    ruled: np.ndarray  # (T,) bool: cylinder elements with exact offsets (.offset_ruled)
    upos: np.ndarray  # (T,) position among them, -1 if not
    rpos: np.ndarray  # (T,) position in the family arrays, -1 if not rational
    apos: np.ndarray  # (T,) position among the approximate elements, -1 if not
    wedge: np.ndarray  # (T, 3) offset vertex of every corner
    n_wedges: int
    ef: np.ndarray  # (E, 2) faces on every edge
    side_id: np.ndarray  # (E, 2) offset edge id of every edge side (-1: no face)
    n_mesh_edges: int


def _topology(off) -> _Topology:
    from ..mesh import corner_wedges, edge_face_table

    fam = off.family
    s = fam.surface
    T = s.n_elements
    E = len(s.edges)
    rational = np.zeros(T, dtype=bool)
    rational[fam.rational] = True
    planar = fam.planar & ~rational
    upos = fam.ruled.positions(T) if fam.ruled is not None else np.full(T, -1)
    ruled = upos >= 0
    approx = ~rational & ~planar & ~ruled
    rpos = np.full(T, -1)
    rpos[fam.rational] = np.arange(len(fam.rational))
    apos = np.full(T, -1)
    apos[approx] = np.arange(int(approx.sum()))
    wedge, n_w = corner_wedges(s.faces, s.corner_normals)
    ef = edge_face_table(s.face_edges, E)
    crease = np.asarray(s.crease_edges, bool)
    side_id = np.where(ef >= 0, np.arange(E)[:, None], -1)
    c = np.nonzero(crease & (ef[:, 1] >= 0))[0]
    side_id[c, 1] = E + np.arange(len(c))
    return _Topology(rational, planar, approx, ruled, upos, rpos, apos, wedge, n_w, ef, side_id,
                     E + len(c))


@dataclass(frozen=True)
class ApproximatePart:
    """The approximate faces of an offset and what the shell needs of them.

    Attributes:
        elements: (A,) approximate elements.
        faces: :class:`~lnsurf_cad.ln.offset_approx.ApproxFaces` (poles, error).
        outer_tolerance: (A, 3) deviation of each face's outer side from the exact edge
            curve of a rational neighbour (0 where the curves are the same poles).
        max_error: largest measured error (faces and shared exact edges).
    """

    elements: np.ndarray
    faces: oa.ApproxFaces
    outer_tolerance: np.ndarray
    max_error: float


def approximate_part(off) -> ApproximatePart | None:
    """The approximate faces of an offset (computed once per offset, cached on it)."""
    cached = off.__dict__.get("_approx_part", False)
    if cached is not False:
        return cached
    top = _topology(off)
    part = _fit_approximate(off, top) if top.approx.any() else None
    object.__setattr__(off, "_approx_part", part)
    return part


def _fit_approximate(off, top: _Topology) -> ApproximatePart:
    fam = off.family
    s = fam.surface
    d = off.distance
    el = np.nonzero(top.approx)[0]
    A = len(el)
    P = s.patches[el]  # (A, 3, 15, 3)
    phi = np.broadcast_to(oa.IDENTITY_PHI, (A, 3, 3, 2)).copy()
    outer = np.empty((A, 3, DEG + 1, 3))
    exact_curve = np.zeros((A, 3), dtype=bool)
    fixed_row = np.zeros((A, 3), dtype=bool)
    for l in range(3):
        e = s.face_edges[el, l]
        fwd = s.face_edge_forward[el, l]
        other = np.where(top.ef[e, 0] == el, top.ef[e, 1], top.ef[e, 0])
        smooth = (other >= 0) & ~np.asarray(s.crease_edges, bool)[e]
        rat = smooth & top.rational[np.maximum(other, 0)]
        if rat.any():
            phi[rat, l] = _neighbour_phi(fam, top, other[rat], e[rat])
            exact_curve[rat, l] = True
        rul = smooth & top.ruled[np.maximum(other, 0)]
        if rul.any():  # a cylinder element's exact curve (.offset_ruled), its parameter
            ko = np.argmax(s.face_edges[other[rul]] == e[rul][:, None], axis=1)
            phi[rul, l] = ofr.neighbour_phi(fam.ruled, top.upos[other[rul]], ko)
            exact_curve[rul, l] = True
        pla = smooth & top.planar[np.maximum(other, 0)]
        if pla.any():  # the planar neighbour's translated edge: exact, same parameter
            cub = s.edge_cubics[e[pla]]
            cub = np.where(fwd[pla, None, None], cub, cub[:, ::-1])
            n = _unit_rows(s.corner_normals[other[pla], 0])
            outer[pla, l] = elevate_to(cub, DEG) + d * n[:, None, :]
            fixed_row[pla, l] = True
    # outer rows fitted: shared between two approximate faces on one smooth edge
    for l in range(3):
        need = ~fixed_row[:, l]
        if need.any():
            samples = oa.outer_edge_samples(P[need, l], d, phi[need, l])
            outer[need, l] = oa.fit_curve(samples)
    _share_rows(s, top, el, outer, fixed_row | exact_curve)
    inner = np.stack([oa.fit_curve(oa.inner_edge_samples(P, d, l)) for l in range(3)],
                     axis=1)  # inner[:, l]: r = 0 edge of sub-patch l, s-vertex -> centre
    centre = oa.centre_offsets(P, d)
    for l in range(3):  # exact end points shared with the vertices and the centre
        inner[:, l, -1] = centre
    boundary = {
        "outer": outer,
        "inner_s": inner,  # x = 1 of sub-patch l: its r = 0 edge
        "inner_r": inner[:, [2, 0, 1]],  # x = 0: the r = 0 edge of sub-patch l - 1
        "centre": centre,
    }
    faces = oa.fit_faces(P, d, phi, boundary)
    # refined to the tolerance where the offset is regular (where it is singular no smooth
    # face follows it, and finer faces would only make the file larger)
    regular = ~np.isin(el, off.self_intersections())
    faces = oa.refine_faces(P, d, phi, faces, off.approx_tol * s.bbox_diagonal(), regular)
    tol = np.zeros((A, 3))
    if exact_curve.any():
        tol = _exact_edge_deviation(fam, top, off, el, faces.poles, exact_curve)
    err = max(float(faces.error.max()), float(tol.max()))
    return ApproximatePart(el, faces, tol, err)


def _unit_rows(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def _neighbour_phi(fam, top, nb, e):
    """(n, 3, 2) map φ of faces whose outer edge e is shared with rational element nb:
    φ(x) = 1 − u'(1 − x), u' = σ/(ρ + σ) along the neighbour's patch R."""
    s = fam.surface
    k = np.argmax(s.face_edges[nb] == e[:, None], axis=1)
    sub = fam.subst[top.rpos[nb], k, 0]  # (n, 6, 3): (ρ, σ, τ) of piece R
    rho, sig = sub[:, _TRI2_EDGE, 0], sub[:, _TRI2_EDGE, 1]
    return np.stack([sig[:, ::-1], rho[:, ::-1]], axis=2)


def _share_rows(s, top, el, outer, keep):
    """Make the two approximate faces on a smooth edge use the same (reversed) row."""
    pos = np.full(s.n_elements, -1)
    pos[el] = np.arange(len(el))
    crease = np.asarray(s.crease_edges, bool)
    for l in range(3):
        e = s.face_edges[el, l]
        other = np.where(top.ef[e, 0] == el, top.ef[e, 1], top.ef[e, 0])
        both = (other >= 0) & ~crease[e] & ~keep[:, l]
        both &= top.approx[np.maximum(other, 0)]
        first = both & (el < other)
        if not first.any():
            continue
        o = pos[other[first]]
        ko = np.argmax(s.face_edges[other[first]] == e[first][:, None], axis=1)
        outer[o, ko] = outer[first, l][:, ::-1]


def _exact_edge_deviation(fam, top, off, el, poles, exact_curve):
    """Distance between approximate faces' outer sides and the exact neighbour curves."""
    from ..bernstein import bernstein_1d

    s = fam.surface
    t = np.linspace(0.0, 1.0, 21)
    out = np.zeros(exact_curve.shape)
    num, den = off.numerator, off.denominator
    ii = _edge_coeff_index("uv")
    for l in range(3):
        sel = np.nonzero(exact_curve[:, l])[0]
        if len(sel) == 0:
            continue
        e = s.face_edges[el[sel], l]
        nb = np.where(top.ef[e, 0] == el[sel], top.ef[e, 1], top.ef[e, 0])
        k = np.argmax(s.face_edges[nb] == e[:, None], axis=1)
        cp = np.empty((len(sel), DEG + 1, 3))
        w = np.empty((len(sel), DEG + 1))
        rat = top.rational[nb]
        if rat.any():
            r = top.rpos[nb[rat]]
            w[rat] = den[r, k[rat], 0][:, ii]
            cp[rat] = num[r, k[rat], 0][:, ii, :] / w[rat][..., None]
        if (~rat).any():  # cylinder neighbours: their curve from their r to their s
            cp[~rat], w[~rat] = ofr.elevate_rational(*ofr.outer_curves(
                fam.ruled, off.distance, top.upos[nb[~rat]], k[~rat]), DEG)
        B = bernstein_1d(DEG, t)
        hw = np.einsum("mi,ei,eid->emd", B, w, cp) / np.einsum("mi,ei->em", B, w)[..., None]
        # our side y = 0 at x = 1 - t follows the neighbour's curve at t
        row = poles[sel, l, :, 0]
        ours = np.einsum("mi,eid->emd", bernstein_1d(DEG, 1 - t), row)
        out[sel, l] = np.linalg.norm(ours - hw, axis=-1).max(axis=1)
    return out


# ---------------------------------------------------------------- the shell


def offset_shell_description(off, name: str, single_face: bool = True) -> ShellDescription:
    """Shell description of an :class:`~lnsurf_cad.ln.offset.LNOffset`.

    Args:
        off: the offset.
        name: body name.
        single_face: one trimmed face per rational sub-patch (:mod:`.offset_chart`);
            False gives the two collapsed faces per sub-patch of earlier versions.
    """
    fam = off.family
    s = fam.surface
    d = off.distance
    top = _topology(off)
    T = s.n_elements
    R = len(fam.rational)
    part = approximate_part(off)
    A = 0 if part is None else len(part.elements)

    # vertices: one per wedge (each side of a crease its own), then the centres
    cn = _unit_rows(s.corner_normals)
    vert = np.zeros((top.n_wedges, 3))
    vert[top.wedge.ravel()] = (s.vertices[s.faces] + d * cn).reshape(-1, 3)
    centres = np.zeros((T, 3))
    num, den = off.numerator, off.denominator
    c_w = idx(DEG, 0, 0, DEG)
    if R:
        centres[fam.rational] = num[:, 0, 0, c_w] / den[:, 0, 0, c_w, None]
    pl = np.nonzero(top.planar)[0]
    if len(pl):
        centres[pl] = s.patches[pl, 0, idx(4, 0, 0, 4)] + d * cn[pl, 0]
    if A:
        centres[part.elements] = part.faces.poles[:, 0, 0, DEG]
    vertices = np.concatenate([vert, centres])
    W = top.n_wedges

    # edges
    n_me = top.n_mesh_edges
    base_i = n_me
    base_c = base_i + 3 * T
    base_d = base_c + 3 * R
    base_d2 = base_d + 9 * R
    K = int(top.ruled.sum())
    base_d3 = base_d2 + 3 * A
    n_edges = base_d3 + K
    poles = np.zeros((n_edges, DEG + 1, 3))
    weights = np.ones((n_edges, DEG + 1))
    ev = np.zeros((n_edges, 2), dtype=np.int64)
    degenerate = np.zeros(n_edges, dtype=bool)
    tolerance = np.zeros(n_edges)

    def curve(t, l, q, side):
        ii = _edge_coeff_index(side)
        r = top.rpos[t]
        w = den[r, l, q][..., ii]
        return num[r, l, q][..., ii, :] / w[..., None], w

    # mesh edges, per side (an id is written by each side; smooth edges take the
    # rational, then the planar, then the approximate side)
    order = [top.approx, top.planar, top.ruled, top.rational]
    for side in (0, 1):
        for cls in order:
            t = top.ef[:, side]
            e = np.nonzero((t >= 0) & cls[np.maximum(t, 0)])[0]
            if len(e) == 0:
                continue
            t = t[e]
            k = np.argmax(s.face_edges[t] == e[:, None], axis=1)
            fwd = s.face_edge_forward[t, k]
            ids = top.side_id[e, side]
            ends = s.edges[e]
            ka = np.argmax(s.faces[t] == ends[:, :1], axis=1)
            kb = np.argmax(s.faces[t] == ends[:, 1:], axis=1)
            ev[ids] = np.stack([top.wedge[t, ka], top.wedge[t, kb]], axis=1)
            if cls is top.rational:
                p, w = curve(t, k, 0, "uv")
            elif cls is top.planar:
                p = elevate_to(s.edge_cubics[e], DEG) + d * cn[t, 0][:, None, :]
                w = np.ones((len(e), DEG + 1))
                fwd = np.ones(len(e), dtype=bool)  # edge_cubics run along the edge already
            elif cls is top.ruled:
                p, w = ofr.elevate_rational(*ofr.outer_curves(fam.ruled, d, top.upos[t], k),
                                            DEG)
            else:
                a = top.apos[t]
                p = part.faces.poles[a, k, :, 0]  # the face's side y = 0, r -> s
                w = np.ones((len(e), DEG + 1))
                tolerance[ids] = np.maximum(tolerance[ids], part.outer_tolerance[a, k])
            rev = ~fwd
            p, w = p.copy(), w.copy()
            p[rev], w[rev] = p[rev, ::-1], w[rev, ::-1]
            poles[ids], weights[ids] = p, w

    # inner edges: corner k of element t -> its centre
    tt = np.repeat(np.arange(T), 3)
    kk = np.tile(np.arange(3), T)
    ii_ids = base_i + 3 * tt + kk
    ev[ii_ids] = np.stack([top.wedge[tt, kk], W + tt], axis=1)
    lsub = (kk + 1) % 3  # the sub-patch whose s-vertex is corner k
    for cls in order:
        sel = cls[tt]
        if cls is top.ruled or not sel.any():
            continue  # (a cylinder element's offset is one face: no inner edges)
        t, k, l = tt[sel], kk[sel], lsub[sel]
        if cls is top.rational:
            p, w = curve(t, l, 0, "vw")
        elif cls is top.planar:
            inner_idx = np.array([idx(4, 0, 4 - j, j) for j in range(5)])
            p = elevate_to(s.patches[t, l][:, inner_idx], DEG) + d * cn[t, 0][:, None, :]
            w = np.ones((len(t), DEG + 1))
        else:
            p = part.faces.poles[top.apos[t], l, DEG, :]  # side x = 1 of sub-patch l
            w = np.ones((len(t), DEG + 1))
        poles[ii_ids[sel]], weights[ii_ids[sel]] = p, w

    # rational elements: small circles and their collapsed sides
    if R:
        rt = np.repeat(fam.rational, 3)
        rl = np.tile(np.arange(3), R)
        sub = 3 * np.repeat(np.arange(R), 3) + rl
        p, w = curve(rt, rl, 0, "uw")
        poles[base_c + sub], weights[base_c + sub] = p, w
        r_of = top.wedge[rt, (rl + 1) % 3]
        ev[base_c + sub] = np.stack([r_of, W + rt], axis=1)
        deg_vert = np.concatenate([W + rt, r_of, W + rt])
        dd = base_d + np.arange(9 * R)
        ev[dd] = np.stack([deg_vert, deg_vert], axis=1)
        poles[dd] = vertices[deg_vert][:, None, :]
        degenerate[dd] = True
    if A:
        at = np.repeat(part.elements, 3)
        dd = base_d2 + np.arange(3 * A)
        ev[dd] = np.stack([W + at, W + at], axis=1)
        poles[dd] = vertices[W + at][:, None, :]
        degenerate[dd] = True

    if K:  # the collapsed side of every cylinder face, at its apex
        ue = fam.ruled.elements
        dd = base_d3 + np.arange(K)
        av = top.wedge[ue, fam.ruled.apex]
        ev[dd] = np.stack([av, av], axis=1)
        poles[dd] = vertices[av][:, None, :]
        degenerate[dd] = True

    blocks = []
    if R:
        blocks.extend(_rational_blocks(off, top, base_i, base_c, base_d, single_face))
    if K:
        blocks.append(_ruled_block(off, top, base_d3))
    region = np.asarray(s.region)
    pl_el = pl[region[pl] < 0]  # planar elements outside planar regions: their own faces
    if len(pl_el):
        blocks.append(_planar_block(s, top, pl_el, d, cn, base_i))
    if A:
        blocks.extend(_approx_blocks(s, top, part, base_i, base_d2))
    planar_faces = ()
    if len(s.regions):
        from .shell import planar_region_faces

        def edge_id(ids, elements, top=top, region=region):
            r = region[elements[0]]
            side = np.where(region[np.maximum(top.ef[ids, 0], 0)] == r, 0, 1)
            return top.side_id[ids, side]

        planar_faces = planar_region_faces(s, d, edge_id)
    used = np.concatenate([b.loop_edges.ravel() for b in blocks]
                          + [lp[0] for pf in planar_faces for lp in pf.loops])
    uses = np.bincount(used, minlength=n_edges)
    desc = ShellDescription(
        name=name,
        vertices=vertices,
        edge_vertices=ev,
        edge_poles=poles,
        edge_weights=weights,
        blocks=tuple(blocks),
        boundary_edges=np.nonzero((uses == 1) & ~degenerate)[0],
        edge_degenerate=degenerate,
        edge_tolerance=tolerance if tolerance.any() else None,
        planar_faces=planar_faces,
    )
    from ..faces import name_elements
    from .surface import flagged_face_names

    return compact(name_elements(desc, flagged_face_names(off.family.surface)))


def _side_pcurves(forward: np.ndarray) -> np.ndarray:
    """(F, 4, 2, 2) pcurves of the square sides y0, x1, y1, x0 in edge direction."""
    side_loop = np.array([[[0, 0], [1, 0]], [[1, 0], [1, 1]], [[1, 1], [0, 1]],
                          [[0, 1], [0, 0]]], dtype=float)
    pc = np.broadcast_to(side_loop, (len(forward), 4, 2, 2)).copy()
    flip = ~forward
    pc[flip] = pc[flip][:, ::-1]
    return pc


def _rational_blocks(off, top, base_i, base_c, base_d, single_face: bool) -> list[FaceBlock]:
    """Faces of the rational elements: one trimmed face per sub-patch over its
    stereographic chart (:mod:`.offset_chart`) where its weights are positive, else (or
    with ``single_face=False``) the two collapsed faces R and B (:func:`_two_face_block`)."""
    fam = off.family
    R = len(fam.rational)
    chart = fam.chart if single_face else None
    ok = chart.ok.reshape(R, 3) if chart is not None else np.zeros((R, 3), bool)
    blocks = []
    if ok.any():
        blocks.append(_chart_block(off, top, base_i, np.nonzero(ok.ravel())[0]))
    if not ok.all():
        blocks.append(_two_face_block(off, top, base_i, base_c, base_d,
                                      np.nonzero(~ok.ravel())[0]))
    return blocks


def _outer_side(top, s, ft, fl):
    e = s.face_edges[ft, fl]
    return top.side_id[e, np.where(top.ef[e, 0] == ft, 0, 1)], s.face_edge_forward[ft, fl]


def _chart_block(off, top, base_i, subs: np.ndarray) -> FaceBlock:
    """One (10, 10) face per rational sub-patch ``subs`` (3·position + l), trimmed by its
    three arcs: outer edge r→s, inner edge s→centre, inner edge centre→r (backwards)."""
    fam = off.family
    s = fam.surface
    chart = fam.chart
    poles, wts = chart.at(off.distance)
    poles, wts = poles[subs], wts[subs]
    fr, fl = subs // 3, subs % 3
    ft = fam.rational[fr]
    outer, fwd = _outer_side(top, s, ft, fl)
    s_corner, r_corner = (fl + 2) % 3, (fl + 1) % 3
    F = len(subs)
    loop = np.stack([outer, base_i + 3 * ft + s_corner, base_i + 3 * ft + r_corner], axis=1)
    forward = np.stack([fwd, np.ones(F, bool), np.zeros(F, bool)], axis=1)
    conic = chart.pcurves[subs].copy()  # arcs r→s, s→centre, r→centre
    conic[~fwd, 0] = conic[~fwd, 0, ::-1]  # the outer edge runs s→r: reversed arc
    ends = conic[:, :, [0, 2], :2] / conic[:, :, [0, 2], 2:]
    return FaceBlock(layout=BSplineLayout.bezier(DEG, DEG), poles=poles, weights=wts,
                     loop_edges=loop, loop_forward=forward, pcurve_uv=ends, element=ft,
                     part=fl, pcurve_conic=conic)


def _two_face_block(off, top, base_i, base_c, base_d, subs: np.ndarray) -> FaceBlock:
    """The regular patch R and the biangle B of rational sub-patches ``subs``, each over
    the unit square with a collapsed side (:func:`.offset.duffy_matrix`)."""
    fam = off.family
    s = fam.surface
    R = len(fam.rational)
    num, den = off.numerator, off.denominator
    Tm = duffy_matrix(DEG).reshape((DEG + 1) ** 2, -1)  # (121, 66)
    n2 = (DEG + 1) ** 2
    num = num.reshape(-1, 2, 66, 3)[subs]
    den = den.reshape(-1, 2, 66)[subs]
    wts = (den.reshape(-1, 66) @ Tm.T).reshape(-1, DEG + 1, DEG + 1)
    numf = num.reshape(-1, 66, 3)
    hom = (Tm @ numf.transpose(1, 0, 2).reshape(66, -1)).reshape(n2, -1, 3)
    poles = (hom.transpose(1, 0, 2) / wts.reshape(-1, n2, 1)).reshape(-1, DEG + 1, DEG + 1, 3)
    sub = np.repeat(subs, 2)  # 3·position + l, for every face
    F = len(sub)
    fr, fl = sub // 3, sub % 3
    ft = fam.rational[fr]
    fq = np.tile(np.array([0, 1]), len(subs))
    outer, fwd = _outer_side(top, s, ft, fl)
    s_corner, r_corner = (fl + 2) % 3, (fl + 1) % 3
    loop = np.empty((F, 4), dtype=np.int64)
    forward = np.empty((F, 4), dtype=bool)
    isR = fq == 0
    isB = ~isR
    nR = int(isR.sum())
    loop[isR] = np.stack([outer[isR], base_i + 3 * ft[isR] + s_corner[isR],
                          base_d + sub[isR], base_c + sub[isR]], axis=1)
    forward[isR] = np.stack([fwd[isR], np.ones(nR, bool), np.ones(nR, bool),
                             np.zeros(nR, bool)], axis=1)
    n3 = 3 * R
    loop[isB] = np.stack([base_d + n3 + sub[isB], base_c + sub[isB],
                          base_d + 2 * n3 + sub[isB], base_i + 3 * ft[isB] + r_corner[isB]],
                         axis=1)
    forward[isB] = np.stack([np.ones(nR, bool), np.ones(nR, bool), np.ones(nR, bool),
                             np.zeros(nR, bool)], axis=1)
    return FaceBlock(layout=BSplineLayout.bezier(DEG, DEG), poles=poles, weights=wts,
                     loop_edges=loop, loop_forward=forward, pcurve_uv=_side_pcurves(forward),
                     element=ft, part=fl)


def _own_side(top, s, t, l):
    e = s.face_edges[t, l]
    return top.side_id[e, np.where(top.ef[e, 0] == t, 0, 1)]


def _planar_block(s, top, pl, d, cn, base_i) -> FaceBlock:
    Tm = tri_to_tensor_matrix(4)
    P = s.patches[pl] + d * cn[pl, 0][:, None, None, :]
    poles = np.einsum("abn,tlnd->tlabd", Tm, P).reshape(-1, 5, 5, 3)
    tt = np.repeat(pl, 3)
    ll = np.tile(np.arange(3), len(pl))
    fwd = s.face_edge_forward[tt, ll]
    loop = np.stack([_own_side(top, s, tt, ll), base_i + 3 * tt + (ll + 2) % 3,
                     base_i + 3 * tt + (ll + 1) % 3], axis=1)
    forward = np.stack([fwd, np.ones_like(fwd), np.zeros_like(fwd)], axis=1)
    p00, p10, p01 = [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]
    uv_outer = np.where(fwd[:, None, None], [[p00, p10]], [[p10, p00]])
    pc = np.stack([uv_outer, np.broadcast_to([p10, p01], (len(tt), 2, 2)),
                   np.broadcast_to([p00, p01], (len(tt), 2, 2))], axis=1)
    return FaceBlock(layout=BSplineLayout.bezier(4, 4), poles=poles, weights=None,
                     loop_edges=loop, loop_forward=forward,
                     pcurve_uv=np.ascontiguousarray(pc, dtype=float), element=tt, part=ll)


def _approx_blocks(s, top, part, base_i, base_d2) -> list[FaceBlock]:
    """One block of single-span (10, 10) faces and one per refined span count."""
    flat = part.faces.poles.reshape(-1, DEG + 1, DEG + 1, 3)
    groups = [(BSplineLayout.bezier(DEG, DEG), part.faces.bezier_faces(), None)]
    for r in part.faces.refined:
        knots, mults = r.knots
        groups.append((BSplineLayout(DEG, DEG, knots, mults, knots, mults), r.face, r.poles))
    blocks = []
    for layout, sub, poles in groups:
        if len(sub) == 0:
            continue
        a, ll = np.divmod(sub, 3)
        tt = part.elements[a]
        fwd = s.face_edge_forward[tt, ll]
        loop = np.stack([_own_side(top, s, tt, ll), base_i + 3 * tt + (ll + 2) % 3,
                         base_d2 + sub, base_i + 3 * tt + (ll + 1) % 3], axis=1)
        forward = np.stack([fwd, np.ones_like(fwd), np.ones_like(fwd), np.zeros_like(fwd)],
                           axis=1)
        blocks.append(FaceBlock(layout=layout, poles=flat[sub] if poles is None else poles,
                                weights=None, loop_edges=loop, loop_forward=forward,
                                pcurve_uv=_side_pcurves(forward), element=tt, part=ll))
    return blocks


def _ruled_block(off, top, base_d3) -> FaceBlock:
    """One rational (1, 8) face per cylinder element (:mod:`.offset_ruled`): y = 0 its
    ruling edge r0 → r1, x = 1 the edge r1 → apex, y = 1 collapsed at the apex, x = 0 the
    edge apex → r0 (the outer edges of sub-patches apex, r0 and r1)."""
    fam = off.family
    s = fam.surface
    ro = fam.ruled
    num, den = ro.homogeneous(off.distance)
    t, a = ro.elements, ro.apex
    K = len(t)
    r0, r1 = (a + 1) % 3, (a + 2) % 3
    fwd = s.face_edge_forward
    loop = np.stack([_own_side(top, s, t, a), _own_side(top, s, t, r0),
                     base_d3 + np.arange(K), _own_side(top, s, t, r1)], axis=1)
    forward = np.stack([fwd[t, a], fwd[t, r0], np.ones(K, bool), fwd[t, r1]], axis=1)
    return FaceBlock(layout=BSplineLayout.bezier(1, ofr.DEG_Y), poles=num / den[..., None],
                     weights=np.ascontiguousarray(den), loop_edges=loop, loop_forward=forward,
                     pcurve_uv=_side_pcurves(forward), element=t, part=None)
