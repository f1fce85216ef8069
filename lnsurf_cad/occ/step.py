"""STEP export and import of named bodies (shells or solids), in millimetres.

All bodies go into ONE STEP file, each as its own top-level product whose name is the
body name (``base``, ``offset 2``, ...): the shapes are put on labels of an XCAF document
with a ``TDataStd_Name`` and written by ``STEPCAFControl_Writer``.  The file is written
to a temporary file in the target directory and renamed over the target only when
writing succeeded, so a failure never leaves a partial file or clobbers an existing one.
"""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path

from OCP.APIHeaderSection import APIHeaderSection_MakeHeader
from OCP.BRepBuilderAPI import BRepBuilderAPI_Copy, BRepBuilderAPI_Transform
from OCP.IFSelect import IFSelect_ReturnStatus
from OCP.Interface import Interface_Static
from OCP.Message import Message, Message_Gravity
from OCP.STEPCAFControl import STEPCAFControl_Reader, STEPCAFControl_Writer
from OCP.STEPControl import STEPControl_AsIs, STEPControl_Controller, STEPControl_Reader
from OCP.TCollection import TCollection_ExtendedString, TCollection_HAsciiString
from OCP.TDataStd import TDataStd_Name
from OCP.TDF import TDF_Label, TDF_LabelSequence
from OCP.TDocStd import TDocStd_Document
from OCP.TopLoc import TopLoc_Location
from OCP.TopoDS import TopoDS_Shape
from OCP.UnitsMethods import UnitsMethods_LengthUnit_Millimeter
from OCP.XCAFDoc import XCAFDoc_DocumentTool, XCAFDoc_ShapeTool
from OCP.XSControl import XSControl_WorkSession

from lnsurf_cad import __version__
from lnsurf_cad.atomic import mark_completed
from lnsurf_cad.errors import InputError, LNSurfError
from lnsurf_cad.faces import ShellDescription
from lnsurf_cad.step_fragment import StepFaces

__all__ = ["StepWriteError", "read_step", "read_step_shape", "step_faces", "write_step"]

_SCHEMAS = {"AP203": "AP203", "AP214": "AP214IS", "AP242": "AP242DIS"}


class StepWriteError(LNSurfError, OSError):
    """Writing the STEP file failed; the target file was left untouched."""


BodiesLike = (
    Mapping[str, object]
    | Iterable[tuple[str, object] | ShellDescription]
    | ShellDescription
    | TopoDS_Shape
)


def _as_topods(name: str, obj: object) -> TopoDS_Shape:
    """TopoDS shape of a body given as OCP shape, cadquery/build123d object or description."""
    if isinstance(obj, ShellDescription):
        from lnsurf_cad.occ.shell import build_shell

        return build_shell(obj)
    shape = getattr(obj, "wrapped", obj)  # cadquery / build123d objects
    if not isinstance(shape, TopoDS_Shape):
        raise InputError(f"body {name!r}: {type(obj).__name__} is not a shape")
    if shape.IsNull():
        raise InputError(f"body {name!r}: the shape is null")
    return shape


def _normalise_bodies(bodies: BodiesLike) -> list[tuple[str, TopoDS_Shape]]:
    if isinstance(bodies, ShellDescription):
        items: list = [bodies]
    elif isinstance(bodies, TopoDS_Shape) or hasattr(bodies, "wrapped"):
        items = [("body", bodies)]
    elif isinstance(bodies, Mapping):
        items = list(bodies.items())
    else:
        items = list(bodies)
    out = []
    for item in items:
        if isinstance(item, ShellDescription):
            name, obj = item.name, item
        else:
            name, obj = item
        if not isinstance(name, str) or not name:
            raise InputError(f"body name must be a non-empty string, got {name!r}")
        out.append((name, _as_topods(name, obj)))
    if not out:
        raise InputError("no bodies to write to STEP")
    return out


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """Silence OCCT's default messenger (transfer statistics on stdout) for a while."""
    printers = Message.DefaultMessenger_s().Printers()
    saved = []
    for i in range(1, printers.Length() + 1):
        printer = printers.Value(i)
        saved.append((printer, printer.GetTraceLevel()))
        printer.SetTraceLevel(Message_Gravity.Message_Fail)
    try:
        yield
    finally:
        for printer, level in saved:
            printer.SetTraceLevel(level)


