"""Edge topology of triangle meshes and consistent face orientation.

:func:`mesh_edges` and :func:`edge_face_table` give edges and edge-face adjacency;
:func:`_relative_orientation` finds the face flips that orient each connected component
consistently, by a breadth-first search over the faces.  scipy, when present, is used
for that search (a pure-Python search is the fallback), so the module works with numpy
alone.
"""

from __future__ import annotations

import numpy as np


def mesh_edges(faces):
    """Edges of a triangle mesh.

    Returns ``(edges, face_edges, face_edge_forward, edge_face_count)``:

    * ``edges`` (E, 2) int: each edge once, as a sorted vertex pair (a < b), sorted;
    * ``face_edges`` (F, 3) int: edge index of the edge opposite corner k, i.e. the edge
      joining ``faces[:, (k+1)%3]`` and ``faces[:, (k+2)%3]``;
    * ``face_edge_forward`` (F, 3) bool: the face runs along that edge in its stored
      direction, i.e. ``edges[face_edges[:, k]] == (faces[:, (k+1)%3], faces[:, (k+2)%3])``;
    * ``edge_face_count`` (E,) int: number of faces on each edge (1 = boundary).
    """
    f = np.asarray(faces, dtype=np.int64)
    F = len(f)
    if F == 0:
        z = np.zeros((0, 3), dtype=np.int64)
        return np.zeros((0, 2), dtype=np.int64), z, z.astype(bool), np.zeros(0, np.int64)
    a = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    b = np.concatenate([f[:, 2], f[:, 0], f[:, 1]])
    lo = np.minimum(a, b)
    hi = np.maximum(a, b)
    n = int(hi.max()) + 1
    key = lo * n + hi
    uniq, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    edges = np.stack([uniq // n, uniq % n], axis=1)
    face_edges = np.ascontiguousarray(inv.reshape(3, F).T)
    forward = np.ascontiguousarray((a < b).reshape(3, F).T)
    return edges, face_edges, forward, counts.astype(np.int64)


def vertex_faces(faces, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """The faces around every vertex as CSR lists: faces ``tri[start[v]:start[v + 1]]``
    contain vertex v (faces: (F, 3) triangles)."""
    order = np.argsort(np.asarray(faces).ravel(), kind="stable")
    counts = np.bincount(np.asarray(faces).ravel(), minlength=n_vertices)
    return order // 3, np.concatenate([[0], np.cumsum(counts)])


def edge_face_table(face_edges, n_edges: int | None = None) -> np.ndarray:
    """(E, 2) faces on each edge (-1 where missing); for manifold meshes (<= 2 faces per
    edge) this is the full adjacency; the first column holds the lower face index."""
    fe = np.asarray(face_edges, dtype=np.int64)
    E = int(fe.max()) + 1 if n_edges is None else int(n_edges)
    flat = fe.ravel()
    order = np.argsort(flat, kind="stable")
    counts = np.bincount(flat, minlength=E)
    start = np.cumsum(counts) - counts
    out = np.full((E, 2), -1, dtype=np.int64)
    has1 = counts >= 1
    out[has1, 0] = order[start[has1]] // 3
    has2 = counts >= 2
    out[has2, 1] = order[start[has2] + 1] // 3
    return out


def _interior_pairs(face_edges, forward, counts):
    """For edges with exactly two faces: (edge, f1, f2, same_direction)."""
    flat = face_edges.ravel()
    fw = forward.ravel()
    order = np.argsort(flat, kind="stable")
    start = np.cumsum(counts) - counts
    e2 = np.nonzero(counts == 2)[0]
    c1 = order[start[e2]]
    c2 = order[start[e2] + 1]
    return e2, c1 // 3, c2 // 3, fw[c1] == fw[c2]


def _bfs_forest(n: int, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Breadth-first spanning forest of the graph with n nodes and edges (i, j): pred[k] is
    the parent of node k, -1 for roots; each component's root is its lowest node."""
    try:
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import breadth_first_order, connected_components
    except ImportError:  # pragma: no cover - exercised by a test through the fallback
        return _bfs_forest_python(n, i, j)
    ones = np.ones(len(i), dtype=np.int8)
    g = coo_matrix((ones, (i, j)), shape=(n, n)).tocsr()
    ncomp, labels = connected_components(g, directed=False)
    _, roots = np.unique(labels, return_index=True)
    ii = np.concatenate([i, np.full(ncomp, n, dtype=np.int64)])
    jj = np.concatenate([j, roots.astype(np.int64)])
    g2 = coo_matrix((np.ones(len(ii), dtype=np.int8), (ii, jj)), shape=(n + 1, n + 1)).tocsr()
    _, pred = breadth_first_order(g2, n, directed=False, return_predecessors=True)
    pred = np.asarray(pred[:n], dtype=np.int64)
    pred[pred == n] = -1
    return pred


def _bfs_forest_python(n: int, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Same as :func:`_bfs_forest` without scipy (adjacency in CSR form, Python BFS)."""
    a = np.concatenate([i, j])
    b = np.concatenate([j, i])
    order = np.argsort(a, kind="stable")
    nbr = b[order].tolist()
    ptr = np.concatenate([[0], np.cumsum(np.bincount(a, minlength=n))]).tolist()
    pred = [-2] * n
    for root in range(n):
        if pred[root] != -2:
            continue
        pred[root] = -1
        queue = [root]
        for u in queue:  # the list grows while iterating: breadth-first
            for w in nbr[ptr[u] : ptr[u + 1]]:
                if pred[w] == -2:
                    pred[w] = u
                    queue.append(w)
    return np.asarray(pred, dtype=np.int64)


def _relative_orientation(F: int, f1, f2, same):
    """Flips s (F,) bool making every interior edge consistent (s[f1]^s[f2] == same), with
    each component's lowest face unflipped, and root (F,) component root per face.
    Returns also the index (into f1/f2) of the first edge that cannot be made consistent
    (non-orientable component), or -1."""
    # looked up on the package at call time, so that replacing
    # ``lnsurf_cad.mesh._bfs_forest`` (as the scipy-free test does) takes effect here
    from . import _bfs_forest as bfs_forest

    pred = bfs_forest(F, f1, f2)
    lo = np.minimum(f1, f2)
    hi = np.maximum(f1, f2)
    key = lo * F + hi
    order = np.argsort(key)
    skey = key[order]
    acc = np.zeros(F, dtype=bool)
    child = np.nonzero(pred >= 0)[0]
    if len(child):
        par = pred[child]
        ck = np.minimum(child, par) * F + np.maximum(child, par)
        pos = np.searchsorted(skey, ck)
        acc[child] = same[order[pos]]
    ptr = np.where(pred >= 0, pred, np.arange(F))
    while True:  # pointer jumping: acc[k] = parity of the path from k to ptr[k]
        nxt = ptr[ptr]
        if np.array_equal(nxt, ptr):
            break
        acc = acc ^ acc[ptr]
        ptr = nxt
    bad = np.nonzero((acc[f1] ^ acc[f2]) != same)[0]
    return acc, ptr, (int(bad[0]) if len(bad) else -1)
