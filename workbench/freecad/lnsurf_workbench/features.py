"""Parametric FreeCAD features: the LN surface of a mesh, and its exact offsets.

Both are ``Part::FeaturePython`` objects whose ``Shape`` is built by
:mod:`.part_builder` from the core's :class:`~lnsurf_cad.faces.ShellDescription`; all
geometry comes from ``lnsurf_cad`` (no geometry code here).  Usable headless:
``FreeCADGui`` is only touched when ``FreeCAD.GuiUp``.

* :func:`makeLNSurface` — source: a ``Mesh::Feature`` (``SourceMesh``; FreeCAD meshes have
  no vertex normals, so they are estimated) or an OBJ/PLY/STL file (``SourceFile``, read
  by :func:`lnsurf_cad.read_mesh`, with the file's normals).  ``NormalsSource`` says
  which: ``File`` (normals of ``SourceFile``) or ``Estimated`` (from the faces of
  ``SourceMesh``, or of ``SourceFile`` when no mesh is linked).
* :func:`makeLNOffset` — the exact (rational) offset of an LN surface feature at
  ``Distance`` (mm, positive along the normals).

Errors of the library (:class:`lnsurf_cad.LNSurfError`: bad mesh, folded elements, …)
are printed as one line to the report view, the shape is cleared and the feature is
marked invalid (see :func:`_fail`).

The proxies serialise to a small dict (``dumps``/``loads`` for FreeCAD ≥ 0.21,
``__getstate__``/``__setstate__`` for 0.20), never to arrays; the LN surface is kept in
memory only and rebuilt from the source when an offset needs it after reopening.
"""

from __future__ import annotations

import ctypes
import importlib.util
import os

import FreeCAD
import numpy as np
import Part

import lnsurf_cad
from lnsurf_cad.checks import measure_ln
from lnsurf_cad.errors import LNSurfError
from lnsurf_cad.ln.surface import BAD_STATUS

from . import icon, part_builder

__all__ = [
    "LNOffset",
    "LNSurface",
    "is_ln_offset",
    "is_ln_surface",
    "makeLNOffset",
    "makeLNSurface",
]

NORMALS_FILE = "File"
NORMALS_ESTIMATED = "Estimated"
NORMALS_SOURCES = [NORMALS_FILE, NORMALS_ESTIMATED]
#: ln: Jüttler–Sampoli LN (quartic, exact rational offsets); linnor: Peters' LINNOR
#: (cubic/bicubic, quads natively, no exact offsets) where the core has it
METHODS = ["ln", "linnor"] if importlib.util.find_spec("lnsurf_cad.linnor") else ["ln"]
DEFAULT_OFFSET = 1.0  # mm
_STATE_VERSION = 1
#: Prop_ReadOnly | Prop_Output: shown greyed, setting them does not touch the feature
_MEASURED = 1 | 8


# --------------------------------------------------------------------------- errors


class FeatureError(RuntimeError):
    """Raised from ``execute`` when the feature cannot be built (fallback path)."""


def _raise_reported(message: str) -> None:
    """Make FreeCAD mark the feature invalid without printing a Python traceback.

    Any exception leaving a proxy's ``execute`` marks the feature invalid, but FreeCAD
    0.20 prints it with its traceback (``PyException::ReportException``).  FreeCAD's
    own exceptions travel as a dict (keys ``swhat``, ``breported``…); one flagged
    ``breported`` is not printed again, and its ``swhat`` becomes the object's error
    text.  Such a dict-valued exception cannot be raised with ``raise`` (which builds an
    exception instance), so it is set with ``PyErr_SetObject``.  The message itself was
    printed (one line) by :func:`_fail`.

    Must be called outside ``except`` blocks: while an exception is being handled,
    Python normalises the new one (to chain it), which turns the dict into an instance.
    """
    exc_type = getattr(FreeCAD.Base, "FreeCADError", None)
    try:  # a private prototype: ctypes.pythonapi's own entry stays untouched
        prototype = ctypes.PYFUNCTYPE(None, ctypes.py_object, ctypes.py_object)
        set_object = prototype(("PyErr_SetObject", ctypes.pythonapi))
    except (AttributeError, OSError, TypeError):
        set_object = None
    if exc_type is not None and set_object is not None:
        # ctypes sees the error indicator set and raises it as is
        set_object(exc_type, {"swhat": message, "sErrMsg": message, "breported": True})
    raise FeatureError(message)


