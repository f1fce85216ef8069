"""The FreeCAD workbench (workbench/) in a real FreeCAD, headless and with the GUI.

Each test links the repository's ``workbench`` folder into the Mod folder of a temporary
HOME (so nothing depends on the developer's FreeCAD set-up), starts FreeCAD as a
subprocess — ``freecadcmd`` for the headless checks, ``freecad`` under ``xvfb-run`` for
the GUI — running a script of ``tests/freecad/`` that writes a JSON report, and checks
the report here.  FreeCAD runs its own Python (/usr/bin/python3 on Debian) with its own
numpy/scipy; the workbench finds ``lnsurf_cad`` in this checkout by itself.

Artifacts (logs, screenshot) go to ``tests/artifacts/``; with LNSURF_UPDATE_SCREENSHOT=1
the GUI screenshot is also copied to ``workbench/docs/screenshot.png``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SCRIPTS = REPO / "tests" / "freecad"
ARTIFACTS = REPO / "tests" / "artifacts"
FREECADCMD = shutil.which("freecadcmd") or shutil.which("FreeCADCmd")
FREECAD = shutil.which("freecad") or shutil.which("FreeCAD")
XVFB_RUN = shutil.which("xvfb-run")
# unbuffered output keeps FreeCAD's stdout (messages) and stderr (errors) in order
STDBUF = [shutil.which("stdbuf"), "-o0", "-e0"] if shutil.which("stdbuf") else []

pytestmark = pytest.mark.skipif(FREECADCMD is None, reason="FreeCAD (freecadcmd) not installed")


def _artifacts() -> Path:
    if not ARTIFACTS.is_dir():
        ARTIFACTS.mkdir(parents=True)
        (ARTIFACTS / ".gitignore").write_text("*\n")
    return ARTIFACTS


def _home(tmp: Path, layout: str = "link") -> Path:
    """A HOME whose FreeCAD Mod folder holds the workbench.

    ``link``: ``Mod/LNSurf -> <repo>/workbench`` (the documented manual install), in the
    user data folder of FreeCAD 0.20 on Debian (~/.local/share/FreeCAD/Mod) and in the
    legacy ~/.FreeCAD/Mod.  ``clone``: what the Addon Manager makes of a repository with a
    ``package.xml`` at its root pointing to the ``workbench`` subdirectory.
    """
    home = tmp / "home"
    mods = [home / ".local" / "share" / "FreeCAD" / "Mod", home / ".FreeCAD" / "Mod"]
    for mod in mods:
        mod.mkdir(parents=True, exist_ok=True)
    if layout == "link":
        for mod in mods:
            (mod / "LNSurf").symlink_to(REPO / "workbench", target_is_directory=True)
    else:
        clone = mods[0] / "lnsurf-cad"
        clone.mkdir()
        (clone / "workbench").symlink_to(REPO / "workbench", target_is_directory=True)
        xml = (REPO / "workbench" / "package.xml").read_text()
        xml = xml.replace("<subdirectory>./</subdirectory>",
                          "<subdirectory>workbench</subdirectory>")
        (clone / "package.xml").write_text(xml)
    return home


def _env(home: Path, work: Path, result: Path, **extra) -> dict:
    # FreeCAD's Python must not see the test runner's interpreter settings
    drop = ("PYTHON", "VIRTUAL_ENV", "PYENV", "CONDA", "XDG_", "DISPLAY", "WAYLAND")
    env = {k: v for k, v in os.environ.items() if not k.startswith(drop)}
    env.update(
        HOME=str(home),
        XDG_CONFIG_HOME=str(home / ".config"),
        XDG_DATA_HOME=str(home / ".local" / "share"),
        XDG_CACHE_HOME=str(home / ".cache"),
        LNSURF_TMP=str(work),
        LNSURF_RESULT=str(result),
        QTWEBENGINE_DISABLE_SANDBOX="1",
        LC_ALL="C.UTF-8",
    )
    env.update({k: str(v) for k, v in extra.items()})
    return env


def _run(cmd, env, timeout, log_name) -> tuple[dict, str]:
    try:
        proc = subprocess.run(STDBUF + list(cmd), env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, timeout=timeout, check=False)
        out = proc.stdout.decode("utf-8", "replace")
        code = proc.returncode
    except subprocess.TimeoutExpired as exc:
        out = (exc.stdout or b"").decode("utf-8", "replace") + "\n[timeout]"
        code = None
    # progress bars of freecadcmd use \r; keep the log readable
    log = "\n".join(line.rsplit("\r", 1)[-1] for line in out.splitlines())
    (_artifacts() / log_name).write_text(log)
    result = Path(env["LNSURF_RESULT"])
    report = json.loads(result.read_text()) if result.exists() else {}
    if code is None or not report:
        pytest.fail(f"FreeCAD run failed (exit {code}); log tests/artifacts/{log_name}:\n"
                    + log[-4000:])
    return report, log


def _holed_block_obj(folder: Path) -> str | None:
    """The holed block of lnsurf_cad.occ.sample_parts as OCCT tessellates it, written as
    OBJ for FreeCAD's Python (which has no OCP); None without OCP."""
    try:
        from lnsurf_cad.mesh import write_obj
        from lnsurf_cad.occ import tessellate
        from lnsurf_cad.occ.sample_parts import holed_block
    except ImportError:
        return None
    path = folder / "holed_block.obj"
    write_obj(path, tessellate(holed_block(), 0.01, 0.5), keep_quads=False)
    return str(path)


