"""CAD surface → LN conversion within a tolerance (lnsurf_cad.convert).

Deviations are checked independently of the conversion's own measurement where possible:
against the implicit equation of an ellipsoid, and with OCCT's
GeomAPI_ProjectPointOnSurf on real faces.  Real CAD data (not made by this project) are
read from ``samples/occ`` (bundled copies of OCCT's ``data/occ`` files).
"""

import os

import numpy as np
import pytest

from lnsurf_cad.convert import ParametricFace, ShapeSource, classify, convert, convert_shape
from lnsurf_cad.convert.curvature import PARABOLIC_EPS
from lnsurf_cad.convert.measure import sample_betas
from lnsurf_cad.errors import ConstructionError, InputError

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DATA = os.path.join(REPO, "samples", "occ")  # bundled copies of shared/data (OCCT's data/occ)


def _data(name):
    path = os.path.join(DATA, name)
    assert os.path.isfile(path), f"bundled CAD sample missing: {path}"
    return path


def _ln_samples(surface, n=6, seed=0):
    """Random LN points and normals (their linear normal field) on every sub-patch."""
    rng = np.random.default_rng(seed)
    rst = rng.dirichlet(np.ones(3), size=n)
    return surface.evaluate(rst).reshape(-1, 3), surface.normal_field(rst).reshape(-1, 3)


# --------------------------------------------------------------------------- core only

AXES = np.array([3.5, 5.0, 7.5])


def _ellipsoid_face(bounds=(0.2, 1.3, 0.2, 1.3)):
    def point(t, p):
        return np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1) * AXES

    return ParametricFace(point=point, bounds=bounds, kind="ellipsoid", name="ellipsoid")


@pytest.fixture(scope="module")
def ellipsoid_result():
    return convert_shape(_ellipsoid_face(), 1e-3)


def test_ellipsoid_within_tolerance_checked_against_the_implicit_surface(ellipsoid_result):
    res = ellipsoid_result
    rep = res.faces[0]
    assert rep.converted and rep.max_deviation <= 1e-3
    assert rep.elements == res.surface.n_elements > 10
    x, n = _ln_samples(res.surface)
    # distance to the ellipsoid, to first order |F| / |grad F| (exact enough at 1e-3)
    F = ((x / AXES) ** 2).sum(1) - 1
    g = 2 * x / AXES**2
    dist = np.abs(F) / np.linalg.norm(g, axis=1)
    assert dist.max() <= 1e-3
    ang = np.arccos(np.clip((n * g).sum(1) / np.linalg.norm(g, axis=1), -1, 1))
    assert np.degrees(ang.max()) < 1.0
    assert (res.surface.status < 3).all()
    import dataclasses

    with pytest.raises(dataclasses.FrozenInstanceError):  # results are frozen values
        rep.status = "kept"
    # the exact offset exists and is exact against the LN base
    from lnsurf_cad.ln.offset import forward_error

    assert forward_error(res.offset(0.5))[1] < 1e-9


def test_refinement_is_adaptive_and_converges():
    f = _ellipsoid_face()
    coarse = convert_shape(f, 1e-2)
    fine = convert_shape(f, 1e-4)
    assert coarse.faces[0].converted and fine.faces[0].converted
    assert fine.faces[0].max_deviation <= 1e-4 < coarse.faces[0].max_deviation
    assert coarse.elements < fine.elements < 40 * coarse.elements
    # the history shrinks the deviation round by round to the tolerance
    errs = [h[1] for h in fine.history]
    assert errs[-1] <= 1e-4 < errs[0]


def test_curvature_classes():
    plane = ParametricFace(point=lambda u, v: np.stack([u, v, 0 * u], -1), kind="plane")
    cyl = ParametricFace(point=lambda u, v: np.stack([np.cos(u), np.sin(u), v], -1),
                         bounds=(0, 1.5, 0, 2))
    saddle = ParametricFace(point=lambda u, v: np.stack([u, v, 0.3 * (u * u - v * v)], -1),
                            bounds=(-1, 1, -1, 1))
    wave = ParametricFace(point=lambda u, v: np.stack([u, v, 0.2 * np.sin(3 * u) * np.sin(3 * v)],
                                                      -1), bounds=(-1, 1, -1, 1))
    assert classify(plane).kind == "parabolic"
    assert classify(cyl).kind == "parabolic"
    assert classify(saddle).kind == "hyperbolic"
    assert classify(_ellipsoid_face()).kind == "elliptic"
    assert classify(wave).kind == "mixed"
    assert PARABOLIC_EPS > 0


