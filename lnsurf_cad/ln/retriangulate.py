"""Tangled patches of a tessellation, triangulated again with every vertex kept.

OCCT's BRepMesh leaves knots of bad triangles around the collapsed corners of CAD faces
(``shell1.brep``: fans of caps with corners of 179.8°, areas down to 1e-5 × the median,
and faces folded over their neighbours, all in a nearly flat piece of the surface).
Every G¹ patch over a face folded over its neighbours folds, the boundary curves of a cap
bulge across its apex, and no edge flip untangles a fan of nearly collinear vertices.
Where such a knot lies in a smooth piece of the surface (corner normals within
SMOOTH_ANGLE of their mean, no crease inside), the data say nothing about which
triangles connect the vertices: the knot and the faces around it are projected onto the
plane of the mean normal and triangulated again (Delaunay, inside their boundary loop),
with every vertex, its position and its normals kept.  A knot whose boundary is not a
simple polygon in that plane, or whose new triangulation is not a disk over the same
vertices, is left as it is.
"""

from __future__ import annotations

import numpy as np

#: a cap: a triangle with a corner above CAP_ANGLE (:func:`lnsurf_cad.mesh.slivers.cap_faces`)
#: the corner normals of a knot (with its ring of faces) are all within this angle
#: (degrees) of their mean
SMOOTH_ANGLE = 15.0
MAX_RINGS = 3  # rings of faces around the bad ones, at most


def knot_faces(vertices, faces) -> np.ndarray:
    """(F,) bool: faces folded over their neighbours, and caps."""
    from ..mesh.slivers import cap_faces, fold_over_faces

    return fold_over_faces(vertices, faces) | cap_faces(vertices, faces)


