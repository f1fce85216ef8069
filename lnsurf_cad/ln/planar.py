"""Planar regions: one trimmed plane face where the mesh is flat.

A connected set of triangles whose corner normals are all one normal n, with their
vertices in one plane ⟂ n, is a piece of that plane whatever its triangulation.  The LN
construction there gives flat elements (a constant normal field is linear), but on
tessellated CAD parts the planar faces are covered by slivers joining boundary nodes,
and next to a curved crease (a circle where the plane meets a cylinder) a sliver whose
apex lies inside the curve's bulge cannot be filled by any regular patch.  So each such
region is written as what it is: one face of the plane, bounded by the region's edge
curves (crease curves, straight LN edges, the mesh boundary) -- exact, and exactly offset
by translation.  Its interior triangles, edges and element centres are not written.

A region is kept as elements when its boundary is not a valid trim: loops that cross
themselves or each other (checked on the curves, sampled).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PARALLEL = 1e-12  # |n_a × n_b| of unit corner normals: parallel
COPLANAR = 1e-10  # relative distance of a vertex from the plane
_SAMPLES = 12  # points per edge curve for the trim check


@dataclass(frozen=True)
class PlanarRegion:
    """One planar region of an LN surface.

    Attributes:
        elements: (k,) its elements.
        normal: (3,) the unit normal n (the face normal: region on the left of its loops).
        origin: (3,) a point of the plane; axes: (2, 3) orthonormal u, v with u × v = n.
        loops: ((edge ids, forward), ...) the boundary: the outer loop first
            (counter-clockwise seen from n), then the holes (clockwise); edges are the
            surface's mesh edges, forward where the region runs along the edge's
            direction (``edges[e, 0] -> edges[e, 1]``).
    """

    elements: np.ndarray
    normal: np.ndarray
    origin: np.ndarray
    axes: np.ndarray
    loops: tuple


def planar_candidates(vertices, faces, corner_normals) -> np.ndarray:
    """(T,) bool: elements with parallel corner normals (one direction) whose vertices lie
    in the plane ⟂ that normal."""
    cn = corner_normals / np.linalg.norm(corner_normals, axis=2, keepdims=True)
    par = (np.linalg.norm(np.cross(cn[:, 0], cn[:, 1]), axis=1) < PARALLEL) & (
        np.linalg.norm(np.cross(cn[:, 0], cn[:, 2]), axis=1) < PARALLEL) & (
        np.einsum("td,td->t", cn[:, 0], cn[:, 1]) > 0) & (
        np.einsum("td,td->t", cn[:, 0], cn[:, 2]) > 0)
    P = vertices[faces]
    size = float(np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0))) or 1.0
    h = np.einsum("tkd,td->tk", P - P[:, :1], cn[:, 0])
    return par & (np.abs(h).max(axis=1) <= COPLANAR * size)


def find_regions(vertices, faces, corner_normals, face_edges, forward, edges, ef, crease,
                 edge_cubics) -> tuple[np.ndarray, list[PlanarRegion], int]:
    """Planar regions of a surface.

    Args:
        vertices, faces, corner_normals: the surface's mesh (corner normals unit).
        face_edges, forward, edges, ef: its edge topology (``ef`` (E, 2) faces per edge).
        crease: (E,) crease edges (never inside a region).
        edge_cubics: (E, 4, 3) the edge curves (to check the trims).

    Returns:
        (T,) region of every element (-1: none), the regions, and the number of regions
        left as elements because their boundary is not a valid trim.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    T = len(faces)
    cand = planar_candidates(vertices, faces, corner_normals)
    label = np.full(T, -1)
    if not cand.any():
        return label, [], 0
    n = corner_normals[:, 0] / np.linalg.norm(corner_normals[:, 0], axis=1, keepdims=True)
    both = (ef >= 0).all(axis=1)
    a, b = np.maximum(ef[:, 0], 0), np.maximum(ef[:, 1], 0)
    join = both & ~crease & cand[a] & cand[b] & (np.einsum("ed,ed->e", n[a], n[b]) > 1 - 1e-12)
    g = coo_matrix((np.ones(int(join.sum())), (a[join], b[join])), shape=(T, T))
    _, comp = connected_components(g, directed=False)
    regions, rejected = [], 0
    for c in np.unique(comp[cand]):
        el = np.nonzero((comp == c) & cand)[0]
        reg = _region(vertices, faces, face_edges, forward, edges, ef, el, n[el[0]],
                      edge_cubics)
        if reg is None:
            rejected += 1
            continue
        label[el] = len(regions)
        regions.append(reg)
    return label, regions, rejected


