"""Tests of the OCCT adapter (lnsurf_cad.occ) with real OCP, cadquery, build123d, FreeCAD.

The shell descriptions are made here from triangle meshes, one face per triangle: the
face is the quartic triangular Bézier patch phi(flat triangle) for a polynomial map phi
of degree <= 4 (so the patch, and its boundary curves, are exact), converted to a
degree-(4, 4) tensor Bézier patch trimmed to u >= 0, v >= 0, u + v <= 1.  Each mesh edge
is one description edge, whose quartic curve is copied into the boundary control points
of both neighbouring patches, so the shared boundaries agree bit for bit.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from OCP.BRep import BRep_Tool
from OCP.BRepAdaptor import BRepAdaptor_Curve
from OCP.BRepCheck import BRepCheck_Analyzer
from OCP.BRepGProp import BRepGProp
from OCP.gp import gp_Trsf, gp_Vec
from OCP.GProp import GProp_GProps
from OCP.ShapeAnalysis import ShapeAnalysis_FreeBounds, ShapeAnalysis_ShapeTolerance
from OCP.TopAbs import TopAbs_EDGE, TopAbs_FACE, TopAbs_SHELL, TopAbs_SOLID, TopAbs_VERTEX
from OCP.TopExp import TopExp, TopExp_Explorer
from OCP.TopLoc import TopLoc_Location
from OCP.TopoDS import TopoDS
from OCP.TopTools import TopTools_IndexedDataMapOfShapeListOfShape, TopTools_IndexedMapOfShape

from lnsurf_cad import bernstein as bz
from lnsurf_cad.errors import ConstructionError, InputError
from lnsurf_cad.faces import BSplineLayout, FaceBlock, ShellDescription
from lnsurf_cad.occ import (
    StepWriteError,
    build_shell,
    default_tolerance,
    evaluate_faces,
    face_surfaces,
    make_solid,
    polyhedral_volume,
    read_step,
    read_step_shape,
    to_build123d,
    to_cadquery,
    to_cadquery_workplane,
    write_step,
)

N = 4
TRI = bz.tri_indices(N)
# Triangle control points along the loop sides a->b (v=0), b->c (u+v=1), c->a (u=0),
# in the side's direction, and the uv of each side's start and end.
SIDES = (
    [bz.idx(N, N - j, j, 0) for j in range(N + 1)],
    [bz.idx(N, 0, N - m, m) for m in range(N + 1)],
    [bz.idx(N, m, 0, N - m) for m in range(N + 1)],
)
SIDE_UV = (((0.0, 0.0), (1.0, 0.0)), ((1.0, 0.0), (0.0, 1.0)), ((0.0, 1.0), (0.0, 0.0)))


# ----------------------------------------------------------------- mesh -> description


def icosphere(level: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit icosphere (faces counter-clockwise seen from outside)."""
    t = (1 + 5**0.5) / 2
    verts = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t)]
    verts += [(0, -1, -t), (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4)]
    faces += [(11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8)]
    faces += [(3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    V = [np.array(v, float) / np.linalg.norm(v) for v in verts]

    def midpoint(mid: dict, a: int, b: int) -> int:
        key = (min(a, b), max(a, b))
        if key not in mid:
            p = V[a] + V[b]
            V.append(p / np.linalg.norm(p))
            mid[key] = len(V) - 1
        return mid[key]

    for _ in range(level):
        mid: dict[tuple[int, int], int] = {}
        new = []
        for a, b, c in faces:
            ab, bc, ca = midpoint(mid, a, b), midpoint(mid, b, c), midpoint(mid, c, a)
            new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new
    return np.array(V), np.array(faces, dtype=np.int64)


def grid(n: int, size: float) -> tuple[np.ndarray, np.ndarray]:
    """n×n squares in the xy plane centred at 0, each split into two CCW triangles."""
    x = np.linspace(-size / 2, size / 2, n + 1)
    X, Y = np.meshgrid(x, x, indexing="ij")
    V = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)
    F = []
    for i in range(n):
        for j in range(n):
            a, b = i * (n + 1) + j, (i + 1) * (n + 1) + j
            F += [(a, b, b + 1), (a, b + 1, a + 1)]
    return V, np.array(F, dtype=np.int64)


def sphere_map(radius: float):
    """Cubic map close to the projection onto the sphere (x (3 - |x|^2) / 2)."""
    return lambda x: radius * x * (1.5 - 0.5 * np.sum(x * x, axis=-1, keepdims=True))


def paraboloid_map(c: float):
    def phi(x):
        out = x.copy()
        out[..., 2] = c * (x[..., 0] ** 2 + x[..., 1] ** 2)
        return out

    return phi


class Mesh:
    """A ShellDescription with the triangular patches it was made from (the reference)."""

    def __init__(self, name, V, F, phi, weight_bump: float = 0.0):
        self.tri, self.tri_w, self.desc = _describe(name, V, F, phi, weight_bump)
        self.size = self.desc.bbox_diagonal()

    def evaluate(self, uv: np.ndarray) -> np.ndarray:
        """Core evaluation of every triangular patch at (u, v): (F, M, 3)."""
        rst = np.stack([1 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], axis=1)
        if self.tri_w is None:
            return bz.tri_eval(self.tri, rst, N)
        B = bz.tri_basis(N, rst)
        num = np.einsum("mn,fn,fnd->fmd", B, self.tri_w, self.tri)
        return num / np.einsum("mn,fn->fm", B, self.tri_w)[..., None]


def _describe(name, V, F, phi, weight_bump):
    sample = np.linspace(0.0, 1.0, N + 1)
    to_bezier_1d = np.linalg.inv(bz.bernstein_1d(N, sample))
    rst = TRI / N
    to_bezier_tri = np.linalg.inv(bz.tri_basis(N, rst))
    sides = np.stack([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]], axis=1).reshape(-1, 2)
    edges, loop_edges, counts = np.unique(
        np.sort(sides, axis=1), axis=0, return_inverse=True, return_counts=True
    )
    loop_edges = loop_edges.reshape(-1, 3)
    seg = V[edges[:, :1]] * (1 - sample)[:, None] + V[edges[:, 1:]] * sample[:, None]
    edge_poles = np.einsum("ij,ejd->eid", to_bezier_1d, phi(seg))
    tri = np.einsum("ij,fjd->fid", to_bezier_tri, phi(np.einsum("mk,fkd->fmd", rst, V[F])))
    loop_forward = np.empty(F.shape, bool)
    pcurve_uv = np.empty(F.shape + (2, 2))
    for s in range(3):
        fwd = edges[loop_edges[:, s], 0] == F[:, s]
        loop_forward[:, s] = fwd
        ep = edge_poles[loop_edges[:, s]]
        tri[:, SIDES[s]] = np.where(fwd[:, None, None], ep, ep[:, ::-1])
        uv0, uv1 = np.array(SIDE_UV[s][0]), np.array(SIDE_UV[s][1])
        pcurve_uv[:, s, 0] = np.where(fwd[:, None], uv0, uv1)
        pcurve_uv[:, s, 1] = np.where(fwd[:, None], uv1, uv0)
    T = bz.tri_to_tensor_matrix(N)
    tri_w = weights = None
    if weight_bump:  # rational faces; weights 1 on the triangle boundary
        tri_w = np.ones(tri.shape[:2])
        tri_w[:, bz.idx(N, 2, 1, 1)] += weight_bump
        weights = np.einsum("uvn,fn->fuv", T, tri_w)
        poles = np.einsum("uvn,fnd->fuvd", T, tri * tri_w[..., None]) / weights[..., None]
    else:
        poles = np.einsum("uvn,fnd->fuvd", T, tri)
    block = FaceBlock(
        layout=BSplineLayout.bezier(N, N),
        poles=poles,
        weights=weights,
        loop_edges=loop_edges,
        loop_forward=loop_forward,
        pcurve_uv=pcurve_uv,
        element=np.arange(len(F)),
    )
    desc = ShellDescription(
        name=name,
        vertices=phi(V),
        edge_vertices=edges,
        edge_poles=edge_poles,
        edge_weights=np.ones(edge_poles.shape[:2]) if weight_bump else None,
        blocks=(block,),
        boundary_edges=np.flatnonzero(counts == 1),
    )
    return tri, tri_w, desc