def _fail(obj, message: str) -> None:
    """Report ``message`` (one line), clear the shape, mark ``obj`` invalid; raises."""
    message = " ".join(str(message).split())
    # the core's hint names the command-line option; here it is a property
    for flag in ("pass --allow-folds to write them flagged",
                 "pass --allow-folds to write it flagged"):
        message = message.replace(flag, "set AllowFolds to build it anyway")
    message = message.replace(" (details: --debug)", "")
    proxy = getattr(obj, "Proxy", None)
    if getattr(proxy, "_reported", None) != message:  # once, not at every later recompute
        FreeCAD.Console.PrintError(f"{obj.Label}: {message}\n")
        if proxy is not None:
            proxy._reported = message
    obj.Shape = Part.Shape()
    if "Status" in obj.PropertiesList:
        obj.Status = f"error: {message}"
    _raise_reported(message)


# --------------------------------------------------------------------------- helpers


def _add(obj, kind: str, name: str, group: str, doc: str, attr: int = 0) -> bool:
    """Add a property unless present (documents of older versions get new ones)."""
    if name in obj.PropertiesList:
        return False
    obj.addProperty(kind, name, group, doc, attr)
    return True


def _add_measured(obj, name: str, doc: str) -> None:
    """A measured figure as two properties: ``name`` (float, for scripts; hidden in the
    property editor, which shows floats with the user's 2 decimals, so 4e-14 reads
    "0.00") and ``name + "Text"`` (read-only string with 3 significant digits and the
    unit, what the user sees)."""
    _add(obj, "App::PropertyFloat", name, "Measured", doc + f" (shown as {name}Text)",
         _MEASURED)
    _add(obj, "App::PropertyString", name + "Text", "Measured", doc, _MEASURED)
    obj.setEditorMode(name, 2)
    obj.setEditorMode(name + "Text", 1)


def figure_text(value: float, unit: str = "") -> str:
    """A measured figure as the property editor shows it: ``"4.05e-14 rad"``."""
    value = float(value)
    text = "0" if value == 0 else (f"{value:.3g}" if 1e-3 <= abs(value) < 1e6
                                   else f"{value:.2e}")
    return f"{text} {unit}".strip()


def set_measured(obj, name: str, value: float, unit: str = "") -> None:
    """Set a figure made by :func:`_add_measured` (float and text)."""
    setattr(obj, name, float(value))
    setattr(obj, name + "Text", figure_text(value, unit))


def _succeeded(obj) -> None:
    """A feature built: its next error is reported again (see :func:`_fail`)."""
    if getattr(obj, "Proxy", None) is not None:
        obj.Proxy._reported = None


def follow_label(obj, word: str, value: float) -> None:
    """Label ``"<word> <value> mm"`` while the user has not renamed the feature (its
    Label is its Name or such an automatic label), so that e.g. an offset's Label, and its
    body name in STEP, follow its Distance."""
    import re

    if obj.Label == obj.Name or re.fullmatch(rf"{word} -?[0-9.e+-]+ mm", obj.Label):
        text = f"{word} {value:g} mm"
        if obj.Label != text:
            obj.Label = text


def _set_read_only(obj, names) -> None:
    for n in names:
        if n in obj.PropertiesList:
            obj.setEditorMode(n, 1)


def is_ln_surface(obj) -> bool:
    return isinstance(getattr(obj, "Proxy", None), LNSurface)


def is_ln_offset(obj) -> bool:
    return isinstance(getattr(obj, "Proxy", None), LNOffset)


def _resolve(path: str, obj) -> str:
    path = os.path.expanduser(str(path))
    if not os.path.isabs(path):
        folder = os.path.dirname(obj.Document.FileName or "")
        if folder:
            path = os.path.join(folder, path)
    return path


def mesh_from_feature(mesh_obj):
    """:class:`lnsurf_cad.Mesh` (normals estimated) of a ``Mesh::Feature`` (placement
    applied: ``Mesh.Topology`` gives global coordinates)."""
    points, facets = mesh_obj.Mesh.Topology
    if not facets:
        raise lnsurf_cad.InputError(f"mesh {mesh_obj.Label} has no faces")
    v = np.array([(p.x, p.y, p.z) for p in points], dtype=float)
    f = np.array(facets, dtype=np.int64)
    return lnsurf_cad.Mesh.from_arrays(v, f, source=mesh_obj.Label)