def retriangulate_knots(vertices: np.ndarray, faces: np.ndarray, corner_normals: np.ndarray,
                        wedge: np.ndarray, carried: tuple = ()):
    """Triangulate the knots of bad faces again where the surface is smooth.

    Args:
        vertices (V, 3); faces (F, 3); corner_normals (F, 3, 3) unit; wedge (F, 3) wedge of
            every corner (an edge whose ends are in different wedges is a crease).
        carried: further (F, 3, ...) per-corner arrays, kept with their vertex (a vertex
            has one value inside a knot, which has no crease).

    Returns:
        (faces, corner normals, carried arrays, number of knots, faces replaced); the
        number of faces stays the same.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from ..mesh import mesh_edges

    faces, cn, wedge = faces.copy(), corner_normals.copy(), wedge.copy()
    carried = [np.array(c) for c in carried]
    knots = replaced = 0
    for rings in range(1, MAX_RINGS + 1):  # a knot whose ring is tangled too: a wider one
        bad = knot_faces(vertices, faces)
        if not bad.any():
            break
        edges, face_edges, _fw, counts = mesh_edges(faces)
        ef = _edge_faces(face_edges, len(edges))
        smooth_edge = _smooth_edges(faces, face_edges, wedge, ef, len(edges))
        grow = bad.copy()
        for _ in range(rings):  # the faces around, across smooth edges
            e = face_edges[grow].ravel()
            e = e[smooth_edge[e]]
            nb = ef[e].ravel()
            grow[nb[nb >= 0]] = True
        # knots: the grown faces joined across smooth edges
        e_in = np.nonzero(smooth_edge & (ef[:, 1] >= 0))[0]
        e_in = e_in[grow[ef[e_in, 0]] & grow[ef[e_in, 1]]]
        F = len(faces)
        adj = coo_matrix((np.ones(len(e_in)), (ef[e_in, 0], ef[e_in, 1])), shape=(F, F))
        _n, label = connected_components(adj, directed=False)
        for lab in np.unique(label[bad & grow]):
            sel = np.nonzero((label == lab) & grow)[0]
            new = _knot(vertices, faces[sel], cn[sel], face_edges[sel], smooth_edge)
            if new is None:
                continue
            tri, pick = new  # pick: for each new corner, (face, corner) of the old one
            if not (knot_faces(vertices, tri).sum() < bad[sel].sum()):
                continue  # no better
            for arr in [faces, cn, wedge] + carried:
                arr[sel] = arr[sel][pick[..., 0], pick[..., 1]]
            knots += 1
            replaced += len(sel)
    return faces, cn, tuple(carried), knots, replaced


def _edge_faces(face_edges, n_edges):
    """(E, 2) the faces of every edge (-1: none)."""
    ef = np.full((n_edges, 2), -1)
    flat = face_edges.ravel()
    f = np.repeat(np.arange(len(face_edges)), 3)
    order = np.argsort(flat, kind="stable")
    flat, f = flat[order], f[order]
    first = np.ones(len(flat), bool)
    first[1:] = flat[1:] != flat[:-1]
    ef[flat[first], 0] = f[first]
    ef[flat[~first], 1] = f[~first]
    return ef


def _smooth_edges(faces, face_edges, wedge, ef, n_edges):
    """(E,) interior edges whose two faces share the wedges at both ends (not creases)."""
    ok = np.zeros(n_edges, bool)
    e2 = np.nonzero(ef[:, 1] >= 0)[0]
    f1, f2 = ef[e2, 0], ef[e2, 1]
    k1 = np.argmax(face_edges[f1] == e2[:, None], axis=1)  # edge k is opposite corner k
    va, vb = faces[f1, (k1 + 1) % 3], faces[f1, (k1 + 2) % 3]
    wa1, wb1 = wedge[f1, (k1 + 1) % 3], wedge[f1, (k1 + 2) % 3]
    wa2 = wedge[f2, np.argmax(faces[f2] == va[:, None], axis=1)]
    wb2 = wedge[f2, np.argmax(faces[f2] == vb[:, None], axis=1)]
    ok[e2] = (wa1 == wa2) & (wb1 == wb2)
    return ok


def _knot(vertices, kf, kcn, kfe, smooth_edge):
    """New triangles of one knot (faces kf (k, 3)), or None where it is left alone.

    Returns:
        ((k, 3) new faces, (k, 3, 2) the (face, corner) of the knot each new corner takes
        its values from).
    """
    if not smooth_edge[kfe].any():
        return None
    normals = kcn.reshape(-1, 3)
    mean = normals.sum(axis=0)
    mean /= np.linalg.norm(mean)
    if (normals @ mean).min() < np.cos(np.radians(SMOOTH_ANGLE)):
        return None
    # the boundary: edges of the knot used once inside it; one loop
    e, n_in = np.unique(kfe.ravel(), return_counts=True)
    inner = set(e[n_in == 2].tolist())
    if any(not smooth_edge[x] for x in inner):
        return None
    loop = _boundary_loop(kf)
    if loop is None:
        return None
    verts = np.unique(kf)
    if len(kf) != 2 * len(verts) - len(loop) - 2:  # a disk: T = 2 V_inner + V_loop - 2
        return None
    helper = np.array([1.0, 0, 0]) if abs(mean[0]) < 0.9 else np.array([0, 1.0, 0])
    u = np.cross(mean, helper)
    u /= np.linalg.norm(u)
    w = np.cross(mean, u)
    xy = np.stack([vertices[verts] @ u, vertices[verts] @ w], axis=1)
    pos = {int(v): i for i, v in enumerate(verts)}
    poly = xy[[pos[v] for v in loop]]
    if _signed_area(poly) <= 0 or _self_crossing(poly):
        return None
    tri = _delaunay_inside(xy, poly, [pos[v] for v in loop])
    if tri is None or len(tri) != len(kf):
        return None
    new = verts[tri]
    # each new corner takes the values of one old corner at the same vertex
    where = {}
    for f in range(len(kf)):
        for k in range(3):
            where.setdefault(int(kf[f, k]), (f, k))
    pick = np.array([[where[int(v)] for v in row] for row in new])
    return new, pick


def _boundary_loop(kf):
    """The boundary of faces kf as one vertex loop, counter-clockwise (the faces' own
    orientation), or None if it is not one loop."""
    nxt = {}
    directed = set()
    for a, b, c in kf.tolist():
        directed.update([(a, b), (b, c), (c, a)])
    for a, b in directed:
        if (b, a) not in directed:
            if a in nxt:
                return None  # a vertex twice on the boundary
            nxt[a] = b
    if not nxt:
        return None
    start = next(iter(nxt))
    loop = [start]
    while True:
        v = nxt.get(loop[-1])
        if v is None:
            return None
        if v == start:
            break
        loop.append(v)
        if len(loop) > len(nxt):
            return None
    return loop if len(loop) == len(nxt) else None


def _signed_area(p):
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _self_crossing(p) -> bool:
    n = len(p)
    for i in range(n):
        a, b = p[i], p[(i + 1) % n]
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue
            c, d = p[j], p[(j + 1) % n]
            if _cross_2d(a, b, c, d):
                return True
    return False


def _orient(a, b, c):
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def _cross_2d(a, b, c, d) -> bool:
    d1, d2 = _orient(a, b, c), _orient(a, b, d)
    d3, d4 = _orient(c, d, a), _orient(c, d, b)
    return (d1 * d2 < 0) and (d3 * d4 < 0)


def _delaunay_inside(xy, poly, loop_idx):
    """Constrained Delaunay triangles (counter-clockwise index rows) of the points xy
    inside the polygon ``poly`` (the points ``loop_idx``, counter-clockwise), every other
    point inside it; None where that fails (a point outside, on the boundary or twice).

    Ear clipping of the polygon, then every inner point inserted into the triangle that
    holds it, then Lawson flips of the inner edges (constrained Delaunay: the boundary
    edges are never flipped)."""
    tri = _ear_clip(xy, list(loop_idx))
    if tri is None:
        return None
    inner = [i for i in range(len(xy)) if i not in set(loop_idx)]
    scale = float(np.ptp(xy, axis=0).max()) ** 2
    for i in inner:
        q = xy[i]
        hit = None
        for t, (a, b, c) in enumerate(tri):
            o = (_orient(xy[a], xy[b], q), _orient(xy[b], xy[c], q), _orient(xy[c], xy[a], q))
            if min(o) > 1e-14 * scale:
                hit = t
                break
        if hit is None:
            return None  # outside, or on an edge
        a, b, c = tri.pop(hit)
        tri += [[a, b, i], [b, c, i], [c, a, i]]
    boundary = {tuple(sorted((loop_idx[k], loop_idx[(k + 1) % len(loop_idx)])))
                for k in range(len(loop_idx))}
    for _ in range(50 * len(tri)):
        if not _lawson_step(xy, tri, boundary):
            break
    out = np.array(tri, dtype=np.int64)
    if (_orient_rows(xy[out]) <= 1e-14 * scale).any():
        return None
    return out


def _ear_clip(xy, ring):
    """Triangles of a simple counter-clockwise polygon (index list), or None."""
    tri = []
    ring = ring[:]
    guard = 0
    while len(ring) > 3:
        guard += 1
        if guard > 10 * len(xy) ** 2:
            return None
        n = len(ring)
        best = None
        for k in range(n):
            a, b, c = ring[k - 1], ring[k], ring[(k + 1) % n]
            if _orient(xy[a], xy[b], xy[c]) <= 0:
                continue  # reflex or flat corner
            if any(_in_triangle(xy[v], xy[a], xy[b], xy[c]) for v in ring if v not in (a, b, c)):
                continue
            score = _min_angle(xy[a], xy[b], xy[c])
            if best is None or score > best[0]:
                best = (score, k)
        if best is None:
            return None
        k = best[1]
        tri.append([ring[k - 1], ring[k], ring[(k + 1) % n]])
        ring.pop(k)
    if _orient(xy[ring[0]], xy[ring[1]], xy[ring[2]]) <= 0:
        return None
    tri.append(ring)
    return tri


def _in_triangle(q, a, b, c) -> bool:
    return _orient(a, b, q) >= 0 and _orient(b, c, q) >= 0 and _orient(c, a, q) >= 0


def _min_angle(a, b, c) -> float:
    def ang(p, q, r):
        u, v = q - p, r - p
        return np.arctan2(abs(u[0] * v[1] - u[1] * v[0]), u @ v)
    return min(ang(a, b, c), ang(b, c, a), ang(c, a, b))


def _lawson_step(xy, tri, boundary) -> bool:
    """One flip of an inner edge that is not locally Delaunay (its quad convex); False
    when there is none."""
    owner = {}
    for t, row in enumerate(tri):
        for k in range(3):
            owner.setdefault(tuple(sorted((row[k], row[(k + 1) % 3]))), []).append((t, k))
    for key, own in owner.items():
        if len(own) != 2 or key in boundary:
            continue
        (t1, k1), (t2, k2) = own
        a, b = tri[t1][k1], tri[t1][(k1 + 1) % 3]
        p = tri[t1][(k1 + 2) % 3]
        q = tri[t2][(k2 + 2) % 3]
        P, Q, A, B = xy[p], xy[q], xy[a], xy[b]
        alpha = _angle2(P, A, B)
        beta = _angle2(Q, A, B)
        if alpha + beta <= np.pi + 1e-12:
            continue
        # new triangles (p, a, q)? orientation: t1 = (a, b, p) ccw; new (a, q, p), (q, b, p)
        if _orient(A, Q, P) <= 0 or _orient(Q, B, P) <= 0:
            continue  # not convex
        tri[t1] = [a, q, p]
        tri[t2] = [q, b, p]
        return True
    return False


def _angle2(p, a, b) -> float:
    u, v = a - p, b - p
    return float(np.arctan2(abs(u[0] * v[1] - u[1] * v[0]), u @ v))


def _orient_rows(p):
    return (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (
        p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0])


def _inside(q, poly) -> bool:
    """Point in polygon (crossing number)."""
    x, y = q
    px, py = poly[:, 0], poly[:, 1]
    qx, qy = np.roll(px, -1), np.roll(py, -1)
    cond = (py > y) != (qy > y)
    xs = px + (y - py) * (qx - px) / np.where(qy - py == 0, 1e-300, qy - py)
    return bool(np.count_nonzero(cond & (x < xs)) % 2)
