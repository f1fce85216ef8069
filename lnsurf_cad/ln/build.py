"""Build a G¹ spline surface from a cleaned mesh: LN elements where they are regular,
fallback elements elsewhere.

Pipeline (stages over one :class:`_State`, vectorised over elements):

1. **edges** -- the LN cubic (26)–(27) of every smooth edge, from its end normals with
   their lengths, and whether LN elements can use it (it exists, Lemma 5, and runs
   forward); a crease edge gets the LN crease curve of both sides where it exists
   (:mod:`.crease_curves`), and the edges at the apex of a ruled candidate the lifted
   LN cubic (:mod:`.ruled`);
2. **LN elements** -- every triangle whose three edges are usable gets the LN macro
   element (19)–(23), (9), (33) and its exact Bernstein certificate; folded ones are
   repaired by tilting the centre normal, then (when few) by rescaling the normals of a
   vertex side (:mod:`.repair`); ruled candidates (two parallel corner normals) whose
   macro element is singular get the exact cylinder element of :mod:`.ruled`;
3. **fallback elements** -- every other triangle gets the G¹ Clough–Tocher element of
   :mod:`.fallback`.  The edges of certified LN elements stay LN edges (their fields
   are linear, so the fallback neighbours meet them G¹ exactly); all other edges become
   Hermite or crease curves, which always run forward.  A fallback element that folds
   next to an LN element turns that neighbour into a fallback element too (its edge
   becomes a Hermite curve), for a few rounds;
4. **planar fallback elements** -- a fallback element whose normals are all parallel and
   whose control points lie in one plane is exactly planar: an LN element with a
   constant normal field (exact offset: a translation);
5. what stays folded is reported (element and vertices) and refused unless
   ``allow_folds``.

With ``fallback=False`` (``lnsurf-cad convert``, ``--no-fallback``) step 3 is skipped: the
elements that are not LN stay folded or failed, as in the paper's scheme.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import NamedTuple

import numpy as np

from ..errors import ConstructionError, name_places
from ..mesh.slivers import fatter_flips
from . import edges as ek
from .bisect import bisect_elements, one_edge_per_face, split_edges
from .corner_symmetry import symmetric_cubics
from .crease_curves import crease_ln_cubics, crease_scales
from .elements import RESIDUAL_TOL as RESIDUAL_TOL  # noqa: F401 - re-exported
from .elements import element_fixed, flat_patches, solve_and_certify
from .elements import element_fixed as _element_fixed  # noqa: F401 - used by tests
from .fallback import (
    build_fallback,
    certify_fallback,
    complete,
    first_rows,
    reference_normals,
    repair_ribbons,
)
from .fans import end_directions, fix_fans
from .normal_edits import face_estimates, flat_facets, normals_back
from .planar import find_regions
from .repair import MAX_LENGTH_REPAIRS, repair_lengths, solve_with_centre
from .ruled import lifted_ln_cubics, ruled_apex, ruled_patches, with_equal_lengths
from .surface import (
    BAD_STATUS,
    FAILED,
    FALLBACK,
    FOLDED,
    PLANAR_REGION,
    REGULAR,
    REPAIRED_CENTRE,
    REPAIRED_LENGTHS,
    STATUS_NAMES,
    UNDECIDED,
    LNSurface,
)
from .tidy import MeshEdits, apply_edit, tidy_mesh

PARABOLIC_DET = 1e-6  # |det(m0, m1, m2)| of unit normals below this: (nearly) parabolic
DEMOTION_ROUNDS = 6  # rounds of turning LN neighbours of folded fallback elements
PLANAR_TOL = 1e-12  # relative out-of-plane distance of a planar fallback element
SPLIT_ROUNDS = 8  # rounds of bisecting the elements that stay folded (while they help)
FACET_ROUNDS = 2  # rounds of making the elements that still fold flat facets
LN_GOOD = (REGULAR, REPAIRED_CENTRE, REPAIRED_LENGTHS)


@dataclass
class _Elements:
    """Per-element arrays being built (edited in place by the stages)."""

    patches: np.ndarray
    pn: np.ndarray
    status: np.ndarray
    resid: np.ndarray
    jmin: np.ndarray


class _State:
    """Mesh data, normal lengths and edge curves of one build."""

    def __init__(self, mesh, fallback: bool):
        from ..mesh import crease_edge_mask, edge_face_table, mesh_edges, wedges_of

        self.V = np.asarray(mesh.vertices, float)
        self.faces = np.asarray(mesh.faces, np.int64)
        cn = np.asarray(mesh.face_corner_normals(), float)
        self.cn = cn / np.linalg.norm(cn, axis=2, keepdims=True)
        self.wedge, n_w = wedges_of(mesh)
        self.scale = np.ones(n_w)
        self.edges, self.face_edges, self.forward, _ = mesh_edges(self.faces)
        E = len(self.edges)
        self.ef = edge_face_table(self.face_edges, E)
        self.crease = crease_edge_mask(self.faces, self.wedge)
        T = len(self.faces)
        self.alpha = np.full((T, 3), 1 / 3)
        self.fallback = fallback
        # corner index of each edge end in the edge's first and second face
        self.end_corner = np.zeros((E, 2, 2), dtype=np.int64)
        for side in (0, 1):
            t = np.maximum(self.ef[:, side], 0)
            for end in (0, 1):
                self.end_corner[:, side, end] = np.argmax(
                    self.faces[t] == self.edges[:, end, None], axis=1)
        self.kind = np.where(self.crease, ek.CREASE, ek.LN)
        self.pinned = np.zeros(n_w, dtype=bool)  # wedges whose length the search keeps
        ruling_apex = ruled_apex(self.V[self.faces], self.cn)  # (by directions)
        self.crease_ratio = self._crease_lengths(ruling_apex)
        self.linear_crease = np.zeros(E, dtype=bool)  # crease edges with LN crease curves
        self.apex = with_equal_lengths(ruling_apex, self.scale[self.wedge])
        self.lifted = self._lifted_edges()
        self.ln_cubics, self.ln_usable, self.parallel = self.ln_edge_curves()
        self.cubics = self.ln_cubics.copy()

    def corner_m(self, tris) -> np.ndarray:
        """(t, 3, 3) corner normals of elements ``tris`` with their lengths."""
        return self.cn[tris] * self.scale[self.wedge[tris]][..., None]

    def end_normals(self, edge_ids, side: int = 0):
        """Scaled normals at the two ends of edges, as seen by their face ``side``."""
        t = self.ef[edge_ids, side]
        m = self.cn[t] * self.scale[self.wedge[t]][..., None]
        k = self.end_corner[edge_ids, side]
        r = np.arange(len(edge_ids))
        return m[r, k[:, 0]], m[r, k[:, 1]]

    def _crease_lengths(self, ruling_apex: np.ndarray) -> np.ndarray:
        """Wedge lengths for the LN crease curves (:mod:`.crease_curves`), the two ruling
        corners of every cylinder candidate (``ruling_apex``, :mod:`.ruled`) linked to
        equal lengths; returns the per-side ratios (E, 2) that parallel sides use."""
        E = len(self.edges)
        ce = np.nonzero(self.crease)[0]
        self.crease_parallel = np.zeros((E, 2), dtype=bool)
        if len(ce) == 0:
            return np.full((E, 2), np.nan)
        wedge_ends = np.zeros((E, 2, 2), dtype=np.int64)
        normals = np.zeros((E, 2, 2, 3))
        for side in (0, 1):
            t = self.ef[ce, side]
            for end in (0, 1):
                k = self.end_corner[ce, side, end]
                wedge_ends[ce, side, end] = self.wedge[t, k]
                normals[ce, side, end] = self.cn[t, k]
        par = ek.parallel_normals(normals[..., 0, :].reshape(-1, 3),
                                  normals[..., 1, :].reshape(-1, 3)).reshape(E, 2)
        t = np.nonzero(ruling_apex >= 0)[0]
        a = ruling_apex[t]
        links = np.stack([self.wedge[t, (a + 1) % 3], self.wedge[t, (a + 2) % 3]], axis=1)
        scale_of, ratio = crease_scales(self.V, self.edges, self.crease, wedge_ends, normals,
                                        par, links)
        for w, s in scale_of.items():
            self.scale[w] = s
        self.pinned[wedge_ends[ce].ravel()] = True
        self.crease_parallel = par
        return ratio

    def _lifted_edges(self) -> np.ndarray:
        """(E,) the smooth edges at the apex of a ruled candidate (:mod:`.ruled`): they
        get the lifted LN cubic, and the candidates' wedges keep their lengths."""
        lifted = np.zeros(len(self.edges), dtype=bool)
        cand = np.nonzero(self.apex >= 0)[0]
        if len(cand) == 0:
            return lifted
        a = self.apex[cand]
        for l in (1, 2):  # the edges opposite the two ruling corners
            lifted[self.face_edges[cand, (a + l) % 3]] = True
        self.pinned[self.wedge[cand].ravel()] = True
        return lifted & ~self.crease

    def ln_edge_curves(self, edge_ids=None):
        """LN cubics of edges (all by default), their usability and parallel flags; on
        crease edges the LN crease curve of both sides (:mod:`.crease_curves`)."""
        e = np.arange(len(self.edges)) if edge_ids is None else np.asarray(edge_ids)
        m1, m2 = self.end_normals(e)
        cub, usable, parallel = ek.ln_edge_cubics(
            self.V[self.edges[e, 0]], self.V[self.edges[e, 1]], m1, m2)
        usable &= ~self.crease[e]
        lift = self.lifted[e]
        if lift.any():
            lc = lifted_ln_cubics(self.V[self.edges[e[lift], 0]], self.V[self.edges[e[lift], 1]],
                                  m1[lift], m2[lift])
            ok = np.isfinite(lc).all(axis=(1, 2))
            ok[ok] &= ek.forward_margin(lc[ok]) > ek.FORWARD_MIN
            cub[lift] = np.where(ok[:, None, None], lc, cub[lift])
            usable[lift] = ok
        c = e[self.crease[e]]
        if len(c):
            ends = [self.end_normals(c, side) for side in (0, 1)]
            for side in (0, 1):  # a plane side takes the solved ratio (its own speed)
                p = self.crease_parallel[c, side][:, None]
                m0, m1 = ends[side]
                speed = (np.linalg.norm(m0, axis=1) * self.crease_ratio[c, side])[:, None]
                ends[side] = (m0, np.where(p, speed * m1 / np.linalg.norm(m1, axis=1,
                                                                           keepdims=True), m1))
            v1, v2 = self.V[self.edges[c, 0]], self.V[self.edges[c, 1]]
            ccub, ok = crease_ln_cubics(v1, v2, ends[0][0], ends[0][1], ends[1][0], ends[1][1])
            ok &= np.isfinite(ccub).all(axis=(1, 2))
            ok[ok] &= ek.forward_margin(ccub[ok]) > ek.FORWARD_MIN
            if not ok.all():  # the C0 crease curve of :mod:`.edges` where there is none
                ccub[~ok] = ek.non_ln_cubics(v1[~ok], v2[~ok], [
                    (ends[0][0][~ok], ends[0][1][~ok]), (ends[1][0][~ok], ends[1][1][~ok])])
            k = self.crease[e]
            cub[k] = ccub
            usable[k] = ok
            parallel[k] = False
        return cub, usable, parallel

    @property
    def ln_ok(self) -> np.ndarray:
        """(T,) elements whose three edges LN elements can use."""
        if not self.fallback:
            return np.ones(len(self.faces), dtype=bool)
        return self.ln_usable[self.face_edges].all(axis=1)


