"""Scenes and measurements from a STEP file, through OCCT (OCP imported lazily here only).

A STEP file holds no mesh, element status or LN data, so everything is measured on the
B-rep as read back: faces are tessellated with ``BRepMesh_IncrementalMesh``; normals and
curvatures come from ``BRepLProp_SLProps`` on each face's surface at the triangulation's
(u, v) nodes; the G¹ angle is the angle between the normals of the two faces of every
shared edge at points of that edge (each face evaluated at its own pcurve); the offsets'
backward distance is ``BRepExtrema_DistShapeShape`` from points on each offset body to
the ``base`` body.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from .scene import Curves, Layer, Scene

OFFSET_NAME = re.compile(r"^\s*offset\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*$")


def _occ():
    try:
        import OCP  # noqa: F401
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise InputError("reading STEP files needs OCP (pip install 'lnsurf-cad[occ]')") from exc


def read_bodies(path) -> list[tuple[str, object]]:
    """Named bodies of a STEP file (``lnsurf_cad.occ.read_step``)."""
    _occ()
    from ..occ import read_step

    bodies = read_step(path)
    if not bodies:
        raise InputError(f"STEP file {path}: no bodies in it")
    return bodies


def split_bodies(bodies):
    """(base, others): the body named ``base`` (else the first) and the rest, each with the
    offset distance parsed from its name (``offset 2`` -> 2.0) or None."""
    names = [n for n, _ in bodies]
    i = names.index("base") if "base" in names else 0
    base = bodies[i]
    others = []
    for j, (n, s) in enumerate(bodies):
        if j == i:
            continue
        m = OFFSET_NAME.match(n or "")
        others.append((n or f"body {j + 1}", s, float(m.group(1)) if m else None))
    return base, others


def _list_items(lst) -> list:
    """Items of a TopTools_ListOfShape (iterating it from Python is very slow; manifold
    edges have one or two faces, read with First/Last)."""
    n = lst.Size()
    if n == 0:
        return []
    if n == 1:
        return [lst.First()]
    if n == 2:
        return [lst.First(), lst.Last()]
    return list(lst)


class _Topology:
    """Faces, edges, vertices of a body and their incidences (exploration order)."""

    def __init__(self, shape):
        from OCP.BRep import BRep_Tool
        from OCP.TopAbs import TopAbs_EDGE, TopAbs_FACE
        from OCP.TopExp import TopExp
        from OCP.TopoDS import TopoDS
        from OCP.TopTools import (
            TopTools_IndexedDataMapOfShapeListOfShape,
            TopTools_IndexedMapOfShape,
        )

        self.shape = shape
        fmap = TopTools_IndexedMapOfShape()
        TopExp.MapShapes_s(shape, TopAbs_FACE, fmap)
        self.faces = [TopoDS.Face_s(fmap.FindKey(i)) for i in range(1, fmap.Extent() + 1)]
        self._fmap = fmap
        ef = TopTools_IndexedDataMapOfShapeListOfShape()
        TopExp.MapShapesAndAncestors_s(shape, TopAbs_EDGE, TopAbs_FACE, ef)
        self.edges, self.edge_faces, self.degenerated = [], [], []
        for i in range(1, ef.Extent() + 1):
            e = TopoDS.Edge_s(ef.FindKey(i))
            self.edges.append(e)
            self.degenerated.append(bool(BRep_Tool.Degenerated_s(e)))
            ids = []
            for f in _list_items(ef.FindFromIndex(i)):
                k = fmap.FindIndex(f) - 1
                if k not in ids:
                    ids.append(k)
            self.edge_faces.append(ids)

    def _vertex_map(self):
        """(vertex map, number of faces at each vertex), counted face by face."""
        cached = self.__dict__.get("_vf")
        if cached is None:
            from OCP.TopAbs import TopAbs_VERTEX
            from OCP.TopExp import TopExp
            from OCP.TopTools import TopTools_IndexedMapOfShape

            vmap = TopTools_IndexedMapOfShape()
            TopExp.MapShapes_s(self.shape, TopAbs_VERTEX, vmap)
            nf = np.zeros(vmap.Extent(), dtype=np.int64)
            for f in self.faces:
                fv = TopTools_IndexedMapOfShape()
                TopExp.MapShapes_s(f, TopAbs_VERTEX, fv)
                for j in range(1, fv.Extent() + 1):
                    nf[vmap.FindIndex(fv.FindKey(j)) - 1] += 1
            cached = self.__dict__["_vf"] = (vmap, nf)
        return cached

    def _vertices(self):
        from OCP.BRep import BRep_Tool
        from OCP.TopoDS import TopoDS

        vf, nf = self._vertex_map()
        pts = []
        for i in range(1, vf.Extent() + 1):
            p = BRep_Tool.Pnt_s(TopoDS.Vertex_s(vf.FindKey(i)))
            pts.append((p.X(), p.Y(), p.Z()))
        return np.array(pts, dtype=float).reshape(-1, 3), nf

    def centre_vertices(self):
        """Vertices of exactly three faces (element centres of an LN base shell), as a
        container supporting ``vertex in ...``, or None if there are none."""
        from OCP.TopoDS import TopoDS
        from OCP.TopTools import TopTools_MapOfShape

        vf, nf = self._vertex_map()
        idx = np.nonzero(nf == 3)[0]
        if len(idx) == 0:
            return None
        m = TopTools_MapOfShape()
        for i in idx:
            m.Add(TopoDS.Vertex_s(vf.FindKey(int(i) + 1)))

        class _In:
            def __contains__(self, v):
                return m.Contains(v)

            def __bool__(self):
                return True

        return _In()

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    def adjacency(self) -> np.ndarray:
        pairs = [(f[0], f[1]) for f in self.edge_faces if len(f) == 2]
        return np.array(pairs, dtype=np.int64).reshape(-1, 2)

    def size(self) -> float:
        from OCP.Bnd import Bnd_Box
        from OCP.BRepBndLib import BRepBndLib

        box = Bnd_Box()
        BRepBndLib.Add_s(self.shape, box)
        if box.IsVoid():
            return 0.0
        x0, y0, z0, x1, y1, z1 = box.Get()
        return float(np.linalg.norm([x1 - x0, y1 - y0, z1 - z0]))


def _mesh_parameters(n_faces: int, fine: bool = True) -> tuple[float, float]:
    """Relative linear and angular deflection: about 100k-300k triangles for the base
    (``fine``), a tenth of that for the translucent offsets."""
    if not fine:
        return (1e-3, 0.5) if n_faces <= 12000 else (3e-3, 0.8)
    if n_faces <= 3000:
        return 1e-4, 0.1
    if n_faces <= 12000:
        return 3e-4, 0.2
    return 1e-3, 0.5


def tessellate(topo: _Topology, name: str, size: float, curvature: bool = True) -> Layer:
    """Triangulate every face (BRepMesh) and evaluate normals (and curvatures) at its nodes
    with BRepLProp_SLProps on the face's surface; normals follow the face orientation."""
    from OCP.BRep import BRep_Tool
    from OCP.BRepAdaptor import BRepAdaptor_Surface
    from OCP.BRepLProp import BRepLProp_SLProps
    from OCP.BRepMesh import BRepMesh_IncrementalMesh
    from OCP.TopAbs import TopAbs_REVERSED
    from OCP.TopLoc import TopLoc_Location

    lin, ang = _mesh_parameters(topo.n_faces, fine=curvature)
    BRepMesh_IncrementalMesh(topo.shape, max(lin * size, 1e-9), False, ang, False)
    pts, nrm, gk, hk, tris, patch = [], [], [], [], [], []
    base = 0
    for fi, face in enumerate(topo.faces):
        loc = TopLoc_Location()
        tri = BRep_Tool.Triangulation_s(face, loc)
        if tri is None or tri.NbNodes() == 0:
            continue
        trsf = None if loc.IsIdentity() else loc.Transformation()
        rev = face.Orientation() == TopAbs_REVERSED
        sign = -1.0 if rev else 1.0
        props = BRepLProp_SLProps(BRepAdaptor_Surface(face), 2 if curvature else 1, 1e-9)
        nn = tri.NbNodes()
        P = np.empty((nn, 3))
        N = np.full((nn, 3), np.nan)
        K = np.full(nn, np.nan)
        Hm = np.full(nn, np.nan)
        has_uv = tri.HasUVNodes()
        for i in range(1, nn + 1):
            p = tri.Node(i) if trsf is None else tri.Node(i).Transformed(trsf)
            P[i - 1] = (p.X(), p.Y(), p.Z())
            if not has_uv:
                continue
            uv = tri.UVNode(i)
            props.SetParameters(uv.X(), uv.Y())
            if props.IsNormalDefined():
                d = props.Normal()
                N[i - 1] = (sign * d.X(), sign * d.Y(), sign * d.Z())
            if curvature and props.IsCurvatureDefined():
                K[i - 1] = props.GaussianCurvature()
                Hm[i - 1] = sign * props.MeanCurvature()
        T = np.array([tri.Triangle(i).Get() for i in range(1, tri.NbTriangles() + 1)],
                     dtype=np.int64).reshape(-1, 3) - 1
        if rev:
            T = T[:, ::-1]
        bad = ~np.all(np.isfinite(N), axis=1)
        if bad.any():  # singular points (collapsed sides): mean of the node's triangles
            fn = np.cross(P[T[:, 1]] - P[T[:, 0]], P[T[:, 2]] - P[T[:, 0]])
            acc = np.zeros((nn, 3))
            for c in range(3):
                np.add.at(acc, T[:, c], fn)
            N[bad] = acc[bad]
            N /= np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-300)
        pts.append(P)
        nrm.append(N)
        gk.append(K)
        hk.append(Hm)
        tris.append(T + base)
        patch.append(np.full(len(T), fi, dtype=np.int64))
        base += nn
    if not pts:
        raise InputError(f"body {name!r}: OCCT produced no triangulation")
    return Layer(
        name=name,
        points=np.concatenate(pts),
        normals=np.concatenate(nrm),
        tris=np.concatenate(tris),
        patch=np.concatenate(patch),
        gauss=np.concatenate(gk) if curvature else None,
        mean=np.concatenate(hk) if curvature else None,
    )


