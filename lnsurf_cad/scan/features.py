"""Creases of a scan kept through a conversion: C⁰ curves, each side G¹ to its own normals.

The reference (:mod:`.reference`) is smooth, and quadric-error decimation chamfers a
noisy sharp edge: a noisy scan of a capped cylinder (126k triangles) gave no regular
surface at all, its rims smoothed over by folded fallback elements, and the coarse
mesh's own dihedral angles do not find the rims again (chamfer and sliver triangles).
So the creases the cleaning found on the scan (dihedral angles above the crease angle,
or split normals: :func:`lnsurf_cad.clean_mesh`) are carried through:

1. **Decimation cut along the creases.**  Every wedge of the scan (the corners of one
   vertex on one smooth side) becomes a vertex of its own (:func:`cut_along_creases`),
   so the scan falls apart along its crease edges into smooth pieces; the pieces are
   decimated with their borders kept (``fast_simplification``, ``preserve_border``), and
   the copies of a crease vertex, left at the same position, are merged again
   (:func:`merge_copies`).  The crease vertices are therefore scan
   vertices on the crease, and every coarse edge along a crease is a chord of it.  (The
   borders of the scan's holes are kept as well.)
2. **One normal per side.**  At a crease vertex every face corner gets the normal of its
   own side: a plane fitted to the scan vertices near it whose normals are within
   SIDE_ANGLE of the reference normal at the face's centre (``SmoothReference.project``
   with ``hint``; a plane, because a quadric fitted to one side only extrapolates badly:
   measured on the cylinder, median error 24° with quadrics, 0.5° with planes).
3. **Refinement along creases.**  A crease edge (a C⁰ edge of the surface) is split at
   the scan's crease vertex nearest to its midpoint, which becomes a crease vertex too.

:func:`lnsurf_cad.clean_mesh` then finds the creases from the corner normals (different
normals on the two sides) and the LN build gives each side its own curve along m_A × m_B.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..mesh.clean import corner_wedges
from ..mesh.topology import edge_face_table, mesh_edges


@dataclass(frozen=True)
class ScanCreases:
    """The crease structure of a cleaned scan.

    Attributes:
        wedge: (F, 3) wedge of every corner of the scan; n_wedges: their number.
        points: (C, 3) the scan's crease vertices (several wedges); tree: their k-d tree
            (None without creases).
    """

    wedge: np.ndarray
    n_wedges: int
    points: np.ndarray
    tree: cKDTree | None

    @classmethod
    def of(cls, scan) -> ScanCreases:
        F = np.asarray(scan.faces, np.int64)
        cn = _long_creases_only(scan, F)
        wedge, n = corner_wedges(F, cn)
        w_vertex = np.zeros(n, np.int64)
        w_vertex[wedge.ravel()] = F.ravel()
        several = np.bincount(w_vertex, minlength=len(scan.vertices)) > 1
        P = np.asarray(scan.vertices, float)[several]
        return cls(wedge, n, P, cKDTree(P) if len(P) else None)

    @property
    def any(self) -> bool:
        return self.tree is not None


#: crease chains of the scan shorter than this (edges) are not carried: on the bunnies
#: the dihedral angles above the crease angle are scattered short runs at the ears and
#: the base (bunny_ipc: 21 edges), and enforcing them as C⁰ curves made a quarter of
#: the elements fold
MIN_CHAIN = 12


def _long_creases_only(scan, F) -> np.ndarray:
    """The scan's corner normals with its short crease chains smoothed away (every corner
    of their vertices the mean normal)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from ..mesh.clean import crease_edge_mask

    cn = np.asarray(scan.face_corner_normals(), float).copy()
    wedge, _n = corner_wedges(F, cn)
    crease = crease_edge_mask(F, wedge)
    if not crease.any():
        return cn
    ends = mesh_edges(F)[0][crease]
    nv = len(scan.vertices)
    g = coo_matrix((np.ones(len(ends)), (ends[:, 0], ends[:, 1])), shape=(nv, nv))
    _, label = connected_components(g, directed=False)
    chain = label[ends[:, 0]]
    long_edge = np.bincount(chain, minlength=label.max() + 1)[chain] >= MIN_CHAIN
    short = np.zeros(nv, bool)
    short[ends[~long_edge].ravel()] = True
    short[ends[long_edge].ravel()] = False  # (a vertex of a long chain stays a crease)
    if short.any():
        mean = mean_vertex_normals(scan)
        at = short[F]
        cn[at] = mean[F[at]]
    return cn


