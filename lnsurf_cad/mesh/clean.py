"""Cleaning a mesh as read: what can be repaired is repaired and reported, never silently.

:func:`clean_mesh` turns the meshes that real files hold (scans, MeshLab/Blender exports,
tessellated CAD parts) into the input of the LN construction.  It is a short sequence of
stages over one :class:`_Cleaning` state:

1. :func:`_check` -- what cannot be repaired is an error with one line naming it: empty
   mesh, non-finite coordinates or normals, zero normals, indices out of range;
2. :func:`_merge_positions` -- vertices closer than ``MERGE_TOL`` × model size are one
   vertex (texture seams split them in OBJ files, CAD exporters write one copy per
   face); the normals they carried stay with the face corners, so a vertex whose
   copies had different normals becomes a crease vertex;
3. :func:`_drop_faces` -- faces whose corners merged, faces of zero area and duplicate
   faces (the same three vertices, in either orientation) are removed;
4. :func:`_sheets` -- edges with three or more faces are cut, and every vertex is split
   into one copy per fan of faces still connected around it: non-manifold edges and
   vertices become manifold sheets that touch;
5. :func:`_orient` -- faces are oriented consistently per component, then to agree with
   the given normals (or outward, for closed components with estimated normals);
6. :func:`_creases` -- the corners around a vertex are grouped into *wedges*: corners
   joined across an edge where the two faces have the same normal at that vertex (given
   per-corner normals), or where the dihedral angle is below ``crease_angle``
   (estimated normals).  A vertex with several wedges is a crease vertex; an edge whose
   faces are in different wedges at either end is a crease edge.  Estimated normals are
   computed per wedge (angle-weighted; smooth vertices refined by the quadric fit of
   :mod:`.normals`);
   given normals that face away from their faces, or stand edge-on to them, are replaced
   by estimates (:func:`_reversed_given_normals`), and a side whose given normal is far
   from its faces while another side's normal fits them joins that side
   (:func:`_stray_given_normals`: OCCT's normals at the collapsed corners of CAD faces);
7. :func:`_fit_normals` -- estimated normals (and given ones when ``normal_tol`` is
   passed) are moved within ``normal_tol`` so that the chords of the smooth edges make
   equal angles with the two tangent planes (:mod:`.normal_fit`); the largest change is
   reported;
8. :func:`_check_normals` -- a normal more than 90° from every face of its wedge is an
   error (the data contradict the faces);
9. :func:`_drop_unused` -- vertices used by no face are removed.

The result is a :class:`~lnsurf_cad.mesh.Mesh` with ``corner_normals`` (one unit normal
per face corner) and ``cleaned=True``; each repair adds a note.  ``strict=True`` keeps
the refusals of :func:`~lnsurf_cad.mesh.validate_mesh` instead (``--strict-input``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .messages import _count, _err, _fmt_vec
from .model import Mesh
from .normal_fit import ESTIMATED_NORMAL_TOL, fit_normals
from .normals import NOTE_ESTIMATED, estimate_normals
from .tolerances import AREA_TOL, NORMAL_TOL, ZERO_NORMAL
from .topology import _interior_pairs, _relative_orientation, edge_face_table, mesh_edges
from .vectors import _cross, _norm, _unit

#: Vertices closer than this × the bounding-box diagonal are merged into one.
MERGE_TOL = 1e-9
#: Default crease angle (degrees) for meshes without normals: a dihedral angle above it
#: is a crease.  60° keeps coarse tessellations of round parts smooth (8 facets per
#: circle meet at 45°) and cuts the right angles of machined parts.
CREASE_ANGLE = 60.0
#: Given normals of one vertex that differ by less than this (degrees) are one normal
#: (their mean): such a "crease" is below the accuracy of the data (G¹ joints of CAD
#: faces differ by 0.01–0.5° in their tessellations), and its curve direction
#: m_A × m_B would be noise.  The change of the normals is reported.
SMOOTH_ANGLE = 1.0


@dataclass
class _Cleaning:
    """Working arrays of the cleaning stages (faces and corners are edited in place)."""

    source: str
    vertices: np.ndarray
    faces: np.ndarray
    corner_normals: np.ndarray | None  # None: estimated later
    face_lines: np.ndarray | None
    vertex_lines: np.ndarray | None
    normal_lines: np.ndarray | None
    notes: list[str] = field(default_factory=list)
    diag: float = 0.0
    wedge: np.ndarray | None = None  # (F, 3) wedge index of every corner
    n_wedges: int = 0
    unused_before: int = 0  # vertices used by no face in the input
    topology_changed: bool = False  # faces removed, vertices merged or split
    quads: np.ndarray | None = None  # (Q, 4) input quads (kept while the topology is)
    face_quads: np.ndarray | None = None
    normal_estimate: np.ndarray | None = None  # corner normals before _fit_normals

    def where_face(self, f: int) -> str:
        ln = 0 if self.face_lines is None else int(self.face_lines[f])
        return f"face {f} (line {ln})" if ln > 0 else f"face {f}"

    def where_vertex(self, v: int, normal: bool = False) -> str:
        ln = 0 if self.vertex_lines is None else int(self.vertex_lines[v])
        nl = 0 if (not normal or self.normal_lines is None) else int(self.normal_lines[v])
        extra = ([f"line {ln}"] if ln > 0 else []) + (
            [f"normal line {nl}"] if nl > 0 and nl != ln else [])
        return f"vertex {v} ({', '.join(extra)})" if extra else f"vertex {v}"

    def keep_faces(self, keep: np.ndarray) -> None:
        self.faces = self.faces[keep]
        if self.corner_normals is not None:
            self.corner_normals = self.corner_normals[keep]
        if self.face_lines is not None:
            self.face_lines = self.face_lines[keep]


def clean_mesh(mesh: Mesh, *, crease_angle: float = CREASE_ANGLE, strict: bool = False,
               smooth_angle: float = SMOOTH_ANGLE, normal_tol: float | None = None) -> Mesh:
    """Repair a mesh for the LN construction and report every change in its notes.

    Args:
        mesh: a mesh as read (:func:`lnsurf_cad.mesh.read_mesh` with ``validate=False``)
            or built from arrays; vertices at one position with different normals are
            allowed (split normals at creases).
        crease_angle: for estimated normals, the dihedral angle (degrees) above which an
            edge is a crease.
        smooth_angle: given normals of one vertex closer than this (degrees) are joined
            into one (their mean; the change is reported).
        strict: refuse instead of repairing (:func:`~lnsurf_cad.mesh.validate_mesh`).
        normal_tol: largest change (degrees) of a normal chosen for the edge curves
            (:mod:`.normal_fit`); None: ``ESTIMATED_NORMAL_TOL`` for estimated normals,
            0 (exact) for given ones.

    Returns:
        The cleaned :class:`Mesh` (``cleaned=True``, ``corner_normals`` set).

    Raises:
        InputError: one line naming what cannot be repaired and where.
    """
    if mesh.cleaned:
        return mesh
    if strict:
        from .validate import validate_mesh

        return validate_mesh(mesh)
    st = _Cleaning(
        source=mesh.source,
        vertices=mesh.vertices,
        faces=mesh.faces.copy(),
        corner_normals=None if mesh.normals_estimated else mesh.face_corner_normals().copy(),
        face_lines=mesh.face_lines,
        vertex_lines=mesh.vertex_lines,
        normal_lines=mesh.normal_lines,
        notes=[n for n in mesh.notes if n != NOTE_ESTIMATED],
        quads=mesh.quads,
        face_quads=mesh.face_quads,
    )
    _check(st, mesh)
    _merge_positions(st)
    _drop_faces(st)
    _sheets(st)
    _orient(st, estimated=mesh.normals_estimated)
    if mesh.normals_estimated:
        _flip_fold_overs(st)
    _drop_boundary_flaps(st)
    _creases(st, estimated=mesh.normals_estimated, crease_angle=crease_angle,
             smooth_angle=smooth_angle)
    if not mesh.normals_estimated:
        replaced = _reversed_given_normals(st)
        if _stray_given_normals(st) or replaced:  # sides with close normals now join
            _creases(st, estimated=False, crease_angle=crease_angle, smooth_angle=smooth_angle)
    _crease_note(st, estimated=mesh.normals_estimated, crease_angle=crease_angle)
    if normal_tol is None:
        normal_tol = ESTIMATED_NORMAL_TOL if mesh.normals_estimated else 0.0
    _fit_normals(st, normal_tol, estimated=mesh.normals_estimated)
    _check_normals(st)
    _drop_unused(st)
    normals = np.zeros_like(st.vertices)
    normals[st.faces.ravel()] = st.corner_normals.reshape(-1, 3)  # one of the vertex's normals
    quads_kept = mesh.quads is not None and not st.topology_changed
    return Mesh(
        vertices=st.vertices,
        normals=normals,
        faces=st.faces,
        normals_estimated=mesh.normals_estimated,
        split_quads=mesh.split_quads,
        quads=st.quads if quads_kept else None,
        face_quads=st.face_quads if quads_kept else None,
        source=mesh.source,
        notes=tuple(st.notes),
        face_lines=st.face_lines,
        vertex_lines=st.vertex_lines,
        normal_lines=st.normal_lines,
        corner_normals=st.corner_normals,
        cleaned=True,
        normal_estimate=st.normal_estimate,
    )


# ---------------------------------------------------------------- stages


def _check(st: _Cleaning, mesh: Mesh) -> None:
    """Errors that no repair can fix."""
    V, F = len(st.vertices), len(st.faces)
    if V == 0:
        raise _err(st.source, "mesh is empty: no vertices")
    if F == 0:
        raise _err(st.source, "mesh is empty: no faces")
    bad = (st.faces < 0) | (st.faces >= V)
    if bad.any():
        f = int(np.argmax(bad.any(axis=1)))
        k = int(np.argmax(bad[f]))
        raise _err(st.source, f"{st.where_face(f)}: vertex index {int(st.faces[f, k])} out of "
                   f"range (mesh has {V} vertices)")
    used = np.bincount(st.faces.ravel(), minlength=V) > 0
    bad = used & ~np.isfinite(st.vertices).all(axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise _err(st.source, f"{st.where_vertex(i)}: coordinate is not finite "
                   f"{_fmt_vec(st.vertices[i])}")
    st.unused_before = int(V - used.sum())
    uv = st.vertices[used]
    st.diag = float(np.linalg.norm(uv.max(axis=0) - uv.min(axis=0)))
    if st.corner_normals is None:
        return
    cn = st.corner_normals
    fin = np.isfinite(cn).all(axis=2)
    with np.errstate(invalid="ignore", over="ignore"):
        length = np.where(fin, np.linalg.norm(np.where(fin[..., None], cn, 0.0), axis=2), 0.0)
    for bad, what in ((~fin, "normal is not finite"), (length < ZERO_NORMAL, "zero-length normal")):
        if bad.any():
            f, k = (int(x) for x in np.argwhere(bad)[0])
            v = int(st.faces[f, k])
            raise _err(st.source, f"{st.where_vertex(v, normal=True)}: {what} "
                       f"{_fmt_vec(cn[f, k])}")
    off = np.abs(length - 1.0) > 1e-6
    if off.any():
        n = len(np.unique(st.faces[off]))
        st.notes.append(f"{_count(n, 'normal')} not of unit length, normalised")
    exact = np.abs(length - 1.0) <= 4 * np.finfo(float).eps  # keep exact input bit-exact
    st.corner_normals = np.where(exact[..., None], cn, cn / np.maximum(length, 1e-300)[..., None])


def _merge_positions(st: _Cleaning) -> None:
    """Merge vertices closer than MERGE_TOL × size (connected components of close pairs);
    the first vertex of each group keeps its place."""
    V = len(st.vertices)
    used = np.bincount(st.faces.ravel(), minlength=V) > 0
    tol = MERGE_TOL * max(st.diag, 1e-300)
    try:
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components
        from scipy.spatial import cKDTree
    except ImportError:  # pragma: no cover - scipy is a dependency; exact merge without it
        _, first, inv = np.unique(st.vertices + 0.0, axis=0, return_index=True,
                                  return_inverse=True)
        rep = first[inv.reshape(-1)]
    else:
        idx = np.nonzero(used)[0]
        pairs = cKDTree(st.vertices[idx]).query_pairs(tol, output_type="ndarray")
        if len(pairs) == 0:
            return
        g = coo_matrix((np.ones(len(pairs)), (idx[pairs[:, 0]], idx[pairs[:, 1]])), shape=(V, V))
        _, label = connected_components(g, directed=False)
        first = np.full(label.max() + 1, V)
        np.minimum.at(first, label, np.arange(V))
        rep = first[label]
    merged = int(np.count_nonzero(used & (rep != np.arange(V))))
    if merged == 0:
        return
    st.faces = rep[st.faces]
    st.topology_changed = True
    st.notes.append(f"{_count(merged, 'coincident vertex', 'coincident vertices')} merged")


def _drop_faces(st: _Cleaning) -> None:
    """Remove collapsed, zero-area and duplicate faces."""
    f = st.faces
    collapsed = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 2] == f[:, 0])
    p = st.vertices[f]
    area = 0.5 * _norm(_cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]))
    flat = ~collapsed & (area <= AREA_TOL * st.diag * st.diag)
    srt = np.sort(f, axis=1)
    _, first = np.unique(srt, axis=0, return_index=True)
    dup = np.ones(len(f), dtype=bool)
    dup[first] = False
    dup &= ~collapsed & ~flat
    for mask, one, many in (
        (collapsed, "degenerate face (its corners coincide)",
         "degenerate faces (their corners coincide)"),
        (flat, "zero-area face", "zero-area faces"),
        (dup, "duplicate face", "duplicate faces"),
    ):
        n = int(mask.sum())
        if n:
            st.notes.append(f"{n} {one if n == 1 else many} removed")
    drop = collapsed | flat | dup
    if drop.all():
        why = "its corners coincide" if collapsed[0] else "zero area"
        raise _err(st.source, f"mesh is empty: every face is degenerate ({st.where_face(0)}: "
                   f"{why})")
    if drop.any():
        st.keep_faces(~drop)
        st.topology_changed = True


def _corner_graph(faces, join):
    """Corners (F·3 nodes, corner (f, k) = 3f + k) joined across interior edges.

    Args:
        faces: (F, 3) triangles.
        join: callable(f1, k1, f2, k2) -> bool mask, whether the corners of two faces
            at a shared vertex are joined (both faces on the same manifold edge).

    Returns:
        (labels (F·3,), count) connected components.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    edges, face_edges, forward, counts = mesh_edges(faces)
    e2, g1, g2, _same = _interior_pairs(face_edges, forward, counts)
    rows, cols = [], []
    for end in (0, 1):
        v = edges[e2, end]
        k1 = np.argmax(faces[g1] == v[:, None], axis=1)
        k2 = np.argmax(faces[g2] == v[:, None], axis=1)
        ok = join(g1, k1, g2, k2)
        rows.append(3 * g1[ok] + k1[ok])
        cols.append(3 * g2[ok] + k2[ok])
    r, c = np.concatenate(rows), np.concatenate(cols)
    n = 3 * len(faces)
    g = coo_matrix((np.ones(len(r)), (r, c)), shape=(n, n))
    return connected_components(g, directed=False)[::-1]