def interpolate_ln(mesh, *, repair: bool = True, allow_folds: bool = False, progress=None,
                   fallback: bool = True, edge_splits: bool = True):
    """G¹ spline surface interpolating the mesh vertices and normals exactly.

    Args:
        mesh: a cleaned :class:`lnsurf_cad.mesh.Mesh` (counter-clockwise triangles, unit
            normals; ``corner_normals`` at creases).
        repair: use the free choices (centre normal direction, normal lengths) on
            LN elements that fold with the paper's defaults.
        allow_folds: return the surface even when some elements stay folded (they are
            flagged in ``status``); otherwise raise :class:`ConstructionError`.
        progress: optional callable(stage: str, fraction: float) for progress bars.
        fallback: build G¹ fallback elements where LN elements cannot be regular; False
            keeps the paper's scheme only (such elements stay folded or failed).
        edge_splits: insert vertices on smooth edges whose LN cubic is unusable, where
            that makes more of the area exact (:func:`_edge_split_rounds`); the scan
            pipeline, which places its own vertices on the scan, turns it off.

    Returns:
        The :class:`LNSurface`; ``surface.exact`` marks the LN elements.

    Raises:
        ConstructionError: elements that stay folded or have no solution.
    """
    report = (lambda s, f: progress(s, f)) if progress else (lambda s, f: None)
    inserted = reverted = 0
    n_input = len(mesh.vertices)
    edits = MeshEdits()
    if fallback:
        mesh, edits = tidy_mesh(mesh)
    best = first = None
    stale = 0
    last = SPLIT_ROUNDS + (mesh.normal_estimate is not None)  # (+ the normals-back round)
    for split_round in range(last + 1):
        cur = _build_round(mesh, fallback, repair, report, inserted, reverted)
        st, bad = cur.st, cur.bad()
        improved = best is None or cur.n_bad < best.n_bad
        if improved:
            best = cur
        stale = 0 if improved else stale + 1
        if not fallback or len(bad) == 0 or split_round == last or stale >= 2:
            break  # done, or inserting vertices stopped helping (two rounds)
        if mesh.normal_estimate is not None:
            report("estimated normals back around folds", 0.8)
            mesh, n_back = normals_back(mesh, bad)
            reverted += n_back
            continue
        if first is None:
            first = (mesh, st, bad)  # before any vertex is inserted
        report(f"inserting vertices ({split_round + 1})", 0.8)  # (bisect.py)
        mesh, n = bisect_elements(mesh, st, bad)
        if n == 0:
            break
        inserted += n
    # the round with the fewest folds (inserting vertices can make it worse)
    n_edge_splits = 0
    if fallback and edge_splits and best.n_bad == 0:
        before = best.inserted
        best = _edge_split_rounds(best, repair, report)
        n_edge_splits = best.inserted - before
    best, last = _last_resort(best, first, fallback, repair, report)
    _, mesh, st, out, exact, counts, fb, region, regions, rejected, inserted, reverted = best
    inserted -= n_edge_splits
    in_region = region >= 0
    out.status[in_region] = PLANAR_REGION
    exact = exact | in_region
    out.pn[in_region] = st.cn[in_region][:, :1, None, :]
    notes = _notes(st, out, exact, counts, fb)
    if len(regions):
        notes.insert(0, f"{len(regions)} planar region(s) of {int(in_region.sum())} elements "
                        "written as trimmed plane faces (exact)"
                        + (f"; {rejected} left as elements (their boundary crosses itself)"
                           if rejected else ""))
    if last["flips"]:
        notes.insert(0, f"{last['flips']} edge(s) of elements that folded after every repair "
                        "flipped (needles and caps whose curved edges cross); the vertices "
                        "and normals are kept")
    if last["facets"]:
        notes.insert(0, f"{last['facets']} element(s) where no G1 element was regular made "
                        "flat facets (exact planes, C0 to their neighbours): their corner "
                        "normals turned to the face's normal; the vertices are kept")
    if last["estimated"]:
        notes.insert(0, f"{last['estimated']} corner normal(s) at the vertices of elements "
                        "that folded after every repair replaced by estimates from their "
                        f"faces (largest change {last['angle']:.3g}° with the facets)")
    if reverted:
        notes.insert(0, f"{reverted} normals set back to their estimate at the vertices of "
                        "elements that folded with the normals chosen for the edge curves")
    if n_edge_splits:
        notes.insert(0, f"{n_edge_splits} vertices inserted on smooth edges whose LN cubic LN "
                        "elements cannot use (it runs backwards, or Lemma 5 has no solution), "
                        "on the edge curve with its normal there; the input vertices and "
                        "normals are kept")
    if inserted:
        notes.insert(0, f"{inserted} vertices inserted (longest-edge bisection of elements "
                        "that folded; the input vertices and normals are kept)")
    notes[:0] = edits.notes()
    bad = np.nonzero(np.isin(out.status, BAD_STATUS))[0]
    surface = LNSurface(
        vertices=st.V, normals=np.asarray(mesh.normals, float), faces=st.faces,
        normal_scale=st.scale[st.wedge], centre_alpha=st.alpha.copy(), edges=st.edges,
        face_edges=st.face_edges, face_edge_forward=st.forward, edge_cubics=st.cubics,
        patches=out.patches, patch_normals=out.pn, status=out.status, ln_residual=out.resid,
        jacobian_min=out.jmin, notes=tuple(notes), corner_normals=st.cn, exact=exact,
        edge_kind=st.kind.copy(),
        region=region, regions=tuple(regions),
        info=dict(input_vertices=n_input, inserted_vertices=inserted + n_edge_splits + edits.ears,
                  split_ears=edits.ears, edge_splits=n_edge_splits,
                  flipped_edges=edits.planar_flips,
                  sliver_flips=edits.sliver_flips,
                  knots_retriangulated=edits.knots, normals_set_back=reverted,
                  fold_flips=last["flips"], flat_facets=last["facets"],
                  last_resort_normals=last["estimated"],
                  last_resort_angle_deg=last["angle"],
                  face_lines=mesh.face_lines,
                  ln_not_regular_by_default=counts["default_bad"],
                  repaired_centre=counts["centre"], repaired_lengths=counts["lengths"],
                  symmetric_ends=counts["symmetric_ends"],
                  ruled_elements=int(np.count_nonzero(_ruled(st, out, exact))),
                  ln_crease_edges=int(np.count_nonzero(st.linear_crease)),
                  fallback_without_ln_edges=int(np.count_nonzero(
                      ~st.ln_ok & (out.status == FALLBACK))),
                  demoted=fb.get("demoted", 0)),
    )
    if len(bad) and not allow_folds:
        raise ConstructionError(_bad_message(surface, bad, mesh.normals_estimated), elements=bad,
                                details=_bad_details(surface, bad))
    report("done", 1.0)
    return surface


