"""The command line on real files: success, summaries, and every bad input's one-line error
with nothing written and nothing overwritten."""

import os
import re
import subprocess
import sys

import numpy as np
import pytest
from shapes import ellipsoid_patch, without_normals

from lnsurf_cad.cli import main
from lnsurf_cad.mesh import Mesh, write_obj

HERE = os.path.dirname(os.path.abspath(__file__))
SAMPLES = os.path.join(os.path.dirname(HERE), "samples")


def run(args, capsys):
    code = main(args)
    out, err = capsys.readouterr()
    return code, out, err


def test_interpolate_sample_with_offsets(tmp_path, capsys):
    pytest.importorskip("OCP")
    out = tmp_path / "oct.step"
    code, so, se = run(["interpolate", os.path.join(SAMPLES, "ellipsoid_octant.obj"),
                        "-o", str(out), "--offset", "1", "--offset", "-0.5", "-q"], capsys)
    assert code == 0 and out.exists() and so == ""
    from lnsurf_cad.occ import read_step

    names = [n for n, _ in read_step(out)]
    assert names == ["base", "offset 1", "offset -0.5"]
    code, so, se = run(["interpolate", os.path.join(SAMPLES, "egg_quarter.obj"),
                        "-o", str(tmp_path / "egg.step")], capsys)
    assert code == 0
    assert "quads split" in so  # the quad split is reported
    assert "G1 angle" in so and "interpolation" in so
    for line in so.splitlines():
        if "G1 angle" in line:
            g1 = float(line.split("G1 angle")[1].split()[0])
            assert g1 <= 1e-8


def test_console_script_runs_without_traceback(tmp_path):
    """The installed entry point (python -m) on a missing file: exit 2, one line."""
    r = subprocess.run([sys.executable, "-m", "lnsurf_cad.cli", "interpolate",
                        str(tmp_path / "none.obj"), "-o", str(tmp_path / "x.step")],
                       capture_output=True, text=True, cwd=os.path.dirname(HERE))
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert "none.obj" in r.stderr


def _obj(path, text):
    path.write_text(text)
    return str(path)


BAD = {
    "empty": ("", "empty"),
    "nan-vertex": ("v 0 0 0\nv 1 0 0\nv nan 1 0\nvn 0 0 1\nf 1//1 2//1 3//1\n", "line 3"),
    "zero-normal": ("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 0\nf 1//1 2//1 3//1\n", "normal"),
    "index-range": ("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 9//1\n", "line 5"),
    "degenerate": ("v 0 0 0\nv 1 0 0\nv 2 0 0\nvn 0 0 1\nf 1//1 2//1 3//1\n", "face 0"),
    "repeated-vertex": ("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 2//1\n", "face 0"),
    "pentagon": ("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv -1 0.5 0\nvn 0 0 1\n"
                 "f 1//1 2//1 3//1 4//1 5//1\n", "line 7"),
}

# repaired by default (and reported), refused with --strict-input
REPAIRED = {
    "non-manifold": ("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 -1 0\nv 0.5 0.5 0.3\nvn 0 0 1\n"
                     "f 1//1 2//1 3//1\nf 2//1 1//1 4//1\nf 1//1 2//1 5//1\n", "edge",
                     "split into manifold sheets"),
    "parallel-normals-edge": ("v 0 0 0\nv 1 0 0.5\nv 0 1 0\nvn 0 0 1\nvn 0.1 0.1 1\n"
                              "f 1//1 2//1 3//2\n", "Lemma 5", "Hermite"),
    "duplicate-face": ("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\n"
                       "f 1//1 2//1 3//1\nf 2//1 3//1 1//1\n", "duplicate face",
                       "1 duplicate face removed"),
    "normal-against-faces": ("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nvn 0 0 -1\n"
                             "f 1//1 2//1 3//2\n", "vertex 2",
                             "1 given normal more than 90° from one of the faces around them "
                             "(first at vertex 2"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_one_line_error_and_no_output(case, tmp_path, capsys):
    text, where = BAD[case]
    src = _obj(tmp_path / f"{case}.obj", text)
    out = tmp_path / "out.step"
    code, so, se = run(["interpolate", src, "-o", str(out)], capsys)
    assert code == 2, (case, se)
    lines = [ln for ln in se.splitlines() if ln.strip() and not ln.startswith("\r")]
    msg = lines[-1]
    assert msg.startswith("lnsurf-cad: error:") and where in msg, msg
    assert "Traceback" not in se
    assert not out.exists()
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".lnsurf-")]


