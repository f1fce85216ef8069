"""Exact thick solids (issue 11 item 3): the region between an LN surface and its exact
offset, closed by ruled side walls along the mesh boundary.  Measured with OCCT on the
solids it builds and reads back from STEP, against Steiner's formula computed from the
core's exact curvatures."""

import os

import numpy as np
import pytest
from shapes import (
    ellipsoid_patch,
    icosphere,
    mesh,
    random_similarity,
    saddle_patch,
    torus_patch,
    without_normals,
)

import lnsurf_cad
from lnsurf_cad.checks import _bezier_surface_eval, shell_edge_gap
from lnsurf_cad.errors import ConstructionError
from lnsurf_cad.ln.thicken import steiner_volume

pytest.importorskip("OCP")

from OCP.BRepCheck import BRepCheck_Analyzer  # noqa: E402
from OCP.TopAbs import TopAbs_SOLID  # noqa: E402

from lnsurf_cad.occ import build_shell, read_step, write_step  # noqa: E402
from lnsurf_cad.occ.measure import solid_volume  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
SAMPLES = os.path.join(os.path.dirname(HERE), "samples")

SHAPES = {
    "ellipsoid-octant": lambda: ellipsoid_patch(8),
    "torus-outer": lambda: torus_patch(7),
    "saddle": lambda: saddle_patch(8, 0.1),
}


@pytest.mark.parametrize("name", list(SHAPES))
@pytest.mark.parametrize("sign", [1, -1])
def test_thick_solid_is_valid_closed_and_has_the_exact_volume(name, sign):
    V, F, N = SHAPES[name]()
    s = lnsurf_cad.interpolate(mesh(V, F, N, random_similarity(31, (0.05, 50))))
    size = s.bbox_diagonal()
    d = sign * 0.02 * size
    desc = s.thicken(d)
    assert desc.solid and desc.is_closed
    n_boundary = len(s.to_shell_description().boundary_edges)
    assert desc.n_faces == 2 * 3 * s.n_elements + n_boundary  # base, offset, one wall each
    assert shell_edge_gap(desc) <= 1e-12  # every face meets its edges' curves
    solid = build_shell(desc)
    assert solid.ShapeType() == TopAbs_SOLID
    volume, valid = solid_volume(solid)
    assert valid
    exact = steiner_volume(s, d)
    assert volume > 0 and abs(volume - exact) <= 1e-9 * exact
    # the walls are swept by the normal segments: bottom and top rows |d| apart, along n
    wall = desc.blocks[-1]
    assert wall.layout.degree_v == 1 and wall.n_faces == n_boundary
    u = np.linspace(0, 1, 7)
    pts = [_bezier_surface_eval(wall.poles, wall.weights,
                                np.broadcast_to(np.stack([u, np.full_like(u, v)], 1),
                                                (wall.n_faces, len(u), 2))) for v in (0, 1)]
    gap = np.linalg.norm(pts[1] - pts[0], axis=-1)
    assert np.abs(gap - abs(d)).max() <= 1e-12 * size


def test_thick_solid_in_cadquery_build123d_and_step(tmp_path):
    """A valid cadquery Solid and build123d Solid with the right volume; written to STEP
    (native writer: MANIFOLD_SOLID_BREP; OCCT's writer) and read back as a solid."""
    import build123d as bd
    import cadquery as cq

    from lnsurf_cad.occ import to_build123d, to_cadquery
    from lnsurf_cad.step_writer import write_step_native

    V, F, N = ellipsoid_patch(8)
    s = lnsurf_cad.interpolate(mesh(V, F, N))
    d = 0.4
    exact = steiner_volume(s, d)
    desc = s.thicken(d)
    solid = build_shell(desc)
    c = to_cadquery(solid)
    assert isinstance(c, cq.Solid) and c.isValid() and abs(c.Volume() - exact) <= 1e-9 * exact
    b = to_build123d(solid, label="plate")
    assert isinstance(b, bd.Solid) and b.is_valid and abs(b.volume - exact) <= 1e-9 * exact
    native, occt = tmp_path / "native.step", tmp_path / "occt.step"
    write_step_native([s.to_shell_description(), desc], native)
    assert "MANIFOLD_SOLID_BREP" in native.read_text()
    write_step([("base", build_shell(s.to_shell_description())), (desc.name, solid)], occt)
    for path, rel in ((native, 1e-12), (occt, 1e-9)):  # OCCT's writer keeps 12 digits
        back = dict(read_step(path))
        so = back[desc.name]
        assert so.ShapeType() == TopAbs_SOLID and BRepCheck_Analyzer(so).IsValid()
        assert abs(solid_volume(so)[0] - exact) <= rel * exact


