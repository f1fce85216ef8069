"""Delaunay edge flips inside planar regions.

Tessellations of CAD parts (OCCT's BRepMesh among them) cover planar faces with slivers:
triangles with corners of 1° or less that join boundary nodes across the face.  Once
the boundary polygon is replaced by the curved crease and boundary curves, a sliver
whose apex is closer to a curved edge than that edge's bulge cannot be filled by any
regular patch.  Inside a planar region (every corner normal the same, vertices in one
plane) the triangulation can be changed without changing the surface: the flat patches
cover the same plane.  Lawson's flips (an edge is flipped when the two angles facing it
sum to more than 180° and its quad is convex) reach the constrained Delaunay
triangulation of the region, which maximises the smallest angle; creases and mesh
boundaries are the constraints.
"""

from __future__ import annotations

import numpy as np

FLAT_TOL = 1e-12  # sin of the angle between normals, and relative out-of-plane distance
MAX_ROUNDS = 200


def _angle_at(p, q, r):
    """Angle at p of triangles (p, q, r), batched."""
    a, b = q - p, r - p
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.einsum("...d,...d->...", a, b))


def delaunay_flips(vertices: np.ndarray, faces: np.ndarray, corner_normals: np.ndarray,
                   wedge: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Flip non-Delaunay edges between coplanar faces with one common normal.

    Args:
        vertices: (V, 3); faces: (F, 3); corner_normals: (F, 3, 3) unit; wedge: (F, 3)
            wedge of every corner (an edge between two faces is flippable only if the
            faces share wedges at both its ends, i.e. it is not a crease).

    Returns:
        new faces (F, 3), new corner normals (F, 3, 3) and the number of flips.
    """
    from ..mesh import mesh_edges

    faces = faces.copy()
    cn = corner_normals.copy()
    wedge = wedge.copy()
    n0 = cn[:, 0]
    flat_face = (np.linalg.norm(np.cross(n0, cn[:, 1]), axis=1) < FLAT_TOL) & (
        np.linalg.norm(np.cross(n0, cn[:, 2]), axis=1) < FLAT_TOL)
    size = float(np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0)))
    total = 0
    for _ in range(MAX_ROUNDS):
        edges, face_edges, forward, counts = mesh_edges(faces)
        E = len(edges)
        order = np.argsort(face_edges.ravel(), kind="stable")
        cnt = np.bincount(face_edges.ravel(), minlength=E)
        start = np.cumsum(cnt) - cnt
        e2 = np.nonzero(cnt == 2)[0]
        c1, c2 = order[start[e2]], order[start[e2] + 1]
        f1, k1, f2, k2 = c1 // 3, c1 % 3, c2 // 3, c2 % 3  # k: corner opposite the edge
        ok = flat_face[f1] & flat_face[f2]
        ok &= np.einsum("ed,ed->e", cn[f1, 0], cn[f2, 0]) > 0
        ok &= np.linalg.norm(np.cross(cn[f1, 0], cn[f2, 0]), axis=1) < FLAT_TOL
        # the edge's ends must be in one wedge on both faces (not a crease)
        a1, b1 = (k1 + 1) % 3, (k1 + 2) % 3  # the edge runs faces[f1, a1] -> faces[f1, b1]
        va, vb = faces[f1, a1], faces[f1, b1]
        ka2 = np.argmax(faces[f2] == va[:, None], axis=1)
        kb2 = np.argmax(faces[f2] == vb[:, None], axis=1)
        ok &= (wedge[f1, a1] == wedge[f2, ka2]) & (wedge[f1, b1] == wedge[f2, kb2])
        p, q = faces[f1, k1], faces[f2, k2]  # the two apexes
        P, Q, A, B = vertices[p], vertices[q], vertices[va], vertices[vb]
        off = np.abs(np.einsum("ed,ed->e", Q - P, cn[f1, 0])) <= FLAT_TOL * size
        ok &= off
        delaunay_bad = _angle_at(P, A, B) + _angle_at(Q, B, A) > np.pi + 1e-9
        # convex quad: the new diagonal p-q separates a and b, both new faces positive
        n = cn[f1, 0]
        s1 = np.einsum("ed,ed->e", np.cross(A - P, Q - P), n)  # new face (p, a, q)
        s2 = np.einsum("ed,ed->e", np.cross(Q - P, B - P), n)  # new face (p, q, b)
        lim = 1e-12 * size * size
        convex = (s1 > lim) & (s2 > lim)
        cand = np.nonzero(ok & delaunay_bad & convex)[0]
        if len(cand) == 0:
            break
        # the new edge p-q must not exist already
        key = set(map(tuple, np.sort(edges, axis=1).tolist()))
        new_pairs = np.sort(np.stack([p[cand], q[cand]], axis=1), axis=1)
        fresh = np.array([tuple(x) not in key for x in new_pairs.tolist()], dtype=bool)
        cand = cand[fresh]
        # independent set: no face flipped twice in a round
        used = np.zeros(len(faces), dtype=bool)
        keep = []
        for c in cand.tolist():
            if not used[f1[c]] and not used[f2[c]]:
                used[f1[c]] = used[f2[c]] = True
                keep.append(c)
        if not keep:
            break
        c = np.array(keep)
        g1, g2 = f1[c], f2[c]
        pp, qq, aa, bb = p[c], q[c], va[c], vb[c]
        # face g1 was (p, a, b) in its order: corners k1, a1, b1; new faces keep its
        # orientation: (p, a, q) and (q, b, p)
        wn_p, wn_q = wedge[g1, k1[c]], wedge[g2, k2[c]]
        wn_a, wn_b = wedge[g1, a1[c]], wedge[g1, b1[c]]
        nrm = cn[g1, 0].copy()
        faces[g1] = np.stack([pp, aa, qq], axis=1)
        faces[g2] = np.stack([qq, bb, pp], axis=1)
        wedge[g1] = np.stack([wn_p, wn_a, wn_q], axis=1)
        wedge[g2] = np.stack([wn_q, wn_b, wn_p], axis=1)
        cn[g1] = nrm[:, None]
        cn[g2] = nrm[:, None]
        total += len(c)
    return faces, cn, total