def _sheets(st: _Cleaning) -> None:
    """Cut edges with 3+ faces; split every vertex into one copy per fan of faces joined
    around it through manifold edges (non-manifold edges and vertices -> sheets)."""
    _, _, _, counts = mesh_edges(st.faces)
    n_nm = int(np.count_nonzero(counts > 2))
    labels, _n = _corner_graph(st.faces, lambda *a: np.ones(len(a[0]), dtype=bool))
    corner_v = st.faces.ravel()
    # one copy per (vertex, fan); the fan with the lowest corner keeps the vertex index
    key = labels
    uniq, first_corner, inv = np.unique(key, return_index=True, return_inverse=True)
    fan_v = corner_v[first_corner]
    order = np.lexsort((first_corner, fan_v))
    lead = np.zeros(len(uniq), dtype=bool)
    lead[order[np.r_[True, fan_v[order][1:] != fan_v[order][:-1]]]] = True
    if lead.all():
        if n_nm:  # pragma: no cover - a cut edge always splits a vertex
            st.notes.append(f"{_count(n_nm, 'non-manifold edge')} split into manifold sheets")
        return
    extra = np.nonzero(~lead)[0]
    extra = extra[np.argsort(first_corner[extra], kind="stable")]
    V = len(st.vertices)
    new_v = fan_v.copy()
    new_v[extra] = V + np.arange(len(extra))
    src = fan_v[extra]
    st.vertices = np.concatenate([st.vertices, st.vertices[src]])
    if st.vertex_lines is not None:
        st.vertex_lines = np.concatenate([st.vertex_lines, st.vertex_lines[src]])
    if st.normal_lines is not None:
        st.normal_lines = np.concatenate([st.normal_lines, st.normal_lines[src]])
    st.faces = new_v[inv.reshape(-1)].reshape(-1, 3)
    st.topology_changed = True
    what = []
    if n_nm:
        what.append(_count(n_nm, "non-manifold edge"))
    n_v = len(np.unique(src))
    st.notes.append(
        f"{' and '.join(what + [_count(n_v, 'non-manifold vertex', 'non-manifold vertices')])}"
        f" split into manifold sheets ({_count(len(extra), 'vertex copy', 'vertex copies')})"
    )