@contextlib.contextmanager
def _static_params(values: Mapping[str, str]) -> Iterator[None]:
    """Set ``Interface_Static`` parameters (global OCCT state) and restore them after."""
    STEPControl_Controller.Init_s()
    old = {k: Interface_Static.CVal_s(k) for k in values}
    try:
        for k, v in values.items():
            if not Interface_Static.SetCVal_s(k, v):
                raise StepWriteError(f"cannot set OCCT STEP parameter {k}={v}")
        yield
    finally:
        for k, v in old.items():
            Interface_Static.SetCVal_s(k, v)


def _standalone(shape: TopoDS_Shape, added: list[TopoDS_Shape]) -> TopoDS_Shape:
    """A shape XCAF will store as a separate top-level product.

    ``XCAFDoc_ShapeTool::AddShape`` returns the existing label for a shape it already
    holds (two bodies would become one product with the last name) and turns a located
    shape into an assembly referring to the unlocated one (an earlier body sharing it
    would stop being top-level).  So bake locations into the geometry and copy shapes
    that share their ``TShape`` with an earlier body.
    """
    if not shape.Location().IsIdentity():
        trsf = shape.Location().Transformation()
        return BRepBuilderAPI_Transform(shape.Located(TopLoc_Location()), trsf, True).Shape()
    if any(shape.IsPartner(other) for other in added):
        return BRepBuilderAPI_Copy(shape, True).Shape()
    return shape


def _new_document() -> tuple[TDocStd_Document, XCAFDoc_ShapeTool]:
    doc = TDocStd_Document(TCollection_ExtendedString("XmlXCAF"))
    shape_tool = XCAFDoc_DocumentTool.ShapeTool_s(doc.Main())
    XCAFDoc_DocumentTool.SetLengthUnit_s(doc, 1.0, UnitsMethods_LengthUnit_Millimeter)
    return doc, shape_tool


