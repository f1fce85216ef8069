"""The kernel-neutral STEP writer (lnsurf_cad.step_writer), checked against real readers.

The files are read back with OCCT (``lnsurf_cad.occ.read_step``; skipped without OCP) and
with FreeCAD (``freecadcmd``; skipped when absent), which also runs the writer itself in
FreeCAD's own Python (numpy only, no OCP there).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import lnsurf_cad
from lnsurf_cad import step_writer
from lnsurf_cad.checks import _bezier_surface_eval
from lnsurf_cad.errors import InputError
from lnsurf_cad.step_writer import write_step_native

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from shapes import ellipsoid_patch, icosphere, mesh  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
FREECADCMD = shutil.which("freecadcmd") or shutil.which("FreeCADCmd")

try:
    import OCP  # noqa: F401

    HAVE_OCP = True
except ImportError:
    HAVE_OCP = False
needs_occ = pytest.mark.skipif(not HAVE_OCP, reason="OCP (OCCT) not installed")


@pytest.fixture(scope="module")
def descs():
    s = lnsurf_cad.interpolate(mesh(*ellipsoid_patch(8)))
    base = s.to_shell_description("base")
    offset = s.offset(0.5).to_shell_description("offset 0.5")
    sphere = lnsurf_cad.interpolate(mesh(*icosphere(1, 3.0))).to_shell_description("sphere")
    return base, offset, sphere


@pytest.fixture(scope="module")
def written(descs, tmp_path_factory):
    path = tmp_path_factory.mktemp("native") / "shells.step"
    write_step_native(list(descs), path)
    return path


def _n_kept_edges(desc) -> int:
    deg = desc.edge_degenerate
    return len(desc.edge_vertices) - (0 if deg is None else int(np.sum(deg)))


# --- pure text checks (no reader) -------------------------------------------------------


@pytest.mark.parametrize("longdouble", [True, False])
def test_reals_round_trip_exactly(monkeypatch, longdouble):
    if longdouble and not step_writer._LONGDOUBLE_OK:
        pytest.skip("no extended precision long double here")
    monkeypatch.setattr(step_writer, "_LONGDOUBLE_OK", longdouble)
    rng = np.random.default_rng(7)
    n = 200_000 if longdouble else 5_000
    x = np.concatenate([
        rng.normal(size=n) * 10.0 ** rng.integers(-40, 40, n),
        rng.random(n),
        [0.0, -0.0, 1.0, -1.0, 0.5, 0.1, 1e-5, 1e23, 9.999999999999999e22, 5e-324,
         2.2250738585072014e-308, 1.7976931348623157e308, -123456789012345678.0, 100.0],
    ])
    text = [r[r != 0].tobytes().decode("ascii") for r in step_writer._real_field(x)]
    assert all(float(t) == v for t, v in zip(text, x.tolist(), strict=True))
    # STEP REAL: a decimal point is required, exponent with a capital E
    assert all("." in t and "e" not in t for t in text)
    assert text[-14:-9] == ["0.", "0.", "1.", "-1.", "5.E-1"]
    assert text[-1] == "1.E2"


def test_file_structure(descs, written):
    text = written.read_text("ascii")
    assert text.startswith("ISO-10303-21;\nHEADER;")
    assert text.endswith("ENDSEC;\nEND-ISO-10303-21;\n")
    assert "FILE_SCHEMA(('AUTOMOTIVE_DESIGN { 1 0 10303 214 1 1 1 1 }'));" in text
    assert "SI_UNIT(.MILLI.,.METRE.)" in text
    n_faces = sum(d.n_faces for d in descs)
    assert text.count("=ADVANCED_FACE(") == n_faces
    assert text.count("=EDGE_CURVE(") == sum(_n_kept_edges(d) for d in descs)
    assert text.count("=VERTEX_POINT(") == sum(len(d.vertices) for d in descs)
    assert text.count("=PRODUCT(") == 3
    for d in descs:
        assert f"=PRODUCT('{d.name}','{d.name}'" in text
    assert text.count("=OPEN_SHELL(") == 2 and text.count("=CLOSED_SHELL(") == 1
    assert text.count("RATIONAL_B_SPLINE_SURFACE(") == descs[1].n_faces
    # every face use of a kept edge carries its pcurve (OCCT's reader needs them at
    # collapsed corners); each edge is a SURFACE_CURVE with one pcurve per face using it
    uses = 0
    for d in descs:
        deg = np.zeros(len(d.edge_vertices), bool) if d.edge_degenerate is None else \
            np.asarray(d.edge_degenerate)
        uses += sum(int((~deg[b.loop_edges]).sum()) for b in d.blocks)
    assert text.count("=PCURVE(") == uses
    assert text.count("=SURFACE_CURVE(") == sum(_n_kept_edges(d) for d in descs)
    # entity ids 1..N, each defined once, in increasing order
    ids = [int(i) for i in re.findall(r"^#(\d+)=", text, flags=re.M)]
    assert ids == list(range(1, len(ids) + 1))


def test_threads_do_not_change_the_file(descs, tmp_path, monkeypatch):
    monkeypatch.setattr(step_writer, "_CHUNK_BYTES", 1 << 14)  # many chunks
    one, two = tmp_path / "one.step", tmp_path / "two.step"
    write_step_native(list(descs), one, threads=1)
    write_step_native(list(descs), two, threads=2)
    data = [p.read_bytes().split(b"DATA;", 1)[1] for p in (one, two)]  # past FILE_NAME
    assert data[0] == data[1]


def test_names_are_escaped(descs, tmp_path):
    from dataclasses import replace

    path = tmp_path / "names.step"
    write_step_native([replace(descs[0], name="it's Ä\\b")], path)
    assert "=PRODUCT('it''s \\X2\\00C4\\X0\\\\\\b'," in path.read_text("ascii")


def test_failures_leave_nothing(descs, tmp_path, monkeypatch):
    with pytest.raises(InputError):
        write_step_native([descs[0]], tmp_path / "missing" / "x.step")
    assert not (tmp_path / "missing").exists()
    with pytest.raises(InputError):
        write_step_native([], tmp_path / "x.step")
    with pytest.raises(InputError):
        write_step_native([descs[0]], tmp_path / "x.step", schema="AP999")
    # a failure in the middle of writing: the old file stays, no temporary file is left
    target = tmp_path / "old.step"
    target.write_text("old")

    def boom(*args, **kwargs):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(step_writer, "_write_block", boom)
    with pytest.raises(RuntimeError):
        write_step_native(list(descs), target)
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.step"]


def test_imports_without_ocp():
    code = (
        "import sys; sys.modules['OCP'] = None\n"
        "import lnsurf_cad.step_writer as w; print(w.write_step_native.__name__)"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True,
                         text=True, check=True)
    assert out.stdout.strip() == "write_step_native"


# --- OCCT ------------------------------------------------------------------------------


@needs_occ
def test_occt_reads_valid_shells(descs, written):
    from OCP.BRep import BRep_Tool
    from OCP.BRepCheck import BRepCheck_Analyzer
    from OCP.TopAbs import TopAbs_EDGE, TopAbs_FACE
    from OCP.TopExp import TopExp
    from OCP.TopoDS import TopoDS
    from OCP.TopTools import TopTools_IndexedDataMapOfShapeListOfShape

    from lnsurf_cad.occ import read_step
    from lnsurf_cad.occ.shell import evaluate_faces, face_surfaces

    bodies = read_step(written)
    assert [name for name, _ in bodies] == [d.name for d in descs]
    uv = np.random.default_rng(3).random((6, 2))
    uv = np.vstack([uv, [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]])
    for (name, shape), desc in zip(bodies, descs, strict=True):
        assert BRepCheck_Analyzer(shape).IsValid(), name
        assert len(face_surfaces(shape)) == desc.n_faces
        edge_faces = TopTools_IndexedDataMapOfShapeListOfShape()
        TopExp.MapShapesAndAncestors_s(shape, TopAbs_EDGE, TopAbs_FACE, edge_faces)
        kept = [i for i in range(1, edge_faces.Extent() + 1)
                if not BRep_Tool.Degenerated_s(TopoDS.Edge_s(edge_faces.FindKey(i)))]
        assert len(kept) == _n_kept_edges(desc), name
        free = sum(edge_faces.FindFromIndex(i).Size() == 1 for i in kept)
        assert free == len(desc.boundary_edges), name
        if desc.is_closed:
            assert free == 0
        # faces come back in file (= description) order, with all digits
        got = evaluate_faces(shape, uv)
        want = np.concatenate([
            _bezier_surface_eval(b.poles, b.weights, np.broadcast_to(uv, (b.n_faces,) + uv.shape))
            for b in desc.blocks])
        err = np.abs(got - want).max() / desc.bbox_diagonal()
        assert err < 1e-14, (name, err)
    # the offset's faces are trimmed by circles (conic pcurves), none has a collapsed edge
    from OCP.TopExp import TopExp_Explorer

    exp, degenerated = TopExp_Explorer(bodies[1][1], TopAbs_EDGE), 0
    while exp.More():
        degenerated += BRep_Tool.Degenerated_s(TopoDS.Edge_s(exp.Current()))
        exp.Next()
    assert degenerated == 0 and descs[1].blocks[0].pcurve_conic is not None


@needs_occ
def test_occt_reads_closed_sphere_as_closed_shell(descs, written):
    from OCP.ShapeAnalysis import ShapeAnalysis_FreeBounds
    from OCP.TopAbs import TopAbs_EDGE
    from OCP.TopExp import TopExp_Explorer

    from lnsurf_cad.occ import read_step

    sphere = read_step(written)[2][1]
    bounds = ShapeAnalysis_FreeBounds(sphere)
    exp = TopExp_Explorer(bounds.GetClosedWires(), TopAbs_EDGE)
    assert not exp.More()
    exp = TopExp_Explorer(bounds.GetOpenWires(), TopAbs_EDGE)
    assert not exp.More()


# --- FreeCAD ---------------------------------------------------------------------------

_FREECAD_SCRIPT = """
import sys, json
sys.path.insert(0, {repo!r})
import numpy as np
from lnsurf_cad.faces import BSplineLayout, FaceBlock, ShellDescription
from lnsurf_cad.step_writer import write_step_native
import Part