@pytest.mark.parametrize("case", list(REPAIRED))
def test_repairable_input_is_repaired_and_reported_refused_when_strict(case, tmp_path,
                                                                        capsys):
    pytest.importorskip("OCP")
    text, where, note = REPAIRED[case]
    src = _obj(tmp_path / f"{case}.obj", text)
    out = tmp_path / "out.step"
    code, so, se = run(["interpolate", src, "-o", str(out), "--strict-input"], capsys)
    assert code == 2 and where in se and not out.exists(), (case, se)
    code, so, se = run(["interpolate", src, "-o", str(out)], capsys)
    assert code == 0 and out.exists(), (case, se)
    assert note in so and "status      ok" in so, so


def test_failure_does_not_overwrite_existing_output(tmp_path, capsys):
    out = tmp_path / "keep.step"
    out.write_text("precious")
    src = _obj(tmp_path / "bad.obj", BAD["index-range"][0])
    code, _, _ = run(["interpolate", src, "-o", str(out)], capsys)
    assert code == 2 and out.read_text() == "precious"


def test_folded_elements_refused_then_flagged(tmp_path, capsys):
    pytest.importorskip("OCP")
    a = np.array([3.5, 5.0, 7.5])
    P = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], float)
    P = P / np.linalg.norm(P / a, axis=1, keepdims=True)
    N = P / a**2
    src = tmp_path / "coarse.obj"
    write_obj(src, Mesh.from_arrays(P, np.array([[0, 1, 3], [1, 2, 3], [2, 0, 3]]), N))
    out = tmp_path / "c.step"
    code, _, se = run(["interpolate", str(src), "-o", str(out), "--no-fallback"], capsys)
    assert code == 2 and "not regular" in se and "element" in se and not out.exists()
    code, so, _ = run(["interpolate", str(src), "-o", str(out), "--allow-folds",
                       "--no-fallback"], capsys)
    assert code == 0 and out.exists() and "folded" in so
    assert so.splitlines()[1].startswith("  status      NOT REGULAR")  # said first
    code, so, _ = run(["interpolate", str(src), "-o", str(out)], capsys)  # fallback elements
    assert code == 0 and "status      ok" in so and re.search(r"\b[1-3] fallback elements", so)


def test_offset_of_a_plane_is_its_exact_translation(tmp_path, capsys):
    pytest.importorskip("OCP")
    x, y = np.meshgrid(np.linspace(0, 1, 3), np.linspace(0, 1, 3), indexing="ij")
    V = np.stack([x, y, 0 * x], -1).reshape(-1, 3)
    from shapes import grid_faces

    src = tmp_path / "plane.obj"
    write_obj(src, Mesh.from_arrays(V, grid_faces(3, 3), np.tile([0.0, 0, 1], (9, 1))))
    out = tmp_path / "p.step"
    code, so, se = run(["interpolate", str(src), "-o", str(out), "--offset", "1",
                        "--summary-json", str(tmp_path / "s.json")], capsys)
    assert code == 0 and "exact on 100.0% of the area" in so, se
    import json

    figs = json.loads((tmp_path / "s.json").read_text())
    assert figs["status"] == "ok" and figs["offsets"][0]["exact_area_share"] == 1.0
    from OCP.BRepCheck import BRepCheck_Analyzer

    from lnsurf_cad.occ import read_step

    shapes = dict(read_step(out))
    assert set(shapes) == {"base", "offset 1"}
    assert all(BRepCheck_Analyzer(sh).IsValid() for sh in shapes.values())


def test_self_intersecting_offset_is_written_with_warning(tmp_path, capsys):
    pytest.importorskip("OCP")
    V, F, N = ellipsoid_patch(8)
    src = tmp_path / "oct.obj"
    write_obj(src, Mesh.from_arrays(V, F, N))
    out = tmp_path / "o.step"
    code, so, _ = run(["interpolate", str(src), "-o", str(out), "--offset", "-6.5"], capsys)
    assert code == 0 and "WARNING" in so and "self-intersecting" in so