def _where(surface, t: int) -> str:
    lines = surface.info.get("face_lines")
    ln = int(lines[t]) if lines is not None and t < len(lines) else 0
    a, b, c = surface.faces[t]
    return f"element {t} (vertices {a}, {b}, {c}" + (f"; face line {ln})" if ln > 0 else ")")


# ---------------------------------------------------------------- stages


def _build_once(mesh, fallback: bool, repair: bool, report):
    """One build of every element: LN where regular, fallback elsewhere."""
    st = _State(mesh, fallback)
    if not fallback and st.crease.any():
        raise ConstructionError(
            f"{int(st.crease.sum())} crease edge(s) (a vertex with different normals on two "
            "sides): creases need the fallback elements (drop --no-fallback)")
    T = len(st.faces)
    out = _Elements(np.zeros((T, 3, 15, 3)), np.zeros((T, 3, 3, 3)), np.full(T, FAILED),
                    np.full(T, np.inf), np.full((T, 3), -np.inf))
    report("macro elements", 0.1)
    counts = _ln_stage(st, out, repair)
    report("certificate", 0.6)
    fb = {}
    if fallback:
        report("fallback elements", 0.7)
        fb = _fallback_stage(st, out)
    exact = np.isin(out.status, LN_GOOD)
    if fallback:
        exact |= _planar_fallback(st, out)
    else:
        _failed_geometry(st, out)
    return st, out, exact, counts, fb