def edge_curves(topo: _Topology, m: int = 9):
    """Polylines (S, m, 3) of the body's edges: (shared edges, free edges, inner edges of
    the macro elements — shared edges ending at an element centre, a vertex of exactly 3
    faces), degenerated edges left out."""
    from OCP.BRepAdaptor import BRepAdaptor_Curve
    from OCP.TopExp import TopExp

    centres = topo.centre_vertices()
    shared, border, inner = [], [], []
    for e, faces, dg in zip(topo.edges, topo.edge_faces, topo.degenerated, strict=True):
        if dg:
            continue
        c = BRepAdaptor_Curve(e)
        t = np.linspace(c.FirstParameter(), c.LastParameter(), m)
        pts = []
        for u in t:
            p = c.Value(float(u))
            pts.append((p.X(), p.Y(), p.Z()))
        if len(faces) == 1:
            border.append(pts)
        elif centres and (TopExp.FirstVertex_s(e) in centres or TopExp.LastVertex_s(e) in centres):
            inner.append(pts)
        else:
            shared.append(pts)

    def arr(x):
        return np.array(x, dtype=float).reshape(-1, m, 3)

    return arr(shared), arr(border), arr(inner)


def mesh_points(topo: _Topology) -> tuple[np.ndarray, bool]:
    """B-rep vertices that are mesh points: an LN base shell's element centres are the only
    vertices with exactly three faces (mesh vertices have an even number)."""
    pts, nfaces = topo._vertices()
    keep = nfaces != 3
    return pts[keep], bool((~keep).any())


