"""GUI check of the LN Surfaces workbench: ``freecad gui_check.py`` under Xvfb.

Activates the workbench, checks its toolbar and menu, runs the commands through
FreeCADGui.runCommand on a document with the selection set by Selection.addSelection,
checks IsActive with and without selection, reads the report view, and saves a
screenshot of the 3D view to $LNSURF_SCREENSHOT.  JSON report to $LNSURF_RESULT.
"""

import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import common as C  # noqa: E402
import FreeCAD  # noqa: E402
import FreeCADGui as Gui  # noqa: E402

TMP = os.environ.get("LNSURF_TMP", "/tmp")
COMMANDS = ["LNSurf_Interpolate", "LNSurf_Offset", "LNSurf_Thicken", "LNSurf_ExportSTEP"]


def active(name: str) -> bool:
    Gui.updateGui()
    return bool(Gui.Command.get(name).isActive())


def states() -> dict:
    return {n: active(n) for n in COMMANDS}


def report_text() -> str:
    from PySide import QtGui

    mw = Gui.getMainWindow()
    for w in mw.findChildren(QtGui.QTextEdit):
        if w.objectName() == "Report view" or "Report" in (w.windowTitle() or ""):
            return w.toPlainText()
    edits = mw.findChildren(QtGui.QTextEdit)
    return "\n".join(e.toPlainText() for e in edits)


def select(*objs) -> None:
    Gui.Selection.clearSelection()
    for o in objs:
        Gui.Selection.addSelection(o.Document.Name, o.Name)
    Gui.updateGui()


def new_objects(doc, before):
    return [o for o in doc.Objects if o.Name not in before]


def check_step_import(R, path, labels):
    """Issue 13 item 9: FreeCAD's own STEP import (ImportGui, default preferences) merges
    the bodies of a file into one object; the workbench's importer, registered for
    File > Open / Import as "STEP with named bodies", gives one object per body with its
    name, also from a .stpZ."""
    import gzip
    import importlib
    import shutil

    import ImportGui

    modules = FreeCAD.getImportType("step")
    ours = [m for m in modules if m.startswith("freecad.lnsurf_workbench")]
    info = {"modules_for_step": modules, "modules_for_stpZ": FreeCAD.getImportType("stpZ")}
    plain = FreeCAD.newDocument("DefaultImport")
    ImportGui.insert(path, plain.Name)  # what File > Open does with the default module
    info["default_import"] = [o.Label for o in plain.Objects if o.TypeId == "Part::Feature"]
    FreeCAD.closeDocument(plain.Name)
    zpath = path + ".stpZ"
    with open(path, "rb") as src, gzip.open(zpath, "wb") as dst:
        shutil.copyfileobj(src, dst)
    for key, p in (("named_import", path), ("named_import_stpZ", zpath)):
        if not ours:
            break
        d = importlib.import_module(ours[0]).open(p)
        info[key] = [(o.Label, len(o.Shape.Faces), o.Shape.isValid()) for o in d.Objects
                     if o.TypeId == "Part::Feature"]
        FreeCAD.closeDocument(d.Name)
    R["step_import"] = info
    got = [lbl for lbl, _n, _v in info.get("named_import", [])]
    if not ours or got != labels or info.get("named_import_stpZ") != info.get("named_import"):
        R.fail(f"named STEP import: {info}")


