"""STL reader: trimesh (``process=False``), which reads ascii and binary STL correctly.

STL has no shared vertices, so identical positions are merged here, and normals are
estimated.  trimesh is imported only when an STL file is read.
"""

from __future__ import annotations

import io

import numpy as np

from .merge import _merge_duplicates
from .messages import _err
from .model import Mesh, _assemble


def _read_stl(path: str, data: bytes, strict: bool = True) -> Mesh:
    try:
        import trimesh
    except ImportError:
        raise _err(path, "reading STL files needs the 'trimesh' package") from None
    try:
        tm = trimesh.load(io.BytesIO(data), file_type="stl", process=False, force="mesh")
        vertices = np.asarray(tm.vertices, dtype=np.float64).reshape(-1, 3)
        faces = np.asarray(tm.faces, dtype=np.int64).reshape(-1, 3)
    except Exception as exc:  # trimesh raises many kinds of errors for broken files
        raise _err(path, f"cannot read STL file ({type(exc).__name__}: {exc})") from None
    if len(faces) == 0:
        raise _err(path, "no triangles found (not an STL file, or an empty one)")
    polys = np.zeros((len(faces), 4), dtype=np.int64)
    polys[:, :3] = faces
    sizes = np.full(len(faces), 3, dtype=np.int64)
    vertices, _, polys, _, _, _ = _merge_duplicates(path, vertices, None, None, polys, None, None)
    return _assemble(vertices, polys, sizes, None, source=path)
