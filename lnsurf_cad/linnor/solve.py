"""Steps 1 and 2 of LINNOR with split facets: tangents (4)-(5), interior coefficients
(6)-(7), and the facets split into cubic pieces where those systems are inconsistent
(:mod:`lnsurf_cad.linnor.split`).  One stage of :func:`~lnsurf_cad.linnor.build.interpolate_linnor`
over the small state :class:`Solved`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import tangents as tg
from .patches import corner_data, quad_patches, triangle_patches
from .split import choose_split, left_facets, split_pieces
from .topology import facet_halfedges

#: relative residual (per mean edge length / facet size) above which a system counts as
#: inconsistent (its facets are split by default), plus the round-off allowance below
CONSISTENCY_TOL = 1e-12
#: round-off of a residual: ROUNDOFF × |coordinates| / local size (relative), so that far
#: from the origin consistent systems are not taken for inconsistent ones
ROUNDOFF = 256 * np.finfo(float).eps

#: rounds of splitting at most (each round adds one split facet at every vertex still
#: inconsistent; one round suffices unless normals are dependent)
_SPLIT_ROUNDS = 4
SPLIT_MODES = ("needed", "none", "all")


@dataclass
class Solved:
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


def solve(topo, V, N, wh, mode: str, Lm) -> Solved:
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
    return Solved(tangents=tangents, deficit=deficit, vres=vres, vS=S / Lm, qnets=qnets,
                   tnets=tnets, qres_rel=qrel, tres_rel=trel, split=split, quad_pieces=qp,
                   tri_pieces=tp, dropped=_dropped_rows(topo, split),
                   first_bad_vertices=first_bad, bad_facets=first_bad_f, rounds=rounds,
                   v_tol=v_tol, f_tol=f_tol)


def split_note(st: Solved) -> str:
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