def main(R):
    from PySide import QtGui

    R["freecad_version"] = ".".join(FreeCAD.Version()[:3])
    R.step("workbench")
    wbs = Gui.listWorkbenches()
    R["workbench_listed"] = "LNSurfWorkbench" in wbs
    R["commands_without_document"] = {}
    Gui.activateWorkbench("LNSurfWorkbench")
    Gui.updateGui()
    R["active_workbench"] = Gui.activeWorkbench().name()
    wb = Gui.getWorkbench("LNSurfWorkbench")
    items = wb.getToolbarItems()
    R["toolbar_items"] = items.get("LN Surfaces")
    if R.data["toolbar_items"] != COMMANDS:
        R.fail(f"toolbar holds {R.data['toolbar_items']}")
    mw = Gui.getMainWindow()
    bars = [b for b in mw.findChildren(QtGui.QToolBar) if b.windowTitle() == "LN Surfaces"]
    R["qt_toolbar_actions"] = [a.text() for a in bars[0].actions()] if bars else None
    R["qt_toolbar_visible"] = bool(bars and bars[0].isVisible())
    menus = [m for m in mw.menuBar().actions() if m.text().replace("&", "") == "LN Surfaces"]
    R["menu_actions"] = [a.text() for a in menus[0].menu().actions()] if menus else None
    if not bars or len(R.data["qt_toolbar_actions"]) != len(COMMANDS) or not menus:
        R.fail("Qt toolbar or menu missing")
    R["tooltips"] = {n: Gui.Command.get(n).getInfo().get("toolTip", "")[:60] for n in COMMANDS}
    R["icons_exist"] = {n: os.path.isfile(Gui.Command.get(n).getInfo().get("pixmap", ""))
                        for n in COMMANDS}
    for d in list(FreeCAD.listDocuments()):
        FreeCAD.closeDocument(d)
    R["commands_without_document"] = states()
    if any(R.data["commands_without_document"].values()):
        R.fail(f"commands active without document: {R.data['commands_without_document']}")

    R.step("document")
    from freecad.lnsurf_workbench import export, features

    doc = FreeCAD.newDocument("LNGui")
    Gui.updateGui()
    # the octant x <= 0 of the ellipsoid: the isometric view looks at its concave side
    v, f, n = C.ellipsoid_octant(10)
    v[:, 0] *= -1
    n[:, 0] *= -1
    obj_path = os.path.join(TMP, "octant_gui.obj")
    C.write_obj(obj_path, v, f[:, [0, 2, 1]], n)
    sv, sf = C.icosphere(1)
    sphere = C.mesh_feature(doc, 6 * sv, sf, name="SphereMesh")
    sphere.Placement.Base = FreeCAD.Vector(0, 0, -12)
    doc.recompute()
    Gui.Selection.clearSelection()
    R["no_selection"] = states()
    select(sphere)
    R["mesh_selected"] = states()

    R.step("interpolate")
    before = {o.Name for o in doc.Objects}
    Gui.runCommand("LNSurf_Interpolate")
    made = new_objects(doc, before)
    R["interpolate_made"] = [(o.Name, o.isValid(), len(o.Shape.Faces)) for o in made]
    if len(made) != 1 or not made[0].isValid() or not features.is_ln_surface(made[0]):
        R.fail(f"Interpolate from the selected mesh: {R.data['interpolate_made']}")
    from_sphere = made[0]
    R["sphere_mesh_hidden"] = not sphere.ViewObject.Visibility
    R["sphere_icon"] = from_sphere.ViewObject.Proxy.getIcon()
    # the file route (its dialog cannot be driven here): the function behind it
    base = features.makeLNSurface(source_file=obj_path, doc=doc, name="Octant")
    base.Label = "Octant surface"
    R["base"] = {"valid": base.isValid(), "faces": len(base.Shape.Faces),
                 "MaxG1Angle": base.MaxG1Angle, "InterpolationError": base.InterpolationError}

    R.step("offset")
    select(base)
    R["surface_selected"] = states()
    if not (R.data["surface_selected"]["LNSurf_Offset"]
            and R.data["surface_selected"]["LNSurf_ExportSTEP"]):
        R.fail("Offset/Export inactive with an LN surface selected")
    if R.data["no_selection"]["LNSurf_Offset"] or R.data["mesh_selected"]["LNSurf_Offset"]:
        R.fail("Offset active without an LN surface selected")
    if R.data["no_selection"]["LNSurf_ExportSTEP"]:
        R.fail("Export active without selection")
    before = {o.Name for o in doc.Objects}
    Gui.runCommand("LNSurf_Offset")
    made = new_objects(doc, before)
    R["offset_made"] = [(o.Name, o.isValid(), len(o.Shape.Faces), o.Distance.Value, o.Status)
                        for o in made]
    if len(made) != 1 or not features.is_ln_offset(made[0]) or made[0].Base != base:
        R.fail(f"Offset command: {R.data['offset_made']}")
    offset = made[0]
    offset.Label = "Octant offset 1mm"
    if not offset.isValid():
        R.fail(f"offset invalid: {offset.Status}")
    select(base, offset)
    R["base_and_offset_selected"] = states()
    path = os.path.join(TMP, "gui_export.step")
    export.export_step(Gui.Selection.getSelection(), path)
    R["export"] = {"bytes": os.path.getsize(path),
                   "names": [lbl for lbl in (base.Label, offset.Label)
                             if lbl in open(path, errors="replace").read()]}
    if len(R.data["export"]["names"]) != 2:
        R.fail(f"export names {R.data['export']}")
    check_step_import(R, path, [base.Label, offset.Label])
    FreeCAD.setActiveDocument(doc.Name)

    R.step("thicken")
    select(base)
    before = {o.Name for o in doc.Objects}
    view = Gui.ActiveDocument.ActiveView
    view.viewIsometric()
    view.fitAll()
    for _ in range(4):  # zoomed in: not framed any more
        view.zoomIn()
    Gui.updateGui()
    camera_before = view.getCamera()
    Gui.runCommand("LNSurf_Thicken")
    Gui.updateGui()
    # issue 13 item 10: the new (larger) feature is framed in the view
    R["thicken_view_fitted"] = view.getCamera() != camera_before
    made = new_objects(doc, before)
    R["thicken_made"] = [(o.Name, o.isValid(), o.Shape.ShapeType, len(o.Shape.Faces),
                          o.Thickness.Value, o.VolumeError, o.Status) for o in made]
    if (len(made) != 1 or not made[0].isValid() or made[0].Shape.ShapeType != "Solid"
            or made[0].VolumeError > 1e-9):
        R.fail(f"Thicken command: {R.data['thicken_made']}")
    thick = made[0]

    R.step("error")
    bad = os.path.join(TMP, "bad_gui.obj")
    with open(bad, "w") as fh:
        fh.write("v 0 0 0\nv 1 0 0\nf 1 2 3\n")
    broken = features.makeLNSurface(source_file=bad, doc=doc, name="Broken")
    R["error_feature"] = {"valid": broken.isValid(), "state": list(broken.State),
                          "status": broken.Status}
    Gui.updateGui()
    text = report_text()
    R["report_lines_with_broken"] = [ln for ln in text.splitlines() if "Broken" in ln]
    R["report_has_traceback"] = "Traceback" in text
    if broken.isValid() or len(R.data["report_lines_with_broken"]) != 1:
        R.fail(f"error feature / report: {R.data['error_feature']}")
    # issue 13 item 10: Offset and Thicken are greyed out on an invalid surface
    select(broken)
    R["broken_selected"] = states()
    doc.removeObject(broken.Name)

    R.step("screenshot")
    # only the octant and its offset in the picture (fitAll also counts hidden objects)
    doc.removeObject(from_sphere.Name)
    doc.removeObject(sphere.Name)
    Gui.Selection.clearSelection()
    mw.resize(1280, 1024)  # the saved image keeps the view's aspect: close to 1280 x 1024
    Gui.updateGui()
    view = Gui.ActiveDocument.ActiveView
    # the thickened part alone first (a picture for the README)
    base.ViewObject.Visibility = offset.ViewObject.Visibility = False
    thick.ViewObject.Visibility = True
    view.viewIsometric()
    view.fitAll()
    Gui.updateGui()
    thick_shot = os.environ.get("LNSURF_SCREENSHOT", os.path.join(TMP, "screenshot.png"))
    thick_shot = thick_shot[:-4] + "_thicken.png"
    view.saveImage(thick_shot, 1000, 800, "White")
    R["thicken_screenshot"] = thick_shot
    base.ViewObject.Visibility = offset.ViewObject.Visibility = True
    thick.ViewObject.Visibility = False
    Gui.updateGui()
    view.viewIsometric()
    Gui.updateGui()
    view.fitAll()
    Gui.updateGui()
    shot = os.environ.get("LNSURF_SCREENSHOT", os.path.join(TMP, "screenshot.png"))
    R["view_size"] = list(view.getSize()) if hasattr(view, "getSize") else None
    view.saveImage(shot, 1280, 1024, "White")
    R["screenshot"] = shot
    # the whole main window too (workbench toolbar, tree, 3D view), for the README
    Gui.updateGui()
    window_shot = shot[:-4] + "_window.png"
    from PySide import QtCore, QtGui  # FreeCAD's Qt wrapper

    pix = mw.grab()  # the OpenGL view grabs blank under Xvfb: paint its saved image in
    mdi = mw.findChild(QtGui.QMdiArea)
    if mdi is not None:
        area = mdi.viewport() if hasattr(mdi, "viewport") else mdi
        top_left = area.mapTo(mw, QtCore.QPoint(0, 0))
        inner = shot[:-4] + "_view.png"
        view.saveImage(inner, area.width(), area.height(), "White")
        painter = QtGui.QPainter(pix)
        painter.drawImage(top_left, QtGui.QImage(inner))
        painter.end()
    pix.save(window_shot)
    R["window_screenshot"] = window_shot if os.path.isfile(window_shot) else None
    if not os.path.isfile(shot) or os.path.getsize(shot) < 10000:
        R.fail("no screenshot")
    path = os.path.join(TMP, "gui.FCStd")
    doc.saveAs(path)
    names = (base.Name, offset.Name)
    FreeCAD.closeDocument(doc.Name)
    doc = FreeCAD.openDocument(path)
    Gui.updateGui()
    gdoc = Gui.getDocument(doc.Name)
    R["reopened"] = {
        n: {"icon": os.path.basename(gdoc.getObject(n).Proxy.getIcon()),
            "children": [c.Name for c in gdoc.getObject(n).claimChildren()],
            "faces": len(doc.getObject(n).Shape.Faces)} for n in names}
    for o in doc.Objects:
        o.touch()
    doc.recompute()
    R["reopened_valid"] = all(doc.getObject(n).isValid() for n in names)
    if not R.data["reopened_valid"]:
        R.fail("invalid after reopening in the GUI")
    text = report_text()
    R["report_has_traceback"] = R.data["report_has_traceback"] or "Traceback" in text
    with open(os.path.join(TMP, "report_view.txt"), "w") as fh:
        fh.write(text)
    if R.data["report_has_traceback"]:
        R.fail("Traceback in the report view")

    R.step("stpZ")  # lnsurf-cad's gzip STEP (name ending in .stpZ) through FreeCAD's stepZ
    import stepZ

    from lnsurf_cad import interpolate, read_mesh
    from lnsurf_cad.step_writer import write_step_native

    surface = interpolate(read_mesh(obj_path))
    zpath = os.path.join(TMP, "octant_lnsurf.stpZ")
    write_step_native([surface.to_shell_description("base")], zpath, digits=12)
    zdoc = FreeCAD.newDocument("StpZ")
    stepZ.insert(zpath, zdoc.Name)
    shapes = [o for o in zdoc.Objects if hasattr(o, "Shape") and not o.Shape.isNull()]
    R["stpz_import"] = {"gzip": open(zpath, "rb").read(2) == b"\x1f\x8b",
                        "faces": max((len(o.Shape.Faces) for o in shapes), default=0),
                        "expected_faces": surface.to_shell_description("base").n_faces,
                        "valid": all(o.Shape.isValid() for o in shapes),
                        "area": max((o.Shape.Area for o in shapes), default=0.0)}
    FreeCAD.closeDocument(zdoc.Name)


C.Results().run(main)
