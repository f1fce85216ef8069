"""OCCT faces as sources for the LN conversion (:mod:`lnsurf_cad.convert`), and the
OCCT side of its output.

* :func:`read_shape` reads BREP or STEP files; :func:`shape_faces` lists their faces.
* :class:`OccShape` / :class:`OccFace` implement the kernel-neutral face-source interface
  of :mod:`lnsurf_cad.convert.source` with OCCT evaluation: points and derivatives from
  the face's ``Geom_Surface`` (location included), normals reversed on REVERSED faces,
  Gaussian curvature from ``GeomLProp_SLProps``, trims from
  ``BRepTopAdaptor_FClass2d``, and the boundary as pcurves (``BRepAdaptor_Curve2d``) of
  edges numbered once per shape, so adjacent faces are sampled at the same edge points.
* :func:`project_points` measures distances with ``GeomAPI_ProjectPointOnSurf``
  (independent of the conversion's own projection).
* :func:`offset_kept_face` is the fallback for faces that stay as they are (planes,
  cylinders, parabolic B-splines): a plane is translated (exact), other faces are
  offset by ``BRepOffsetAPI_MakeOffsetShape`` (analytic surfaces stay analytic and
  exact; free-form faces get OCCT's procedural ``Geom_OffsetSurface``).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
from OCP.BRep import BRep_Builder, BRep_Tool
from OCP.BRepAdaptor import BRepAdaptor_Curve2d, BRepAdaptor_Surface
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace, BRepBuilderAPI_Transform
from OCP.BRepCheck import BRepCheck_Analyzer
from OCP.BRepTools import BRepTools, BRepTools_WireExplorer
from OCP.BRepTopAdaptor import BRepTopAdaptor_FClass2d
from OCP.GeomAbs import GeomAbs_SurfaceType
from OCP.GeomAPI import GeomAPI_ProjectPointOnSurf
from OCP.GeomLib import GeomLib_IsPlanarSurface
from OCP.GeomLProp import GeomLProp_SLProps
from OCP.gp import gp_Pnt, gp_Pnt2d, gp_Trsf, gp_Vec
from OCP.TopAbs import (
    TopAbs_EDGE,
    TopAbs_FACE,
    TopAbs_FORWARD,
    TopAbs_IN,
    TopAbs_ON,
    TopAbs_REVERSED,
    TopAbs_VERTEX,
    TopAbs_WIRE,
)
from OCP.TopExp import TopExp, TopExp_Explorer
from OCP.TopoDS import TopoDS, TopoDS_Compound, TopoDS_Face, TopoDS_Shape
from OCP.TopTools import TopTools_IndexedMapOfShape

from lnsurf_cad.convert.source import BoundaryCurve, FaceSource, ShapeSource, cell_grid
from lnsurf_cad.errors import InputError

__all__ = [
    "OccFace",
    "OccShape",
    "face_window",
    "make_compound",
    "offset_kept_face",
    "project_points",
    "read_shape",
    "shape_faces",
    "to_topods_face",
]

_KINDS = {
    GeomAbs_SurfaceType.GeomAbs_Plane: "plane",
    GeomAbs_SurfaceType.GeomAbs_Cylinder: "cylinder",
    GeomAbs_SurfaceType.GeomAbs_Cone: "cone",
    GeomAbs_SurfaceType.GeomAbs_Sphere: "sphere",
    GeomAbs_SurfaceType.GeomAbs_Torus: "torus",
    GeomAbs_SurfaceType.GeomAbs_BezierSurface: "bezier",
    GeomAbs_SurfaceType.GeomAbs_BSplineSurface: "bspline",
    GeomAbs_SurfaceType.GeomAbs_SurfaceOfRevolution: "revolution",
    GeomAbs_SurfaceType.GeomAbs_SurfaceOfExtrusion: "extrusion",
    GeomAbs_SurfaceType.GeomAbs_OffsetSurface: "offset",
}
#: Surface kinds whose offsets OCCT represents exactly by a surface of the same kind.
ANALYTIC_OFFSET = ("plane", "cylinder", "cone", "sphere", "torus")


def read_shape(path: str | os.PathLike) -> TopoDS_Shape:
    """Read a BREP (``.brep``, ``.brp``) or STEP (``.step``, ``.stp``) file as one shape.

    Raises:
        InputError: missing file, unknown extension, or OCCT cannot read it.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such file")
    ext = p.suffix.lower()
    if ext in (".brep", ".brp"):
        shape = TopoDS_Shape()
        if not BRepTools.Read_s(shape, str(p), BRep_Builder()) or shape.IsNull():
            raise InputError(f"{p}: OCCT cannot read this BREP file")
        return shape
    if ext in (".step", ".stp", ".stpz"):
        from lnsurf_cad.occ.step import read_step_shape

        return read_step_shape(p)
    raise InputError(f"{p}: unknown file type {ext!r} (use .step, .stp, .brep or .brp)")