def _failed_geometry(st: _State, out: _Elements) -> None:
    """Without fallback elements, an element whose LN system has no solution (FAILED:
    three parallel normals with a curved edge, Lemma 5) has no patches; it gets the
    fallback construction's, uncertified and still FAILED, so that ``allow_folds`` can
    write it flagged instead of failing on NaN poles."""
    tris = np.nonzero((out.status == FAILED)
                      & ~np.isfinite(out.patches).all(axis=(1, 2, 3)))[0]
    if len(tris) == 0:
        return
    fixed = element_fixed(st.cubics, st.face_edges[tris], st.forward[tris])
    out.patches[tris], out.pn[tris], _res = build_fallback(fixed, _side_fields(st, tris),
                                                           st.cn[tris])


class _Round(NamedTuple):
    """One build of every element and its planar regions (:func:`_build_round`)."""

    n_bad: int  # elements folded or failed outside planar regions
    mesh: object
    st: _State
    out: _Elements
    exact: np.ndarray
    counts: dict
    fb: dict
    region: np.ndarray
    regions: list
    rejected: int
    inserted: int  # vertices inserted before this build
    reverted: int  # normals set back to their estimate before this build

    def bad(self) -> np.ndarray:
        """The elements folded or failed outside planar regions."""
        return np.nonzero(np.isin(self.out.status, BAD_STATUS) & (self.region < 0))[0]


def _build_round(mesh, fallback: bool, repair: bool, report, inserted: int,
                 reverted: int) -> _Round:
    """:func:`_build_once` and the planar regions of that build."""
    st, out, exact, counts, fb = _build_once(mesh, fallback, repair, report)
    region, regions, rejected = (_planar_regions(st) if fallback else
                                 (np.full(len(st.faces), -1), [], 0))
    n_bad = int(np.count_nonzero(np.isin(out.status, BAD_STATUS) & (region < 0)))
    return _Round(n_bad, mesh, st, out, exact, counts, fb, region, regions, rejected,
                  inserted, reverted)


def _planar_regions(st: _State):
    """Planar regions of the current build (:mod:`.planar`)."""
    return find_regions(st.V, st.faces, st.cn, st.face_edges, st.forward, st.edges, st.ef,
                        st.crease, st.cubics)


EDGE_SPLIT_ROUNDS = 2  # rounds of inserting vertices on edges LN elements cannot use
EDGE_SPLIT_GAIN = 0.01  # a round must make at least this much more of the area exact


