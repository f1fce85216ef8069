"""Build an LN spline surface from a mesh: edge cubics, macro elements, certificate, repair.

Pipeline (vectorised over elements; the repair steps only touch the few folded ones):

1. edge cubics (26)–(27) for every mesh edge; every element's sub-patches (19)–(23),
   (9) and (33) with the paper's defaults (unit normals, centre normal = mean);
2. exact Bernstein certificate of J = (x_1 × x_2)·N for every sub-patch;
3. folded elements: tilt the centre normal inside the affine plane of the vertex normals
   (J at the element's outer corners is linear in it: a small LP per element), re-solve
   and re-certify;
4. still folded: rescale the normals of the offending vertices (changes the edge cubics
   of every element around them; all of those are re-solved and re-certified);
5. what remains is reported (element index and vertices).
"""

from __future__ import annotations

import numpy as np

from ..bernstein import elevate_curve
from ..errors import ConstructionError
from . import regularity as rg
from .boundary import edge_cubics
from .centre_lp import lp_alphas
from .macro import solve_elements
from .surface import (
    FAILED,
    FOLDED,
    REGULAR,
    REPAIRED_CENTRE,
    REPAIRED_LENGTHS,
    STATUS_NAMES,
    UNDECIDED,
    LNSurface,
)

RESIDUAL_TOL = 1e-9  # relative LN residual above which an element counts as failed
PARABOLIC_DET = 1e-6  # |det(m0, m1, m2)| of unit normals below this: (nearly) parabolic
_ALPHA_SAMPLES = np.array([[0.5, 0.25, 0.25], [0.25, 0.5, 0.25], [0.25, 0.25, 0.5]])
MAX_LENGTH_REPAIRS = 20  # folded elements beyond which the (local, serial) search is skipped
_LENGTH_FACTORS = (0.85, 1.2, 0.7, 1.4, 0.5, 2.0)


def _sub_patch_normals(normals4: np.ndarray) -> np.ndarray:
    """(T, 3, 3, 3): n1, n2, n3 of sub-patch l = (m[(l+1)%3], m[(l+2)%3], c), eq. (19)."""
    order = np.array([[1, 2, 3], [2, 0, 3], [0, 1, 3]])
    return normals4[:, order]


def _element_fixed(cubics, face_edges, forward):
    """(T, 15, 3) outer-boundary points: the degree-elevated edge cubics, oriented."""
    q = elevate_curve(cubics)[face_edges]  # (T, 3, 5, 3)
    q = np.where(forward[..., None, None], q, q[:, :, ::-1])
    return q.reshape(len(face_edges), 15, 3)


def _solve_and_certify(fixed, normals4):
    patches, resid = solve_elements(fixed, normals4)
    pn = _sub_patch_normals(normals4)
    J = rg.jacobian_coefficients(patches, pn).reshape(-1, 36)
    finite = np.isfinite(J).all(axis=1)
    scale = np.abs(np.nan_to_num(J, nan=0.0, posinf=0.0, neginf=0.0)).max(axis=1)
    scale[~finite] = 1.0
    scale = np.maximum(scale, 1e-300)
    status_p = np.full(len(J), rg.FOLDED)
    jmin = np.full(len(J), -np.inf)
    if finite.any():
        status_p[finite], jmin[finite] = rg.certify(J[finite], scale[finite])
    T = len(fixed)
    status_p = status_p.reshape(T, 3)
    status = np.full(T, REGULAR)
    status[(status_p == rg.UNDECIDED).any(axis=1)] = UNDECIDED
    status[(status_p == rg.FOLDED).any(axis=1)] = FOLDED
    status[~(resid < RESIDUAL_TOL)] = FAILED
    return patches, pn, status, resid, jmin.reshape(T, 3)


def _corner_jacobians(fixed, normals4):
    """J at the six outer corners of each element (2 per sub-patch), relative scale."""
    patches, _ = solve_elements(fixed, normals4)
    J = rg.jacobian_coefficients(patches, _sub_patch_normals(normals4))  # (T, 3, 36)
    return J[:, :, rg.corner_positions()[:2]].reshape(len(fixed), 6)