def shape_faces(shape: TopoDS_Shape) -> list[TopoDS_Face]:
    """The distinct faces of ``shape`` in exploration order (the face numbers of reports)."""
    m = TopTools_IndexedMapOfShape()
    TopExp.MapShapes_s(shape, TopAbs_FACE, m)
    return [TopoDS.Face_s(m.FindKey(i)) for i in range(1, m.Extent() + 1)]


def to_topods_face(obj) -> TopoDS_Face:
    """A ``TopoDS_Face`` from a cadquery/build123d Face, an OCP face, or a shape with
    exactly one face."""
    shape = getattr(obj, "wrapped", obj)
    if not isinstance(shape, TopoDS_Shape) or shape.IsNull():
        raise InputError(f"expected a face (cadquery, build123d or OCP), got {type(obj).__name__}")
    if shape.ShapeType() == TopAbs_FACE:
        return TopoDS.Face_s(shape)
    faces = shape_faces(shape)
    if len(faces) != 1:
        raise InputError(f"expected one face, the shape has {len(faces)} faces")
    return faces[0]


def face_window(face: TopoDS_Face, u: tuple[float, float], v: tuple[float, float]) -> TopoDS_Face:
    """The rectangle ``u × v`` (fractions of the face's uv bounds) of the face's surface, as
    a new untrimmed face with the same orientation (e.g. a window of a huge terrain)."""
    u0, u1, v0, v1 = BRepTools.UVBounds_s(face)
    a, b = (u0 + (u1 - u0) * float(x) for x in u)
    c, d = (v0 + (v1 - v0) * float(x) for x in v)
    mk = BRepBuilderAPI_MakeFace(BRep_Tool.Surface_s(face), a, b, c, d, 1e-7)
    if not mk.IsDone():
        raise InputError("cannot make the face window (empty or outside the surface)")
    out = mk.Face()
    return TopoDS.Face_s(out.Oriented(face.Orientation()))