def test_linnor_method_on_quads_and_offset_refused(tmp_path, capsys):
    pytest.importorskip("OCP")
    out = tmp_path / "saddle.step"
    code, so, _ = run(["interpolate", os.path.join(SAMPLES, "linnor_saddle.obj"), "-o", str(out),
                       "--method", "linnor"], capsys)
    assert code == 0 and out.exists()
    assert "4 quads" in so and "quads split" not in so and "merged" in so
    code, _, se = run(["interpolate", os.path.join(SAMPLES, "linnor_saddle.obj"),
                       "-o", str(tmp_path / "x.step"), "--method", "linnor", "--offset", "1"],
                      capsys)
    assert code == 2 and "--method ln" in se and not (tmp_path / "x.step").exists()


def test_occt_step_writer_option(tmp_path, capsys):
    pytest.importorskip("OCP")
    out = tmp_path / "occt.step"
    code, _, _ = run(["interpolate", os.path.join(SAMPLES, "sphere_octant.obj"), "-o", str(out),
                      "--offset", "1", "--step-writer", "occt", "-q"], capsys)
    assert code == 0
    from lnsurf_cad.occ import read_step

    assert [n for n, _ in read_step(out)] == ["base", "offset 1"]


@pytest.mark.parametrize("cmd, out_name, msg", [
    (["interpolate"], "SAME", "that is the input file"),
    (["interpolate"], "LINK.step", "that is the input file"),
    (["interpolate"], "out.stl", "STEP output must end in .step or .stp or .stpz"),
    (["interpolate", "--summary-json", "SAME"], "out.step", "--summary-json"),
    (["preview"], "SAME", "that is the input file"),
    (["preview"], "p.jpg", "PNG image output must end in .png"),
    (["report"], "r.png", "HTML output must end in .html"),
])
def test_output_that_is_the_input_or_has_the_wrong_extension_is_refused(
        cmd, out_name, msg, tmp_path, capsys):
    """Issue 13, item 1: ``-o`` equal to the input (also through a link) replaced the input
    file; a wrong extension got STEP text or PNG bytes.  Now one line, exit 2, and the
    input untouched."""
    src = tmp_path / "octant.obj"
    src.write_bytes(open(os.path.join(SAMPLES, "ellipsoid_octant.obj"), "rb").read())
    before = src.read_bytes()
    (tmp_path / "LINK.step").symlink_to(src)
    out = {"SAME": str(src)}.get(out_name, str(tmp_path / out_name))
    args = [cmd[0], str(src), "-o", out] + [str(src) if a == "SAME" else a for a in cmd[1:]]
    code, _, se = run(args, capsys)
    lines = [ln for ln in se.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and msg in lines[0], se
    assert src.read_bytes() == before
    assert not (tmp_path / out_name).exists() or out_name == "LINK.step"


@pytest.mark.parametrize("value", ["0", "nan", "inf", "-0"])
def test_offset_zero_or_not_finite_is_one_line(value, tmp_path, capsys):
    """Issue 13, item 6: --offset 0 wrote a second copy of the base, nan/inf failed late
    with numpy warnings and a message about non-finite poles."""
    src = os.path.join(SAMPLES, "ellipsoid_octant.obj")
    out = tmp_path / "o.step"
    code, _, se = run(["interpolate", src, "-o", str(out), f"--offset={value}"], capsys)
    lines = [ln for ln in se.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and "finite, non-zero" in lines[0], se
    assert not out.exists()


def test_the_same_offset_twice_gives_one_body(tmp_path, capsys):
    pytest.importorskip("OCP")
    from lnsurf_cad.occ import read_step

    src = os.path.join(SAMPLES, "ellipsoid_octant.obj")
    out = tmp_path / "o.step"
    code, _, se = run(["interpolate", src, "-o", str(out), "--offset", "1", "--offset", "-0.5",
                       "--offset", "1.0", "-q"], capsys)
    assert code == 0, se
    assert [n for n, _ in read_step(out)] == ["base", "offset 1", "offset -0.5"]


@pytest.mark.parametrize("command", ["interpolate", "convert", "preview", "report"])
def test_help_texts_state_each_default_once(command, capsys):
    """Issue 13, item 12: ``preview``/``report --help`` printed "(default gauss) (default:
    gauss)", "(default: None)" on a required option and "(default: [])"."""
    with pytest.raises(SystemExit) as ex:
        main([command, "--help"])
    assert ex.value.code == 0
    text = " ".join(capsys.readouterr().out.split())  # argparse wraps lines
    for junk in ("(default: None)", "(default: [])", "(default: False)", "(default: True)"):
        assert junk not in text
    for m in re.finditer(r"\(default[^)]*\)", text):  # no option states its default twice
        rest = text[m.end():m.end() + 40]
        assert "(default" not in rest.split("--")[0], text[m.start():m.end() + 40]


def _bare_fuze(tmp_path):
    """samples/real/fuze.obj with only its v/f lines (no normals)."""
    return without_normals(os.path.join(SAMPLES, "real", "fuze.obj"),
                           tmp_path / "fuze_bare.obj")


def test_folded_elements_written_with_allow_folds_are_flagged_and_named(tmp_path, capsys):
    """Issue 13, item 3: with --allow-folds the summary's first line says the surface is not
    regular (never "ok"), and the STEP file names the faces of those elements."""
    pytest.importorskip("OCP")
    from OCP.BRepCheck import BRepCheck_Analyzer

    from lnsurf_cad.occ import read_step

    out = tmp_path / "o.step"
    code, so, _ = run(["interpolate", str(_bare_fuze(tmp_path)), "-o", str(out), "--no-fallback",
                       "--crease-angle", "180", "--allow-folds"], capsys)
    assert code == 0
    status = [ln for ln in so.splitlines() if ln.strip().startswith("status")][0]
    m = re.search(r"NOT REGULAR: (\d+) element", status)
    assert m and "named 'FOLDED element N'" in status
    n_bad = int(m.group(1))
    text = out.read_text()
    named = re.findall(r"ADVANCED_FACE\('((?:FOLDED|UNDECIDED|FAILED) element (\d+)[^']*)'", text)
    assert len({int(e) for _, e in named}) == n_bad  # every bad element, by number
    assert len(named) == 3 * n_bad  # its three sub-patch faces
    assert "face line" in named[0][0]
    assert all(BRepCheck_Analyzer(sh).IsValid() for _, sh in read_step(out))
    # a regular surface has no named faces and says "ok"
    code, so, _ = run(["interpolate", str(_bare_fuze(tmp_path)), "-o", str(out)], capsys)
    assert code == 0 and "status      ok" in so and "ADVANCED_FACE('F" not in out.read_text()


def test_fold_refusal_says_first_that_normals_were_estimated(tmp_path, capsys):
    """Issue 13, items 4 and 11: an OBJ with only v/f lines whose elements fold is refused
    in one line under 300 characters that says first that the file has no normals, and
    groups the elements by status instead of listing them all."""
    src = os.path.join(SAMPLES, "real", "fuze.obj")
    bare = _bare_fuze(tmp_path)
    out = tmp_path / "o.step"
    # LN elements only, no creases: most elements fold with estimated normals
    code, _, err = run(["interpolate", str(bare), "-o", str(out), "--no-fallback",
                        "--crease-angle", "180"], capsys)
    line = err.strip().splitlines()[-1]
    assert code == 2 and not out.exists()
    assert line.startswith("lnsurf-cad: error: the file has no normals (estimated")
    assert "elements are not regular" in line and "folded: element" in line
    assert len(line) <= 300 and line.count("vertices") == 1
    # with the file's own normals the message does not claim they were estimated
    code, _, err = run(["interpolate", src, "-o", str(out), "--no-fallback"], capsys)
    assert code == 2 and "no normals" not in err


def test_interrupt_says_which_outputs_are_complete(tmp_path, capsys, monkeypatch):
    """Issue 13, item 15: a Ctrl-C after the new STEP file had replaced the old one printed
    only "interrupted". Now the message says that file is complete; before the write, that
    nothing was written and the old file is unchanged. (KeyboardInterrupt is raised where
    the signal would land: in the measurements after the write, or in the writer.)"""
    pytest.importorskip("OCP")
    import lnsurf_cad.cli as cli_mod
    import lnsurf_cad.step_writer as sw

    src = os.path.join(SAMPLES, "ellipsoid_octant.obj")
    out = tmp_path / "oct.step"
    out.write_text("old file\n")

    def stop(*a, **k):
        raise KeyboardInterrupt

    with monkeypatch.context() as mp:
        mp.setattr(sw, "write_step_native", stop)
        code, so, se = run(["interpolate", src, "-o", str(out)], capsys)
    assert code == 130 and "nothing was written" in se and out.read_text() == "old file\n"
    with monkeypatch.context() as mp:
        mp.setattr(cli_mod, "exactness", stop)
        code, so, se = run(["interpolate", src, "-o", str(out)], capsys)
    assert code == 130 and f"after writing {out} completely" in se
    from lnsurf_cad.occ import read_step

    assert [n for n, _ in read_step(out)] == ["base"]  # whole and readable
