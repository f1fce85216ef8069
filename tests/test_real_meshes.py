"""End to end from the command line on meshes made by others (``samples/real``, see its
SOURCES.md) and on OCCT tessellations of real STEP parts (per-corner normals, as a CAD
system's mesh export): every one must give a valid, G¹, fold-free surface through all its
vertices with their normals, and valid offsets -- with default options.

Measured figures (exact share, fallback elements, ...) are printed by
``benchmarks/bench_real.py``; here only what must hold is asserted.
"""

from __future__ import annotations

import json
import os

import pytest

from lnsurf_cad.cli import main

HERE = os.path.dirname(os.path.abspath(__file__))
REAL = os.path.join(os.path.dirname(HERE), "samples", "real")

MESHES = ["fuze.obj", "bunny_ipc.ply", "featuretype.ply", "bunny.ply", "bunny_sliver_crop.obj",
          "bunny_fold_crop.obj"]
# (STEP part, relative deflection, angular deflection)
TESSELLATIONS = [
    ("ec_turbine-A.stp", 0.01, 0.5),
    ("bug28366_fuselage.stp", 0.01, 0.5),
    ("ec_soapbox-A.stp", 0.01, 0.5),
    ("featuretype.STEP", 0.01, 0.5),
    ("featuretype.STEP", 0.002, 0.3),
    ("bug28366_fuselage.stp", 0.002, 0.3),  # folded twice before the crack fix of 2026-12-17
]
# known to leave folded elements (measured; the issue stays open for them)
KNOWN_FOLDS = {
    "bunny.ply": "raw scan: 7 elements stay folded at crease caps (needles whose short edge "
                 "is a detected crease, normals 60-90° apart)",
    "bunny_fold_crop.obj": "one of bunny.ply's crease-cap folds, cut out",
}


def _tessellation_obj(tmp_path, part, rel, ang) -> str:
    pytest.importorskip("OCP")
    from lnsurf_cad.mesh import write_obj
    from lnsurf_cad.occ import tessellate
    from lnsurf_cad.occ.sampling import read_shape

    mesh = tessellate(read_shape(os.path.join(REAL, part)), rel, ang)
    path = tmp_path / (os.path.splitext(part)[0] + ".obj")
    write_obj(path, mesh, keep_quads=False)  # one v/vn per face node, like an export
    return str(path)


def _cases():
    for name in MESHES:
        marks = [pytest.mark.xfail(reason=KNOWN_FOLDS[name], strict=True)] \
            if name in KNOWN_FOLDS else []
        yield pytest.param(("mesh", name), id=name, marks=marks)
    for part, rel, ang in TESSELLATIONS:
        key = f"{part}@{rel:g}"
        marks = [pytest.mark.xfail(reason=KNOWN_FOLDS[key], strict=True)] \
            if key in KNOWN_FOLDS else []
        yield pytest.param(("tess", part, rel, ang), id=key, marks=marks)


@pytest.mark.parametrize("case", list(_cases()))
def test_real_input_gives_a_valid_g1_surface_and_offset(case, tmp_path, capsys):
    pytest.importorskip("OCP")
    from OCP.BRepCheck import BRepCheck_Analyzer

    from lnsurf_cad.mesh import mesh_edges, read_mesh
    from lnsurf_cad.occ import read_step

    src = (os.path.join(REAL, case[1]) if case[0] == "mesh"
           else _tessellation_obj(tmp_path, *case[1:]))
    mesh = read_mesh(src)
    size = mesh.bbox_diagonal()
    out, js = tmp_path / "out.step", tmp_path / "s.json"
    d = 0.01 * size
    code = main(["interpolate", src, "-o", str(out), "--offset", repr(d), "--summary-json",
                 str(js), "-q"])
    err = capsys.readouterr().err
    assert code == 0, err
    figs = json.loads(js.read_text())
    assert figs["status"] == "ok" and figs["elements"]["not_regular"] == 0
    ex = figs["exactness"]
    assert ex["interpolation_error"] <= 1e-9  # every vertex, relative to the size
    assert ex["normal_angle"] <= 1e-8  # the given (or the estimated) normal at every corner
    assert ex["g1_angle"] <= 1e-8  # across every edge that is not a crease
    assert ex["position_gap"] <= 1e-12
    shapes = dict(read_step(out))
    assert set(shapes) == {"base", f"offset {d:g}"}
    assert all(BRepCheck_Analyzer(sh).IsValid() for sh in shapes.values())
    # free edges only on the mesh's own boundary: no cracks (topologically: edges of the
    # shell with one face; an inserted vertex on a boundary edge adds one)
    from OCP.BRep import BRep_Tool
    from OCP.TopAbs import TopAbs_EDGE, TopAbs_FACE
    from OCP.TopExp import TopExp
    from OCP.TopoDS import TopoDS
    from OCP.TopTools import TopTools_IndexedDataMapOfShapeListOfShape

    _, _, _, counts = mesh_edges(mesh.faces)
    edge_faces = TopTools_IndexedDataMapOfShapeListOfShape()
    TopExp.MapShapesAndAncestors_s(shapes["base"], TopAbs_EDGE, TopAbs_FACE, edge_faces)
    n_free = sum(edge_faces.FindFromIndex(i).Size() == 1
                 and not BRep_Tool.Degenerated_s(TopoDS.Edge_s(edge_faces.FindKey(i)))
                 for i in range(1, edge_faces.Extent() + 1))
    n_boundary = int((counts == 1).sum())
    assert n_boundary <= n_free <= n_boundary + figs["inserted_vertices"], (n_free, n_boundary)
    off = figs["offsets"][0]
    assert 0.0 <= off["exact_area_share"] <= 1.0 and off["forward_error"] <= 1e-12


def test_fold_over_sliver_of_a_scan_is_flipped_away(tmp_path, capsys):
    """53 triangles of bunny.ply around a fold-over sliver (a face reversed against its
    neighbours, 7 % of the median area): its reversed normal spoiled the estimated normals
    of its corners (84° from five faces) and every element there folded.  One edge flip
    before the normals are estimated removes it; the vertices are all kept."""
    from lnsurf_cad.mesh import read_mesh

    src = os.path.join(REAL, "bunny_sliver_crop.obj")
    out = tmp_path / "o.step"
    assert main(["interpolate", src, "-o", str(out)]) == 0
    so = capsys.readouterr().out
    assert "1 edge flipped to remove fold-over slivers" in so and "status      ok" in so
    mesh = read_mesh(src)
    assert mesh.n_vertices == 39 and mesh.n_faces == 53  # no vertex added or lost