def _orient(st: _Cleaning, estimated: bool) -> None:
    """Consistent orientation per component, then agreeing with the normals."""
    faces = st.faces
    F = len(faces)
    edges, face_edges, forward, counts = mesh_edges(faces)
    e2, g1, g2, same = _interior_pairs(face_edges, forward, counts)
    flip, root, bad_pair = _relative_orientation(F, g1, g2, same)
    if bad_pair >= 0:
        a, b = (int(x) for x in edges[e2[bad_pair]])
        raise _err(
            st.source,
            f"mesh is not orientable (Möbius-like): {st.where_face(int(g1[bad_pair]))} and "
            f"{st.where_face(int(g2[bad_pair]))} cannot be oriented consistently across "
            f"edge ({a}, {b})",
        )
    sign = np.where(flip, -1.0, 1.0)
    p = st.vertices[faces]
    cross = _cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    if estimated:
        vol = sign * np.einsum("ij,ij->i", p[:, 0], _cross(p[:, 1], p[:, 2]))
        open_face = (counts[face_edges] != 2).any(axis=1)
        n_open = np.bincount(root, weights=open_face, minlength=F)
        vol_c = np.bincount(root, weights=vol, minlength=F)
        comp_flip = (n_open == 0) & (vol_c < 0)
    else:
        score = sign * np.einsum("ij,ij->i", cross, st.corner_normals.sum(axis=1))
        pos = np.bincount(root, weights=score > 0, minlength=F)
        neg = np.bincount(root, weights=score < 0, minlength=F)
        comp_flip = neg > pos
    final = flip ^ comp_flip[root]
    if final.any():
        st.faces = faces.copy()
        st.faces[final] = faces[final][:, [0, 2, 1]]
        if st.corner_normals is not None:
            st.corner_normals = st.corner_normals.copy()
            st.corner_normals[final] = st.corner_normals[final][:, [0, 2, 1]]
        if st.quads is not None and st.face_quads is not None and not st.topology_changed:
            fq = st.face_quads
            qflip = np.zeros(len(st.quads), dtype=bool)
            qflip[fq[final & (fq >= 0)]] = True
            if qflip.any():
                st.quads = st.quads.copy()
                st.quads[qflip] = st.quads[qflip][:, ::-1]
        st.notes.append(f"{_count(int(final.sum()), 'face')} re-oriented consistently")


