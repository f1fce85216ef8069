"""Algorithm LINNOR (Peters 1990) on a triangle/quad mesh: assumptions, Step 1, Step 2.

Pipeline (vectorised; Python loops only over valences and, for merging, grid rows):

1. facets and topology (quads are bicubic patches, their diagonals are not edges);
2. Assumption 1.1: shape(i, j) < 0 on an edge (an inflection) is refused by name;
3. curvature weights ω = shape(i, j) (Sec. 5), or 1;
4. Step 1: the tangent constraints (4) at every data point, solved as (5), batched by
   valence, and Step 2: interior coefficients (6) / (7) (:mod:`.solve`); where a system
   is inconsistent (even points with S^k ≠ 0, Theorem 4.2; dependent normals violating
   (13)/(14), Theorem 4.5; (6)/(7) by Theorem 4.7) facets are split into cubic pieces
   (:mod:`.split`, default) so that the surface is G¹; with ``split="none"`` those
   systems get least-squares solutions;
5. boundary cubics from the tangents; the surface; folds and cusps (sampled);
6. inconsistencies left: the G¹ defect they cause is measured on the edges around them
   and reported in ``notes``; Assumption 1.2 (b) is checked and reported;
7. structured quad regions (split quads excluded) are found for merging on output.

Each step is a function over the small :class:`_Run` state (data, topology, notes).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import ConstructionError, InputError
from . import tangents as tg
from .checks import edge_g1, facet_orientation
from .solve import SPLIT_MODES, solve, split_note
from .surface import LinnorSurface
from .topology import build_topology, facets_of, find_grids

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
    report("topology", 0.0)
    run = _prepare(mesh)
    omega = _weights(run, curvature_weights)  # Assumption 1.1, Sec. 5
    report("tangent constraints", 0.1)
    Lm = _mean_ring_length(run.topo, run.V)
    st = solve(run.topo, run.V, run.N, tg.half_weights(omega), split, np.where(Lm > 0, Lm, 1.0))
    if st.split.any() and split == "needed":
        run.notes.append(split_note(st))
    report("interior coefficients", 0.5)
    badly_distributed = _check_distribution(run.topo, run.V, run.N, run.notes)
    report("grids", 0.8)
    surface = _surface(run, omega, st, curvature_weights, merge_grids)
    report("orientation", 0.85)
    surface = _check_folds(run, surface, badly_distributed, curvature_weights, allow_folds)
    g1_v = _report_inconsistent(run, surface, st, strict)
    _report_dependent(run, st)
    if surface.grids:
        cells = sum(g.cells.size for g in surface.grids)
        run.notes.append(f"{len(surface.grids)} structured quad region(s) ({cells} patches) "
                         "merged into single B-spline faces (triple interior knots)")
    report("done", 1.0)
    return replace(surface, inconsistent_g1=g1_v, notes=tuple(run.notes))


@dataclass
class _Run:
    """What every stage of :func:`interpolate_linnor` reads: the data, the topology,
    the message prefix and the notes collected so far."""

    mesh: object
    V: np.ndarray
    N: np.ndarray
    topo: object
    pre: str
    notes: list = field(default_factory=list)

    @property
    def used(self) -> np.ndarray:
        return self.topo.valence > 0


def _prepare(mesh) -> _Run:
    """Facets, topology and the data checks (finite, unit normals)."""
    V = np.ascontiguousarray(mesh.vertices, dtype=float)
    N = np.ascontiguousarray(mesh.normals, dtype=float)
    src = getattr(mesh, "source", "") or ""
    pre = f"{src}: " if src else ""
    quads, tris = facets_of(mesh)
    if len(quads) + len(tris) == 0:
        raise InputError(f"{pre}mesh has no facets")
    topo = build_topology(quads, tris, len(V), getattr(mesh, "vertex_lines", None))
    used = topo.valence > 0
    if not np.all(np.isfinite(V[used])) or not np.all(np.isfinite(N[used])):
        raise InputError(f"{pre}vertices or normals are not finite")
    nlen = np.linalg.norm(N[used], axis=1)
    if np.any(np.abs(nlen - 1.0) > 1e-6):
        i = int(np.flatnonzero(used)[np.argmax(np.abs(nlen - 1.0) > 1e-6)])
        raise InputError(f"{pre}{_where_v(mesh, i)}: normal is not of unit length "
                         "(validate the mesh first)")
    return _Run(mesh=mesh, V=V, N=N, topo=topo, pre=pre)


def _weights(run: _Run, curvature_weights: bool) -> np.ndarray:
    """Assumption 1.1 (an inflection on an edge is refused by name) and the edge weights
    ω = shape(i, j) of Sec. 5 (or 1)."""
    topo = run.topo
    _, _, shape, flat, half_flat = tg.shape_values(run.V, run.N, topo.edges)
    bad = np.flatnonzero(~flat & ~half_flat & (shape < 0))
    if len(bad):
        parts = [f"({int(topo.edges[e, 0])}, {int(topo.edges[e, 1])}) shape {shape[e]:.3g}"
                 for e in bad[:_NAMED]]
        raise InputError(
            f"{run.pre}{len(bad)} edge(s) where the data imply an inflection (shape(i,j) < 0, "
            f"Peters Assumption 1.1), so no linear boundary normal exists: edge "
            + ", ".join(parts) + _more(len(bad))
            + "; refine the mesh there or use --method ln"
        )
    if half_flat.any():
        hf = np.flatnonzero(half_flat)
        parts = [f"({int(topo.edges[e, 0])}, {int(topo.edges[e, 1])})" for e in hf[:_NAMED]]
        run.notes.append(
            f"{len(hf)} edge(s) whose chord lies in the tangent plane at one end only "
            f"(shape 0 or infinite, Assumption 1.1 borderline): weight 1 used on edge "
            + ", ".join(parts) + _more(len(hf))
        )
    return shape if curvature_weights else np.ones(len(shape))


def _surface(run: _Run, omega, st, curvature_weights: bool, merge_grids: bool) -> LinnorSurface:
    """The :class:`LinnorSurface` of the solved tangents and patches (structured quad
    regions found for merging, split quads left out)."""
    topo, V = run.topo, run.V
    e, t = topo.edges, st.tangents
    cubics = np.stack([V[e[:, 0]], V[e[:, 0]] + t[0::2], V[e[:, 1]] + t[1::2], V[e[:, 1]]],
                      axis=1)
    Q = topo.n_quads
    grids = tuple(find_grids(topo, exclude=st.split[:Q])) if merge_grids else ()
    bad_v = np.flatnonzero(run.used & (st.vres > st.v_tol))
    return LinnorSurface(
        vertices=V, normals=run.N, quads=topo.quads, triangles=topo.triangles,
        quad_patches=st.qnets, tri_patches=st.tnets, edges=topo.edges, edge_cubics=cubics,
        edge_weights=omega, quad_edges=topo.quad_edges, quad_forward=topo.quad_forward,
        tri_edges=topo.tri_edges, tri_forward=topo.tri_forward,
        edge_faces=topo.edge_faces, edge_sides=topo.edge_sides, tangents=t,
        vertex_valence=topo.valence, vertex_boundary=topo.ring_boundary,
        ring_start=topo.ring_start, ring_half=topo.ring_half,
        vertex_residual=st.vres, vertex_S=st.vS,
        inconsistent_vertices=bad_v, inconsistent_g1=np.zeros(len(bad_v)),
        quad_residual=st.qres_rel, tri_residual=st.tres_rel,
        quad_orientation=np.ones(Q), tri_orientation=np.ones(topo.n_triangles),
        split_quads=np.flatnonzero(st.split[:Q]), quad_pieces=st.quad_pieces,
        split_triangles=np.flatnonzero(st.split[Q:]), tri_pieces=st.tri_pieces,
        grids=grids, curvature_weights=bool(curvature_weights),
        merge_grids=bool(merge_grids), notes=(),
    )


def _check_folds(run: _Run, surface, badly_distributed, curvature_weights: bool,
                 allow_folds: bool):
    """Sampled orientation of every patch (and piece): folds and cusps are refused by
    name, or flagged with ``allow_folds``."""
    topo = run.topo
    qo, to = facet_orientation(surface)
    surface = replace(surface, quad_orientation=qo, tri_orientation=to)
    fq = np.flatnonzero(~(qo > 0))
    ft = np.flatnonzero(~(to > 0))
    if not (len(fq) or len(ft)):
        return surface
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
    msg = (f"{run.pre}{len(fq) + len(ft)} patch(es) fold or cusp (patch normal against the "
           f"data normals): " + "; ".join(names) + _more(len(fq) + len(ft)) + f"; {hint}")
    if not allow_folds:
        raise ConstructionError(msg, elements=list(fq) + [len(topo.quads) + t for t in ft])
    run.notes.append(msg)
    return surface


def _report_inconsistent(run: _Run, surface, st, strict: bool) -> np.ndarray:
    """Systems left inconsistent (split="none", or nothing left to split): their measured
    G¹ defect in the notes (or raised with ``strict``).  Returns the defect per
    inconsistent vertex."""
    topo, Q = run.topo, run.topo.n_quads
    bad_v = surface.inconsistent_vertices
    g1_v = np.zeros(len(bad_v))
    if len(bad_v):
        g1_v = _vertex_defects(surface, bad_v)
        parts = []
        for i, v in enumerate(bad_v[:_NAMED]):
            k = int(topo.valence[v])
            kind = "even point" if k % 2 == 0 and not topo.ring_boundary[v] else "point"
            sk = f", S^k {st.vS[v]:.2e}" if np.isfinite(st.vS[v]) else ""
            parts.append(f"{_where_v(run.mesh, int(v))} ({kind}, {k} neighbours, residual "
                         f"{st.vres[v]:.2e}{sk}, G1 defect {g1_v[i]:.2e} rad)")
        msg = (f"{len(bad_v)} data point(s) whose tangent constraints (4) are inconsistent "
               f"(Peters Thm 4.2/4.5): least-squares tangents used, the surface is G1 only "
               f"up to max {g1_v.max():.2e} rad there: " + "; ".join(parts) + _more(len(bad_v)))
        if strict:
            raise ConstructionError(msg, elements=bad_v.tolist())
        run.notes.append(msg)
    bad_q = np.flatnonzero(st.qres_rel > st.f_tol[:Q])
    bad_t = np.flatnonzero(st.tres_rel > st.f_tol[Q:])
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
        run.notes.append(msg)
    return g1_v


def _report_dependent(run: _Run, st) -> None:
    """Rank deficits beyond the structural one (1 at even and boundary points, Thm 4.1;
    one per (C) row left out at split facets, 1 at even points only without them):
    dependent normals, Theorem 4.5 (planar or cylindrical data)."""
    topo = run.topo
    k_, d_ = topo.valence, st.dropped
    structural = d_ + np.where(topo.ring_boundary | ((k_ % 2 == 0) & (d_ == 0)), 1, 0)
    dep = np.flatnonzero(run.used & (st.deficit > structural))
    if len(dep):
        run.notes.append(
            f"{len(dep)} data point(s) with dependent normals (D_i = det(N, N_i, N_i+1) = 0, "
            f"Peters Thm 4.5: planar or cylindrical data): free tangent components taken "
            f"closest to U* by (5): vertex " + ", ".join(map(str, dep[:_NAMED])) + _more(len(dep))
        )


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