def _edge_split_rounds(best: _Round, repair: bool, report) -> _Round:
    """Insert a vertex on the smooth edges whose LN cubic is unusable (it runs backwards,
    or Lemma 5 has no solution) next to fallback elements (issue 15, item 4): the new
    vertex lies on the edge's current curve with its normal there (:mod:`.bisect`), the
    input vertices and normals are kept, and the two halves get LN cubics of their own.
    Edges whose new vertex ends at a folded element are left unsplit and the round built
    again; a round is kept only if it has no fold and makes more of the area exact by
    EDGE_SPLIT_GAIN and by half the relative growth of the element count."""
    for _ in range(EDGE_SPLIT_ROUNDS):
        st, out = best.st, best.out
        fallback_el = out.status == FALLBACK
        inner = (st.ef >= 0).all(axis=1)
        cand = ~st.ln_usable & ~st.crease & inner
        cand[inner] &= fallback_el[st.ef[inner]].any(axis=1)
        chosen = one_edge_per_face(st, np.nonzero(cand)[0])  # (per round)
        cur = None
        for _attempt in range(3):
            if len(chosen) == 0:
                break
            report("inserting vertices on unusable edges", 0.85)
            mesh, n = split_edges(best.mesh, st, chosen)
            cur = _build_round(mesh, True, repair, report, best.inserted + n, best.reverted)
            if cur.n_bad == 0:
                break
            # the new vertices (numbered after the old ones, in ``chosen`` order) at folds
            at_fold = np.unique(cur.st.faces[cur.bad()].ravel()) - len(st.V)
            chosen = np.delete(chosen, at_fold[(at_fold >= 0) & (at_fold < len(chosen))])
        if cur is None or cur.n_bad > 0:
            break
        # worth its vertices: the exact area grows by at least half the relative growth
        # of the element count (measured: 36 vertices gave the 438-triangle fuselage
        # +8.4 points; 822 gave featuretype.ply +0.01 and 253 fuze.obj +2.3 with a
        # worse approximation of the rest: not kept)
        grown = (len(cur.st.faces) - len(st.faces)) / len(st.faces)
        if _exact_share(cur) - _exact_share(best) < max(EDGE_SPLIT_GAIN, 0.5 * grown):
            break
        best = cur
    return best


def _exact_share(r: _Round) -> float:
    """Exact part of the area of a round (LN elements and planar regions)."""
    V3 = r.st.V[r.st.faces]
    area = np.linalg.norm(np.cross(V3[:, 1] - V3[:, 0], V3[:, 2] - V3[:, 0]), axis=1)
    return float(area[r.exact | (r.region >= 0)].sum() / max(area.sum(), 1e-300))


def _last_resort(best, first, fallback: bool, repair: bool, report):
    """For the elements that fold after every repair and insertion.

    1. The normals at their vertices are replaced by estimates from the faces of each
       side (:func:`.normal_edits.face_estimates`), on the mesh before any vertex was inserted
       (``first``: mesh, build state, folded elements): CAD normals turned inside a
       degenerate blend make every G¹ patch fold, and vertices inserted there inherit
       them; the angle-weighted estimate keeps the surface smooth.
    2. What still folds becomes flat facets (:func:`.normal_edits.flat_facets`): exact
       plane elements bounded by crease curves (FACET_ROUNDS rounds).

    Before both, the vertices and normals are kept and only the triangles change:
    :func:`_fold_flips` (needles and caps whose curved edges cross).

    The round with the fewest folds is kept (the input's own build when none helps).

    Returns:
        (the round kept, {"flips": edges, "estimated": corners, "facets": elements,
        "angle": degrees}).
    """
    done = {"flips": 0, "estimated": 0, "facets": 0, "angle": 0.0}
    if not fallback or best.n_bad == 0:
        return best, done
    best, done["flips"] = _fold_flips(best, repair, report)
    kept = (best, dict(done))
    cur = best
    if first is not None:
        mesh0, st0, bad0 = first
        still = best.st.faces[best.bad()].ravel()
        at = np.union1d(st0.faces[bad0].ravel(), still[still < len(st0.V)])
        report("last resort: normals from the faces", 0.85)
        mesh, n, turned = face_estimates(mesh0, st0.V, st0.faces, st0.wedge, at)
        # (no vertices inserted in this round)
        cur = _build_round(mesh, fallback, repair, report, 0, best.reverted)
        if cur.n_bad < best.n_bad:  # (on the mesh before the flips too)
            done.update(estimated=n, angle=turned, flips=0)
            kept = (cur, dict(done))
        else:  # the facets go on from the insertions
            cur = best
    for k in range(FACET_ROUNDS):
        if cur.n_bad == 0:
            break
        bad = cur.bad()
        report(f"last resort: flat facets ({k + 1})", 0.85)
        mesh, turned = flat_facets(cur.mesh, cur.st.V, cur.st.faces, bad)
        done["facets"] += len(bad)
        done["angle"] = max(done["angle"], turned)
        cur = _build_round(mesh, fallback, repair, report, cur.inserted, cur.reverted)
        if cur.n_bad < kept[0].n_bad:
            kept = (cur, dict(done))
    return kept


FOLD_FLIP_ROUNDS = 3  # rounds of flipping an edge of every folded element


def _fold_flips(best: _Round, repair: bool, report) -> tuple[_Round, int]:
    """Flip one edge of every folded element where that makes the smallest angle of the
    two faces grow (:func:`lnsurf_cad.mesh.slivers.fatter_flips`), rounds kept while the
    folds become fewer; (the round kept, edges flipped).  Measured on ``shell1.brep``
    (deflection 0.01): a cap of 167° whose edge curves cross, 2 folded elements → 1
    (and the last flat facet → 0)."""
    flipped = 0
    for _ in range(FOLD_FLIP_ROUNDS):
        if best.n_bad == 0:
            break
        mesh, n = apply_edit(best.mesh, partial(fatter_flips, targets=best.bad()))
        if n == 0:
            break
        report("last resort: edge flips", 0.85)
        cur = _build_round(mesh, True, repair, report, best.inserted, best.reverted)
        if cur.n_bad >= best.n_bad:
            break
        best, flipped = cur, flipped + n
    return best, flipped


