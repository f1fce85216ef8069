"""Convert CAD faces to LN spline surfaces within a tolerance (exact rational offsets).

The core (this package) is numpy/scipy only: it samples faces through the face-source
interface of :mod:`.source`, triangulates them into one mesh (:mod:`.meshing`), builds the
LN surface, measures it against the faces (:mod:`.measure`) and refines until it is
within the tolerance (:mod:`.pipeline`).  OCCT faces are read through
:mod:`lnsurf_cad.occ.sampling`, imported only when an OCCT/CadQuery/build123d face is
given.

For CadQuery / build123d scripts::

    from lnsurf_cad.convert import convert_face
    res = convert_face(my_face, tol=0.01)        # cadquery.Face, build123d.Face, TopoDS_Face
    print(res.summary())
    off = res.offset(2.0)                         # exact rational offset (LNOffset)
    shell = res.to_occ()                          # TopoDS_Shell of the LN base surface

For scans (meshes), :func:`convert_mesh` (from :mod:`lnsurf_cad.scan`)::

    from lnsurf_cad.convert import convert_mesh
    res = convert_mesh(lnsurf_cad.read_mesh("scan.ply"), tol=0.05)
    res.surface, res.to_surface, res.to_scan, res.within_tolerance
"""

from __future__ import annotations

from ..errors import ConstructionError
from ..scan import convert_mesh
from .curvature import PARABOLIC_EPS, CurvatureInfo, classify
from .pipeline import convert
from .result import ConversionResult, FaceReport
from .source import BoundaryCurve, FaceSource, ParametricFace, ShapeSource

__all__ = [
    "BoundaryCurve",
    "ConversionResult",
    "CurvatureInfo",
    "FaceReport",
    "FaceSource",
    "PARABOLIC_EPS",
    "ParametricFace",
    "ShapeSource",
    "classify",
    "convert",
    "convert_face",
    "convert_mesh",
    "convert_shape",
]


def _as_source(obj, faces=None, label=""):
    if isinstance(obj, ShapeSource):
        return obj
    if isinstance(obj, FaceSource):
        return ShapeSource([obj], label or obj.name)
    if isinstance(obj, (list, tuple)) and obj and all(isinstance(f, FaceSource) for f in obj):
        return ShapeSource(list(obj), label)
    from ..occ.sampling import OccShape

    if isinstance(obj, (list, tuple)):  # several OCCT faces: one compound, shared edges
        from ..occ.sampling import make_compound

        return OccShape(make_compound(obj), faces, label)
    return OccShape(obj, faces, label)


def _renumbered(src, index: int):
    """The single-face source with its face numbered ``index`` (as in its file)."""
    for f in getattr(src, "faces", [src]):
        old = f.index
        f.index = index
        if isinstance(getattr(f, "name", None), str) and f.name.startswith(f"face {old}"):
            f.name = f"face {index}" + f.name[len(f"face {old}"):]
    return src


def _progress_option(options: dict) -> None:
    """``progress=True``: a tqdm bar on stderr (tqdm is a dependency); a callable(stage,
    fraction) is passed on; None/False: silent."""
    p = options.get("progress")
    if p is True:
        import sys

        from tqdm import tqdm

        bar = tqdm(total=100, file=sys.stderr, leave=False,
                   bar_format="{desc:<22} {bar} {percentage:3.0f}% {elapsed}")

        def report(stage: str, fraction: float) -> None:
            bar.set_description_str(stage, refresh=False)
            bar.update(max(0, int(100 * fraction) - bar.n))
            if fraction >= 1.0:
                bar.close()

        options["progress"] = report
    elif p is False:
        options["progress"] = None


def convert_face(face, tol: float, index: int | None = None, **options) -> ConversionResult:
    """Convert one face to an LN spline surface within ``tol``.

    Args:
        face: a ``cadquery.Face``, ``build123d.Face``, OCP ``TopoDS_Face`` (or a shape with
            one face), or a :class:`FaceSource`.
        tol: maximum deviation in model units (both directions).
        index: the face's number in its file or shape, used in the result and in messages
            (default 0).
        **options: see :func:`lnsurf_cad.convert.pipeline.convert` (``angle_tol``,
            ``max_elements``, ``target_elements``, ...); ``progress=True`` shows a tqdm
            bar, a callable(stage, fraction) receives the stages.

    Returns:
        :class:`ConversionResult` with the LN surface and the measured figures.

    Raises:
        ConstructionError: the face cannot be converted (parabolic everywhere, or not
            within the tolerance at the element limit, or no exact offset); the one-line
            message says why, e.g. that a ruled or developable face is parabolic.
    """
    _progress_option(options)
    if not isinstance(face, FaceSource):
        from ..occ.sampling import OccShape, to_topods_face

        src = OccShape(to_topods_face(face), label="face")
    else:
        src = _as_source(face)
    if index is not None:
        src = _renumbered(src, int(index))
    res = convert(src, tol, **options)
    rep = res.faces[0]
    if not rep.converted:
        raise ConstructionError(f"{rep.name} cannot be converted to LN form: {rep.reason}")
    return res


def convert_shape(shape, tol: float, faces=None, **options) -> ConversionResult:
    """Convert the faces of a shape (all, or the numbers in ``faces``) to one LN surface;
    faces that cannot be converted are reported and kept (never raises for them).

    ``shape`` may be an OCCT shape (cadquery/build123d objects too), a list of OCCT faces,
    or a :class:`ShapeSource`.  ``progress=True`` shows a tqdm bar on stderr (the call can
    take minutes on real parts); a callable(stage, fraction) receives the stages.
    """
    _progress_option(options)
    return convert(_as_source(shape, faces), tol, **options)
