"""Offsets along creases: the gap at convex creases (where the rolling ball would go) and
the self-crossing at concave ones, measured and reported (an L-shaped block tessellated
by OCCT, under random similarities)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from shapes import random_similarity

pytest.importorskip("OCP")

from lnsurf_cad.cli import main  # noqa: E402
from lnsurf_cad.ln.build import interpolate_ln  # noqa: E402
from lnsurf_cad.ln.crease_offsets import crease_offset_gaps  # noqa: E402
from lnsurf_cad.mesh import Mesh, clean_mesh, write_obj  # noqa: E402


def _l_block(seed):
    """An L-shaped block (2 × 2 × 1 minus a 1 × 1 corner) as OCCT tessellates it, with
    per-face normals; moved by a random similarity.  Its one concave edge is the inner
    vertical edge at x = y = 1."""
    from OCP.BRepAlgoAPI import BRepAlgoAPI_Cut
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox
    from OCP.gp import gp_Pnt

    from lnsurf_cad.occ import tessellate

    big = BRepPrimAPI_MakeBox(gp_Pnt(0, 0, 0), 2.0, 2.0, 1.0).Shape()
    cut = BRepPrimAPI_MakeBox(gp_Pnt(1, 1, -1), 2.0, 2.0, 3.0).Shape()
    raw = tessellate(BRepAlgoAPI_Cut(big, cut).Shape(), 0.05, 0.5)
    R, t, s = random_similarity(seed)
    moved = Mesh(raw.vertices * s @ R.T + t, raw.normals @ R.T, raw.faces)
    return moved, (R, t, s)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_convex_creases_leave_gaps_and_the_concave_one_crosses(seed):
    mesh, (R, t, s) = _l_block(seed)
    surface = interpolate_ln(clean_mesh(mesh))
    d = 0.1 * s
    out, inn = crease_offset_gaps(surface, d), crease_offset_gaps(surface, -d)
    n_crease = int(surface.crease_edges.sum())
    assert len(out.gap_edges) + len(out.overlap_edges) == n_crease
    # every crease is a right angle: the gap is 2|d| sin 45°
    assert abs(out.max_gap - np.sqrt(2) * d) <= 1e-9 * d
    assert abs(np.degrees(out.max_angle) - 90.0) < 1e-6
    # outwards the inner edge crosses; inwards the roles swap
    mid = (surface.vertices[surface.edges[out.overlap_edges]].mean(axis=1) - t) @ R / s
    assert len(out.overlap_edges) >= 1
    np.testing.assert_allclose(mid[:, :2], 1.0, atol=1e-9)
    assert set(inn.gap_edges) == set(out.overlap_edges)
    assert set(inn.overlap_edges) == set(out.gap_edges)


def test_summary_reports_gaps_and_crossings(tmp_path):
    mesh, (_R, _t, s) = _l_block(3)
    src = tmp_path / "l_block.obj"
    write_obj(src, mesh, keep_quads=False)
    d = 0.1 * s
    js = tmp_path / "s.json"
    code = main(["interpolate", str(src), "-o", str(tmp_path / "l.step"), "--offset", repr(d),
                 "--summary-json", str(js), "-q"])
    assert code == 0
    off = json.loads(js.read_text())["offsets"][0]
    size = np.linalg.norm(np.ptp(mesh.vertices, axis=0))  # the summary's model size
    assert off["crease_gap_edges"] >= 12 and off["crease_overlap_edges"] >= 1
    assert abs(off["crease_gap_max"] - np.sqrt(2) * d / size) <= 1e-9
    # every convex crease filled, in a body of its own, read back from the STEP file
    assert off["crease_blend_edges"] == off["crease_gap_edges"]
    assert off["crease_blend_faces"] >= off["crease_blend_edges"]
    assert off["crease_blend_error"] <= 1e-6 and off["crease_blend_skipped"] == 0
    from OCP.BRepCheck import BRepCheck_Analyzer

    from lnsurf_cad.occ import read_step

    shapes = dict(read_step(tmp_path / "l.step"))
    assert set(shapes) == {"base", f"offset {d:g}", f"offset {d:g} crease blends"}
    assert BRepCheck_Analyzer(shapes[f"offset {d:g} crease blends"]).IsValid()
    # and none with --no-crease-blends
    code = main(["interpolate", str(src), "-o", str(tmp_path / "m.step"), "--offset", repr(d),
                 "--no-crease-blends", "-q"])
    assert code == 0 and set(dict(read_step(tmp_path / "m.step"))) == {"base", f"offset {d:g}"}


def _cylinder(seed):
    """A closed cylinder (radius 1, height 1) as OCCT tessellates it: two convex circular
    creases whose sides' normals turn along them."""
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeCylinder

    from lnsurf_cad.occ import tessellate

    raw = tessellate(BRepPrimAPI_MakeCylinder(1.0, 1.0).Shape(), 0.02, 0.3)
    R, t, s = random_similarity(seed)
    return Mesh(raw.vertices * s @ R.T + t, raw.normals @ R.T, raw.faces), (R, t, s)