@dataclass
class _Body:
    name: str
    shape: object
    distance: float | None
    topo: _Topology
    layer: Layer | None = None


def _load(path) -> tuple[_Body, list[_Body], float]:
    bodies = read_bodies(path)
    (bname, bshape), others = split_bodies(bodies)
    base = _Body(bname or "base", bshape, None, _Topology(bshape))
    rest = [_Body(n, s, d, _Topology(s)) for n, s, d in others]
    return base, rest, base.topo.size()


def _tessellate_all(base: _Body, rest: list[_Body], size: float) -> None:
    base.layer = tessellate(base.topo, base.name, size)
    for b in rest:
        label = b.name if b.distance is None else f"offset {b.distance:+g}"
        b.layer = tessellate(b.topo, label, size, curvature=False)


def _scene(path, base: _Body, rest: list[_Body], size: float, title: str, seconds: float):
    m = 9 if base.topo.n_faces <= 6000 else 5
    shared, border, inner = edge_curves(base.topo, m)
    curves = [Curves(shared, "edge")]
    if len(inner):
        curves.append(Curves(inner, "inner"))
    if len(border):
        curves.append(Curves(border, "border"))
    for i, b in enumerate(rest):
        _, ob, _ = edge_curves(b.topo, m)
        if len(ob):
            curves.append(Curves(ob, "offset", layer=i))
    pts, centres = mesh_points(base.topo)
    context, focus = _converted_part(base)
    if context is not None:
        pts = pts[_near(pts, focus, 1e-7 * size)]  # points of the kept faces: not data
    notes = [f"from STEP via OCCT: {base.topo.n_faces} faces of '{base.name}' tessellated by "
             f"BRepMesh ({base.layer.n_triangles} triangles), normals and curvature from "
             "BRepLProp_SLProps",
             "element status is not stored in STEP: flagged elements cannot be shown"]
    if centres:
        notes.append("points: B-rep vertices except element centres (vertices of 3 faces)")
    if context is not None:
        notes.append(f"converted part: view framed on its {base.topo.n_faces - len(context)} "
                     f"LN faces; the {len(context)} faces kept as they were drawn grey")
    notes.append(f"read and tessellated in {seconds:.1f} s")
    return Scene(title=title or str(path), base=base.layer, offsets=[b.layer for b in rest],
                 curves=curves, points=pts, notes=notes, adjacent=base.topo.adjacency(),
                 size=size, context=context, focus=focus)