def split_block(desc: ShellDescription, at: int) -> ShellDescription:
    """Same shell with its single block split in two blocks (faces [:at], [at:])."""
    (b,) = desc.blocks

    def part(sl):
        w = None if b.weights is None else b.weights[sl]
        return replace(
            b,
            poles=b.poles[sl],
            weights=w,
            loop_edges=b.loop_edges[sl],
            loop_forward=b.loop_forward[sl],
            pcurve_uv=b.pcurve_uv[sl],
            element=b.element[sl],
        )

    return replace(desc, blocks=(part(slice(0, at)), part(slice(at, None))))


# ----------------------------------------------------------------- fixtures & helpers


@pytest.fixture(scope="module")
def sphere() -> Mesh:
    return Mesh("base", *icosphere(1), sphere_map(10.0))


@pytest.fixture(scope="module")
def patch() -> Mesh:
    return Mesh("offset 2", *grid(4, 8.0), paraboloid_map(0.1))


@pytest.fixture(scope="module")
def rational_patch() -> Mesh:
    return Mesh("rational", *grid(3, 5.0), paraboloid_map(0.2), weight_bump=0.3)


@pytest.fixture(scope="module")
def sphere_shell(sphere):
    return build_shell(sphere.desc)


@pytest.fixture(scope="module")
def patch_shell(patch):
    return build_shell(patch.desc)