def _flip_fold_overs(st: _Cleaning) -> None:
    """Meshes without normals: remove fold-over slivers by edge flips before the normals
    are estimated (their reversed normals would spoil the estimate at their corners),
    judging them against normals estimated without them (:mod:`.slivers`)."""
    from .slivers import fold_over_faces, normals_without, sliver_flips

    fold = fold_over_faces(st.vertices, st.faces)
    if not fold.any():
        return
    n = normals_without(st.vertices, st.faces, fold)
    faces, _cn, _, flips = sliver_flips(st.vertices, st.faces, n[st.faces], st.faces.copy())
    if flips == 0:
        return
    changed = np.nonzero((faces != st.faces).any(axis=1))[0]
    st.faces = faces
    if st.face_quads is not None:  # a flipped face leaves its quad
        st.face_quads = st.face_quads.copy()
        st.face_quads[changed] = -1
    st.notes.append(f"{_count(flips, 'edge')} flipped to remove fold-over slivers (faces "
                    "reversed against their neighbours; the vertices are unchanged)")


def _drop_boundary_flaps(st: _Cleaning) -> None:
    """Remove the fold-over faces on the boundary that no edge flip removes
    (:func:`.slivers.boundary_flaps`); their vertices are kept where other faces use them
    (the others are reported as unused).  With given normals only faces that at least two
    of their own corner normals face away from (more than 90°) are flaps: BRepMesh leaves
    such faces at the collapsed corners of CAD faces (``shell1.brep``), while a face on a
    sharp crease agrees with its normals."""
    from .slivers import boundary_flaps

    candidates = None
    if st.corner_normals is not None:
        fn = _face_normals(st)
        away = np.einsum("fkd,fd->fk", st.corner_normals, fn) < 0
        candidates = away.sum(axis=1) >= 2
        if not candidates.any():
            return
    drop = boundary_flaps(st.vertices, st.faces, candidates=candidates)
    if not drop.any() or drop.all():
        return
    first = st.where_face(int(np.argmax(drop)))
    st.keep_faces(~drop)
    st.topology_changed = True
    st.notes.append(f"{_count(int(drop.sum()), 'fold-over face')} on the boundary removed "
                    f"(reversed against their neighbours, no edge to flip; first: {first})")


def _creases(st: _Cleaning, estimated: bool, crease_angle: float, smooth_angle: float) -> None:
    """Wedges (corners of one vertex on one smooth side) and their normals."""
    faces = st.faces
    fn = _face_normals(st)
    if estimated:
        cos_max = np.cos(np.radians(crease_angle))

        def join(f1, k1, f2, k2):
            return np.einsum("ij,ij->i", fn[f1], fn[f2]) >= cos_max
    else:
        cn = st.corner_normals
        chord_max = max(2 * np.sin(np.radians(smooth_angle) / 2), NORMAL_TOL)

        def join(f1, k1, f2, k2):
            return _norm(cn[f1, k1] - cn[f2, k2]) <= chord_max

    labels, n = _corner_graph(faces, join)
    _, wedge = np.unique(labels, return_inverse=True)
    st.wedge = wedge.reshape(-1, 3)
    st.n_wedges = int(wedge.max()) + 1
    if estimated:
        _smooth_kinked_creases(st)
        st.corner_normals = _wedge_normals(st, fn)
    else:
        _join_close_normals(st)