def _distances(points, shape):
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeVertex
    from OCP.BRepExtrema import BRepExtrema_DistShapeShape
    from OCP.gp import gp_Pnt

    out = []
    for p in points:
        v = BRepBuilderAPI_MakeVertex(gp_Pnt(*map(float, p))).Vertex()
        out.append(BRepExtrema_DistShapeShape(v, shape).Value())
    return np.array(out)


def _face_samples(shape, n=4):
    """Points of every face of an OCCT shape at an n × n grid of its parameters, and of
    its v = first / last boundaries, as OCCT evaluates them."""
    from OCP.BRep import BRep_Tool
    from OCP.TopAbs import TopAbs_FACE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    inner, rims = [], []
    ex = TopExp_Explorer(shape, TopAbs_FACE)
    while ex.More():
        srf = BRep_Tool.Surface_s(TopoDS.Face_s(ex.Current()))
        u0, u1, v0, v1 = srf.Bounds()
        for a in np.linspace(0, 1, n):
            for b in np.linspace(0, 1, n):
                p = srf.Value(u0 + a * (u1 - u0), v0 + b * (v1 - v0))
                (rims if b in (0.0, 1.0) else inner).append((p.X(), p.Y(), p.Z()))
        ex.Next()
    return np.array(inner), np.array(rims)


def _box(seed):
    """A box (2 × 1 × 0.5) as OCCT tessellates it: twelve convex right-angled creases."""
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox

    from lnsurf_cad.occ import tessellate

    raw = tessellate(BRepPrimAPI_MakeBox(2.0, 1.0, 0.5).Shape(), 0.05, 0.5)
    R, t, s = random_similarity(seed)
    return Mesh(raw.vertices * s @ R.T + t, raw.normals @ R.T, raw.faces), (R, t, s)


@pytest.mark.parametrize("make,seed", [(_box, 4), (_cylinder, 5)])
def test_rolling_ball_blends_fill_the_convex_creases(make, seed):
    """The blends are at distance |d| from the surface (OCCT's evaluation of the faces it
    built, against the base shell), their long boundaries lie on the offset's crease
    boundaries, and they are valid faces; within the tolerance, measured.  (Convex parts
    only: next to a concave crease the ball of one edge reaches into the other side, and
    the tool-centre surface has to be trimmed there, as the summary warns.)"""
    from OCP.BRepCheck import BRepCheck_Analyzer

    from lnsurf_cad.ln.crease_blends import crease_blends
    from lnsurf_cad.occ import build_shell

    mesh, (_R, _t, s) = make(seed)
    surface = interpolate_ln(clean_mesh(mesh))
    size = surface.bbox_diagonal()
    base = build_shell(surface.to_shell_description("base"))
    for d in (0.1 * s, -0.1 * s):
        gaps = crease_offset_gaps(surface, d)
        blends = crease_blends(surface, d, 1e-6 * size)
        assert set(blends.edges) == set(gaps.gap_edges) and len(blends.skipped) == 0
        if len(blends.edges) == 0:
            continue
        assert blends.max_error <= 1e-6 * size
        shell = build_shell(blends.description)
        assert BRepCheck_Analyzer(shell).IsValid()
        inner, _ = _face_samples(shell)  # blends and corner pieces
        dist = _distances(inner, base)
        assert np.abs(dist - abs(d)).max() <= blends.max_error + 1e-9 * size
        # the blends' long boundaries (not the corner pieces') lie on the offset
        from dataclasses import replace

        from lnsurf_cad.faces import compact

        strip = compact(replace(blends.description, blocks=blends.description.blocks[:1],
                                edge_degenerate=None))
        _, rims = _face_samples(build_shell(strip))
        offset = build_shell(surface.offset(d).to_shell_description("offset"))
        assert _distances(rims, offset).max() <= blends.max_error + 1e-9 * size
        if make is _box:  # eight corners, each a sphere piece: the blends close up
            assert blends.corners == 8 and blends.open_corners == 0
            uses = np.bincount(np.concatenate(
                [b.loop_edges.ravel() for b in blends.description.blocks]))
            arcs = uses[uses > 0]
            assert len(blends.description.boundary_edges) == 24  # the 12 blends' long sides
            assert (arcs <= 2).all()