def write_step(
    bodies: BodiesLike,
    path: str | os.PathLike,
    schema: str = "AP214",
    *,
    write_pcurves: bool = True,
) -> Path:
    """Write named bodies into one STEP file (millimetres), atomically.

    Args:
        bodies: ``[(name, shape), ...]``, a ``{name: shape}`` mapping, a list of
            :class:`ShellDescription` (named by ``desc.name``, built with
            :func:`~lnsurf_cad.occ.build_shell`), or a single shape. Shapes may be OCP
            ``TopoDS_Shape`` or cadquery/build123d objects.
        path: target file; its directory must exist.
        schema: ``"AP203"``, ``"AP214"`` or ``"AP242"``.
        write_pcurves: also write the pcurves of the edges (recommended: importers then
            need not project the edges onto the faces).

    Returns:
        The path written.

    Raises:
        InputError: bad bodies or schema.
        StepWriteError: OCCT or the file system failed; nothing was written at ``path``.
    """
    if schema.upper() not in _SCHEMAS:
        raise InputError(f"unknown STEP schema {schema!r} (use one of {sorted(_SCHEMAS)})")
    named = _normalise_bodies(bodies)
    path = Path(path)
    if not path.parent.is_dir():
        raise StepWriteError(f"cannot write {path}: directory {path.parent} does not exist")
    if path.is_dir():
        raise StepWriteError(f"cannot write {path}: it is a directory")
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:12]}.tmp")
    params = {
        "write.step.schema": _SCHEMAS[schema.upper()],
        "write.step.unit": "MM",
        "xstep.cascade.unit": "MM",
        "write.surfacecurve.mode": "1" if write_pcurves else "0",
        "write.step.product.name": "lnsurf_cad",
    }
    try:
        with _quiet(), _static_params(params):
            doc, shape_tool = _new_document()
            added: list[TopoDS_Shape] = []
            for name, shape in named:
                shape = _standalone(shape, added)
                added.append(shape)
                label = shape_tool.AddShape(shape, False)
                TDataStd_Name.Set_s(label, TCollection_ExtendedString(name, True))
            writer = STEPCAFControl_Writer(XSControl_WorkSession(), False)
            writer.SetNameMode(True)
            if not writer.Transfer(doc, STEPControl_AsIs):
                raise StepWriteError(f"cannot write {path}: OCCT could not translate the bodies")
            # The header's FILE_NAME would otherwise show the temporary name.
            header = APIHeaderSection_MakeHeader(writer.ChangeWriter().Model())
            header.SetName(TCollection_HAsciiString(path.name))
            header.SetOriginatingSystem(TCollection_HAsciiString(f"lnsurf_cad {__version__}"))
            status = writer.Write(str(tmp))
        if status != IFSelect_ReturnStatus.IFSelect_RetDone or not tmp.is_file():
            raise StepWriteError(f"cannot write {path}: OCCT STEP writer failed ({status})")
        if _compressed(path):
            _gzip_in_place(tmp)
        os.replace(tmp, path)
        mark_completed(path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(exc, LNSurfError) or not isinstance(exc, Exception):
            raise  # our own errors, KeyboardInterrupt, ...
        raise StepWriteError(f"cannot write {path}: {exc}") from exc  # OS or OCCT error
    return path


def _compressed(path: Path) -> bool:
    return path.name.lower().endswith(".stpz")


def _gzip_in_place(tmp: Path) -> None:
    """Compress the file ``tmp`` with gzip (the ``.stpZ`` form FreeCAD reads)."""
    import gzip
    import shutil

    packed = tmp.with_name(tmp.name + ".gz")
    try:
        with open(tmp, "rb") as src, gzip.open(packed, "wb", compresslevel=6) as dst:
            shutil.copyfileobj(src, dst, 1 << 20)
        os.replace(packed, tmp)
    finally:
        with contextlib.suppress(OSError):
            packed.unlink()


@contextlib.contextmanager
def _plain(path: Path):
    """The path OCCT should read: ``path`` itself, or for a gzip-compressed STEP
    (``.stpZ``, or any file starting with the gzip magic) a temporary uncompressed copy."""
    with open(path, "rb") as fh:
        magic = fh.read(2)
    if magic != b"\x1f\x8b":
        yield str(path)
        return
    import gzip
    import shutil
    import tempfile

    with tempfile.TemporaryDirectory(prefix="lnsurf-stpz-") as d:
        plain = os.path.join(d, path.stem + ".step")
        try:
            with gzip.open(path, "rb") as src, open(plain, "wb") as dst:
                shutil.copyfileobj(src, dst, 1 << 20)
        except (OSError, EOFError) as exc:
            raise InputError(f"STEP file {path}: not a readable gzip file ({exc})") from exc
        yield plain


def _label_name(label: TDF_Label) -> str:
    attr = TDataStd_Name()
    if label.FindAttribute(TDataStd_Name.GetID_s(), attr):
        return str(attr.Get().ToExtString())
    return ""


def _collect(label: TDF_Label, out: list[tuple[str, TopoDS_Shape]]) -> None:
    """Leaf bodies under a free label (assemblies are flattened, locations applied)."""
    if XCAFDoc_ShapeTool.IsAssembly_s(label):
        comps = TDF_LabelSequence()
        XCAFDoc_ShapeTool.GetComponents_s(label, comps, False)
        for i in range(1, comps.Length() + 1):
            comp = comps.Value(i)
            ref = TDF_Label()
            if XCAFDoc_ShapeTool.GetReferredShape_s(comp, ref) and XCAFDoc_ShapeTool.IsAssembly_s(
                ref
            ):
                _collect(ref, out)
            else:
                out.append(
                    (_label_name(comp) or _label_name(ref), XCAFDoc_ShapeTool.GetShape_s(comp))
                )
        return
    out.append((_label_name(label), XCAFDoc_ShapeTool.GetShape_s(label)))


def read_step(path: str | os.PathLike) -> list[tuple[str, TopoDS_Shape]]:
    """Read the named bodies of a STEP file (in millimetres).

    Args:
        path: STEP file.

    Returns:
        ``[(name, shape), ...]`` in file order; an unnamed body has the name ``""``.

    Raises:
        InputError: the file is missing or OCCT cannot read it.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"STEP file {path} does not exist")
    with _quiet(), _static_params({"xstep.cascade.unit": "MM"}), _plain(path) as plain:
        reader = STEPCAFControl_Reader()
        reader.SetNameMode(True)
        if reader.ReadFile(plain) != IFSelect_ReturnStatus.IFSelect_RetDone:
            raise InputError(f"STEP file {path}: OCCT cannot read it")
        doc, shape_tool = _new_document()
        if not reader.Transfer(doc):
            raise InputError(f"STEP file {path}: OCCT cannot translate its contents")
    labels = TDF_LabelSequence()
    shape_tool.GetFreeShapes(labels)
    out: list[tuple[str, TopoDS_Shape]] = []
    for i in range(1, labels.Length() + 1):
        _collect(labels.Value(i), out)
    return out


def read_step_shape(path: str | os.PathLike) -> TopoDS_Shape:
    """Read a STEP file as one shape (a compound if it holds several bodies), no names.

    Raises:
        InputError: the file is missing or OCCT cannot read it.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"STEP file {path} does not exist")
    with _quiet(), _static_params({"xstep.cascade.unit": "MM"}), _plain(path) as plain:
        reader = STEPControl_Reader()
        if reader.ReadFile(plain) != IFSelect_ReturnStatus.IFSelect_RetDone:
            raise InputError(f"STEP file {path}: OCCT cannot read it")
        reader.TransferRoots()
        shape = reader.OneShape()
    if shape.IsNull():
        raise InputError(f"STEP file {path}: no shape in it")
    return shape