class OccFace(FaceSource):
    """One OCCT face as a conversion source (see :mod:`lnsurf_cad.convert.source`).

    Attributes (besides the interface): ``face`` (the ``TopoDS_Face`` as found in the
    shape), ``surface`` (its ``Geom_Surface``, location included), ``seconds`` (time spent
    in OCCT calls for this face, accumulated).
    """

    def __init__(self, face: TopoDS_Face, index: int = 0, edge_map=None, vertex_map=None):
        self.face = face
        self.index = int(index)
        self.sign = -1.0 if face.Orientation() == TopAbs_REVERSED else 1.0
        self._fwd = TopoDS.Face_s(face.Oriented(TopAbs_FORWARD))
        self.surface = BRep_Tool.Surface_s(face)
        adaptor = BRepAdaptor_Surface(face)
        self.kind = _KINDS.get(adaptor.GetType(), "other")
        if self.kind in ("bspline", "bezier", "other"):
            if GeomLib_IsPlanarSurface(self.surface, 1e-9).IsPlanar():
                self.planar = True
            else:
                self.planar = False
        else:
            self.planar = self.kind == "plane"
        self.name = f"face {self.index} ({self.kind}{', reversed' if self.sign < 0 else ''})"
        self.uv_bounds = tuple(BRepTools.UVBounds_s(face))
        self._per = (
            adaptor.UPeriod() if adaptor.IsUPeriodic() else 0.0,
            adaptor.VPeriod() if adaptor.IsVPeriodic() else 0.0,
        )
        self.seconds = 0.0
        self._props1 = GeomLProp_SLProps(self.surface, 1, 1e-9)
        self._props2 = GeomLProp_SLProps(self.surface, 2, 1e-9)
        self._classifier = None
        if edge_map is None or vertex_map is None:
            edge_map, vertex_map = TopTools_IndexedMapOfShape(), TopTools_IndexedMapOfShape()
            TopExp.MapShapes_s(face, TopAbs_EDGE, edge_map)
            TopExp.MapShapes_s(face, TopAbs_VERTEX, vertex_map)
        self.boundary = self._boundary(edge_map, vertex_map)
        self.analytic_offset = self.kind in ANALYTIC_OFFSET or self.planar
        self._fast = _numpy_surface(self.surface)

    # ------------------------------------------------------------------ interface
    @property
    def periodic(self):
        return self._per

    @property
    def param_bounds(self):
        """The surface's own bounds, limited to the face's uv box grown by half its span."""
        a, b, c, d = self.surface.Bounds()
        u0, u1, v0, v1 = self.uv_bounds
        du, dv = 0.5 * (u1 - u0), 0.5 * (v1 - v0)
        return (max(a, u0 - du), min(b, u1 + du), max(c, v0 - dv), min(d, v1 + dv))

    def eval(self, uv):
        t = time.perf_counter()
        uv = np.asarray(uv, float).reshape(-1, 2)
        # B-spline/Bézier: numpy evaluation (checked against OCCT); else OCCT per point
        out = self._fast.d1(uv) if self._fast is not None else _occt_d1(self.surface, uv)
        self.seconds += time.perf_counter() - t
        return out

    def normals(self, uv):
        uv = np.asarray(uv, float).reshape(-1, 2)
        _, su, sv = self.eval(uv)
        n = np.cross(su, sv)
        ln = np.linalg.norm(n, axis=1)
        scale = np.linalg.norm(su, axis=1) * np.linalg.norm(sv, axis=1)
        bad = ~(ln > 1e-10 * np.maximum(scale, 1e-300))
        if bad.any():
            n[bad] = [self._singular_normal(u, v) for u, v in uv[bad]]
            ln[bad] = np.linalg.norm(n[bad], axis=1)
        return self.sign * n / ln[:, None]

    def _singular_normal(self, u, v):
        """Normal at a singular parameter (pole): OCCT's limit normal, else a nudge inward."""
        t = time.perf_counter()
        pr = self._props1
        pr.SetParameters(u, v)
        if pr.IsNormalDefined():
            d = pr.Normal()
            self.seconds += time.perf_counter() - t
            return (d.X(), d.Y(), d.Z())
        u0, u1, v0, v1 = self.uv_bounds
        cu, cv = 0.5 * (u0 + u1), 0.5 * (v0 + v1)
        for eps in (1e-7, 1e-5, 1e-3):
            uu, vv = u + eps * (cu - u), v + eps * (cv - v)
            p, du, dv = gp_Pnt(), gp_Vec(), gp_Vec()
            self.surface.D1(uu, vv, p, du, dv)
            n = np.cross([du.X(), du.Y(), du.Z()], [dv.X(), dv.Y(), dv.Z()])
            if np.linalg.norm(n) > 0:
                self.seconds += time.perf_counter() - t
                return tuple(n)
        self.seconds += time.perf_counter() - t
        return (np.nan, np.nan, np.nan)

    def curvature(self, uv):
        t = time.perf_counter()
        uv = np.asarray(uv, float).reshape(-1, 2)
        out = np.full(len(uv), np.nan)
        pr = self._props2
        for i, (u, v) in enumerate(uv.tolist()):
            pr.SetParameters(u, v)
            if pr.IsCurvatureDefined():
                out[i] = pr.GaussianCurvature()
        self.seconds += time.perf_counter() - t
        return out

    def fundamental_forms(self, uv):
        from lnsurf_cad.convert.source import _forms

        t = time.perf_counter()
        uv = np.asarray(uv, float).reshape(-1, 2)
        p, d1u, d1v, d2u, d2v, d2uv = gp_Pnt(), gp_Vec(), gp_Vec(), gp_Vec(), gp_Vec(), gp_Vec()
        rows = []
        d2 = self.surface.D2
        for u, v in uv.tolist():
            d2(u, v, p, d1u, d1v, d2u, d2v, d2uv)
            rows.append(d1u.Coord() + d1v.Coord() + d2u.Coord() + d2uv.Coord() + d2v.Coord())
        a = np.array(rows, float).reshape(-1, 15)
        self.seconds += time.perf_counter() - t
        return _forms(a[:, 0:3], a[:, 3:6], a[:, 6:9], a[:, 9:12], a[:, 12:15])

    def inside(self, uv):
        t = time.perf_counter()
        if self._classifier is None:
            u0, u1, v0, v1 = self.uv_bounds
            tol = 1e-9 * max(u1 - u0, v1 - v0, 1e-300)
            self._classifier = BRepTopAdaptor_FClass2d(self._fwd, tol)
        uv = np.asarray(uv, float).reshape(-1, 2)
        cl = self._classifier
        out = np.empty(len(uv), bool)
        finite = np.isfinite(uv).all(axis=1)  # OCCT's classifier does not return on inf
        for i, (u, v) in enumerate(uv.tolist()):
            if not finite[i]:
                out[i] = False
                continue
            s = cl.Perform(gp_Pnt2d(u, v))
            out[i] = s == TopAbs_IN or s == TopAbs_ON
        self.seconds += time.perf_counter() - t
        return out

    # ------------------------------------------------------------------ boundary
    def _boundary(self, edge_map, vertex_map) -> list[BoundaryCurve]:
        out = []
        wexp = TopExp_Explorer(self._fwd, TopAbs_WIRE)
        while wexp.More():
            we = BRepTools_WireExplorer(TopoDS.Wire_s(wexp.Current()), self._fwd)
            while we.More():
                edge = we.Current()
                out.append(self._curve(edge, edge_map, vertex_map))
                we.Next()
            wexp.Next()
        return out

    def _curve(self, edge, edge_map, vertex_map) -> BoundaryCurve:
        c2 = BRepAdaptor_Curve2d(edge, self._fwd)
        t0, t1 = c2.FirstParameter(), c2.LastParameter()
        ef = TopoDS.Edge_s(edge.Oriented(TopAbs_FORWARD))
        va, vb = TopExp.FirstVertex_s(ef), TopExp.LastVertex_s(ef)
        eid = edge_map.FindIndex(edge) - 1
        if eid < 0:
            raise InputError(f"{self.name}: an edge of its boundary is not in the shape")
        v0 = vertex_map.FindIndex(va) - 1 if not va.IsNull() else -1
        v1 = vertex_map.FindIndex(vb) - 1 if not vb.IsNull() else -1

        def uv(t, c2=c2, owner=self):
            s = time.perf_counter()
            res = np.empty((len(t), 2))
            for i, x in enumerate(np.asarray(t, float).tolist()):
                p = c2.Value(x)
                res[i] = (p.X(), p.Y())
            owner.seconds += time.perf_counter() - s
            return res

        return BoundaryCurve(
            edge=eid, v0=v0, v1=v1, t0=t0, t1=t1, uv=uv,
            degenerate=bool(BRep_Tool.Degenerated_s(ef)),
        )


