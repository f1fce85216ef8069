"""Plain, kernel-neutral description of a shell of trimmed B-spline faces.

This is the single hand-off format between the solver core and the CAD adapters (OCP in
``lnsurf_cad.occ``, FreeCAD's Part in ``workbench``): both build their faces, edges and
vertices from exactly these arrays, so the geometry cannot drift between them.

All faces of one :class:`ShellDescription` block share one B-spline layout (degrees,
knots, multiplicities); a shell is a list of such blocks so that, e.g., an offset made of
several patch kinds can still be described.  Topology is explicit: every edge is stored
once (its 3D curve, its two vertex indices) and every face lists the edges of its single
outer loop, with the loop direction and the pcurve of that edge on that face.

Conventions:
* Edge ``e`` runs from ``vertices[edge_vertices[e, 0]]`` (parameter 0) to
  ``vertices[edge_vertices[e, 1]]`` (parameter 1); its 3D curve is a Bézier/B-spline
  curve on [0, 1].
* ``loop_edges[f, m]`` is the m-th edge of face f's loop; the loop runs counter-clockwise
  in the face's (u, v) domain, so the face normal is x_u × x_v.  ``loop_forward[f, m]``
  says whether the loop traverses the edge in its own direction.
* ``pcurve_uv[f, m]`` = (uv at edge parameter 0, uv at edge parameter 1): the pcurve is
  the straight segment between them, parametrised linearly on [0, 1], so that
  surface(pcurve(t)) == curve(t) exactly (same parameter) -- or, where a block has
  ``pcurve_conic``, the rational quadratic given there (circles in the face's domain).
* ``edge_degenerate[e]`` marks an edge whose 3D image is a single point (a collapsed side
  of a face's parameter square, like the apex of a cone): it has no 3D curve (its
  ``edge_poles`` all equal the vertex), both ends at the same vertex, and only a pcurve.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class BSplineLayout:
    """Degrees, knots and multiplicities of a tensor-product B-spline surface."""

    degree_u: int
    degree_v: int
    knots_u: np.ndarray
    mults_u: np.ndarray
    knots_v: np.ndarray
    mults_v: np.ndarray

    @staticmethod
    def bezier(degree_u: int, degree_v: int) -> BSplineLayout:
        """Single Bézier span over [0, 1]²."""
        return BSplineLayout(
            degree_u,
            degree_v,
            np.array([0.0, 1.0]),
            np.array([degree_u + 1, degree_u + 1]),
            np.array([0.0, 1.0]),
            np.array([degree_v + 1, degree_v + 1]),
        )


@dataclass(frozen=True)
class FaceBlock:
    """Faces sharing one B-spline layout.

    Attributes:
        layout: degrees/knots of every face in the block.
        poles: (F, nu, nv, 3) control points.
        weights: (F, nu, nv) positive weights, or None for polynomial faces.
        loop_edges: (F, L) edge indices of each face's outer loop (CCW in (u, v)).
        loop_forward: (F, L) bool, True where the loop runs along the edge's direction.
        pcurve_uv: (F, L, 2, 2) uv of the edge's start and end vertex on that face.
        element: (F,) index of the mesh element (triangle/quad) each face comes from.
        part: (F,) which sub-patch of its element the face covers (LN: 0..2), or None.
        names: (F,) str face names written to STEP ("" for none), or None: marks faces
            a user must find, e.g. ``FOLDED element 12`` (see :func:`name_elements`).
        pcurve_conic: (F, L, 3, 3) or None: rational quadratic pcurves instead of the
            straight segments, as homogeneous Bézier control points (u·w, v·w, w), in the
            edge's own direction on [0, 1] (surface(pcurve(t)) == curve(t)); pcurve_uv
            then holds their end points.  Used by trimmed faces whose edges are circles
            in the face's domain (the single-face offsets of :mod:`lnsurf_cad.ln.offset_chart`).
    """

    layout: BSplineLayout
    poles: np.ndarray
    weights: np.ndarray | None
    loop_edges: np.ndarray
    loop_forward: np.ndarray
    pcurve_uv: np.ndarray
    element: np.ndarray
    part: np.ndarray | None = None
    names: np.ndarray | None = None
    pcurve_conic: np.ndarray | None = None

    @property
    def n_faces(self) -> int:
        return int(self.poles.shape[0])


@dataclass(frozen=True)
class PlanarFace:
    """A piece of a plane bounded by edges of the shell (several loops: holes).

    Attributes:
        origin: (3,) a point of the plane; axes: (2, 3) orthonormal (u, v) directions,
            the face normal is u × v.
        loops: tuple of (edges (L,), forward (L,)) -- the outer loop first, running
            counter-clockwise in (u, v), then the holes (clockwise).  The pcurve of an
            edge on the face is the edge's 3D curve in (u, v) coordinates (the curves lie
            in the plane), with the same parameter.
        element: (k,) mesh elements the face covers.
        triangles: (k, 3, 3) their corners (on the plane): a triangulation of the face,
            for sampling and drawing it.
    """

    origin: np.ndarray
    axes: np.ndarray
    loops: tuple
    element: np.ndarray
    triangles: np.ndarray | None = None

    def to_uv(self, points: np.ndarray) -> np.ndarray:
        """(..., 2) plane coordinates of 3D points (..., 3)."""
        return (np.asarray(points, float) - self.origin) @ self.axes.T


@dataclass(frozen=True)
class ShellDescription:
    """A shell: shared vertices, shared edges (3D curves), and blocks of faces.

    Attributes:
        name: body name written to STEP (e.g. ``base``, ``offset 2``).
        vertices: (V, 3) vertex positions.
        edge_vertices: (E, 2) start and end vertex of each edge.
        edge_poles: (E, k+1, 3) Bézier control points of each edge curve (degree k).
        edge_weights: (E, k+1) weights or None.
        blocks: face blocks.
        boundary_edges: (B,) edges used by a single face (free edges of an open shell),
            degenerate edges excluded.
        edge_degenerate: (E,) bool or None: edges collapsed to a point (see module doc).
        edge_tolerance: (E,) or None: the distance within which the faces on an edge
            follow its curve (approximate faces next to exact ones); 0 or None: they
            share it exactly.
        planar_faces: trimmed plane faces (after the blocks' faces).
        solid: the shell is closed and bounds a solid (faces oriented outwards): written
            as a solid (STEP MANIFOLD_SOLID_BREP, an OCCT/FreeCAD solid), e.g. the thick
            solids of :mod:`lnsurf_cad.ln.thicken`.  In several closed pieces (a hollow
            solid), piece 0 of :meth:`face_components` (the one holding the first face)
            is the outer shell and the others bound voids (STEP BREP_WITH_VOIDS).
    """

    name: str
    vertices: np.ndarray
    edge_vertices: np.ndarray
    edge_poles: np.ndarray
    edge_weights: np.ndarray | None
    blocks: tuple[FaceBlock, ...]
    boundary_edges: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    edge_degenerate: np.ndarray | None = None
    edge_tolerance: np.ndarray | None = None
    planar_faces: tuple[PlanarFace, ...] = ()
    solid: bool = False

    @property
    def n_faces(self) -> int:
        return sum(b.n_faces for b in self.blocks) + len(self.planar_faces)

    @property
    def edge_degree(self) -> int:
        return int(self.edge_poles.shape[1] - 1)

    @property
    def is_closed(self) -> bool:
        return len(self.boundary_edges) == 0

    def bbox_diagonal(self) -> float:
        v = self.vertices
        return float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))

    def face_components(self) -> tuple[np.ndarray, int]:
        """(F,) connected piece of every face (faces joined through shared edges, in
        block order) and the number of pieces.  An offset is several pieces where the
        sides of a crease separate; each piece is one shell."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        rows, cols = [], []
        start = 0
        for b in self.blocks:
            F, L = b.loop_edges.shape
            rows.append(np.repeat(np.arange(start, start + F), L))
            cols.append(b.loop_edges.ravel())
            start += F
        for pf in self.planar_faces:
            e = np.concatenate([lp[0] for lp in pf.loops])
            rows.append(np.full(len(e), start))
            cols.append(e)
            start += 1
        r, c = np.concatenate(rows), np.concatenate(cols)
        if self.edge_degenerate is not None:
            keep = ~np.asarray(self.edge_degenerate, bool)[c]
            r, c = r[keep], c[keep]
        E = len(self.edge_vertices)
        inc = coo_matrix((np.ones(len(r)), (r, c)), shape=(start, E)).tocsr()
        adj = inc @ inc.T
        n, label = connected_components(adj, directed=False)
        return label, int(n)


def name_elements(desc: ShellDescription, names: dict[int, str]) -> ShellDescription:
    """The description with the faces of the given mesh elements named (e.g. the folded
    elements of a surface written with --allow-folds), so that they can be found in the
    STEP file; other faces keep their names.  Planar faces are not named."""
    from dataclasses import replace

    if not names:
        return desc
    els = np.array(sorted(names), dtype=np.int64)
    text = np.array([names[int(e)] for e in els], dtype=object)
    blocks = []
    for b in desc.blocks:
        pos = np.searchsorted(els, b.element)
        pos = np.minimum(pos, len(els) - 1)
        hit = els[pos] == b.element
        if not hit.any():
            blocks.append(b)
            continue
        out = (np.array(b.names, dtype=object) if b.names is not None
               else np.full(b.n_faces, "", dtype=object))
        out[hit] = text[pos[hit]]
        blocks.append(replace(b, names=out))
    return replace(desc, blocks=tuple(blocks))


def face_edge_uses(desc: ShellDescription) -> np.ndarray:
    """(E,) how many face loops use each edge (blocks and planar faces)."""
    used = [b.loop_edges.ravel() for b in desc.blocks]
    used += [lp[0] for pf in desc.planar_faces for lp in pf.loops]
    return np.bincount(np.concatenate(used), minlength=len(desc.edge_vertices))


def compact(desc: ShellDescription) -> ShellDescription:
    """The description without the vertices and edges no face uses (renumbered)."""
    from dataclasses import replace

    E = len(desc.edge_vertices)
    uses = face_edge_uses(desc)
    keep_e = uses > 0
    if keep_e.all():
        return desc
    new_e = np.cumsum(keep_e) - 1
    ev = desc.edge_vertices[keep_e]
    keep_v = np.zeros(len(desc.vertices), dtype=bool)
    keep_v[ev.ravel()] = True
    new_v = np.cumsum(keep_v) - 1
    blocks = tuple(replace(b, loop_edges=new_e[b.loop_edges]) for b in desc.blocks)
    planar = tuple(replace(pf, loops=tuple((new_e[lp[0]], lp[1]) for lp in pf.loops))
                   for pf in desc.planar_faces)
    sel = lambda a: None if a is None else np.asarray(a)[keep_e]  # noqa: E731
    boundary = np.nonzero(face_edge_uses(replace(
        desc, blocks=blocks, planar_faces=planar, edge_vertices=new_v[ev],
        edge_poles=desc.edge_poles[keep_e])) == 1)[0] if E else desc.boundary_edges
    deg = sel(desc.edge_degenerate)
    if deg is not None:
        boundary = boundary[~deg[boundary]]
    return replace(
        desc,
        vertices=desc.vertices[keep_v],
        edge_vertices=new_v[ev],
        edge_poles=desc.edge_poles[keep_e],
        edge_weights=sel(desc.edge_weights),
        edge_degenerate=deg,
        edge_tolerance=sel(desc.edge_tolerance),
        blocks=blocks,
        planar_faces=planar,
        boundary_edges=boundary,
    )