@pytest.fixture(scope="module")
def headless(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fc_headless")
    home, work = _home(tmp), tmp / "work"
    work.mkdir()
    extra = {}
    holed = _holed_block_obj(work)
    if holed:
        extra["LNSURF_HOLED_OBJ"] = holed
    env = _env(home, work, tmp / "result.json", LNSURF_WATCHDOG=420, **extra)
    report, log = _run([FREECADCMD, str(SCRIPTS / "headless_check.py")], env, 440,
                       "freecad_headless.log")
    (_artifacts() / "freecad_headless.json").write_text(json.dumps(report, indent=1))
    return report, log


def test_headless_runs_clean(headless):
    report, log = headless
    assert report["errors"] == []
    assert "Traceback" not in log
    assert report["freecad_version"].startswith("0.")


def test_allow_folds_status_is_never_ok(headless):
    """Issue 13, item 3: with AllowFolds a surface with a folded element said "ok; ..."."""
    report, _ = headless
    case = report["folded_case"]
    assert case["Status"].startswith("NOT REGULAR: 1 elements fold") and not case["shape_null"]


def test_offset_label_follows_its_distance(headless):
    """Issue 13 item 10: an offset's Label (its STEP body name) says its distance, and
    follows a changed Distance, until the user renames it."""
    report, _ = headless
    off = report["offset"]
    assert off["labels"] == ["Offset 0.5 mm", "Offset -0.25 mm"]
    assert off["labels_after"] == ["Offset 0.75 mm", "My tool"]
    assert report["thicken"]["Status"].startswith("ok") and report["thicken_label"] == \
        "Thicken 0.5 mm"


def test_measured_figures_show_their_digits(headless):
    """Issue 13 item 10: MaxG1Angle 4e-14 and InterpolationError 1e-17 were shown as
    "0.00" (FreeCAD's float editor); every measured figure now has a read-only text with
    its digits and unit beside the (hidden) float that scripts read.  The checks of each
    text against its float are in headless_check.check_figures (errors above)."""
    report, _ = headless
    shown = report["figures_shown"]
    assert {"from_file", "Offset05", "thicken"} <= set(shown)
    g1 = shown["from_file"]["MaxG1Angle"]
    assert g1.endswith(" rad") and "e-" in g1 and not g1.startswith("0.00")
    assert shown["from_file"]["InterpolationError"].endswith("× size")
    assert report["errors"] == []


def test_thicken_feature_is_an_exact_solid(headless):
    """Issue 11 item 3 in FreeCAD: the Thicken feature is a valid closed solid whose
    volume (FreeCAD's) matches Steiner's formula, exported to STEP as one solid; a
    thickness beyond a curvature radius is refused with the reason in Status."""
    report, _ = headless
    th = report["thicken"]
    assert th["valid"] and th["shape_valid"] and th["shape_type"] == "Solid"
    assert th["faces"] == th["Faces"] == 2 * report["from_file"]["faces"] + 30  # + walls
    assert th["VolumeError"] <= 1e-9 and th["free_edges"] == 0
    assert th["step_solids"] == 1 and th["step_volume_error"] <= 1e-9
    assert not th["bad_valid"] and "self-intersects" in th["bad_status"]


def test_workbench_found_through_mod_folder(headless):
    report, _ = headless
    # loaded by FreeCAD from Mod/LNSurf (a symlink), lnsurf_cad from this checkout
    assert report["workbench_file"] == str(REPO / "workbench" / "freecad" / "lnsurf_workbench"
                                           / "__init__.py")
    assert report["lnsurf_cad_file"] == str(REPO / "lnsurf_cad" / "__init__.py")


def test_base_surface_exact_on_shape(headless):
    report, _ = headless
    for key in ("from_file", "from_sphere_mesh"):
        base = report[key]
        assert base["valid_object"] and base["shape_valid"], key
        assert base["faces"] == base["Faces"] == 3 * base["Elements"]
        assert base["interpolation_distToShape"] <= 1e-9
        assert base["g1_angle_shape"] <= 1e-8
        assert base["MaxG1Angle"] <= 1e-8 and base["InterpolationError"] <= 1e-12
        assert set(base["edge_uses"]) <= {"1", "2"}  # shared edges, no sewing
    assert report["from_file"]["shape_type"] == "Shell"
    assert report["from_file"]["edge_uses"]["1"] == 30  # the octant's 3 × 10 border edges
    assert report["from_sphere_mesh"]["shape_type"] == "Solid"  # closed mesh
    assert report["part_api_crosscheck"]["max_pole_difference"] == 0.0
    assert report["placement"]["interpolation_moved"] <= 1e-9


def test_real_mesh_object_gives_a_valid_surface(headless):
    """Interpolate on a Mesh object imported from a real file (fuze.obj: single
    precision, no normals, creases): valid, through every point, G1 on smooth edges."""
    report, _ = headless
    real = report["from_real_mesh"]
    assert real["valid_object"] and real["shape_valid"]
    assert real["vertex_gap"] <= 1e-9 and real["InterpolationError"] <= 1e-12
    assert real["MaxG1Angle"] <= 1e-8
    assert set(real["edge_uses"]) <= {"1", "2"}
    assert "fallback" in real["Status"] and "(AllowFolds)" not in real["Status"]


def test_library_errors_are_one_line_and_invalid(headless):
    report, log = headless
    case = report["error_case"]
    assert "Invalid" in case["state"] and case["shape_null"]
    assert case["Status"].startswith("error: ")
    assert "out of range" in report["error_case"]["status_string"]
    # the report view shows exactly the one line of each error, no traceback
    blocks = log.split("LNSURF_EXPECTED_ERROR_BEGIN")[1:]
    assert len(blocks) == (2 if report["linnor"]["available"] else 1)
    for block in blocks:
        block = block.split("LNSURF_EXPECTED_ERROR_END")[0]
        lines = [ln for ln in block.splitlines() if ln.strip() and "Recompute" not in ln
                 and not ln.strip().startswith(("(", "LNSURF_"))]
        assert len(lines) == 1 and ": " in lines[0], lines
    # a Mesh object (estimated normals, chosen for the edge curves) gives a valid surface
    # (with these normals every element of the octant is a regular LN element)
    mesh_case = report["mesh_case"]
    assert "Invalid" not in mesh_case["state"] and not mesh_case["shape_null"]
    assert "(AllowFolds)" not in mesh_case["Status"]
    assert mesh_case["Status"].startswith("ok; normals estimated")
    assert report["from_mesh"]["shape_valid"] and report["from_mesh"]["g1_angle_shape"] <= 1e-8


def test_cylinder_offsets_in_freecad(headless):
    """The cylinder elements' exact offsets, one rational (1, 8) face each, built on
    FreeCAD's Part, at distance d from the base, and written to STEP."""
    pytest.importorskip("OCP")
    report, _ = headless
    info = report["cylinder_offsets"]
    assert info["valid"] and info["shape_valid"] and info["step_valid"]
    assert info["cylinder_faces"] >= 40 and info["step_cylinder_faces"] == info["cylinder_faces"]
    assert info["distance_error"] <= 1e-9 and info["distance_points"] > 0


def test_offsets(headless):
    report, _ = headless
    off = report["offset"]
    if not off["available"]:
        pytest.skip("lnsurf_cad.ln.offset not available: offset features report an error")
    for key in ("Offset05", "OffsetM025"):
        item = off[key]
        assert item["valid"] and item["shape_valid"], key
        assert item["faces"] == report["from_file"]["faces"]  # one face per sub-patch
        assert item["distance_error"] <= 1e-9 and item["distance_points"] >= 50
        assert item["SelfIntersections"] == 0 and item["ForwardError"] <= 1e-12
        assert item["degenerated_edges"] == 0  # one trimmed face per sub-patch: none collapsed
    assert off["Offset05"]["g1_angle_shape"] <= 1e-8
    assert off["changed_valid"] and off["changed_distance_error"] <= 1e-9


def test_linnor_method(headless):
    info = headless[0]["linnor"]
    if not info["available"]:
        pytest.skip("lnsurf_cad has no LINNOR method")
    assert info["valid"] and info["shape_valid"] and info["interpolation_distToShape"] <= 1e-9
    # the triangle mesh has inconsistent 6-valent points: facets split, G1 to round-off,
    # measured by the core and on FreeCAD's shape (normalAt at projected edge points)
    print("linnor in FreeCAD:", info["faces"], "faces, G1 core", info["MaxG1Angle"], "shape",
          info["g1_angle_shape"], "|", info["status"][:160])
    assert info["MaxG1Angle"] <= 1e-10 and info["g1_angle_shape"] <= 1e-8
    assert "Invalid" in info["offset_state"] and "Method 'ln'" in info["offset_status"]


def test_save_reopen_recompute(headless):
    report, _ = headless
    info = report["save_reopen"]
    assert info["faces_restored"] == info["faces_before"] == info["faces_after_recompute"]
    assert all(info["valid_after_recompute"].values())
    assert all(info["offsets_alone_valid"].values())
    assert set(info["proxies"].values()) <= {"LNSurface", "LNOffset", "LNThicken"}
    assert max(report["proxy_state_lengths"]) <= 200  # small dicts, no arrays


def test_step_export(headless):
    report, _ = headless
    exp = report["export"]
    assert exp["faces_read"] == exp["faces_written"] and exp["read_valid"]
    assert all(exp["names_in_file"].values())
    assert sorted(exp["inserted"]) == sorted(exp["names_in_file"])
    assert exp["inserted_valid"]
    assert exp["missing_dir"].startswith("InputError") and exp["leftover_temp_files"] == []


def test_rational_degenerate_and_solid(headless):
    report, _ = headless
    cone = report["cone"]
    assert cone["valid"] and cone["degenerated_edges"] == 4 and cone["radius_error"] <= 1e-12
    closed = report["closed"]
    assert closed["type"] == "Solid" and closed["valid"] and closed["g1_angle_shape"] <= 1e-8


def test_5000_faces_in_seconds(headless):
    perf = headless[0]["performance"]
    assert perf["faces"] >= 5000 and perf["valid"]
    assert perf["build_s"] < 10


def test_addon_manager_layout(tmp_path):
    """A clone of the repository in Mod with package.xml at its root (subdirectory
    ``workbench``) loads too — what the Addon Manager would install."""
    home, work = _home(tmp_path, "clone"), tmp_path / "work"
    work.mkdir()
    script = tmp_path / "probe.py"
    script.write_text(
        "import json, os, FreeCAD\n"
        "import freecad.lnsurf_workbench as wb\n"
        "from freecad.lnsurf_workbench import features\n"
        "json.dump({'errors': [], 'file': os.path.realpath(wb.__file__)},"
        " open(os.environ['LNSURF_RESULT'], 'w'))\n"
        "os._exit(0)\n"
    )
    report, log = _run([FREECADCMD, str(script)], _env(home, work, tmp_path / "r.json"), 180,
                       "freecad_addon_layout.log")
    assert report["file"].startswith(str(REPO / "workbench"))
    assert "Traceback" not in log


@pytest.mark.skipif(FREECAD is None or XVFB_RUN is None, reason="needs freecad and xvfb-run")
def test_gui(tmp_path):
    home, work = _home(tmp_path), tmp_path / "work"
    work.mkdir()
    shot = _artifacts() / "freecad_gui_screenshot.png"
    if shot.exists():
        shot.unlink()
    env = _env(home, work, tmp_path / "result.json", LNSURF_SCREENSHOT=shot,
               LNSURF_WATCHDOG=400)
    cmd = [XVFB_RUN, "-a", "-s", "-screen 0 1280x1024x24", FREECAD,
           str(SCRIPTS / "gui_check.py")]
    report, log = _run(cmd, env, 420, "freecad_gui.log")
    (_artifacts() / "freecad_gui.json").write_text(json.dumps(report, indent=1))
    report_view = work / "report_view.txt"
    if report_view.exists():
        shutil.copy(report_view, _artifacts() / "freecad_gui_report_view.txt")
    assert report["errors"] == []
    assert "Traceback" not in log and not report["report_has_traceback"]
    commands = ["LNSurf_Interpolate", "LNSurf_Offset", "LNSurf_Thicken", "LNSurf_ExportSTEP"]
    assert report["toolbar_items"] == commands
    z = report["stpz_import"]  # gzip STEP written by the core, opened by FreeCAD's stepZ
    assert z["gzip"] and z["valid"] and z["faces"] == z["expected_faces"] > 0, z
    assert len(report["qt_toolbar_actions"]) == 4 and report["qt_toolbar_visible"]
    assert len(report["menu_actions"]) == 4
    assert all(report["icons_exist"].values()) and all(report["tooltips"].values())
    assert not any(report["commands_without_document"].values())
    off = [True, False, False, False]
    assert report["no_selection"] == dict(zip(commands, off, strict=True))
    assert report["mesh_selected"] == dict(zip(commands, off, strict=True))
    assert report["surface_selected"] == dict(zip(commands, [True] * 4, strict=True))
    assert report["interpolate_made"][0][1] and report["offset_made"][0][1]
    # Thicken (issue 11 item 3): a valid solid at the default thickness, exact volume
    (_name, valid, kind, faces, thickness, vol_err, _status), = report["thicken_made"]
    assert valid and kind == "Solid" and thickness == 1.0 and vol_err <= 1e-9
    assert report["thicken_view_fitted"]  # issue 13 item 10: a new feature is framed
    assert report["broken_selected"] == dict(zip(commands, [True, False, False, False],
                                                 strict=True))  # nothing to offset
    thick_shot = Path(report["thicken_screenshot"])
    assert thick_shot.exists() and thick_shot.stat().st_size > 10000
    assert report["offset_made"][0][3] == 1.0  # created at once with the default distance
    assert len(report["export"]["names"]) == 2
    # issue 13 item 9: FreeCAD's default import merges the bodies into one object; the
    # workbench's importer (File > Open, "STEP with named bodies") keeps one per body
    imp = report["step_import"]
    assert len(imp["default_import"]) == 1
    assert [n for n, _f, _v in imp["named_import"]] == report["export"]["names"]
    assert all(v and f > 0 for _n, f, v in imp["named_import"])
    assert imp["named_import_stpZ"] == imp["named_import"]
    assert report["step_import"]["modules_for_stpZ"][-1] == "freecad.lnsurf_workbench.step_import"
    assert len(report["report_lines_with_broken"]) == 1
    assert shot.exists() and shot.stat().st_size > 10000
    if os.environ.get("LNSURF_UPDATE_SCREENSHOT") == "1":
        target = REPO / "workbench" / "docs" / "screenshot.png"
        target.parent.mkdir(exist_ok=True)
        shutil.copy(shot, target)
        window = shot.with_name(shot.stem + "_window.png")
        if window.exists():
            shutil.copy(window, REPO / "workbench" / "docs" / "screenshot_window.png")
        shutil.copy(thick_shot, REPO / "docs" / "thicken_octant.png")


def test_freecad_reads_a_converted_part(tmp_path):
    """FreeCAD's own STEP reader takes the file of ``lnsurf-cad convert`` with kept faces
    (LN bodies written natively, the kept faces' entities from OCCT's writer): valid
    shapes, the same faces and area as OCCT reads."""
    from lnsurf_cad.cli import main
    from lnsurf_cad.occ import read_step
    from lnsurf_cad.occ.sampling import _face_area, shape_faces

    step = tmp_path / "ball.step"
    rc = main(["convert", str(REPO / "samples" / "occ" / "Ball.brep"), "-o", str(step),
               "--tol", "0.05", "--faces", "1,2,14", "--offset", "0.5", "-q"])
    assert rc == 0
    occ = {n: (len(shape_faces(s)), sum(_face_area(f) for f in shape_faces(s)))
           for n, s in read_step(step)}
    home, work = _home(tmp_path), tmp_path / "work"
    work.mkdir()
    script = tmp_path / "probe.py"
    script.write_text(
        "import json, os, FreeCAD, Part\n"
        f"s = Part.read({str(step)!r})\n"
        "out = {'valid': s.isValid(), 'faces': len(s.Faces), 'area': s.Area,\n"
        "       'shells': len(s.Shells)}\n"
        "json.dump(out, open(os.environ['LNSURF_RESULT'], 'w'))\n"
        "os._exit(0)\n"
    )
    report, log = _run([FREECADCMD, str(script)], _env(home, work, tmp_path / "r.json"), 300,
                       "freecad_convert_read.log")
    assert report["valid"]
    assert report["faces"] == sum(n for n, _ in occ.values())
    assert abs(report["area"] - sum(a for _, a in occ.values())) <= 1e-6 * report["area"]
    # an LN shell and the kept faces' shell per body; readers split the latter where its
    # faces do not touch (the plane's and the torus's offsets): as OCCT does
    from OCP.TopAbs import TopAbs_SHELL
    from OCP.TopExp import TopExp_Explorer

    n_shells = 0
    for _, shape in read_step(step):
        ex = TopExp_Explorer(shape, TopAbs_SHELL)
        while ex.More():
            n_shells += 1
            ex.Next()
    assert report["shells"] == n_shells >= 4
