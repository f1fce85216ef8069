"""Headless FreeCAD check of the LN Surfaces workbench: ``freecadcmd headless_check.py``.

Run by tests/test_freecad_workbench.py with HOME pointing to a temporary folder whose
FreeCAD Mod folder links the repository's ``workbench``.  Writes a JSON report to
$LNSURF_RESULT (and between LNSURF_RESULT_BEGIN/END on stdout); $LNSURF_TMP is the
scratch folder.
"""

import importlib.util
import os
import sys
import time
import zipfile

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, HERE)

import common as C  # noqa: E402
import FreeCAD  # noqa: E402
import numpy as np  # noqa: E402
import Part  # noqa: E402

TMP = os.environ.get("LNSURF_TMP", "/tmp")
OFFSET_AVAILABLE = importlib.util.find_spec("lnsurf_cad") is not None  # refined in main


def check_base(R, name, obj, v, size_tol=1e-9, g1_tol=1e-8):
    shape = obj.Shape
    info = {
        "valid_object": obj.isValid(),
        "state": list(obj.State),
        "shape_type": shape.ShapeType,
        "shape_valid": shape.isValid(),
        "faces": len(shape.Faces),
        "Faces": obj.Faces,
        "Elements": obj.Elements,
        "MaxG1Angle": obj.MaxG1Angle,
        "InterpolationError": obj.InterpolationError,
        "Status": obj.Status,
        "edge_uses": C.shared_edge_stats(shape),
    }
    t = time.time()
    info["interpolation_distToShape"] = C.interpolation_error(shape, v)
    info["g1_angle_shape"], info["g1_edges"] = C.g1_angle(shape)
    info["measure_seconds"] = time.time() - t
    R[name] = info
    check_figures(R, name, obj, ("MaxG1Angle", "InterpolationError"))
    if not (info["valid_object"] and info["shape_valid"]):
        R.fail(f"{name}: invalid ({info['state']})")
    if info["interpolation_distToShape"] > size_tol:
        R.fail(f"{name}: interpolation {info['interpolation_distToShape']:.3g} > {size_tol}")
    if g1_tol is not None and info["g1_angle_shape"] > g1_tol:
        R.fail(f"{name}: G1 angle {info['g1_angle_shape']:.3g} > {g1_tol}")
    if set(info["edge_uses"]) - {"1", "2"}:
        R.fail(f"{name}: edges used by other than 1 or 2 faces: {info['edge_uses']}")
    return info


def check_figures(R, name, obj, props):
    """Issue 13 item 10: measured figures are shown with their digits (the property
    editor shows a float with 2 decimals: 4e-14 rad read "0.00"): the float is hidden
    (scripts read it) and a read-only text shows it, e.g. "4.05e-14 rad"."""
    for p in props:
        value, text = getattr(obj, p), getattr(obj, p + "Text")
        shown = float(text.split()[0])
        if abs(shown - value) > 5e-3 * abs(value) or (value != 0 and shown == 0):
            R.fail(f"{name}: {p}Text {text!r} does not show {p} = {value!r}")
        if "Hidden" not in obj.getEditorMode(p) or "ReadOnly" not in obj.getEditorMode(p + "Text"):
            R.fail(f"{name}: editor modes {p} {obj.getEditorMode(p)}, "
                   f"{p}Text {obj.getEditorMode(p + 'Text')}")
    R.data.setdefault("figures_shown", {})[name] = {p: getattr(obj, p + "Text") for p in props}


