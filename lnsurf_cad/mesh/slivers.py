"""Fold-over slivers: faces that stand edge-on to the surface, removed by edge flips.

A scan's nearly collinear triangle whose apex fell on the wrong side of its long edge is
reversed against its neighbours; every G¹ element over it folds, and its reversed normal
spoils the normals estimated at its three vertices (measured on ``bunny.ply``: a face of
7 % of the median area, 142-168° from its neighbours; the estimates at its corners ended
84° from five faces).  Flipping one of its edges removes it without moving a vertex.
"""

from __future__ import annotations

import numpy as np

#: folded: a face whose normal is farther than this (degrees) from at least two of its
#: edge neighbours' normals
FOLD_ANGLE = 120.0

#: a face whose corner normals are all farther than this (degrees) from its own normal
#: stands edge-on to the surface: a fold-over sliver (a scan's nearly collinear triangle
#: whose apex fell on the wrong side of its long edge); no regular patch turns that far
SLIVER_ANGLE = 75.0


def _face_unit_normals(vertices, faces):
    n = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]],
                 vertices[faces[:, 2]] - vertices[faces[:, 0]])
    return n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-300)


def _worst_cos(vertices, tri, normals):
    """Smallest cosine between the normal of each triangle (k, 3) and its corner normals
    (k, 3, 3)."""
    fn = _face_unit_normals(vertices, tri)
    return np.einsum("kd,kcd->kc", fn, normals).min(axis=1)


def sliver_flips(vertices: np.ndarray, faces: np.ndarray, corner_normals: np.ndarray,
                 wedge: np.ndarray, carried: tuple = ()):
    """Flip an edge of every fold-over sliver so that both new faces face their normals.

    A face whose three corner normals are all more than SLIVER_ANGLE from its own normal
    (measured on ``bunny.ply``: a triangle of 7 % of the median area, 142-168° from its
    neighbours, 84° from its vertex normals) folds every G¹ element over it.  Of its edges
    shared with one neighbour and not a crease, the flip is taken that makes the worse of
    the two new faces face its corner normals best, if that is within SLIVER_ANGLE; the
    vertices, their normals and every other face stay as they are.

    Args:
        vertices (V, 3); faces (F, 3); corner_normals (F, 3, 3) unit; wedge (F, 3) wedge of
            every corner (an edge whose ends are in different wedges is a crease: kept).
        carried: further (F, 3, ...) per-corner arrays to keep with their corners (e.g.
            the normal estimate).

    Returns:
        (faces, corner normals, carried arrays, number of flips).
    """
    lim = np.cos(np.radians(SLIVER_ANGLE))

    def slivers(faces, cn):
        fn = _face_unit_normals(vertices, faces)
        return np.nonzero(np.einsum("kd,kcd->kc", fn, cn).max(axis=1) < lim)[0]

    def facing(new, nrm, _old):
        score = float(_worst_cos(vertices, new, nrm).min())
        return score if score > lim else None

    return flip_edges(vertices, faces, corner_normals, wedge, carried, slivers, facing)


