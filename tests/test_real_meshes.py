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
          "bunny_fold_crop.obj", "turbine_blend_crop.obj"]
OCC = os.path.join(os.path.dirname(HERE), "samples", "occ")
# (CAD part, relative deflection, angular deflection, file format): OBJ with one normal per
# face node (a CAD system's export), or STL (no normals: estimated, as from a slicer)
TESSELLATIONS = [
    ("ec_turbine-A.stp", 0.01, 0.5, "obj"),
    ("bug28366_fuselage.stp", 0.01, 0.5, "obj"),
    ("ec_soapbox-A.stp", 0.01, 0.5, "obj"),
    ("featuretype.STEP", 0.01, 0.5, "obj"),
    ("featuretype.STEP", 0.002, 0.3, "obj"),
    ("bug28366_fuselage.stp", 0.002, 0.3, "obj"),  # folded twice before the crack fix of 2026-12-17
    ("ec_turbine-A.stp", 0.01, 0.5, "stl"),
    ("wing.brep", 0.005, 0.4, "obj"),  # ruled: strips of needles; 1 folded before 2026-12-22
    ("shell1.brep", 0.01, 0.5, "obj"),  # collapsed corners; a cap folded before 2026-12-22
    # a hole's cylinder as STL: estimated normals parallel along the rulings only to ~1e-7
    # (G1 and vertex normals were 7e-7 rad off with the KKT solve of the LN cubics)
    ("made:holed_block", 0.01, 0.5, "stl"),
]
# the base surface only: bunny.ply's STEP with one offset is 1.1 GB and took 480 s of CI's
# 20 minutes to write and read back; its offset faces come from the same code as those of
# the other inputs, and benchmarks/bench_real.py measures them
BASE_ONLY = {"bunny.ply"}
# the 95 % of the area with exact offsets, where it is reached (measured 98.8 % and
# 98.9 % on 2026-12-22: planar regions, LN crease curves and exact cylinder elements)
MIN_EXACT_SHARE = {"featuretype.STEP@0.01": 0.95, "featuretype.STEP@0.002": 0.95}
# approximated offset faces above --offset-tol where the offset is regular (measured
# 2026-12-22 after the refinement with B-spline spans: every other input has none)
REGULAR_ABOVE_TOL = {"bunny_ipc.ply": 1}
# known to leave folded elements (measured; the issue stays open for them)
KNOWN_FOLDS = {
    "turbine_blend_crop.obj": "a degenerate CAD blend (faces of 1e-6 x the median area, given "
                              "normals 50-110° from them): one element stays folded",
}


def _tessellation_file(tmp_path, part, rel, ang, fmt) -> str:
    pytest.importorskip("OCP")
    from lnsurf_cad.occ.sample_parts import tessellation_file

    return tessellation_file(part, rel, ang, fmt, tmp_path, (REAL, OCC))


def _cases():
    for name in MESHES:
        marks = [pytest.mark.xfail(reason=KNOWN_FOLDS[name], strict=True)] \
            if name in KNOWN_FOLDS else []
        yield pytest.param(("mesh", name), id=name, marks=marks)
    for part, rel, ang, fmt in TESSELLATIONS:
        key = f"{part}@{rel:g}" + ("" if fmt == "obj" else f".{fmt}")
        marks = [pytest.mark.xfail(reason=KNOWN_FOLDS[key], strict=True)] \
            if key in KNOWN_FOLDS else []
        yield pytest.param(("tess", part, rel, ang, fmt), id=key, marks=marks)


@pytest.mark.parametrize("case", list(_cases()))
def test_real_input_gives_a_valid_g1_surface_and_offset(case, tmp_path, capsys):
    pytest.importorskip("OCP")
    from OCP.BRepCheck import BRepCheck_Analyzer

    from lnsurf_cad.mesh import mesh_edges, read_mesh
    from lnsurf_cad.occ import read_step

    src = (os.path.join(REAL, case[1]) if case[0] == "mesh"
           else _tessellation_file(tmp_path, *case[1:]))
    mesh = read_mesh(src)
    size = mesh.bbox_diagonal()
    out, js = tmp_path / "out.step", tmp_path / "s.json"
    d = 0.01 * size
    with_offset = case[1] not in BASE_ONLY
    code = main(["interpolate", src, "-o", str(out), "--summary-json", str(js), "-q"]
                + (["--offset", repr(d)] if with_offset else []))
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
    expected = {"base"}
    if with_offset:
        expected.add(f"offset {d:g}")
        if figs["offsets"][0].get("crease_blend_faces"):  # rolling-ball blends at creases
            expected.add(f"offset {d:g} crease blends")
            assert figs["offsets"][0]["crease_blend_error"] <= 1e-6
    assert set(shapes) == expected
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
    if with_offset:
        off = figs["offsets"][0]
        # (1e-12 but for the cylinder elements, whose edge curves may stand off (R1) by up
        # to RULED_GAP of the element's size where the given normals are consistent only
        # to ~1e-7 (OCCT's): measured up to 3.3e-12 on the soapbox)
        assert 0.0 <= off["exact_area_share"] <= 1.0 and off["forward_error"] <= 1e-10
    key = case[1] if case[0] == "mesh" else f"{case[1]}@{case[2]:g}" + (
        "" if case[4] == "obj" else f".{case[4]}")
    if with_offset:  # approximated faces refined to the tolerance where they can be
        off = figs["offsets"][0]
        assert off["approximate_faces_above_tol_regular"] <= REGULAR_ABOVE_TOL.get(key, 0)
        if off["approximation_error_regular"] > 1e-6:
            assert off["approximation_error_regular"] <= 3e-6
    if key in MIN_EXACT_SHARE:
        assert figs["elements"]["exact_area_share"] >= MIN_EXACT_SHARE[key]
        assert figs["offsets"][0]["exact_area_share"] >= MIN_EXACT_SHARE[key]
        assert figs["offsets"][0]["cylinder_elements"] > 0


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