def test_parabolic_face_is_refused_with_the_reason():
    cyl = ParametricFace(point=lambda u, v: np.stack([np.cos(u), np.sin(u), v], -1),
                         bounds=(0, 1.5, 0, 2), name="cylinder")
    res = convert(ShapeSource([cyl]), 1e-3)
    assert res.surface is None and not res.faces[0].converted
    assert "parabolic everywhere" in res.faces[0].reason
    from lnsurf_cad.convert import convert_face

    with pytest.raises(ConstructionError, match="parabolic"):
        convert_face(cyl, 1e-3)
    with pytest.raises(InputError, match="tolerance"):
        convert(ShapeSource([cyl]), -1.0)


def test_sample_sets():
    b1, b2 = sample_betas(1), sample_betas(2)
    for b in (b1, b2):
        assert np.allclose(b.sum(1), 1) and (b >= 0).all() and not (b == 1).any()
    assert len(b1) == 16 and len(b2) == 25


# --------------------------------------------------------------------------- OCCT faces

occ = pytest.importorskip("OCP", reason="OCP (cadquery-ocp) is not installed")

from lnsurf_cad.occ import sampling as S  # noqa: E402


def _project_check(face, surface, tol, n=4):
    """Independent LN → face distance with OCCT's GeomAPI_ProjectPointOnSurf."""
    x, _ = _ln_samples(surface, n=n, seed=3)
    d = S.project_points(face, x)
    assert np.isfinite(d).all()
    assert d.max() <= tol * 1.01
    return d.max()


@pytest.mark.parametrize("name", ["torus", "ellipsoid", "bump", "bump_trimmed"])
def test_analytic_occ_faces(name):
    make = {
        "torus": lambda: S.torus_patch_face(),
        "ellipsoid": lambda: S.ellipsoid_face(),
        "bump": lambda: S.bspline_bump_face(),
        "bump_trimmed": lambda: S.bspline_bump_face(trim=True),
    }[name]
    face = make()
    res = convert_shape(face, 2e-3)
    rep = res.faces[0]
    assert rep.converted, rep.reason
    assert rep.max_deviation <= 2e-3
    src = res.source.faces[0]
    _project_check(src, res.surface, 2e-3)
    if name == "bump_trimmed":
        # every LN vertex lies on the trimmed face: inside the trimming circle
        c = np.array([0.0, 0.0])
        r = np.linalg.norm(res.surface.vertices[:, :2] - c, axis=1)
        assert r.max() <= 0.4 * 10.0 + 1e-6


def test_reversed_face_orientation_and_offset_direction():
    from OCP.TopoDS import TopoDS

    face = TopoDS.Face_s(S.bspline_bump_face().Reversed())
    res = convert_shape(face, 5e-3)
    src = res.source.faces[0]
    assert src.sign < 0 and res.faces[0].converted
    # LN normals agree with the (reversed) face normals at the mesh vertices
    uv = res.element_uv.reshape(-1, 2)
    nf = src.normals(uv)
    nv = res.surface.normals[res.surface.faces.reshape(-1)]
    assert (np.einsum("ij,ij->i", nf, nv) > 0.999).all()
    # the offset at d lies at distance |d| from the face, on the side of the normals
    d = 0.3
    off = res.offset(d)
    uvw = np.array([[0.2, 0.3, 0.5]])
    xd = off.evaluate(uvw).reshape(-1, 3)
    dist = S.project_points(src, xd)
    assert np.allclose(dist, d, atol=5e-3)
    assert xd[:, 2].mean() < res.surface.vertices[:, 2].mean()  # reversed: offset goes down


def test_cadquery_and_build123d_faces():
    cq = pytest.importorskip("cadquery")
    bd = pytest.importorskip("build123d")
    from lnsurf_cad.convert import convert_face
    from lnsurf_cad.occ import to_cadquery
    from lnsurf_cad.occ.sampling import is_valid

    f = S.torus_patch_face(tube=(-40, 40), sweep=60)
    for wrapped in (cq.Face(f), bd.Face(f)):
        res = convert_face(wrapped, 5e-3)
        assert res.faces[0].converted and res.max_deviation <= 5e-3
        shell = res.to_occ()
        assert is_valid(shell)
        assert to_cadquery(shell).isValid()