def mean_vertex_normals(scan) -> np.ndarray:
    """(V, 3) one unit normal per vertex of a cleaned mesh: the mean of its corner normals
    at creases, its own normal elsewhere."""
    N = np.asarray(scan.normals, dtype=float)
    cn = getattr(scan, "corner_normals", None)
    if cn is None:
        return N
    acc = np.zeros_like(N)
    np.add.at(acc, np.asarray(scan.faces).ravel(), np.asarray(cn, float).reshape(-1, 3))
    n = np.linalg.norm(acc, axis=1, keepdims=True)
    return np.where(n > 0, acc / np.where(n > 0, n, 1.0), N)


def cut_along_creases(scan, creases: ScanCreases):
    """The scan with one point per wedge (step 1): (points (W, 3), faces (F, 3)), the
    smooth pieces meeting along the creases only at coincident points."""
    F = np.asarray(scan.faces, np.int64)
    w_vertex = np.zeros(creases.n_wedges, np.int64)
    w_vertex[creases.wedge.ravel()] = F.ravel()
    return np.asarray(scan.vertices, float)[w_vertex], creases.wedge


def merge_copies(V, F):
    """Points at the same position merged (step 1, after the decimation), unused points
    dropped: (points, faces)."""
    F = np.asarray(F, np.int64)
    used = np.unique(F)
    P, inv = np.unique(np.asarray(V, float)[used], axis=0, return_inverse=True)
    remap = np.full(len(V), -1, np.int64)
    remap[used] = inv.ravel()
    return P, remap[F]


def side_corner_normals(reference, X, F, N, crease, neighbours: int) -> np.ndarray:
    """(T, 3, 3) corner normals: N at smooth vertices, at crease vertices the normal of
    the corner's own side (step 2)."""
    X = np.asarray(X, float)
    F = np.asarray(F, np.int64)
    CN = np.asarray(N, float)[F].copy()
    at = np.asarray(crease, bool)[F]
    if not at.any():
        return CN
    faces = np.flatnonzero(at.any(axis=1))
    _, centre_normal = reference.project(X[F[faces]].mean(axis=1), neighbours=neighbours)
    hint = np.zeros((len(F), 3))
    hint[faces] = centre_normal
    f, k = np.nonzero(at)
    _, side = reference.project(X[F[f, k]], neighbours=neighbours, hint=hint[f])
    CN[f, k] = side
    return CN


def crease_midpoints(creases: ScanCreases, V, ends, is_crease_edge) -> np.ndarray:
    """Points for splitting edges (step 3): the chord midpoints, except on crease edges,
    which are split at the scan's crease vertex nearest to the midpoint (when it lies
    well inside the edge).

    Args:
        V: (n, 3) points; ends: (m, 2) the edges to split; is_crease_edge: (m,) bool.

    Returns:
        (m, 3) points.
    """
    A, B = V[ends[:, 0]], V[ends[:, 1]]
    mid = 0.5 * (A + B)
    if not np.any(is_crease_edge) or not creases.any:
        return mid
    sel = np.flatnonzero(is_crease_edge)
    _, j = creases.tree.query(mid[sel])
    P = creases.points[j]
    L = np.linalg.norm(B[sel] - A[sel], axis=1)
    inside = ((np.linalg.norm(P - A[sel], axis=1) > 0.25 * L)
              & (np.linalg.norm(P - B[sel], axis=1) > 0.25 * L)
              & (np.linalg.norm(P - mid[sel], axis=1) < 0.5 * L))
    mid[sel[inside]] = P[inside]
    return mid


#: faces whose corner normals lie within this angle (degrees) of their region's plane
#: are flattened onto it
FLAT_ANGLE = 1.0
#: ... if the region's vertices lie within this fraction of the tolerance of the plane
FLAT_TOL = 0.5