def _converted_part(base: _Body):
    """(kept face ids, points of the LN faces) of a base body made by ``convert`` -- LN
    faces (quartic Bézier patches, degree (4, 4)) beside faces of other kinds -- or
    (None, None)."""
    from OCP.BRepAdaptor import BRepAdaptor_Surface
    from OCP.GeomAbs import GeomAbs_BSplineSurface

    ln = np.zeros(base.topo.n_faces, dtype=bool)
    for i, face in enumerate(base.topo.faces):
        ad = BRepAdaptor_Surface(face)
        ln[i] = (ad.GetType() == GeomAbs_BSplineSurface and ad.UDegree() == 4
                 and ad.VDegree() == 4)
    if ln.all() or not ln.any():
        return None, None
    layer = base.layer
    on_ln = ln[layer.patch]
    focus = layer.points[np.unique(layer.tris[on_ln])]
    return np.nonzero(~ln)[0], focus


def _near(points: np.ndarray, targets: np.ndarray, tol: float) -> np.ndarray:
    """(n,) points within ``tol`` of one of ``targets``."""
    from scipy.spatial import cKDTree

    if not len(points) or not len(targets):
        return np.zeros(len(points), dtype=bool)
    d, _ = cKDTree(targets).query(points, k=1)
    return d <= max(tol, 1e-300)


def scene_from_step(path, title: str = "") -> Scene:
    """The preview scene of a STEP file: the ``base`` body (else the first) with zebra and
    curvature, the other bodies (offsets) translucent."""
    t0 = time.perf_counter()
    base, rest, size = _load(path)
    _tessellate_all(base, rest, size)
    return _scene(path, base, rest, size, title, time.perf_counter() - t0)


# ------------------------------------------------------------------- measurements


@dataclass
class BodyFigures:
    """Figures measured on one STEP body."""

    name: str
    shape_type: str
    n_faces: int
    n_edges: int
    n_free_edges: int
    valid: bool
    g1_angle: float  # max normal angle across shared edges (rad)
    position_gap: float  # max distance between the two faces along shared edges / size
    distance: float | None = None  # offset distance from the body name
    backward_error: float | None = None  # max | dist(p, base) - |d| | / size
    backward_samples: int = 0
    worst_edges: list = field(default_factory=list)  # (edge, face a, face b, angle, x, y, z)
    edges_sampled: int = 0
    seconds: float = 0.0


def _angle(a, b):
    return 2 * np.arctan2(np.linalg.norm(a - b, axis=-1), np.linalg.norm(a + b, axis=-1))


def measure_g1(topo: _Topology, size: float, samples: int = 5, max_edges: int = 20000):
    """Normal angle and position gap of the two faces along every shared edge, each face
    evaluated at its own pcurve (BRepAdaptor_Curve2d) with BRepLProp_SLProps.

    Returns:
        (max angle (rad), max gap / size, list of (edge, face a, face b, angle, x, y, z)
        of the worst edges (largest angle first), number of edges sampled).
    """
    from OCP.BRepAdaptor import BRepAdaptor_Curve2d, BRepAdaptor_Surface
    from OCP.BRepLProp import BRepLProp_SLProps
    from OCP.TopAbs import TopAbs_REVERSED

    shared = [i for i, f in enumerate(topo.edge_faces) if len(f) == 2 and not topo.degenerated[i]]
    if len(shared) > max_edges:
        shared = [shared[int(k)] for k in np.linspace(0, len(shared) - 1, max_edges)]
    props = {}

    def face_props(k):
        if k not in props:
            f = topo.faces[k]
            props[k] = (BRepLProp_SLProps(BRepAdaptor_Surface(f), 1, 1e-9),
                        -1.0 if f.Orientation() == TopAbs_REVERSED else 1.0)
        return props[k]

    rows = []
    g1, gap = 0.0, 0.0
    tt = (np.arange(samples) + 0.5) / samples
    for i in shared:
        e = topo.edges[i]
        fa, fb = topo.edge_faces[i]
        sides = []
        for k in (fa, fb):
            c2 = BRepAdaptor_Curve2d(e, topo.faces[k])
            t0, t1 = c2.FirstParameter(), c2.LastParameter()
            pr, sign = face_props(k)
            P, N = [], []
            for t in tt:
                uv = c2.Value(float(t0 + t * (t1 - t0)))
                pr.SetParameters(uv.X(), uv.Y())
                p = pr.Value()
                P.append((p.X(), p.Y(), p.Z()))
                if pr.IsNormalDefined():
                    d = pr.Normal()
                    N.append((sign * d.X(), sign * d.Y(), sign * d.Z()))
                else:
                    N.append((np.nan,) * 3)
            sides.append((np.array(P), np.array(N)))
        ang = _angle(sides[0][1], sides[1][1])
        ok = np.isfinite(ang)
        if ok.any():
            j = int(np.argmax(np.where(ok, ang, -1.0)))
            g1 = max(g1, float(ang[j]))
            rows.append((i, fa, fb, float(ang[j]), *map(float, sides[0][0][j])))
        gap = max(gap, float(np.linalg.norm(sides[0][0] - sides[1][0], axis=1).max()))
    rows.sort(key=lambda r: -r[3])
    return g1, gap / max(size, 1e-300), rows[:10], len(shared)


