"""Scenes and measurements from a LINNOR surface (``--method linnor``: Peters' bicubic
patches on quads, cubic triangles on triangles), numpy only.

As for LN surfaces, normals and curvatures are exact, from the Bézier derivatives of
each patch (first and second fundamental forms); patches whose normal turns against the
corner normals (``quad_orientation``/``tri_orientation`` ≤ 0: folds or cusps) are the
flagged elements.  Element ids: quads 0..Q-1, then triangles Q..Q+T-1 (as in the
surface's ``edge_faces``).
"""

from __future__ import annotations

import numpy as np

from ..bernstein import bernstein_1d
from .ln_source import (
    BASE_BUDGET,
    MAX_POINTS,
    MAX_RES,
    MIN_RES,
    STEP_DEGREES,
    _curve_eval,
    curvature,
    differential,
)
from .scene import Curves, Layer, Scene, View, merge_grid, phase_jump, stripe_phase, triangle_grid


def is_linnor(surface) -> bool:
    return hasattr(surface, "quad_patches") and hasattr(surface, "tri_patches")


def n_elements(surface) -> int:
    if is_linnor(surface):
        return surface.n_quads + surface.n_triangles
    return surface.n_elements


def flagged_elements(surface) -> np.ndarray:
    """Quads and triangles that fold or cusp (orientation ≤ 0 or undefined)."""
    q = np.asarray(surface.quad_orientation, dtype=float)
    t = np.asarray(surface.tri_orientation, dtype=float)
    bad = np.concatenate([~(q > 0), ~(t > 0)])
    return np.nonzero(bad)[0]


def _bernstein_derivatives(n: int, u: np.ndarray):
    """B^n_i(u) and its first and second derivatives, each (M, n+1)."""
    B = bernstein_1d(n, u)
    M = len(u)
    d1 = np.zeros((M, n + 1))
    d2 = np.zeros((M, n + 1))
    if n >= 1:
        b1 = bernstein_1d(n - 1, u)
        d1[:, 1:] += n * b1
        d1[:, :-1] -= n * b1
    if n >= 2:
        b2 = bernstein_1d(n - 2, u)
        c = n * (n - 1)
        d2[:, 2:] += c * b2
        d2[:, 1:-1] -= 2 * c * b2
        d2[:, :-2] += c * b2
    return B, d1, d2


def quad_differential(nets: np.ndarray, uv: np.ndarray):
    """x, x_u, x_v, x_uu, x_uv, x_vv of bicubic nets (Q, 4, 4, 3) at uv (M, 2)."""
    Bu, du, ddu = _bernstein_derivatives(3, uv[:, 0])
    Bv, dv, ddv = _bernstein_derivatives(3, uv[:, 1])
    n16 = nets.reshape(len(nets), 16, 3)
    out = []
    for a, b in ((Bu, Bv), (du, Bv), (Bu, dv), (ddu, Bv), (du, dv), (Bu, ddv)):
        W = (a[:, :, None] * b[:, None, :]).reshape(len(uv), 16)
        out.append(np.einsum("mk,qkd->qmd", W, n16))
    return tuple(out)


def quad_grid(n: int):
    """uv grid (n+1)² of the unit square and its 2n² triangles (counter-clockwise)."""
    g = np.linspace(0.0, 1.0, n + 1)
    U, V = np.meshgrid(g, g, indexing="ij")
    uv = np.stack([U.ravel(), V.ravel()], axis=1)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    a = (i * (n + 1) + j).ravel()
    b, c, d = a + (n + 1), a + (n + 1) + 1, a + 1
    return uv, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def _spread(normals: np.ndarray, facets: np.ndarray) -> np.ndarray:
    """Largest angle (degrees) between the corner normals of each facet."""
    if len(facets) == 0:
        return np.zeros(0)
    N = normals[facets]
    N = N / np.linalg.norm(N, axis=-1, keepdims=True)
    k = facets.shape[1]
    c = np.stack([np.sum(N[:, a] * N[:, b], axis=-1) for a in range(k) for b in range(a + 1, k)])
    return np.degrees(np.arccos(np.clip(c, -1, 1))).max(axis=0)