def test_kept_face_fallback_is_exact_for_planes_and_cylinders():
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeCylinder

    faces = S.shape_faces(BRepPrimAPI_MakeCylinder(3.0, 5.0).Shape())
    src = S.OccShape(S.make_compound(faces))
    res = convert(src, 1e-3)
    assert res.surface is None  # a cylinder: side and two discs, all parabolic
    for rep, f in zip(res.faces, src.faces, strict=True):
        assert not rep.converted and "parabolic everywhere" in rep.reason
        for d in (0.5, -0.25):
            shape, how = S.offset_kept_face(f, d)
            assert "exact" in how
            assert S.offset_face_error(f, shape, d) < 1e-9


# --------------------------------------------------------------------------- real data


@pytest.fixture(scope="module")
def shell1():
    return S.read_shape(_data("shell1.brep"))


def test_shell1_freeform_faces_g1_group(shell1):
    """Seven bicubic faces of shell1.brep around a convex region: all converted; edges
    where the input faces meet G1 (within 0.05°) are merged, and the LN surface is G1
    across them."""
    from lnsurf_cad.checks import measure_ln

    sel = [19, 20, 21, 22, 23, 67, 68]
    res = convert(S.OccShape(shell1, sel, "shell1"), 0.01)
    assert [r.index for r in res.converted] == sel
    assert res.max_deviation <= 0.01
    assert res.g1_edges >= 2 and res.crease_edges >= 1
    ex = measure_ln(res.surface)
    assert ex.g1_angle < 1e-8 and ex.position_gap < 1e-9 and ex.interpolation_error < 1e-12
    by_face = {r.index: r for r in res.faces}
    for k in (21, 67):
        src = next(f for f in res.source.faces if f.index == k)
        sub = res.element_face == k
        x = res.surface.evaluate(np.array([[0.2, 0.3, 0.5]]))[sub].reshape(-1, 3)
        assert S.project_points(src, x).max() <= 0.01 * 1.01
        assert by_face[k].elements == int(sub.sum())
    # the offset family of all converted faces exists
    assert res.offset_family().min_det > 1e-9


def test_shell1_hyperbolic_faces(shell1):
    res = convert(S.OccShape(shell1, [61, 62, 64], "shell1"), 0.01)
    assert all(r.converted and r.curvature.kind == "hyperbolic" for r in res.faces)
    assert res.max_deviation <= 0.01


def test_ball_bspline_faces():
    """Ball.brep: the hyperbolic rational B-spline faces convert; the mixed ones (K changes
    sign: parabolic curves inside) fall back, with the reason."""
    shape = S.read_shape(_data("Ball.brep"))
    res = convert(S.OccShape(shape, [14, 15], "Ball"), 0.01)
    r = {x.index: x for x in res.faces}
    assert r[14].converted and r[15].converted and res.g1_edges >= 1
    assert r[14].kind == "bspline" and r[14].max_deviation <= 0.01
    mixed = convert(S.OccShape(shape, [11], "Ball"), 0.01, time_limit=20).faces[0]
    assert mixed.curvature.kind == "mixed" and not mixed.converted and mixed.reason
    src = next(f for f in res.source.faces if f.index == 15)
    sub = res.element_face == 15
    x = res.surface.evaluate(np.array([[0.2, 0.3, 0.5], [0.6, 0.2, 0.2]]))[sub].reshape(-1, 3)
    assert S.project_points(src, x).max() <= 0.01 * 1.01


def test_terrain_window():
    face = S.shape_faces(S.read_shape(_data("terrain.brep")))[0]
    win = S.face_window(face, (0.3, 0.303), (0.703, 0.706))
    res = convert_shape(win, 0.01)
    rep = res.faces[0]
    assert rep.converted and rep.curvature.kind == "hyperbolic" and rep.max_deviation <= 0.01
    _project_check(res.source.faces[0], res.surface, 0.01, n=2)


def test_wing_is_refused_as_parabolic():
    from lnsurf_cad.convert import convert_face

    shape = S.read_shape(_data("wing.brep"))
    res = convert(S.OccShape(shape, label="wing"), 0.01)
    assert res.surface is None
    assert all("parabolic everywhere" in r.reason for r in res.faces)
    with pytest.raises(ConstructionError, match="parabolic everywhere"):
        convert_face(S.shape_faces(shape)[0], 0.01)


