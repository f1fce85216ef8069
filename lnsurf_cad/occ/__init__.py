"""OCCT (OCP) adapter: exact B-rep shells, solids and STEP files from shell descriptions.

This is the only package of lnsurf_cad that imports OCP.  It turns the kernel-neutral
:class:`~lnsurf_cad.faces.ShellDescription` of the core into ``TopoDS`` shapes built
directly with ``BRep_Builder`` (:func:`build_shell`, :func:`make_solid`), writes and reads
named bodies in STEP (:func:`write_step`, :func:`read_step`) and wraps shapes as native
cadquery / build123d objects (:func:`to_cadquery`, :func:`to_build123d`).
"""

from lnsurf_cad.occ.shell import (
    build_shell,
    default_tolerance,
    evaluate_faces,
    face_surfaces,
    make_solid,
    polyhedral_volume,
)
from lnsurf_cad.occ.step import StepWriteError, read_step, read_step_shape, write_step
from lnsurf_cad.occ.tessellate import tessellate
from lnsurf_cad.occ.wrappers import to_build123d, to_cadquery, to_cadquery_workplane

__all__ = [
    "StepWriteError",
    "build_shell",
    "default_tolerance",
    "evaluate_faces",
    "face_surfaces",
    "make_solid",
    "polyhedral_volume",
    "read_step",
    "read_step_shape",
    "tessellate",
    "to_build123d",
    "to_cadquery",
    "to_cadquery_workplane",
    "write_step",
]