def load(path):
    z = np.load(path, allow_pickle=False)
    get = lambda k: z[k] if k in z.files else None
    blocks = []
    for b in range(int(z["n_blocks"])):
        p = "b%d_" % b
        lay = BSplineLayout(int(z[p + "du"]), int(z[p + "dv"]), z[p + "ku"], z[p + "mu"],
                            z[p + "kv"], z[p + "mv"])
        blocks.append(FaceBlock(lay, z[p + "poles"], get(p + "weights"), z[p + "loop_edges"],
                                z[p + "loop_forward"], z[p + "pcurve_uv"], z[p + "element"],
                                pcurve_conic=get(p + "pcurve_conic")))
    return ShellDescription(str(z["name"]), z["vertices"], z["edge_vertices"], z["edge_poles"],
                            get("edge_weights"), tuple(blocks), z["boundary_edges"],
                            get("edge_degenerate"))

descs = [load(p) for p in {npz!r}]
write_step_native(descs, {out!r})
report = {{"numpy": np.__version__}}
for name, path in (("native_in_freecad", {out!r}), ("native_in_pytest", {step!r})):
    s = Part.read(path)
    report[name] = [len(s.Faces), bool(s.isValid()), len(s.Shells)]
open({result!r}, "w").write(json.dumps(report))
"""


def _save_npz(desc, path: Path) -> None:
    arrays = dict(name=np.array(desc.name), vertices=desc.vertices,
                  edge_vertices=desc.edge_vertices, edge_poles=desc.edge_poles,
                  boundary_edges=desc.boundary_edges, n_blocks=np.array(len(desc.blocks)))
    if desc.edge_weights is not None:
        arrays["edge_weights"] = desc.edge_weights
    if desc.edge_degenerate is not None:
        arrays["edge_degenerate"] = desc.edge_degenerate
    for i, b in enumerate(desc.blocks):
        lay, p = b.layout, f"b{i}_"
        arrays.update({p + "du": np.array(lay.degree_u), p + "dv": np.array(lay.degree_v),
                       p + "ku": lay.knots_u, p + "mu": lay.mults_u, p + "kv": lay.knots_v,
                       p + "mv": lay.mults_v, p + "poles": b.poles,
                       p + "loop_edges": b.loop_edges, p + "loop_forward": b.loop_forward,
                       p + "pcurve_uv": b.pcurve_uv, p + "element": b.element})
        if b.weights is not None:
            arrays[p + "weights"] = b.weights
        if b.pcurve_conic is not None:
            arrays[p + "pcurve_conic"] = b.pcurve_conic
    np.savez(path, **arrays)


@pytest.mark.skipif(FREECADCMD is None, reason="FreeCAD (freecadcmd) not installed")
def test_freecad_reads_and_writes(descs, written, tmp_path):
    import json

    npz = []
    for i, d in enumerate(descs):
        npz.append(str(tmp_path / f"d{i}.npz"))
        _save_npz(d, Path(npz[-1]))
    out, result = tmp_path / "fc.step", tmp_path / "result.json"
    script = tmp_path / "fc_script.py"
    script.write_text(_FREECAD_SCRIPT.format(repo=str(REPO), npz=npz, out=str(out),
                                             step=str(written), result=str(result)))
    home = tmp_path / "home"
    home.mkdir()
    drop = ("PYTHON", "VIRTUAL_ENV", "PYENV", "CONDA", "XDG_", "DISPLAY", "WAYLAND")
    env = {k: v for k, v in os.environ.items() if not k.startswith(drop)}
    env.update(HOME=str(home), XDG_CONFIG_HOME=str(home / ".config"),
               XDG_DATA_HOME=str(home / ".local" / "share"),
               XDG_CACHE_HOME=str(home / ".cache"), LC_ALL="C.UTF-8")
    proc = subprocess.run([FREECADCMD, str(script)], env=env, capture_output=True,
                          timeout=600, check=False)
    assert result.exists(), proc.stdout.decode(errors="replace")[-3000:] + \
        proc.stderr.decode(errors="replace")[-3000:]
    report = json.loads(result.read_text())
    n_faces = sum(d.n_faces for d in descs)
    for key in ("native_in_freecad", "native_in_pytest"):
        faces, valid, shells = report[key]
        assert (faces, valid, shells) == (n_faces, True, len(descs)), (key, report)
    # FreeCAD's Python wrote the same geometry (timestamps aside)
    strip = lambda p: Path(p).read_text("ascii").split("DATA;", 1)[1]  # noqa: E731
    assert strip(out) == strip(written)


# --- size options: fewer digits, gzip (.stpZ) ---------------------------------------------


def test_fewer_digits_round_every_real_and_report_the_change(descs, tmp_path):
    path = tmp_path / "d12.step"
    write_step_native(list(descs), path, digits=12)
    text = path.read_text()
    reals = re.findall(r"-?\d\.(\d*)(?:E-?\d+)?(?=[,)])", text.split("DATA;")[1])
    assert reals and max(len(f) for f in reals) <= 11  # 1 + 11 digits
    full = tmp_path / "d17.step"
    write_step_native(list(descs), full)
    assert max(len(f) for f in re.findall(r"-?\d\.(\d*)", full.read_text())) == 16
    assert path.stat().st_size < 0.95 * full.stat().st_size
    moved = step_writer.description_rounding_error(descs, 12)
    size = max(d.bbox_diagonal() for d in descs)
    assert 0 < moved <= 5e-12 * size
    # the bound is the real change: a value and its 12-digit text
    x = np.array([1.234567890123456, -98765.43210987654, 3.0])
    step_writer._PRECISION[0] = 12
    try:
        back = np.array([float(s) for s in step_writer._real_str(x)])
    finally:
        step_writer._PRECISION[0] = 17
    assert np.abs(back - x).max() == pytest.approx(step_writer.rounding_error(x, 12), rel=1e-6)
    with pytest.raises(InputError, match="6 to 17"):
        write_step_native(list(descs), tmp_path / "bad.step", digits=4)
    assert not (tmp_path / "bad.step").exists()


@needs_occ
def test_digits_12_and_stpz_read_back_by_occt(descs, tmp_path):
    from lnsurf_cad.occ import read_step
    from lnsurf_cad.occ.shell import evaluate_faces

    uv = np.random.default_rng(5).random((5, 2))
    for name, digits in [("d12.step", 12), ("z17.stpZ", 17), ("z12.stpZ", 12)]:
        path = tmp_path / name
        write_step_native(list(descs), path, digits=digits)
        assert (path.read_bytes()[:2] == b"\x1f\x8b") == name.endswith(".stpZ")
        bodies = read_step(path)
        assert [n for n, _ in bodies] == [d.name for d in descs]
        for (_, shape), desc in zip(bodies, descs, strict=True):
            got = evaluate_faces(shape, uv)
            want = np.concatenate([
                _bezier_surface_eval(b.poles, b.weights,
                                     np.broadcast_to(uv, (b.n_faces,) + uv.shape))
                for b in desc.blocks])
            err = np.abs(got - want).max() / desc.bbox_diagonal()
            assert err < (1e-14 if digits == 17 else 1e-10), (name, desc.name, err)
    assert (tmp_path / "z12.stpZ").stat().st_size < 0.4 * (tmp_path / "d12.step").stat().st_size


@needs_occ
def test_cli_digits_and_stpz(tmp_path, capsys):
    import json

    from lnsurf_cad.cli import main
    from lnsurf_cad.occ import read_step

    src = str(REPO / "samples" / "ellipsoid_octant.obj")
    out, js = tmp_path / "o.stpZ", tmp_path / "s.json"
    assert main(["interpolate", src, "-o", str(out), "--offset", "2", "--digits", "12",
                 "--summary-json", str(js)]) == 0
    text = capsys.readouterr().out
    line = [ln for ln in text.splitlines() if ln.startswith("  step ")]
    assert len(line) == 1 and "12 significant digits" in line[0] and "gzip" in line[0]
    st = json.loads(js.read_text())["step"]
    assert st["digits"] == 12 and st["compressed"] and st["bytes"] == out.stat().st_size
    assert 0 < st["rounding_error"] < 1e-11
    assert [n for n, _ in read_step(out)] == ["base", "offset 2"]
    for bad, msg in [(["--digits", "5"], "use 6 to 17"),
                     (["--digits", "12", "--step-writer", "occt"], "native STEP writer")]:
        code = main(["interpolate", src, "-o", str(tmp_path / "x.step")] + bad)
        err = capsys.readouterr().err.strip()
        assert code != 0 and msg in err and len(err.splitlines()) == 1
        assert not (tmp_path / "x.step").exists()
    # the OCCT writer compresses too
    assert main(["interpolate", src, "-o", str(tmp_path / "w.stpZ"), "--step-writer",
                 "occt", "-q"]) == 0
    assert (tmp_path / "w.stpZ").read_bytes()[:2] == b"\x1f\x8b"
    assert [n for n, _ in read_step(tmp_path / "w.stpZ")] == ["base"]


def test_native_writer_reports_progress(tmp_path):
    """Issue 13 item 13: the STEP stage moved from 85 % only at its end; the writer now
    reports the fraction written (of its size estimate) as it goes, then 1.0."""
    import lnsurf_cad
    from lnsurf_cad.mesh import read_mesh
    from lnsurf_cad.step_writer import write_step_native

    s = lnsurf_cad.interpolate(read_mesh(str(REPO / "samples" / "ellipsoid_octant.obj")))
    seen = []
    write_step_native([s.to_shell_description(), s.offset(1.0).to_shell_description()],
                      tmp_path / "p.step", progress=seen.append)
    assert len(seen) >= 10 and seen[-1] == 1.0 and seen == sorted(seen)
    assert 0.5 <= seen[-2] <= 0.99  # the estimate is within a factor of two of the size
