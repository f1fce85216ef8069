"""Thick solids: the region between an LN surface and its exact offset at distance d.

The solid is bounded by (issue 11 item 3)

* the base surface (:mod:`.shell`) and its offset (:mod:`.offset_shell`), one of them
  reversed so that every face's normal points out of the solid (the base for d > 0);
* one side wall per boundary edge of the mesh: the ruled surface swept by the normal
  segment [x, x + d·n̂] along that edge, between the base's boundary curve and the
  offset's; its two sides are the straight normal segments at the boundary vertices,
  shared with the neighbouring walls.

Exactness.  Along a boundary edge of a rational LN element the offset curve is
A(s)/D(s) + d·Bd(s)/D(s) in the parameter s of the standard-form arc of its normals
(:mod:`.offset`, (45) restricted to the edge), and A(s)/D(s) is the base curve in the same
parameter: the wall [A + v·d·Bd]/D, v ∈ [0, 1], is a rational (10, 1) face whose rulings
are exactly the normal segments, so it meets the offset in the offset's own edge curve.
The base's boundary edge is therefore written in that parameter too (degree 10 rational,
the same point set as the LN cubic), and its pcurve on the base face is the rational
quadratic u = σ/(ρ + σ), v = 0 with (ρ, σ) = M⁻¹U(s) — the substitution (35) on that edge.
The curved sides of cylinder elements (:mod:`.offset_ruled`) are written the same way: the
base curve in the arc's parameter y (the face (O2) at d = 0) and the pcurve u = P/(P + Q).
Boundary edges of planar elements keep their cubic and the wall is the translation
(exact); those of fallback elements join the base cubic to the approximated offset curve
with straight rulings (as approximate as that offset).

Every edge of the solid is written at degree 10 (the base's quartics elevated), so one
shell description holds it; it is flagged ``solid`` for the writers.  A closed surface
gives a hollow solid: its two closed shells (base and offset, no walls), the inner one
bounding the void (OCCT: one solid with two shells; STEP: BREP_WITH_VOIDS).  Not supported
yet (refused in one line): creases (the two sides' offsets leave a gap there), and offsets
that self-intersect (1 − d·κ ≤ 0 somewhere, :meth:`.offset.LNOffset.self_intersections`).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..bernstein import elevate_to
from ..errors import ConstructionError
from ..faces import BSplineLayout, FaceBlock, PlanarFace, ShellDescription, compact
from .offset import DEG
from .offset_shell import _TRI2_EDGE, _edge_coeff_index, _unit_rows


def thick_solid_description(surface, distance: float, name: str | None = None
                            ) -> ShellDescription:
    """The closed shell of the thick solid between ``surface`` and its offset at
    ``distance`` (kernel-neutral; ``solid=True``).

    Raises:
        ConstructionError: closed surface, creases, or a self-intersecting offset.
    """
    from .offset import offset_family

    d = float(distance)
    if not np.isfinite(d) or d == 0:
        raise ConstructionError(f"thickness must be finite and non-zero, got {distance!r}")
    nm = name or f"solid {d:g}"
    if np.asarray(surface.crease_edges, bool).any():
        raise ConstructionError(
            f"{int(np.count_nonzero(surface.crease_edges))} crease edge(s): a thick solid "
            "across creases needs the rolling-ball closure between the two sides' offsets "
            "(not supported yet)")
    fam = offset_family(surface)
    off = fam.at(d)
    bad = off.self_intersections()
    if len(bad):
        raise ConstructionError(
            f"the offset at {d:g} self-intersects (1 - d·κ ≤ 0) at {len(bad)} element(s), "
            f"e.g. element {int(bad[0])}: no thick solid of that thickness")
    base = surface.to_shell_description("base")
    offd = off.to_shell_description("offset")
    if len(base.boundary_edges) == 0:
        return _hollow_solid(base, offd, d, nm)

    # --- boundary edges: base edge id, offset edge id, element, sub-patch ------------------
    ev_b = base.edge_vertices[base.boundary_edges]
    mesh_v = _index_of(surface.vertices, base.vertices[ev_b])  # (B, 2) mesh vertex ids
    cn = _unit_rows(surface.corner_normals)
    # the offset's vertices as offset_shell computes them (bitwise equal)
    moved = (surface.vertices[surface.faces] + d * cn).reshape(-1, 3)
    vert_off = np.zeros((len(surface.vertices), 3))
    vert_off[surface.faces.ravel()] = moved
    off_v = _index_of(offd.vertices, vert_off[mesh_v])  # (B, 2) offset vertex ids
    off_edge = _edge_lookup(offd, offd.boundary_edges)
    e_off = np.array([off_edge[(int(a), int(b))] for a, b in off_v])
    edge_lookup = {(int(a), int(b)): k for k, (a, b) in enumerate(surface.edges)}
    mesh_e = np.array([edge_lookup.get((int(a), int(b)), edge_lookup.get((int(b), int(a)), -1))
                       for a, b in mesh_v])
    if (mesh_e < 0).any():
        raise ConstructionError("thick solid: a boundary edge of the base is not a mesh edge")
    t_of, l_of = _element_slot(surface, mesh_e)
    # base and offset boundary edges must run the same way (both along surface.edges)
    same_dir = (off_v[:, 0] == offd.edge_vertices[e_off, 0])
    if not same_dir.all():
        raise ConstructionError("thick solid: base and offset boundary edges disagree")

    # --- edges of the solid -----------------------------------------------------------
    nVb, nEb = len(base.vertices), len(base.edge_vertices)
    b_poles = elevate_to(base.edge_poles, DEG)
    b_weights = np.ones(b_poles.shape[:2])
    rpos = np.full(surface.n_elements, -1)
    rpos[fam.rational] = np.arange(len(fam.rational))
    rational = rpos[t_of] >= 0
    conic = {}  # base face (element, part) -> homogeneous pcurve of its outer edge
    if rational.any():
        ii = _edge_coeff_index("uv")
        r, l_ = rpos[t_of[rational]], l_of[rational]
        A = fam.A[r, l_, 0][:, ii]  # (k, 11, 3): W·X along r -> s
        Dw = fam.D[r, l_, 0][:, ii]
        rho = fam.subst[r, l_, 0][:, _TRI2_EDGE]  # (k, 3, 3): (ρ, σ, τ) along r -> s
        fwd = surface.face_edge_forward[t_of[rational], l_of[rational]]
        P, W = A / Dw[..., None], Dw
        h = np.stack([rho[..., 1], np.zeros_like(rho[..., 1]), rho[..., 0] + rho[..., 1]], -1)
        rev = ~fwd  # the mesh edge runs s -> r on this element: reverse the curve
        P[rev], W[rev], h[rev] = P[rev, ::-1], W[rev, ::-1], h[rev, ::-1]
        ids = base.boundary_edges[rational]
        b_poles[ids], b_weights[ids] = P, W
        for k, (t, l) in enumerate(zip(t_of[rational].tolist(), l_of[rational].tolist(),
                                       strict=True)):
            conic[(t, l)] = h[k]
    upos = (fam.ruled.positions(surface.n_elements) if fam.ruled is not None
            else np.full(surface.n_elements, -1))
    ruled = upos[t_of] >= 0
    if ruled.any():  # cylinder elements: their faces' parameter y on the curved sides
        from .offset_ruled import edge_map, elevate_rational, outer_curves

        u, l_ = upos[t_of[ruled]], l_of[ruled]
        P, W = elevate_rational(*outer_curves(fam.ruled, 0.0, u, l_), DEG)
        rel = (l_ - fam.ruled.apex[u]) % 3
        # fraction from the sub-patch's r along its outer edge (v = 0 on the base face)
        rho = edge_map(fam.ruled, u, l_)
        h = np.stack([rho[..., 1], np.zeros_like(rho[..., 1]), rho[..., 0] + rho[..., 1]], -1)
        fwd = surface.face_edge_forward[t_of[ruled], l_of[ruled]]
        rev = ~fwd
        P, W, h = P.copy(), W.copy(), h.copy()
        P[rev], W[rev], h[rev] = P[rev, ::-1], W[rev, ::-1], h[rev, ::-1]
        curved = rel != 0  # the ruling edge is linear in both: nothing to change
        ids = base.boundary_edges[ruled]
        b_poles[ids[curved]], b_weights[ids[curved]] = P[curved], W[curved]
        for k in np.nonzero(curved)[0]:
            conic[(int(t_of[ruled][k]), int(l_[k]))] = h[k]
    # rulings: base vertex -> offset vertex at every boundary vertex
    bv = np.unique(ev_b.ravel())
    bv_off = dict(zip(ev_b.ravel().tolist(), (off_v.ravel() + nVb).tolist(), strict=True))
    ruling_of = {int(v): k for k, v in enumerate(bv)}
    t = np.linspace(0.0, 1.0, DEG + 1)[None, :, None]
    pa = base.vertices[bv][:, None, :]
    pb = offd.vertices[[bv_off[int(v)] - nVb for v in bv]][:, None, :]
    r_poles = pa + t * (pb - pa)
    nEo = len(offd.edge_vertices)
    o_weights = offd.edge_weights if offd.edge_weights is not None else np.ones(
        offd.edge_poles.shape[:2])
    o_poles = elevate_to(offd.edge_poles, DEG)
    edge_poles = np.concatenate([b_poles, o_poles, r_poles])
    edge_weights = np.concatenate([b_weights, o_weights, np.ones(r_poles.shape[:2])])
    edge_vertices = np.concatenate([
        base.edge_vertices, offd.edge_vertices + nVb,
        np.stack([bv, [bv_off[int(v)] for v in bv]], axis=1)])
    degenerate = np.concatenate([
        np.zeros(nEb, bool),
        np.zeros(nEo, bool) if offd.edge_degenerate is None else offd.edge_degenerate,
        np.zeros(len(bv), bool)])
    first_ruling = nEb + nEo

    # --- faces ------------------------------------------------------------------------
    flip_base, flip_off = d > 0, d < 0
    blocks = [_with_outer_conics(b, conic) for b in base.blocks]
    blocks = [_reversed(b) if flip_base else b for b in blocks]
    blocks += [_reversed(b) if flip_off else b for b in
               (_shift(b, nEb) for b in offd.blocks)]
    lf = _base_loop_forward(base, base.boundary_edges)
    blocks.append(_walls(base.boundary_edges, e_off, nEb, lf, d, ev_b, ruling_of,
                         first_ruling, b_poles, b_weights, o_poles, o_weights))
    planar = [(_reversed_planar(pf) if flip_base else pf) for pf in base.planar_faces]
    planar += [(_reversed_planar(pf) if flip_off else pf) for pf in
               (_shift_planar(pf, nEb) for pf in offd.planar_faces)]
    desc = ShellDescription(
        name=nm, vertices=np.concatenate([base.vertices, offd.vertices]),
        edge_vertices=edge_vertices, edge_poles=edge_poles, edge_weights=edge_weights,
        blocks=tuple(blocks), boundary_edges=np.zeros(0, np.int64),
        edge_degenerate=degenerate if degenerate.any() else None,
        edge_tolerance=_tolerances(offd, nEb, len(bv)), planar_faces=tuple(planar),
        solid=True)
    out = compact(desc)
    from ..faces import face_edge_uses

    uses = face_edge_uses(out)
    if out.edge_degenerate is not None:
        uses = uses[~np.asarray(out.edge_degenerate, bool)]
    if not (uses == 2).all():
        raise ConstructionError("thick solid: the shell is not closed (an edge is used "
                                f"{int(uses.min())} or {int(uses.max())} times)")
    return out


def _hollow_solid(base, offd, d: float, name: str) -> ShellDescription:
    """The solid between a closed surface and its offset: two closed shells, no walls.
    Every face points out of the material (the base reversed for d > 0, the offset for
    d < 0).  The outer shell -- the larger of the two, the offset for d > 0 with outward
    normals -- comes first, so that it is piece 0 (``ShellDescription.solid``); the other
    bounds the void."""
    from ..faces import face_edge_uses

    nEb = len(base.edge_vertices)
    base_blocks = [_reversed(b) if d > 0 else b for b in base.blocks]
    off_blocks = [_reversed(b) if d < 0 else b for b in (_shift(b, nEb) for b in offd.blocks)]
    base_planar = [(_reversed_planar(pf) if d > 0 else pf) for pf in base.planar_faces]
    off_planar = [(_reversed_planar(pf) if d < 0 else pf) for pf in
                  (_shift_planar(pf, nEb) for pf in offd.planar_faces)]
    # (base and offset have the same elements: both lists put the outer one first)
    offset_outside = np.ptp(offd.vertices, axis=0).max() > np.ptp(base.vertices, axis=0).max()
    blocks = off_blocks + base_blocks if offset_outside else base_blocks + off_blocks
    planar = off_planar + base_planar if offset_outside else base_planar + off_planar
    o_weights = offd.edge_weights if offd.edge_weights is not None else np.ones(
        offd.edge_poles.shape[:2])
    degenerate = np.concatenate([
        np.zeros(nEb, bool) if base.edge_degenerate is None else base.edge_degenerate,
        np.zeros(len(offd.edge_vertices), bool) if offd.edge_degenerate is None
        else offd.edge_degenerate])
    tol = None
    if offd.edge_tolerance is not None:
        tol = np.concatenate([np.zeros(nEb), offd.edge_tolerance])
    desc = ShellDescription(
        name=name, vertices=np.concatenate([base.vertices, offd.vertices]),
        edge_vertices=np.concatenate([base.edge_vertices,
                                      offd.edge_vertices + len(base.vertices)]),
        edge_poles=np.concatenate([elevate_to(base.edge_poles, DEG),
                                   elevate_to(offd.edge_poles, DEG)]),
        edge_weights=np.concatenate([np.ones((nEb, DEG + 1)), o_weights]),
        blocks=tuple(blocks), boundary_edges=np.zeros(0, np.int64),
        edge_degenerate=degenerate if degenerate.any() else None, edge_tolerance=tol,
        planar_faces=tuple(planar), solid=True)
    out = compact(desc)
    uses = face_edge_uses(out)
    if out.edge_degenerate is not None:
        uses = uses[~np.asarray(out.edge_degenerate, bool)]
    if not (uses == 2).all():
        raise ConstructionError("thick solid: a shell is not closed")
    return out


# ------------------------------------------------------------------------------ helpers


def _index_of(points: np.ndarray, query: np.ndarray) -> np.ndarray:
    """Indices of the rows of ``points`` equal to each query point (exact)."""
    table = {p.tobytes(): i for i, p in enumerate(np.ascontiguousarray(points, float))}
    q = np.ascontiguousarray(query, float)
    flat = q.reshape(-1, 3)
    out = np.array([table.get(p.tobytes(), -1) for p in flat]).reshape(q.shape[:-1])
    if (out < 0).any():
        raise ConstructionError("thick solid: a boundary vertex of the offset was not found")
    return out


def _edge_lookup(desc, ids):
    out = {}
    for e in ids.tolist():
        a, b = desc.edge_vertices[e]
        out[(int(a), int(b))] = e
        out[(int(b), int(a))] = e
    return out


def _element_slot(surface, mesh_e):
    """(element, slot) of the one element on each boundary mesh edge."""
    flat = np.asarray(surface.face_edges).ravel()
    order = np.argsort(flat, kind="stable")
    pos = order[np.searchsorted(flat[order], mesh_e)]
    return pos // 3, pos % 3


def _base_loop_forward(base, ids):
    """Whether the base face on each boundary edge runs along it (its own loop)."""
    out = np.zeros(len(ids), bool)
    where = {int(e): k for k, e in enumerate(ids)}
    for b in base.blocks:
        sel = np.isin(b.loop_edges, ids)
        for f, m in zip(*np.nonzero(sel), strict=True):
            out[where[int(b.loop_edges[f, m])]] = bool(b.loop_forward[f, m])
    for pf in base.planar_faces:
        for e, fw in pf.loops:
            for ee, ff in zip(np.asarray(e).tolist(), np.asarray(fw).tolist(), strict=True):
                if ee in where:
                    out[where[ee]] = bool(ff)
    return out


def _as_conics(uv: np.ndarray) -> np.ndarray:
    """Straight pcurves (F, L, 2, 2) as rational quadratics (F, L, 3, 3) (same parameter)."""
    mid = (uv[:, :, 0] + uv[:, :, 1]) / 2
    pts = np.stack([uv[:, :, 0], mid, uv[:, :, 1]], axis=2)
    return np.concatenate([pts, np.ones(pts.shape[:-1] + (1,))], axis=-1)


def _with_outer_conics(b: FaceBlock, conic: dict) -> FaceBlock:
    """The base block with the conic pcurves of its re-parametrised boundary edges."""
    if not conic:
        return b
    hit = [(f, conic[(int(t), int(l))]) for f, (t, l) in
           enumerate(zip(b.element.tolist(), b.part.tolist(), strict=True))
           if (int(t), int(l)) in conic]
    if not hit:
        return b
    h = _as_conics(np.asarray(b.pcurve_uv, float)) if b.pcurve_conic is None else \
        np.array(b.pcurve_conic, float)
    for f, hc in hit:  # slot 0 is the outer edge, in the edge's own direction
        h[f, 0] = hc
    return replace(b, pcurve_conic=h)


def _reversed(b: FaceBlock) -> FaceBlock:
    """The same faces with the opposite orientation: u and v swapped (the normal turns),
    the loops reversed so that they run counter-clockwise again."""
    lay = b.layout
    layout = BSplineLayout(lay.degree_v, lay.degree_u, lay.knots_v, lay.mults_v,
                           lay.knots_u, lay.mults_u)
    uv = np.asarray(b.pcurve_uv)[:, ::-1][..., ::-1]
    conic = None
    if b.pcurve_conic is not None:
        conic = np.array(b.pcurve_conic)[:, ::-1][..., [1, 0, 2]]
    return replace(b, layout=layout, poles=np.swapaxes(b.poles, 1, 2),
                   weights=None if b.weights is None else np.swapaxes(b.weights, 1, 2),
                   loop_edges=b.loop_edges[:, ::-1], loop_forward=~b.loop_forward[:, ::-1],
                   pcurve_uv=np.ascontiguousarray(uv), pcurve_conic=conic)


def _reversed_planar(pf: PlanarFace) -> PlanarFace:
    u, v = np.asarray(pf.axes, float)
    loops = tuple((np.asarray(e)[::-1], ~np.asarray(fw, bool)[::-1]) for e, fw in pf.loops)
    tri = None if pf.triangles is None else np.asarray(pf.triangles)[:, ::-1]
    return replace(pf, axes=np.stack([u, -v]), loops=loops, triangles=tri)


def _shift(b: FaceBlock, n: int) -> FaceBlock:
    return replace(b, loop_edges=b.loop_edges + n)


def _shift_planar(pf: PlanarFace, n: int) -> PlanarFace:
    return replace(pf, loops=tuple((np.asarray(e) + n, fw) for e, fw in pf.loops))


def _tolerances(offd, nEb, n_rulings):
    if offd.edge_tolerance is None:
        return None
    return np.concatenate([np.zeros(nEb), offd.edge_tolerance, np.zeros(n_rulings)])


def _walls(e_base, e_off, nEb, lf, d, ev_b, ruling_of, first_ruling, b_poles, b_weights,
           o_poles, o_weights) -> FaceBlock:
    """One (10, 1) face per boundary edge: row 0 the base curve, row 1 the offset curve
    (their own weights), u along the base face's loop for d > 0 (against it for d < 0) so
    that x_u × x_v points out of the solid."""
    n = len(e_base)
    along = lf == (d > 0)  # u runs along the edge's own direction
    bottom_p, bottom_w = b_poles[e_base].copy(), b_weights[e_base].copy()
    top_p = o_poles[e_off].copy()
    top_w = o_weights[e_off].copy()
    rev = ~along
    for a in (bottom_p, bottom_w, top_p, top_w):
        a[rev] = a[rev, ::-1]
    poles = np.stack([bottom_p, top_p], axis=2)  # (n, 11, 2, 3)
    weights = np.stack([bottom_w, top_w], axis=2)
    start = np.where(along, ev_b[:, 0], ev_b[:, 1])  # base vertex at u = 0
    end = np.where(along, ev_b[:, 1], ev_b[:, 0])
    r_start = first_ruling + np.array([ruling_of[int(v)] for v in start])
    r_end = first_ruling + np.array([ruling_of[int(v)] for v in end])
    loop = np.stack([e_base, r_end, e_off + nEb, r_start], axis=1)
    forward = np.stack([along, np.ones(n, bool), ~along, np.zeros(n, bool)], axis=1)
    p00, p10, p01, p11 = [0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]
    a = along[:, None, None]
    uv = np.stack([np.where(a, [[p00, p10]], [[p10, p00]]),
                   np.broadcast_to([p10, p11], (n, 2, 2)),
                   np.where(a, [[p01, p11]], [[p11, p01]]),
                   np.broadcast_to([p00, p01], (n, 2, 2))], axis=1)
    return FaceBlock(layout=BSplineLayout.bezier(DEG, 1), poles=poles, weights=weights,
                     loop_edges=loop, loop_forward=forward,
                     pcurve_uv=np.ascontiguousarray(uv, float),
                     element=np.full(n, -1), part=None)


def steiner_volume(surface, distance: float, order: int = 10) -> float:
    """Volume of the thick solid by Steiner's formula, independently of its faces:
    V = |∫₀ᵈ ∫_S (1 − τκ₁)(1 − τκ₂) dA dτ| = |d·A − d²/2·∫(κ₁ + κ₂) dA + d³/3·∫κ₁κ₂ dA|,
    with the exact curvatures and area element of the LN sub-patches (κ > 0 bending
    towards the normal), integrated by Gauss–Legendre rules of ``order`` points on the
    collapsed square of every sub-patch.  Valid when the normal segments do not cross
    (no self-intersection), which :func:`thick_solid_description` checks."""
    from ..bernstein import derivative_matrices, tri_basis
    from .offset import principal_curvatures

    x, w = np.polynomial.legendre.leggauss(order)
    x, w = (x + 1) / 2, w / 2
    xi, eta = np.meshgrid(x, x, indexing="ij")
    wq = (w[:, None] * w[None, :] * xi).ravel()  # Duffy Jacobian ξ
    xi, eta = xi.ravel(), eta.ravel()
    rst = np.stack([1 - xi, xi * (1 - eta), xi * eta], axis=1)
    D1, D2, _ = derivative_matrices(4)
    B3 = tri_basis(3, rst)
    P = surface.patches
    x1 = np.einsum("mn,nb,tlbd->tlmd", B3, D1, P)
    x2 = np.einsum("mn,nb,tlbd->tlmd", B3, D2, P)
    dA = np.linalg.norm(np.cross(x1, x2), axis=-1) * wq  # (T, 3, M)
    k1, k2 = principal_curvatures(P, rst)
    d = float(distance)
    area = dA.sum()
    mean2 = ((k1 + k2) * dA).sum()
    gauss = ((k1 * k2) * dA).sum()
    return abs(d * area - d * d / 2 * mean2 + d ** 3 / 3 * gauss)