def random_uv(n: int, seed: int = 0) -> np.ndarray:
    """n random (u, v) in the triangle u, v >= 0, u + v <= 1, plus its corners."""
    uv = np.random.default_rng(seed).random((2 * n, 2))
    uv = uv[uv.sum(axis=1) <= 1][:n]
    return np.vstack([uv, [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.5, 0.5]]])


def count(shape, kind) -> int:
    m = TopTools_IndexedMapOfShape()
    TopExp.MapShapes_s(shape, kind, m)
    return m.Extent()


def edge_face_counts(shape) -> list[int]:
    m = TopTools_IndexedDataMapOfShapeListOfShape()
    TopExp.MapShapesAndAncestors_s(shape, TopAbs_EDGE, TopAbs_FACE, m)
    return [m.FindFromIndex(i).Size() for i in range(1, m.Extent() + 1)]


def volume(shape) -> float:
    props = GProp_GProps()
    BRepGProp.VolumeProperties_s(shape, props)
    return props.Mass()


# ----------------------------------------------------------------- topology & geometry


def test_closed_shell_is_valid_and_closed(sphere, sphere_shell):
    d = sphere.desc
    assert sphere_shell.ShapeType() == TopAbs_SHELL
    assert BRepCheck_Analyzer(sphere_shell).IsValid()
    assert count(sphere_shell, TopAbs_FACE) == d.n_faces == 80
    assert count(sphere_shell, TopAbs_EDGE) == len(d.edge_vertices) == 120
    assert count(sphere_shell, TopAbs_VERTEX) == len(d.vertices) == 42
    assert set(edge_face_counts(sphere_shell)) == {2}
    assert sphere_shell.Closed() and BRep_Tool.IsClosed_s(sphere_shell)
    free = ShapeAnalysis_FreeBounds(sphere_shell)
    assert free.GetClosedWires().IsNull() or count(free.GetClosedWires(), TopAbs_EDGE) == 0


def test_open_shell_free_edges_are_the_mesh_boundary(patch, patch_shell):
    d = patch.desc
    assert BRepCheck_Analyzer(patch_shell).IsValid()
    assert count(patch_shell, TopAbs_FACE) == d.n_faces == 32
    assert not patch_shell.Closed() and not BRep_Tool.IsClosed_s(patch_shell)
    counts = edge_face_counts(patch_shell)
    assert counts.count(1) == len(d.boundary_edges) == 16
    assert counts.count(2) == len(d.edge_vertices) - 16
    # the free edges form one closed boundary wire (the square's rim)
    closed = ShapeAnalysis_FreeBounds(patch_shell).GetClosedWires()
    assert count(closed, TopAbs_EDGE) == 16
    assert count(closed, TopAbs_SHELL) == 0


