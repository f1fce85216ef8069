"""Algorithm LINNOR (Peters 1990) on a triangle/quad mesh: assumptions, Step 1, Step 2.

Pipeline (vectorised; Python loops only over valences and, for merging, grid rows):

1. facets and topology (quads are bicubic patches, their diagonals are not edges);
2. Assumption 1.1: shape(i, j) < 0 on an edge (an inflection) is refused by name;
3. curvature weights ω = shape(i, j) (Sec. 5), or 1;
4. Step 1: the tangent constraints (4) at every data point, solved as (5), batched by
   valence; inconsistent systems (even points with S^k ≠ 0, Theorem 4.2; dependent
   normals violating (13)/(14), Theorem 4.5) get least-squares tangents, reported;
5. boundary cubics from the tangents; Step 2: interior coefficients (6) / (7);
6. inconsistencies: the G¹ defect they cause is measured on the edges around them and
   reported in ``notes``; Assumption 1.2 (b) is checked and reported;
7. structured quad regions are found for merging on output.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import ConstructionError, InputError
from . import tangents as tg
from .checks import edge_g1, facet_orientation
from .patches import corner_data, quad_patches, triangle_patches
from .split import choose_split, left_facets, split_pieces
from .surface import LinnorSurface
from .topology import build_topology, facet_halfedges, facets_of, find_grids

#: relative residual (per mean edge length / facet size) above which a system counts as
#: inconsistent (its facets are split by default), plus the round-off allowance below
CONSISTENCY_TOL = 1e-12
#: round-off of a residual: ROUNDOFF × |coordinates| / local size (relative), so that far
#: from the origin consistent systems are not taken for inconsistent ones
ROUNDOFF = 256 * np.finfo(float).eps
#: how many places a one-line message names before "and N more"
_NAMED = 6


def _where_v(mesh, i: int) -> str:
    vl = getattr(mesh, "vertex_lines", None)
    if vl is not None and 0 <= i < len(vl) and vl[i] > 0:
        return f"vertex {i} (line {int(vl[i])})"
    return f"vertex {i}"


def _more(n: int) -> str:
    return f" and {n - _NAMED} more" if n > _NAMED else ""


def _mean_ring_length(topo, V):
    """(V,) mean length of the edges at each vertex."""
    e = topo.edges
    L = np.linalg.norm(V[e[:, 1]] - V[e[:, 0]], axis=1)
    s = np.bincount(e.ravel(), weights=np.repeat(L, 2), minlength=len(V))
    c = np.bincount(e.ravel(), minlength=len(V))
    return s / np.maximum(c, 1)


def interpolate_linnor(mesh, *, curvature_weights: bool = True, merge_grids: bool = True,
                       strict: bool = False, allow_folds: bool = False,
                       split: str = "needed", progress=None) -> LinnorSurface:
    """LINNOR surface through the mesh vertices with the given normals.

    Args:
        mesh: a :class:`lnsurf_cad.mesh.Mesh` with consistently oriented facets and unit
            normals (as returned by :func:`lnsurf_cad.mesh.validate_mesh`); its quads
            (``mesh.quads``) become bicubic patches, its other triangles cubic patches.
        curvature_weights: use ω = shape(i, j) for the boundary normals (Sec. 5); False
            gives the plain algorithm of Sec. 3 (ω = 1).
        merge_grids: default of :meth:`LinnorSurface.to_shell_description`: structured
            quad regions become single B-spline faces.
        strict: raise instead of reporting when a tangent or interior system is
            inconsistent (G¹ then only holds approximately).
        allow_folds: return a surface whose patches fold or cusp (flagged in
            ``quad_orientation`` / ``tri_orientation`` and ``notes``) instead of raising.
        split: "needed" (default): split the facets needed to make every tangent and
            interior system consistent into cubic pieces (:mod:`lnsurf_cad.linnor.split`),
            so that the surface is G¹ to round-off; "none": Peters' one patch per facet
            (inconsistent systems get least-squares solutions, their G¹ defect is
            measured and reported); "all": split every facet.
        progress: optional callable(stage: str, fraction: float).

    Returns:
        The :class:`LinnorSurface`.

    Raises:
        InputError: data that imply an inflection on an edge (Assumption 1.1), bad
            topology (non-manifold, inconsistent orientation), non-finite data.
        ConstructionError: patches that fold or cusp (the patch normal turns against the
            data normals, Sec. 5; unless ``allow_folds``), or ``strict`` and an
            inconsistent system.
    """
    report = (lambda s, f: progress(s, f)) if progress else (lambda s, f: None)
    if split not in SPLIT_MODES:
        raise ValueError(f"split must be one of {SPLIT_MODES}, not {split!r}")
    V = np.ascontiguousarray(mesh.vertices, dtype=float)
    N = np.ascontiguousarray(mesh.normals, dtype=float)
    src = getattr(mesh, "source", "") or ""
    pre = f"{src}: " if src else ""
    quads, tris = facets_of(mesh)
    if len(quads) + len(tris) == 0:
        raise InputError(f"{pre}mesh has no facets")
    report("topology", 0.0)
    topo = build_topology(quads, tris, len(V), getattr(mesh, "vertex_lines", None))
    used = topo.valence > 0
    if not np.all(np.isfinite(V[used])) or not np.all(np.isfinite(N[used])):
        raise InputError(f"{pre}vertices or normals are not finite")
    nlen = np.linalg.norm(N[used], axis=1)
    if np.any(np.abs(nlen - 1.0) > 1e-6):
        i = int(np.flatnonzero(used)[np.argmax(np.abs(nlen - 1.0) > 1e-6)])
        raise InputError(f"{pre}{_where_v(mesh, i)}: normal is not of unit length "
                         "(validate the mesh first)")
    notes: list[str] = []

    # ---- Assumption 1.1 and the curvature weights
    sa, sb, shape, flat, half_flat = tg.shape_values(V, N, topo.edges)
    bad = np.flatnonzero(~flat & ~half_flat & (shape < 0))
    if len(bad):
        parts = [f"({int(topo.edges[e, 0])}, {int(topo.edges[e, 1])}) shape {shape[e]:.3g}"
                 for e in bad[:_NAMED]]
        raise InputError(
            f"{pre}{len(bad)} edge(s) where the data imply an inflection (shape(i,j) < 0, "
            f"Peters Assumption 1.1), so no linear boundary normal exists: edge "
            + ", ".join(parts) + _more(len(bad))
            + "; refine the mesh there or use --method ln"
        )
    if half_flat.any():
        hf = np.flatnonzero(half_flat)
        parts = [f"({int(topo.edges[e, 0])}, {int(topo.edges[e, 1])})" for e in hf[:_NAMED]]
        notes.append(
            f"{len(hf)} edge(s) whose chord lies in the tangent plane at one end only "
            f"(shape 0 or infinite, Assumption 1.1 borderline): weight 1 used on edge "
            + ", ".join(parts) + _more(len(hf))
        )
    omega = shape if curvature_weights else np.ones(len(shape))
    wh = tg.half_weights(omega)

    # ---- Step 1 (tangent constraints) and Step 2 (interior coefficients), splitting
    # facets where (4), (6) or (7) is inconsistent (module split)
    report("tangent constraints", 0.1)
    Lm = _mean_ring_length(topo, V)
    Lm_safe = np.where(Lm > 0, Lm, 1.0)
    st = _solve(topo, V, N, wh, split, Lm_safe)
    tangents, vres, vS = st.tangents, st.vres, st.vS
    bad_v = np.flatnonzero(used & (vres > st.v_tol))
    if st.split.any() and split == "needed":
        notes.append(_split_note(st))
    report("interior coefficients", 0.5)
    e = topo.edges
    cubics = np.stack([V[e[:, 0]], V[e[:, 0]] + tangents[0::2], V[e[:, 1]] + tangents[1::2],
                       V[e[:, 1]]], axis=1)
    qnets, tnets = st.qnets, st.tnets
    qres_rel, tres_rel = st.qres_rel, st.tres_rel

    # ---- Assumption 1.2 (b): projected facet edges at each corner span less than π
    badly_distributed = _check_distribution(topo, V, N, notes)

    report("grids", 0.8)
    Q = topo.n_quads
    grids = tuple(find_grids(topo, exclude=st.split[:Q])) if merge_grids else ()
    surface = LinnorSurface(
        vertices=V, normals=N, quads=topo.quads, triangles=topo.triangles,
        quad_patches=qnets, tri_patches=tnets, edges=topo.edges, edge_cubics=cubics,
        edge_weights=omega, quad_edges=topo.quad_edges, quad_forward=topo.quad_forward,
        tri_edges=topo.tri_edges, tri_forward=topo.tri_forward,
        edge_faces=topo.edge_faces, edge_sides=topo.edge_sides, tangents=tangents,
        vertex_valence=topo.valence, vertex_boundary=topo.ring_boundary,
        ring_start=topo.ring_start, ring_half=topo.ring_half,
        vertex_residual=vres, vertex_S=vS,
        inconsistent_vertices=bad_v, inconsistent_g1=np.zeros(len(bad_v)),
        quad_residual=qres_rel, tri_residual=tres_rel,
        quad_orientation=np.ones(len(topo.quads)), tri_orientation=np.ones(len(topo.triangles)),
        split_quads=np.flatnonzero(st.split[:Q]), quad_pieces=st.quad_pieces,
        split_triangles=np.flatnonzero(st.split[Q:]), tri_pieces=st.tri_pieces,
        grids=grids,
        curvature_weights=bool(curvature_weights), merge_grids=bool(merge_grids),
        notes=(),
    )

    # ---- folds and cusps (sampled orientation of every patch)
    report("orientation", 0.85)
    qo, to = facet_orientation(surface)
    surface = replace(surface, quad_orientation=qo, tri_orientation=to)
    fq = np.flatnonzero(~(qo > 0))
    ft = np.flatnonzero(~(to > 0))
    if len(fq) or len(ft):
        names = [f"quad {q} (vertices {', '.join(map(str, topo.quads[q]))}, min cos "
                 f"{qo[q]:.2f})" for q in fq[:_NAMED]]
        names += [f"triangle {t} (vertices {', '.join(map(str, topo.triangles[t]))}, min cos "
                  f"{to[t]:.2f})" for t in ft[:max(0, _NAMED - len(names))]]
        hint = ("refine the mesh there" if curvature_weights
                else "use the curvature weights (Peters Sec. 5)")
        if badly_distributed:
            hint = ("the data are not well distributed (Assumption 1.2 (b)) at vertex "
                    + ", ".join(map(str, badly_distributed[:_NAMED]))
                    + _more(len(badly_distributed)) + "; " + hint)
        msg = (f"{pre}{len(fq) + len(ft)} patch(es) fold or cusp (patch normal against the "
               f"data normals): " + "; ".join(names) + _more(len(fq) + len(ft)) + f"; {hint}")
        if not allow_folds:
            raise ConstructionError(msg, elements=list(fq) + [len(topo.quads) + t for t in ft])
        notes.append(msg)

    # ---- report inconsistencies with their measured G¹ defect
    bad_q = np.flatnonzero(qres_rel > st.f_tol[:Q])
    bad_t = np.flatnonzero(tres_rel > st.f_tol[Q:])
    g1_v = np.zeros(len(bad_v))
    if len(bad_v):
        g1_v = _vertex_defects(surface, bad_v)
        parts = []
        for i, v in enumerate(bad_v[:_NAMED]):
            k = int(topo.valence[v])
            kind = "even point" if k % 2 == 0 and not topo.ring_boundary[v] else "point"
            sk = f", S^k {vS[v]:.2e}" if np.isfinite(vS[v]) else ""
            parts.append(f"{_where_v(mesh, int(v))} ({kind}, {k} neighbours, residual "
                         f"{vres[v]:.2e}{sk}, G1 defect {g1_v[i]:.2e} rad)")
        msg = (f"{len(bad_v)} data point(s) whose tangent constraints (4) are inconsistent "
               f"(Peters Thm 4.2/4.5): least-squares tangents used, the surface is G1 only "
               f"up to max {g1_v.max():.2e} rad there: " + "; ".join(parts) + _more(len(bad_v)))
        if strict:
            raise ConstructionError(msg, elements=bad_v.tolist())
        notes.append(msg)
    if len(bad_q) or len(bad_t):
        els = np.concatenate([bad_q, Q + bad_t])
        ed = np.unique(np.concatenate([topo.quad_edges[bad_q].ravel(),
                                       topo.tri_edges[bad_t].ravel()]))
        _, ang, _ = edge_g1(surface, ed)
        worst = float(ang.max()) if len(ang) else 0.0
        names = [f"quad {q}" for q in bad_q[:_NAMED]]
        names += [f"triangle {t}" for t in bad_t[:max(0, _NAMED - len(names))]]
        msg = (f"{len(els)} facet(s) whose interior system ((6) triangles, (7) quads) is "
               f"inconsistent (dependent normals, Thm 4.7): closest coefficients used, G1 "
               f"defect up to {worst:.2e} rad on their edges: " + ", ".join(names)
               + _more(len(els)))
        if strict:
            raise ConstructionError(msg, elements=els.tolist())
        notes.append(msg)
    # rank deficits beyond the structural one (1 at even and boundary points, Thm 4.1;
    # one per (C) row left out at split facets, 1 at even points only without them):
    # dependent normals, Theorem 4.5 (planar or cylindrical data)
    k_, d_ = topo.valence, st.dropped
    structural = d_ + np.where(topo.ring_boundary | ((k_ % 2 == 0) & (d_ == 0)), 1, 0)
    dep = np.flatnonzero(used & (st.deficit > structural))
    if len(dep):
        notes.append(
            f"{len(dep)} data point(s) with dependent normals (D_i = det(N, N_i, N_i+1) = 0, "
            f"Peters Thm 4.5: planar or cylindrical data): free tangent components taken "
            f"closest to U* by (5): vertex " + ", ".join(map(str, dep[:_NAMED])) + _more(len(dep))
        )
    if grids:
        cells = sum(g.cells.size for g in grids)
        notes.append(f"{len(grids)} structured quad region(s) ({cells} patches) merged into "
                     "single B-spline faces (triple interior knots)")
    report("done", 1.0)
    return replace(surface, inconsistent_g1=g1_v, notes=tuple(notes))


#: rounds of splitting at most (each round adds one split facet at every vertex still
#: inconsistent; one round suffices unless normals are dependent)
_SPLIT_ROUNDS = 4
SPLIT_MODES = ("needed", "none", "all")


@dataclass
class _Solved:
    """Tangents, patches and split facets of one LINNOR build (stage :func:`_solve`)."""

    tangents: np.ndarray
    deficit: np.ndarray
    vres: np.ndarray  # residual of (4) relative to the mean edge length
    vS: np.ndarray
    qnets: np.ndarray  # plain patches (NaN where split)
    tnets: np.ndarray
    qres_rel: np.ndarray  # residual of (7) / (6) relative to the facet size (0 where split)
    tres_rel: np.ndarray
    split: np.ndarray  # (Q + T,) bool
    quad_pieces: np.ndarray  # (Sq, 4, 10, 3)
    tri_pieces: np.ndarray  # (St, 3, 10, 3)
    dropped: np.ndarray  # (V,) (C) rows left out at each vertex
    v_tol: np.ndarray  # (V,) relative residual above which (4) is inconsistent
    f_tol: np.ndarray  # (Q + T,) the same for (7) / (6)
    first_bad_vertices: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    bad_facets: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    rounds: int = 0


def _facet_size(V, f):
    if len(f) == 0:
        return np.zeros(0)
    P = V[f]
    return np.linalg.norm(P.max(axis=1) - P.min(axis=1), axis=1)


def _facet_tolerance(V, f):
    """(F,) inconsistency threshold of the interior systems (6)/(7), relative."""
    if len(f) == 0:
        return np.zeros(0)
    mag = np.linalg.norm(V[f], axis=2).max(axis=1)
    return CONSISTENCY_TOL + ROUNDOFF * mag / np.maximum(_facet_size(V, f), 1e-300)


def _plain_patches(topo, V, N, tangents, wh):
    """Step 2: plain interior coefficients (6), (7) of every facet and their relative
    residuals."""
    qh = facet_halfedges(topo.quad_edges, topo.quad_forward)
    th = facet_halfedges(topo.tri_edges, topo.tri_forward)
    qn, qp, qwn, qwp = corner_data(tangents, wh, qh)
    qnets, qres, _ = quad_patches(V[topo.quads], N[topo.quads], qn, qp, qwn, qwp)
    tn, tp, twn, twp = corner_data(tangents, wh, th)
    tnets, tres, _ = triangle_patches(V[topo.triangles], N[topo.triangles], tn, tp, twn, twp)
    qrel = qres / np.maximum(_facet_size(V, topo.quads), 1e-300)
    trel = tres / np.maximum(_facet_size(V, topo.triangles), 1e-300)
    return qnets, tnets, qrel, trel


def _dropped_rows(topo, split):
    """(V,) number of (C) rows left out at each vertex (split facets in its ring)."""
    if not split.any():
        return np.zeros(topo.n_vertices, dtype=np.int64)
    left = left_facets(topo)
    split_x = np.append(split, False)
    slot_vertex = np.repeat(np.arange(topo.n_vertices), topo.valence)
    return np.bincount(slot_vertex, weights=split_x[left[topo.ring_half]],
                       minlength=topo.n_vertices).astype(np.int64)


def _pieces(topo, V, N, tangents, wh, split, qnets, tnets):
    """Nets of the pieces of the split quads and triangles (split.split_pieces)."""
    Q = topo.n_quads
    out = []
    for facets, E, F, plain, base in (
            (topo.quads, topo.quad_edges, topo.quad_forward, qnets, 0),
            (topo.triangles, topo.tri_edges, topo.tri_forward, tnets, Q)):
        ids = np.flatnonzero(split[base:base + len(facets)])
        m = facets.shape[1]
        if not len(ids):
            out.append(np.zeros((0, m, 10, 3)))
            continue
        h = facet_halfedges(E[ids], F[ids])
        un, up, wn, _ = corner_data(tangents, wh, h)
        out.append(split_pieces(V[facets[ids]], N[facets[ids]], un, up, wn, plain[ids]))
    return out


def _solve(topo, V, N, wh, mode: str, Lm) -> _Solved:
    """Tangents (4)-(5) and patches (6)-(7); with ``mode == "needed"`` facets are split
    (:func:`~lnsurf_cad.linnor.split.choose_split`) until every vertex system and every
    interior system is consistent, or no facet is left to split; "all" splits every
    facet, "none" none (Peters' one patch per facet)."""
    Q, T = topo.n_quads, topo.n_triangles
    used = topo.valence > 0
    split = np.full(Q + T, mode == "all")
    first_bad, first_bad_f, rounds = None, None, 0
    v_tol = CONSISTENCY_TOL + ROUNDOFF * np.linalg.norm(V, axis=1) / Lm
    f_tol = np.concatenate([_facet_tolerance(V, topo.quads), _facet_tolerance(V, topo.triangles)])
    while True:
        tangents, resid, deficit, S = tg.solve_tangents(
            topo, V, N, wh, split=split if split.any() else None)
        qnets, tnets, qrel, trel = _plain_patches(topo, V, N, tangents, wh)
        vres = resid / Lm
        bad_v = np.flatnonzero(used & (vres > v_tol))
        bad_f = (np.concatenate([qrel, trel]) > f_tol) & ~split
        if first_bad is None:
            first_bad, first_bad_f = bad_v, np.flatnonzero(bad_f)
        if mode != "needed" or rounds >= _SPLIT_ROUNDS or not (len(bad_v) or bad_f.any()):
            break
        new = choose_split(topo, bad_v, already=split | bad_f, cover_from=bad_f)
        if np.array_equal(new, split):
            break
        split, rounds = new, rounds + 1
    qp, tp = _pieces(topo, V, N, tangents, wh, split, qnets, tnets)
    qnets[split[:Q]] = np.nan
    tnets[split[Q:]] = np.nan
    qrel[split[:Q]] = 0.0
    trel[split[Q:]] = 0.0
    return _Solved(tangents=tangents, deficit=deficit, vres=vres, vS=S / Lm, qnets=qnets,
                   tnets=tnets, qres_rel=qrel, tres_rel=trel, split=split, quad_pieces=qp,
                   tri_pieces=tp, dropped=_dropped_rows(topo, split),
                   first_bad_vertices=first_bad, bad_facets=first_bad_f, rounds=rounds,
                   v_tol=v_tol, f_tol=f_tol)


def _split_note(st: _Solved) -> str:
    """One summary line on the split facets."""
    Q = len(st.qnets)
    nq, nt = int(st.split[:Q].sum()), int(st.split[Q:].sum())
    why = []
    if len(st.first_bad_vertices):
        why.append(f"{len(st.first_bad_vertices)} data point(s) whose tangent constraints "
                   "(4) are inconsistent (Peters Thm 4.2/4.5)")
    if len(st.bad_facets):
        why.append(f"{len(st.bad_facets)} facet(s) whose interior system (6)/(7) is "
                   "inconsistent (Thm 4.7)")
    return (f"{nt + nq} facet(s) split into cubic pieces ({nt} triangle(s) into 3, {nq} "
            f"quad(s) into 4) so that the surface is G1 there with the same linear boundary "
            f"normals, for " + " and ".join(why))


def _vertex_defects(surface, verts):
    """Max measured G¹ angle on the edges of the facets around each vertex."""
    vs = np.asarray(verts, dtype=np.int64)
    pos = np.full(len(surface.vertices), -1, dtype=np.int64)
    pos[vs] = np.arange(len(vs))
    facets = [(f, fe) for f, fe in ((surface.quads, surface.quad_edges),
                                    (surface.triangles, surface.tri_edges)) if len(f)]
    hits = [(f, fe, np.nonzero(pos[f] >= 0)) for f, fe in facets]
    ed = np.unique(np.concatenate([fe[r].ravel() for f, fe, (r, c) in hits]))
    e, ang, _ = edge_g1(surface, ed)
    angle_of_edge = np.zeros(len(surface.edges))
    angle_of_edge[e] = ang
    out = np.zeros(len(vs))
    for f, fe, (r, c) in hits:
        np.maximum.at(out, pos[f[r, c]], angle_of_edge[fe[r]].max(axis=1))
    return out


def _check_distribution(topo, V, N, notes):
    """Assumption 1.2 (b): at every facet corner the projections of its two edges into
    the tangent plane span an angle in (0, π) (counter-clockwise about N)."""
    bad_corners = []
    for f in (topo.quads, topo.triangles):
        if len(f) == 0:
            continue
        P = V[f]
        Nn = N[f]
        a = np.roll(P, -1, axis=1) - P
        b = np.roll(P, 1, axis=1) - P
        d = np.einsum("fcd,fcd->fc", np.cross(a, b), Nn)
        scale = np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1)
        r, c = np.nonzero(d <= 1e-12 * scale)
        bad_corners.extend(int(f[i, j]) for i, j in zip(r, c, strict=True))
    u = sorted(set(bad_corners))
    if u:
        notes.append(
            f"{len(u)} data point(s) where the data are not well distributed (Assumption "
            f"1.2 (b): projected facet edges span an angle >= pi): vertex "
            + ", ".join(map(str, u[:_NAMED])) + _more(len(u))
        )
    return u