class _State:
    """Mutable working arrays of the build (vectorised; repairs edit slices)."""

    def __init__(self, V, N, faces, edges, face_edges, forward):
        self.V, self.N, self.faces = V, N, faces
        self.edges, self.face_edges, self.forward = edges, face_edges, forward
        T = len(faces)
        self.scale = np.ones(len(V))
        self.alpha = np.full((T, 3), 1 / 3)

    def cubics(self, edge_ids=None):
        e = self.edges if edge_ids is None else self.edges[edge_ids]
        m = self.N * self.scale[:, None]
        cub, parallel = edge_cubics(self.V[e[:, 0]], self.V[e[:, 1]], m[e[:, 0]], m[e[:, 1]])
        return cub, parallel

    def normals4(self, tri_ids):
        m = (self.N * self.scale[:, None])[self.faces[tri_ids]]  # (t, 3, 3)
        c = np.einsum("ti,tid->td", self.alpha[tri_ids], m)
        return np.concatenate([m, c[:, None]], axis=1)


def interpolate_ln(mesh, *, repair: bool = True, allow_folds: bool = False, progress=None):
    """LN spline surface interpolating the mesh vertices and normals exactly.

    Args:
        mesh: a validated :class:`lnsurf_cad.mesh.Mesh` (counter-clockwise triangles,
            unit normals).
        repair: use the free choices (centre normal direction, normal lengths) on
            elements that fold with the paper's defaults.
        allow_folds: return the surface even when some elements stay folded (they are
            flagged in ``status``); otherwise raise :class:`ConstructionError`.
        progress: optional callable(stage: str, fraction: float) for progress bars.

    Returns:
        The :class:`LNSurface`.

    Raises:
        ConstructionError: elements that stay folded or have no solution.
    """
    from ..mesh import mesh_edges

    V = np.asarray(mesh.vertices, float)
    N = np.asarray(mesh.normals, float)
    faces = np.asarray(mesh.faces, np.int64)
    edges, face_edges, forward, _counts = mesh_edges(faces)
    st = _State(V, N, faces, edges, face_edges, forward)
    notes: list[str] = []
    report = lambda s, f: progress(s, f) if progress else None  # noqa: E731

    report("edge curves", 0.0)
    cubics, parallel = st.cubics()
    report("macro elements", 0.1)
    T = len(faces)
    all_t = np.arange(T)
    fixed = _element_fixed(cubics, face_edges, forward)
    patches, pn, status, resid, jmin = _solve_and_certify(fixed, st.normals4(all_t))
    n_flat = _flat_elements(st, parallel, fixed, patches, pn, status, resid, jmin)
    report("certificate", 0.8)
    n_default_bad = int((status != REGULAR).sum())

    n_centre = n_len = 0
    if repair and n_default_bad:
        n_centre = _repair_centre(st, cubics, patches, pn, status, resid, jmin)
        report("repair", 0.9)
        left = int(((status == FOLDED) | (status == UNDECIDED)).sum())
        if 0 < left <= max(MAX_LENGTH_REPAIRS, 0.02 * T):
            cubics, n_len = _repair_lengths(st, cubics, patches, pn, status, resid, jmin)
        elif left:
            notes.append(
                f"{left} element(s) still folded: too many for the normal-length search "
                f"(at most {max(MAX_LENGTH_REPAIRS, int(0.02 * T))}); the data or the mesh "
                "need refining there"
            )

    det = np.abs(np.linalg.det(N[faces]))
    parabolic = np.nonzero(det < PARABOLIC_DET)[0]
    if len(parabolic):
        notes.append(
            f"{len(parabolic)} parabolic element(s) (|det(m0,m1,m2)| < {PARABOLIC_DET:g}, "
            f"min {det.min():.2e}): LN patches there are parabolic everywhere (Remark 1), "
            f"no exact offset; first: {', '.join(map(str, parabolic[:8]))}"
        )
    if parallel.any():
        notes.append(f"{int(parallel.sum())} edge(s) with parallel normals: straight, planar")
    if n_flat:
        notes.append(f"{n_flat} planar element(s) (three parallel normals): exact flat patches")
    if n_default_bad:
        notes.append(
            f"{n_default_bad} element(s) not regular with the paper's defaults; "
            f"repaired by tilting the centre normal: {n_centre}, "
            f"by rescaling vertex normals: {n_len}"
        )
    bad = np.nonzero(status >= FOLDED)[0]
    surface = LNSurface(
        vertices=V, normals=N, faces=faces, normal_scale=st.scale.copy(),
        centre_alpha=st.alpha.copy(), edges=edges, face_edges=face_edges,
        face_edge_forward=forward, edge_cubics=cubics, patches=patches, patch_normals=pn,
        status=status, ln_residual=resid, jacobian_min=jmin, notes=tuple(notes),
    )
    if len(bad) and not allow_folds:
        raise ConstructionError(_bad_message(surface, bad), elements=bad)
    report("done", 1.0)
    return surface