class OccShape(ShapeSource):
    """The faces of an OCCT shape (all, or a selection by face number) as one conversion
    source; edges and vertices are numbered once for the whole shape so that faces that
    share an edge are sampled at the same points."""

    def __init__(self, shape, faces=None, label: str = ""):
        shape = getattr(shape, "wrapped", shape)
        if not isinstance(shape, TopoDS_Shape) or shape.IsNull():
            raise InputError(f"expected an OCCT shape, got {type(shape).__name__}")
        self.shape = shape
        all_faces = shape_faces(shape)
        if not all_faces:
            raise InputError(f"{label or 'shape'}: has no faces")
        if faces is None:
            faces = range(len(all_faces))
        faces = list(faces)
        for f in faces:
            if not 0 <= int(f) < len(all_faces):
                raise InputError(
                    f"{label or 'shape'}: face {f} does not exist (faces 0-{len(all_faces) - 1})"
                )
        em, vm = TopTools_IndexedMapOfShape(), TopTools_IndexedMapOfShape()
        TopExp.MapShapes_s(shape, TopAbs_EDGE, em)
        TopExp.MapShapes_s(shape, TopAbs_VERTEX, vm)
        self.n_faces_total = len(all_faces)
        super().__init__([OccFace(all_faces[int(f)], int(f), em, vm) for f in faces], label)