def _crease_note(st: _Cleaning, estimated: bool, crease_angle: float) -> None:
    """The creases that are left, in one note."""
    faces = st.faces
    w_vertex = _wedge_vertices(st)
    per_vertex = np.bincount(w_vertex, minlength=len(st.vertices))
    n_crease_v = int(np.count_nonzero(per_vertex > 1))
    if n_crease_v:
        n_e = int(crease_edge_mask(faces, st.wedge).sum())
        how = (f"dihedral angle above {crease_angle:g}°" if estimated
               else "different normals on the two sides")
        st.notes.append(f"creases: {_count(n_e, 'edge')}, {_count(n_crease_v, 'vertex')} with "
                        f"several normals ({how}); each side keeps its own normal")


#: at a vertex with two sides, a detected crease whose two edges meet at less than this
#: (degrees) is dropped there: both sides' normals make the crease curve leave along one
#: line (m_A × m_B), which cannot follow a polyline that turns sharply
KINK_ANGLE = 135.0


def _smooth_kinked_creases(st: _Cleaning) -> None:
    """Join the two sides of vertices where a detected crease turns sharply (estimated
    normals only: the crease is our guess from dihedral angles, on scans often a zigzag)."""
    from .slivers import corner_angles

    faces = st.faces  # (the rounds change the wedges only)
    edges, face_edges, _fw, _c = mesh_edges(faces)
    wide = corner_angles(st.vertices, faces) > np.radians(120.0)
    wide &= ~_supported_caps(st, edges, face_edges)
    for _round in range(3):
        crease = crease_edge_mask(faces, st.wedge)
        if not crease.any():
            return
        ce = edges[crease]
        V = len(st.vertices)
        deg = np.bincount(ce.ravel(), minlength=V)
        w_vertex = _wedge_vertices(st)
        sides = np.bincount(w_vertex, minlength=V)
        cand = np.nonzero((deg == 2) & (sides == 2))[0]
        # ... and sides made of one face alone whose corner is wider than 120°: a cap
        # standing on the crease (a scan's noise), which no regular patch can turn in
        # (unless the cap's face continues flat beyond it: a real crease, _supported_caps)
        per_wedge = np.bincount(st.wedge.ravel(), minlength=st.n_wedges)
        lonely = (per_wedge[st.wedge] == 1) & wide & (sides[faces] >= 2)
        caps = np.unique(faces[lonely])
        if len(cand) == 0 and len(caps) == 0:
            return
        # the two crease neighbours of each candidate vertex
        ends = np.concatenate([ce, ce[:, ::-1]])
        order = np.argsort(ends[:, 0], kind="stable")
        ends = ends[order]
        first = np.searchsorted(ends[:, 0], cand)
        a, b = ends[first, 1], ends[first + 1, 1]
        da = st.vertices[a] - st.vertices[cand]
        db = st.vertices[b] - st.vertices[cand]
        cos = np.einsum("vd,vd->v", _unit(da), _unit(db))
        kinked = np.union1d(cand[cos > np.cos(np.radians(KINK_ANGLE))], caps)
        if len(kinked) == 0:
            return
        # all corners of a kinked vertex into its first wedge
        mask = np.isin(faces, kinked)
        target = np.full(V, -1)
        flat_v, flat_w = faces[mask], st.wedge[mask]
        target[flat_v[::-1]] = flat_w[::-1]
        st.wedge[mask] = target[faces[mask]]
        _, w = np.unique(st.wedge, return_inverse=True)
        st.wedge = w.reshape(-1, 3)
        st.n_wedges = int(w.max()) + 1


#: a lone cap on a crease is kept (a real crease) when the face across its opposite edge
#: is within this of its plane (degrees): its side continues beyond it, as on the planar
#: side of a CAD part written as STL; a scan's noisy cap stands apart from both
CAP_SUPPORT_ANGLE = 5.0


def _supported_caps(st: _Cleaning, edges: np.ndarray, face_edges: np.ndarray) -> np.ndarray:
    """(F, 3) corners whose face continues smoothly across the edge opposite them
    (``edges``, ``face_edges``: :func:`mesh_edges` of ``st.faces``)."""
    ef = edge_face_table(face_edges, len(edges))  # (E, 2), -1 on the boundary
    opp = ef[face_edges]  # (F, 3, 2)
    own = np.arange(len(face_edges))[:, None]
    other = np.where(opp[..., 0] == own, opp[..., 1], opp[..., 0])
    fn = _face_normals(st)
    cos = np.einsum("fd,fkd->fk", fn, fn[np.maximum(other, 0)])
    return (other >= 0) & (cos >= np.cos(np.radians(CAP_SUPPORT_ANGLE)))


def _join_close_normals(st: _Cleaning) -> None:
    """Every wedge whose corners do not all carry the same vector gets their mean, so that
    the later stages see exactly one normal per wedge; the largest change is reported."""
    cn = st.corner_normals
    W = st.n_wedges
    first = np.full(W, -1)
    flat_w = st.wedge.ravel()
    first[flat_w[::-1]] = np.arange(len(flat_w))[::-1]  # first corner of every wedge
    ref = cn.reshape(-1, 3)[first][st.wedge]
    differs = np.zeros(W, dtype=bool)
    differs[st.wedge[(cn != ref).any(axis=2)]] = True
    if not differs.any():
        return
    acc = np.zeros((W, 3))
    np.add.at(acc, flat_w, cn.reshape(-1, 3))
    mean = _unit(acc)[st.wedge]
    sel = differs[st.wedge]
    change = np.where(sel, _norm(mean - cn), 0.0)
    st.corner_normals = np.where(sel[..., None], mean, cn)
    moved = change > NORMAL_TOL
    if moved.any():
        n_v = len(np.unique(st.faces[moved]))
        deg = np.degrees(2 * np.arcsin(np.clip(change.max() / 2, 0, 1)))
        st.notes.append(f"normals changed: {_count(n_v, 'vertex')} whose normals differ by "
                        f"less than the smooth angle got their mean (max change {deg:.3g}°)")