def _region(vertices, faces, face_edges, forward, edges, ef, el, normal, cubics):
    """The region of elements ``el`` with its boundary loops, or None if not a valid trim."""
    inside = np.zeros(len(faces), dtype=bool)
    inside[el] = True
    fe = face_edges[el].ravel()
    fw = forward[el].ravel()
    other = np.where(ef[fe, 0] == np.repeat(el, 3), ef[fe, 1], ef[fe, 0])
    on_boundary = (other < 0) | ~inside[np.maximum(other, 0)]
    be, bf = fe[on_boundary], fw[on_boundary]
    if len(be) == 0:
        return None  # a closed planar component (cannot be: a plane is not closed)
    start = np.where(bf, edges[be, 0], edges[be, 1])
    end = np.where(bf, edges[be, 1], edges[be, 0])
    origin = vertices[faces[el[0], 0]]
    u = np.cross(normal, [1.0, 0, 0] if abs(normal[0]) < 0.9 else [0, 1.0, 0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    axes = np.stack([u, v])
    loops = _chain(be, bf, start, end, vertices, origin, axes)
    if loops is None:
        return None
    polys = [_loop_polygon(lp, cubics, origin, axes) for lp in loops]
    areas = np.array([_signed_area(p) for p in polys])
    if (areas > 0).sum() != 1:
        return None  # one outer loop (counter-clockwise), the rest holes
    outer = int(np.argmax(areas))
    order = [outer] + [i for i in range(len(loops)) if i != outer]
    loops = [loops[i] for i in order]
    polys = [polys[i] for i in order]
    if _crossing(polys):
        return None
    return PlanarRegion(el, normal, origin, axes, tuple(loops))


def _chain(be, bf, start, end, vertices, origin, axes):
    """Boundary edges into closed loops; at a vertex with several outgoing edges (the
    region touches itself) the one turning most to the right keeps the region on the
    left."""
    out_of = {}
    for i, s in enumerate(start.tolist()):
        out_of.setdefault(s, []).append(i)
    used = np.zeros(len(be), dtype=bool)
    loops = []
    p2 = (vertices - origin) @ axes.T
    for i0 in range(len(be)):
        if used[i0]:
            continue
        ids, fws = [], []
        i = i0
        while not used[i]:
            used[i] = True
            ids.append(int(be[i]))
            fws.append(bool(bf[i]))
            nxt = [j for j in out_of.get(int(end[i]), []) if not used[j]]
            if not nxt:
                break
            if len(nxt) > 1:
                d_in = p2[end[i]] - p2[start[i]]
                def turn(j, d_in=d_in):
                    d = p2[end[j]] - p2[start[j]]
                    return np.arctan2(d_in[0] * d[1] - d_in[1] * d[0], d_in @ d)
                nxt.sort(key=turn)
            i = nxt[0]
        if int(end[i]) != int(start[i0]):
            return None  # an open chain: not a trim
        loops.append((np.array(ids, dtype=np.int64), np.array(fws, dtype=bool)))
    return loops


def _loop_polygon(loop, cubics, origin, axes):
    from ..bernstein import bernstein_1d

    ids, fws = loop
    t = np.linspace(0.0, 1.0, _SAMPLES, endpoint=False)
    B = bernstein_1d(3, t)
    c = cubics[ids]
    c = np.where(fws[:, None, None], c, c[:, ::-1])
    pts = np.einsum("mi,eid->emd", B, c).reshape(-1, 3)
    return (pts - origin) @ axes.T


def _signed_area(p):
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _crossing(polys) -> bool:
    """Any two segments of the loops cross (sampled curves, grid buckets)."""
    segs = np.concatenate([np.stack([p, np.roll(p, -1, axis=0)], axis=1) for p in polys])
    n = len(segs)
    lo, hi = segs.min(axis=1), segs.max(axis=1)
    span = np.maximum(hi.max(axis=0) - lo.min(axis=0), 1e-300)
    cell = span / max(int(np.sqrt(n)), 1)
    g0 = np.floor((lo - lo.min(axis=0)) / cell).astype(int)
    g1 = np.floor((hi - lo.min(axis=0)) / cell).astype(int)
    buckets: dict = {}
    for i in range(n):
        for gx in range(g0[i, 0], g1[i, 0] + 1):
            for gy in range(g0[i, 1], g1[i, 1] + 1):
                buckets.setdefault((gx, gy), []).append(i)
    seen = set()
    for items in buckets.values():
        for a in range(len(items)):
            for b in range(a + 1, len(items)):
                i, j = items[a], items[b]
                if (i, j) in seen:
                    continue
                seen.add((i, j))
                if _segments_cross(segs[i], segs[j]):
                    return True
    return False


def _segments_cross(s, t) -> bool:
    """Proper crossing of two segments (shared end points do not count)."""
    def orient(a, b, c):
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])

    if (np.abs(s[:, None] - t[None]).max(axis=2) < 1e-12 * (1 + np.abs(s).max())).any():
        return False  # consecutive segments meet at an end point
    d1, d2 = orient(t[0], t[1], s[0]), orient(t[0], t[1], s[1])
    d3, d4 = orient(s[0], s[1], t[0]), orient(s[0], s[1], t[1])
    return (d1 * d2 < 0) and (d3 * d4 < 0)
