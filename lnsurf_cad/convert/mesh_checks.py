"""Checks of a conversion mesh before the LN construction (the checks of validate_mesh,
reported per triangle so that the pipeline can refine or drop the faces concerned)."""

from __future__ import annotations

import numpy as np


def mesh_problems(V, F, N):
    """Faces of the mesh the LN construction cannot take (the checks of validate_mesh):
    zero-area triangles, normals against all adjacent triangles, and edges whose normals
    are parallel while the edge is not perpendicular to them (Lemma 5).  Returns
    (bad triangles mask, reasons per triangle)."""
    from ..mesh import AREA_TOL, PARALLEL_TOL, mesh_edges

    bad = np.zeros(len(F), bool)
    why = {}
    diag = float(np.linalg.norm(V.max(0) - V.min(0))) if len(V) else 1.0
    cr = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    area = 0.5 * np.linalg.norm(cr, axis=1)
    z = area <= AREA_TOL * diag * diag
    bad |= z
    for t in np.nonzero(z)[0]:
        why[int(t)] = "degenerate triangle"
    edges, face_edges, _, _ = mesh_edges(F)
    na, nb = N[edges[:, 0]], N[edges[:, 1]]
    d = V[edges[:, 1]] - V[edges[:, 0]]
    sin = np.linalg.norm(np.cross(na, nb), axis=1)
    # parallel normals need an edge perpendicular to them (Lemma 5); nearly parallel ones
    # (the data are flat to 1e-6 rad along the edge) make the boundary system singular
    perp = np.abs((d * na).sum(1)) <= PARALLEL_TOL * np.linalg.norm(d, axis=1)
    lem = ((sin < PARALLEL_TOL) & ~perp) | ((sin >= PARALLEL_TOL) & (sin < 1e-6))
    if lem.any():
        hit = np.isin(face_edges, np.nonzero(lem)[0]).any(axis=1)
        bad |= hit
        for t in np.nonzero(hit)[0]:
            why.setdefault(int(t), "an edge with parallel normals that is not perpendicular to "
                                   "them (flat data, no LN boundary curve)")
    fn = cr / np.maximum(np.linalg.norm(cr, axis=1, keepdims=True), 1e-300)
    dots = np.einsum("fkj,fj->fk", N[F], fn)
    ok = np.bincount(F.ravel(), weights=(dots >= 0).ravel(), minlength=len(V))
    used = np.bincount(F.ravel(), minlength=len(V)) > 0
    badv = used & (ok == 0)
    if badv.any():
        hit = badv[F].any(axis=1)
        bad |= hit
        for t in np.nonzero(hit)[0]:
            why.setdefault(int(t), "a normal more than 90° from all its triangles (mesh too "
                                   "coarse for the curvature)")
    return bad, why


def flattest_face(V, F, N, tf) -> int:
    from ..mesh import mesh_edges

    edges, face_edges, _, _ = mesh_edges(F)
    sin = np.linalg.norm(np.cross(N[edges[:, 0]], N[edges[:, 1]]), axis=1)
    e = int(np.argmin(sin))
    t = int(np.nonzero((face_edges == e).any(axis=1))[0][0])
    return int(tf[t])