def crease_edge_mask(faces: np.ndarray, wedge: np.ndarray) -> np.ndarray:
    """(E,) bool over :func:`mesh_edges` edges: interior edges whose two faces are in
    different wedges at either end (a crease)."""
    edges, face_edges, forward, counts = mesh_edges(faces)
    e2, g1, g2, _ = _interior_pairs(face_edges, forward, counts)
    out = np.zeros(len(edges), dtype=bool)
    for end in (0, 1):
        v = edges[e2, end]
        k1 = np.argmax(faces[g1] == v[:, None], axis=1)
        k2 = np.argmax(faces[g2] == v[:, None], axis=1)
        out[e2] |= wedge[g1, k1] != wedge[g2, k2]
    return out


def _wedge_vertices(st: _Cleaning) -> np.ndarray:
    """(W,) the vertex of every wedge."""
    w_vertex = np.zeros(st.n_wedges, dtype=np.int64)
    w_vertex[st.wedge.ravel()] = st.faces.ravel()
    return w_vertex


def _judging_faces(st: _Cleaning) -> np.ndarray:
    """(F,) bool: the faces whose normal may judge the given normals at their corners --
    not fold-over slivers (the anomaly there is the face, as BRepMesh leaves them at the
    collapsed corners of CAD faces) and not caps (their nearly collinear corners leave
    their normal to rounding, and their wide corner would outweigh the other faces)."""
    from .slivers import cap_faces, fold_over_faces

    return ~fold_over_faces(st.vertices, st.faces) & ~cap_faces(st.vertices, st.faces)


def _face_normals(st: _Cleaning) -> np.ndarray:
    """(F, 3) unit normals of the faces (orientation of the corner order)."""
    p = st.vertices[st.faces]
    return _unit(_cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]))


def _angle_weighted_sum(st: _Cleaning, fn: np.ndarray) -> np.ndarray:
    """(W, 3) Σ over each wedge's corners of corner angle × face normal (not normalised)."""
    p = st.vertices[st.faces]
    acc = np.zeros((st.n_wedges, 3))
    for k in range(3):
        a = p[:, (k + 1) % 3] - p[:, k]
        b = p[:, (k + 2) % 3] - p[:, k]
        ang = np.arctan2(_norm(_cross(a, b)), np.einsum("ij,ij->i", a, b))
        np.add.at(acc, st.wedge[:, k], fn * ang[:, None])
    return acc


def _per_wedge(st: _Cleaning) -> np.ndarray:
    """(W, 3) the corner normal of each wedge (its corners share one)."""
    flat_w = st.wedge.ravel()
    first = np.full(st.n_wedges, -1)
    first[flat_w[::-1]] = np.arange(len(flat_w))[::-1]
    return st.corner_normals.reshape(-1, 3)[first]


def _wedge_normals(st: _Cleaning, fn: np.ndarray) -> np.ndarray:
    """Estimated corner normals: angle-weighted per wedge; vertices with one wedge get
    the quadric-refined estimate of :func:`estimate_normals`."""
    faces = st.faces
    wn = _unit(_angle_weighted_sum(st, fn))
    V = len(st.vertices)
    w_vertex = _wedge_vertices(st)
    smooth_v = np.bincount(w_vertex, minlength=V) == 1
    if smooth_v.any():
        refined = estimate_normals(st.vertices, faces)
        sel = smooth_v[w_vertex]
        good = sel & (_norm(refined[w_vertex]) > 0)
        wn[good] = refined[w_vertex[good]]
    bad = _norm(wn) == 0
    if bad.any():
        w = int(np.argmax(bad))
        raise _err(st.source, f"{st.where_vertex(int(w_vertex[w]))}: estimated normal is zero "
                   "(its faces cancel out)")
    st.notes.append(NOTE_ESTIMATED)
    wn, moved = _facing_normals(st, fn, wn)
    if moved:
        st.notes.append(f"{_count(moved, 'estimated normal')} turned towards all their faces "
                        f"(within {FACING_ANGLE:g}° of each where possible)")
    return wn[st.wedge]


#: an estimated normal is turned so that it is within this angle (degrees) of every face
#: of its side, where it was not: the edge curves leave a vertex in its tangent plane, and
#: a face seen from almost edge-on there closes up (a scan's sliver caps)
FACING_ANGLE = 70.0


def _facing_normals(st: _Cleaning, fn: np.ndarray, wn: np.ndarray,
                    corners_used: np.ndarray | None = None):
    """Turn the estimated wedge normals that are far from one of their faces towards the
    centre of the smallest cone around the faces' normals (a few minimax steps: move a
    little towards the farthest face normal), keeping the estimate where it is fine.

    Estimated normals are not data (issue "estimated normals are free parameters"): this
    only changes those that would make a face corner degenerate.  ``corners_used`` (F, 3)
    bool: the face corners that count (default all)."""
    w = st.wedge.ravel()
    f = np.repeat(np.arange(len(st.faces)), 3)
    if corners_used is not None:
        w, f = w[corners_used.ravel()], f[corners_used.ravel()]
    lim = np.cos(np.radians(FACING_ANGLE))
    dots = np.einsum("cd,cd->c", wn[w], fn[f])
    worst = np.full(st.n_wedges, np.inf)
    np.minimum.at(worst, w, dots)
    todo = np.nonzero(worst < lim)[0]
    if len(todo) == 0:
        return wn, 0
    sel = np.isin(w, todo)
    ws, fs = w[sel], f[sel]
    out = wn.copy()
    for _step in range(60):  # sub-gradient steps of max_n min_f n·n_f, shrinking
        d = np.einsum("cd,cd->c", out[ws], fn[fs])
        low = np.full(st.n_wedges, np.inf)
        np.minimum.at(low, ws, d)
        far = d <= low[ws] + 1e-12
        push = np.zeros_like(out)
        np.add.at(push, ws[far], fn[fs[far]])
        step = 0.3 * (0.93 ** _step)
        out[todo] = _unit(out[todo] + step * _unit(push[todo]))
    d = np.einsum("cd,cd->c", out[ws], fn[fs])
    low = np.full(st.n_wedges, np.inf)
    np.minimum.at(low, ws, d)
    better = low[todo] > worst[todo]
    wn = wn.copy()
    wn[todo[better]] = out[todo[better]]
    return wn, int(better.sum())