def read_mesh_file(path: str, validate: bool = True):
    """:func:`lnsurf_cad.read_mesh`; STL through FreeCAD's own reader when trimesh (which
    lnsurf_cad uses for STL) is not installed in FreeCAD's Python.  STL has no vertex
    normals: they are estimated either way."""
    if (
        path.lower().endswith(".stl")
        and os.path.isfile(path)
        and importlib.util.find_spec("trimesh") is None
    ):
        import Mesh

        feature = Mesh.Mesh(path)
        points, facets = feature.Topology
        v = np.array([(p.x, p.y, p.z) for p in points], dtype=float).reshape(-1, 3)
        m = lnsurf_cad.Mesh.from_arrays(v, np.array(facets, dtype=np.int64).reshape(-1, 3),
                                        source=path)
        return lnsurf_cad.validate_mesh(m) if validate else m
    return lnsurf_cad.read_mesh(path, validate=validate)


def _measure(surface, method: str):
    """Measured exactness of the core's surface (interpolation_error, g1_angle, …)."""
    if method == "linnor":
        from lnsurf_cad.linnor.checks import measure_linnor

        return measure_linnor(surface)
    return measure_ln(surface)


def _elements(surface) -> int:
    if hasattr(surface, "n_elements"):
        return int(surface.n_elements)
    return int(getattr(surface, "n_quads", 0)) + int(getattr(surface, "n_triangles", 0))


class _StateMixin:
    """Small, JSON-friendly proxy state for every FreeCAD version."""

    TYPE = ""

    def dumps(self):
        return {"type": self.TYPE, "version": _STATE_VERSION}

    def loads(self, state):
        self._surface = None
        self._family = None
        return None

    # FreeCAD 0.20 (and Python 3.11 gives every object a default __getstate__, which
    # would try to serialise the cached surface): always the small dict
    def __getstate__(self):
        return self.dumps()

    def __setstate__(self, state):
        return self.loads(state)


# --------------------------------------------------------------------------- LN surface


