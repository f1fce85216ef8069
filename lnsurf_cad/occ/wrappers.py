"""Native cadquery / build123d objects around OCCT shapes (no geometry is copied).

The wrappers hold the very ``TopoDS`` shape they are given (same ``TShape``, so
``wrapper.wrapped.IsSame(shape)``); cadquery and build123d are imported lazily, so
``lnsurf_cad.occ`` works with plain OCP when they are missing.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from OCP.TopAbs import TopAbs_SHELL, TopAbs_SOLID
from OCP.TopoDS import TopoDS, TopoDS_Shape

from lnsurf_cad.errors import InputError

if TYPE_CHECKING:  # pragma: no cover
    import build123d
    import cadquery

__all__ = ["to_build123d", "to_cadquery", "to_cadquery_workplane"]


def _topods(shape: object) -> TopoDS_Shape:
    shape = getattr(shape, "wrapped", shape)
    if not isinstance(shape, TopoDS_Shape) or shape.IsNull():
        raise InputError(f"expected a non-null OCCT shape, got {type(shape).__name__}")
    return shape


_EXTRAS = {"cadquery": "occ", "build123d": "build123d"}


def _import(module: str):
    try:
        return __import__(module)
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise InputError(
            f"{module} is not installed (pip install 'lnsurf-cad[{_EXTRAS[module]}]')"
        ) from exc


def to_cadquery(shape: TopoDS_Shape) -> cadquery.Shape:
    """Wrap an OCCT shape as the matching cadquery class.

    Args:
        shape: a ``TopoDS_Shell`` (→ ``cadquery.Shell``), ``TopoDS_Solid``
            (→ ``cadquery.Solid``) or any other shape (→ ``cadquery.Shape.cast``).

    Returns:
        The cadquery object; its ``wrapped`` is the same OCCT shape.
    """
    cq = _import("cadquery")
    shape = _topods(shape)
    kind = shape.ShapeType()
    if kind == TopAbs_SHELL:
        return cq.Shell(TopoDS.Shell_s(shape))
    if kind == TopAbs_SOLID:
        return cq.Solid(TopoDS.Solid_s(shape))
    return cq.Shape.cast(shape)


def to_cadquery_workplane(shape: TopoDS_Shape) -> cadquery.Workplane:
    """A ``cadquery.Workplane`` (XY plane) holding the wrapped shape as its object."""
    cq = _import("cadquery")
    return cq.Workplane("XY").add(to_cadquery(shape))


def to_build123d(shape: TopoDS_Shape, label: str = "") -> build123d.Shape:
    """Wrap an OCCT shape as the matching build123d class.

    Args:
        shape: a ``TopoDS_Shell`` (→ ``build123d.Shell``), ``TopoDS_Solid``
            (→ ``build123d.Solid``) or any other shape (→ ``build123d.Shape.cast``).
        label: build123d label (e.g. the body name).

    Returns:
        The build123d object; its ``wrapped`` is the same OCCT shape.
    """
    bd = _import("build123d")
    shape = _topods(shape)
    kind = shape.ShapeType()
    if kind == TopAbs_SHELL:
        obj = bd.Shell(TopoDS.Shell_s(shape))
    elif kind == TopAbs_SOLID:
        obj = bd.Solid(TopoDS.Solid_s(shape))
    else:
        obj = bd.Shape.cast(shape)
    if label:
        obj.label = label
    return obj