#: a given normal this far (degrees) from the angle-weighted normal of its side's faces sees
#: them edge-on: OCCT gives the derivative direction, perpendicular to the surface, at the
#: collapsed corners of CAD faces (``shell1.brep``: 22 faces in one plane around a vertex,
#: all 86-90° from its normal); such normals are 89.9-90° from the faces' mean.
EDGE_ON_ANGLE = 85.0


def _reversed_given_normals(st: _Cleaning) -> bool:
    """Given normals more than 90° from one of the faces of their side, or more than
    EDGE_ON_ANGLE from the faces' angle-weighted normal, are replaced by an estimate from
    those faces (reported).

    The edge curves leave a vertex in its tangent plane along the chords projected onto
    it; for a face more than 90° from the normal the projection reverses the face's
    corner, so every G¹ surface through the mesh with that normal folds there.  Such
    normals come from singular points of CAD surfaces (apexes, collapsed sides of tiny
    blends: ``ec_turbine-A.stp`` has normals turned by 180° within one face).
    """
    faces = st.faces
    fn = _face_normals(st)
    dots = np.einsum("fkd,fd->fk", st.corner_normals, fn)
    wn = _per_wedge(st)
    # fold-over slivers and caps judge no normal (``shell1.brep``: a cap of 179.3° took
    # the exact normals of two vertices 57° off their other faces)
    judged = _judging_faces(st)
    mean = _angle_weighted_sum(st, fn * judged[:, None])
    mean = _unit(np.where(_norm(mean)[:, None] > 0, mean, _angle_weighted_sum(st, fn)))
    judge = np.broadcast_to(judged[:, None], dots.shape)
    worst = np.full(st.n_wedges, np.inf)
    np.minimum.at(worst, st.wedge[judge], dots[judge])
    edge_on = np.einsum("wd,wd->w", wn, mean) < np.cos(np.radians(EDGE_ON_ANGLE))
    bad = (worst < 0) | edge_on
    if not bad.any():
        return False
    wn[bad] = mean[bad]
    wn, _ = _facing_normals(st, fn, wn, judge)
    at = bad[st.wedge]
    st.corner_normals = np.where(at[..., None], wn[st.wedge], st.corner_normals)
    f, k = (int(x) for x in np.argwhere(at)[0])
    v = int(faces[f, k])
    st.notes.append(
        f"{_count(int(bad.sum()), 'given normal')} more than 90° from one of the faces around them "
        + (f"or edge-on to them (more than {EDGE_ON_ANGLE:g}° from their mean) "
           if (edge_on & (worst >= 0)).any() else "")
        + f"(first at {st.where_vertex(v, normal=True)}; singular points of a CAD surface?) "
        "replaced by estimates from the faces: the surface does not take those normals")
    return True


#: a side's given normal this far (degrees) from one of its faces is a stray when the normal
#: of another side of the same vertex fits those faces at least twice as well
STRAY_ANGLE = 15.0


def _stray_given_normals(st: _Cleaning) -> bool:
    """A side of a crease vertex whose given normal fits its own faces much worse than the
    normal of another side of the vertex joins that side (reported).

    At the collapsed corner of a CAD face OCCT evaluates the normal at a singular
    parameter and returns an arbitrary direction (``shell1.brep``: eight nodes at one
    point, four of them 24-60° off the plane that all the faces around it lie in, which the
    other four give exactly).  The stray normals make false creases whose curves leave the
    vertex at random.  A real crease keeps its sides: there the other side's normal is
    far from this side's faces.  Caps and fold-over slivers do not judge (as in
    :func:`_reversed_given_normals`).
    """
    faces = st.faces
    V = len(st.vertices)
    w_vertex = _wedge_vertices(st)
    sides = np.bincount(w_vertex, minlength=V)
    if not (sides > 1).any():
        return False
    fn = _face_normals(st)
    judged = _judging_faces(st)
    wn = _per_wedge(st)
    flat_w = st.wedge.ravel()
    flat_f = np.repeat(np.arange(len(faces)), 3)
    use = judged[flat_f] & (sides[w_vertex[flat_w]] > 1)
    cw, cf = flat_w[use], flat_f[use]
    own = np.full(st.n_wedges, 1.0)  # worst cosine to the wedge's own faces
    np.minimum.at(own, cw, np.einsum("cd,cd->c", wn[cw], fn[cf]))
    lim = np.cos(np.radians(STRAY_ANGLE))
    target = np.arange(st.n_wedges)
    by_vertex = np.argsort(w_vertex, kind="stable")
    start = np.searchsorted(w_vertex[by_vertex], np.arange(V + 1))
    for w in np.nonzero(own < lim)[0].tolist():
        v = int(w_vertex[w])
        others = by_vertex[start[v]:start[v + 1]]
        others = others[(others != w) & (own[others] >= lim)]  # sides that fit their faces
        if len(others) == 0:
            continue
        mine = cf[cw == w]
        fit = np.einsum("ud,fd->uf", wn[others], fn[mine]).min(axis=1)
        u = int(np.argmax(fit))
        own_angle = np.degrees(np.arccos(np.clip(own[w], -1, 1)))
        if np.degrees(np.arccos(np.clip(fit[u], -1, 1))) < 0.5 * own_angle:
            target[w] = others[u]
    moved = np.nonzero(target != np.arange(st.n_wedges))[0]
    if len(moved) == 0:
        return False
    change = np.degrees(np.arccos(np.clip(np.einsum("wd,wd->w", wn[moved], wn[target[moved]]),
                                          -1, 1)))
    f, k = (int(x) for x in np.argwhere(st.wedge == moved[0])[0])
    first = st.where_vertex(int(faces[f, k]), normal=True)
    st.corner_normals = wn[target[st.wedge]]
    _, relabel = np.unique(target[st.wedge], return_inverse=True)
    st.wedge = relabel.reshape(-1, 3)
    st.n_wedges = int(relabel.max()) + 1
    st.notes.append(
        f"{_count(len(moved), 'given normal')} at crease vertices far from their own faces and "
        f"close to another side's normal (first at {first}; collapsed corners of CAD faces?) "
        f"replaced by that normal: the false crease is gone (largest change {change.max():.3g}°)")
    return True


