"""Triangle meshes whose vertices carry unit normals: reading, checking and writing.

The input of the LN construction is a triangle mesh with ONE unit normal per vertex.
:func:`read_mesh` reads OBJ, PLY and STL files into a :class:`Mesh`, and
:func:`validate_mesh` checks it (and fixes what can be fixed safely: face orientation,
normal length), raising :class:`~lnsurf_cad.errors.InputError` with a one-line message
that names the problem and where it is.

Conventions used in messages and arrays:

* vertex, face and edge numbers are 0-based positions in the :class:`Mesh` arrays;
  file lines are 1-based and are given whenever the file is a text file;
* index values *as written in a file* (OBJ counts from 1, PLY from 0) are quoted as such,
  e.g. ``face 17 (line 42): vertex index 99 out of range (file has 12 vertices)``;
* a quad is split into two consecutive triangles, which both carry the quad's file line;
  so a reader's message "face k" counts the polygons of the file, while after splitting
  (in :func:`validate_mesh`) "face k" is a triangle of ``Mesh.faces`` -- the file line
  is named in both.

Readers (why not just a library):

* OBJ: own parser.  ``trimesh.load(..., process=False, maintain_order=True)`` (trimesh 4)
  silently fan-triangulates quads (not along the shorter diagonal, and the quads are lost)
  and, when ``f v//vn`` pairs a vertex with a ``vn`` of another index, drops the file's
  normal and returns one recomputed from the faces; it cannot tell file lines either.
  OBJ is a simple line format, so a careful parser is shorter than the work-arounds.
* PLY: own parser (ascii, binary little and big endian).  trimesh fan-triangulates
  polygons and moves them after the triangles (faces get reordered); meshio keeps quads
  but groups cells by type, which also reorders faces; neither gives file lines.
* STL: trimesh (``process=False``), which reads ascii and binary STL correctly; STL has no
  shared vertices, so identical positions are merged here, and normals are estimated.

Everything is vectorised with numpy (no per-face Python loops outside the text parsers);
scipy, when present, is used for the breadth-first search of face orientation (a
pure-Python search is the fallback), so the module works with numpy alone.
"""

from __future__ import annotations

import io
import os
import re
import struct
import tempfile
from dataclasses import dataclass, replace

import numpy as np

from .errors import InputError

__all__ = [
    "Mesh",
    "read_mesh",
    "validate_mesh",
    "estimate_normals",
    "mesh_edges",
    "edge_face_table",
    "write_obj",
    "write_ply",
]

#: Two normals given to one vertex (or to two vertices at the same position) count as
#: different when their unit vectors differ by more than this.
NORMAL_TOL = 1e-6
#: A face is degenerate when its area is below AREA_TOL * (bounding-box diagonal)².
AREA_TOL = 1e-14
#: Lemma 5 tolerance: normals parallel when sin(angle) < this; edge not perpendicular
#: when |(v2 - v1)·n| > this * |v2 - v1|.
PARALLEL_TOL = 1e-9
#: Quad diagonals whose lengths differ by less than this (relative) count as equal.
QUAD_TIE = 1e-12
#: A normal shorter than this cannot be normalised.
ZERO_NORMAL = 1e-12

NOTE_ESTIMATED = "normals estimated (angle-weighted) from faces"


# --------------------------------------------------------------------------- helpers


def _one_line(text: str) -> str:
    return str(text).replace("\r", " ").replace("\n", " ")


def _err(source: str, message: str) -> InputError:
    return InputError(_one_line(f"{source}: {message}" if source else message))


def _count(n: int, word: str, plural: str | None = None) -> str:
    if plural is None:
        plural = word[:-2] + "ices" if word.endswith("vertex") else word + "s"
    return f"{n} {word if n == 1 else plural}"


def _fmt_vec(x) -> str:
    return "(" + ", ".join(f"{float(c):.6g}" for c in np.ravel(x)) + ")"


def _norm(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("...i,...i->...", x, x))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (N, 3) arrays (several times faster than np.cross)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def _unit(x: np.ndarray, tiny: float = 0.0) -> np.ndarray:
    """Rows of x divided by their length; rows with length <= tiny (or not finite) -> 0."""
    n = _norm(x)
    ok = np.isfinite(n) & (n > tiny)
    out = np.zeros_like(x, dtype=float)
    np.divide(x, n[..., None], out=out, where=ok[..., None])
    return out


class _Where:
    """Formats 'vertex 3 (line 4)' / 'face 7 (line 20)' with whatever line info exists."""

    def __init__(self, mesh: Mesh):
        self.fl = mesh.face_lines
        self.vl = mesh.vertex_lines
        self.nl = mesh.normal_lines

    @staticmethod
    def _line(lines, i) -> int:
        if lines is None or i < 0 or i >= len(lines):
            return 0
        return int(lines[i])

    def v(self, i: int) -> str:
        ln = self._line(self.vl, i)
        return f"vertex {i} (line {ln})" if ln > 0 else f"vertex {i}"

    def vn(self, i: int) -> str:
        ln, nl = self._line(self.vl, i), self._line(self.nl, i)
        extra = [f"line {ln}"] if ln > 0 else []
        if nl > 0 and nl != ln:
            extra.append(f"normal line {nl}")
        return f"vertex {i} ({', '.join(extra)})" if extra else f"vertex {i}"

    def f(self, i: int) -> str:
        ln = self._line(self.fl, i)
        return f"face {i} (line {ln})" if ln > 0 else f"face {i}"

    def e(self, a: int, b: int) -> str:
        la, lb = self._line(self.vl, a), self._line(self.vl, b)
        if la > 0 and lb > 0:
            return f"edge ({a}, {b}) (vertex lines {la}, {lb})"
        return f"edge ({a}, {b})"


def _as_float_rows(x, name: str, source: str) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise _err(source, f"{name} must be numbers ({exc})") from None
    if a.size == 0:
        return np.zeros((0, 3))
    if a.ndim != 2 or a.shape[1] != 3:
        raise _err(source, f"{name} must be a (N, 3) array, got shape {a.shape}")
    return np.ascontiguousarray(a)


def _as_index_rows(x, ncols: int, name: str, source: str) -> np.ndarray:
    a = np.asarray(x)
    if a.size == 0:
        return np.zeros((0, ncols), dtype=np.int64)
    if a.ndim != 2 or a.shape[1] != ncols:
        raise _err(source, f"{name} must be a (N, {ncols}) array, got shape {a.shape}")
    if a.dtype.kind == "f":
        bad = ~np.isfinite(a) | (a != np.round(a))
        if bad.any():
            r = int(np.nonzero(bad.any(axis=1))[0][0])
            raise _err(source, f"{name[:-1]} {r}: index is not an integer {_fmt_vec(a[r])}")
    elif a.dtype.kind not in "iu":
        raise _err(source, f"{name} must be integer indices, got dtype {a.dtype}")
    return np.ascontiguousarray(a, dtype=np.int64)


def _as_lines(x, n: int) -> np.ndarray | None:
    if x is None:
        return None
    a = np.asarray(x, dtype=np.int64).reshape(-1)
    return a if len(a) == n else None