def test_solid_from_closed_shell(sphere, sphere_shell):
    solid = make_solid(sphere_shell)
    assert solid.ShapeType() == TopAbs_SOLID
    assert BRepCheck_Analyzer(solid).IsValid()
    vol = volume(solid)
    assert 0.95 * 4 / 3 * np.pi * 1000 < vol < 4 / 3 * np.pi * 1000  # inside the r=10 ball
    # an inside-out shell still gives a solid of positive volume
    flipped = make_solid(TopoDS.Shell_s(sphere_shell.Reversed()))
    assert BRepCheck_Analyzer(flipped).IsValid()
    assert volume(flipped) == pytest.approx(vol, rel=1e-9)


def lens(bump: float) -> Mesh:
    """Two faces on the same triangle, bulging apart: inscribed polyhedron volume 0."""
    V = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [0.0, 4.0, 0.0]])
    mesh = Mesh("lens", V, np.array([[0, 1, 2], [0, 2, 1]]), lambda x: x.copy())
    interior = [bz.idx(N, 2, 1, 1), bz.idx(N, 1, 2, 1), bz.idx(N, 1, 1, 2)]
    mesh.tri[0, interior, 2] += bump  # face 0 has normal +z, face 1 has normal -z
    mesh.tri[1, interior, 2] -= bump
    poles = np.einsum("uvn,fnd->fuvd", bz.tri_to_tensor_matrix(N), mesh.tri)
    mesh.desc = replace(mesh.desc, blocks=(replace(mesh.desc.blocks[0], poles=poles),))
    return mesh


def test_solid_orientation_of_a_flat_polyhedron():
    shell = build_shell(lens(1.0).desc)
    assert BRepCheck_Analyzer(shell).IsValid() and shell.Closed()
    vol, diag = polyhedral_volume(shell)
    assert abs(vol) < 1e-12 and diag == pytest.approx(32**0.5)
    for s in (shell, TopoDS.Shell_s(shell.Reversed())):  # OCCT classification decides
        solid = make_solid(s)
        assert BRepCheck_Analyzer(solid).IsValid() and volume(solid) > 0.5


def test_solid_orientation_given_by_caller(sphere_shell):
    vol, _ = polyhedral_volume(sphere_shell)
    assert vol > 0 and polyhedral_volume(sphere_shell.Reversed())[0] == pytest.approx(-vol)
    assert volume(make_solid(sphere_shell, outward=True, check=False)) > 0
    assert volume(make_solid(sphere_shell, outward=False, check=False)) < 0


def test_open_shell_gives_no_solid(patch_shell):
    with pytest.raises(ConstructionError):
        make_solid(patch_shell)


@pytest.mark.parametrize("mesh_name", ["sphere", "patch", "rational_patch"])
def test_occt_surfaces_equal_core_patches(mesh_name, request):
    mesh = request.getfixturevalue(mesh_name)
    shell = build_shell(mesh.desc)
    assert BRepCheck_Analyzer(shell).IsValid()
    uv = random_uv(12, seed=1)
    occ = evaluate_faces(shell, uv)
    assert occ.shape == (mesh.desc.n_faces, len(uv), 3)
    assert np.abs(occ - mesh.evaluate(uv)).max() <= 1e-12 * mesh.size
    # per-face parameters are accepted too
    per_face = np.broadcast_to(uv, (mesh.desc.n_faces,) + uv.shape)
    assert np.array_equal(evaluate_faces(shell, per_face), occ)


def test_evaluation_includes_locations(patch, patch_shell):
    trsf = gp_Trsf()
    trsf.SetTranslation(gp_Vec(1.0, -2.0, 3.0))
    moved = patch_shell.Moved(TopLoc_Location(trsf))
    uv = random_uv(3)
    shift = evaluate_faces(moved, uv) - evaluate_faces(patch_shell, uv)
    assert np.allclose(shift, [1.0, -2.0, 3.0], rtol=0, atol=1e-12 * patch.size)


