"""Polygon-mesh topology for LINNOR: facets, edges, half-edges, ordered vertex rings, grids.

LINNOR works on the *polygon* mesh (triangles and quads, Peters Assumption 1.2 (a)): a
quad of the input is one bicubic patch, its diagonal is not an edge.  Everything here is
vectorised over facets and vertices; the only Python loops run over the valence (ring
ordering) and, in :func:`find_grids`, over the rows of a structured region.

Conventions:

* ``edges`` (E, 2): each edge once, as a sorted vertex pair (a < b).
* half-edge ``h = 2 e`` runs ``edges[e, 0] -> edges[e, 1]``, ``h = 2 e + 1`` the reverse;
  the tangent u_ij of Peters' Fig. 3.2 (at P_i towards P_j) is stored per half-edge.
* a facet's side s runs from corner s to corner s + 1 (counter-clockwise seen from the
  normals); ``*_edges[f, s]`` is its edge, ``*_forward[f, s]`` whether it runs along
  the edge's stored direction.
* a vertex ring lists the neighbours P_1 .. P_k counter-clockwise; consecutive
  neighbours (i, i+1) span a facet at the vertex (for interior vertices also (k, 1)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError


@dataclass(frozen=True)
class Topology:
    """Facets, edges and vertex rings of a triangle/quad mesh (see module docstring).

    Attributes:
        n_vertices: number of mesh vertices.
        quads: (Q, 4) quad facets; triangles: (T, 3) triangle facets (not from quads).
        edges: (E, 2) sorted vertex pairs.
        quad_edges, quad_forward: (Q, 4); tri_edges, tri_forward: (T, 3).
        edge_faces: (E, 2) facets on each edge as element ids (quads 0..Q-1, triangles
            Q..Q+T-1), -1 where missing; edge_sides: (E, 2) the side index there.
        ring_vertex: (C,) vertex of each ring slot, grouped by vertex in ring order;
            ring_start: (V+1,) offsets of each vertex's slots; ring_half: (C,) half-edge
            from the vertex to the slot's neighbour; ring_boundary: (V,) bool.
        valence: (V,) number of neighbours k (0 for unused vertices).
        corner_first, corner_second: (C', ) ring slots of the two neighbours of every
            facet corner (see :func:`build_topology`).
    """

    n_vertices: int
    quads: np.ndarray
    triangles: np.ndarray
    edges: np.ndarray
    quad_edges: np.ndarray
    quad_forward: np.ndarray
    tri_edges: np.ndarray
    tri_forward: np.ndarray
    edge_faces: np.ndarray
    edge_sides: np.ndarray
    ring_start: np.ndarray
    ring_half: np.ndarray
    ring_boundary: np.ndarray
    valence: np.ndarray

    @property
    def n_quads(self) -> int:
        return int(len(self.quads))

    @property
    def n_triangles(self) -> int:
        return int(len(self.triangles))

    @property
    def boundary_edges(self) -> np.ndarray:
        return np.flatnonzero(self.edge_faces[:, 1] < 0)

    def half_from(self, h: np.ndarray) -> np.ndarray:
        """Start vertex of half-edges h."""
        return self.edges[h >> 1, h & 1]

    def half_to(self, h: np.ndarray) -> np.ndarray:
        """End vertex of half-edges h."""
        return self.edges[h >> 1, 1 - (h & 1)]


def facets_of(mesh) -> tuple[np.ndarray, np.ndarray]:
    """(quads (Q, 4), triangles (T, 3)) of a :class:`~lnsurf_cad.mesh.Mesh`: its quads as
    given (their diagonals are dropped) and the triangles that did not come from a quad."""
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if mesh.quads is None or mesh.face_quads is None:
        return np.zeros((0, 4), dtype=np.int64), faces
    fq = np.asarray(mesh.face_quads)
    return np.asarray(mesh.quads, dtype=np.int64), faces[fq < 0]


def _fmt_v(vertex_lines, i: int) -> str:
    if vertex_lines is not None and 0 <= i < len(vertex_lines) and vertex_lines[i] > 0:
        return f"vertex {i} (line {int(vertex_lines[i])})"
    return f"vertex {i}"


def build_topology(quads: np.ndarray, triangles: np.ndarray, n_vertices: int,
                   vertex_lines=None) -> Topology:
    """Edges, facet sides and counter-clockwise vertex rings of a triangle/quad mesh.

    Raises:
        InputError: an edge shared by more than two facets, two facets running through
            a shared edge in the same direction (inconsistent orientation), a facet with
            a repeated vertex, or a vertex whose facets form several fans (non-manifold).
    """
    quads = np.asarray(quads, dtype=np.int64).reshape(-1, 4)
    tris = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    Q, T = len(quads), len(tris)
    V = int(n_vertices)
    for arr, m, what in ((quads, 4, "quad"), (tris, 3, "triangle")):
        for s in range(m):
            for t in range(s + 1, m):
                rep = arr[:, s] == arr[:, t]
                if rep.any():
                    f = int(np.argmax(rep))
                    raise InputError(f"{what} {f}: vertex {int(arr[f, s])} appears twice")
    # sides: (S,) from, to, element id, side index
    qa, qb = quads, np.roll(quads, -1, axis=1)
    ta, tb = tris, np.roll(tris, -1, axis=1)
    a = np.concatenate([qa.ravel(), ta.ravel()])
    b = np.concatenate([qb.ravel(), tb.ravel()])
    elem = np.concatenate([np.repeat(np.arange(Q), 4), Q + np.repeat(np.arange(T), 3)])
    side = np.concatenate([np.tile(np.arange(4), Q), np.tile(np.arange(3), T)])
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo * V + hi
    uniq, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    edges = np.stack([uniq // V, uniq % V], axis=1)
    E = len(edges)
    if np.any(counts > 2):
        e = int(np.argmax(counts > 2))
        raise InputError(
            f"edge ({int(edges[e, 0])}, {int(edges[e, 1])}) is shared by {int(counts[e])} "
            "facets (non-manifold edge)"
        )
    forward = a < b
    order = np.argsort(inv, kind="stable")
    start = np.cumsum(counts) - counts
    edge_faces = np.full((E, 2), -1, dtype=np.int64)
    edge_sides = np.full((E, 2), -1, dtype=np.int64)
    s1 = order[start]
    edge_faces[:, 0], edge_sides[:, 0] = elem[s1], side[s1]
    two = np.flatnonzero(counts == 2)
    s2 = order[start[two] + 1]
    edge_faces[two, 1], edge_sides[two, 1] = elem[s2], side[s2]
    same = forward[order[start[two]]] == forward[s2]
    if same.any():
        e = int(two[np.argmax(same)])
        raise InputError(
            f"edge ({int(edges[e, 0])}, {int(edges[e, 1])}): its two facets run through it "
            "in the same direction (inconsistent orientation)"
        )
    nq = 4 * Q
    quad_edges = inv[:nq].reshape(Q, 4)
    quad_forward = forward[:nq].reshape(Q, 4)
    tri_edges = inv[nq:].reshape(T, 3)
    tri_forward = forward[nq:].reshape(T, 3)

    # ---- vertex rings.  Corner (vertex P = a of side s, facet sweeps from P->b ("first")
    # to P->prev ("second")); the next corner counter-clockwise around P has first ==
    # this corner's second.
    half_first = 2 * inv + (~forward)  # half-edge a -> b of every side
    S = len(a)
    # previous side of the same facet: its reverse is P -> prev
    m = np.concatenate([np.full(nq, 4), np.full(3 * T, 3)])
    prev_side = np.arange(S) - side + (side - 1) % m
    half_second = half_first[prev_side] ^ 1
    cv = a  # vertex of each corner
    first_to = b
    second_to = a[prev_side]
    ckey = cv * V + first_to
    csort = np.argsort(ckey, kind="stable")
    ckeys = ckey[csort]
    want = cv * V + second_to
    pos = np.searchsorted(ckeys, want)
    pos_c = np.minimum(pos, S - 1)
    has_succ = (pos < S) & (ckeys[pos_c] == want)
    succ = np.where(has_succ, csort[pos_c], -1)
    has_pred = np.zeros(S, dtype=bool)
    has_pred[succ[has_succ]] = True
    ncorner = np.bincount(cv, minlength=V)
    nstart = np.bincount(cv[~has_pred], minlength=V)
    if np.any(nstart > 1):
        i = int(np.argmax(nstart > 1))
        raise InputError(
            f"{_fmt_v(vertex_lines, i)}: its facets form {int(nstart[i])} separate fans "
            "(non-manifold vertex)"
        )
    boundary = nstart == 1
    # start corner per vertex: the one without predecessor, else the lowest corner
    startc = np.full(V, -1, dtype=np.int64)
    startc[cv[~has_pred]] = np.flatnonzero(~has_pred)
    interior_v = (~boundary) & (ncorner > 0)
    if interior_v.any():
        first_c = np.full(V, S, dtype=np.int64)
        np.minimum.at(first_c, cv, np.arange(S))
        startc[interior_v] = first_c[interior_v]
    valence = np.where(boundary, ncorner + 1, ncorner).astype(np.int64)
    ring_start = np.concatenate([[0], np.cumsum(valence)])
    ring_half = np.full(int(ring_start[-1]), -1, dtype=np.int64)
    # walk all rings at once, one step per ring position
    active = np.flatnonzero(ncorner > 0)
    cur = startc[active]
    maxdeg = int(ncorner.max()) if S else 0
    visited = np.zeros(S, dtype=bool)
    for j in range(maxdeg):
        live = j < ncorner[active]
        if not live.any():
            break
        va, c = active[live], cur[live]
        if np.any(visited[c]) or np.any(c < 0):
            bad = va[np.argmax(visited[c] | (c < 0))]
            raise InputError(
                f"{_fmt_v(vertex_lines, int(bad))}: its facets form several fans "
                "(non-manifold vertex)"
            )
        visited[c] = True
        ring_half[ring_start[va] + j] = half_first[c]
        last = j == ncorner[va] - 1
        bnd_last = last & boundary[va]
        if bnd_last.any():
            vb = va[bnd_last]
            ring_half[ring_start[vb] + j + 1] = half_second[c[bnd_last]]
        nxt = succ[c]
        cur[live] = nxt
    if not visited.all():
        bad = int(cv[np.argmax(~visited)])
        raise InputError(
            f"{_fmt_v(vertex_lines, bad)}: its facets form several fans (non-manifold vertex)"
        )
    return Topology(
        n_vertices=V, quads=quads, triangles=tris, edges=edges,
        quad_edges=quad_edges, quad_forward=quad_forward,
        tri_edges=tri_edges, tri_forward=tri_forward,
        edge_faces=edge_faces, edge_sides=edge_sides,
        ring_start=ring_start, ring_half=ring_half, ring_boundary=boundary,
        valence=valence,
    )


def facet_halfedges(edges_fs: np.ndarray, forward_fs: np.ndarray) -> np.ndarray:
    """(F, m) half-edge of each side s (corner s -> corner s+1)."""
    return 2 * edges_fs + (~forward_fs).astype(np.int64)


# --------------------------------------------------------------------------- grids


@dataclass(frozen=True)
class Grid:
    """A structured region: nu × nv quads forming a topological rectangle.

    Attributes:
        cells: (nu, nv) quad index of cell (i, j).
        frames: (nu, nv) corner of that quad placed at the cell's (0, 0): cell (i, j)
            is quad ``q`` with corners ``q[a], q[a+1], q[a+2], q[a+3]`` at (i, j),
            (i+1, j), (i+1, j+1), (i, j+1) (a = frames[i, j], counter-clockwise).
        vertices: (nu+1, nv+1) mesh vertex at each grid point (all distinct).
    """

    cells: np.ndarray
    frames: np.ndarray
    vertices: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return int(self.cells.shape[0]), int(self.cells.shape[1])


def _quad_adjacency(topo: Topology) -> tuple[np.ndarray, np.ndarray]:
    """(Q, 4) quad across each side (-1: boundary or triangle) and its side index."""
    Q = topo.n_quads
    adj = np.full((Q, 4), -1, dtype=np.int64)
    adj_side = np.full((Q, 4), -1, dtype=np.int64)
    ef, es = topo.edge_faces, topo.edge_sides
    both = (ef[:, 0] >= 0) & (ef[:, 0] < Q) & (ef[:, 1] >= 0) & (ef[:, 1] < Q)
    e = np.flatnonzero(both)
    adj[ef[e, 0], es[e, 0]] = ef[e, 1]
    adj_side[ef[e, 0], es[e, 0]] = es[e, 1]
    adj[ef[e, 1], es[e, 1]] = ef[e, 0]
    adj_side[ef[e, 1], es[e, 1]] = es[e, 0]
    return adj, adj_side


def find_grids(topo: Topology, min_cells: int = 2, exclude=None) -> list[Grid]:
    """Greedy decomposition of the quads into structured rectangles (row by row).

    From each not yet used quad the region is walked to its lower-left corner, then
    grown to the right as far as the quads continue, then upwards row by row while a
    whole row of fitting quads exists.  Grid points must be distinct mesh vertices (a
    strip closing around a cylinder stops one cell short).  Rectangles with fewer than
    ``min_cells`` cells are not returned (their quads stay single patches).  Quads in
    ``exclude`` ((Q,) bool: split quads, which are not one bicubic patch) are left out.
    """
    Q = topo.n_quads
    if Q == 0:
        return []
    adj, adj_side = _quad_adjacency(topo)
    quads = topo.quads
    used = np.zeros(Q, dtype=bool) if exclude is None else np.asarray(exclude, bool).copy()
    seeded = np.zeros(Q, dtype=bool)
    # membership in the rectangle being grown: stamp == current seed (no per-seed reset)
    cell_stamp = np.full(Q, -1, dtype=np.int64)
    vert_stamp = np.full(topo.n_vertices, -1, dtype=np.int64)
    grids: list[Grid] = []

    def step(q, a, d):
        """Neighbour of cell (q, frame a) in direction d: 0 down, 1 right, 2 up, 3 left."""
        s = (a + d) % 4
        q2 = adj[q, s]
        if q2 < 0:
            return -1, -1
        s2 = adj_side[q, s]
        # entered through side s2 of q2: frame so that that side faces back
        a2 = (s2 - (d + 2) % 4) % 4
        return int(q2), int(a2)

    for seed in range(Q):
        if used[seed] or seeded[seed]:
            continue
        seeded[seed] = True
        q, a = seed, 0
        # walk to the lower-left corner (bounded; cycles on closed grids stop it)
        seen = {(q, a)}
        for _ in range(2 * Q):
            moved = False
            for d in (3, 0):
                q2, a2 = step(q, a, d)
                if q2 >= 0 and not used[q2] and (q2, a2) not in seen:
                    q, a = q2, a2
                    seen.add((q, a))
                    moved = True
                    break
            if not moved:
                break
        # first row to the right
        row_q, row_a = [q], [a]
        c = quads[q]
        bottom = [int(c[a]), int(c[(a + 1) % 4])]
        top = [int(c[(a + 3) % 4]), int(c[(a + 2) % 4])]
        cell_stamp[q] = seed
        vert_stamp[bottom + top] = seed
        while True:
            q2, a2 = step(row_q[-1], row_a[-1], 1)
            if q2 < 0 or used[q2] or cell_stamp[q2] == seed:
                break
            c2 = quads[q2]
            nb, nt = int(c2[(a2 + 1) % 4]), int(c2[(a2 + 2) % 4])
            if vert_stamp[nb] == seed or vert_stamp[nt] == seed or nb == nt:
                break
            row_q.append(q2)
            row_a.append(a2)
            cell_stamp[q2] = seed
            vert_stamp[[nb, nt]] = seed
            bottom.append(nb)
            top.append(nt)
        rows_q = [np.array(row_q)]
        rows_a = [np.array(row_a)]
        vrows = [np.array(bottom), np.array(top)]
        # grow upwards, a whole row at a time (vectorised along the row)
        while True:
            cq, ca = rows_q[-1], rows_a[-1]
            s = (ca + 2) % 4
            nq = adj[cq, s]
            if np.any(nq < 0):
                break
            na = adj_side[cq, s] % 4  # entered through its bottom side
            if np.any(used[nq]) or np.any(cell_stamp[nq] == seed) or len(np.unique(nq)) < len(nq):
                break
            # the new row must be a row: right neighbour of each is the next one
            if len(nq) > 1:
                rs = (na[:-1] + 1) % 4
                rq = adj[nq[:-1], rs]
                ra = (adj_side[nq[:-1], rs] + 1) % 4
                if np.any(rq != nq[1:]) or np.any(ra != na[1:]):
                    break
            c2 = quads[nq]
            ar = np.arange(len(nq))
            newtop = np.concatenate([[c2[0, (na[0] + 3) % 4]], c2[ar, (na + 2) % 4]])
            if np.any(c2[ar, na] != vrows[-1][:-1]) or len(np.unique(newtop)) < len(newtop):
                break
            if np.any(vert_stamp[newtop] == seed):
                break
            rows_q.append(nq)
            rows_a.append(na)
            cell_stamp[nq] = seed
            vert_stamp[newtop] = seed
            vrows.append(newtop)
        cells = np.stack(rows_q, axis=1)  # (nu, nv)
        if cells.size < min_cells:
            continue
        used[cells.ravel()] = True
        grids.append(Grid(cells=cells, frames=np.stack(rows_a, axis=1),
                          vertices=np.stack(vrows, axis=1)))
    return grids
