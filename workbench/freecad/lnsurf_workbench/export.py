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
    descs = _descriptions(objs)
    if descs is not None:  # LN features: the command line's own writer, exact data
        from lnsurf_cad.step_writer import write_step_native

        write_step_native(descs, path)
        FreeCAD.Console.PrintMessage(
            f"LN Surfaces: wrote {len(objs)} bodies ({', '.join(o.Label for o in objs)}) "
            f"to {path}\n"
        )
        return path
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


def _descriptions(objs):
    """Shell descriptions of LN surface/offset features (the exact data), or None if any
    object is something else (then FreeCAD's own writer is used for all)."""
    from .features import is_ln_offset, is_ln_surface
    from .thicken import is_ln_thicken

    out = []
    for obj in objs:
        if is_ln_surface(obj):
            out.append(obj.Proxy.ln_surface(obj).to_shell_description(obj.Label))
        elif is_ln_offset(obj) and obj.Base is not None and is_ln_surface(obj.Base):
            d = float(obj.Distance.Value)
            off = obj.Base.Proxy.offset_family(obj.Base).at(d)
            out.append(off.to_shell_description(obj.Label))
            if getattr(obj, "CreaseBlends", True):
                from .features import crease_blends_of

                b = crease_blends_of(obj.Base, d)
                if b is not None:
                    from dataclasses import replace

                    out.append(replace(b.description, name=f"{obj.Label} crease blends"))
        elif is_ln_thicken(obj) and obj.Base is not None and is_ln_surface(obj.Base):
            surface = obj.Base.Proxy.ln_surface(obj.Base)
            out.append(surface.thicken(float(obj.Thickness.Value), name=obj.Label))
        else:
            return None
    return out


exportSTEP = export_step