def scene_from_linnor(surface, mesh=None, title: str = "",
                      base_budget: int = BASE_BUDGET) -> Scene:
    """The preview scene of a :class:`lnsurf_cad.linnor.LinnorSurface`."""
    Q, T = surface.n_quads, surface.n_triangles
    spread = np.concatenate([_spread(surface.normals, surface.quads),
                             _spread(surface.normals, surface.triangles)])
    want = int(np.clip(np.ceil(np.percentile(spread, 95) / STEP_DEGREES) if len(spread) else 1,
                       MIN_RES, MAX_RES))
    cap = int(np.clip(np.sqrt(base_budget / max(2 * Q + T, 1)), 1, MAX_RES))
    n = min(want, cap)
    pts, nrm, gk, hk, tris, patch = [], [], [], [], [], []
    split = surface.split_mask()
    quads = np.flatnonzero(~split[:Q])
    cubic = [(surface.tri_patches[~split[Q:]], Q + np.flatnonzero(~split[Q:]))]
    for ids, nets, base_id in ((surface.split_quads, surface.quad_pieces, 0),
                               (surface.split_triangles, surface.tri_pieces, Q)):
        if len(ids):  # the cubic pieces of split facets, drawn as their facet
            cubic.append((nets.reshape(-1, 10, 3), np.repeat(base_id + ids, nets.shape[1])))

    def add(x, xu, xv, xuu, xuv, xvv, tl, ids):
        nn, K, H = curvature(xu, xv, xuu, xuv, xvv)
        start = sum(len(p) for p in pts)
        pts.append(x.reshape(-1, 3))
        nrm.append(nn.reshape(-1, 3))
        gk.append(K.ravel())
        hk.append(H.ravel())
        tris.append(merge_grid(x, tl) + start)
        patch.append(np.repeat(ids, len(tl)))

    if len(quads):
        uv, tl = quad_grid(n)
        add(*quad_differential(surface.quad_patches[quads], uv), tl, quads)
    rst, tl = triangle_grid(n)
    for nets, ids in cubic:
        if len(nets):
            add(*differential(nets, rst, degree=3), tl, ids)
    layer = Layer("base", np.concatenate(pts), np.concatenate(nrm), np.concatenate(tris),
                  np.concatenate(patch), np.concatenate(gk), np.concatenate(hk))
    notes = [f"LINNOR: {Q} bicubic quads and {T} cubic triangles sampled on {n}x{n} grids, "
             "normals and curvature exact from the Bezier derivatives"]
    if surface.n_split:
        notes.append(f"{surface.n_split} facet(s) split into cubic pieces (G1 at inconsistent "
                     "points)")
    if n < min(want, 3):
        notes.append(f"subsampled: only {n} intervals per patch side (large model)")
    m = 9 if len(surface.edges) <= 6000 else 5
    ef = surface.edge_faces
    curves = [Curves(_curve_eval(surface.edge_cubics[ef[:, 1] >= 0], m), "edge")]
    border = np.nonzero(ef[:, 1] < 0)[0]
    if len(border):
        curves.append(Curves(_curve_eval(surface.edge_cubics[border], m), "border"))
    flagged = flagged_elements(surface)
    if len(flagged):
        fq = flagged[flagged < Q]
        ft = flagged[flagged >= Q] - Q
        fe = np.concatenate([surface.quad_edges[fq].ravel(), surface.tri_edges[ft].ravel()])
        curves.append(Curves(_curve_eval(surface.edge_cubics[fe], m), "flagged"))
        notes.append(f"{len(flagged)} flagged patch(es) (fold or cusp) outlined in red")
    pts_in = np.asarray(mesh.vertices if mesh is not None else surface.vertices, dtype=float)
    if len(pts_in) > MAX_POINTS:
        pts_in = pts_in[:: int(np.ceil(len(pts_in) / MAX_POINTS))]
    return Scene(title=title, base=layer, curves=curves, points=pts_in, flagged=flagged,
                 notes=notes, adjacent=ef[ef[:, 1] >= 0].astype(np.int64),
                 size=surface.bbox_diagonal())


def _side_normals(surface, samples: int):
    """Normals on both facets of every shared edge at the same points."""
    from ..linnor.checks import side_points_normals

    ef, es = surface.edge_faces, surface.edge_sides
    e = np.nonzero(ef[:, 1] >= 0)[0]
    tau = (np.arange(samples) + 0.5) / samples
    Q = surface.n_quads
    sides = []
    for c in range(2):
        el, sd = ef[e, c], es[e, c]
        fwd = np.empty(len(el), dtype=bool)
        q = el < Q
        fwd[q] = surface.quad_forward[el[q], sd[q]]
        fwd[~q] = surface.tri_forward[el[~q] - Q, sd[~q]]
        sides.append(side_points_normals(surface, el, sd, ~fwd, tau)[1])
    return ef[e, 0], ef[e, 1], sides[0], sides[1]


def element_g1_angles_linnor(surface, samples: int = 9) -> np.ndarray:
    """(Q+T,) largest normal angle across the edges of each patch (lnsurf_cad.linnor's
    ``edge_g1``, the samples of ``measure_linnor``)."""
    from ..linnor import edge_g1

    e, ang, _gap = edge_g1(surface, samples_per_edge=samples)
    worst = np.zeros(n_elements(surface))
    ef = surface.edge_faces
    np.maximum.at(worst, ef[e, 0], ang)
    np.maximum.at(worst, ef[e, 1], ang)
    return worst


def stripe_discontinuity_linnor(surface, view: View, stripes: int = 24,
                                mode: str = "reflection", samples: int = 9):
    """As :func:`.ln_source.stripe_discontinuity`, for a LINNOR surface."""
    worst = np.zeros(n_elements(surface))
    ta, tb, na, nb = _side_normals(surface, samples)
    if len(ta):
        j = phase_jump(stripe_phase(na, view, stripes, mode),
                       stripe_phase(nb, view, stripes, mode)).max(axis=1)
        np.maximum.at(worst, ta, j)
        np.maximum.at(worst, tb, j)
    return float(worst.max()) if len(worst) else 0.0, worst