def check_part_api(R, features, obj):
    """The faces read back from the BRep text equal Part.BSplineSurface built with
    buildFromPolesMultsKnots from the same description (poles bit for bit)."""
    from FreeCAD import Base

    desc = obj.Proxy.ln_surface(obj).to_shell_description(obj.Label)
    block = desc.blocks[0]
    L = block.layout
    worst_pole, worst_value = 0.0, 0.0
    rng = np.random.default_rng(1)
    faces = obj.Shape.Faces
    for f in range(0, block.n_faces, max(1, block.n_faces // 25)):
        s = Part.BSplineSurface()
        poles = [[Base.Vector(*p) for p in row] for row in block.poles[f].tolist()]
        s.buildFromPolesMultsKnots(poles, L.mults_u.tolist(), L.mults_v.tolist(),
                                   L.knots_u.tolist(), L.knots_v.tolist(), False, False,
                                   L.degree_u, L.degree_v)
        mine = faces[f].Surface
        a = np.array([[tuple(p) for p in row] for row in mine.getPoles()])
        worst_pole = max(worst_pole, float(np.abs(a - block.poles[f]).max()))
        for u, v in rng.random((5, 2)).tolist():
            worst_value = max(worst_value, (mine.value(u, v) - s.value(u, v)).Length)
    R["part_api_crosscheck"] = {"max_pole_difference": worst_pole,
                                "max_value_difference": worst_value}
    if worst_pole != 0.0 or worst_value > 1e-14:
        R.fail(f"poles differ from the description: {worst_pole}, {worst_value}")


def check_thicken(R, base):
    """Issue 11 item 3: the Thicken feature gives a valid FreeCAD solid with the exact
    volume (Steiner formula), exported to STEP as a solid; a thickness beyond a radius of
    curvature is refused in one line."""
    from freecad.lnsurf_workbench import export
    from freecad.lnsurf_workbench.thicken import makeLNThicken

    th = makeLNThicken(base, 0.5, name="Thick05")
    shape = th.Shape
    info = {"valid": th.isValid(), "shape_valid": shape.isValid(),
            "shape_type": shape.ShapeType, "faces": len(shape.Faces), "Faces": th.Faces,
            "Volume": th.Volume, "VolumeError": th.VolumeError, "Status": th.Status,
            "free_edges": C.shared_edge_stats(shape).get(1, 0)}
    path = os.path.join(TMP, "thick.step")
    export.export_step([base, th], path)
    back = Part.read(path)
    info["step_solids"] = len(back.Solids)
    info["step_volume_error"] = (abs(sum(s.Volume for s in back.Solids) - th.Volume)
                                 / th.Volume) if back.Solids else None
    bad = makeLNThicken(base, -20.0, name="ThickBad")
    info["bad_valid"] = bad.isValid()
    info["bad_status"] = bad.Status
    R["thicken"] = info
    R["thicken_label"] = th.Label
    check_figures(R, "thicken", th, ("VolumeError",))
    if not (info["valid"] and info["shape_valid"] and info["shape_type"] == "Solid"
            and th.VolumeError <= 1e-9 and info["free_edges"] == 0
            and info["step_solids"] == 1 and info["step_volume_error"] <= 1e-9):
        R.fail(f"thicken: {info}")
    if bad.isValid() or "self-intersects" not in bad.Status:
        R.fail(f"thicken beyond a radius: {info}")
    base.Document.removeObject(bad.Name)
    return th


def _box_obj(path, size=(2.0, 1.0, 0.5)):
    """A box with one normal per face corner (a CAD export): 12 convex creases."""
    a, b, c = size
    quads = [((0, 0, -1), [(0, 0, 0), (0, b, 0), (a, b, 0), (a, 0, 0)]),
             ((0, 0, 1), [(0, 0, c), (a, 0, c), (a, b, c), (0, b, c)]),
             ((0, -1, 0), [(0, 0, 0), (a, 0, 0), (a, 0, c), (0, 0, c)]),
             ((0, 1, 0), [(0, b, 0), (0, b, c), (a, b, c), (a, b, 0)]),
             ((-1, 0, 0), [(0, 0, 0), (0, 0, c), (0, b, c), (0, b, 0)]),
             ((1, 0, 0), [(a, 0, 0), (a, b, 0), (a, b, c), (a, 0, c)])]
    v, n = [], []
    for nrm, q in quads:
        for tri in ((q[0], q[1], q[2]), (q[0], q[2], q[3])):
            v += tri
            n += [nrm] * 3
    v, n = np.array(v, float), np.array(n, float)
    C.write_obj(path, v, np.arange(len(v)).reshape(-1, 3), n)


def check_crease_blends(R, features, export, doc):
    """An offset of a box: the gaps along its 12 convex creases are filled by rolling-ball
    blends and its 8 corners by sphere pieces, in the feature's Shape and in the STEP."""
    path = os.path.join(TMP, "box.obj")
    _box_obj(path)
    base = features.makeLNSurface(source_file=path, doc=doc, name="Box")
    off = features.makeLNOffset(base, 0.2, name="BoxOffset")
    shape = off.Shape
    info = {"valid": off.isValid(), "shape_valid": shape.isValid(), "shells": len(shape.Shells),
            "BlendFaces": off.BlendFaces, "BlendError": off.BlendError, "Status": off.Status}
    info["distance_error"], _ = C.offset_distance_error(shape, base.Shape, 0.2)
    step = os.path.join(TMP, "box_offset.step")
    export.export_step([off], step)
    with open(step) as fh:
        info["step_has_blends"] = f"{off.Label} crease blends" in fh.read()
    R["crease_blends"] = info
    if not (info["valid"] and info["shape_valid"] and info["BlendFaces"] == 20
            and info["BlendError"] <= 1e-9 and "rolling-ball blends on 12" in off.Status
            and info["distance_error"] <= 1e-9 and info["step_has_blends"]):
        R.fail(f"crease blends: {info}")
    off.CreaseBlends = False
    doc.recompute()
    # the offset alone: one shell per side of the box (open along its creases)
    if off.BlendFaces != 0 or len(off.Shape.Shells) != info["shells"] - 1:
        R.fail(f"CreaseBlends = False still blends: {len(off.Shape.Shells)} shells")
    for o in (off, base):
        doc.removeObject(o.Name)


def check_cylinder_offsets(R, features, export, doc):
    """A block with a through hole and a boss as OCCT tessellates it (written by the test
    runner, which has OCP: LNSURF_HOLED_OBJ): its cylinder triangles are exact LN
    elements and their offsets one rational (1, 8) face each, in the feature's Shape and
    in the STEP, at distance d from the base."""
    import Part

    path = os.environ.get("LNSURF_HOLED_OBJ")
    if not path:
        return
    base = features.makeLNSurface(source_file=path, doc=doc, name="HoledBlock")
    d = 0.05
    off = features.makeLNOffset(base, d, name="HoledBlockOffset")
    cyl = [f for f in off.Shape.Faces if isinstance(f.Surface, Part.BSplineSurface)
           and (f.Surface.UDegree, f.Surface.VDegree) == (1, 8)]
    info = {"valid": off.isValid(), "shape_valid": off.Shape.isValid(), "cylinder_faces": len(cyl),
            "Status": off.Status}
    info["distance_error"], info["distance_points"] = C.offset_distance_error(
        Part.Compound(cyl), base.Shape, d, faces=40)
    step = os.path.join(TMP, "holed_offset.step")
    export.export_step([off], step)
    back = Part.read(step)
    info["step_valid"] = back.isValid()
    info["step_cylinder_faces"] = sum(
        1 for f in back.Faces if isinstance(f.Surface, Part.BSplineSurface)
        and (f.Surface.UDegree, f.Surface.VDegree) == (1, 8))
    R["cylinder_offsets"] = info
    if not (info["valid"] and info["shape_valid"] and info["cylinder_faces"] >= 40
            and info["distance_error"] <= 1e-9 and info["step_valid"]
            and info["step_cylinder_faces"] == info["cylinder_faces"]):
        R.fail(f"cylinder offsets: {info}")
    for o in (off, base):
        doc.removeObject(o.Name)


def check_offsets(R, features, base, v):
    info = {"available": OFFSET_AVAILABLE}
    R["offset"] = info
    off = features.makeLNOffset(base, 0.5, name="Offset05")
    off2 = features.makeLNOffset(base, -0.25, name="OffsetM025")
    info["default_distance"] = features.DEFAULT_OFFSET
    if not OFFSET_AVAILABLE:
        info["state"] = list(off.State)
        info["status"] = off.Status
        info["shape_null"] = off.Shape.isNull()
        if off.isValid() or not off.Shape.isNull() or "offset" not in off.Status:
            R.fail("offset without lnsurf_cad.ln.offset should be invalid with a message")
        return [off, off2]
    size = C.shape_size(base.Shape)
    for o, d in ((off, 0.5), (off2, -0.25)):
        key = o.Name
        item = {"valid": o.isValid(), "shape_valid": o.Shape.isValid(),
                "shape_type": o.Shape.ShapeType,
                "faces": len(o.Shape.Faces), "Status": o.Status,
                "ForwardError": o.ForwardError, "SelfIntersections": o.SelfIntersections,
                "degenerated_edges": sum(e.Degenerated for e in o.Shape.Edges),
                "edge_uses": C.shared_edge_stats(o.Shape)}
        item["distance_error"], item["distance_points"] = C.offset_distance_error(
            o.Shape, base.Shape, d)
        if o is off:
            item["g1_angle_shape"], item["g1_edges"] = C.g1_angle(o.Shape, 2)
        info[key] = item
        check_figures(R, key, o, ("ForwardError",))
        if not (item["valid"] and item["shape_valid"]):
            R.fail(f"{key}: invalid")
        if item["distance_error"] > 1e-9:
            R.fail(f"{key}: offset distance error {item['distance_error']:.3g}")
        if item.get("g1_angle_shape", 0) > 1e-8:
            R.fail(f"{key}: offset G1 angle {item['g1_angle_shape']:.3g}")
    # issue 13 item 10: the Label follows the Distance until the user renames it
    info["labels"] = [off.Label, off2.Label]
    off2.Label = "My tool"
    off2.Distance = -0.3
    # change the distance and recompute: rebuilt exactly
    off.Distance = 0.75
    off.Document.recompute()
    info["labels_after"] = [off.Label, off2.Label]
    info["changed_distance_error"] = C.offset_distance_error(off.Shape, base.Shape, 0.75)[0]
    info["changed_valid"] = off.isValid() and off.Shape.isValid()
    if info["changed_distance_error"] > 1e-9 or not info["changed_valid"]:
        R.fail("offset after changing Distance is wrong")
    info["size"] = size
    return [off, off2]


def check_error(R, features, doc):
    bad = os.path.join(TMP, "bad.obj")
    with open(bad, "w") as fh:
        fh.write("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nvn 0 0 1\nvn 0 0 1\nf 1//1 2//2 9//3\n")
    FreeCAD.Console.PrintMessage("LNSURF_EXPECTED_ERROR_BEGIN\n")
    obj = features.makeLNSurface(source_file=bad, doc=doc, name="Bad")
    for _ in range(2):  # issue 13 item 10: a failed feature does not repeat its error
        obj.touch()
        doc.recompute()
    FreeCAD.Console.PrintMessage("LNSURF_EXPECTED_ERROR_END\n")
    R["error_case"] = {"state": list(obj.State), "valid": obj.isValid(),
                       "shape_null": obj.Shape.isNull(), "Status": obj.Status,
                       "status_string": obj.getStatusString()}
    if obj.isValid() or not obj.Shape.isNull() or "out of range" not in obj.Status:
        R.fail("bad mesh: feature should be invalid with an empty shape and the message")
    return obj


def check_linnor(R, features, doc, obj_path, v):
    """Method 'linnor' (where the core has it): a valid shell through the vertices (G1
    only up to the method's own measured defect); its offset fails with one message."""
    if "linnor" not in features.METHODS:
        R["linnor"] = {"available": False}
        return
    obj = features.makeLNSurface(source_file=obj_path, method="linnor", doc=doc,
                                 name="Linnor")
    info = {"available": True, "valid": obj.isValid(), "shape_valid": obj.Shape.isValid(),
            "faces": len(obj.Shape.Faces), "MaxG1Angle": obj.MaxG1Angle,
            "interpolation_distToShape": C.interpolation_error(obj.Shape, v),
            "g1_angle_shape": C.g1_angle(obj.Shape, 3)[0], "status": obj.Status}
    FreeCAD.Console.PrintMessage("LNSURF_EXPECTED_ERROR_BEGIN\n")
    off = features.makeLNOffset(obj, 1.0, doc=doc, name="LinnorOffset")
    FreeCAD.Console.PrintMessage("LNSURF_EXPECTED_ERROR_END\n")
    info["offset_state"] = list(off.State)
    info["offset_status"] = off.Status
    R["linnor"] = info
    if not (info["valid"] and info["shape_valid"]) or info["interpolation_distToShape"] > 1e-9:
        R.fail(f"linnor surface: {info}")
    if abs(info["g1_angle_shape"] - info["MaxG1Angle"]) > 0.5 * info["MaxG1Angle"] + 1e-9:
        R.fail(f"linnor: G1 on the shape {info['g1_angle_shape']} vs core {info['MaxG1Angle']}")
    if off.isValid() or "Method 'ln'" not in off.Status:
        R.fail(f"offset of a linnor surface should fail clearly: {off.Status}")
    doc.removeObject(off.Name)
    doc.removeObject(obj.Name)


def check_save_reopen(R, features, doc, names):
    path = os.path.join(TMP, "ln_test.FCStd")
    doc.saveAs(path)
    with zipfile.ZipFile(path) as z:
        xml = z.read("Document.xml").decode("utf-8", "replace")
    import re

    proxies = re.findall(r'<Python value="([^"]*)"', xml)
    R["proxy_state_lengths"] = sorted({len(p) for p in proxies})
    if not proxies or max(len(p) for p in proxies) > 200:
        R.fail(f"proxy states missing or too large: {R.data['proxy_state_lengths']}")
    faces_before = {n: len(doc.getObject(n).Shape.Faces) for n in names}
    FreeCAD.closeDocument(doc.Name)
    doc2 = FreeCAD.openDocument(path)
    info = {"faces_before": faces_before}
    info["faces_restored"] = {n: len(doc2.getObject(n).Shape.Faces) for n in names}
    info["proxies"] = {n: type(doc2.getObject(n).Proxy).__name__ for n in names}
    # an offset recomputed alone must rebuild its base's surface from the source
    offsets = [n for n in names if features.is_ln_offset(doc2.getObject(n))]
    for n in offsets:
        doc2.getObject(n).touch()
    doc2.recompute()
    info["offsets_alone_valid"] = {n: doc2.getObject(n).isValid() for n in offsets}
    for o in doc2.Objects:
        o.touch()
    doc2.recompute()
    info["valid_after_recompute"] = {n: doc2.getObject(n).isValid() for n in names}
    info["faces_after_recompute"] = {n: len(doc2.getObject(n).Shape.Faces) for n in names}
    R["save_reopen"] = info
    if info["faces_restored"] != faces_before or info["faces_after_recompute"] != faces_before:
        R.fail("faces differ after save/reopen/recompute")
    if OFFSET_AVAILABLE and not all(info["offsets_alone_valid"].values()):
        R.fail("offset recomputed alone after reopening failed")
    if not all(v for k, v in info["valid_after_recompute"].items()
               if OFFSET_AVAILABLE or not k.startswith("Offset")):
        R.fail(f"invalid after reopen+recompute: {info['valid_after_recompute']}")
    return doc2


def check_export(R, export, objs):
    import Import

    path = os.path.join(TMP, "milling.step")
    export.export_step(objs, path)
    text = open(path, encoding="utf-8", errors="replace").read()
    shape = Part.read(path)
    info = {"size_bytes": os.path.getsize(path),
            "names_in_file": {o.Label: (f"'{o.Label}'" in text) for o in objs},
            "faces_written": sum(len(o.Shape.Faces) for o in objs),
            "faces_read": len(shape.Faces), "read_valid": shape.isValid()}
    d = FreeCAD.newDocument("StepBack")
    # FreeCAD 0.20.2 (Debian) segfaults in Import.insert headless with the default
    # merge=True, even for two boxes; merge=False works
    Import.insert(path, d.Name, merge=False, useLinkGroup=False)
    parts = [o for o in d.Objects if o.TypeId == "Part::Feature" and len(o.Shape.Faces)]
    info["inserted"] = {o.Label: len(o.Shape.Faces) for o in parts}
    info["inserted_valid"] = all(o.Shape.isValid() for o in parts)
    FreeCAD.closeDocument(d.Name)
    # failures leave nothing behind
    missing = os.path.join(TMP, "no_such_dir", "x.step")
    try:
        export.export_step(objs, missing)
        info["missing_dir"] = "no error"
    except Exception as exc:  # noqa: BLE001
        info["missing_dir"] = f"{type(exc).__name__}: {exc}"
    leftovers = [f for f in os.listdir(TMP) if f.startswith(".lnsurf-")]
    info["leftover_temp_files"] = leftovers
    R["export"] = info
    if info["faces_read"] != info["faces_written"] or not info["read_valid"]:
        R.fail("STEP read back: face count or validity")
    if not all(info["names_in_file"].values()):
        R.fail(f"STEP names missing: {info['names_in_file']}")
    if sorted(info["inserted"].values()) != sorted(len(o.Shape.Faces) for o in objs):
        R.fail(f"Import.insert bodies {info['inserted']}")
    if "InputError" not in info["missing_dir"] or leftovers:
        R.fail("export to a missing folder must fail cleanly")


def cone_description():
    """Four rational quarter-cone faces (apex = degenerate edges): exercises weights,
    rational edges and degenerate edges like the offsets will."""
    from lnsurf_cad.faces import BSplineLayout, FaceBlock, ShellDescription

    R0, H = 2.0, 3.0
    w = np.sqrt(0.5)
    corners = [(R0, 0), (0, R0), (-R0, 0), (0, -R0)]
    vertices = [(x, y, 0.0) for x, y in corners] + [(0.0, 0.0, H)]
    apex = 4
    edge_vertices, edge_poles, edge_weights, degenerate = [], [], [], []

    def add_edge(a, b, poles, weights, deg=False):
        edge_vertices.append((a, b))
        edge_poles.append(poles)
        edge_weights.append(weights)
        degenerate.append(deg)
        return len(edge_vertices) - 1

    arcs, sides, apexes = [], [], []
    for q in range(4):
        (x0, y0), (x1, y1) = corners[q], corners[(q + 1) % 4]
        mid = (x0 + x1, y0 + y1, 0.0)
        arcs.append(add_edge(q, (q + 1) % 4, [(x0, y0, 0.0), mid, (x1, y1, 0.0)], [1, w, 1]))
    for q in range(4):
        x0, y0 = corners[q]
        p0, p1 = (x0, y0, 0.0), (0.0, 0.0, H)
        sides.append(add_edge(q, apex, [p0, tuple((np.add(p0, p1) / 2).tolist()), p1],
                              [1, 1, 1]))
    for _q in range(4):
        apexes.append(add_edge(apex, apex, [(0.0, 0.0, H)] * 3, [1, 1, 1], deg=True))
    poles, weights, loop_edges, loop_forward, pcurves = [], [], [], [], []
    for q in range(4):
        (x0, y0), (x1, y1) = corners[q], corners[(q + 1) % 4]
        arc = [(x0, y0, 0.0), (x0 + x1, y0 + y1, 0.0), (x1, y1, 0.0)]
        poles.append([[p, (0.0, 0.0, H)] for p in arc])  # u: arc (3), v: base -> apex (2)
        weights.append([[1, 1], [w, w], [1, 1]])
        # loop (u, v): (0,0) -arc-> (1,0) -side q+1-> (1,1) -apex-> (0,1) -side q-> (0,0)
        loop_edges.append([arcs[q], sides[(q + 1) % 4], apexes[q], sides[q]])
        loop_forward.append([True, True, True, False])
        pcurves.append([[(0, 0), (1, 0)], [(1, 0), (1, 1)], [(1, 1), (0, 1)],
                        [(0, 0), (0, 1)]])
    layout = BSplineLayout(2, 1, np.array([0.0, 1.0]), np.array([3, 3]),
                           np.array([0.0, 1.0]), np.array([2, 2]))
    block = FaceBlock(layout, np.array(poles, float), np.array(weights, float),
                      np.array(loop_edges), np.array(loop_forward), np.array(pcurves, float),
                      np.arange(4))
    return ShellDescription("cone", np.array(vertices, float), np.array(edge_vertices),
                            np.array(edge_poles, float), np.array(edge_weights, float),
                            (block,), boundary_edges=np.array(arcs),
                            edge_degenerate=np.array(degenerate))


def closed_ellipsoid(n=4):
    """The octant mesh mirrored into all 8 octants (exact zeros on the planes merge)."""
    v, f, nrm = C.ellipsoid_octant(n)
    verts, normals, faces, index = [], [], [], {}
    for sx in (1, -1):
        for sy in (1, -1):
            for sz in (1, -1):
                s = np.array([sx, sy, sz], float)
                local = []
                for p, q in zip(v * s, nrm * s, strict=True):
                    key = tuple(p.tolist())
                    if key not in index:
                        index[key] = len(verts)
                        verts.append(p)
                        normals.append(q)
                    local.append(index[key])
                local = np.array(local)
                tri = local[f]
                if sx * sy * sz < 0:
                    tri = tri[:, [0, 2, 1]]
                faces.extend(tri.tolist())
    return np.array(verts), np.array(faces), np.array(normals)


def check_synthetic(R, part_builder):
    import lnsurf_cad

    desc = cone_description()
    shell = part_builder.shell_from_description(desc)
    worst = 0.0
    for face in shell.Faces:
        for u, v in ((0.3, 0.2), (0.7, 0.6), (0.5, 0.9)):
            p = face.Surface.value(u, v)
            r = np.hypot(p.x, p.y)
            worst = max(worst, abs(r - 2.0 * (1 - p.z / 3.0)))
    R["cone"] = {"valid": shell.isValid(), "faces": len(shell.Faces),
                 "degenerated_edges": sum(e.Degenerated for e in shell.Edges),
                 "edge_uses": C.shared_edge_stats(shell), "radius_error": worst,
                 "area": shell.Area, "area_exact": float(np.pi * 2.0 * np.hypot(2.0, 3.0))}
    area_error = abs(shell.Area - R.data["cone"]["area_exact"])
    if not shell.isValid() or worst > 1e-12 or area_error > 1e-6:
        R.fail(f"cone (rational, degenerate edges) wrong: {R.data['cone']}")
    v, f, n = closed_ellipsoid(4)
    surf = lnsurf_cad.interpolate(lnsurf_cad.Mesh.from_arrays(v, f, n))
    d = surf.to_shell_description("closed")
    solid = part_builder.shape_from_description(d)
    vol = 4 / 3 * np.pi * np.prod(C.AXES)
    R["closed"] = {"type": solid.ShapeType, "valid": solid.isValid(), "faces": len(solid.Faces),
                   "volume": solid.Volume, "ellipsoid_volume": vol,
                   "g1_angle_shape": C.g1_angle(solid, 3)[0]}
    if solid.ShapeType != "Solid" or not solid.isValid() or abs(solid.Volume - vol) > 0.01 * vol:
        R.fail(f"closed mesh: solid wrong {R.data['closed']}")
    # issue 11: the thick solid of a closed surface is hollow (two shells)
    from lnsurf_cad.ln.thicken import steiner_volume

    hollow = part_builder.shape_from_description(surf.thicken(0.3))
    exact = steiner_volume(surf, 0.3)
    R["hollow"] = {"type": hollow.ShapeType, "valid": hollow.isValid(),
                   "shells": len(hollow.Shells), "volume": hollow.Volume, "steiner": exact}
    if (hollow.ShapeType != "Solid" or not hollow.isValid() or len(hollow.Shells) != 2
            or abs(hollow.Volume - exact) > 1e-9 * exact):
        R.fail(f"hollow thick solid wrong {R.data['hollow']}")


def check_placement(R, features, doc):
    sv, sf = C.icosphere(1)
    m = C.mesh_feature(doc, 10 * sv, sf, name="MovedMesh")
    local = C.mesh_points(m)
    pl = FreeCAD.Placement(FreeCAD.Vector(30, 0, 0), FreeCAD.Rotation(FreeCAD.Vector(0, 0, 1), 30))
    m.Placement = pl
    s = features.makeLNSurface(mesh=m, doc=doc, name="FromMovedMesh")
    moved = np.array([tuple(pl.multVec(FreeCAD.Vector(*p))) for p in local.tolist()])
    err = C.interpolation_error(s.Shape, moved)
    R["placement"] = {"interpolation_moved": err, "valid": s.isValid()}
    if err > 1e-9 or not s.isValid():
        R.fail(f"mesh placement not applied: {R.data['placement']}")
    doc.removeObject(s.Name)
    doc.removeObject(m.Name)


def check_performance(R, part_builder):
    import lnsurf_cad

    v, f, n = C.ellipsoid_octant(41)
    t = time.time()
    surf = lnsurf_cad.interpolate(lnsurf_cad.Mesh.from_arrays(v, f, n))
    t_interp = time.time() - t
    d = surf.to_shell_description("big")
    t = time.time()
    shell = part_builder.shell_from_description(d)
    t_build = time.time() - t
    t = time.time()
    ok = shell.isValid()
    t_check = time.time() - t
    R["performance"] = {"faces": d.n_faces, "interpolate_s": t_interp, "build_s": t_build,
                        "isValid_s": t_check, "valid": ok}
    if not ok or t_build > 10:
        R.fail(f"5000-face build: {R.data['performance']}")


def main(R):
    global OFFSET_AVAILABLE
    import freecad.lnsurf_workbench as wb

    R["freecad_version"] = ".".join(FreeCAD.Version()[:3])
    R["user_app_data"] = FreeCAD.getUserAppDataDir()
    R["workbench_file"] = os.path.realpath(wb.__file__)
    import lnsurf_cad

    R["lnsurf_cad_file"] = os.path.realpath(lnsurf_cad.__file__)
    OFFSET_AVAILABLE = importlib.util.find_spec("lnsurf_cad.ln.offset") is not None
    from freecad.lnsurf_workbench import export, features, part_builder

    v, f, n = C.ellipsoid_octant(10)
    obj_path = os.path.join(TMP, "octant.obj")
    C.write_obj(obj_path, v, f, n)
    doc = FreeCAD.newDocument("LNTest")
    mesh = C.mesh_feature(doc, v, f)
    doc.recompute()
    R.step("from_file")
    from_file = features.makeLNSurface(source_file=obj_path, doc=doc, name="FromFile")
    R.step("check_base")
    check_base(R, "from_file", from_file, v)
    # the same mesh as a Mesh object (single-precision points, no normals): the normals are
    # estimated (and chosen for the edge curves); any element that is not regular as an LN
    # element becomes a G1 fallback element, so the surface is valid and G1
    R.step("from_mesh")
    from_mesh = features.makeLNSurface(mesh=mesh, doc=doc, name="FromMesh")
    R["mesh_case"] = {"state": list(from_mesh.State), "Status": from_mesh.Status,
                      "shape_null": from_mesh.Shape.isNull()}
    if (not from_mesh.isValid() or from_mesh.Shape.isNull() or "(AllowFolds)" in from_mesh.Status
            or "normals estimated" not in from_mesh.Status):
        R.fail(f"Mesh object: expected a valid, regular surface, got {R.data['mesh_case']}")
    R.step("check_base")
    check_base(R, "from_mesh", from_mesh, C.mesh_points(mesh))
    if from_file.NormalsSource != "File" or from_mesh.NormalsSource != "Estimated":
        R.fail("NormalsSource defaults")
    sv, sf = C.icosphere(1)
    sphere = C.mesh_feature(doc, 10 * sv, sf, name="SphereMesh")
    R.step("from_sphere")
    from_sphere = features.makeLNSurface(mesh=sphere, doc=doc, name="FromSphereMesh")
    R.step("check_base")
    check_base(R, "from_sphere_mesh", from_sphere, C.mesh_points(sphere))
    # a real mesh made by others (samples/real/fuze.obj, see its SOURCES.md) imported as
    # a Mesh object: single precision, no normals, creases -- a valid surface through its
    # points, G1 across its smooth edges (the library's figure; creases are C0)
    R.step("from_real_mesh")
    import Mesh

    real = doc.addObject("Mesh::Feature", "FuzeMesh")
    real.Mesh = Mesh.Mesh(os.path.join(REPO, "samples", "real", "fuze.obj"))
    doc.recompute()
    from_real = features.makeLNSurface(mesh=real, doc=doc, name="FromFuzeMesh")
    shape = from_real.Shape
    pts = C.mesh_points(real)
    corners = np.array([(p.X, p.Y, p.Z) for p in shape.Vertexes])
    # every mesh point is a vertex of the shell (distToShape on 3,000 faces is too slow),
    # but for the points inside a planar region (one trimmed plane face): those few are
    # measured on the shape
    size = C.shape_size(shape)
    gaps = np.array([np.linalg.norm(corners - p, axis=1).min() for p in pts]) / size
    for i in np.nonzero(gaps > 1e-9)[0][:50]:
        gaps[i] = shape.distToShape(Part.Vertex(*map(float, pts[i])))[0] / size
    gap = float(gaps.max())
    info = {"valid_object": from_real.isValid(), "shape_valid": shape.isValid(),
            "faces": len(shape.Faces), "MaxG1Angle": from_real.MaxG1Angle,
            "InterpolationError": from_real.InterpolationError, "Status": from_real.Status,
            "edge_uses": C.shared_edge_stats(shape), "vertex_gap": float(gap)}
    R["from_real_mesh"] = info
    if not (info["valid_object"] and info["shape_valid"] and gap <= 1e-9
            and info["MaxG1Angle"] <= 1e-8 and "fallback" in from_real.Status):
        R.fail(f"real Mesh object: {info}")
    # issue 13 item 3: a real fold (74 triangles of a tessellated turbine's degenerate
    # blend, given normals) built with AllowFolds: the Status must say NOT REGULAR, never "ok"
    R.step("folded_status")
    folded = features.makeLNSurface(
        source_file=os.path.join(REPO, "samples", "real", "turbine_blend_crop.obj"),
        allow_folds=True, doc=doc, name="FoldedCrop")
    R["folded_case"] = {"Status": folded.Status, "shape_null": folded.Shape.isNull()}
    if (folded.Shape.isNull() or not folded.Status.startswith("NOT REGULAR: 1 elements")
            or folded.Status.startswith("ok")):
        R.fail(f"AllowFolds surface with a folded element: {R.data['folded_case']}")
    doc.removeObject(folded.Name)
    mp = C.mesh_points(sphere)
    R["mesh_point_rounding"] = float(max(np.abs(mp - p).sum(axis=1).min() for p in 10 * sv))
    R.step("check_part_api")
    check_part_api(R, features, from_file)
    R.step("check_placement")
    check_placement(R, features, doc)
    R.step("check_offsets")
    offsets = check_offsets(R, features, from_file, v)
    if OFFSET_AVAILABLE:
        R.step("check_crease_blends")
        check_crease_blends(R, features, export, doc)
        R.step("check_cylinder_offsets")
        check_cylinder_offsets(R, features, export, doc)
    R.step("check_thicken")
    thick = check_thicken(R, from_file)
    R.step("check_linnor")
    check_linnor(R, features, doc, obj_path, v)
    R.step("check_error")
    check_error(R, features, doc)
    names = [from_file.Name, from_mesh.Name, from_sphere.Name, thick.Name] + [
        o.Name for o in offsets]
    export_names = [from_file.Name] + ([o.Name for o in offsets] if OFFSET_AVAILABLE
                                       else [from_sphere.Name])
    R.step("check_save_reopen")
    doc2 = check_save_reopen(R, features, doc, names)
    objs = [doc2.getObject(n) for n in export_names]
    R.step("check_export")
    check_export(R, export, objs)
    R.step("check_synthetic")
    check_synthetic(R, part_builder)
    R.step("check_performance")
    check_performance(R, part_builder)


C.Results().run(main)
