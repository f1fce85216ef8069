"""Exact offsets through OCCT and STEP: valid shells, OCCT's own evaluation, forward and
backward distance measured on the faces read back from STEP."""

import numpy as np
import pytest
from shapes import ellipsoid_patch, icosphere, mesh, random_similarity

import lnsurf_cad
from lnsurf_cad.ln.offset import offset_family

pytest.importorskip("OCP")

from OCP.BRep import BRep_Tool  # noqa: E402
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeVertex  # noqa: E402
from OCP.BRepCheck import BRepCheck_Analyzer  # noqa: E402
from OCP.BRepExtrema import BRepExtrema_DistShapeShape  # noqa: E402
from OCP.gp import gp_Pnt  # noqa: E402
from OCP.ShapeAnalysis import ShapeAnalysis_FreeBounds  # noqa: E402
from OCP.TopAbs import TopAbs_EDGE  # noqa: E402
from OCP.TopExp import TopExp_Explorer  # noqa: E402
from OCP.TopoDS import TopoDS  # noqa: E402

from lnsurf_cad.occ import build_shell, read_step, write_step  # noqa: E402
from lnsurf_cad.occ.shell import evaluate_faces, face_surfaces  # noqa: E402


def _free_edges(shape) -> int:
    fb = ShapeAnalysis_FreeBounds(shape, 1e-9, False, False)
    n = 0
    exp = TopExp_Explorer(fb.GetClosedWires(), TopAbs_EDGE)
    while exp.More():
        if not BRep_Tool.Degenerated_s(TopoDS.Edge_s(exp.Current())):
            n += 1
        exp.Next()
    exp = TopExp_Explorer(fb.GetOpenWires(), TopAbs_EDGE)
    while exp.More():
        n += 1
        exp.Next()
    return n


def _duffy(xy):
    x, y = xy[..., 0], xy[..., 1]
    return np.stack([(1 - y) * (1 - x), (1 - y) * x, y], axis=-1)


@pytest.fixture(scope="module")
def octant():
    V, F, N = ellipsoid_patch(7)
    return lnsurf_cad.interpolate(mesh(V, F, N, random_similarity(5, (0.5, 20))))


def _chart_uv(fam, rst):
    """Face parameters (3T, M, 2) of the single-face offsets at base parameters rst."""
    from lnsurf_cad.ln.offset_chart import face_parameters

    pn = fam.surface.patch_normals[fam.rational].reshape(-1, 3, 3)
    return face_parameters(fam.chart, pn, rst)


def _exact_offset(s, rst, d):
    """x + d·N/|N| of every sub-patch (T, 3, M, 3) at base parameters rst (M, 3)."""
    from lnsurf_cad.bernstein import tri_basis

    x = np.einsum("mn,tlnd->tlmd", tri_basis(4, rst), s.patches)
    Nf = np.einsum("mk,tlkd->tlmd", rst, s.patch_normals)
    return x + d * Nf / np.linalg.norm(Nf, axis=-1, keepdims=True)


@pytest.mark.parametrize("single_face", [True, False])
def test_offset_shell_valid_and_matches_core(octant, single_face):
    s = octant
    size = s.bbox_diagonal()
    fam = offset_family(s)
    base_shell = build_shell(s.to_shell_description())
    rst = np.random.default_rng(0).dirichlet(np.ones(3), size=12)
    for d in (0.05 * size, -0.03 * size):
        off = fam.at(d)
        desc = off.to_shell_description(single_face=single_face)
        assert desc.n_faces == (3 if single_face else 6) * s.n_elements
        shell = build_shell(desc)
        assert BRepCheck_Analyzer(shell).IsValid()
        assert _free_edges(shell) == _free_edges(base_shell)  # boundary only where the base has
        if not single_face:
            # OCCT's evaluation of the faces it built equals the core's rational patches
            xy = np.random.default_rng(0).random((12, 2)) * 0.98 + 0.01
            occ = evaluate_faces(shell, xy)  # (F, M, 3) in face order (t, l, piece)
            core = off.evaluate(_duffy(xy)).reshape(-1, len(xy), 3)
            assert np.abs(occ - core).max() <= 1e-12 * size
            continue
        # one trimmed face per sub-patch: OCCT's points at the chart parameters of base
        # points are the exact offset x + d n̂ there, and the chart covers the sub-patch
        uv = _chart_uv(fam, rst)
        assert uv.min() > 0 and uv.max() < 1
        occ = evaluate_faces(shell, uv)
        assert np.abs(occ - _exact_offset(s, rst, d).reshape(occ.shape)).max() <= 1e-12 * size


