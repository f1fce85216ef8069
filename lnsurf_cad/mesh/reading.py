"""Reading a mesh file: :func:`read_mesh` chooses the reader by the file extension."""

from __future__ import annotations

import os

from .messages import _err
from .model import Mesh
from .obj import _read_obj
from .ply import _read_ply
from .stl import _read_stl
from .validate import validate_mesh


def read_mesh(path, *, validate: bool = True) -> Mesh:
    """Read an OBJ, PLY or STL file (by extension) and, by default, validate it.

    OBJ: ``v``, ``vn`` and ``f`` lines (``f v``, ``f v/vt``, ``f v//vn``,
    ``f v/vt/vn``, negative indices); other statements are ignored.  PLY: ascii and
    binary, per-vertex ``nx ny nz``.  STL: ascii and binary (needs trimesh).  Without
    normals in the file they are estimated.  Quads are split along the shorter diagonal;
    larger polygons are an error.  Vertices at identical positions are merged (their
    normals must agree)."""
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
    if ext == ".obj":
        mesh = _read_obj(p, data)
    elif ext == ".ply":
        mesh = _read_ply(p, data)
    else:
        mesh = _read_stl(p, data)
    return validate_mesh(mesh) if validate else mesh
