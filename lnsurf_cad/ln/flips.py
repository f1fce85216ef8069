"""Edge flips that keep every vertex and normal: Delaunay flips inside planar regions, and
the flips that remove caps in smooth regions (:func:`cap_flips`).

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



#: a cap: a triangle with an angle above this (degrees), its apex almost on its long edge
CAP_ANGLE = 150.0
#: corner normals of the two faces of a flipped edge all within this angle (degrees)
CAP_SMOOTH_ANGLE = 10.0
#: the new faces must face their corner normals within this angle (degrees)
CAP_FACING_ANGLE = 60.0


def _min_angles(vertices, faces):
    """(F,) smallest corner angle of every triangle."""
    p = vertices[faces]
    return np.stack([_angle_at(p[:, k], p[:, (k + 1) % 3], p[:, (k + 2) % 3])
                     for k in range(3)]).min(axis=0)


def cap_flips(vertices: np.ndarray, faces: np.ndarray, corner_normals: np.ndarray,
              wedge: np.ndarray, carried: tuple = ()):
    """Flip the long edge of caps where the surface is smooth.

    OCCT's BRepMesh leaves caps (a corner of 170-180°, areas down to 1e-5 × the median)
    around the collapsed corners of CAD faces (``shell1.brep``).  The boundary curves of
    such a triangle bulge across its apex and every G¹ patch over it folds.  Where the
    edge is not a crease and the corner normals of both faces are within
    CAP_SMOOTH_ANGLE, the data say the surface is smooth there, and the other diagonal of
    the two faces describes it as well: the edge is flipped when the cap's big angle and
    the one facing it sum to more than 180° (Lawson's criterion, in 3D), the smallest
    angle of the two faces grows, and both new faces face their corner normals.  Every
    vertex keeps its position and normals.

    Args:
        vertices (V, 3); faces (F, 3); corner_normals (F, 3, 3) unit; wedge (F, 3).
        carried: further (F, 3, ...) per-corner arrays to keep with their corners.

    Returns:
        (faces, corner normals, carried arrays, number of flips).
    """
    from ..mesh import mesh_edges

    faces, cn, wedge = faces.copy(), corner_normals.copy(), wedge.copy()
    carried = [np.array(c) for c in carried]
    cap = np.radians(CAP_ANGLE)
    smooth = np.cos(np.radians(CAP_SMOOTH_ANGLE))
    facing = np.cos(np.radians(CAP_FACING_ANGLE))
    total = 0
    for _ in range(MAX_ROUNDS):
        edges, face_edges, _forward, _counts = mesh_edges(faces)
        E = len(edges)
        order = np.argsort(face_edges.ravel(), kind="stable")
        cnt = np.bincount(face_edges.ravel(), minlength=E)
        start = np.cumsum(cnt) - cnt
        e2 = np.nonzero(cnt == 2)[0]
        c1, c2 = order[start[e2]], order[start[e2] + 1]
        f1, k1, f2, k2 = c1 // 3, c1 % 3, c2 // 3, c2 % 3
        a1, b1 = (k1 + 1) % 3, (k1 + 2) % 3
        va, vb = faces[f1, a1], faces[f1, b1]
        ka2 = np.argmax(faces[f2] == va[:, None], axis=1)
        kb2 = np.argmax(faces[f2] == vb[:, None], axis=1)
        ok = (wedge[f1, a1] == wedge[f2, ka2]) & (wedge[f1, b1] == wedge[f2, kb2])
        p, q = faces[f1, k1], faces[f2, k2]
        P, Q, A, B = vertices[p], vertices[q], vertices[va], vertices[vb]
        alpha, beta = _angle_at(P, A, B), _angle_at(Q, B, A)
        ok &= (np.maximum(alpha, beta) > cap) & (alpha + beta > np.pi + 1e-9) & (p != q)
        ns = np.stack([cn[f1, k1], cn[f1, a1], cn[f1, b1], cn[f2, k2]], axis=1)
        ok &= np.einsum("eid,ejd->eij", ns, ns).min(axis=(1, 2)) > smooth
        cand = np.nonzero(ok)[0]
        if len(cand) == 0:
            break
        new = np.stack([np.stack([p, va, q], axis=1), np.stack([q, vb, p], axis=1)], axis=1)[cand]
        new_cn = np.stack([np.stack([ns[:, 0], ns[:, 1], ns[:, 3]], axis=1),
                           np.stack([ns[:, 3], ns[:, 2], ns[:, 0]], axis=1)], axis=1)[cand]
        fn = np.cross(vertices[new[..., 1]] - vertices[new[..., 0]],
                      vertices[new[..., 2]] - vertices[new[..., 0]])
        fn /= np.maximum(np.linalg.norm(fn, axis=-1, keepdims=True), 1e-300)
        faces_ok = (np.einsum("efd,efkd->efk", fn, new_cn).min(axis=(1, 2)) > facing)
        old_min = np.minimum(_min_angles(vertices, faces[f1[cand]]),
                             _min_angles(vertices, faces[f2[cand]]))
        new_min = np.minimum(_min_angles(vertices, new[:, 0]), _min_angles(vertices, new[:, 1]))
        key = set(map(tuple, np.sort(edges, axis=1).tolist()))
        fresh = np.array([tuple(x) not in key for x in
                          np.sort(np.stack([p[cand], q[cand]], axis=1), axis=1).tolist()], bool)
        cand = cand[faces_ok & (new_min > old_min) & fresh]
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
        # new faces (p, a, q) and (q, b, p), with the orientation of g1 = (p, a, b)
        src = [((g1, k1[c]), (g1, a1[c]), (g2, k2[c])), ((g2, k2[c]), (g1, b1[c]), (g1, k1[c]))]
        for arr in [faces, cn, wedge] + carried:
            rows = [np.stack([arr[g, k] for g, k in side], axis=1) for side in src]
            arr[g1], arr[g2] = rows
        total += len(c)
    return faces, cn, tuple(carried), total