class LNSurface(_StateMixin):
    """Proxy of the LN surface feature (``Part::FeaturePython``)."""

    TYPE = "LNSurf::Surface"
    MEASURED = ("Faces", "Elements", "Status")

    def __init__(self, obj):
        obj.Proxy = self
        self._surface = None
        self._add_properties(obj)

    def _add_properties(self, obj) -> None:
        _add(obj, "App::PropertyLink", "SourceMesh", "Source",
             "Mesh object (Mesh::Feature) to interpolate; its normals are estimated")
        _add(obj, "App::PropertyFile", "SourceFile", "Source",
             "OBJ/PLY/STL mesh file; OBJ and PLY may carry one normal per vertex")
        if _add(obj, "App::PropertyEnumeration", "NormalsSource", "Source",
                "File: vertex normals of SourceFile; Estimated: estimated from the faces "
                "(of SourceMesh, or of SourceFile when no mesh is linked)"):
            obj.NormalsSource = NORMALS_SOURCES
            obj.NormalsSource = NORMALS_ESTIMATED
        if _add(obj, "App::PropertyEnumeration", "Method", "Surface",
                "Construction: ln = Jüttler–Sampoli LN macro elements (quartic, exact "
                "rational offsets); linnor = Peters' LINNOR (cubic/bicubic, no exact "
                "offsets)"):
            obj.Method = METHODS
            obj.Method = "ln"
        _add(obj, "App::PropertyBool", "AllowFolds", "Surface",
             "build the surface even where elements stay folded (counted in Status) "
             "instead of failing")
        _add(obj, "App::PropertyInteger", "Faces", "Measured",
             "B-rep faces of the shell (ln: 3 per mesh triangle)", _MEASURED)
        _add(obj, "App::PropertyInteger", "Elements", "Measured",
             "mesh elements (ln: triangles = macro elements; linnor: quads and triangles)",
             _MEASURED)
        _add_measured(obj, "MaxG1Angle", "largest normal angle across shared edges "
                      "(radians), measured on the surface's Bézier data")
        _add_measured(obj, "InterpolationError", "largest distance surface-vertex / "
                      "bounding-box diagonal")
        _add(obj, "App::PropertyString", "Status", "Measured",
             "notes of the construction, or the error", _MEASURED)
        _set_read_only(obj, self.MEASURED)

    def onDocumentRestored(self, obj):
        self._surface = None
        self._family = None
        self._add_properties(obj)

    def onChanged(self, obj, prop):
        if prop in ("SourceMesh", "SourceFile", "NormalsSource", "Method", "AllowFolds"):
            self._surface = None
            self._family = None

    # -- building

    def _mesh(self, obj):
        src = obj.NormalsSource
        path = _resolve(obj.SourceFile, obj) if obj.SourceFile else ""
        if src == NORMALS_FILE:
            if not path:
                raise lnsurf_cad.InputError(
                    "NormalsSource is 'File' but no SourceFile is set"
                )
            return read_mesh_file(path)
        if obj.SourceMesh is not None:
            if not obj.SourceMesh.isDerivedFrom("Mesh::Feature"):
                raise lnsurf_cad.InputError(f"{obj.SourceMesh.Label} is not a mesh object")
            return mesh_from_feature(obj.SourceMesh)
        if path:
            m = read_mesh_file(path, validate=False)
            return lnsurf_cad.Mesh.from_arrays(m.vertices, m.faces, source=m.source)
        raise lnsurf_cad.InputError("no source: set SourceMesh or SourceFile")

    def build_surface(self, obj):
        """The :class:`~lnsurf_cad.ln.surface.LNSurface` of the current sources."""
        return lnsurf_cad.interpolate(self._mesh(obj), obj.Method,
                                      allow_folds=bool(getattr(obj, "AllowFolds", False)))

    def ln_surface(self, obj):
        """Cached LN surface (rebuilt from the source after reopening a document)."""
        surface = getattr(self, "_surface", None)
        if surface is None:
            surface = self.build_surface(obj)
            self._surface = surface
            self._family = None
        return surface

    def offset_family(self, obj):
        """Cached exact offset family of the surface (every distance from one build:
        :func:`lnsurf_cad.ln.offset.offset_family`)."""
        if obj.Method != "ln":
            raise lnsurf_cad.ConstructionError(
                f"exact offsets need Method 'ln' ({obj.Label} uses '{obj.Method}')"
            )
        surface = self.ln_surface(obj)
        family = getattr(self, "_family", None)
        if family is None or family.surface is not surface:
            try:
                from lnsurf_cad.ln.offset import offset_family
            except ModuleNotFoundError as exc:
                if not str(exc.name or "").startswith("lnsurf_cad"):
                    raise
                raise lnsurf_cad.ConstructionError(
                    f"exact offsets are not available in this lnsurf_cad ({exc.name} is "
                    "missing)"
                ) from None
            family = offset_family(surface)
            self._family = family
        return family

    def execute(self, obj):
        self._surface = None
        self._family = None
        error = None
        try:
            surface = self.build_surface(obj)
            desc = surface.to_shell_description(obj.Label)
            shape = part_builder.shape_from_description(desc)
            figures = _measure(surface, obj.Method)
        except LNSurfError as exc:
            error = str(exc)
        if error is not None:  # outside the except block (see _raise_reported)
            _fail(obj, error)
        self._surface = surface
        obj.Shape = shape
        obj.Faces = desc.n_faces
        obj.Elements = _elements(surface)
        set_measured(obj, "MaxG1Angle", figures.g1_angle, "rad")
        set_measured(obj, "InterpolationError", figures.interpolation_error, "× size")
        notes = list(getattr(surface, "notes", ()))
        status = getattr(surface, "status", None)
        # folded / undecided / failed; fallback elements and planar regions are regular
        irregular = (int(np.count_nonzero(np.isin(status, BAD_STATUS))) if status is not None
                     else 0)
        if obj.NormalsSource == NORMALS_ESTIMATED:
            notes.insert(0, "normals estimated")
        # never "ok" with folded elements: they are named "FOLDED element N" in the STEP
        head = (f"NOT REGULAR: {irregular} elements fold or are undecided (AllowFolds; "
                "their faces are named in the exported STEP)" if irregular else "ok")
        obj.Status = "; ".join([head] + notes)
        _succeeded(obj)


# --------------------------------------------------------------------------- offset


class OnLNSurface(_StateMixin):
    """Base of the features built on an LN surface feature (``Base``): the exact offset
    and the thick solid."""

    def __init__(self, obj):
        obj.Proxy = self
        self._add_properties(obj)

    def _add_properties(self, obj) -> None:
        raise NotImplementedError

    def onDocumentRestored(self, obj):
        self._add_properties(obj)

    @staticmethod
    def base_of(obj):
        """The ``Base`` LN surface feature (the feature fails without one)."""
        base = obj.Base
        if base is None or not is_ln_surface(base):
            _fail(obj, "Base must be an LN surface feature")
        return base