def _ln_stage(st: _State, out: _Elements, repair: bool) -> dict:
    """LN elements for the triangles whose edges allow them; repairs; counts for notes."""
    tris = np.nonzero(st.ln_ok)[0]
    counts = {"tried": len(tris), "default_bad": 0, "centre": 0, "lengths": 0, "flat": 0,
              "length_search_skipped": 0, "symmetric_ends": 0}
    if len(tris) == 0:
        return counts
    res = _solve_ln(st, tris, repair)
    # planes bounded by a curved LN crease curve have no macro element (three parallel
    # normals, (9) degenerate): the planar fallback makes them flat, as expected
    curved_plane = (res[2] == FAILED) & _all_parallel(st.cn[tris])
    counts["default_bad"] = int(np.count_nonzero((res[2] != REGULAR) & ~curved_plane))
    if repair and st.fallback:
        res, counts["symmetric_ends"] = _symmetric_corners(st, tris, res)
    p, pn, status, resid, jmin, alpha = res
    st.alpha[tris] = alpha
    out.patches[tris], out.pn[tris], out.status[tris] = p, pn, status
    out.resid[tris], out.jmin[tris] = resid, jmin
    counts["centre"] = int(np.count_nonzero(status == REPAIRED_CENTRE))
    left = int(np.isin(out.status[tris], (FOLDED, UNDECIDED)).sum())
    if repair and left:
        if left <= max(MAX_LENGTH_REPAIRS, 0.02 * len(st.faces)):
            counts["lengths"] = repair_lengths(st, _wedge_elements(st), out)
            st.cubics = st.ln_cubics.copy()
        else:
            counts["length_search_skipped"] = left
    return counts


def _solve_ln(st: _State, tris: np.ndarray, repair: bool):
    """LN elements ``tris`` from the current LN edge cubics (flat ones exactly):
    patches, sub-patch normals, status, residual, jmin and the centre weights α."""
    fixed = element_fixed(st.ln_cubics, st.face_edges[tris], st.forward[tris])
    m = st.corner_m(tris)
    if repair:
        p, pn, status, resid, jmin, alpha = solve_with_centre(fixed, m, st.alpha[tris])
    else:
        alpha = st.alpha[tris]
        n4 = np.concatenate([m, np.einsum("ti,tid->td", alpha, m)[:, None]], axis=1)
        p, pn, status, resid, jmin = solve_and_certify(fixed, n4)
    flat = st.parallel[st.face_edges[tris]].all(axis=1)
    if flat.any():
        f = tris[flat]
        p[flat], pn[flat], status[flat], jmin[flat] = flat_patches(st.V[st.faces[f]],
                                                                  st.corner_m(f))
        resid[flat] = 0.0
    _ruled_elements(st, tris, fixed, (p, pn, status, resid, jmin, alpha))
    return p, pn, status, resid, jmin, alpha


RULED_GAP = 1e-9  # (R1) this far from the element's edge curves (× size): not used


def _ruled_elements(st: _State, tris: np.ndarray, fixed: np.ndarray, res) -> None:
    """The exact cylinder elements of :mod:`.ruled` for the ruled candidates among
    ``tris`` whose certificate is regular (the macro element is singular there)."""
    at = np.nonzero(st.apex[tris] >= 0)[0]
    if len(at) == 0:
        return
    f = tris[at]
    p2, pn2, s2, j2, gap = ruled_patches(st.V[st.faces[f]], st.corner_m(f), st.apex[f],
                                         fixed[at])
    ok = (s2 == REGULAR) & (gap <= RULED_GAP)
    k = at[ok]
    p, pn, status, resid, jmin, alpha = res
    p[k], pn[k], status[k], jmin[k] = p2[ok], pn2[ok], REGULAR, j2[ok]
    resid[k] = 0.0
    alpha[k] = 1 / 3


def _symmetric_corners(st: _State, tris: np.ndarray, res):
    """Around the vertices of LN elements that fold with the edge cubics (26)–(27), move
    the free end tangents of the LN edges to make the corners symmetric
    (:mod:`.corner_symmetry`), re-solve, and keep the change if fewer elements fold.
    Ends that would make a curve run backwards keep the curve (26)–(27).
    Returns the (possibly new) solution and the number of edge ends moved."""
    good = np.isin(res[2], LN_GOOD)
    if good.all():
        return res, 0
    at_bad = np.zeros(len(st.V), dtype=bool)
    at_bad[st.faces[tris[~good]].ravel()] = True
    E = len(st.edges)
    movable = (at_bad[st.edges] & (st.ln_usable & ~st.parallel & ~st.crease & ~st.lifted)[:, None])
    near = tris[at_bad[st.faces[tris]].any(axis=1)]
    cub, _, _ = symmetric_cubics(st.V, st.faces, st.face_edges, st.edges, st.ln_cubics,
                                 st.end_normals(np.arange(E)), st.corner_m(near), near,
                                 movable)
    keep = movable.any(axis=1) & (ek.forward_margin(cub) > ek.FORWARD_MIN)
    if not keep.any():
        return res, 0
    old = st.ln_cubics.copy()
    st.ln_cubics[keep] = cub[keep]
    hit = np.nonzero(keep[st.face_edges[tris]].any(axis=1))[0]  # positions in tris
    new = _solve_ln(st, tris[hit], True)
    if np.isin(new[2], LN_GOOD).sum() <= good[hit].sum():
        st.ln_cubics = old
        return res, 0
    out = tuple(a.copy() for a in res)
    for a, b in zip(out, new, strict=True):
        a[hit] = b
    st.cubics = st.ln_cubics.copy()
    return out, int(movable[keep].sum())


def _wedge_elements(st: _State):
    """callable(w) -> elements with a corner in wedge w (CSR over the corners)."""
    order = np.argsort(st.wedge.ravel(), kind="stable")
    start = np.concatenate([[0], np.cumsum(np.bincount(st.wedge.ravel(),
                                                       minlength=len(st.scale)))])
    return lambda w: order[start[w] : start[w + 1]] // 3