def project_points(face: OccFace, points: np.ndarray) -> np.ndarray:
    """Distances of points to the face's surface by ``GeomAPI_ProjectPointOnSurf`` (within
    the face's uv bounds), independent of the conversion's own Gauss–Newton projection."""
    u0, u1, v0, v1 = face.uv_bounds
    out = np.empty(len(points))
    proj = GeomAPI_ProjectPointOnSurf()
    proj.Init(face.surface, u0, u1, v0, v1, 1e-9)
    for i, (x, y, z) in enumerate(np.asarray(points, float).tolist()):
        proj.Perform(gp_Pnt(x, y, z))
        out[i] = proj.LowerDistance() if proj.NbPoints() else np.nan
    return out


def _occt_d1(surface, uv):
    """Points and first derivatives of an OCCT surface at uv (M, 2), one D1 call each."""
    p, du, dv = gp_Pnt(), gp_Vec(), gp_Vec()
    d1, pc, uc, vc = surface.D1, p.Coord, du.Coord, dv.Coord
    rows = []
    for u, v in np.asarray(uv, float).reshape(-1, 2).tolist():
        d1(u, v, p, du, dv)
        rows.append(pc() + uc() + vc())
    out = np.array(rows, float).reshape(-1, 9)
    return out[:, :3], out[:, 3:6], out[:, 6:]


def _numpy_surface(surface):
    """A :class:`lnsurf_cad.bspline.BSplineSurface` with the data of a non-periodic
    B-spline or Bézier surface, or None (other kinds, or a mismatch with OCCT's own D1 at
    test points beyond 1e-12 relative: then OCCT evaluates every point)."""
    from OCP.Geom import Geom_BezierSurface, Geom_BSplineSurface

    from lnsurf_cad.bspline import BSplineSurface

    if isinstance(surface, Geom_BSplineSurface):
        if surface.IsUPeriodic() or surface.IsVPeriodic():
            return None
        nu, nv = surface.NbUPoles(), surface.NbVPoles()
        ku = np.array([surface.UKnot(i) for i in range(1, surface.NbUKnots() + 1)])
        mu = np.array([surface.UMultiplicity(i) for i in range(1, surface.NbUKnots() + 1)])
        kv = np.array([surface.VKnot(i) for i in range(1, surface.NbVKnots() + 1)])
        mv = np.array([surface.VMultiplicity(i) for i in range(1, surface.NbVKnots() + 1)])
        du, dv = surface.UDegree(), surface.VDegree()
    elif isinstance(surface, Geom_BezierSurface):
        nu, nv = surface.NbUPoles(), surface.NbVPoles()
        du, dv = nu - 1, nv - 1
        ku = kv = np.array([0.0, 1.0])
        mu, mv = np.array([nu, nu]), np.array([nv, nv])
    else:
        return None
    poles = np.array([[surface.Pole(i, j).Coord() for j in range(1, nv + 1)]
                      for i in range(1, nu + 1)], float)
    rational = surface.IsURational() or surface.IsVRational()
    weights = (np.array([[surface.Weight(i, j) for j in range(1, nv + 1)]
                         for i in range(1, nu + 1)], float) if rational else None)
    fast = BSplineSurface(poles, weights, ku, mu, kv, mv, du, dv)
    a, b, c, d = surface.Bounds()
    g = np.random.default_rng(0).random((16, 2))
    uv = np.column_stack([a + (b - a) * g[:, 0], c + (d - c) * g[:, 1]])
    uv = np.vstack([uv, [[a, c], [b, d], [a, d], [b, c]]])
    ref = _occt_d1(surface, uv)
    got = fast.d1(uv)
    for r, x in zip(ref, got, strict=True):
        scale = max(1.0, float(np.abs(r).max()))
        if not np.all(np.abs(r - x) <= 1e-12 * scale):
            return None
    return fast


