"""Exact offset → kernel-neutral shell of rational (10, 10) tensor-product faces.

Each rational triangular offset piece (degree 10) is rewritten exactly over the unit
square by (u, v, w) = ((1-y)(1-x), (1-y)x, y) (:func:`.offset.duffy_matrix`).  Why this
route:

* the tensor coefficients are blossom values of the triangular patch at points of its
  own triangle, so positive triangular weights give positive tensor weights (OCCT rejects
  others) — the tensor-product extension of the triangle to the whole square, which the
  trimmed route needs, has no such guarantee;
* the faces are untrimmed: their boundaries are iso-lines with straight pcurves, so
  shared edges are exact and SameParameter holds by construction;
* the price is one collapsed side per piece (y = 1, at the w-vertex), a degenerated edge
  like a cone apex — and the biangle's own collapsed side (Jüttler–Sampoli, Remark in
  5.3) becomes a second one.  One face per piece (2 per sub-patch) keeps the face count
  as low as the paper's degree-10 representation allows.

Square sides (CCW loop y=0, x=1, y=1, x=0) of the pieces of sub-patch l (corners r, s, t
= v[(l+1)%3], v[(l+2)%3], centre):

    R: y=0 outer mesh edge r→s | x=1 inner edge s→centre | y=1 collapsed at centre |
       x=0 small circle edge r→centre (traversed backwards)
    B: y=0 collapsed at r | x=1 small circle edge r→centre | y=1 collapsed at centre |
       x=0 inner edge r→centre (traversed backwards)

Edge curves are the degree-10 boundary coefficients of one face (they are shared
exactly, up to round-off, by the neighbour, because both use the standard-form arc).
"""

from __future__ import annotations

import numpy as np

from ..bernstein import idx
from ..faces import BSplineLayout, FaceBlock, ShellDescription
from .offset import DEG, duffy_matrix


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