def _flat_elements(st, parallel, fixed, patches, pn, status, resid, jmin) -> int:
    """Elements with three parallel normals and straight edges are planar: the exact LN
    element is the flat Clough–Tocher split (constant normal), elevated to degree 4.
    (The general system is degenerate there: every point in the plane satisfies (9).)"""
    flat = parallel[st.face_edges].all(axis=1)
    if not flat.any():
        return 0
    t = np.nonzero(flat)[0]
    V = st.V[st.faces[t]]  # (f, 3, 3)
    c = V.mean(axis=1)
    from ..bernstein import tri_indices

    ijk = tri_indices(4) / 4.0  # linear patch: b_ijk = (i r + j s + k t)/4 corners
    for l in range(3):
        corners = np.stack([V[:, (l + 1) % 3], V[:, (l + 2) % 3], c], axis=1)
        patches[t, l] = np.einsum("mk,fkd->fmd", ijk, corners)
    m = st.N[st.faces[t]]
    n4 = np.concatenate([m, m.mean(axis=1, keepdims=True)], axis=1)
    pn[t] = _sub_patch_normals(n4)
    J = rg.jacobian_coefficients(patches[t], pn[t]).reshape(-1, 36)
    sc = np.maximum(np.abs(J).max(axis=1), 1e-300)
    st_p, jm = rg.certify(J, sc)
    ok = (st_p.reshape(-1, 3) == rg.REGULAR).all(axis=1)
    status[t] = np.where(ok, REGULAR, FOLDED)
    resid[t] = 0.0
    jmin[t] = jm.reshape(-1, 3)
    return int(len(t))


def _bad_message(surface: LNSurface, bad: np.ndarray) -> str:
    parts = []
    for t in bad[:6]:
        a, b, c = surface.faces[t]
        what = STATUS_NAMES[int(surface.status[t])]
        parts.append(f"element {t} (vertices {a}, {b}, {c}): {what}")
    more = f" and {len(bad) - 6} more" if len(bad) > 6 else ""
    return (
        f"{len(bad)} of {surface.n_elements} LN elements are not regular: "
        + "; ".join(parts) + more
        + " — refine the mesh there, or pass --allow-folds to write it flagged"
    )


def _centre_lp_alphas(fixed, m) -> np.ndarray:
    """LP choice of the centre-normal weights α for elements (fixed points, normals m).

    J at the element's outer corners is linear in α (ln-regularity.md): it is measured
    at three α samples, then the LP (:mod:`lnsurf_cad.ln.centre_lp`) is solved for all elements at
    once (:func:`lnsurf_cad.ln.centre_lp.lp_alphas`, same optimum).  Elements
    without a feasible direction keep α = 1/3 (returned as NaN rows).
    """
    n = len(fixed)
    n4 = [np.concatenate([m, np.einsum("i,tid->td", a, m)[:, None]], axis=1)
          for a in _ALPHA_SAMPLES]  # one batch for the three samples
    J3 = _corner_jacobians(np.concatenate([fixed] * 3), np.concatenate(n4))
    Js = np.stack([J3[i * n : (i + 1) * n] for i in range(3)], axis=2)  # (F, 6, 3)
    Jmat = Js @ np.linalg.inv(_ALPHA_SAMPLES.T)  # corner values = Jmat @ α
    out = np.full((len(fixed), 3), np.nan)
    fin = np.isfinite(Jmat).all(axis=(1, 2))
    out[fin] = lp_alphas(Jmat[fin])  # exact and batched
    return out


def _solve_with_centre(st, cubics, tris):
    """Solve elements ``tris`` with their current α; re-solve the non-regular ones with the
    LP centre normal.  Returns arrays for ``tris`` and the α used (no side effects)."""
    fixed = _element_fixed(cubics, st.face_edges[tris], st.forward[tris])
    m = (st.N * st.scale[:, None])[st.faces[tris]]
    return _solve_fixed_with_centre(fixed, m, st.alpha[tris].copy())