def offset_kept_face(face: OccFace, distance: float, max_tolerance: float | None = None):
    """Offset of a face kept as it is, and how it was made.

    Args:
        face: the kept face.
        distance: offset distance along the face normal.
        max_tolerance: largest edge / vertex tolerance accepted on OCCT's offset (default:
            10× the face's own).  OCCT's simple offset "succeeds" on faces where the join
            fails by giving its edges tolerances of the size of the offset itself; such a
            face passes BRepCheck but its boundary is not where the offset is.

    Returns:
        (shape, how): ``how`` is ``"translated plane (exact)"``, ``"analytic <kind>
        (exact)"`` or ``"OCCT <type>"`` for the procedural offset of a free-form face.
        ``shape`` is None if OCCT gave no valid offset; ``how`` then says why (and whether
        the offset self-intersects: 1 + d·κ ≤ 0 at a sampled point of the face).
    """
    from OCP.BRepOffset import BRepOffset_Skin
    from OCP.BRepOffsetAPI import BRepOffsetAPI_MakeOffsetShape
    from OCP.GeomAbs import GeomAbs_Arc

    if face.planar:
        u0, u1, v0, v1 = face.uv_bounds
        n = face.normals(np.array([[0.5 * (u0 + u1), 0.5 * (v0 + v1)]]))[0]
        tr = gp_Trsf()
        tr.SetTranslation(gp_Vec(*(distance * n)))
        return BRepBuilderAPI_Transform(face.face, tr, True).Shape(), "translated plane (exact)"
    limit = 10 * max_shape_tolerance(face.face) if max_tolerance is None else max_tolerance
    shape, why = None, "OCCT offset failed"
    # the join algorithm first; where it fails or gives an invalid face (e.g. a sphere face
    # with a pole; a wire that crosses itself on a strongly curved face), OCCT's simple
    # offset (offset surface per face, edges rebuilt), which has no joins to make.  A
    # result is taken only if it passes BRepCheck: every face written must be valid.
    for how in ("join", "simple"):
        mk = BRepOffsetAPI_MakeOffsetShape()
        try:
            if how == "join":
                mk.PerformByJoin(face.face, float(distance), 1e-7, BRepOffset_Skin, False,
                                 False, GeomAbs_Arc)
            else:
                mk.PerformBySimple(face.face, float(distance))
            if mk.IsDone() and not mk.Shape().IsNull():
                tol = max_shape_tolerance(mk.Shape())
                if not is_valid(mk.Shape()):
                    why = "OCCT's offset is not valid (BRepCheck)"
                elif tol > limit:
                    why = (f"OCCT's offset has edge tolerances up to {tol:.2g} "
                           f"(accepted: {limit:.2g})")
                else:
                    shape = mk.Shape()
                    break
        except Exception as exc:  # noqa: BLE001 - OCCT raises Standard_Failure subclasses
            why = f"OCCT offset failed ({type(exc).__name__})"
    if shape is None:
        worst = _offset_regularity(face, distance)
        if worst <= 0:
            why += f"; the offset self-intersects (1 − d·κ down to {worst:.2g})"
        return None, "no offset written: " + why
    faces = shape_faces(shape)
    kinds = sorted({_KINDS.get(BRepAdaptor_Surface(f).GetType(), "other") for f in faces})
    exact = all(k in ANALYTIC_OFFSET for k in kinds)
    how = f"analytic {'/'.join(kinds)} (exact)" if exact else f"OCCT {'/'.join(kinds)} surface"
    return shape, how


def max_shape_tolerance(shape) -> float:
    """Largest edge / vertex / face tolerance of a shape."""
    from OCP.ShapeAnalysis import ShapeAnalysis_ShapeTolerance

    return float(ShapeAnalysis_ShapeTolerance().Tolerance(shape, 1))