def backward_distance(base_topo: _Topology, base_layer: Layer, layer: Layer, d: float,
                      size: float, samples: int = 48, seed: int = 0):
    """Largest | dist(p, base) − |d| | over points p of an offset's tessellation nodes
    (on its faces), with BRepExtrema_DistShapeShape against the base faces near p."""
    from OCP.BRep import BRep_Builder
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeVertex
    from OCP.BRepExtrema import BRepExtrema_DistShapeShape
    from OCP.gp import gp_Pnt
    from OCP.TopoDS import TopoDS_Compound
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    pts = layer.points
    pick = rng.choice(len(pts), size=min(samples, len(pts)), replace=False)
    tree = cKDTree(base_layer.points)
    bp = base_layer.points[base_layer.tris]
    spacing = float(np.linalg.norm(bp - np.roll(bp, 1, axis=1), axis=2).max()) if len(bp) else 0
    node_face = np.zeros(len(base_layer.points), dtype=np.int64)
    node_face[base_layer.tris.ravel()] = np.repeat(base_layer.patch, 3)
    worst = 0.0
    for p in pts[pick]:
        near = tree.query_ball_point(p, abs(d) + 2 * spacing + 1e-9 * size)
        faces = np.unique(node_face[near]) if len(near) else np.arange(base_topo.n_faces)
        comp = TopoDS_Compound()
        bld = BRep_Builder()
        bld.MakeCompound(comp)
        for k in faces:
            bld.Add(comp, base_topo.faces[int(k)])
        v = BRepBuilderAPI_MakeVertex(gp_Pnt(*map(float, p))).Vertex()
        ext = BRepExtrema_DistShapeShape(v, comp)
        if not ext.IsDone():
            continue
        worst = max(worst, abs(ext.Value() - abs(d)))
    return worst / max(size, abs(d), 1e-300), len(pick)


def measure_step(path, backward_samples: int = 48, title: str = ""):
    """Everything measurable on a STEP file: per body faces, validity (BRepCheck), G¹ angle
    and position gap across shared edges, and the offsets' backward distance error.

    Returns:
        (list of BodyFigures (base first), Scene of the same tessellation for the preview).
    """
    from OCP.BRepCheck import BRepCheck_Analyzer

    t0 = time.perf_counter()
    base, rest, size = _load(path)
    _tessellate_all(base, rest, size)
    scene = _scene(path, base, rest, size, title, time.perf_counter() - t0)
    out = []
    for b in [base] + rest:
        t1 = time.perf_counter()
        g1, gap, worst, ns = measure_g1(b.topo, size)
        bf = BodyFigures(
            name=b.name,
            shape_type=str(b.shape.ShapeType()).split("_")[-1].lower(),
            n_faces=b.topo.n_faces,
            n_edges=len(b.topo.edges),
            n_free_edges=sum(1 for f, dg in zip(b.topo.edge_faces, b.topo.degenerated,
                                                strict=True) if len(f) == 1 and not dg),
            valid=bool(BRepCheck_Analyzer(b.shape).IsValid()),
            g1_angle=g1,
            position_gap=gap,
            distance=b.distance,
            worst_edges=worst,
            edges_sampled=ns,
        )
        if b.distance is not None:
            bf.backward_error, bf.backward_samples = backward_distance(
                base.topo, base.layer, b.layer, b.distance, size, backward_samples)
        bf.seconds = time.perf_counter() - t1
        out.append(bf)
    return out, scene