def make_on_surface(proxy, base, prop: str, value: float, name: str, doc, recompute: bool,
                    icon_name: str, color):
    """Create a ``proxy`` feature (an :class:`OnLNSurface`) on the LN surface ``base``
    with ``prop`` = ``value`` (mm); the view provider gets the icon and colour."""
    if not is_ln_surface(base):
        raise lnsurf_cad.InputError(f"{getattr(base, 'Label', base)} is not an LN surface")
    doc = _document(doc or base.Document)
    obj = doc.addObject("Part::FeaturePython", name)
    proxy(obj)
    obj.Base = base
    setattr(obj, prop, float(value))
    if FreeCAD.GuiUp:
        ViewProviderLN(obj.ViewObject, icon_name)
        obj.ViewObject.ShapeColor = color
    if recompute:
        doc.recompute()
    return obj


class LNOffset(OnLNSurface):
    """Proxy of the exact offset feature (``Part::FeaturePython``)."""

    TYPE = "LNSurf::Offset"
    MEASURED = ("Faces", "SelfIntersections", "Status", "BlendFaces")

    def _add_properties(self, obj) -> None:
        _add(obj, "App::PropertyLink", "Base", "Offset", "LN surface feature to offset")
        if _add(obj, "App::PropertyDistance", "Distance", "Offset",
                "offset distance (positive along the surface normals)"):
            obj.Distance = DEFAULT_OFFSET
        _add(obj, "App::PropertyInteger", "Faces", "Measured",
             "B-rep faces (rational degree (10, 10), 1 per sub-patch)", _MEASURED)
        _add_measured(obj, "ForwardError", "max |offset point - (x + d n)| at sample "
                      "parameters / model size")
        _add(obj, "App::PropertyInteger", "SelfIntersections", "Measured",
             "mesh elements where the offset is singular or reversed (|d| beyond a "
             "curvature radius): 0 for a clean offset", _MEASURED)
        _add(obj, "App::PropertyString", "Status", "Measured", "notes, or the error",
             _MEASURED)
        if _add(obj, "App::PropertyBool", "CreaseBlends", "Offset",
                "fill the gaps the offset leaves along convex creases with rolling-ball "
                "blends (approximated within 1e-6 x size, measured; part of this Shape)"):
            obj.CreaseBlends = True
        _add(obj, "App::PropertyInteger", "BlendFaces", "Measured",
             "rolling-ball blend and corner faces along the convex creases", _MEASURED)
        _add_measured(obj, "BlendError", "largest distance of a blend from the exact "
                      "rolling-ball surface / model size")
        _set_read_only(obj, self.MEASURED)

    def execute(self, obj):
        base = self.base_of(obj)
        distance = float(obj.Distance.Value)
        follow_label(obj, "Offset", distance)
        error = None
        try:
            offset = base.Proxy.offset_family(base).at(distance)
            desc = offset.to_shell_description(obj.Label)
            shape = part_builder.shape_from_description(desc)
        except LNSurfError as exc:
            error = str(exc)
        if error is not None:  # outside the except block (see _raise_reported)
            _fail(obj, error)
        status = [f"ok; exact offset at {distance:g} mm"]
        blends = crease_blend_shape(base, distance) if getattr(obj, "CreaseBlends", True) \
            else None
        obj.BlendFaces = 0
        if blends is not None:
            bshape, b = blends
            shape = Part.makeCompound([shape, bshape])
            obj.BlendFaces = b.description.n_faces
            set_measured(obj, "BlendError", b.max_error / base.Proxy.ln_surface(base)
                         .bbox_diagonal(), "× size")
            status.append(f"rolling-ball blends on {len(b.edges)} convex crease edge(s) "
                          f"({b.description.n_faces} faces, approximated)")
        obj.Shape = shape
        obj.Faces = desc.n_faces
        try:
            from lnsurf_cad.ln.offset import forward_error

            set_measured(obj, "ForwardError", forward_error(offset)[0], "× size")
        except ImportError:
            pass
        bad = offset.self_intersections() if hasattr(offset, "self_intersections") else []
        obj.SelfIntersections = len(bad)
        if len(bad):
            note = (f"self-intersecting at {len(bad)} elements (first: {int(bad[0])}): "
                    "|Distance| exceeds a curvature radius there")
            status.append(note)
            FreeCAD.Console.PrintWarning(f"{obj.Label}: {note}\n")
        closer = (offset.global_overlaps(local=bad) if hasattr(offset, "global_overlaps")
                  else [])
        if len(closer):
            note = (f"comes closer than |Distance| to the surface at {len(closer)} elements "
                    "(it bends back within |Distance|: trim the tool-centre surface there)")
            status.append(note)
            FreeCAD.Console.PrintWarning(f"{obj.Label}: {note}\n")
        obj.Status = "; ".join(status)
        _succeeded(obj)