def offset_shell_description(off, name: str) -> ShellDescription:
    """Shell description of an :class:`~lnsurf_cad.ln.offset.LNOffset`."""
    fam = off.family
    s = fam.surface
    T = s.n_elements
    E = len(s.edges)
    nV = len(s.vertices)
    num = off.numerator  # (T, 3, 2, 66, 3)
    den = off.denominator  # (T, 3, 2, 66)

    def curve(t, l, q, side):
        ii = _edge_coeff_index(side)
        w = den[t, l, q][..., ii]
        return num[t, l, q][..., ii, :] / w[..., None], w

    # vertices: offsets of the mesh vertices and of the element centres
    c_uv = idx(DEG, DEG, 0, 0)
    c_w = idx(DEG, 0, 0, DEG)
    nrm = s.normals / np.linalg.norm(s.normals, axis=1, keepdims=True)
    vert_of = s.vertices + off.distance * nrm  # exact; overwritten by the faces' corners
    corner_pts = num[:, :, 0, c_uv] / den[:, :, 0, c_uv, None]  # R's u-vertex = corner r
    r_corner = s.faces[:, [1, 2, 0]]  # corner r of sub-patch l is faces[:, (l+1)%3]
    vert_of[r_corner.ravel()] = corner_pts.reshape(-1, 3)
    centres = num[:, 0, 0, c_w] / den[:, 0, 0, c_w, None]
    vertices = np.concatenate([vert_of, centres])

    # edges, in blocks: mesh edges E, inner edges 3T (corner k -> centre), small circles
    # 3T (sub-patch l, r -> centre), degenerate 9T (R@centre, B@r, B@centre per sub-patch)
    from ..mesh import edge_face_table

    ef = edge_face_table(s.face_edges, E)[:, 0]
    kk = np.argmax(s.face_edges[ef] == np.arange(E)[:, None], axis=1)
    p_m, w_m = curve(ef, kk, 0, "uv")
    rev = ~s.face_edge_forward[ef, kk]
    p_m[rev], w_m[rev] = p_m[rev, ::-1], w_m[rev, ::-1]
    tt = np.repeat(np.arange(T), 3)
    ks = np.tile(np.arange(3), T)
    p_i, w_i = curve(tt, (ks + 1) % 3, 0, "vw")  # R of sub-patch with s-corner k
    ll = ks
    p_c, w_c = curve(tt, ll, 0, "uw")
    centre_of = nV + tt
    r_of = s.faces[tt, (ll + 1) % 3]
    deg_vert = np.concatenate([centre_of, r_of, centre_of])
    p_d = np.repeat(vertices[deg_vert][:, None, :], DEG + 1, axis=1)
    w_d = np.ones((len(deg_vert), DEG + 1))

    base_i, base_c, base_d = E, E + 3 * T, E + 6 * T
    edge_poles = np.concatenate([p_m, p_i, p_c, p_d])
    edge_weights = np.concatenate([w_m, w_i, w_c, w_d])
    edge_vertices = np.concatenate(
        [
            s.edges,
            np.stack([s.faces.ravel(), centre_of], axis=1),
            np.stack([r_of, centre_of], axis=1),
            np.stack([deg_vert, deg_vert], axis=1),
        ]
    )
    degenerate = np.zeros(len(edge_vertices), dtype=bool)
    degenerate[base_d:] = True

    # faces: (t, l, q) -> 6T faces; poles from the exact Duffy rewrite
    Tm = duffy_matrix(DEG).reshape((DEG + 1) ** 2, -1)  # (121, 66)
    n2 = (DEG + 1) ** 2
    wts = (den.reshape(-1, 66) @ Tm.T).reshape(-1, DEG + 1, DEG + 1)
    numf = num.reshape(-1, 66, 3)
    hom = (Tm @ numf.transpose(1, 0, 2).reshape(66, -1)).reshape(n2, -1, 3)
    poles = (hom.transpose(1, 0, 2) / wts.reshape(-1, n2, 1)).reshape(-1, DEG + 1, DEG + 1, 3)
    F = 6 * T
    ft = np.repeat(np.arange(T), 6)
    fl = np.tile(np.repeat(np.arange(3), 2), T)
    fq = np.tile(np.array([0, 1]), 3 * T)
    sub = 3 * ft + fl
    outer = s.face_edges[ft, fl]
    fwd = s.face_edge_forward[ft, fl]
    s_corner, r_corner_l = (fl + 2) % 3, (fl + 1) % 3
    loop = np.empty((F, 4), dtype=np.int64)
    forward = np.empty((F, 4), dtype=bool)
    R = fq == 0
    Bq = ~R
    # R: outer, inner(s), degenerate@centre, small circle (backwards)
    loop[R] = np.stack(
        [outer[R], base_i + 3 * ft[R] + s_corner[R], base_d + sub[R], base_c + sub[R]], axis=1
    )
    forward[R] = np.stack([fwd[R], np.ones(R.sum(), bool), np.ones(R.sum(), bool),
                           np.zeros(R.sum(), bool)], axis=1)
    # B: degenerate@r, small circle, degenerate@centre, inner(r) (backwards)
    nT3 = 3 * T
    loop[Bq] = np.stack(
        [base_d + nT3 + sub[Bq], base_c + sub[Bq], base_d + 2 * nT3 + sub[Bq],
         base_i + 3 * ft[Bq] + r_corner_l[Bq]], axis=1
    )
    forward[Bq] = np.stack([np.ones(Bq.sum(), bool), np.ones(Bq.sum(), bool),
                            np.ones(Bq.sum(), bool), np.zeros(Bq.sum(), bool)], axis=1)
    # pcurves in edge direction (start uv, end uv); sides in loop order y0, x1, y1, x0
    side_loop = np.array([[[0, 0], [1, 0]], [[1, 0], [1, 1]], [[1, 1], [0, 1]], [[0, 1], [0, 0]]],
                         dtype=float)
    pc = np.broadcast_to(side_loop, (F, 4, 2, 2)).copy()
    flip = ~forward
    pc[flip] = pc[flip][:, ::-1]
    block = FaceBlock(
        layout=BSplineLayout.bezier(DEG, DEG),
        poles=poles,
        weights=wts,
        loop_edges=loop,
        loop_forward=forward,
        pcurve_uv=pc,
        element=ft,
    )
    real = ~degenerate
    uses = np.bincount(loop.ravel(), minlength=len(edge_vertices))
    return ShellDescription(
        name=name,
        vertices=vertices,
        edge_vertices=edge_vertices,
        edge_poles=edge_poles,
        edge_weights=edge_weights,
        blocks=(block,),
        boundary_edges=np.nonzero((uses == 1) & real)[0],
        edge_degenerate=degenerate,
    )