# --------------------------------------------------------------------------- Mesh


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh with one normal per vertex.

    Attributes:
        vertices: (V, 3) float positions.
        normals: (V, 3) float unit normals (after :func:`validate_mesh`; vertices used by
            no face may have a zero normal).
        faces: (F, 3) int triangles, counter-clockwise seen from the normal side.
        normals_estimated: normals were not in the input but estimated from the faces.
        split_quads: how many quads of the input were split into two triangles.
        quads: (Q, 4) int original quads (cyclic order as in the file, kept consistently
            oriented with the triangles), or None when the input had none.
        source: file path, or "".
        notes: messages for the user summary.
        face_lines: (F,) 1-based file line of each triangle (0 = unknown) or None.
        vertex_lines: (V,) file line of each vertex's position, or None.
        normal_lines: (V,) file line of each vertex's normal (OBJ ``vn``), or None.
        face_quads: (F,) index into ``quads`` of the quad each triangle was split from,
            -1 for triangles of the input; None when there are no quads.
    """

    vertices: np.ndarray
    normals: np.ndarray
    faces: np.ndarray
    normals_estimated: bool = False
    split_quads: int = 0
    quads: np.ndarray | None = None
    source: str = ""
    notes: tuple[str, ...] = ()
    face_lines: np.ndarray | None = None
    vertex_lines: np.ndarray | None = None
    normal_lines: np.ndarray | None = None
    face_quads: np.ndarray | None = None

    def __post_init__(self):
        src = str(self.source or "")
        v = _as_float_rows(self.vertices, "vertices", src)
        n = _as_float_rows(self.normals, "normals", src)
        if n.shape != v.shape:
            raise _err(src, f"normals have shape {n.shape} but vertices {v.shape}")
        f = _as_index_rows(self.faces, 3, "faces", src)
        q = None if self.quads is None else _as_index_rows(self.quads, 4, "quads", src)
        if q is not None and len(q) == 0:
            q = None
        fq = None if q is None else _as_lines(self.face_quads, len(f))
        set_ = object.__setattr__
        set_(self, "vertices", v)
        set_(self, "normals", n)
        set_(self, "faces", f)
        set_(self, "quads", q)
        set_(self, "face_quads", fq)
        set_(self, "source", src)
        set_(self, "normals_estimated", bool(self.normals_estimated))
        set_(self, "split_quads", int(self.split_quads))
        set_(self, "notes", tuple(str(s) for s in self.notes))
        set_(self, "face_lines", _as_lines(self.face_lines, len(f)))
        set_(self, "vertex_lines", _as_lines(self.vertex_lines, len(v)))
        set_(self, "normal_lines", _as_lines(self.normal_lines, len(v)))

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])

    @property
    def n_quads(self) -> int:
        return 0 if self.quads is None else int(self.quads.shape[0])

    def used_vertices(self) -> np.ndarray:
        """(V,) bool: vertex is a corner of at least one face (in-range faces only)."""
        f = self.faces.ravel()
        f = f[(f >= 0) & (f < self.n_vertices)]
        return np.bincount(f, minlength=self.n_vertices) > 0

    def bbox_diagonal(self) -> float:
        """Length of the bounding-box diagonal of the vertices used by faces."""
        used = self.used_vertices()
        pts = self.vertices[used] if used.any() else self.vertices
        if len(pts) == 0:
            return 0.0
        return float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))

    @classmethod
    def from_arrays(cls, vertices, faces, normals=None, *, source: str = "") -> Mesh:
        """Mesh from arrays.  ``faces`` may be (F, 3) triangles, (Q, 4) quads or a list of
        3- and 4-vertex polygons (quads are split along the shorter diagonal); without
        ``normals`` they are estimated from the faces (angle-weighted).  Not validated:
        call :func:`validate_mesh`."""
        v = _as_float_rows(vertices, "vertices", source)
        polys, sizes = _polygons(faces, source)
        n = None if normals is None else _as_float_rows(normals, "normals", source)
        if n is not None and n.shape != v.shape:
            raise _err(source, f"normals have shape {n.shape} but vertices {v.shape}")
        return _assemble(v, polys, sizes, n, source=source)


def _polygons(faces, source: str) -> tuple[np.ndarray, np.ndarray]:
    """(P, 4) padded polygon array and (P,) sizes from an array or a list of polygons."""
    if isinstance(faces, np.ndarray) and faces.ndim == 2 and faces.shape[1] in (3, 4):
        a = _as_index_rows(faces, faces.shape[1], "faces", source)
        polys = np.zeros((len(a), 4), dtype=np.int64)
        polys[:, : a.shape[1]] = a
        return polys, np.full(len(a), a.shape[1], dtype=np.int64)
    try:
        lst = [list(p) for p in faces]
    except TypeError:
        raise _err(source, "faces must be an array or a list of polygons") from None
    sizes = np.array([len(p) for p in lst], dtype=np.int64)
    bad = np.nonzero((sizes < 3) | (sizes > 4))[0]
    if len(bad):
        i = int(bad[0])
        raise _err(source, f"face {i}: {_polygon_size_problem(int(sizes[i]))}")
    polys = np.zeros((len(lst), 4), dtype=np.int64)
    for k in (3, 4):
        sel = np.nonzero(sizes == k)[0]
        if len(sel):
            polys[sel, :k] = _as_index_rows([lst[i] for i in sel], k, "faces", source)
    return polys, sizes


def _polygon_size_problem(n: int) -> str:
    if n < 3:
        return f"polygon with only {n} vertices (need 3 or 4)"
    return f"polygon with {n} sides (only triangles and quads are supported)"


def _assemble(
    vertices: np.ndarray,
    polys: np.ndarray,
    sizes: np.ndarray,
    normals: np.ndarray | None,
    *,
    source: str = "",
    poly_lines: np.ndarray | None = None,
    vertex_lines: np.ndarray | None = None,
    normal_lines: np.ndarray | None = None,
    notes: tuple[str, ...] = (),
    index_base: int = 0,
) -> Mesh:
    """Split quads along the shorter diagonal and build a Mesh (not validated)."""
    V = len(vertices)
    valid = np.arange(4)[None, :] < sizes[:, None]
    bad = valid & ((polys < 0) | (polys >= V))
    if bad.any():
        p = int(np.nonzero(bad.any(axis=1))[0][0])
        k = int(np.nonzero(bad[p])[0][0])
        ln = int(poly_lines[p]) if poly_lines is not None else 0
        where = f"face {p} (line {ln})" if ln > 0 else f"face {p}"
        raise _err(
            source,
            f"{where}: vertex index {int(polys[p, k]) + index_base} out of range "
            f"(mesh has {V} vertices)",
        )
    is_quad = sizes == 4
    ntri = 1 + is_quad.astype(np.int64)
    start = np.cumsum(ntri) - ntri
    tris = np.zeros((int(ntri.sum()), 3), dtype=np.int64)
    t = ~is_quad
    tris[start[t]] = polys[t, :3]
    qi = np.nonzero(is_quad)[0]
    quads = polys[qi]
    Q = len(qi)
    face_quads = None
    note_list = list(notes)
    if Q:
        with np.errstate(invalid="ignore"):
            d02 = _norm(vertices[quads[:, 0]] - vertices[quads[:, 2]])
            d13 = _norm(vertices[quads[:, 1]] - vertices[quads[:, 3]])
            # diagonals equal up to rounding (symmetric quads): always 0-2, so the split
            # does not depend on the last bits of the coordinates
            use02 = ~(d13 < d02 * (1.0 - QUAD_TIE))
        first = np.where(use02[:, None], quads[:, [0, 1, 2]], quads[:, [0, 1, 3]])
        second = np.where(use02[:, None], quads[:, [0, 2, 3]], quads[:, [1, 2, 3]])
        tris[start[qi]] = first
        tris[start[qi] + 1] = second
        face_quads = np.full(len(tris), -1, dtype=np.int64)
        face_quads[start[qi]] = np.arange(Q)
        face_quads[start[qi] + 1] = np.arange(Q)
        note_list.append(f"{_count(Q, 'quad')} split into triangles along the shorter diagonal")
    face_lines = None if poly_lines is None else np.repeat(np.asarray(poly_lines), ntri)
    estimated = normals is None
    if estimated:
        normals = estimate_normals(vertices, tris) if len(tris) else np.zeros_like(vertices)
        note_list.append(NOTE_ESTIMATED)
    return Mesh(
        vertices=vertices,
        normals=normals,
        faces=tris,
        normals_estimated=estimated,
        split_quads=Q,
        quads=quads if Q else None,
        source=source,
        notes=tuple(note_list),
        face_lines=face_lines,
        vertex_lines=vertex_lines,
        normal_lines=None if estimated else normal_lines,
        face_quads=face_quads,
    )


# --------------------------------------------------------------------------- geometry


def estimate_normals(vertices, faces) -> np.ndarray:
    """Angle-weighted vertex normals (V, 3): each face's unit normal weighted by its angle
    at the vertex.  Vertices without faces (or whose faces cancel) get a zero vector."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    V = len(v)
    if len(f) == 0:
        return np.zeros((V, 3))
    p = v[f]  # (F, 3, 3)
    with np.errstate(invalid="ignore", divide="ignore"):
        fn = _unit(_cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]))
        acc = np.zeros((V, 3))
        for k in range(3):
            a = p[:, (k + 1) % 3] - p[:, k]
            b = p[:, (k + 2) % 3] - p[:, k]
            ang = np.arctan2(_norm(_cross(a, b)), np.einsum("ij,ij->i", a, b))
            w = fn * ang[:, None]
            for c in range(3):
                acc[:, c] += np.bincount(f[:, k], weights=w[:, c], minlength=V)
    return _unit(acc)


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
    pred = _bfs_forest(F, f1, f2)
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