# --------------------------------------------------------------------------- view providers


class ViewProviderLN(_StateMixin):
    """View provider: icon, and the source mesh shown as child of the surface."""

    TYPE = "LNSurf::ViewProvider"

    def __init__(self, vobj, icon_name: str):
        vobj.Proxy = self
        self.icon_name = icon_name

    def attach(self, vobj):
        self.Object = vobj.Object

    def getIcon(self):
        return icon(getattr(self, "icon_name", "LNSurf_Workbench.svg"))

    def claimChildren(self):
        obj = getattr(self, "Object", None)
        mesh = getattr(obj, "SourceMesh", None) if obj is not None else None
        return [mesh] if mesh is not None else []

    def onDelete(self, vobj, subelements):
        mesh = getattr(vobj.Object, "SourceMesh", None)
        if mesh is not None and mesh.ViewObject is not None:
            mesh.ViewObject.Visibility = True
        return True

    def dumps(self):
        return {"type": self.TYPE, "icon": getattr(self, "icon_name", "")}

    def loads(self, state):
        if isinstance(state, dict) and state.get("icon"):
            self.icon_name = state["icon"]
        return None


# --------------------------------------------------------------------------- factories


def _document(doc):
    doc = doc or FreeCAD.ActiveDocument
    if doc is None:
        raise lnsurf_cad.InputError("no active document")
    return doc


def makeLNSurface(mesh=None, source_file: str = "", normals: str | None = None,
                  method: str = "ln", allow_folds: bool = False, doc=None,
                  name: str = "LNSurface", recompute: bool = True):
    """Create an LN surface feature.

    Args:
        mesh: a ``Mesh::Feature`` to interpolate (normals estimated), or None.
        source_file: OBJ/PLY/STL file (normals from the file), or "".
        normals: ``"File"`` or ``"Estimated"``; default File when a file is given.
        method: construction method (``"ln"``).
        allow_folds: keep elements that stay folded (flagged) instead of failing.
        doc: document (default: the active one).
        recompute: recompute the document at once.

    Returns:
        The new ``Part::FeaturePython`` object.
    """
    doc = _document(doc)
    obj = doc.addObject("Part::FeaturePython", name)
    LNSurface(obj)
    obj.SourceMesh = mesh
    obj.SourceFile = os.fspath(source_file) if source_file else ""
    if normals is None:
        normals = NORMALS_FILE if source_file else NORMALS_ESTIMATED
    obj.NormalsSource = normals
    obj.Method = method
    obj.AllowFolds = bool(allow_folds)
    if FreeCAD.GuiUp:
        ViewProviderLN(obj.ViewObject, "LNSurf_Interpolate.svg")
        obj.ViewObject.ShapeColor = (0.45, 0.62, 0.85)
        if mesh is not None and mesh.ViewObject is not None:
            mesh.ViewObject.Visibility = False
    if recompute:
        doc.recompute()
    return obj


def crease_blends_of(base, distance: float):
    """The rolling-ball blends (:mod:`lnsurf_cad.ln.crease_blends`) of the offset of the LN
    surface feature ``base`` at ``distance``, within 1e-6 × its size, or None."""
    try:
        from lnsurf_cad.ln.crease_blends import crease_blends
    except ImportError:
        return None
    surface = base.Proxy.ln_surface(base)
    b = crease_blends(surface, distance, 1e-6 * surface.bbox_diagonal())
    return b if b.description is not None else None


def crease_blend_shape(base, distance: float):
    """(FreeCAD shell of the blends, the blends) or None where there are none."""
    b = crease_blends_of(base, distance)
    if b is None:
        return None
    return part_builder.shape_from_description(b.description, solid=False), b


def makeLNOffset(base, distance: float = DEFAULT_OFFSET, doc=None, name: str = "LNOffset",
                 recompute: bool = True):
    """Create an exact offset feature of the LN surface feature ``base``."""
    obj = make_on_surface(LNOffset, base, "Distance", distance, name, doc, False,
                          "LNSurf_Offset.svg", (0.95, 0.6, 0.25))
    if FreeCAD.GuiUp:
        obj.ViewObject.Transparency = 35
        obj.ViewObject.DisplayMode = "Shaded"  # its many patch seams would hide the base
    if recompute:
        obj.Document.recompute()
    return obj