def _solve_fixed_with_centre(fixed, m, alpha):
    """:func:`_solve_with_centre` for given boundary points, vertex normals and α."""
    n4 = np.concatenate([m, np.einsum("ti,tid->td", alpha, m)[:, None]], axis=1)
    p, pn, status, resid, jmin = _solve_and_certify(fixed, n4)
    bad = np.nonzero((status == FOLDED) | (status == UNDECIDED))[0]
    if len(bad):
        new = _centre_lp_alphas(fixed[bad], m[bad])
        has = np.isfinite(new).all(axis=1)
        sel = bad[has]
        if len(sel):
            n4s = np.concatenate(
                [m[sel], np.einsum("ti,tid->td", new[has], m[sel])[:, None]], axis=1
            )
            p2, pn2, s2, r2, j2 = _solve_and_certify(fixed[sel], n4s)
            ok = s2 == REGULAR
            k = sel[ok]
            p[k], pn[k], resid[k], jmin[k] = p2[ok], pn2[ok], r2[ok], j2[ok]
            status[k] = REPAIRED_CENTRE
            alpha[k] = new[has][ok]
    return p, pn, status, resid, jmin, alpha


def _repair_centre(st, cubics, patches, pn, status, resid, jmin) -> int:
    """Tilt the centre normal of folded elements (notes: ln-regularity.md, step 2)."""
    bad = np.nonzero((status == FOLDED) | (status == UNDECIDED))[0]
    if len(bad) == 0:
        return 0
    p2, pn2, s2, r2, j2, a2 = _solve_with_centre(st, cubics, bad)
    ok = s2 == REPAIRED_CENTRE
    sel = bad[ok]
    patches[sel], pn[sel], resid[sel], jmin[sel] = p2[ok], pn2[ok], r2[ok], j2[ok]
    status[sel] = REPAIRED_CENTRE
    st.alpha[sel] = a2[ok]
    return int(ok.sum())


def _repair_lengths(st, cubics, patches, pn, status, resid, jmin):
    """Rescale vertex normals around still-folded elements (step 3), greedily."""
    n_fixed = 0
    from ..mesh import vertex_faces

    V2T = vertex_faces(st.faces, len(st.V))
    for _round in range(2):
        bad = np.nonzero((status == FOLDED) | (status == UNDECIDED))[0]
        if len(bad) == 0:
            break
        for t in bad:
            if status[t] < FOLDED:
                continue  # fixed meanwhile by a neighbour's change
            for v in st.faces[t]:
                if _try_vertex_lengths(st, int(v), V2T, cubics, patches, pn, status, resid, jmin):
                    n_fixed += 1
                    break
    return cubics, n_fixed


def _try_vertex_lengths(st, v, V2T, cubics, patches, pn, status, resid, jmin) -> bool:
    """Rescale the normal at vertex v (changes the cubics of its edges, so every element
    around v is re-solved, with the centre repair, and re-certified); keep the first
    factor that reduces the folded elements around v without folding a regular one.

    All factors are tried in one batched solve (the trials are independent); the first
    acceptable one in the order of ``_LENGTH_FACTORS`` wins, as in a serial search."""
    tri_of, start = V2T
    tris = tri_of[start[v] : start[v + 1]]
    edge_ids = np.unique(st.face_edges[tris])
    was_bad = status[tris] >= FOLDED
    before_bad = int(was_bad.sum())
    old = st.scale[v]
    cubs, fixed, ms = [], [], []
    try:
        for f in _LENGTH_FACTORS:
            st.scale[v] = old * f
            cub, _ = st.cubics(edge_ids)
            trial = cubics.copy()
            trial[edge_ids] = cub
            cubs.append(cub)
            fixed.append(_element_fixed(trial, st.face_edges[tris], st.forward[tris]))
            ms.append((st.N * st.scale[:, None])[st.faces[tris]])
    finally:
        st.scale[v] = old
    n = len(tris)
    alpha0 = np.tile(st.alpha[tris], (len(_LENGTH_FACTORS), 1))
    P, PN, S, R, J, A = _solve_fixed_with_centre(np.concatenate(fixed), np.concatenate(ms),
                                                 alpha0)
    for i, f in enumerate(_LENGTH_FACTORS):
        sl = slice(i * n, (i + 1) * n)
        s2 = S[sl]
        bad2 = s2 >= FOLDED
        if int(bad2.sum()) < before_bad and not (bad2 & ~was_bad).any():
            st.scale[v] = old * f
            cubics[edge_ids] = cubs[i]
            patches[tris], pn[tris], resid[tris], jmin[tris] = P[sl], PN[sl], R[sl], J[sl]
            st.alpha[tris] = A[sl]
            status[tris] = np.where(bad2, s2, np.where(was_bad, REPAIRED_LENGTHS, s2))
            return not bad2.any()
    return False
