"""Small machined parts built with OCCT, for tests and benchmarks: the kinds of faces
tessellated CAD parts are made of (planes, cylinders, cones, tori, spheres, fillets), in
the combinations that matter to the LN construction (cylinders meeting planes along
creases and tangentially, sphere corners next to fillets, cones, parabolic circles).
"""

from __future__ import annotations

from OCP.BRepAlgoAPI import BRepAlgoAPI_Cut, BRepAlgoAPI_Fuse
from OCP.BRepFilletAPI import BRepFilletAPI_MakeFillet
from OCP.BRepPrimAPI import (
    BRepPrimAPI_MakeBox,
    BRepPrimAPI_MakeCone,
    BRepPrimAPI_MakeCylinder,
    BRepPrimAPI_MakeSphere,
    BRepPrimAPI_MakeTorus,
)
from OCP.gp import gp_Ax2, gp_Dir, gp_Pnt
from OCP.TopAbs import TopAbs_EDGE
from OCP.TopExp import TopExp_Explorer
from OCP.TopoDS import TopoDS, TopoDS_Shape


def _edges(shape):
    ex = TopExp_Explorer(shape, TopAbs_EDGE)
    while ex.More():
        yield TopoDS.Edge_s(ex.Current())
        ex.Next()


def _filleted(shape, radius: float) -> TopoDS_Shape:
    fillet = BRepFilletAPI_MakeFillet(shape)
    for e in _edges(shape):
        fillet.Add(radius, e)
    return fillet.Shape()


def _cylinder(x: float, y: float, z: float, radius: float, height: float) -> TopoDS_Shape:
    return BRepPrimAPI_MakeCylinder(gp_Ax2(gp_Pnt(x, y, z), gp_Dir(0, 0, 1)), radius,
                                    height).Shape()


def holed_block() -> TopoDS_Shape:
    """A 4 × 3 × 1 block with a through hole (radius 0.6 at (1.2, 1.5)) and a boss
    (radius 0.5, height 0.7 at (2.9, 1.5)) on top: cylinders meeting planes at creases."""
    block = BRepPrimAPI_MakeBox(gp_Pnt(0, 0, 0), 4.0, 3.0, 1.0).Shape()
    cut = BRepAlgoAPI_Cut(block, _cylinder(1.2, 1.5, -1.0, 0.6, 3.0)).Shape()
    return BRepAlgoAPI_Fuse(cut, _cylinder(2.9, 1.5, 1.0, 0.5, 0.7)).Shape()


def filleted_box() -> TopoDS_Shape:
    """A 3 × 2 × 1 box with every edge filleted (radius 0.3): cylinders tangent to the
    planes, sphere corners; no crease."""
    return _filleted(BRepPrimAPI_MakeBox(3.0, 2.0, 1.0).Shape(), 0.3)


def filleted_boss() -> TopoDS_Shape:
    """A 4 × 4 × 1 plate with a boss (radius 0.8, height 1), every edge filleted (0.15):
    torus fillets meeting planes along circles of constant normal."""
    plate = BRepPrimAPI_MakeBox(gp_Pnt(-2, -2, -1), 4.0, 4.0, 1.0).Shape()
    return _filleted(BRepAlgoAPI_Fuse(plate, _cylinder(0, 0, 0, 0.8, 1.0)).Shape(), 0.15)


def cone_on_block() -> TopoDS_Shape:
    """A truncated cone (radii 1 and 0.4, height 1.5) on a 3 × 3 × 0.5 block."""
    cone = BRepPrimAPI_MakeCone(gp_Ax2(gp_Pnt(0, 0, 0), gp_Dir(0, 0, 1)), 1.0, 0.4,
                                1.5).Shape()
    block = BRepPrimAPI_MakeBox(gp_Pnt(-1.5, -1.5, -0.5), 3.0, 3.0, 0.5).Shape()
    return BRepAlgoAPI_Fuse(block, cone).Shape()


def torus() -> TopoDS_Shape:
    """A torus (radii 2 and 0.6): elliptic outside, hyperbolic inside, parabolic circles
    on top and at the bottom."""
    return BRepPrimAPI_MakeTorus(2.0, 0.6).Shape()


def sphere_with_hole() -> TopoDS_Shape:
    """A sphere (radius 1.5) with a through hole (radius 0.5) along its axis."""
    return BRepAlgoAPI_Cut(BRepPrimAPI_MakeSphere(1.5).Shape(),
                           _cylinder(0, 0, -3.0, 0.5, 6.0)).Shape()


PARTS = {f.__name__: f for f in (holed_block, filleted_box, filleted_boss, cone_on_block,
                                 torus, sphere_with_hole)}


def tessellation_file(part: str, rel: float, ang: float, fmt: str, out_dir,
                      folders=()) -> str:
    """Tessellate a part and write it as a CAD system's mesh export; returns the path.

    Args:
        part: ``made:NAME`` for a part of :data:`PARTS`, else a CAD file name looked up in
            ``folders`` (the first that has it).
        rel, ang: relative and angular deflection (:func:`lnsurf_cad.occ.tessellate`).
        fmt: ``obj`` (one normal per face node, from its face) or ``stl`` (no normals).
        out_dir: folder of the file ``NAME-REL.FMT``.
    """
    import os

    from ..mesh import write_obj
    from . import tessellate
    from .sampling import read_shape

    if part.startswith("made:"):
        part = part[5:]
        shape = PARTS[part]()
    else:
        folder = next((f for f in folders if os.path.exists(os.path.join(f, part))), "")
        shape = read_shape(os.path.join(folder, part))
    mesh = tessellate(shape, rel, ang)
    path = os.path.join(str(out_dir), f"{os.path.splitext(part)[0]}-{rel:g}.{fmt}")
    if fmt == "stl":
        import trimesh

        trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).export(path)
    else:
        write_obj(path, mesh, keep_quads=False)
    return path