# --------------------------------------------------------------------------- command line


@pytest.fixture()
def cli(monkeypatch):
    import lnsurf_cad.cli as main_cli
    from lnsurf_cad.convert import cli as convert_cli

    monkeypatch.setattr(main_cli, "_extensions", lambda: [convert_cli])
    return main_cli.main


def test_cli_convert_with_offsets_and_step_roundtrip(cli, tmp_path, capsys):
    from lnsurf_cad.occ import read_step
    from lnsurf_cad.occ.sampling import is_valid

    out = tmp_path / "s1.step"
    rc = cli(["convert", _data("shell1.brep"), "-o", str(out), "--tol", "0.01",
              "--faces", "21,68,0", "--offset", "0.5"])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "face 21" in text and "converted" in text and "face 0" in text and "kept" in text
    assert "translated plane (exact)" in text  # face 0 of shell1 is a planar B-spline
    bodies = dict(read_step(out))
    assert set(bodies) == {"base", "offset 0.5"}
    assert all(is_valid(s) for s in bodies.values())


def _invalid_faces(path):
    """Numbers of the faces of a STEP file (read back by OCCT) that fail BRepCheck."""
    from lnsurf_cad.occ import read_step
    from lnsurf_cad.occ.sampling import is_valid

    faces = [f for _, s in read_step(path) for f in S.shape_faces(s)]
    return [i for i, f in enumerate(faces) if not is_valid(f)], len(faces)


def test_cli_every_face_written_is_valid(cli, tmp_path, capsys):
    """Issue 13 item 5: ``convert shell1.brep --tol 0.05 --offset 1`` on all 99 faces (all
    valid in the input) wrote 2 invalid faces of 22,486: a kept face whose edges have
    tolerances up to 7e-5 in a body written with the LN data's uncertainty (3.7e-6: the
    reader found gaps in its wire), and OCCT's offset of it (a wire that crosses itself).
    Now the body's uncertainty covers the carried faces, and OCCT's offsets that are
    invalid or whose edges lie further off than --tol are not written (the summary says
    so, face by face).  The whole part (2 min) passes, measured; these six faces show both
    failures on the old code in seconds."""
    out = tmp_path / "s1.step"
    rc = cli(["convert", _data("shell1.brep"), "-o", str(out), "--tol", "0.05",
              "--faces", "13,19,27,30,35,40", "--offset", "1", "-q"])
    assert rc == 0
    invalid, n = _invalid_faces(out)
    assert n > 2000 and invalid == []


def test_cli_invalid_occt_offsets_are_reported_not_written(cli, tmp_path, capsys):
    out = tmp_path / "s1.step"
    rc = cli(["convert", _data("shell1.brep"), "-o", str(out), "--tol", "0.05",
              "--faces", "19,27,30", "--offset", "1"])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert _invalid_faces(out)[0] == []
    lines = {int(ln.split("face ")[1].split()[0]): ln for ln in text.splitlines()
             if ln.startswith("  offset +1       face ")}
    assert "no offset written" in lines[27] and "edge tolerances up to" in lines[27]
    assert "self-intersects" in lines[30] and "self-intersects" not in lines[27]
    assert "nan" not in text


def test_uv_triangulation_has_no_flat_hull_triangles(monkeypatch):
    """Issue 13 item 7: on ec_soapbox-A.stp (OCCT's data/step) faces 51, 58, 62, 63 and 66
    could not be converted: "edge ... is shared by 3 faces (non-manifold edge)".  Three
    nearly collinear points of a boundary pcurve formed a flat Delaunay triangle outside
    the face whose centre is ON the boundary.  Faces 60 and 62 alone show it in the
    first round; the whole part (see the benchmark) converts 62 and 63 now."""
    from lnsurf_cad.mesh import mesh_edges

    path = os.path.join(REPO, "samples", "real", "ec_soapbox-A.stp")
    src = S.OccShape(S.read_shape(path), [60, 62], "soapbox")
    import lnsurf_cad.convert.pipeline as P

    meshes = []
    assemble = P.ConversionMesh.assemble

    def spy(self, faces=None):
        out = assemble(self, faces)
        meshes.append(out[1])
        return out

    monkeypatch.setattr(P.ConversionMesh, "assemble", spy)  # records every union mesh
    res = convert(src, 0.15, max_rounds=0)
    assert meshes
    for F in meshes:
        _, fe, _, _ = mesh_edges(F)
        assert np.bincount(fe.ravel()).max() <= 2
    assert not any("non-manifold" in r.reason for r in res.faces)


