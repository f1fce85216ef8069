"""Open and insert STEP files with one FreeCAD object per body (File > Open / Import).

FreeCAD 0.20's own STEP import merges every shape of a file into one object with its
default preferences ("Enable STEP Compound merge", ``ReadShapeCompoundMode``): the
``base`` and ``offset d`` bodies of an lnsurf-cad file arrive as one object named after
the file, whatever the file's product structure (one product per body, or an assembly
with one component per body: both were tried).  ``Import.insert`` with that merge also
crashes FreeCAD 0.20.2 headless (a segmentation fault, on any file with two bodies).

This importer is registered for ``*.step *.stp *.stpZ`` as "STEP with named bodies
(LN Surfaces)": FreeCAD's Open/Import dialogs offer it beside the default one.  It calls
FreeCAD's STEP reader without the merge, so every body becomes one ``Part::Feature``
labelled with the body's name (``base``, ``offset 2``, ``Thicken 0.5 mm``), grouped in
one ``App::Part`` named after the file.  The preferences are not touched.
"""

from __future__ import annotations

import contextlib
import gzip
import os
import shutil
import tempfile

import FreeCAD

from . import STEP_IMPORT_FILTER as IMPORT_FILTER

__all__ = ["insert", "open", "IMPORT_FILTER"]

_builtin_open = open


@contextlib.contextmanager
def _plain_step(path: str):
    """The path of a plain STEP file with the text of ``path`` (``.stpZ``: gunzipped to
    a temporary file, which FreeCAD's reader needs)."""
    if not path.lower().endswith(".stpz"):
        yield path
        return
    with tempfile.TemporaryDirectory(prefix="lnsurf-stpz-") as tmp:
        plain = os.path.join(tmp, os.path.basename(path)[:-5] + ".step")
        with gzip.open(path, "rb") as src, _builtin_open(plain, "wb") as dst:
            shutil.copyfileobj(src, dst, 1 << 20)
        yield plain


def insert(filename: str, docname: str):
    """Read the bodies of ``filename`` into the document ``docname``, one object each.

    Returns:
        The ``Part::Feature`` objects made, in the file's body order.
    """
    doc = FreeCAD.getDocument(docname)
    before = {o.Name for o in doc.Objects}
    with _plain_step(filename) as path:
        if FreeCAD.GuiUp:
            import ImportGui

            ImportGui.insert(path, doc.Name, merge=False, useLinkGroup=False)
        else:
            import Import

            Import.insert(path, doc.Name, merge=False, useLinkGroup=False)
    made = [o for o in doc.Objects if o.Name not in before]
    group = [o for o in made if o.TypeId == "App::Part"]
    base = os.path.basename(filename)
    for g in group:
        g.Label = os.path.splitext(base)[0] if not base.lower().endswith(".stpz") else base[:-5]
    doc.recompute()
    return [o for o in made if o.TypeId == "Part::Feature" and not o.Shape.isNull()]


def open(filename: str):  # noqa: A001 - FreeCAD's importer interface
    """Open ``filename`` in a new document named after it (File > Open)."""
    name = os.path.splitext(os.path.basename(filename))[0] or "step"
    doc = FreeCAD.newDocument(name)
    insert(filename, doc.Name)
    return doc