def _face_samples(face: OccFace, n: int) -> np.ndarray:
    """(m, 2) parameters inside the face: an n × n grid, refined on narrow faces (where
    no grid point falls inside), else points of its boundary curves."""
    for k in (n, 5 * n, 25 * n):
        uv = cell_grid(face.uv_bounds, k)
        uv = uv[face.inside(uv)]
        if len(uv):
            return uv if len(uv) <= n * n else uv[:: len(uv) // (n * n) + 1]
    t = (np.arange(n) + 0.5) / n
    return np.concatenate([c.uv(c.t0 + (c.t1 - c.t0) * t) for c in face.boundary
                           if not c.degenerate] or [np.zeros((0, 2))])


def _offset_regularity(face: OccFace, distance: float, n: int = 15) -> float:
    """min over samples of 1 − d·κᵢ, κᵢ the eigenvalues of I⁻¹·II with II = x_uv·n and n
    the face's normal (the convention of :mod:`lnsurf_cad.ln.offset`): ≤ 0 where the
    offset at d self-intersects or is singular."""
    uv = _face_samples(face, n)
    if not len(uv):
        return float("inf")
    first, second = face.fundamental_forms(uv)
    ok = np.abs(np.linalg.det(first)) > 1e-300
    if not ok.any():
        return float("inf")
    shape_op = np.linalg.solve(first[ok], face.sign * second[ok])
    k = np.linalg.eigvals(shape_op).real
    return float(np.min(1 - distance * k))


def offset_face_error(face: OccFace, shape, distance: float, n: int = 9) -> float:
    """Max distance between p + d·n of the original face (sample points inside the face,
    on narrow faces on its boundary) and the offset shape (its faces' surfaces, by
    projection)."""
    uv = _face_samples(face, n)
    if not len(uv):
        return float("nan")
    p, _, _ = face.eval(uv)
    q = p + distance * face.normals(uv)
    return float(distance_to_shape(shape, q).max())


def distance_to_shape(shape, points: np.ndarray, tol: float = 1e-10) -> np.ndarray:
    """Distance of each point to the faces of ``shape``, inside their trims.

    Each point is projected onto each face's surface (``GeomAPI_ProjectPointOnSurf``
    within the face's uv bounds) and the foot point is kept only if it lies inside the
    face (``BRepTopAdaptor_FClass2d``); where no face has its foot point inside, the
    distance comes from ``BRepExtrema_DistShapeShape`` (edges and vertices included).
    Projecting onto the untrimmed surfaces alone underestimates the distance to trimmed
    faces -- an LN face is a triangle trimmed out of a larger tensor patch: on
    ec_turbine-A face 29 an exact offset at 1.5 measured 0.21 too close that way.
    """
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeVertex
    from OCP.BRepExtrema import BRepExtrema_DistShapeShape

    pts = np.asarray(points, float).reshape(-1, 3)
    best = np.full(len(pts), np.inf)
    for f in shape_faces(shape):
        a, b, c, d = BRepTools.UVBounds_s(f)
        proj = GeomAPI_ProjectPointOnSurf()
        proj.Init(BRep_Tool.Surface_s(f), a, b, c, d, tol)
        cls = BRepTopAdaptor_FClass2d(f, 1e-9 * max(b - a, d - c, 1e-300))
        for i, (x, y, z) in enumerate(pts.tolist()):
            proj.Perform(gp_Pnt(x, y, z))
            if not proj.NbPoints():
                continue
            u, v = proj.LowerDistanceParameters()
            if cls.Perform(gp_Pnt2d(u, v)) in (TopAbs_IN, TopAbs_ON):
                best[i] = min(best[i], proj.LowerDistance())
    for i in np.nonzero(~np.isfinite(best))[0].tolist():  # no foot point inside a face
        ext = BRepExtrema_DistShapeShape(BRepBuilderAPI_MakeVertex(gp_Pnt(*pts[i])).Vertex(),
                                         shape)
        if ext.IsDone() and ext.NbSolution():
            best[i] = ext.Value()
    return best


def make_compound(shapes) -> TopoDS_Compound:
    """A compound of the given shapes (None entries skipped)."""
    comp = TopoDS_Compound()
    b = BRep_Builder()
    b.MakeCompound(comp)
    for s in shapes:
        if s is not None:
            b.Add(comp, getattr(s, "wrapped", s))
    return comp


def is_valid(shape) -> bool:
    """``BRepCheck_Analyzer`` validity."""
    return bool(BRepCheck_Analyzer(shape).IsValid())


# --------------------------------------------------------------------------- example faces
# Small analytic faces built with OCCT, for tests, benchmarks and documentation.


def torus_patch_face(R: float = 10.0, r: float = 3.0, tube=(-60.0, 60.0), sweep=90.0):
    """The outer (elliptic) part of a torus: tube angles ``tube`` (degrees, |v| < 90 keeps
    K > 0), swept by ``sweep`` degrees (``BRepPrimAPI_MakeTorus``)."""
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeTorus

    mk = BRepPrimAPI_MakeTorus(R, r, np.radians(tube[0]), np.radians(tube[1]), np.radians(sweep))
    faces = [f for f in shape_faces(mk.Shape())
             if BRepAdaptor_Surface(f).GetType() == GeomAbs_SurfaceType.GeomAbs_Torus]
    return max(faces, key=_face_area)


def ellipsoid_face(a: float = 4.0, c: float = 7.0, arc=(25.0, 155.0), sweep=120.0):
    """A face of a spheroid: the arc (degrees, from the axis) of the ellipse with semi-axes
    c (along z, the axis) and a, revolved by ``sweep`` degrees about z
    (``GC_MakeArcOfEllipse`` + ``BRepPrimAPI_MakeRevol``); no poles."""
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeEdge
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeRevol
    from OCP.GC import GC_MakeArcOfEllipse
    from OCP.gp import gp_Ax1, gp_Ax2, gp_Dir, gp_Elips

    # ellipse in the xz plane: major radius c along z, minor a along x
    el = gp_Elips(gp_Ax2(gp_Pnt(0, 0, 0), gp_Dir(0, -1, 0), gp_Dir(0, 0, 1)), c, a)
    arc_c = GC_MakeArcOfEllipse(el, np.radians(arc[0]), np.radians(arc[1]), True).Value()
    edge = BRepBuilderAPI_MakeEdge(arc_c).Edge()
    rev = BRepPrimAPI_MakeRevol(edge, gp_Ax1(gp_Pnt(0, 0, 0), gp_Dir(0, 0, 1)),
                                np.radians(sweep)).Shape()
    return shape_faces(rev)[0]


def bspline_bump_face(size: float = 10.0, height: float = 2.0, n: int = 6, trim: bool = False):
    """A bicubic B-spline dome over [-size/2, size/2]² (poles on the paraboloid
    z = height·(1 - 2(x² + y²)/size²), so K > 0 everywhere); with ``trim``, the face is
    trimmed by a circle of diameter 0.8·size (its pcurve is a B-spline)."""
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeEdge, BRepBuilderAPI_MakeWire
    from OCP.BRepLib import BRepLib
    from OCP.Geom import Geom_BSplineSurface
    from OCP.Geom2d import Geom2d_Circle
    from OCP.gp import gp_Ax2d, gp_Dir2d
    from OCP.TColgp import TColgp_Array2OfPnt
    from OCP.TColStd import TColStd_Array1OfInteger, TColStd_Array1OfReal

    xs = np.linspace(-size / 2, size / 2, n)
    poles = TColgp_Array2OfPnt(1, n, 1, n)
    for i, x in enumerate(xs):
        for j, y in enumerate(xs):
            z = height * (1 - 2 * (x * x + y * y) / size**2)
            poles.SetValue(i + 1, j + 1, gp_Pnt(float(x), float(y), float(z)))
    inner = n - 3  # clamped cubic: n poles, n - 2 distinct knots
    knots = TColStd_Array1OfReal(1, inner + 1)
    mults = TColStd_Array1OfInteger(1, inner + 1)
    for i in range(inner + 1):
        knots.SetValue(i + 1, i / inner)
        mults.SetValue(i + 1, 4 if i in (0, inner) else 1)
    srf = Geom_BSplineSurface(poles, knots, knots, mults, mults, 3, 3)
    if not trim:
        return BRepBuilderAPI_MakeFace(srf, 1e-7).Face()
    circ = Geom2d_Circle(gp_Ax2d(gp_Pnt2d(0.5, 0.5), gp_Dir2d(1, 0)), 0.4)
    e = BRepBuilderAPI_MakeEdge(circ, srf).Edge()
    w = BRepBuilderAPI_MakeWire(e).Wire()
    face = BRepBuilderAPI_MakeFace(srf, w, True).Face()
    BRepLib.BuildCurves3d_s(face)
    return face


def _face_area(face) -> float:
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    g = GProp_GProps()
    BRepGProp.SurfaceProperties_s(face, g)
    return g.Mass()