# --------------------------------------------------------------------------- validation


def validate_mesh(mesh: Mesh) -> Mesh:
    """Check a mesh for the LN construction and return a cleaned copy.

    Raises InputError (one line, naming vertex/face/edge and file line) for: empty mesh,
    non-finite coordinates or normals, zero normals, face indices out of range, repeated
    vertices in a face, zero-area faces, duplicated faces, non-manifold edges (3+ faces),
    non-orientable components, edges whose vertex normals are parallel while the edge is
    not perpendicular to them (no LN boundary curve, Jüttler–Sampoli Lemma 5), and vertex
    normals more than 90° from every adjacent face normal.

    Fixes, with a note: normals normalised; faces re-oriented consistently within each
    connected component (breadth-first from the component's first face), then each
    component turned to agree with the vertex normals (majority of faces), or — for
    estimated normals — closed components turned outward and normals re-estimated.
    Vertices used by no face are kept (indices stay stable) and noted.
    """
    src = mesh.source
    w = _Where(mesh)
    V, F = mesh.n_vertices, mesh.n_faces
    if V == 0:
        raise _err(src, "mesh is empty: no vertices")
    if F == 0:
        raise _err(src, "mesh is empty: no faces")
    verts, faces = mesh.vertices, mesh.faces
    notes = list(mesh.notes)

    bad = ~np.isfinite(verts).all(axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise _err(src, f"{w.v(i)}: coordinate is not finite {_fmt_vec(verts[i])}")
    bad = (faces < 0) | (faces >= V)
    if bad.any():
        f = int(np.argmax(bad.any(axis=1)))
        k = int(np.argmax(bad[f]))
        raise _err(
            src, f"{w.f(f)}: vertex index {int(faces[f, k])} out of range (mesh has {V} vertices)"
        )
    used = np.bincount(faces.ravel(), minlength=V) > 0

    # normals: finite, non-zero, unit
    if mesh.normals_estimated:
        normals = mesh.normals
    else:
        raw = mesh.normals
        fin = np.isfinite(raw).all(axis=1)
        bad = used & ~fin
        if bad.any():
            i = int(np.argmax(bad))
            raise _err(src, f"{w.vn(i)}: normal is not finite {_fmt_vec(raw[i])}")
        with np.errstate(invalid="ignore", over="ignore"):
            length = _norm(np.where(fin[:, None], raw, 0.0))
        bad = used & (length < ZERO_NORMAL)
        if bad.any():
            i = int(np.argmax(bad))
            raise _err(src, f"{w.vn(i)}: zero-length normal {_fmt_vec(raw[i])}")
        normals = _unit(np.where(fin[:, None], raw, 0.0), ZERO_NORMAL)
        # normals that are unit up to rounding are kept bit-exact (exact input stays exact)
        exact = fin & (np.abs(length - 1.0) <= 4 * np.finfo(float).eps)
        normals[exact] = raw[exact]
        k = int(np.count_nonzero(used & (np.abs(length - 1.0) > 1e-6)))
        if k:
            _add_note(notes, f"{_count(k, 'normal')} not of unit length, normalised")

    # degenerate and duplicated faces
    f0, f1, f2 = faces[:, 0], faces[:, 1], faces[:, 2]
    rep = (f0 == f1) | (f1 == f2) | (f2 == f0)
    if rep.any():
        f = int(np.argmax(rep))
        r = int(faces[f, 1] if faces[f, 1] in (faces[f, 0], faces[f, 2]) else faces[f, 0])
        raise _err(src, f"{w.f(f)}: vertex {r} appears twice (degenerate triangle)")
    uv = verts[used]
    diag = float(np.linalg.norm(uv.max(axis=0) - uv.min(axis=0)))
    p0 = verts[f0]
    cross = _cross(verts[f1] - p0, verts[f2] - p0)
    area = 0.5 * _norm(cross)
    bad = area <= AREA_TOL * diag * diag
    if bad.any():
        f = int(np.argmax(bad))
        a, b, c = (int(x) for x in faces[f])
        raise _err(
            src,
            f"{w.f(f)}: zero area (degenerate triangle with vertices {a}, {b}, {c}; "
            f"area {area[f]:.3g}, model size {diag:.6g})",
        )
    srt = np.sort(faces, axis=1)
    order = np.lexsort((srt[:, 2], srt[:, 1], srt[:, 0]))
    s = srt[order]
    dup = np.nonzero((s[1:] == s[:-1]).all(axis=1))[0]
    if len(dup):
        i, j = sorted((int(order[dup[0]]), int(order[dup[0] + 1])))
        raise _err(src, f"{w.f(j)} has the same three vertices as {w.f(i)} (duplicate face)")

    # topology
    edges, face_edges, forward, counts = mesh_edges(faces)
    bad = np.nonzero(counts >= 3)[0]
    if len(bad):
        e = int(bad[0])
        on = np.nonzero((face_edges == e).any(axis=1))[0]
        listed = ", ".join(w.f(int(x)) for x in on[:4]) + (", ..." if len(on) > 4 else "")
        a, b = (int(x) for x in edges[e])
        raise _err(
            src, f"{w.e(a, b)} is shared by {int(counts[e])} faces: {listed} (non-manifold edge)"
        )

    # orientation: consistent per component, then agreeing with the normals
    e2, g1, g2, same = _interior_pairs(face_edges, forward, counts)
    flip, root, bad_pair = _relative_orientation(F, g1, g2, same)
    if bad_pair >= 0:
        a, b = (int(x) for x in edges[e2[bad_pair]])
        raise _err(
            src,
            f"mesh is not orientable (Möbius-like): {w.f(int(g1[bad_pair]))} and "
            f"{w.f(int(g2[bad_pair]))} cannot be oriented consistently across {w.e(a, b)}",
        )
    sign = np.where(flip, -1.0, 1.0)
    if mesh.normals_estimated:
        # closed components outward (positive enclosed volume); open ones keep the
        # orientation of their first face
        vol = sign * np.einsum("ij,ij->i", p0, _cross(verts[f1], verts[f2]))
        open_face = (counts[face_edges] != 2).any(axis=1)
        n_open = np.bincount(root, weights=open_face, minlength=F)
        vol_c = np.bincount(root, weights=vol, minlength=F)
        comp_flip = (n_open == 0) & (vol_c < 0)
    else:
        score = sign * np.einsum("ij,ij->i", cross, normals[f0] + normals[f1] + normals[f2])
        pos = np.bincount(root, weights=score > 0, minlength=F)
        neg = np.bincount(root, weights=score < 0, minlength=F)
        comp_flip = neg > pos
    final = flip ^ comp_flip[root]
    quads = mesh.quads
    if final.any():
        faces = faces.copy()
        faces[final] = faces[final][:, [0, 2, 1]]
        cross[final] *= -1.0
        _add_note(notes, f"{_count(int(final.sum()), 'face')} re-oriented consistently")
        if quads is not None and mesh.face_quads is not None:
            fq = mesh.face_quads
            qflip = np.zeros(len(quads), dtype=bool)
            qflip[fq[final & (fq >= 0)]] = True
            if qflip.any():
                quads = quads.copy()
                quads[qflip] = quads[qflip][:, ::-1]

    if mesh.normals_estimated:
        normals = estimate_normals(verts, faces)
        bad = used & (_norm(normals) == 0)
        if bad.any():
            i = int(np.argmax(bad))
            raise _err(src, f"{w.v(i)}: estimated normal is zero (its faces cancel out)")
        _add_note(notes, NOTE_ESTIMATED)

    # every vertex normal within 90 degrees of at least one adjacent face normal
    fn = _unit(cross)
    dots = np.einsum("fkj,fj->fk", normals[faces], fn)
    ok = np.bincount(faces.ravel(), weights=(dots >= 0).ravel(), minlength=V)
    bad = used & (ok == 0)
    if bad.any():
        i = int(np.argmax(bad))
        nf = int(np.count_nonzero(faces == i))
        raise _err(
            src,
            f"{w.vn(i)}: normal {_fmt_vec(normals[i])} points against all {nf} adjacent "
            f"faces (more than 90° from every face normal)",
        )

    # Jüttler–Sampoli Lemma 5: parallel normals need an edge perpendicular to them
    na, nb = normals[edges[:, 0]], normals[edges[:, 1]]
    d = verts[edges[:, 1]] - verts[edges[:, 0]]
    sin = _norm(_cross(na, nb))
    bad = (sin < PARALLEL_TOL) & (np.abs(np.einsum("ij,ij->i", d, na)) > PARALLEL_TOL * _norm(d))
    if bad.any():
        e = int(np.argmax(bad))
        a, b = (int(x) for x in edges[e])
        raise _err(
            src,
            f"{w.e(a, b)}: the vertex normals are parallel but the edge is not perpendicular "
            f"to them, so no LN boundary curve exists (Jüttler–Sampoli Lemma 5)",
        )

    k = int(V - np.count_nonzero(used))
    if k:
        _add_note(notes, f"{_count(k, 'unused vertex')} ignored")
    return replace(mesh, faces=faces, normals=normals, quads=quads, notes=tuple(notes))


def _add_note(notes: list[str], note: str) -> None:
    if note not in notes:
        notes.append(note)


# --------------------------------------------------------------------------- reading


def read_mesh(path, *, validate: bool = True) -> Mesh:
    """Read an OBJ, PLY or STL file (by extension) and, by default, validate it.

    OBJ: ``v``, ``vn`` and ``f`` lines (``f v``, ``f v/vt``, ``f v//vn``,
    ``f v/vt/vn``, negative indices); other statements are ignored.  PLY: ascii and
    binary, per-vertex ``nx ny nz``.  STL: ascii and binary (needs trimesh).  Without
    normals in the file they are estimated.  Quads are split along the shorter diagonal;
    larger polygons are an error.  Vertices at identical positions are merged (their
    normals must agree)."""
    p = os.fspath(path)
    if not os.path.exists(p):
        raise _err(p, "file not found")
    if os.path.isdir(p):
        raise _err(p, "is a directory, not a mesh file")
    ext = os.path.splitext(p)[1].lower()
    if ext not in (".obj", ".ply", ".stl"):
        raise _err(p, f"unsupported mesh format '{ext}' (use .obj, .ply or .stl)")
    try:
        with open(p, "rb") as fh:
            data = fh.read()
    except OSError as exc:
        raise _err(p, f"cannot read file ({exc.strerror or exc})") from None
    if ext == ".obj":
        mesh = _read_obj(p, data)
    elif ext == ".ply":
        mesh = _read_ply(p, data)
    else:
        mesh = _read_stl(p, data)
    return validate_mesh(mesh) if validate else mesh


def _merge_duplicates(
    source: str,
    vertices: np.ndarray,
    normals: np.ndarray | None,
    has_normal: np.ndarray | None,
    polys: np.ndarray,
    vertex_lines: np.ndarray | None,
    normal_lines: np.ndarray | None,
):
    """Merge vertices at bit-identical positions (first occurrence kept, order kept).
    Their normals (where given) must agree.  Returns the new arrays and the merge count."""
    V = len(vertices)
    if V < 2 or not np.isfinite(vertices).all():
        return vertices, normals, polys, vertex_lines, normal_lines, 0
    _, first, inv = np.unique(vertices + 0.0, axis=0, return_index=True, return_inverse=True)
    inv = inv.reshape(-1)
    G = len(first)
    if G == V:
        return vertices, normals, polys, vertex_lines, normal_lines, 0
    if normals is not None:
        idx = np.nonzero(has_normal)[0]
        grp = inv[idx]
        ug, pos = np.unique(grp, return_index=True)
        rep = np.full(G, -1, dtype=np.int64)
        rep[ug] = idx[pos]  # first vertex with a normal in each group
        with np.errstate(invalid="ignore"):
            un = _unit(normals)
            diff = _norm(un[idx] - un[rep[grp]]) > NORMAL_TOL
        if diff.any():
            j = int(idx[np.argmax(diff)])
            i = int(rep[inv[j]])

            def ref(k):
                ln = 0 if vertex_lines is None else int(vertex_lines[k])
                return f"{k} (line {ln})" if ln > 0 else f"{k}"

            raise _err(
                source,
                f"vertices {ref(i)} and {ref(j)} are at the same position "
                f"{_fmt_vec(vertices[i])} but have different normals "
                f"{_fmt_vec(un[i])} and {_fmt_vec(un[j])}",
            )
        src_n = np.where(rep >= 0, rep, first)
    rank = np.empty(G, dtype=np.int64)
    rank[np.argsort(first)] = np.arange(G)
    remap = rank[inv]
    keep = np.sort(first)
    new_v = vertices[keep]
    new_n = None
    new_nl = None
    if normals is not None:
        order_src = src_n[np.argsort(first)]
        new_n = normals[order_src]
        new_nl = None if normal_lines is None else normal_lines[order_src]
    new_vl = None if vertex_lines is None else vertex_lines[keep]
    return new_v, new_n, remap[polys], new_vl, new_nl, V - G


def _finish(
    source, vertices, vertex_lines, polys, sizes, poly_lines, normals, has_normal, normal_lines
):
    vertices, normals, polys, vertex_lines, normal_lines, merged = _merge_duplicates(
        source, vertices, normals, has_normal, polys, vertex_lines, normal_lines
    )
    notes = (f"{_count(merged, 'duplicate vertex')} merged (same position)",) if merged else ()
    return _assemble(
        vertices,
        polys,
        sizes,
        normals,
        source=source,
        poly_lines=poly_lines,
        vertex_lines=vertex_lines,
        normal_lines=normal_lines,
        notes=notes,
    )


def _decode_text(path: str, data: bytes, what: str) -> str:
    if b"\x00" in data[:65536]:
        raise _err(path, f"not a text {what} file (contains binary data)")
    try:
        return data.decode("utf-8-sig")  # also drops a byte-order mark
    except UnicodeDecodeError:
        return data.decode("latin-1")


_NOT_SLASH = str.maketrans("", "", "0123456789+-")


def _fromstring(text: str, dtype) -> np.ndarray | None:
    """Fast whitespace-separated number parsing; None when anything cannot be read."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            return np.fromstring(text, dtype=dtype, sep=" ")
        except Exception:  # malformed text: the caller falls back to careful parsing
            return None


def _obj_bodies(lines: list[str], idx: np.ndarray, skip: int) -> list[str]:
    """Text after the keyword (``skip`` characters) of the given lines, without comments."""
    out = [lines[i][skip:] for i in idx.tolist()]
    if any("#" in b for b in out):
        out = [b.split("#", 1)[0] for b in out]
    return out


def _obj_vectors(path: str, bodies: list[str], numbers: np.ndarray, kw: str) -> np.ndarray:
    """(n, 3) floats of 'v' or 'vn' lines (extra values such as w or colours ignored)."""
    n = len(bodies)
    if n == 0:
        return np.zeros((0, 3))
    counts = np.fromiter(map(len, map(str.split, bodies)), dtype=np.int64, count=n)
    if counts[0] >= 3 and (counts == counts[0]).all():
        arr = _fromstring(" ".join(bodies), np.float64)
        if arr is not None and arr.size == n * counts[0]:
            return np.ascontiguousarray(arr.reshape(n, counts[0])[:, :3])
    out = np.empty((n, 3))
    for k, b in enumerate(bodies):  # careful path: find and name the bad line
        p = b.split()
        try:
            if len(p) < 3:
                raise ValueError
            out[k] = (float(p[0]), float(p[1]), float(p[2]))
        except ValueError:
            raise _err(
                path, f"line {numbers[k]}: '{kw}' needs 3 numbers, got {b.strip()[:60]!r}"
            ) from None
    return out


def _obj_corners(path: str, bodies: list[str], numbers: np.ndarray):
    """Raw OBJ corner indices of the 'f' lines: sizes (P,), v (C,), vn (C,), has_vn (C,)."""
    P = len(bodies)
    sizes = np.fromiter(map(len, map(str.split, bodies)), dtype=np.int64, count=P)
    bad = np.nonzero((sizes < 3) | (sizes > 4))[0]
    if len(bad):
        k = int(bad[0])
        raise _err(path, f"face {k} (line {numbers[k]}): {_polygon_size_problem(int(sizes[k]))}")
    C = int(sizes.sum())
    if P:
        # fast path: every corner written the same way (v, v/vt, v//vn or v/vt/vn)
        first = bodies[0].split()[0]
        pattern = first.translate(_NOT_SLASH)
        joined = " ".join(bodies)
        if pattern == "":
            same, cols, text = "/" not in joined, 1, joined
        elif pattern == "/":
            same, cols, text = True, 2, joined.replace("/", " ")
        elif pattern == "//" and "//" in first:
            same, cols, text = True, 2, joined.replace("//", " ")
        elif pattern == "//":
            same, cols, text = True, 3, joined.replace("/", " ")
        else:
            same, cols, text = False, 0, ""
        if same and pattern:
            same = set(joined.translate(_NOT_SLASH).split()) == {pattern}
        if same:
            nums = _fromstring(text, np.int64)
            if nums is not None and nums.size == C * cols:
                nums = nums.reshape(C, cols)
                with_vn = pattern == "//"
                vn = nums[:, -1] if with_vn else np.zeros(C, dtype=np.int64)
                return sizes, nums[:, 0].copy(), vn, np.full(C, with_vn)
    v = np.zeros(C, dtype=np.int64)
    vn = np.zeros(C, dtype=np.int64)
    has = np.zeros(C, dtype=bool)
    c = 0
    for k, b in enumerate(bodies):  # careful path: any mix of corner forms, exact errors
        for tok in b.split():
            parts = tok.split("/")
            try:
                if len(parts) > 3:
                    raise ValueError
                v[c] = int(parts[0])
                if len(parts) == 3 and parts[2]:
                    vn[c] = int(parts[2])
                    has[c] = True
                if len(parts) >= 2 and parts[1]:
                    int(parts[1])  # texture index: checked, not used
            except ValueError:
                raise _err(
                    path, f"face {k} (line {numbers[k]}): cannot read corner {tok[:40]!r}"
                ) from None
            c += 1
    return sizes, v, vn, has


def _obj_resolve(path, raw, defined_before, total, face_of, numbers, what, mask=None):
    """OBJ indices (1-based, negative = relative) -> 0-based; errors name face and line."""
    out = np.where(raw > 0, raw - 1, defined_before + raw)
    sel = np.ones(len(raw), dtype=bool) if mask is None else mask
    bad = sel & ((raw == 0) | (out < 0) | (out >= total))
    if bad.any():
        c = int(np.argmax(bad))
        k = int(face_of[c])
        r = int(raw[c])
        if r == 0:
            why = "is invalid (OBJ indices start at 1)"
        elif r < 0:
            why = f"out of range (only {_count(int(defined_before[c]), what)} before it)"
        else:
            why = f"out of range (file has {_count(total, what)})"
        raise _err(path, f"face {k} (line {numbers[k]}): {what} index {r} {why}")
    return out


def _read_obj(path: str, data: bytes) -> Mesh:
    text = _decode_text(path, data, "OBJ")
    lines = text.splitlines()
    line_no = None
    if "\\\n" in text or "\\\r" in text or text.endswith("\\"):
        # line continuations: join the lines, number them by their first line
        joined: list[str] = []
        line_no = []
        pending = None
        for i, s in enumerate(lines):
            if pending is not None:
                s = pending[1] + " " + s
                start = pending[0]
            else:
                start = i + 1
            if s.endswith("\\"):
                pending = (start, s[:-1])
                continue
            pending = None
            joined.append(s)
            line_no.append(start)
        if pending is not None:
            joined.append(pending[1])
            line_no.append(pending[0])
        lines = joined
    if "\n " in text or "\n\t" in text or text[:1] in (" ", "\t"):
        lines = [s.lstrip() for s in lines]
    # classify lines by their first two characters (vectorised)
    heads = np.array([s[:2] for s in lines], dtype="<U2")
    is_v = (heads == "v ") | (heads == "v\t") | (heads == "v")
    is_vn = heads == "vn"
    is_f = (heads == "f ") | (heads == "f\t") | (heads == "f")
    del heads
    # vt, vp, g, o, s, usemtl, mtllib, l, p, comments ...: not needed, ignored
    vidx = np.nonzero(is_v)[0]
    nidx = np.nonzero(is_vn)[0]
    fidx = np.nonzero(is_f)[0]
    fnv = (np.cumsum(is_v) - is_v)[fidx]  # vertices defined before each face
    fnn = (np.cumsum(is_vn) - is_vn)[fidx]
    nums = np.arange(1, len(lines) + 1) if line_no is None else np.asarray(line_no)
    vlines, vnlines, flines = nums[vidx], nums[nidx], nums[fidx]
    vertices = _obj_vectors(path, _obj_bodies(lines, vidx, 1), vlines, "v")
    vn_arr = _obj_vectors(path, _obj_bodies(lines, nidx, 2), vnlines, "vn")
    sizes, raw_v, raw_n, has_n = _obj_corners(path, _obj_bodies(lines, fidx, 1), flines)
    del lines
    V, N = len(vertices), len(vn_arr)
    face_of = np.repeat(np.arange(len(sizes)), sizes)
    cv = _obj_resolve(path, raw_v, fnv[face_of], V, face_of, flines, "vertex")
    cn = _obj_resolve(
        path,
        raw_n,
        fnn[face_of],
        N,
        face_of,
        flines,
        "normal",
        mask=has_n,
    )
    cn[~has_n] = -1
    polys = np.zeros((len(sizes), 4), dtype=np.int64)
    cols = np.arange(len(cv)) - np.repeat(np.cumsum(sizes) - sizes, sizes)
    polys[face_of, cols] = cv

    normals = None
    has_normal = None
    normal_lines = None
    if has_n.any():
        sel = np.nonzero(has_n)[0]
        sv, sn = cv[sel], cn[sel]
        uv, first = np.unique(sv, return_index=True)
        vnidx = np.full(V, -1, dtype=np.int64)
        vnidx[uv] = sn[first]
        with np.errstate(invalid="ignore"):
            un = _unit(vn_arr)
            diff = (sn != vnidx[sv]) & (_norm(un[sn] - un[vnidx[sv]]) > NORMAL_TOL)
        if diff.any():
            c = int(np.argmax(diff))
            vtx = int(sv[c])
            c0 = int(sel[first[np.searchsorted(uv, vtx)]])
            k0, k1 = int(face_of[c0]), int(face_of[sel[c]])
            a, b = int(vnidx[vtx]), int(sn[c])
            raise _err(
                path,
                f"vertex {vtx} (line {vlines[vtx]}) has different normals in different faces: "
                f"normal {a + 1} (line {vnlines[a]}) in face {k0} (line {flines[k0]}) and "
                f"normal {b + 1} (line {vnlines[b]}) in face {k1} (line {flines[k1]})",
            )
        used = np.zeros(V, dtype=bool)
        used[cv] = True
        missing = used & (vnidx < 0)
        if missing.any():
            vtx = int(np.argmax(missing))
            raise _err(
                path,
                f"vertex {vtx} (line {vlines[vtx]}) has no normal although the file gives "
                f"'vn' normals for other vertices",
            )
        has_normal = vnidx >= 0
        normals = np.zeros((V, 3))
        normals[has_normal] = vn_arr[vnidx[has_normal]]
        normal_lines = np.zeros(V, dtype=np.int64)
        normal_lines[has_normal] = vnlines[vnidx[has_normal]]
    return _finish(path, vertices, vlines, polys, sizes, flines, normals, has_normal, normal_lines)


_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip

_STRUCT = {"i1": "b", "u1": "B", "i2": "h", "u2": "H", "i4": "i", "u4": "I", "f4": "f", "f8": "d"}

_PLY_NORMAL_NAMES = (("nx", "ny", "nz"), ("normal_x", "normal_y", "normal_z"))


def _read_ply(path: str, data: bytes) -> Mesh:
    if not data.startswith(b"ply"):
        raise _err(path, "not a PLY file (it does not start with 'ply')")
    m = re.search(rb"end_header[ \t]*\r?\n", data)
    if m is None:
        raise _err(path, "PLY header has no 'end_header' line")
    hlines = data[: m.end()].decode("latin-1").splitlines()
    fmt = None
    elements: list = []  # [name, count, props, line]
    for ln, line in enumerate(hlines, 1):
        p = line.split()
        if not p or p[0] in ("ply", "comment", "obj_info", "end_header"):
            continue
        if p[0] == "format" and len(p) >= 2:
            fmt = p[1]
            if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
                raise _err(path, f"line {ln}: unknown PLY format '{fmt}'")
        elif p[0] == "element" and len(p) == 3:
            try:
                elements.append([p[1], int(p[2]), [], ln])
            except ValueError:
                raise _err(path, f"line {ln}: bad element count {p[2]!r}") from None
        elif p[0] == "property" and elements:
            if len(p) == 5 and p[1] == "list" and p[2] in _PLY_TYPES and p[3] in _PLY_TYPES:
                elements[-1][2].append((p[4], _PLY_TYPES[p[2]], _PLY_TYPES[p[3]]))
            elif len(p) == 3 and p[1] in _PLY_TYPES:
                elements[-1][2].append((p[2], _PLY_TYPES[p[1]], None))
            else:
                raise _err(path, f"line {ln}: cannot read PLY property {line.strip()[:60]!r}")
        else:
            raise _err(path, f"line {ln}: unexpected PLY header line {line.strip()[:60]!r}")
    if fmt is None:
        raise _err(path, "PLY header has no 'format' line")
    names = [e[0] for e in elements]
    if "vertex" not in names:
        raise _err(path, "PLY file has no 'vertex' element")
    if fmt == "ascii":
        values, lines_of = _ply_ascii_body(path, data[m.end() :], elements, len(hlines))
    else:
        bo = "<" if fmt == "binary_little_endian" else ">"
        values, lines_of = _ply_binary_body(path, data, m.end(), elements, bo)

    vprops = values["vertex"]
    for c in "xyz":
        if c not in vprops:
            raise _err(path, f"PLY vertex element has no '{c}' property")
    vertices = np.stack([np.asarray(vprops[c], dtype=np.float64) for c in "xyz"], axis=1)
    V = len(vertices)
    normals = None
    for trio in _PLY_NORMAL_NAMES:
        present = [c in vprops for c in trio]
        if all(present):
            normals = np.stack([np.asarray(vprops[c], dtype=np.float64) for c in trio], axis=1)
            break
        if any(present):
            raise _err(path, f"PLY vertex normals incomplete: need all of {', '.join(trio)}")
    vertex_lines = lines_of.get("vertex")

    polys = np.zeros((0, 4), dtype=np.int64)
    sizes = np.zeros(0, dtype=np.int64)
    poly_lines = None
    if "face" in values:
        fprops = values["face"]
        key = next((k for k in ("vertex_indices", "vertex_index") if k in fprops), None)
        if key is None:
            key = next((k for k, v in fprops.items() if isinstance(v, list)), None)
        if key is None:
            raise _err(path, "PLY face element has no vertex index list")
        lists = fprops[key]
        poly_lines = lines_of.get("face")
        sizes = np.array([len(x) for x in lists], dtype=np.int64)
        bad = np.nonzero((sizes < 3) | (sizes > 4))[0]
        if len(bad):
            k = int(bad[0])
            where = f"face {k} (line {poly_lines[k]})" if poly_lines is not None else f"face {k}"
            raise _err(path, f"{where}: {_polygon_size_problem(int(sizes[k]))}")
        polys = np.zeros((len(lists), 4), dtype=np.int64)
        uniform = getattr(lists, "array", None)
        if uniform is not None:
            polys[:, : uniform.shape[1]] = uniform
        else:
            for k in (3, 4):
                sel = np.nonzero(sizes == k)[0]
                if len(sel):
                    polys[sel, :k] = np.array([lists[i] for i in sel], dtype=np.int64)
        bad = (np.arange(4)[None, :] < sizes[:, None]) & ((polys < 0) | (polys >= V))
        if bad.any():
            k = int(np.argmax(bad.any(axis=1)))
            c = int(np.argmax(bad[k]))
            where = f"face {k} (line {poly_lines[k]})" if poly_lines is not None else f"face {k}"
            raise _err(
                path,
                f"{where}: vertex index {int(polys[k, c])} out of range (file has {V} vertices)",
            )
    has_normal = None if normals is None else np.ones(V, dtype=bool)
    return _finish(
        path,
        vertices,
        vertex_lines,
        polys,
        sizes,
        poly_lines,
        normals,
        has_normal,
        vertex_lines if normals is not None else None,
    )


class _Lists(list):
    """List of per-record index lists; ``array`` holds them as one 2-D array when all
    records have the same length (fast path), else None."""

    array: np.ndarray | None = None


def _ply_ascii_body(path, body: bytes, elements, n_header_lines):
    lines = body.decode("latin-1").splitlines()
    numbers = [n_header_lines + 1 + i for i in range(len(lines))]
    if any(not s.strip() for s in lines):
        keep = [i for i, s in enumerate(lines) if s.strip()]
        lines = [lines[i] for i in keep]
        numbers = [numbers[i] for i in keep]
    values: dict = {}
    lines_of: dict = {}
    pos = 0
    for name, count, props, hl in elements:
        if pos + count > len(lines):
            raise _err(
                path,
                f"PLY file ends early: element '{name}' (line {hl}) needs {count} lines, "
                f"{len(lines) - pos} left",
            )
        block = lines[pos : pos + count]
        lines_of[name] = np.array(numbers[pos : pos + count], dtype=np.int64)
        out: dict = {}
        if all(p[2] is None for p in props):
            toks = " ".join(block).split()
            arr = None
            if len(toks) == count * len(props):
                try:
                    arr = np.array(toks, dtype=np.float64).reshape(count, len(props))
                except ValueError:
                    arr = None
            if arr is None:
                _ply_ascii_find_bad(path, block, numbers[pos:], len(props), name)
            for j, p in enumerate(props):
                out[p[0]] = arr[:, j]
        else:
            cols: list = [_Lists() if p[2] is not None else [] for p in props]
            for i, s in enumerate(block):
                t = s.split()
                q = 0
                try:
                    for j, p in enumerate(props):
                        if p[2] is None:
                            cols[j].append(float(t[q]))
                            q += 1
                        else:
                            n = int(t[q])
                            if n < 0 or q + 1 + n > len(t):
                                raise ValueError
                            cols[j].append([int(x) for x in t[q + 1 : q + 1 + n]])
                            q += 1 + n
                except (ValueError, IndexError):
                    raise _err(
                        path,
                        f"{name} {i} (line {numbers[pos + i]}): cannot read {s.strip()[:60]!r}",
                    ) from None
            for j, p in enumerate(props):
                out[p[0]] = cols[j] if p[2] is not None else np.array(cols[j])
        values[name] = out
        pos += count
    return values, lines_of


def _ply_ascii_find_bad(path, block, numbers, n, name):
    for i, s in enumerate(block):
        t = s.split()
        try:
            [float(x) for x in t]
            ok = len(t) == n
        except ValueError:
            ok = False
        if not ok:
            raise _err(
                path,
                f"{name} {i} (line {numbers[i]}): expected {n} numbers, got {s.strip()[:60]!r}",
            )
    raise _err(path, f"PLY element '{name}' cannot be read")  # pragma: no cover


def _ply_binary_body(path, data: bytes, pos: int, elements, bo: str):
    values: dict = {}
    for name, count, props, hl in elements:
        out: dict = {}
        if count == 0:
            for p in props:
                out[p[0]] = np.zeros(0) if p[2] is None else _Lists()
            values[name] = out
            continue
        lens: list = []
        q = pos
        try:
            for p in props:  # list lengths of the first record
                if p[2] is None:
                    q += int(p[1][1])
                else:
                    n = int(np.frombuffer(data, bo + p[1], 1, q)[0])
                    lens.append(n)
                    q += int(p[1][1]) + n * int(p[2][1])
        except ValueError:
            raise _err(path, f"PLY file ends early in element '{name}' (line {hl})") from None
        fields = []
        li = iter(lens)
        for j, p in enumerate(props):
            if p[2] is None:
                fields.append((f"p{j}", bo + p[1]))
            else:
                n = next(li)
                fields.append((f"c{j}", bo + p[1]))
                fields.append((f"p{j}", bo + p[2], (n,)))
        dt = np.dtype(fields)
        arr = None
        if pos + count * dt.itemsize <= len(data):
            arr = np.frombuffer(data, dt, count, pos)
            li = iter(lens)
            for j, p in enumerate(props):
                if p[2] is not None and not (arr[f"c{j}"] == next(li)).all():
                    arr = None
                    break
        if arr is not None:
            for j, p in enumerate(props):
                if p[2] is None:
                    out[p[0]] = arr[f"p{j}"]
                else:
                    lst = _Lists(arr[f"p{j}"].tolist())
                    lst.array = arr[f"p{j}"].astype(np.int64)
                    out[p[0]] = lst
            pos += count * dt.itemsize
        else:  # records of different lengths: read them one by one
            cols: list = [_Lists() if p[2] is not None else [] for p in props]
            units = [
                (struct.Struct(bo + _STRUCT[p[1]]), None if p[2] is None else np.dtype(bo + p[2]))
                for p in props
            ]
            try:
                for _ in range(count):
                    for j, (st, it) in enumerate(units):
                        (val,) = st.unpack_from(data, pos)
                        pos += st.size
                        if it is None:
                            cols[j].append(val)
                        else:
                            if val < 0:
                                raise ValueError
                            cols[j].append(np.frombuffer(data, it, val, pos).tolist())
                            pos += val * it.itemsize
            except (struct.error, ValueError):
                raise _err(
                    path, f"PLY file ends early or is corrupt in element '{name}' (line {hl})"
                ) from None
            for j, p in enumerate(props):
                out[p[0]] = np.array(cols[j]) if p[2] is None else cols[j]
        values[name] = out
    return values, {}


def _read_stl(path: str, data: bytes) -> Mesh:
    try:
        import trimesh
    except ImportError:
        raise _err(path, "reading STL files needs the 'trimesh' package") from None
    try:
        tm = trimesh.load(io.BytesIO(data), file_type="stl", process=False, force="mesh")
        vertices = np.asarray(tm.vertices, dtype=np.float64).reshape(-1, 3)
        faces = np.asarray(tm.faces, dtype=np.int64).reshape(-1, 3)
    except Exception as exc:  # trimesh raises many kinds of errors for broken files
        raise _err(path, f"cannot read STL file ({type(exc).__name__}: {exc})") from None
    if len(faces) == 0:
        raise _err(path, "no triangles found (not an STL file, or an empty one)")
    polys = np.zeros((len(faces), 4), dtype=np.int64)
    polys[:, :3] = faces
    sizes = np.full(len(faces), 3, dtype=np.int64)
    vertices, _, polys, _, _, _ = _merge_duplicates(path, vertices, None, None, polys, None, None)
    return _assemble(vertices, polys, sizes, None, source=path)


# --------------------------------------------------------------------------- writing


def _atomic_write(path, payload: bytes) -> None:
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", dir=directory)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(payload)
        try:
            mode = os.stat(path).st_mode & 0o777
        except OSError:
            mode = 0o644
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _output_polygons(mesh: Mesh, keep_quads: bool):
    """(P, 4) polygons and (P,) sizes in face order, quads written once where kept."""
    faces = mesh.faces
    fq = mesh.face_quads
    if not keep_quads or mesh.quads is None or fq is None:
        polys = np.zeros((len(faces), 4), dtype=np.int64)
        polys[:, :3] = faces
        return polys, np.full(len(faces), 3, dtype=np.int64)
    is_q = fq >= 0
    first = np.ones(len(faces), dtype=bool)
    first[1:] = ~(is_q[1:] & (fq[1:] == fq[:-1]))
    keep = np.nonzero(first)[0]
    polys = np.zeros((len(keep), 4), dtype=np.int64)
    polys[:, :3] = faces[keep]
    kq = fq[keep] >= 0
    polys[kq] = mesh.quads[fq[keep][kq]]
    sizes = np.where(kq, 4, 3).astype(np.int64)
    return polys, sizes


def _comment_lines(prefix: str, comment: str) -> list[str]:
    return [f"{prefix}{s}".rstrip() for s in comment.splitlines()] if comment else []


def write_obj(path, mesh: Mesh, *, keep_quads: bool = True, comment: str = "") -> None:
    """Write ``v``, ``vn`` (one per vertex, same index) and ``f a//a b//b c//c`` lines,
    with exact (shortest round-trip) numbers; quads of the input are written as quads when
    ``keep_quads``.  Atomic: a temporary file is renamed over ``path``."""
    out = _comment_lines("# ", comment)
    out += [f"v {x!r} {y!r} {z!r}" for x, y, z in mesh.vertices.tolist()]
    out += [f"vn {x!r} {y!r} {z!r}" for x, y, z in mesh.normals.tolist()]
    polys, sizes = _output_polygons(mesh, keep_quads)
    p1 = (polys + 1).tolist()
    for row, n in zip(p1, sizes.tolist(), strict=True):
        out.append("f " + " ".join(f"{i}//{i}" for i in row[:n]))
    _atomic_write(path, ("\n".join(out) + "\n").encode("utf-8"))


def write_ply(
    path, mesh: Mesh, *, binary: bool = True, keep_quads: bool = True, comment: str = ""
) -> None:
    """Write a PLY file with double x y z nx ny nz per vertex and ``vertex_indices`` faces
    (binary little endian by default, or ascii).  Atomic."""
    polys, sizes = _output_polygons(mesh, keep_quads)
    head = ["ply", "format " + ("binary_little_endian 1.0" if binary else "ascii 1.0")]
    head += _comment_lines("comment ", comment)
    head += [f"element vertex {mesh.n_vertices}"]
    head += [f"property double {c}" for c in ("x", "y", "z", "nx", "ny", "nz")]
    head += [f"element face {len(polys)}", "property list uchar int vertex_indices"]
    head += ["end_header"]
    header = ("\n".join(head) + "\n").encode("ascii")
    vn = np.concatenate([mesh.vertices, mesh.normals], axis=1)
    if binary:
        vbytes = vn.astype("<f8").tobytes()
        rec = 1 + 4 * sizes
        offs = np.cumsum(rec) - rec
        buf = np.zeros(int(rec.sum()), dtype=np.uint8)
        buf[offs] = sizes
        ib = polys.astype("<i4").view(np.uint8).reshape(len(polys), 16)
        mask = np.arange(16)[None, :] < 4 * sizes[:, None]
        where = offs[:, None] + 1 + np.arange(16)[None, :]
        buf[where[mask]] = ib[mask]
        payload = header + vbytes + buf.tobytes()
    else:
        lines = [" ".join(repr(x) for x in row) for row in vn.tolist()]
        lines += [
            f"{n} " + " ".join(str(i) for i in row[:n])
            for row, n in zip(polys.tolist(), sizes.tolist(), strict=True)
        ]
        payload = header + ("\n".join(lines) + "\n").encode("ascii")
    _atomic_write(path, payload)