def flatten_planes(X, F, CN, tol: float, crease=None):
    """Planar parts of the coarse mesh made exactly planar (step 4).

    A scanned plane (the cap of a cylinder, the face of a block) comes out of the
    reference with normals that differ by noise, and its LN or fallback elements fold
    (23 of the 30 folded elements of the cylinder's first round were on its caps).
    Connected faces whose corner normals lie within FLAT_ANGLE of a plane fitted to
    their vertices (and that face its side), all of them within FLAT_TOL × tol of it,
    with the faces next to them that lie on it (:func:`_grow_plane`), are moved onto that
    plane with its normal, so that the build writes them as trimmed plane faces (exact).
    A vertex on the region's border takes the plane's normal in its other faces too
    where theirs is within FLAT_ANGLE of it (a tangent blend) or where it is not a
    crease vertex (``crease``: a second normal there would be a crease vertex without
    crease edges, and on a cylinder scan such a rim element folded in every round), and
    keeps them at a crease.

    Returns:
        (points, corner normals).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    X = np.asarray(X, float).copy()
    F = np.asarray(F, np.int64)
    CN = np.asarray(CN, float).copy()
    fn = np.cross(X[F[:, 1]] - X[F[:, 0]], X[F[:, 2]] - X[F[:, 0]])
    fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
    cos_flat = np.cos(np.radians(FLAT_ANGLE))
    # (the corner normals decide: a sliver's own normal is noise)
    mean = CN.sum(axis=1)
    mean /= np.maximum(np.linalg.norm(mean, axis=1, keepdims=True), 1e-300)
    flat = (np.einsum("fkd,fd->fk", CN, mean) >= cos_flat).all(axis=1) & (
        np.einsum("fd,fd->f", fn, mean) > 0)
    # flat faces joined across edges where their normals agree
    f1, f2 = edge_face_table(mesh_edges(F)[1]).T
    two = (f2 >= 0) & flat[f1] & flat[np.maximum(f2, 0)]
    f1, f2 = f1[two], f2[two]
    ok = np.einsum("ij,ij->i", mean[f1], mean[f2]) >= cos_flat
    g = coo_matrix((np.ones(ok.sum()), (f1[ok], f2[ok])), shape=(len(F),) * 2)
    _, label = connected_components(g, directed=False)
    label = np.where(flat, label, -1)
    for r in np.unique(label[label >= 0]):
        faces = np.flatnonzero(label == r)
        if len(faces) < 2:
            continue
        verts = np.unique(F[faces])
        c = X[verts].mean(axis=0)
        n = np.linalg.svd(X[verts] - c)[2][2]
        n = n if n @ mean[faces].sum(axis=0) > 0 else -n
        h = (X[verts] - c) @ n
        if (np.abs(h).max() > FLAT_TOL * tol
                or (np.einsum("fkd,d->fk", CN[faces], n) < cos_flat).any()):
            continue
        faces = _grow_plane(X, F, CN, fn, faces, c, n, tol, label)
        verts = np.unique(F[faces])
        h = (X[verts] - c) @ n
        X[verts] -= h[:, None] * n
        CN[faces] = n
        at = np.isin(F, verts)
        blend = at & (np.einsum("fkd,d->fk", CN, n) >= cos_flat)
        if crease is not None:  # a border vertex off the creases: one normal, the plane's
            blend |= at & ~np.asarray(crease, bool)[F]
        CN[blend] = n
    return X, CN


#: faces next to a planar region join it if they lie on its plane (FLAT_TOL) and their
#: corner normals are within this angle (degrees) of its normal: at a crease the
#: one-sided normal fits are a few degrees off (3-6° on the cylinder's rims), and a
#: thin flat element there with those normals folded in every round
GROW_ANGLE = 10.0


def _grow_plane(X, F, CN, fn, faces, c, n, tol, label, passes: int = 4) -> np.ndarray:
    """The region's faces with the faces next to it that lie on its plane."""
    cos_grow = np.cos(np.radians(GROW_ANGLE))
    on_plane = np.abs((X - c) @ n) <= FLAT_TOL * tol
    fits = (on_plane[F].all(axis=1) & (fn @ n > 0)
            & (np.einsum("fkd,d->fk", CN, n) >= cos_grow).all(axis=1) & (label < 0))
    inside = np.zeros(len(F), bool)
    inside[faces] = True
    for _ in range(passes):
        touched = np.zeros(len(X), int)
        np.add.at(touched, np.unique(F[inside]), 1)
        near = (touched[F] > 0).sum(axis=1) >= 2  # shares an edge's two ends
        new = near & fits & ~inside
        if not new.any():
            break
        inside |= new
    return np.flatnonzero(inside)