def step_faces(shapes) -> StepFaces:
    """The faces of ``shapes`` (OCP shapes or wrappers; None skipped) as STEP entities
    written by OCCT's writer (millimetres, pcurves), for
    :func:`lnsurf_cad.step_writer.write_step_native` (``extra_faces``).

    Raises:
        StepWriteError: OCCT could not write them.
    """
    import tempfile

    from OCP.BRep import BRep_Builder
    from OCP.STEPControl import STEPControl_Writer
    from OCP.TopoDS import TopoDS_Shell

    from lnsurf_cad.occ.sampling import shape_faces

    shell = TopoDS_Shell()
    builder = BRep_Builder()
    builder.MakeShell(shell)
    n = 0
    for s in shapes:
        if s is None:
            continue
        for face in shape_faces(getattr(s, "wrapped", s)):
            builder.Add(shell, face)
            n += 1
    if not n:
        raise StepWriteError("no faces to write")
    params = {"write.step.schema": _SCHEMAS["AP214"], "write.step.unit": "MM",
              "xstep.cascade.unit": "MM", "write.surfacecurve.mode": "1"}
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "faces.step")
        with _quiet(), _static_params(params):
            writer = STEPControl_Writer()
            ok = (writer.Transfer(shell, STEPControl_AsIs) == IFSelect_ReturnStatus.IFSelect_RetDone
                  and writer.Write(path) == IFSelect_ReturnStatus.IFSelect_RetDone)
        if not ok:
            raise StepWriteError("OCCT could not write the kept faces to STEP")
        with open(path, encoding="latin-1") as fh:
            return StepFaces.from_step_text(fh.read())