def _fallback_stage(st: _State, out: _Elements) -> dict:
    """Fallback elements for every triangle without a certified LN element."""
    ln_elem = np.isin(out.status, LN_GOOD)
    first_ln = int(ln_elem.sum())
    for _round in range(DEMOTION_ROUNDS):
        _assign_edges(st, ln_elem)
        tris = np.nonzero(~ln_elem)[0]
        if len(tris) == 0:
            break
        fixed = element_fixed(st.cubics, st.face_edges[tris], st.forward[tris])
        fields = _side_fields(st, tris)
        W, _res = first_rows(fixed, fields)
        p = complete(W, fixed)
        ref = reference_normals(p, st.cn[tris])
        status_p, jmin = certify_fallback(p, ref)
        regular = (status_p == 0).all(axis=1)
        if not regular.all():  # folded: better ribbons along their edges, then a centre
            bad = np.nonzero(~regular)[0]  # that turns like the boundary
            repair_ribbons(W, fixed, fields, st.cn[tris], bad)
            for centred in (False, True):
                bad = np.nonzero(~regular)[0]
                if len(bad) == 0:
                    break
                p2 = complete(W[bad], fixed[bad], np.full(len(bad), centred))
                r2 = reference_normals(p2, st.cn[tris[bad]])
                s2, j2 = certify_fallback(p2, r2)
                ok = (s2 == 0).all(axis=1) | (not centred)
                p[bad[ok]], ref[bad[ok]], status_p[bad[ok]], jmin[bad[ok]] = (
                    p2[ok], r2[ok], s2[ok], j2[ok])
                regular = (status_p == 0).all(axis=1)
        out.patches[tris], out.pn[tris], out.jmin[tris] = p, ref, jmin
        out.resid[tris] = np.inf
        out.status[tris] = np.where(regular, FALLBACK, np.where((status_p == 1).any(axis=1),
                                                                FOLDED, UNDECIDED))
        demote = _ln_neighbours_across_ln_edges(st, tris[~regular], ln_elem)
        if len(demote) == 0:
            break
        ln_elem[demote] = False
    _assign_edges(st, ln_elem)
    return {"demoted": first_ln - int(ln_elem.sum())}


def _assign_edges(st: _State, ln_elem: np.ndarray) -> None:
    """LN curves on the edges of LN elements, Hermite / crease curves on all others."""
    on_ln = np.zeros(len(st.edges), dtype=bool)
    on_ln[st.face_edges[ln_elem].ravel()] = True
    st.linear_crease = on_ln & st.crease  # LN crease curves (:mod:`.crease_curves`)
    st.kind = np.where(on_ln & ~st.crease, ek.LN,
                       np.where(st.crease, ek.CREASE, ek.HERMITE))
    st.cubics = st.ln_cubics.copy()
    for kind in (ek.HERMITE, ek.CREASE):
        e = np.nonzero((st.kind == kind) & ~st.linear_crease)[0]
        if len(e) == 0:
            continue
        sides = [st.end_normals(e, 0)]
        if kind == ek.CREASE:
            sides.append(st.end_normals(e, 1))
        st.cubics[e] = ek.non_ln_cubics(st.V[st.edges[e, 0]], st.V[st.edges[e, 1]], sides)
    dirs = end_directions(st.cubics)
    _angles, st.bad_corner = fix_fans(st, dirs)
    h = np.nonzero(st.kind == ek.HERMITE)[0]
    if len(h):
        st.cubics[h] = ek.hermite_cubics(st.V[st.edges[h, 0]], st.V[st.edges[h, 1]],
                                         dirs[h, 0], -dirs[h, 1])


def _side_fields(st: _State, tris: np.ndarray) -> np.ndarray:
    """(t, 3, 4, 3) normal field along the outer edge of every sub-patch, from its
    r-vertex to its s-vertex: linear on LN edges, y' × g on the others."""
    m = st.corner_m(tris)
    out = np.empty((len(tris), 3, 4, 3))
    for l in range(3):
        e = st.face_edges[tris, l]
        cub = np.where(st.forward[tris, l, None, None], st.cubics[e], st.cubics[e][:, ::-1])
        mr, ms = m[:, (l + 1) % 3], m[:, (l + 2) % 3]
        lin = (st.kind[e] == ek.LN) | st.linear_crease[e]
        out[:, l] = np.where(lin[:, None, None], ek.linear_field(mr, ms),
                             ek.cross_field(cub, mr, ms))
    return out


def _ln_neighbours_across_ln_edges(st: _State, folded: np.ndarray, ln_elem) -> np.ndarray:
    """LN elements across an LN edge from the given (folded fallback) elements."""
    if len(folded) == 0:
        return folded
    e = st.face_edges[folded].ravel()
    e = e[(st.kind[e] == ek.LN) | st.linear_crease[e]]
    other = st.ef[e]
    other = other[other >= 0]
    return np.unique(other[ln_elem[other]])


def _planar_fallback(st: _State, out: _Elements) -> np.ndarray:
    """(T,) fallback elements that are exactly planar (parallel normals, control points in
    their plane): LN elements with a constant normal field."""
    T = len(st.faces)
    planar = np.zeros(T, dtype=bool)
    cand = np.nonzero(out.status == FALLBACK)[0]
    if len(cand) == 0:
        return planar
    n = st.cn[cand]
    par = (np.linalg.norm(np.cross(n[:, 0], n[:, 1]), axis=1) < 1e-12) & (
        np.linalg.norm(np.cross(n[:, 0], n[:, 2]), axis=1) < 1e-12) & (
        np.einsum("td,td->t", n[:, 0], n[:, 1]) > 0) & (
        np.einsum("td,td->t", n[:, 0], n[:, 2]) > 0)
    if not par.any():
        return planar
    c = cand[par]
    P = out.patches[c].reshape(len(c), -1, 3)
    h = np.einsum("tpd,td->tp", P - st.V[st.faces[c, 0]][:, None], st.cn[c, 0])
    size = np.linalg.norm(P.max(axis=1) - P.min(axis=1), axis=1)
    flat = np.abs(h).max(axis=1) <= PLANAR_TOL * np.maximum(size, 1e-300)
    k = c[flat]
    planar[k] = True
    out.status[k] = REGULAR
    out.pn[k] = st.cn[k, 0][:, None, None, :]
    out.resid[k] = 0.0
    return planar