def test_closed_offset_is_a_closed_valid_shell():
    V, F, N = icosphere(1, 4.0)
    s = lnsurf_cad.interpolate(mesh(V, F, N))
    desc = offset_family(s).at(0.5).to_shell_description()
    shell = build_shell(desc)
    assert BRepCheck_Analyzer(shell).IsValid()
    assert _free_edges(shell) == 0


def test_step_round_trip_forward_and_backward_distance(octant, tmp_path):
    s = octant
    size = s.bbox_diagonal()
    fam = offset_family(s)
    ds = [0.04 * size, -0.02 * size]
    bodies = [("base", build_shell(s.to_shell_description("base")))]
    for d in ds:
        bodies.append((f"offset {d:g}", build_shell(fam.at(d).to_shell_description())))
    path = tmp_path / "milling.step"
    write_step(bodies, path)
    back = dict(read_step(path))
    assert set(back) == {name for name, _ in bodies}
    for name, shape in back.items():
        assert BRepCheck_Analyzer(shape).IsValid(), name
    base_back = back["base"]
    rng = np.random.default_rng(1)
    for d in ds:
        shape = back[f"offset {d:g}"]
        faces = face_surfaces(shape)
        assert len(faces) == 3 * s.n_elements  # one trimmed face per sub-patch
        # forward: the STEP faces' points are x + d n̂ of the base at the same normal
        rst = rng.dirichlet(np.ones(3), size=6)
        pts = evaluate_faces(shape, _chart_uv(fam, rst))
        assert np.abs(pts - _exact_offset(s, rst, d).reshape(pts.shape)).max() <= 1e-9 * size
        # normals across the offset's edges, as OCCT computes them from the faces it read
        # (issue 11: ~1e-6 rad with the collapsed two-face form). OCCT's own STEP writer
        # (this file) rounds every real to 12 significant digits, which costs ~1e-10 rad;
        # the native writer (the default, 17 digits) keeps ~3e-11 (below)
        from lnsurf_cad.preview.step_source import _Topology, measure_g1

        g1, gap = measure_g1(_Topology(shape), size)[:2]
        assert g1 <= 1e-8 and gap <= 1e-10
        from lnsurf_cad.step_writer import write_step_native

        native = tmp_path / "native.step"
        desc = fam.at(d).to_shell_description("o")
        write_step_native([s.to_shell_description(), desc], native)
        g1, gap = measure_g1(_Topology(dict(read_step(native))["o"]), size)[:2]
        assert g1 <= 1e-9 and gap <= 1e-12
        # backward: points sampled on the offset faces lie at |d| from the base shell
        pick = rng.choice(len(faces), size=25, replace=False)
        uv1 = _chart_uv(fam, rng.dirichlet(np.ones(3), size=1))[pick, 0]  # inside the trims
        for f, (u, v) in zip(pick, uv1, strict=True):
            p = gp_Pnt()
            faces[f][1].D0(float(u), float(v), p)
            dist = BRepExtrema_DistShapeShape(BRepBuilderAPI_MakeVertex(p).Vertex(), base_back)
            assert dist.IsDone()
            assert abs(dist.Value() - abs(d)) <= 1e-9 * size


def test_backward_error_by_occt_projection(octant):
    from lnsurf_cad.occ.measure import offset_backward_error

    s = octant
    size = s.bbox_diagonal()
    base = s.to_shell_description()
    fam = offset_family(s)
    for d in (0.03 * size, -0.02 * size):
        off = fam.at(d).to_shell_description()
        assert offset_backward_error(base, off, d, size, samples=100) <= 1e-9
    # a wrong distance is caught: the measurement can fail
    off = fam.at(0.03 * size).to_shell_description()
    assert offset_backward_error(base, off, 0.031 * size, size, samples=20) > 1e-4


def test_single_and_two_face_sub_patches_share_their_edges(octant):
    """Sub-patches whose chart weights are not all positive keep the two-face form
    (turbine tessellation: 3 of 4,329); both forms use the same standard-form edge curves,
    so a mixed offset is one valid shell.  Here every third sub-patch is put in the
    two-face form."""
    from dataclasses import replace

    from lnsurf_cad.checks import shell_edge_gap

    s = octant
    size = s.bbox_diagonal()
    fam = offset_family(s)
    mask = np.ones(len(fam.chart.ok), bool)
    mask[::3] = False
    object.__setattr__(fam, "_chart", replace(fam.chart, ok=mask))
    desc = fam.at(0.03 * size).to_shell_description()
    assert [b.pcurve_conic is not None for b in desc.blocks] == [True, False]
    assert desc.blocks[0].n_faces == mask.sum() and desc.blocks[1].n_faces == 2 * (~mask).sum()
    assert shell_edge_gap(desc) <= 1e-12
    shell = build_shell(desc)
    assert BRepCheck_Analyzer(shell).IsValid()
    assert _free_edges(shell) == _free_edges(build_shell(s.to_shell_description()))
