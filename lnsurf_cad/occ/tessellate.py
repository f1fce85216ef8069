"""CAD parts tessellated by OCCT into meshes with per-corner normals.

What a CAD system's mesh export gives (STL, OBJ from a STEP part): ``BRepMesh`` triangles
on every face, with the face's own normal at every node (``Poly_Triangulation`` normals,
oriented with the face), and shared positions along the face borders.  The result is a
:class:`~lnsurf_cad.mesh.Mesh` with one vertex per node -- nodes of neighbouring faces at
one position are separate vertices with their own face's normal -- exactly like such an
export; :func:`lnsurf_cad.mesh.clean_mesh` then joins them and finds the creases.
"""

from __future__ import annotations

import numpy as np

from ..mesh import Mesh


def tessellate(shape, rel_deflection: float = 0.01, angle: float = 0.5,
               source: str = "") -> Mesh:
    """Triangulate every face of ``shape`` with OCCT (``BRepMesh_IncrementalMesh``).

    Args:
        shape: a ``TopoDS_Shape`` (or a CadQuery / build123d object).
        rel_deflection: linear deflection relative to the bounding-box diagonal.
        angle: angular deflection in radians (OCCT's default 0.5).
        source: name for messages.

    Returns:
        A raw (not yet cleaned) :class:`Mesh`: vertices per face node, normals of the
        faces at the nodes, triangles oriented with their faces.
    """
    from OCP.Bnd import Bnd_Box
    from OCP.BRep import BRep_Tool
    from OCP.BRepBndLib import BRepBndLib
    from OCP.BRepLib import BRepLib_ToolTriangulatedShape
    from OCP.BRepMesh import BRepMesh_IncrementalMesh
    from OCP.gp import gp_Dir
    from OCP.TopAbs import TopAbs_FACE, TopAbs_REVERSED
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopLoc import TopLoc_Location
    from OCP.TopoDS import TopoDS

    shape = getattr(shape, "wrapped", shape)
    box = Bnd_Box()
    BRepBndLib.Add_s(shape, box)
    x0, y0, z0, x1, y1, z1 = box.Get()
    size = float(np.linalg.norm([x1 - x0, y1 - y0, z1 - z0]))
    BRepMesh_IncrementalMesh(shape, rel_deflection * size, False, angle, True)
    V, N, F = [], [], []
    ex = TopExp_Explorer(shape, TopAbs_FACE)
    while ex.More():
        face = TopoDS.Face_s(ex.Current())
        loc = TopLoc_Location()
        tri = BRep_Tool.Triangulation_s(face, loc)
        if tri is not None and tri.NbTriangles():
            BRepLib_ToolTriangulatedShape.ComputeNormals_s(face, tri)
            trsf = loc.Transformation()
            flip = face.Orientation() == TopAbs_REVERSED
            base = len(V)
            for i in range(1, tri.NbNodes() + 1):
                p = tri.Node(i).Transformed(trsf)
                V.append((p.X(), p.Y(), p.Z()))
                n = tri.Normal(i)
                d = gp_Dir(n.X(), n.Y(), n.Z()).Transformed(trsf)
                s = -1.0 if flip else 1.0
                N.append((s * d.X(), s * d.Y(), s * d.Z()))
            for i in range(1, tri.NbTriangles() + 1):
                a, b, c = tri.Triangle(i).Get()
                if flip:
                    b, c = c, b
                F.append((base + a - 1, base + b - 1, base + c - 1))
        ex.Next()
    return Mesh(np.array(V, float).reshape(-1, 3), np.array(N, float).reshape(-1, 3),
                np.array(F, np.int64).reshape(-1, 3), source=source)