# ---------------------------------------------------------------- messages


def _ruled(st: _State, out: _Elements, exact) -> np.ndarray:
    """(T,) the exact cylinder elements of :mod:`.ruled` (a ruled candidate whose corner
    normals are coplanar and not all parallel is LN only as a cylinder element)."""
    det = np.abs(np.linalg.det(st.cn))
    return (exact & (st.apex >= 0) & (det < PARABOLIC_DET) & ~_all_parallel(st.cn)
            & (out.status != PLANAR_REGION))


def _notes(st: _State, out: _Elements, exact, counts, fb) -> list[str]:
    notes: list[str] = []
    T = len(st.faces)
    det = np.abs(np.linalg.det(st.cn))
    parabolic = np.nonzero((det < PARABOLIC_DET) & exact)[0]
    n_planar = int(np.count_nonzero(_all_parallel(st.cn) & exact))
    n_ruled = int(np.count_nonzero(_ruled(st, out, exact)))
    if len(parabolic) - n_planar > 0:
        notes.append(
            f"{len(parabolic) - n_planar} parabolic LN element(s) (|det(m0,m1,m2)| < "
            f"{PARABOLIC_DET:g}): parabolic everywhere (Remark 1), their offsets are "
            "approximated"
            + (f", except for {n_ruled} exact cylinder pieces (two corners on one ruling: "
               "rational offsets of bidegree (1, 8))" if n_ruled else "")
        )
    if n_planar:
        notes.append(f"{n_planar} planar element(s) (parallel normals): exact flat patches")
    if counts["default_bad"]:
        notes.append(
            f"{counts['default_bad']} LN element(s) not regular with the paper's defaults; "
            f"repaired by tilting the centre normal: {counts['centre']}, by rescaling "
            f"vertex normals: {counts['lengths']}"
            + (f"; {counts['symmetric_ends']} edge-curve end tangents moved to make "
               "corners symmetric" if counts["symmetric_ends"] else "")
        )
    if counts["length_search_skipped"] and not st.fallback:
        n = counts["length_search_skipped"]
        notes.append(
            f"{n} element(s) still folded: too many for the normal-length search "
            f"(at most {max(MAX_LENGTH_REPAIRS, int(0.02 * T))}); the data or the mesh "
            "need refining there"
        )
    n_fb = int(np.count_nonzero(out.status == FALLBACK))
    if n_fb:
        no_ln = int(np.count_nonzero(~st.ln_ok))
        notes.append(
            f"{n_fb} fallback element(s) (G1 Clough-Tocher, not LN: offsets approximated): "
            f"{no_ln} with an edge LN elements cannot use (crease, Lemma 5, or a cubic "
            f"running backwards), the others folded as LN elements"
            + (f" ({fb['demoted']} next to a folded fallback element)" if fb.get("demoted")
               else "")
        )
    kinds = np.bincount(st.kind, minlength=3)
    if kinds[ek.HERMITE] or kinds[ek.CREASE]:
        n_lin = int(np.count_nonzero(st.linear_crease))
        notes.append(
            f"edge curves: {kinds[ek.LN]} LN, {kinds[ek.HERMITE]} Hermite, "
            f"{kinds[ek.CREASE]} crease (C0)"
            + (f", {n_lin} of the creases LN for both sides" if n_lin else "")
        )
    return notes


def _all_parallel(cn):
    a = np.linalg.norm(np.cross(cn[:, 0], cn[:, 1]), axis=1)
    b = np.linalg.norm(np.cross(cn[:, 0], cn[:, 2]), axis=1)
    return (a < 1e-9) & (b < 1e-9)


def _bad_message(surface: LNSurface, bad: np.ndarray, estimated: bool = False) -> str:
    """One line: how many elements are bad, grouped by status (the first one with its
    vertices and face line), and what to do; says first when the normals were estimated
    (the file had none), since then they, not the file, are the likely cause."""
    groups = []
    status = surface.status[bad]
    kinds = np.unique(status)
    kinds = kinds[np.argsort(-np.array([np.count_nonzero(status == k) for k in kinds]),
                             kind="stable")]
    for i, k in enumerate(kinds):
        els = bad[status == k]
        if i:  # (the other kinds by their first places only: the line stays short)
            groups.append(f"{len(els)} {STATUS_NAMES[int(k)]} (first: {int(els[0])})")
            continue
        first = _where(surface, int(els[0]))
        rest = f", {name_places(els[1:], 'element', 2)}" if len(els) > 1 else ""
        groups.append(f"{len(els)} {STATUS_NAMES[int(k)]}: {first}{rest}")
    pre = "the file has no normals (estimated from the faces); " if estimated else ""
    return (f"{pre}{len(bad)} of {surface.n_elements} elements are not regular — "
            + "; ".join(groups)
            + " — refine the mesh there (--allow-folds: write them flagged)")


def _bad_details(surface: LNSurface, bad: np.ndarray) -> str:
    return "\n".join(f"  {_where(surface, int(t))}: {STATUS_NAMES[int(surface.status[t])]}"
                     for t in bad)