def corner_angles(vertices: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(k, 3) corner angles (radians) of the triangles (k, 3), at corners 0, 1, 2."""
    p = vertices[tri]
    a = p[:, [1, 2, 0]] - p
    b = p[:, [2, 0, 1]] - p
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.einsum("kcd,kcd->kc", a, b))


def smallest_angles(vertices: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(k,) smallest corner angle (radians) of each triangle (k, 3)."""
    return corner_angles(vertices, tri).min(axis=1)


def fatter_flips(vertices: np.ndarray, faces: np.ndarray, corner_normals: np.ndarray,
                 wedge: np.ndarray, carried: tuple = (), targets: np.ndarray | None = None):
    """One flip per face of ``targets``: the edge whose flip makes the smallest angle of
    the two faces grow most, where both new faces face their corner normals (within
    SLIVER_ANGLE) and the edge is no crease.  Needles and caps (a corner near 0° or 180°)
    fold every G¹ element over them when their curved edges cross; the flip removes the
    shape, not the data (vertices and normals kept).  Same arguments and result as
    :func:`sliver_flips`; one round."""
    lim = np.cos(np.radians(SLIVER_ANGLE))
    todo = [np.asarray(targets, np.int64)]

    def once(_faces, _cn):
        return todo.pop() if todo else np.zeros(0, np.int64)

    def fatter(new, nrm, old):
        if _worst_cos(vertices, new, nrm).min() < lim:
            return None
        grown = float(smallest_angles(vertices, new).min())
        return grown if grown > smallest_angles(vertices, old).min() else None

    return flip_edges(vertices, faces, corner_normals, wedge, carried, once, fatter)


def flip_edges(vertices, faces, corner_normals, wedge, carried, targets_of, score_of,
               rounds: int = 10):
    """Rounds of edge flips: ``targets_of(faces, corner normals)`` names the faces to
    mend, ``score_of(new faces (2, 3), their corner normals (2, 3, 3), old faces (2, 3))``
    rates a flip (None: not allowed); per face the best-rated flip of an edge shared with
    one neighbour, not a crease, whose new edge does not exist yet, is made (each face
    flipped once per round).  Returns (faces, corner normals, carried, flips)."""
    from .topology import mesh_edges

    faces, cn, wedge = faces.copy(), corner_normals.copy(), wedge.copy()
    carried = [np.array(c) for c in carried]
    total = 0
    for _ in range(rounds):
        bad = targets_of(faces, cn)
        if len(bad) == 0:
            break
        edges, face_edges, _fw, _c = mesh_edges(faces)
        owners: dict[int, list] = {}
        for f, row in enumerate(face_edges.tolist()):
            for k, e in enumerate(row):
                owners.setdefault(e, []).append((f, k))  # edge k is opposite corner k
        used = np.zeros(len(faces), bool)
        existing = {tuple(sorted(e)) for e in edges.tolist()}
        done = 0
        for f1 in bad.tolist():
            best = None
            for e in face_edges[f1].tolist():
                own = owners.get(e, [])
                if len(own) != 2:
                    continue
                (g1, k1), (g2, k2) = own if own[0][0] == f1 else own[::-1]
                if used[g1] or used[g2]:
                    continue
                a1, b1 = (k1 + 1) % 3, (k1 + 2) % 3
                p, a, b = faces[g1, k1], faces[g1, a1], faces[g1, b1]
                ka2 = int(np.argmax(faces[g2] == a))
                kb2 = int(np.argmax(faces[g2] == b))
                if wedge[g1, a1] != wedge[g2, ka2] or wedge[g1, b1] != wedge[g2, kb2]:
                    continue  # a crease
                q = faces[g2, k2]
                if tuple(sorted((int(p), int(q)))) in existing:
                    continue
                new = np.array([[p, a, q], [q, b, p]])
                nrm = np.stack([np.stack([cn[g1, k1], cn[g1, a1], cn[g2, k2]]),
                                np.stack([cn[g2, k2], cn[g1, b1], cn[g1, k1]])])
                score = score_of(new, nrm, faces[[g1, g2]])
                if score is not None and (best is None or score > best[0]):
                    best = (score, g1, g2, k1, a1, b1, k2, new)
            if best is None:
                continue
            _s, g1, g2, k1, a1, b1, k2, new = best
            corners = [[(g1, k1), (g1, a1), (g2, k2)], [(g2, k2), (g1, b1), (g1, k1)]]
            old = [faces, cn, wedge] + carried
            vals = [[np.stack([arr[g, k] for g, k in row]) for row in corners] for arr in old]
            for arr, (r1, r2) in zip(old, vals, strict=True):
                arr[g1], arr[g2] = r1, r2
            used[g1] = used[g2] = True
            existing.add(tuple(sorted((int(new[0, 0]), int(new[0, 2])))))
            done += 1
        if done == 0:
            break
        total += done
    return faces, cn, tuple(carried), total


#: a face with a corner wider than this (degrees) is a cap: its three points are nearly
#: collinear, so its normal is set by the apex's tiny offset from the long edge (BRepMesh
#: leaves such caps along the nearly straight borders of CAD faces)
CAP_ANGLE = 170.0


def cap_faces(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) bool: faces with a corner wider than CAP_ANGLE (their normal is unreliable)."""
    return corner_angles(vertices, faces).max(axis=1) > np.radians(CAP_ANGLE)


def fold_over_faces(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) bool: faces reversed against at least two of their edge neighbours (normals
    more than FOLD_ANGLE apart) or against their only one."""
    from .topology import mesh_edges

    fn = _face_unit_normals(vertices, faces)
    _edges, face_edges, _fw, counts = mesh_edges(faces)
    order = np.argsort(face_edges.ravel(), kind="stable")
    start = np.cumsum(counts) - counts
    e2 = np.nonzero(counts == 2)[0]
    c1, c2 = order[start[e2]] // 3, order[start[e2] + 1] // 3
    opposite = np.einsum("ed,ed->e", fn[c1], fn[c2]) < np.cos(np.radians(FOLD_ANGLE))
    n_rev = np.bincount(np.concatenate([c1[opposite], c2[opposite]]), minlength=len(faces))
    n_nb = np.bincount(np.concatenate([c1, c2]), minlength=len(faces))
    return (n_rev >= 2) | ((n_nb == 1) & (n_rev == 1))


def boundary_flaps(vertices: np.ndarray, faces: np.ndarray, rounds: int = 4,
                   candidates: np.ndarray | None = None) -> np.ndarray:
    """(F,) bool: fold-over faces on the mesh boundary that no edge flip can remove, and
    the ones they uncover (a few rounds).

    A scan's flap at a hole (measured on ``bunny.ply``: triangles of 0.15-0.3 × the median
    area with a boundary edge, 172° from both neighbours) has no second neighbour to flip
    with; its reversed normal pulls the estimated normals at its corners 85° off all their
    other faces, and every G¹ element there folds.  Removing it keeps the mesh manifold
    (only the boundary moves); its vertices stay where other faces use them.
    ``candidates`` (F,) bool: the only faces that may be removed (default all).
    """
    from .topology import mesh_edges

    drop = np.zeros(len(faces), bool)
    for _ in range(rounds):
        live = np.nonzero(~drop)[0]
        sub = faces[live]
        _edges, face_edges, _fw, counts = mesh_edges(sub)
        on_boundary = (counts[face_edges] == 1).any(axis=1)
        new = fold_over_faces(vertices, sub) & on_boundary
        if candidates is not None:
            new &= candidates[live]
        if not new.any():
            break
        drop[live[new]] = True
    return drop


def normals_without(vertices: np.ndarray, faces: np.ndarray, skip: np.ndarray) -> np.ndarray:
    """(V, 3) angle-weighted vertex normals from the faces not in ``skip`` (unit; a vertex
    with only skipped faces gets theirs)."""
    fn = _face_unit_normals(vertices, faces)
    angles = corner_angles(vertices, faces)
    acc = np.zeros((len(vertices), 3))
    acc_all = np.zeros_like(acc)
    for k in range(3):
        w = fn * angles[:, k, None]
        np.add.at(acc, faces[~skip, k], w[~skip])
        np.add.at(acc_all, faces[:, k], w)
    n = np.where((np.linalg.norm(acc, axis=1) > 0)[:, None], acc, acc_all)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