def test_edges_are_same_parameter_with_exact_tolerances(sphere, sphere_shell):
    tol = default_tolerance(sphere.desc)
    assert tol == pytest.approx(1e-7 * sphere.size)
    tolerances = ShapeAnalysis_ShapeTolerance()
    assert tolerances.Tolerance(sphere_shell, 1) == pytest.approx(tol)  # nothing inflated
    t = np.linspace(0.0, 1.0, 7)
    for face, _surf in face_surfaces(sphere_shell)[:10]:
        exp = TopExp_Explorer(face, TopAbs_EDGE)
        while exp.More():
            edge = TopoDS.Edge_s(exp.Current())
            assert BRep_Tool.SameParameter_s(edge) and BRep_Tool.SameRange_s(edge)
            c3d, c2d = BRepAdaptor_Curve(edge), BRepAdaptor_Curve(edge, face)
            assert (c3d.FirstParameter(), c3d.LastParameter()) == (0.0, 1.0)
            assert (c2d.FirstParameter(), c2d.LastParameter()) == (0.0, 1.0)
            for s in t:
                assert c3d.Value(s).Distance(c2d.Value(s)) <= 1e-13 * sphere.size
            exp.Next()


def test_several_blocks_and_explicit_tolerance(sphere):
    desc = split_block(sphere.desc, 30)
    shell = build_shell(desc, tol=1e-5)
    assert BRepCheck_Analyzer(shell).IsValid()
    assert count(shell, TopAbs_FACE) == 80 and set(edge_face_counts(shell)) == {2}
    assert ShapeAnalysis_ShapeTolerance().Tolerance(shell, 1) == pytest.approx(1e-5)
    uv = random_uv(5)
    assert np.abs(evaluate_faces(shell, uv) - sphere.evaluate(uv)).max() <= 1e-12 * sphere.size


def test_bad_descriptions_are_rejected(rational_patch, patch, sphere):
    b = rational_patch.desc.blocks[0]
    w = b.weights.copy()
    w[3, 0, 0] = 0.0
    with pytest.raises(InputError, match="element 3 has a non-positive weight"):
        build_shell(replace(rational_patch.desc, blocks=(replace(b, weights=w),)))
    pb, d = patch.desc.blocks[0], patch.desc
    with pytest.raises(InputError, match="missing edges"):
        build_shell(replace(d, blocks=(replace(pb, loop_edges=pb.loop_edges + 1000),)))
    fw = pb.loop_forward.copy()
    fw[7, 1] = ~fw[7, 1]
    with pytest.raises(InputError, match="loop of element 7 is not closed"):
        build_shell(replace(d, blocks=(replace(pb, loop_forward=fw),)))
    uv = pb.pcurve_uv.copy()
    uv[5, 2, 0] += 1e-3
    with pytest.raises(InputError, match="pcurves of element 5"):
        build_shell(replace(d, blocks=(replace(pb, pcurve_uv=uv),)))
    with pytest.raises(InputError, match="boundary_edges"):
        build_shell(replace(d, boundary_edges=d.boundary_edges[1:]))
    with pytest.raises(InputError, match="boundary_edges"):
        build_shell(replace(sphere.desc, boundary_edges=np.array([0])))
    with pytest.raises(InputError, match="more than two faces"):
        build_shell(replace(d, blocks=(pb, replace(pb, poles=pb.poles + 1.0))))


# ----------------------------------------------------------------- STEP


def test_step_round_trip(tmp_path, sphere, patch, sphere_shell, patch_shell):
    solid = make_solid(sphere_shell)
    path = tmp_path / "bodies.step"
    assert write_step([("base", sphere_shell), ("offset 2", patch_shell), ("solid", solid)], path)
    text = path.read_text()
    for name in ("base", "offset 2", "solid"):
        assert f"PRODUCT('{name}'" in text
    assert "SI_UNIT(.MILLI.,.METRE.)" in text and "FILE_NAME('bodies.step'" in text
    assert [p.name for p in tmp_path.iterdir()] == ["bodies.step"]  # no temporary left

    bodies = read_step(path)
    assert [name for name, _ in bodies] == ["base", "offset 2", "solid"]
    uv = random_uv(6, seed=2)
    for (_, shape), mesh in zip(bodies, (sphere, patch, sphere), strict=True):
        assert BRepCheck_Analyzer(shape).IsValid()
        assert count(shape, TopAbs_FACE) == mesh.desc.n_faces
        assert np.abs(evaluate_faces(shape, uv) - mesh.evaluate(uv)).max() <= 1e-9 * mesh.size
    assert bodies[0][1].ShapeType() == TopAbs_SHELL and bodies[2][1].ShapeType() == TopAbs_SOLID
    assert volume(bodies[2][1]) == pytest.approx(volume(solid), rel=1e-9)

    whole = read_step_shape(path)
    assert BRepCheck_Analyzer(whole).IsValid() and count(whole, TopAbs_FACE) == 80 + 32 + 80


