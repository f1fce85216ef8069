"""GUI commands of the LN Surfaces workbench (thin: each calls a make/export function).

* ``LNSurf_Interpolate`` — selected Mesh objects → one LN surface feature each (normals
  estimated); with no mesh selected, asks for an OBJ/PLY/STL file (normals from the file).
* ``LNSurf_Offset`` — selected LN surfaces → one exact offset feature each, at once, with
  the default distance (edit ``Distance`` in the property view and recompute).
* ``LNSurf_ExportSTEP`` — selected LN surfaces / offsets → one STEP file (file dialog),
  bodies named by their Labels; :func:`.export.export_step` does the same without dialog.
"""

from __future__ import annotations

import contextlib

import FreeCAD
import FreeCADGui

from lnsurf_cad.errors import LNSurfError

from . import export, features, icon
from .thicken import is_ln_thicken, makeLNThicken

COMMANDS = ["LNSurf_Interpolate", "LNSurf_Offset", "LNSurf_Thicken", "LNSurf_ExportSTEP"]


def _selection():
    return FreeCADGui.Selection.getSelection() if FreeCAD.ActiveDocument else []


def _meshes():
    return [o for o in _selection() if o.isDerivedFrom("Mesh::Feature")]


def _surfaces():
    """Selected LN surfaces that can be offset or thickened: built (valid, with a shape);
    an invalid one greys the commands out (issue 13 item 10)."""
    return [o for o in _selection() if features.is_ln_surface(o) and o.isValid()
            and not o.Shape.isNull()]


def _fit_view() -> None:
    """Frame the view on the document after a feature was made."""
    try:
        FreeCADGui.updateGui()  # the new shapes are displayed first, then framed
        view = FreeCADGui.ActiveDocument.ActiveView
        if hasattr(view, "fitAll"):
            view.fitAll()
    except Exception:  # noqa: BLE001 - no 3D view (e.g. a non-3D window is active)
        pass


def _exportables():
    return [
        o for o in _selection()
        if (features.is_ln_surface(o) or features.is_ln_offset(o) or is_ln_thicken(o))
        and export.exportable(o)
    ]


@contextlib.contextmanager
def _transaction(doc, title: str):
    """One undoable step that creates features: library errors are reported (not raised),
    the transaction is committed, and the document recomputed."""
    doc.openTransaction(title)
    try:
        yield
    except LNSurfError as exc:
        _report(exc)
    finally:
        doc.commitTransaction()
    doc.recompute()


def _report(exc: Exception) -> None:
    FreeCAD.Console.PrintError(f"LN Surfaces: {exc}\n")


def _main_window():
    return FreeCADGui.getMainWindow()


class _Command:
    name = ""
    pixmap = ""
    menu = ""
    tooltip = ""

    def GetResources(self):
        return {"Pixmap": icon(self.pixmap), "MenuText": self.menu, "ToolTip": self.tooltip}


class InterpolateCommand(_Command):
    name = "LNSurf_Interpolate"
    pixmap = "LNSurf_Interpolate.svg"
    menu = "Interpolate mesh"
    tooltip = (
        "LN surface through the selected mesh: an exact G1 spline surface of trimmed "
        "B-spline faces that interpolates the vertices and their normals.\n"
        "Select Mesh objects (normals are estimated), or select nothing to choose an "
        "OBJ/PLY/STL file whose vertex normals are used."
    )

    def IsActive(self):
        return FreeCAD.ActiveDocument is not None

    def Activated(self):
        doc = FreeCAD.ActiveDocument
        meshes = _meshes()
        files = []
        if not meshes:
            from PySide import QtGui

            path, _ = QtGui.QFileDialog.getOpenFileName(
                _main_window(), "Mesh with vertex normals", "",
                "Meshes (*.obj *.ply *.stl);;All files (*)",
            )
            if not path:
                return
            files = [path]
        with _transaction(doc, "LN surface"):
            for m in meshes:
                features.makeLNSurface(mesh=m, doc=doc, recompute=False)
            for p in files:
                features.makeLNSurface(source_file=p, doc=doc, recompute=False)
        _fit_view()


class _OnSurfacesCommand(_Command):
    """A feature on each selected (valid) LN surface, in one undoable step."""

    title = ""

    def IsActive(self):
        return bool(_surfaces())

    def make(self, surface, doc):
        raise NotImplementedError

    def Activated(self):
        doc = FreeCAD.ActiveDocument
        with _transaction(doc, self.title):
            for s in _surfaces():
                self.make(s, doc)
        _fit_view()


class OffsetCommand(_OnSurfacesCommand):
    name = "LNSurf_Offset"
    pixmap = "LNSurf_Offset.svg"
    menu = "Exact offset"
    title = "LN offset"
    tooltip = (
        "Exact (rational) offset of the selected LN surfaces, created at once at "
        f"{features.DEFAULT_OFFSET:g} mm along the normals; change Distance in the "
        "property view and recompute. Several offsets of one surface are fine."
    )

    def make(self, surface, doc):
        features.makeLNOffset(surface, doc=doc, recompute=False)


class ThickenCommand(_OnSurfacesCommand):
    name = "LNSurf_Thicken"
    pixmap = "LNSurf_Thicken.svg"
    menu = "Thicken (exact solid)"
    title = "LN thicken"
    tooltip = (
        "Exact thick solid of the selected LN surfaces: the surface, its exact offset at "
        f"{features.DEFAULT_OFFSET:g} mm and side walls along the boundary; change "
        "Thickness in the property view and recompute."
    )

    def make(self, surface, doc):
        makeLNThicken(surface, doc=doc, recompute=False)


class ExportStepCommand(_Command):
    name = "LNSurf_ExportSTEP"
    pixmap = "LNSurf_ExportSTEP.svg"
    menu = "Export STEP for milling"
    tooltip = (
        "Write the selected LN surfaces and offsets to one STEP file, each body named "
        "by its label."
    )

    def IsActive(self):
        return bool(_exportables())

    def Activated(self):
        objs = _exportables()
        from PySide import QtGui

        doc = FreeCAD.ActiveDocument
        start = (doc.FileName.rsplit(".", 1)[0] + ".step") if doc.FileName else ""
        path, _ = QtGui.QFileDialog.getSaveFileName(
            _main_window(), "Export STEP for milling", start, "STEP (*.step *.stp)"
        )
        if not path:
            return
        try:
            export.export_step(objs, path)
        except LNSurfError as exc:
            _report(exc)


def register() -> None:
    for cls in (InterpolateCommand, OffsetCommand, ThickenCommand, ExportStepCommand):
        FreeCADGui.addCommand(cls.name, cls())


register()
