"""Edits of the triangulation before the first build: every vertex, position and normal
is kept; only which triangles join the vertices changes (and, for ears, one centre point
is added).

In order (:func:`tidy_mesh`):

1. Delaunay flips inside planar regions (:func:`.flips.delaunay_flips`);
2. flips of fold-over slivers (:func:`lnsurf_cad.mesh.slivers.sliver_flips`);
3. knots of folded faces and caps triangulated again (:mod:`.retriangulate`);
4. ears split at a centre point (given normals: :func:`.bisect.split_ears`).

(Flipping the long edge of the remaining caps where the corner normals agree within 10°
was tried: no fewer folds on shell1.brep, one more on the fine ec_turbine-A tessellation.)
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..mesh.slivers import SLIVER_ANGLE, sliver_flips
from .bisect import split_ears
from .flips import delaunay_flips
from .retriangulate import retriangulate_knots


@dataclass(frozen=True)
class MeshEdits:
    """What :func:`tidy_mesh` changed (counts)."""

    planar_flips: int = 0
    sliver_flips: int = 0
    knots: int = 0
    knot_faces: int = 0
    ears: int = 0

    def notes(self) -> list[str]:
        """One summary line per kind of edit made."""
        out = []
        if self.sliver_flips:
            out.append(f"{self.sliver_flips} fold-over sliver(s) (faces seen edge-on from all "
                       f"their corner normals, > {SLIVER_ANGLE:g}°) removed by flipping an "
                       "edge; the vertices and normals are unchanged")
        if self.knots:
            out.append(f"{self.knots} knot(s) of folded faces and caps ({self.knot_faces} faces "
                       "with the ones around them) triangulated again where the surface is "
                       "smooth; the vertices and normals are unchanged")
        if self.planar_flips:
            out.append(f"{self.planar_flips} edge(s) flipped inside planar regions (Delaunay; "
                       "the vertices and the plane are unchanged)")
        if self.ears:
            out.append(f"{self.ears} face(s) split at an inserted centre point: their corner "
                       "sat alone between two crease edges of a smooth crease")
        return out


def tidy_mesh(mesh) -> tuple[object, MeshEdits]:
    """The stages of this module on a cleaned mesh; (mesh, what was changed)."""
    mesh, planar = apply_edit(mesh, _delaunay)
    mesh, slivers = apply_edit(mesh, sliver_flips)
    mesh, (knots, knot_faces) = apply_edit(mesh, retriangulate_knots)
    ears = 0
    if not mesh.normals_estimated:  # (detected creases have no lone caps: clean_mesh)
        mesh, ears = split_ears(mesh)
    return mesh, MeshEdits(planar, slivers, knots, knot_faces, ears)


def _delaunay(vertices, faces, corner_normals, wedge, carried):
    """:func:`.flips.delaunay_flips` in the signature of the other edits; the planar
    region's one normal replaces the estimate there (nothing is carried)."""
    faces, cn, n = delaunay_flips(vertices, faces, corner_normals, wedge)
    return faces, cn, None, n


def apply_edit(mesh, edit):
    """Apply a triangulation edit(vertices, faces, corner normals, wedge, carried) ->
    (faces, corner normals, carried, *counts) to the mesh; (mesh, counts)."""
    from ..mesh import wedges_of

    wedge, _ = wedges_of(mesh)
    carried = () if mesh.normal_estimate is None else (mesh.normal_estimate,)
    faces, cn, carried, *counts = edit(np.asarray(mesh.vertices, float), mesh.faces,
                                       mesh.face_corner_normals(), wedge, carried)
    counts = counts[0] if len(counts) == 1 else tuple(counts)
    if not np.any(counts):
        return mesh, counts
    return replace(mesh, faces=faces, corner_normals=cn, quads=None, face_quads=None,
                   normal_estimate=carried[0] if carried else None), counts
