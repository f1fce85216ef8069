"""Repairs of folded LN elements by the construction's own free choices
(``ln-regularity.md``):

* the centre normal c = Σ α_k m_k is tilted inside the affine plane of the vertex normals
  (J at the element's outer corners is linear in α: a small LP per element, solved
  exactly for all elements at once by :mod:`.centre_lp`);
* the lengths of the normals of one side of a vertex (a *wedge*) are rescaled: that
  changes the edge cubics (26)–(27) of every edge of the wedge, so every element around
  it is re-solved (with the centre repair) and re-certified; the first length factor
  that reduces the folds around the wedge without folding a regular element is kept.

Both keep G¹ with unchanged neighbours: only edge data are shared.
"""

from __future__ import annotations

import numpy as np

from .centre_lp import lp_alphas
from .elements import corner_jacobians, element_fixed, solve_and_certify
from .surface import FOLDED, REPAIRED_CENTRE, REPAIRED_LENGTHS, UNDECIDED

_ALPHA_SAMPLES = np.array([[0.5, 0.25, 0.25], [0.25, 0.5, 0.25], [0.25, 0.25, 0.5]])
MAX_LENGTH_REPAIRS = 20  # folded elements beyond which the (local, serial) search is skipped
_LENGTH_FACTORS = (0.85, 1.2, 0.7, 1.4, 0.5, 2.0)


def centre_lp_alphas(fixed, m) -> np.ndarray:
    """LP choice of the centre-normal weights α for elements (fixed points, normals m).

    J at the element's outer corners is linear in α (ln-regularity.md): it is measured
    at three α samples, then the LP (:mod:`lnsurf_cad.ln.centre_lp`) is solved for all
    elements at once.  Elements without a feasible direction get NaN rows.
    """
    n = len(fixed)
    n4 = [np.concatenate([m, np.einsum("i,tid->td", a, m)[:, None]], axis=1)
          for a in _ALPHA_SAMPLES]  # one batch for the three samples
    J3 = corner_jacobians(np.concatenate([fixed] * 3), np.concatenate(n4))
    Js = np.stack([J3[i * n : (i + 1) * n] for i in range(3)], axis=2)  # (F, 6, 3)
    Jmat = Js @ np.linalg.inv(_ALPHA_SAMPLES.T)  # corner values = Jmat @ α
    out = np.full((len(fixed), 3), np.nan)
    fin = np.isfinite(Jmat).all(axis=(1, 2))
    out[fin] = lp_alphas(Jmat[fin])  # exact and batched
    return out


def solve_with_centre(fixed, m, alpha):
    """Solve LN elements with weights α; re-solve the folded ones with the LP centre
    normal.  Returns patches, sub-patch normals, status, residual, jmin and the α used."""
    n4 = np.concatenate([m, np.einsum("ti,tid->td", alpha, m)[:, None]], axis=1)
    p, pn, status, resid, jmin = solve_and_certify(fixed, n4)
    alpha = alpha.copy()
    bad = np.nonzero((status == FOLDED) | (status == UNDECIDED))[0]
    if len(bad):
        new = centre_lp_alphas(fixed[bad], m[bad])
        has = np.isfinite(new).all(axis=1)
        sel = bad[has]
        if len(sel):
            n4s = np.concatenate(
                [m[sel], np.einsum("ti,tid->td", new[has], m[sel])[:, None]], axis=1
            )
            p2, pn2, s2, r2, j2 = solve_and_certify(fixed[sel], n4s)
            ok = s2 == 0
            k = sel[ok]
            p[k], pn[k], resid[k], jmin[k] = p2[ok], pn2[ok], r2[ok], j2[ok]
            status[k] = REPAIRED_CENTRE
            alpha[k] = new[has][ok]
    return p, pn, status, resid, jmin, alpha


def repair_lengths(st, tris_of_wedge, out) -> int:
    """Rescale wedge normals around still-folded LN elements, greedily (two rounds).

    Args:
        st: the build state (:class:`lnsurf_cad.ln.build._State`).
        tris_of_wedge: callable(w) -> the elements with a corner in wedge w.
        out: the element arrays being built (patches, pn, status, resid, jmin), edited.

    Returns:
        The number of elements repaired.
    """
    n_fixed = 0
    status = out.status
    for _round in range(2):
        bad = np.nonzero((status == FOLDED) | (status == UNDECIDED))[0]
        if len(bad) == 0:
            break
        for t in bad:
            if status[t] < FOLDED:
                continue  # fixed meanwhile by a neighbour's change
            for w in st.wedge[t]:
                if _try_wedge_lengths(st, int(w), tris_of_wedge(int(w)), out):
                    n_fixed += 1
                    break
    return n_fixed


def _try_wedge_lengths(st, w, tris, out) -> bool:
    """Rescale the normals of wedge w (changes the cubics of its edges, so every element
    around it is re-solved, with the centre repair, and re-certified); keep the first
    factor that reduces the folded elements around w without folding a regular one.

    All factors are tried in one batched solve (the trials are independent); the first
    acceptable one in the order of ``_LENGTH_FACTORS`` wins, as in a serial search."""
    if not st.ln_ok[tris].all() or st.pinned[w]:
        return False  # (lengths set by LN crease curves or ruled elements)
    # only the edges with an end in wedge w change; the others keep their current curves
    # (which may differ from the default cubic, e.g. corner-symmetric ends, and are shared
    # with elements that are not re-solved here)
    k = np.arange(3)
    at_w = (st.wedge[tris][:, (k + 1) % 3] == w) | (st.wedge[tris][:, (k + 2) % 3] == w)
    edge_ids = np.unique(st.face_edges[tris][at_w])
    was_bad = out.status[tris] >= FOLDED
    before_bad = int(was_bad.sum())
    old = st.scale[w]
    cubs, fixed, ms = [], [], []
    try:
        for f in _LENGTH_FACTORS:
            st.scale[w] = old * f
            cub = st.ln_edge_curves(edge_ids)[0]
            trial = st.ln_cubics.copy()
            trial[edge_ids] = cub
            cubs.append(cub)
            fixed.append(element_fixed(trial, st.face_edges[tris], st.forward[tris]))
            ms.append(st.corner_m(tris))
    finally:
        st.scale[w] = old
    n = len(tris)
    alpha0 = np.tile(st.alpha[tris], (len(_LENGTH_FACTORS), 1))
    P, PN, S, R, J, A = solve_with_centre(np.concatenate(fixed), np.concatenate(ms), alpha0)
    for i, f in enumerate(_LENGTH_FACTORS):
        sl = slice(i * n, (i + 1) * n)
        s2 = S[sl]
        bad2 = s2 >= FOLDED
        if int(bad2.sum()) < before_bad and not (bad2 & ~was_bad).any():
            st.scale[w] = old * f
            st.ln_cubics[edge_ids] = cubs[i]
            out.patches[tris], out.pn[tris], out.resid[tris], out.jmin[tris] = (
                P[sl], PN[sl], R[sl], J[sl])
            st.alpha[tris] = A[sl]
            out.status[tris] = np.where(bad2, s2, np.where(was_bad, REPAIRED_LENGTHS, s2))
            return not bad2.any()
    return False