def test_thick_solid_refusals(tmp_path):
    """One-line refusals: an offset that self-intersects, creases."""
    V, F, N = ellipsoid_patch(8)
    s = lnsurf_cad.interpolate(mesh(V, F, N))
    with pytest.raises(ConstructionError, match="self-intersects"):
        s.thicken(-5.0)  # beyond the smallest radius of curvature (1.63)
    # fuze.obj without its normals: edges above the crease angle become creases
    bare = without_normals(os.path.join(SAMPLES, "real", "fuze.obj"), tmp_path / "bare.obj")
    fuze = lnsurf_cad.interpolate(lnsurf_cad.read_mesh(bare))
    assert np.asarray(fuze.crease_edges).any()
    with pytest.raises(ConstructionError, match="crease"):
        fuze.thicken(0.001)


def test_cli_solid_option(tmp_path, capsys):
    from lnsurf_cad.cli import main

    src = os.path.join(SAMPLES, "ellipsoid_octant.obj")
    out = tmp_path / "plate.step"
    assert main(["interpolate", src, "-o", str(out), "--solid", "0.5", "--solid", "0.5"]) == 0
    so = capsys.readouterr().out
    line = [ln for ln in so.splitlines() if ln.strip().startswith("solid")]
    assert len(line) == 1 and "closed, valid (BRepCheck)" in line[0]
    rel = float(line[0].split("relative difference ")[1].rstrip(")"))
    assert rel <= 1e-9
    back = dict(read_step(out))
    assert set(back) == {"base", "solid 0.5"} and back["solid 0.5"].ShapeType() == TopAbs_SOLID
    bad = tmp_path / "bad.step"
    assert main(["interpolate", src, "-o", str(bad), "--solid", "-5"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "self-intersects" in err and not bad.exists()


@pytest.mark.parametrize("sign", [1, -1])
def test_closed_surface_gives_a_hollow_solid(tmp_path, sign):
    """The thick solid of a closed surface: the outer shell and the void's (offset outside
    for d > 0, inside for d < 0).  OCCT: one valid solid with two shells; CadQuery and
    build123d solids; STEP BREP_WITH_VOIDS (native writer, the void as an
    ORIENTED_CLOSED_SHELL .F. of faces pointing away from it, as OCCT writes it) and
    OCCT's writer, read back valid; the volume is Steiner's to 1e-9 throughout."""
    import build123d as bd
    import cadquery as cq
    from OCP.TopAbs import TopAbs_SHELL
    from OCP.TopExp import TopExp_Explorer

    from lnsurf_cad.occ import to_build123d, to_cadquery
    from lnsurf_cad.step_writer import write_step_native

    V, F, N = icosphere(1, 3.0)
    s = lnsurf_cad.interpolate(mesh(V, F, N, random_similarity(5, (0.1, 10))))
    d = sign * 0.05 * s.bbox_diagonal()
    desc = s.thicken(d)
    assert desc.solid and desc.is_closed and desc.face_components()[1] == 2
    assert desc.n_faces == 2 * 3 * s.n_elements  # no walls
    exact = steiner_volume(s, d)
    solid = build_shell(desc)

    def n_shells(shape):
        ex, n = TopExp_Explorer(shape, TopAbs_SHELL), 0
        while ex.More():
            n, _ = n + 1, ex.Next()
        return n

    volume, valid = solid_volume(solid)
    assert solid.ShapeType() == TopAbs_SOLID and valid and n_shells(solid) == 2
    assert abs(volume - exact) <= 1e-9 * exact
    c, b = to_cadquery(solid), to_build123d(solid)
    assert isinstance(c, cq.Solid) and c.isValid() and abs(c.Volume() - exact) <= 1e-9 * exact
    assert isinstance(b, bd.Solid) and b.is_valid and abs(b.volume - exact) <= 1e-9 * exact
    native, occt = tmp_path / "native.step", tmp_path / "occt.step"
    write_step_native([desc], native)
    text = native.read_text()
    assert "BREP_WITH_VOIDS" in text and "ORIENTED_CLOSED_SHELL('',*," in text
    write_step([(desc.name, solid)], occt)
    for path, rel in ((native, 1e-12), (occt, 1e-9)):
        so = dict(read_step(path))[desc.name]
        assert so.ShapeType() == TopAbs_SOLID and BRepCheck_Analyzer(so).IsValid()
        assert n_shells(so) == 2 and abs(solid_volume(so)[0] - exact) <= rel * exact