def test_boundary_flaps_of_a_scan_are_removed():
    """bunny.ply has flaps at its holes: faces with a boundary edge, 172° from both
    neighbours, that no edge flip removes.  Their reversed normals pulled the estimated
    normals at 5 vertices 85° off all their other faces, and every element there folded.
    They are removed (and reported); no vertex other than unused ones is lost."""
    import numpy as np

    from lnsurf_cad.mesh import read_mesh
    from lnsurf_cad.mesh.slivers import boundary_flaps

    mesh = read_mesh(os.path.join(REAL, "bunny.ply"))
    assert any("3 fold-over faces on the boundary removed" in n for n in mesh.notes)
    V, F = np.asarray(mesh.vertices), mesh.faces
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    fn /= np.linalg.norm(fn, axis=1, keepdims=True)
    cos = np.einsum("fkd,fd->fk", mesh.face_corner_normals(), fn)
    worst = np.ones(len(V))
    np.minimum.at(worst, F.ravel(), cos.ravel())
    assert np.count_nonzero(worst < np.cos(np.radians(80))) == 0
    assert not boundary_flaps(V, F).any()


def test_flap_on_the_boundary_of_a_sheet_is_removed():
    """A synthetic sheet (random rigid motion) with one boundary triangle folded back over
    its inner edge: removed, the other faces and every used vertex kept."""
    import numpy as np

    from lnsurf_cad.mesh import Mesh, clean_mesh

    rng = np.random.default_rng(3)
    n = 6
    g = np.stack(np.meshgrid(np.arange(n), np.arange(n), indexing="ij"), -1).reshape(-1, 2)
    V = np.column_stack([g, 0.02 * (g**2).sum(1)]).astype(float)
    faces = []
    for i in range(n - 1):
        for j in range(n - 1):
            a, b, c, d = i * n + j, (i + 1) * n + j, (i + 1) * n + j + 1, i * n + j + 1
            faces += [[a, b, c], [a, c, d]]
    # a flap: a new vertex beyond the edge (0,1)-(0,2) on the boundary i = 0, folded back
    # over the sheet (its apex lies above the sheet, inside the first column)
    V = np.vstack([V, [0.6, 1.5, 0.1]])
    faces.append([1, 2, len(V) - 1][::-1])  # shares the boundary edge 1-2, reversed
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    V = (V @ Q.T) * 3.7 + rng.normal(size=3)
    mesh = Mesh.from_arrays(V, np.array(faces))
    out = clean_mesh(mesh)
    assert any("1 fold-over face on the boundary removed" in t for t in out.notes), out.notes
    assert out.n_faces == 2 * (n - 1) ** 2 and out.n_vertices == n * n


def test_last_resort_turns_a_scan_crease_cap_into_a_flat_facet():
    """bunny_fold_crop.obj: one element folded after every repair and insertion (a needle
    whose short edge is a detected crease).  The last resort makes it a flat facet: its
    corner normals become the face's, it is written in an exact plane face bounded by
    crease curves, and the surface is regular; every vertex is still interpolated."""
    import numpy as np

    from lnsurf_cad.ln.build import interpolate_ln
    from lnsurf_cad.mesh import read_mesh

    mesh = read_mesh(os.path.join(REAL, "bunny_fold_crop.obj"))
    s = interpolate_ln(mesh)  # raises if anything stays folded
    assert s.info["flat_facets"] >= 1 and any("flat facets" in n for n in s.notes)
    facet = np.nonzero(s.region >= 0)[0]
    assert len(facet) >= 1
    for t in facet:
        p = s.vertices[s.faces[t]]
        fn = np.cross(p[1] - p[0], p[2] - p[0])
        fn /= np.linalg.norm(fn)
        assert np.abs(s.corner_normals[t] @ fn - 1).max() < 1e-9  # its own plane's normal
        # its crease curves lie in that plane (one trimmed plane face, exact)
        for e in s.face_edges[t]:
            assert np.abs((s.edge_cubics[e] - p[0]) @ fn).max() < 1e-9 * mesh.bbox_diagonal()
    V = np.asarray(mesh.vertices)
    assert np.abs(s.vertices[: len(V)] - V).max() == 0.0
