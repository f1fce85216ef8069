"""Reading a mesh file: :func:`read_mesh` chooses the reader by the file extension."""

from __future__ import annotations

import os

from .clean import CREASE_ANGLE, clean_mesh
from .messages import _err
from .model import Mesh
from .obj import _read_obj
from .ply import _read_ply
from .stl import _read_stl


def read_mesh(path, *, validate: bool = True, strict: bool = False,
              crease_angle: float = CREASE_ANGLE, normal_tol: float | None = None) -> Mesh:
    """Read an OBJ, PLY or STL file (by extension) and, by default, clean it.

    OBJ: ``v``, ``vn`` and ``f`` lines (``f v``, ``f v/vt``, ``f v//vn``,
    ``f v/vt/vn``, negative indices); other statements are ignored.  PLY: ascii and
    binary, per-vertex ``nx ny nz``.  STL: ascii and binary (needs trimesh).  Without
    normals in the file they are estimated.  Quads are split along the shorter diagonal;
    larger polygons are an error.

    Args:
        path: the file.
        validate: clean the mesh (:func:`lnsurf_cad.mesh.clean_mesh`: coincident vertices
            merged, creases found, duplicate/degenerate faces removed, non-manifold parts
            split, each repair noted); False returns the mesh as read.
        strict: refuse instead of repairing (the checks of
            :func:`lnsurf_cad.mesh.validate_mesh`): a vertex with different normals,
            duplicate faces, non-manifold edges, ... are errors.
        crease_angle: dihedral angle (degrees) above which an edge is a crease, for
            meshes without normals.
        normal_tol: largest change (degrees) of a normal chosen for the edge curves;
            None: 20° for estimated normals, 0 for given ones (``clean_mesh``).
    """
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
    reader = {".obj": _read_obj, ".ply": _read_ply}.get(ext, _read_stl)
    mesh = reader(p, data, strict)
    if not validate:
        return mesh
    return clean_mesh(mesh, strict=strict, crease_angle=crease_angle, normal_tol=normal_tol)
