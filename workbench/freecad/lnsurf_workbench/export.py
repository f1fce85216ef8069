"""STEP export of LN surface and offset features (no dialog; used by the GUI command).

One STEP file holds every given object as a named body (name = the object's Label), as
milling software expects: the base surface and its offsets.  Written through
:func:`lnsurf_cad.atomic.atomic_output`, so a failed export leaves no partial file (and
an older file of that name untouched).
"""

from __future__ import annotations

import os

import FreeCAD

from lnsurf_cad.atomic import atomic_output
from lnsurf_cad.errors import InputError

__all__ = ["exportSTEP", "export_step", "exportable"]

_SUFFIXES = (".step", ".stp")


def exportable(obj) -> bool:
    """Object with a non-empty shape (LN surfaces, offsets, or any Part object)."""
    shape = getattr(obj, "Shape", None)
    return shape is not None and not shape.isNull() and len(shape.Faces) > 0


def export_step(objects, path) -> str:
    """Write ``objects`` to one STEP file, each body named by its Label.

    Args:
        objects: document objects with shapes (e.g. an LN surface and its offsets).
        path: target file (``.step``/``.stp``; another ending is kept, STEP is written).

    Returns:
        The path written.

    Raises:
        InputError: nothing to export, an object without shape, or the writer failed.
    """
    objs = []
    for obj in objects:
        if obj in objs:
            continue
        if not exportable(obj):
            raise InputError(f"{getattr(obj, 'Label', obj)}: nothing to export (no valid shape)")
        objs.append(obj)
    if not objs:
        raise InputError("nothing selected to export")
    path = os.fspath(path)
    suffix = os.path.splitext(path)[1]
    if suffix.lower() not in _SUFFIXES:
        suffix = ".step"  # Import.export chooses the format by the ending
    import Import

    with atomic_output(path, suffix=suffix) as tmp:
        os.unlink(tmp)  # so that "no file" means "the writer failed"
        Import.export(objs, tmp)
        if not os.path.exists(tmp) or os.path.getsize(tmp) == 0:
            raise InputError(f"{path}: FreeCAD's STEP writer produced no file")
    FreeCAD.Console.PrintMessage(
        f"LN Surfaces: wrote {len(objs)} bodies ({', '.join(o.Label for o in objs)}) to {path}\n"
    )
    return path


exportSTEP = export_step
