"""lnsurf_cad: exact CAD surfaces from points with normals.

The core (this package, numpy/scipy only) builds LN spline surfaces (Jüttler–Sampoli
quartic Clough–Tocher macro elements with a linear normal field, whose offsets are
exactly rational) and returns plain data.  CAD kernels are reached through adapters:
``lnsurf_cad.occ`` (OCP/OCCT, CadQuery, build123d) and the FreeCAD workbench.

Typical use::

    import lnsurf_cad
    mesh = lnsurf_cad.read_mesh("part.obj")
    surface = lnsurf_cad.interpolate(mesh)          # LNSurface (Bézier nets as numpy)
    description = surface.to_shell_description()    # kernel-neutral faces/edges
"""

from __future__ import annotations

import numpy as np

from .errors import ConstructionError, InputError, LNSurfError
from .mesh import Mesh, clean_mesh, read_mesh, validate_mesh

__version__ = "0.1.0"

__all__ = [
    "ConstructionError",
    "InputError",
    "LNSurfError",
    "Mesh",
    "clean_mesh",
    "interpolate",
    "read_mesh",
    "validate_mesh",
]


def interpolate(mesh, method: str = "ln", *, repair: bool = True, allow_folds: bool = False,
                progress=None, curvature_weights: bool = True, merge_grids: bool = True,
                fallback: bool = True, linnor_split: str = "needed", edge_splits: bool = True):
    """Interpolate a mesh's vertices and normals by a G¹ spline surface.

    Args:
        mesh: a :class:`Mesh` (cleaned with :func:`clean_mesh` if not already: LN; checked
            with :func:`validate_mesh`: LINNOR).
        method: ``"ln"`` (Jüttler–Sampoli LN macro elements: quartic, exact rational
            offsets) or ``"linnor"`` (Peters' cubic/bicubic LINNOR: lowest degree, quads
            natively, no exact offsets).
        repair: (ln) use the construction's free choices where the defaults fold.
        allow_folds: return a surface with folded elements flagged instead of raising.
        progress: optional callable(stage, fraction).
        curvature_weights: (linnor) ω = shape(i, j) of Peters' Section 5.
        merge_grids: (linnor) merge regular quad grids into one B-spline face each.
        fallback: (ln) G¹ fallback elements where LN elements cannot be regular (their
            offsets are approximated); False keeps the paper's scheme only.
        linnor_split: (linnor) "needed": split facets into cubic pieces where the
            tangent or interior systems are inconsistent (G¹ to round-off); "none":
            Peters' one patch per facet; "all": split every facet.
        edge_splits: (ln) insert vertices on smooth edges whose LN cubic is unusable
            where that makes more of the area exact (the surface then passes through
            points of its own edge curves besides the mesh's vertices).

    Returns:
        :class:`lnsurf_cad.ln.surface.LNSurface` or
        :class:`lnsurf_cad.linnor.LinnorSurface`.

    Raises:
        InputError: the mesh is unusable; ConstructionError: elements stay folded.
    """
    if method not in ("ln", "linnor"):
        raise InputError(f"unknown method {method!r} (available: ln, linnor)")
    if method == "linnor":
        if mesh.corner_normals is not None and not np.allclose(
                mesh.corner_normals, mesh.normals[mesh.faces]):
            raise InputError("--method linnor takes one normal per vertex; this mesh has "
                             "creases (vertices with several normals): use --method ln")
        mesh = validate_mesh(mesh)  # idempotent; meshes built from arrays get checked here
        from .linnor import interpolate_linnor

        return interpolate_linnor(mesh, curvature_weights=curvature_weights,
                                  merge_grids=merge_grids, allow_folds=allow_folds,
                                  split=linnor_split, progress=progress)
    from .ln.build import interpolate_ln

    mesh = clean_mesh(mesh)  # idempotent; meshes built from arrays get cleaned here
    return interpolate_ln(mesh, repair=repair, allow_folds=allow_folds, progress=progress,
                          fallback=fallback, edge_splits=edge_splits)
