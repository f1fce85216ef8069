"""Triangle meshes whose vertices carry unit normals: reading, checking and writing.

The input of the LN construction is a triangle mesh with ONE unit normal per vertex.
:func:`read_mesh` reads OBJ, PLY and STL files into a :class:`Mesh`, and
:func:`validate_mesh` checks it (and fixes what can be fixed safely: face orientation,
normal length), raising :class:`~lnsurf_cad.errors.InputError` with a one-line message
that names the problem and where it is.

Conventions used in messages and arrays:

* vertex, face and edge numbers are 0-based positions in the :class:`Mesh` arrays;
  file lines are 1-based and are given whenever the file is a text file;
* index values *as written in a file* (OBJ counts from 1, PLY from 0) are quoted as such,
  e.g. ``face 17 (line 42): vertex index 99 out of range (file has 12 vertices)``;
* a quad is split into two consecutive triangles, which both carry the quad's file line;
  so a reader's message "face k" counts the polygons of the file, while after splitting
  (in :func:`validate_mesh`) "face k" is a triangle of ``Mesh.faces`` -- the file line
  is named in both.

Modules: :mod:`.model` (the :class:`Mesh` dataclass, quad splitting), :mod:`.normals`,
:mod:`.topology` (edges, orientation), :mod:`.validate`, :mod:`.reading`
(:func:`read_mesh`), one module per file format (:mod:`.obj`, :mod:`.ply`, :mod:`.stl`;
each says why it does not use a library), :mod:`.merge` (merging duplicate vertices
after reading), :mod:`.writing` (atomic writes), and small helpers (:mod:`.messages`,
:mod:`.vectors`, :mod:`.tolerances`).

Everything is vectorised with numpy (no per-face Python loops outside the text parsers);
scipy and trimesh are optional (trimesh only for reading STL), so the package works with
numpy alone.
"""

from __future__ import annotations

# ``os`` stays an attribute of the package: tests patch ``lnsurf_cad.mesh.os.replace``
import os as os

from .clean import CREASE_ANGLE as CREASE_ANGLE
from .clean import clean_mesh, corner_wedges, crease_edge_mask, wedges_of
from .model import Mesh
from .normals import NOTE_ESTIMATED as NOTE_ESTIMATED
from .normals import estimate_normals
from .obj import write_obj
from .ply import write_ply
from .reading import read_mesh
from .tolerances import AREA_TOL as AREA_TOL
from .tolerances import NORMAL_TOL as NORMAL_TOL
from .tolerances import PARALLEL_TOL as PARALLEL_TOL
from .tolerances import QUAD_TIE as QUAD_TIE
from .tolerances import ZERO_NORMAL as ZERO_NORMAL

# private helpers that tests use through lnsurf_cad.mesh (``X as X``: deliberate re-export);
# topology looks _bfs_forest up here, so replacing it on the package forces the scipy-free path
from .topology import _bfs_forest as _bfs_forest
from .topology import _bfs_forest_python as _bfs_forest_python
from .topology import _interior_pairs as _interior_pairs
from .topology import edge_face_table, mesh_edges, vertex_faces
from .validate import validate_mesh

__all__ = [
    "Mesh",
    "read_mesh",
    "validate_mesh",
    "clean_mesh",
    "crease_edge_mask",
    "wedges_of",
    "corner_wedges",
    "estimate_normals",
    "mesh_edges",
    "edge_face_table",
    "vertex_faces",
    "write_obj",
    "write_ply",
]
