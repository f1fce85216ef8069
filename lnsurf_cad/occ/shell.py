"""Build an OCCT shell directly from a :class:`~lnsurf_cad.faces.ShellDescription`.

The topology is assembled with ``BRep_Builder`` rather than by sewing: the description
already says which faces share which edge and vertex, and its 3D curves and pcurves have
the same parametrisation (surface(pcurve(t)) == curve(t) on [0, 1]), so the edges are
flagged SameParameter/SameRange and nothing has to be computed or approximated.

* one ``TopoDS_Vertex`` per description vertex;
* one ``TopoDS_Edge`` per description edge: a Bézier ``Geom_BSplineCurve`` on [0, 1],
  start vertex FORWARD (parameter 0), end vertex REVERSED (parameter 1);
* one ``TopoDS_Face`` per face: a ``Geom_BSplineSurface``, one wire of the loop edges
  (REVERSED where the loop runs against the edge) and, per edge, a degree-1
  ``Geom2d_BSplineCurve`` pcurve from the uv of parameter 0 to the uv of parameter 1.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from itertools import islice

import numpy as np
from OCP.BRep import BRep_Builder, BRep_Tool
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeSolid
from OCP.BRepCheck import BRepCheck_Analyzer
from OCP.BRepLib import BRepLib
from OCP.Geom import Geom_BSplineCurve, Geom_BSplineSurface
from OCP.Geom2d import Geom2d_BSplineCurve
from OCP.gp import gp_Pnt, gp_Pnt2d
from OCP.Precision import Precision
from OCP.ShapeFix import ShapeFix_Solid
from OCP.TColgp import TColgp_Array1OfPnt, TColgp_Array1OfPnt2d, TColgp_Array2OfPnt
from OCP.TColStd import (
    TColStd_Array1OfInteger,
    TColStd_Array1OfReal,
    TColStd_Array2OfReal,
)
from OCP.TopAbs import TopAbs_FACE, TopAbs_FORWARD, TopAbs_REVERSED
from OCP.TopExp import TopExp, TopExp_Explorer
from OCP.TopLoc import TopLoc_Location
from OCP.TopoDS import (
    TopoDS,
    TopoDS_Edge,
    TopoDS_Face,
    TopoDS_Iterator,
    TopoDS_Shape,
    TopoDS_Shell,
    TopoDS_Solid,
    TopoDS_Vertex,
    TopoDS_Wire,
)

from lnsurf_cad.errors import ConstructionError, InputError
from lnsurf_cad.faces import BSplineLayout, FaceBlock, ShellDescription
from lnsurf_cad.occ.checks import check_description

__all__ = [
    "build_shell",
    "default_tolerance",
    "evaluate_faces",
    "face_surfaces",
    "make_solid",
    "polyhedral_volume",
]

_REL_TOL = 1e-7


def default_tolerance(desc: ShellDescription) -> float:
    """Default modelling tolerance: 1e-7 × bounding-box diagonal, at least Confusion."""
    diag = desc.bbox_diagonal() if len(desc.vertices) else 0.0
    return max(_REL_TOL * diag, Precision.Confusion_s())


def _real_array(values: Sequence[float]) -> TColStd_Array1OfReal:
    arr = TColStd_Array1OfReal(1, len(values))
    for i, x in enumerate(values, start=1):
        arr.SetValue(i, float(x))
    return arr


def _int_array(values: Sequence[int]) -> TColStd_Array1OfInteger:
    arr = TColStd_Array1OfInteger(1, len(values))
    for i, x in enumerate(values, start=1):
        arr.SetValue(i, int(x))
    return arr


def _make_vertices(builder: BRep_Builder, vertices: np.ndarray, tol: float) -> list:
    out = []
    for x, y, z in vertices.tolist():
        v = TopoDS_Vertex()
        builder.MakeVertex(v, gp_Pnt(x, y, z), tol)
        out.append(v)
    return out


def _make_edges(
    builder: BRep_Builder, desc: ShellDescription, verts: list[TopoDS_Vertex], tol: float
) -> list[TopoDS_Edge]:
    k = desc.edge_degree
    knots, mults = _real_array([0.0, 1.0]), _int_array([k + 1, k + 1])
    poles = TColgp_Array1OfPnt(1, k + 1)
    index = list(range(1, k + 2))
    pnt = gp_Pnt()
    pit = iter(np.asarray(desc.edge_poles, dtype=float).reshape(-1).tolist())
    points = zip(pit, pit, pit, strict=False)
    weights = wit = None
    if desc.edge_weights is not None:
        weights = TColStd_Array1OfReal(1, k + 1)
        wit = iter(np.asarray(desc.edge_weights, dtype=float).reshape(-1).tolist())
    starts = [v.Oriented(TopAbs_FORWARD) for v in verts]
    ends = [v.Oriented(TopAbs_REVERSED) for v in verts]
    edge_tol = ([tol] * len(desc.edge_vertices) if desc.edge_tolerance is None else
                np.maximum(np.asarray(desc.edge_tolerance, float) * 1.5, tol).tolist())
    edges = []
    degenerate = (
        [False] * len(desc.edge_vertices)
        if desc.edge_degenerate is None
        else np.asarray(desc.edge_degenerate, dtype=bool).tolist()
    )
    for (a, b), deg, etol in zip(desc.edge_vertices.tolist(), degenerate, edge_tol,
                                 strict=True):
        if deg:  # collapsed side (cone-apex-like): no 3D curve, pcurves only
            for _ in range(k + 1):
                next(points)
                if wit is not None:
                    next(wit)
            edge = TopoDS_Edge()
            builder.MakeEdge(edge)
            builder.Add(edge, starts[a])
            builder.Add(edge, ends[b])
            builder.Degenerated(edge, True)
            edges.append(edge)
            continue
        for i, p in zip(index, points, strict=False):
            pnt.SetCoord(*p)
            poles.SetValue(i, pnt)
        if weights is None:
            curve = Geom_BSplineCurve(poles, knots, mults, k)
        else:
            for i, w in zip(index, wit, strict=False):
                weights.SetValue(i, w)
            curve = Geom_BSplineCurve(poles, weights, knots, mults, k)
        edge = TopoDS_Edge()
        builder.MakeEdge(edge, curve, etol)
        if etol > tol:  # the vertices must cover the edge's tolerance
            builder.UpdateVertex(verts[a], etol)
            builder.UpdateVertex(verts[b], etol)
        builder.Add(edge, starts[a])
        builder.Add(edge, ends[b])
        edges.append(edge)
    return edges


class _PCurves:
    """Degree-1 pcurves on [0, 1] from uv start to uv end.

    Every edge use gets its own curve object: OCCT healing tools (e.g. ShapeFix_Edge
    reversing a pcurve) may modify a pcurve in place, which must not leak into other
    faces.
    """

    def __init__(self) -> None:
        self._knots = _real_array([0.0, 1.0])
        self._mults = _int_array([2, 2])
        self._poles = TColgp_Array1OfPnt2d(1, 2)
        self._p0, self._p1 = gp_Pnt2d(), gp_Pnt2d()
        self._cpoles = TColgp_Array1OfPnt2d(1, 3)
        self._cweights = TColStd_Array1OfReal(1, 3)
        self._cmults = _int_array([3, 3])

    def get(self, u0: float, v0: float, u1: float, v1: float) -> Geom2d_BSplineCurve:
        self._p0.SetCoord(u0, v0)
        self._p1.SetCoord(u1, v1)
        self._poles.SetValue(1, self._p0)
        self._poles.SetValue(2, self._p1)
        return Geom2d_BSplineCurve(self._poles, self._knots, self._mults, 1)

    def conic(self, h) -> Geom2d_BSplineCurve:
        """Rational quadratic pcurve from homogeneous control points (u·w, v·w, w) ×3."""
        for k in range(3):
            hu, hv, w = h[3 * k: 3 * k + 3]
            self._p0.SetCoord(hu / w, hv / w)
            self._cpoles.SetValue(k + 1, self._p0)
            self._cweights.SetValue(k + 1, w)
        return Geom2d_BSplineCurve(self._cpoles, self._cweights, self._knots, self._cmults, 2)


class _SurfaceFactory:
    """Geom_BSplineSurface constructor for one layout, reusing the OCCT arrays."""

    def __init__(self, layout: BSplineLayout, nu: int, nv: int, rational: bool) -> None:
        self._args = (
            _real_array(layout.knots_u.tolist()),
            _real_array(layout.knots_v.tolist()),
            _int_array(layout.mults_u.tolist()),
            _int_array(layout.mults_v.tolist()),
            int(layout.degree_u),
            int(layout.degree_v),
        )
        self._pnt = gp_Pnt()
        self._ij = [(i, j) for i in range(1, nu + 1) for j in range(1, nv + 1)]
        self._poles = TColgp_Array2OfPnt(1, nu, 1, nv)
        self._weights = TColStd_Array2OfReal(1, nu, 1, nv) if rational else None

    def make(self, points: Iterator, weights: Iterator | None) -> Geom_BSplineSurface:
        """Surface from the next nu·nv points (x, y, z) (and weights) of the iterators."""
        arr, pnt = self._poles, self._pnt
        for (i, j), p in zip(self._ij, points, strict=False):
            pnt.SetCoord(*p)  # SetValue copies; reusing one gp_Pnt saves a constructor
            arr.SetValue(i, j, pnt)
        if weights is None:
            return Geom_BSplineSurface(arr, *self._args)
        warr = self._weights
        for (i, j), w in zip(self._ij, weights, strict=False):
            warr.SetValue(i, j, w)
        return Geom_BSplineSurface(arr, warr, *self._args)


def _make_faces(
    builder: BRep_Builder,
    block: FaceBlock,
    edges: list[TopoDS_Edge],
    pcurves: _PCurves,
    tol: float,
    shells: list,
    piece: list,
) -> None:
    nf, nu, nv = block.poles.shape[:3]
    n_loop = block.loop_edges.shape[1]
    factory = _SurfaceFactory(block.layout, nu, nv, block.weights is not None)
    loc = TopLoc_Location()
    # Flat Python lists consumed through iterators: far cheaper than numpy scalars or
    # nested lists (one small list per pole) for tens of thousands of faces.
    pit = iter(np.asarray(block.poles, dtype=float).reshape(-1).tolist())
    points = zip(pit, pit, pit, strict=False)
    weights = None
    if block.weights is not None:
        weights = iter(np.asarray(block.weights, dtype=float).reshape(-1).tolist())
    conic = block.pcurve_conic is not None
    if conic:
        rows = np.asarray(block.pcurve_conic, dtype=float).reshape(-1, 9).tolist()
        make_pcurve = pcurves.conic
    else:
        uit = iter(np.asarray(block.pcurve_uv, dtype=float).reshape(-1).tolist())
        rows = zip(uit, uit, uit, uit, strict=False)
        make_pcurve = lambda uv: pcurves.get(*uv)  # noqa: E731
    loop_items = zip(
        block.loop_edges.reshape(-1).tolist(),
        block.loop_forward.reshape(-1).tolist(),
        rows,
        strict=False,
    )
    reversed_edges = [e.Reversed() for e in edges]
    for f in range(nf):
        surf = factory.make(points, weights)
        face = TopoDS_Face()
        builder.MakeFace(face, surf, loc, tol)
        wire = TopoDS_Wire()
        builder.MakeWire(wire)
        for e, forward, uv in islice(loop_items, n_loop):
            edge = edges[e]
            builder.UpdateEdge(edge, make_pcurve(uv), face, tol)
            builder.Add(wire, edge if forward else reversed_edges[e])
        wire.Closed(True)
        builder.Add(face, wire)
        builder.Add(shells[piece[f]], face)


def _planar_face(builder: BRep_Builder, desc: ShellDescription, pf, edges, tol: float):
    """A ``Geom_Plane`` face bounded by its loops; each edge gets its exact pcurve on the
    plane (the 3D curve's poles in plane coordinates, same weights and parameter)."""
    from OCP.Geom import Geom_Plane
    from OCP.gp import gp_Ax3, gp_Dir

    o, (u, v) = np.asarray(pf.origin, float), np.asarray(pf.axes, float)
    n = np.cross(u, v)
    plane = Geom_Plane(gp_Ax3(gp_Pnt(*o), gp_Dir(*n), gp_Dir(*u)))
    face = TopoDS_Face()
    builder.MakeFace(face, plane, tol)
    k = desc.edge_degree
    knots, mults = _real_array([0.0, 1.0]), _int_array([k + 1, k + 1])
    for ids, fws in pf.loops:
        wire = TopoDS_Wire()
        builder.MakeWire(wire)
        for e, fw in zip(np.asarray(ids).tolist(), np.asarray(fws).tolist(), strict=True):
            uvp = pf.to_uv(desc.edge_poles[e])
            arr = TColgp_Array1OfPnt2d(1, k + 1)
            for i, (a, b) in enumerate(uvp.tolist(), 1):
                arr.SetValue(i, gp_Pnt2d(a, b))
            if desc.edge_weights is None:
                c2 = Geom2d_BSplineCurve(arr, knots, mults, k)
            else:
                w = TColStd_Array1OfReal(1, k + 1)
                for i, x in enumerate(np.asarray(desc.edge_weights[e], float).tolist(), 1):
                    w.SetValue(i, x)
                c2 = Geom2d_BSplineCurve(arr, w, knots, mults, k)
            builder.UpdateEdge(edges[e], c2, face, tol)
            builder.Add(wire, edges[e] if fw else edges[e].Reversed())
        wire.Closed(True)
        builder.Add(face, wire)
    return face


def build_shell(desc: ShellDescription, tol: float | None = None):
    """Build an OCCT shell whose topology and geometry are exactly those of ``desc``.

    Args:
        desc: kernel-neutral description of the shell (see :mod:`lnsurf_cad.faces`).
        tol: tolerance given to vertices, edges and faces; default
            :func:`default_tolerance` (1e-7 × bounding-box diagonal); edges with a
            tolerance of their own (``desc.edge_tolerance``) get that.

    Returns:
        A ``TopoDS_Shell`` with one face per description face, in block order, sharing
        edges and vertices as described; flagged closed if ``desc.is_closed``.  A
        description flagged ``solid`` gives the ``TopoDS_Solid`` bounded by that shell (by
        several: the outer one and the voids' shells, for a hollow thick solid).  A
        description in several connected pieces (an offset whose sides separate along
        creases) gives a ``TopoDS_Compound`` of one shell per piece.

    Raises:
        InputError: the description arrays are inconsistent.
    """
    check_description(desc)
    if tol is None:
        tol = default_tolerance(desc)
    builder = BRep_Builder()
    verts = _make_vertices(builder, np.asarray(desc.vertices, dtype=float), tol)
    edges = _make_edges(builder, desc, verts, tol)
    label, n = desc.face_components()
    shells = [TopoDS_Shell() for _ in range(n)]
    for sh in shells:
        builder.MakeShell(sh)
    pcurves = _PCurves()
    start = 0
    for block in desc.blocks:
        _make_faces(builder, block, edges, pcurves, tol, shells,
                    label[start : start + block.n_faces].tolist())
        start += block.n_faces
    for pf in desc.planar_faces:
        builder.Add(shells[int(label[start])], _planar_face(builder, desc, pf, edges, tol))
        start += 1
    # Curves and pcurves share one parametrisation on [0, 1] by construction.
    for edge in edges:
        if BRep_Tool.Degenerated_s(edge):
            builder.Range(edge, 0.0, 1.0)
        builder.SameRange(edge, True)
        builder.SameParameter(edge, True)
    if getattr(desc, "solid", False):  # closed shells bounding a solid (with voids)
        from OCP.BRepLib import BRepLib
        from OCP.TopoDS import TopoDS_Solid

        solid = TopoDS_Solid()
        builder.MakeSolid(solid)
        for sh in shells:  # piece 0 is the outer shell, the others bound voids
            sh.Closed(True)
            builder.Add(solid, sh)
        BRepLib.OrientClosedSolid_s(solid)  # the faces point outwards already; this checks
        return solid
    if n == 1:
        shells[0].Closed(desc.is_closed)
        return shells[0]
    from OCP.TopoDS import TopoDS_Compound

    comp = TopoDS_Compound()
    builder.MakeCompound(comp)
    for sh in shells:
        builder.Add(comp, sh)
    return comp


def polyhedral_volume(shape: TopoDS_Shape) -> tuple[float, float]:
    """Signed volume enclosed by the vertex polygons of the faces, and the bbox diagonal.

    Each face's outer loop is fan-triangulated through its vertices, in the face's
    orientation; for a closed shell this is the volume of the inscribed polyhedron
    (positive when the face normals point outwards).  Fast (no surface integration):
    used to orient solids.
    """
    tris = []
    fit = TopoDS_Iterator(shape)
    stack = [fit]
    while stack:
        it = stack[-1]
        if not it.More():
            stack.pop()
            continue
        sub = it.Value()
        it.Next()
        if sub.ShapeType() != TopAbs_FACE:
            stack.append(TopoDS_Iterator(sub))
            continue
        sign = -1.0 if sub.Orientation() == TopAbs_REVERSED else 1.0
        wit = TopoDS_Iterator(sub.Oriented(TopAbs_FORWARD))
        if not wit.More():
            continue
        pts = []
        eit = TopoDS_Iterator(wit.Value())  # first (outer) wire
        while eit.More():
            p = BRep_Tool.Pnt_s(TopExp.FirstVertex_s(TopoDS.Edge_s(eit.Value()), True))
            pts.append((p.X(), p.Y(), p.Z()))
            eit.Next()
        for k in range(1, len(pts) - 1):
            tris.append((pts[0], pts[k], pts[k + 1], sign))
    if not tris:
        return 0.0, 0.0
    a = np.array([t[:3] for t in tris])
    signs = np.array([t[3] for t in tris])
    vol = float(np.sum(signs * np.einsum("ij,ij->i", a[:, 0], np.cross(a[:, 1], a[:, 2])))) / 6
    flat = a.reshape(-1, 3)
    return vol, float(np.linalg.norm(flat.max(axis=0) - flat.min(axis=0)))


def make_solid(
    shell: TopoDS_Shell, check: bool = True, outward: bool | None = None
) -> TopoDS_Solid:
    """Make a solid bounded by a closed shell, oriented to have positive volume.

    Args:
        shell: a closed shell (e.g. from :func:`build_shell` of a closed description).
        check: verify the solid with ``BRepCheck_Analyzer`` and, if invalid, try
            ``ShapeFix_Solid`` once (costs about as much as building the shell).
        outward: True if the shell's face normals are known to point outwards (the
            shell is used as is), False if inwards (it is reversed); None to decide
            from the sign of :func:`polyhedral_volume`, falling back to OCCT's
            classification (``BRepLib::OrientClosedSolid``, slow) when that polyhedron
            is too flat to tell.

    Returns:
        The solid (its shell is the given one, possibly reversed).

    Raises:
        ConstructionError: the shell is not closed or no valid solid results.
    """
    if not BRep_Tool.IsClosed_s(shell):
        raise ConstructionError("cannot make a solid: the shell is not closed")
    classify = False
    if outward is None:
        vol, diag = polyhedral_volume(shell)
        classify = abs(vol) <= 1e-6 * diag**3
        outward = vol > 0
    oriented = shell if outward else TopoDS.Shell_s(shell.Reversed())
    maker = BRepBuilderAPI_MakeSolid(oriented)
    if not maker.IsDone():
        raise ConstructionError("cannot make a solid: BRepBuilderAPI_MakeSolid failed")
    solid = maker.Solid()
    if classify:
        BRepLib.OrientClosedSolid_s(solid)
    if check and not BRepCheck_Analyzer(solid).IsValid():
        fixer = ShapeFix_Solid(solid)
        fixer.Perform()
        fixed = fixer.Solid()
        if fixed.IsNull() or not BRepCheck_Analyzer(fixed).IsValid():
            raise ConstructionError("the solid bounded by the shell is not valid")
        solid = TopoDS.Solid_s(fixed)
    return solid


def face_surfaces(shape: TopoDS_Shape) -> list[tuple[TopoDS_Face, object]]:
    """Faces of ``shape`` in exploration order, each with its ``Geom_Surface``.

    For a shell from :func:`build_shell` the order is the description's face order.
    The surface is ``BRep_Tool::Surface(face)``: for a located face it is a transformed
    copy, i.e. it already includes the location.
    """
    out = []
    exp = TopExp_Explorer(shape, TopAbs_FACE)
    while exp.More():
        face = TopoDS.Face_s(exp.Current())
        out.append((face, BRep_Tool.Surface_s(face)))
        exp.Next()
    return out


def evaluate_faces(shape: TopoDS_Shape, uv: np.ndarray) -> np.ndarray:
    """Evaluate the OCCT surfaces of all faces of ``shape`` at parameters ``uv``.

    Args:
        shape: any shape; its faces are taken in :func:`face_surfaces` order.
        uv: (M, 2) parameters shared by all faces, or (F, M, 2) per face.

    Returns:
        (F, M, 3) points in global coordinates (face locations included).
    """
    faces = face_surfaces(shape)
    uv = np.asarray(uv, dtype=float)
    if uv.ndim == 2:
        uv = np.broadcast_to(uv, (len(faces),) + uv.shape)
    if uv.shape[0] != len(faces):
        raise InputError(f"evaluate_faces: {uv.shape[0]} uv sets for {len(faces)} faces")
    out = np.empty(uv.shape[:2] + (3,))
    for f, ((_face, surf), pts) in enumerate(zip(faces, uv.tolist(), strict=True)):
        for m, (u, v) in enumerate(pts):
            p = surf.Value(u, v)
            out[f, m] = (p.X(), p.Y(), p.Z())
    return out


def make_bspline_surface(poles: np.ndarray, weights: np.ndarray | None, layout: BSplineLayout):
    """One Geom_BSplineSurface from (nu, nv, 3) poles, optional (nu, nv) weights."""
    nu, nv = poles.shape[:2]
    factory = _SurfaceFactory(layout, nu, nv, weights is not None)
    pit = iter(np.asarray(poles, dtype=float).reshape(-1).tolist())
    wit = None if weights is None else iter(np.asarray(weights, float).reshape(-1).tolist())
    return factory.make(zip(pit, pit, pit, strict=False), wit)
