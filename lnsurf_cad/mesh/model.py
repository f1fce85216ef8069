"""The :class:`Mesh` dataclass and its assembly from polygons (quads split into triangles)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .messages import _count, _err, _fmt_vec
from .normals import NOTE_ESTIMATED, estimate_normals
from .tolerances import QUAD_TIE
from .vectors import _norm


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
        corner_normals: (F, 3, 3) unit normal of every face corner, or None when every
            corner uses its vertex's normal.  Set by :func:`lnsurf_cad.mesh.clean_mesh`
            where a vertex has several normals (a crease): each side of the crease uses
            its own normal there.
        cleaned: the mesh is the output of :func:`lnsurf_cad.mesh.clean_mesh`.
        normal_estimate: (F, 3, 3) the corner normals before they were chosen for the edge
            curves (:mod:`lnsurf_cad.mesh.normal_fit`), or None: the build falls back to
            them around elements that fold.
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
    corner_normals: np.ndarray | None = None
    cleaned: bool = False
    normal_estimate: np.ndarray | None = None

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
        if self.corner_normals is not None:
            cn = np.asarray(self.corner_normals, dtype=np.float64)
            if cn.shape != (len(f), 3, 3):
                raise _err(src, f"corner normals have shape {cn.shape}, need {(len(f), 3, 3)}")
            set_(self, "corner_normals", np.ascontiguousarray(cn))
        set_(self, "cleaned", bool(self.cleaned))
        if self.normal_estimate is not None:
            ne = np.asarray(self.normal_estimate, dtype=np.float64)
            if ne.shape != (len(f), 3, 3):
                raise _err(src, f"normal estimate has shape {ne.shape}, need {(len(f), 3, 3)}")
            set_(self, "normal_estimate", np.ascontiguousarray(ne))

    def face_corner_normals(self) -> np.ndarray:
        """(F, 3, 3) the normal used at every face corner (its own, or its vertex's)."""
        if self.corner_normals is not None:
            return self.corner_normals
        return self.normals[self.faces]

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