#: a side whose faces are all within this angle (degrees) of its normal is flat: the fit
#: for the edge curves leaves its normal as it is
FLAT_SIDE_ANGLE = 0.01


def _fit_normals(st: _Cleaning, tol: float, estimated: bool) -> None:
    """Wedge normals moved within ``tol`` degrees for the edge curves (:mod:`.normal_fit`)."""
    if tol <= 0:
        return
    faces = st.faces
    W = st.n_wedges
    flat_w = st.wedge.ravel()
    n0 = _per_wedge(st)
    # the smooth edges, one row per face side: (vertex, wedge) at both ends
    k = np.arange(3)
    va, vb = faces.ravel(), faces[:, (k + 1) % 3].ravel()
    wa, wb = flat_w, st.wedge[:, (k + 1) % 3].ravel()
    key = np.sort(np.stack([wa, wb], axis=1), axis=1)
    _, pick = np.unique(key, axis=0, return_index=True)
    crease = crease_edge_mask(faces, st.wedge)
    _e, face_edges, _fw, _c = mesh_edges(faces)
    # face side (corner k -> k+1) is the edge opposite corner k+2
    side_crease = crease[face_edges[:, (k + 2) % 3]].ravel()
    pick = pick[~side_crease[pick]]
    ew = np.stack([np.stack([va[pick], wa[pick]], axis=1),
                   np.stack([vb[pick], wb[pick]], axis=1)], axis=1)
    fn = _face_normals(st)
    worst0, worst1 = np.full(W, np.inf), np.full(W, np.inf)
    fr = np.repeat(np.arange(len(faces)), 3)
    np.minimum.at(worst0, flat_w, np.einsum("cd,cd->c", n0[flat_w], fn[fr]))
    # a side whose faces all lie in the plane of its normal keeps it: moving it would make
    # a plane of a CAD part curved (STL of featuretype.STEP: 1.6-4.8° off the plane at caps
    # and needles, which folded)
    flat = worst0 >= np.cos(np.radians(FLAT_SIDE_ANGLE))
    n, moved = fit_normals(st.vertices, faces, st.wedge, n0, ew, tol, pinned=flat)
    # ... but never further from one of the wedge's faces than FACING_ANGLE where the
    # estimate was not (a face seen edge-on from its corner's tangent plane folds)
    np.minimum.at(worst1, flat_w, np.einsum("cd,cd->c", n[flat_w], fn[fr]))
    back = worst1 < np.minimum(worst0, np.cos(np.radians(FACING_ANGLE)))
    n[back], moved[back] = n0[back], 0.0
    changed = moved > 0.01
    if changed.any():
        st.normal_estimate = st.corner_normals
        st.corner_normals = n[st.wedge]
        what = "estimated" if estimated else "given"
        st.notes.append(
            f"normals changed: {_count(int(changed.sum()), what + ' normal')} chosen for the "
            f"edge curves within {tol:g}° (largest change {moved.max():.3g}°, median "
            f"{np.median(moved[changed]):.3g}°)")


def _check_normals(st: _Cleaning) -> None:
    """Every wedge normal within 90° of at least one of its faces."""
    faces = st.faces
    fn = _face_normals(st)
    dots = np.einsum("fkd,fd->fk", st.corner_normals, fn)
    ok = np.bincount(st.wedge.ravel(), weights=(dots >= 0).ravel(), minlength=st.n_wedges)
    bad = ok == 0
    if bad.any():
        w = int(np.argmax(bad))
        f, k = (int(x) for x in np.argwhere(st.wedge == w)[0])
        v = int(faces[f, k])
        nf = int(np.count_nonzero(st.wedge == w))
        raise _err(
            st.source,
            f"{st.where_vertex(v, normal=True)}: normal {_fmt_vec(st.corner_normals[f, k])} "
            "points against "
            f"all {nf} adjacent faces (more than 90° from every face normal)",
        )


def _drop_unused(st: _Cleaning) -> None:
    V = len(st.vertices)
    used = np.bincount(st.faces.ravel(), minlength=V) > 0
    if used.all():
        return
    new = np.cumsum(used) - 1
    st.faces = new[st.faces]
    st.vertices = st.vertices[used]
    if st.vertex_lines is not None:
        st.vertex_lines = st.vertex_lines[used]
    if st.normal_lines is not None:
        st.normal_lines = st.normal_lines[used]
    if st.unused_before:  # merged copies and vertices of removed faces go without a note
        st.notes.append(f"{_count(st.unused_before, 'unused vertex', 'unused vertices')} "
                        "removed")


def wedges_of(mesh: Mesh) -> tuple[np.ndarray, int]:
    """(F, 3) wedge of every corner of a cleaned mesh (corners of one vertex with the same
    normal, joined across edges) and the number of wedges."""
    return corner_wedges(mesh.faces, mesh.face_corner_normals())


def corner_wedges(faces: np.ndarray, corner_normals: np.ndarray) -> tuple[np.ndarray, int]:
    """:func:`wedges_of` for plain arrays: faces (F, 3), corner normals (F, 3, 3)."""
    cn = corner_normals

    def join(f1, k1, f2, k2):
        return _norm(cn[f1, k1] - cn[f2, k2]) <= NORMAL_TOL

    labels, _ = _corner_graph(faces, join)
    _, wedge = np.unique(labels, return_inverse=True)
    return wedge.reshape(-1, 3), int(wedge.max()) + 1