def test_cli_wing_exits_2_with_one_line(cli, tmp_path, capsys):
    rc = cli(["convert", _data("wing.brep"), "-o", str(tmp_path / "w.step"), "--tol", "0.01"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and "parabolic everywhere" in err
    assert not (tmp_path / "w.step").exists()
    # issue 13 item 11: the four faces share one reason, said once, in under 300 characters
    assert len(err) <= 300 and err.count("parabolic everywhere") == 1
    assert "faces 0, 1, 2, 3: parabolic everywhere" in err
    # the figures of every face are still there, with --debug
    rc = cli(["convert", _data("wing.brep"), "-o", str(tmp_path / "w.step"), "--tol", "0.01",
              "--debug"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("K·L² from") == 4 and "face 3: parabolic" in err


def test_cli_bad_input(cli, tmp_path, capsys):
    assert cli(["convert", str(tmp_path / "none.step"), "-o", str(tmp_path / "o.step"),
                "--tol", "0.1"]) == 2
    assert "no such file" in capsys.readouterr().err
    assert cli(["convert", _data("wing.brep"), "-o", str(tmp_path / "o.step"), "--tol", "0.1",
                "--faces", "x"]) == 2
    assert "--faces" in capsys.readouterr().err
    assert cli(["convert", _data("wing.brep"), "-o", str(tmp_path / "o.step"), "--tol", "0.1",
                "--faces", "99"]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_cli_step_input_native_writer_roundtrip(cli, tmp_path, capsys):
    """A STEP input (shell1's faces written by OCCT's own writer); nothing is kept, so the
    native writer writes the exact data; OCCT reads it back as valid shells whose faces lie
    within the tolerance of the input faces."""
    from lnsurf_cad.occ import read_step, write_step
    from lnsurf_cad.occ.sampling import is_valid, make_compound, read_shape, shape_faces

    faces = shape_faces(read_shape(_data("shell1.brep")))
    src = tmp_path / "part.step"
    write_step([("part", make_compound([faces[21], faces[68]]))], src)
    out = tmp_path / "part-ln.step"
    rc = cli(["convert", str(src), "-o", str(out), "--tol", "0.01", "--offset", "0.4"])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "step (native)" in text and text.count("converted:") == 2
    bodies = dict(read_step(out))
    assert set(bodies) == {"base", "offset 0.4"}
    assert all(is_valid(s) for s in bodies.values())
    # OCCT's evaluation of the faces read back: within the tolerance of the input faces
    from lnsurf_cad.occ.sampling import OccShape

    inp = OccShape(make_compound([faces[21], faces[68]])).faces
    assert len(shape_faces(bodies["base"])) == 3 * sum(
        int(r.split()[0]) for r in text.split("converted: ")[1:])
    from OCP.BRep import BRep_Tool
    from OCP.BRepAdaptor import BRepAdaptor_Surface
    from OCP.TopAbs import TopAbs_VERTEX
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    x = []
    for f in shape_faces(bodies["base"])[::7]:
        # the faces are trimmed: sample at the uv centroid of their corners (inside)
        uvs, ex = [], TopExp_Explorer(f, TopAbs_VERTEX)
        while ex.More():
            uvs.append(tuple(BRep_Tool.Parameters_s(TopoDS.Vertex_s(ex.Current()), f).Coord()))
            ex.Next()
        u, v = np.mean(uvs, axis=0)
        p = BRepAdaptor_Surface(f).Value(u, v)
        x.append((p.X(), p.Y(), p.Z()))
    x = np.array(x)
    d = np.min([S.project_points(f, x) for f in inp], axis=0)
    assert d.max() <= 0.01 * 1.01


@pytest.mark.parametrize("writer", ["native", "occt"])
def test_cli_kept_faces_are_written_with_the_ln_bodies(cli, tmp_path, capsys, writer):
    """Ball.brep: two B-spline faces converted, a cylinder, a torus, a plane and a cylinder
    kept.  Both writers put the kept faces (and their exact offsets) into the bodies; the
    native one writes the LN data itself and takes the kept faces from OCCT's writer."""
    from lnsurf_cad.occ import read_step
    from lnsurf_cad.occ.sampling import _face_area, is_valid

    out = tmp_path / "ball.step"
    rc = cli(["convert", _data("Ball.brep"), "-o", str(out), "--tol", "0.01",
              "--faces", "0,1,2,13,14,15", "--offset", "0.5", "--step-writer", writer])
    text = capsys.readouterr().out
    assert rc == 0, text
    face_lines = [ln for ln in text.splitlines() if ln.startswith("  face ")]
    assert f"step ({writer})" in text and sum(" kept: " in ln for ln in face_lines) == 4
    n_ln = 3 * sum(int(r.split()[0]) for r in text.split("converted: ")[1:])
    bodies = dict(read_step(out))
    assert set(bodies) == {"base", "offset 0.5"}
    assert all(is_valid(s) for s in bodies.values())
    base = S.shape_faces(bodies["base"])
    assert len(base) == n_ln + 4
    assert len(S.shape_faces(bodies["offset 0.5"])) == n_ln + 4  # one face per sub-patch
    # the kept faces come back as they were (areas, to OCCT's integration accuracy)
    src = S.OccShape(S.read_shape(_data("Ball.brep")))
    areas = np.array([_face_area(f) for f in base])
    for k in (0, 1, 2, 13):
        a = _face_area(src.faces[k].face)
        assert np.abs(areas - a).min() <= 1e-6 * a


def test_step_fragment_renumbering():
    from lnsurf_cad.step_fragment import StepFaces

    text = ("ISO-10303-21;\nHEADER;\nENDSEC;\nDATA;\n#5=PRODUCT('a;#9','',(#1));\n"
            "#10=OPEN_SHELL('',(#12));\n#12=ADVANCED_FACE('it''s',(#14),#15,.T.);\n"
            "#14=FACE_BOUND('',#15,\n.T.);\n#15=PLANE('#99',#16);\n#16=AXIS2_PLACEMENT_3D('',#17,$,$);\n"
            "#17=CARTESIAN_POINT('',(0.,0.,0.));\nENDSEC;\nEND-ISO-10303-21;\n")
    sf = StepFaces.from_step_text(text)
    assert [i for i, _ in sf.entities] == [12, 14, 15, 16, 17] and sf.faces == (12,)
    body, faces = sf.render(100)
    assert faces == [100]
    assert body.splitlines()[0] == "#100=ADVANCED_FACE('it''s',(#101),#102,.T.);"
    assert "#102=PLANE('#99',#103);" in body  # references inside strings stay
    with pytest.raises(InputError):
        StepFaces.from_step_text("DATA;\n#1=PLANE('',#2);\nENDSEC;")


def test_cli_whole_terrain_is_refused_with_its_curvature(cli, tmp_path, capsys):
    """The whole terrain face (312 × 323 poles) has mixed curvature: refused in one line
    that says so, nothing written."""
    out = tmp_path / "t.step"
    rc = cli(["convert", _data("terrain.brep"), "-o", str(out), "--tol", "5"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "mixed curvature" in err
    assert not out.exists()


def test_angle_tolerance_holds_on_the_border_too(shell1):
    """--angle-tol bounds the normal angle inside the elements and along the LN border
    curves; checked at the border-edge midpoints against OCCT's face normal at the
    projected point."""
    from OCP.GeomAPI import GeomAPI_ProjectPointOnSurf
    from OCP.gp import gp_Pnt

    from lnsurf_cad.convert.measure import ln_points
    from lnsurf_cad.mesh import edge_face_table

    atol = np.radians(0.05)
    res = convert(S.OccShape(shell1, [20], "shell1"), 5e-3, angle_tol=atol)
    rep = res.faces[0]
    assert rep.converted and rep.max_normal_angle <= atol
    s = res.surface
    ef = edge_face_table(s.face_edges, len(s.edges))
    border = np.nonzero((ef >= 0).sum(axis=1) == 1)[0]
    el = ef[border].max(axis=1)
    beta = np.zeros((len(border), 3))
    for k, (e, t) in enumerate(zip(border, el, strict=True)):
        for v in s.edges[e]:
            beta[k, list(s.faces[t]).index(v)] = 0.5
    x, n = ln_points(s, el, beta)
    src = res.source.faces[0]
    u0, u1, v0, v1 = src.uv_bounds
    proj = GeomAPI_ProjectPointOnSurf()
    proj.Init(src.surface, u0, u1, v0, v1, 1e-10)
    uv = []
    for p in x.tolist():
        proj.Perform(gp_Pnt(*p))
        uv.append(proj.LowerDistanceParameters())
    nf = src.normals(np.array(uv))
    ang = np.arccos(np.clip(np.einsum("ij,ij->i", n, nf), -1, 1))
    assert len(border) > 10 and ang.max() <= atol * 1.05


@pytest.mark.parametrize("seed", [1, 2])
def test_conversion_under_random_similarities(seed):
    """The trimmed B-spline bump moved by a random rotation, translation and scale
    (0.01-100): the conversion is the same up to the similarity — the same elements, the
    deviation scaled with the tolerance, checked by OCCT's projection — and its offset is
    exact against the LN base."""
    from OCP.BRepBuilderAPI import BRepBuilderAPI_Transform
    from OCP.gp import gp_Ax1, gp_Dir, gp_Pnt, gp_Trsf, gp_Vec
    from OCP.TopoDS import TopoDS

    from lnsurf_cad.ln.offset import forward_error

    rng = np.random.default_rng(seed)
    scale = float(10 ** rng.uniform(-2, 2))
    rot, mov, sc = gp_Trsf(), gp_Trsf(), gp_Trsf()
    axis = rng.normal(size=3)
    rot.SetRotation(gp_Ax1(gp_Pnt(0, 0, 0), gp_Dir(*axis)), float(rng.uniform(0, 2 * np.pi)))
    mov.SetTranslation(gp_Vec(*(rng.normal(size=3) * 50 * scale)))
    sc.SetScale(gp_Pnt(0, 0, 0), scale)
    t = mov.Multiplied(rot.Multiplied(sc))
    base = S.bspline_bump_face(trim=True)
    moved = TopoDS.Face_s(BRepBuilderAPI_Transform(base, t, True).Shape())
    # one build at the starting resolution: the same mesh, the same deviation
    a = convert_shape(base, 5e-3, refine=False).faces[0]
    b = convert_shape(moved, 5e-3 * scale, refine=False).faces[0]
    assert a.elements == b.elements
    assert abs(b.max_deviation / scale - a.max_deviation) <= 1e-6 * a.max_deviation
    # adaptive: within the scaled tolerance, with about the same number of elements
    # (refinement marks elements against the tolerance, so round-off near it may differ)
    ref = convert_shape(base, 5e-3)
    res = convert_shape(moved, 5e-3 * scale)
    r0, r1 = ref.faces[0], res.faces[0]
    assert r0.converted and r1.converted
    assert r1.max_deviation <= 5e-3 * scale
    assert abs(r1.elements - r0.elements) <= 0.15 * r0.elements
    _project_check(res.source.faces[0], res.surface, 5e-3 * scale)
    assert forward_error(res.offset(0.3 * scale))[1] < 1e-9


def test_cli_strict_refuses_kept_faces(cli, tmp_path, capsys):
    out = tmp_path / "s.step"
    rc = cli(["convert", _data("shell1.brep"), "-o", str(out), "--tol", "0.05",
              "--faces", "0,21", "--strict"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "--strict" in err and "face 0" in err
    assert not out.exists()


def test_convert_progress_and_face_index(capsys):
    """Issue 13 item 13: convert_shape/convert_face report progress (a callable, or a tqdm
    bar with progress=True) instead of running silently, and convert_face names the
    face's own number."""
    from lnsurf_cad.convert import convert_face, convert_shape

    f = S.torus_patch_face(tube=(-40, 40), sweep=60)
    stages = []
    res = convert_face(f, 5e-3, index=7, progress=lambda s, x: stages.append((s, x)))
    assert res.faces[0].index == 7 and res.faces[0].name.startswith("face 7")
    assert len(stages) >= 3 and all(0.0 <= x <= 1.0 for _, x in stages)
    res = convert_shape(f, 5e-3, progress=True)
    assert res.faces[0].converted
    err = capsys.readouterr().err  # tqdm writes to stderr (the bar is cleared at the end)
    assert "%" in err


def test_time_limit_stops_after_the_round_in_progress():
    """--time-limit: a limit already passed stops after the first build (no refinement,
    no extra repair build); the face is kept with the reason."""
    res = convert_shape(_ellipsoid_face(), 1e-7, time_limit=1e-9)
    assert res.rounds == 1 and len(res.history) == 1
    (face,) = res.faces
    assert face.status == "kept" and "time limit reached" in face.reason