def test_step_accepts_descriptions_mappings_and_schemas(tmp_path, sphere, patch):
    p1 = write_step([sphere.desc, patch.desc], tmp_path / "desc.stp", schema="AP242")
    assert [n for n, _ in read_step(p1)] == ["base", "offset 2"]
    assert "AP242" in p1.read_text()[:2000]
    p2 = write_step({"körper": build_shell(patch.desc)}, tmp_path / "map.step", schema="AP203")
    [(name, shape)] = read_step(p2)
    assert name == "körper" and count(shape, TopAbs_FACE) == 32
    with pytest.raises(InputError):
        write_step([], tmp_path / "empty.step")
    with pytest.raises(InputError):
        write_step([sphere.desc], tmp_path / "x.step", schema="AP999")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["desc.stp", "map.step"]


def test_step_keeps_shared_and_located_bodies_apart(tmp_path, patch, patch_shell):
    trsf = gp_Trsf()
    trsf.SetTranslation(gp_Vec(20.0, 0.0, 0.0))
    moved = patch_shell.Moved(TopLoc_Location(trsf))
    path = write_step(
        [("a", patch_shell), ("again", patch_shell), ("moved", moved)], tmp_path / "s.step"
    )
    bodies = read_step(path)
    assert [n for n, _ in bodies] == ["a", "again", "moved"]
    uv = random_uv(3)
    ref = patch.evaluate(uv)
    for (_, shape), shift in zip(bodies, (0.0, 0.0, 20.0), strict=True):
        assert shape.ShapeType() == TopAbs_SHELL and BRepCheck_Analyzer(shape).IsValid()
        pts = evaluate_faces(shape, uv)
        pts[..., 0] -= shift
        assert np.abs(pts - ref).max() <= 1e-9 * patch.size


def test_step_failure_writes_nothing(tmp_path, patch_shell, monkeypatch):
    missing = tmp_path / "no such dir" / "out.step"
    with pytest.raises(StepWriteError, match="does not exist"):
        write_step([("a", patch_shell)], missing)
    assert list(tmp_path.iterdir()) == []

    target = tmp_path / "keep.step"
    target.write_text("old content")
    with pytest.raises(StepWriteError):
        write_step([("a", patch_shell)], tmp_path)  # a directory is no file
    with pytest.raises(InputError):
        write_step([("a", "not a shape")], target)

    def failing_replace(src, dst):
        raise OSError("disk full (simulated)")

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(StepWriteError, match="disk full"):
        write_step([("a", patch_shell)], target)
    monkeypatch.undo()
    assert target.read_text() == "old content"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.step"]  # temporary removed


