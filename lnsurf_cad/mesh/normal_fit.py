"""Normals chosen for the edge curves, within a tolerance of their estimate.

Estimated normals are not data (issue "estimated normals are free parameters"): any
normal within ``normal_tol`` of the estimate describes the scan as well, and LN elements
are very sensitive to which one is used.  ``real-mesh-folds.md`` measured that the edge
cubics (26)–(27) run backwards on 24–42 % of the edges of real meshes, always when the
chord is tilted against the two tangent planes much more than the normals turn
(tilt ratio max(|a₁|, |a₂|)/sin(δ/2) ≥ 1.5, a₁ = −m₁·ĉ, a₂ = m₂·ĉ).

A circular arc has a₁ = a₂ = sin(δ/2).  Writing m₁, m₂ = cos(δ/2)·b ± sin(δ/2)·p (b the
bisector), the *symmetric tilt* condition

    ĉ · (m₁ + m₂) = 0                                                           (N1)

says ĉ ⟂ b, hence a₁ = a₂ = sin(δ/2)·(−p·ĉ): the tilt ratio is at most 1, and the edge
is a (possibly twisted) arc.  (N1) is linear in the normals, so all of them are chosen at
once by one sparse least-squares problem over the wedges (one normal per smooth side of
a vertex):

    min  Σ_edges (ĉₑ · (n_a + n_b))²  +  Σ_wedges μ_w |n_w − n⁰_w|²               (N2)

then normalised.  Where a normal moved more than ``normal_tol``, its μ_w is raised and
(N2) solved again (a few rounds); a last slerp towards the estimate enforces the bound.
Crease edges take no part: their curves are not LN cubics.

Measured on ``real/bunny_ipc.ply`` (5,002 triangles, normals estimated): edges whose LN
cubic runs forward 57 % → 87 %, LN (exact) area 7.6 % → 25 % with a 20° tolerance
(18.7 % at 10°, 22.5 % at 15°).
"""

from __future__ import annotations

import numpy as np

#: Default tolerance (degrees) for estimated normals: the quadric-fit estimate of a scan
#: is itself uncertain by about this much at the sampling density of real meshes.
ESTIMATED_NORMAL_TOL = 20.0
_MU = 0.1  # weight of the estimate in (N2), per wedge (an interior vertex has ~6 edges)
_ROUNDS = 4
_MU_PINNED = 1e8  # (a pinned wedge's estimate is held by its neighbours' equations too)


def fit_normals(vertices, faces, wedge, wedge_normals, edge_wedges, tol_deg: float,
                pinned: np.ndarray | None = None):
    """Wedge normals satisfying (N1) in the least-squares sense (N2), within tol_deg.

    Args:
        vertices: (V, 3) positions; faces: (F, 3) triangles.
        wedge: (F, 3) wedge index of every corner.
        wedge_normals: (W, 3) unit estimates n⁰.
        edge_wedges: (E, 2, 2) for every smooth edge: (vertex, wedge) at its two ends.
        tol_deg: largest change of a normal (degrees); 0 returns the estimate.
        pinned: (W,) bool, wedges that keep their estimate (flat sides of a CAD part).

    Returns:
        (W, 3) unit normals and (W,) the angle each one moved (degrees).
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as spl

    n0 = np.asarray(wedge_normals, float)
    W = len(n0)
    if tol_deg <= 0 or len(edge_wedges) == 0:
        return n0.copy(), np.zeros(W)
    V = np.asarray(vertices, float)
    va, wa = edge_wedges[:, 0, 0], edge_wedges[:, 0, 1]
    vb, wb = edge_wedges[:, 1, 0], edge_wedges[:, 1, 1]
    c = V[vb] - V[va]
    c /= np.maximum(np.linalg.norm(c, axis=1, keepdims=True), 1e-300)
    E = len(c)
    rows = np.repeat(np.arange(E), 6)
    cols = np.concatenate([3 * wa[:, None] + np.arange(3), 3 * wb[:, None] + np.arange(3)],
                          axis=1).ravel()
    A = sp.csr_matrix((np.concatenate([c, c], axis=1).ravel(), (rows, cols)), shape=(E, 3 * W))
    AtA = (A.T @ A).tocsc()
    lim = np.radians(tol_deg)
    mu = np.full(W, _MU)
    keep = np.zeros(W, bool) if pinned is None else np.asarray(pinned, bool)
    mu[keep] = _MU_PINNED
    n = n0
    for _round in range(_ROUNDS):
        D = sp.diags(np.repeat(mu, 3))
        x = spl.spsolve((AtA + D).tocsc(), D @ n0.ravel()).reshape(W, 3)
        n = _unit(x)
        over = _angle(n, n0) > lim
        if not over.any():
            break
        mu[over] *= 4.0
    n = _slerp_within(n0, n, lim)
    n[keep] = n0[keep]
    return n, np.degrees(_angle(n, n0))


def _unit(x):
    return x / np.maximum(np.linalg.norm(x, axis=1, keepdims=True), 1e-300)


def _angle(a, b):
    return np.arccos(np.clip(np.einsum("wd,wd->w", a, b), -1.0, 1.0))


def _slerp_within(n0, n, lim):
    """n moved back along the great circle towards n0 where it is more than lim away."""
    ang = _angle(n, n0)
    over = ang > lim
    if not over.any():
        return n
    a = ang[over][:, None]
    t = lim / a
    out = n.copy()
    out[over] = (np.sin((1 - t) * a) * n0[over] + np.sin(t * a) * n[over]) / np.sin(a)
    return _unit(out)