def test_read_step_errors(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        read_step(tmp_path / "missing.step")
    bad = tmp_path / "bad.step"
    bad.write_text("this is not STEP\n")
    with pytest.raises(InputError):
        read_step(bad)
    with pytest.raises(InputError):
        read_step_shape(bad)


FREECAD_SCRIPT = """
import json, os
import FreeCAD, Import, Part
path = os.environ["LNSURF_STEP"]
shape = Part.read(path)
print("LNSURF_PART " + json.dumps([len(shape.Faces), bool(shape.isValid())]))
# Link groups need the GUI: FreeCAD 0.20 crashes in freecadcmd on several bodies.
FreeCAD.ParamGet("User parameter:BaseApp/Preferences/Mod/Import").SetBool("UseLinkGroup", False)
doc = FreeCAD.newDocument("lnsurf")
Import.insert(path, doc.Name)
bodies = [
    (o.Label, len(o.Shape.Faces), bool(o.Shape.isValid()))
    for o in doc.Objects if o.isDerivedFrom("Part::Feature")
]
print("LNSURF_BODIES " + json.dumps(bodies))
"""


@pytest.mark.skipif(shutil.which("freecadcmd") is None, reason="freecadcmd not on PATH")
def test_step_opens_in_freecad(tmp_path, sphere_shell, patch_shell):
    path = write_step(
        [("base", sphere_shell), ("offset 2", patch_shell), ("solid", make_solid(sphere_shell))],
        tmp_path / "freecad.step",
    )
    script = tmp_path / "check.py"
    script.write_text(FREECAD_SCRIPT)
    home = tmp_path / "home"  # keep FreeCAD's user configuration out of the real home
    home.mkdir()
    env = dict(os.environ, LNSURF_STEP=str(path), HOME=str(home))
    env.update(XDG_CONFIG_HOME=str(home / ".config"), XDG_DATA_HOME=str(home / ".local"))
    env.pop("PYTHONPATH", None)
    run = subprocess.run(
        ["freecadcmd", str(script)], env=env, capture_output=True, text=True, timeout=120
    )
    lines = {
        line.split(" ", 1)[0]: json.loads(line.split(" ", 1)[1])
        for line in run.stdout.splitlines()
        if line.startswith("LNSURF_")
    }
    assert "LNSURF_BODIES" in lines, run.stdout[-2000:] + run.stderr[-2000:]
    assert lines["LNSURF_PART"] == [192, True]
    assert lines["LNSURF_BODIES"] == [
        ["base", 80, True],
        ["offset 2", 32, True],
        ["solid", 80, True],
    ]


# ----------------------------------------------------------------- wrappers


def test_cadquery_wrappers(sphere_shell, patch_shell, tmp_path):
    import cadquery as cq

    shell = to_cadquery(patch_shell)
    assert isinstance(shell, cq.Shell) and shell.isValid()
    assert len(shell.Faces()) == 32 and shell.wrapped.IsSame(patch_shell)
    solid = to_cadquery(make_solid(sphere_shell))
    assert isinstance(solid, cq.Solid) and solid.isValid() and solid.Volume() > 0
    wp = to_cadquery_workplane(sphere_shell)
    assert isinstance(wp, cq.Workplane) and len(wp.faces().vals()) == 80
    assert wp.val().wrapped.IsSame(sphere_shell)
    # native objects can be written directly
    path = write_step([("cq", shell)], tmp_path / "cq.step")
    assert count(read_step(path)[0][1], TopAbs_FACE) == 32


def test_build123d_wrappers(sphere_shell, patch_shell):
    import build123d as bd

    shell = to_build123d(patch_shell, label="offset 2")
    assert isinstance(shell, bd.Shell) and shell.is_valid
    assert len(shell.faces()) == 32 and shell.label == "offset 2"
    assert shell.wrapped.IsSame(patch_shell)
    solid = to_build123d(make_solid(sphere_shell))
    assert isinstance(solid, bd.Solid) and solid.is_valid and solid.volume > 0
    with pytest.raises(InputError):
        to_build123d(None)


def test_wrappers_of_other_shapes(tmp_path, patch_shell):
    import build123d as bd
    import cadquery as cq

    path = write_step([("a", patch_shell), ("b", patch_shell)], tmp_path / "two.step")
    compound = read_step_shape(path)
    assert isinstance(to_cadquery(compound), cq.Compound)
    b3d = to_build123d(compound)
    assert isinstance(b3d, bd.Compound) and len(b3d.faces()) == 64
    face = face_surfaces(patch_shell)[0][0]
    assert isinstance(to_cadquery(face), cq.Face) and isinstance(to_build123d(face), bd.Face)


def test_core_does_not_import_ocp():
    code = (
        "import sys, lnsurf_cad, lnsurf_cad.faces, lnsurf_cad.bernstein, lnsurf_cad.errors;"
        "print(any(m == 'OCP' or m.startswith('OCP.') for m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.strip() == "False", out.stderr
