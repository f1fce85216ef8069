"""LINNOR with split facets (issue 12): exactly G¹ on meshes with inconsistent even points.

Every claim is measured twice: on the core's Bézier nets (``measure_linnor``, which also
samples the inner edges of the split facets) and from outside, on the STEP file read
back by OCCT (vertices, normals at the face corners, normal angle across every shared
edge with BRepLProp, BRepCheck), under random similarities.  The plain variant
(``split="none"``, Peters' one patch per facet) shows the defect on the same meshes, so
the tests can fail.
"""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest
from linnor_meshes import SPLIT_CASES, egg_quarter
from shapes import random_similarity
from test_linnor import ALL, make_mesh

from lnsurf_cad.bernstein import tri_basis
from lnsurf_cad.linnor import enclosed_volume, interpolate_linnor, measure_linnor
from lnsurf_cad.linnor.split import piece_corners

G1_SPLIT = 1e-10  # rad, the bound, on the STEP read back by OCCT


def _exact_core(s, what):
    m = measure_linnor(s)
    assert m.interpolation_error <= 1e-12, (what, m)
    assert m.normal_angle <= 1e-10, (what, m)
    assert m.g1_angle <= 1e-11, (what, m)
    assert m.position_gap <= 1e-12, (what, m)
    assert m.boundary_normal_angle <= 1e-10, (what, m)
    assert m.min_orientation > 0, (what, m)
    return m


def _step_corner_figures(shape, V, N):
    """(max |face(uv of vertex) − P| / size, max normal angle at the face corners that are
    mesh vertices, mesh vertices not found among the STEP's vertices), all evaluated by
    OCCT on the faces read from the file."""
    from OCP.BRep import BRep_Tool
    from OCP.BRepAdaptor import BRepAdaptor_Surface
    from OCP.BRepLProp import BRepLProp_SLProps
    from OCP.TopAbs import TopAbs_FACE, TopAbs_REVERSED, TopAbs_VERTEX
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS
    from scipy.spatial import cKDTree

    size = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
    tree = cKDTree(V)
    found = np.zeros(len(V), dtype=bool)
    pos, ang = 0.0, 0.0
    exp = TopExp_Explorer(shape, TopAbs_FACE)
    while exp.More():
        face = TopoDS.Face_s(exp.Current())
        sign = -1.0 if face.Orientation() == TopAbs_REVERSED else 1.0
        props = BRepLProp_SLProps(BRepAdaptor_Surface(face), 1, 1e-12)
        vx = TopExp_Explorer(face, TopAbs_VERTEX)
        while vx.More():
            vert = TopoDS.Vertex_s(vx.Current())
            p = BRep_Tool.Pnt_s(vert)
            d, i = tree.query([p.X(), p.Y(), p.Z()])
            vx.Next()
            if d > 1e-6 * size:  # the centre of a split facet
                continue
            found[i] = True
            uv = BRep_Tool.Parameters_s(vert, face)
            props.SetParameters(uv.X(), uv.Y())
            x = props.Value()
            pos = max(pos, float(np.linalg.norm(np.array([x.X(), x.Y(), x.Z()]) - V[i])))
            n = props.Normal()
            n = sign * np.array([n.X(), n.Y(), n.Z()])
            ang = max(ang, float(2 * np.arctan2(np.linalg.norm(n - N[i]),
                                                np.linalg.norm(n + N[i]))))
        exp.Next()
    return pos / size, ang, int((~found).sum())


def _read_back(desc, path):
    """The shell built by OCCT and the body read back from the STEP the command line
    writes (native writer, 17 digits: OCCT's writer keeps 12, which moves poles by
    1e-13 of the coordinates and shows as ~1e-9 rad far from the origin)."""
    from OCP.BRepCheck import BRepCheck_Analyzer

    from lnsurf_cad import occ
    from lnsurf_cad.step_writer import write_step_native

    shell = occ.build_shell(desc)
    assert BRepCheck_Analyzer(shell).IsValid()
    write_step_native([desc], path)
    ((_, shape),) = occ.read_step(path)
    assert BRepCheck_Analyzer(shape).IsValid()
    return shell, shape


@pytest.mark.parametrize("name", sorted(SPLIT_CASES))
def test_split_is_g1_through_step(name, tmp_path):
    """Plain LINNOR has a G¹ defect on these meshes; split where needed it has none, as
    OCCT measures it on the STEP (every facet and piece its own face, so that every
    patch edge is an edge of the file), under two random similarities."""
    pytest.importorskip("OCP")
    from lnsurf_cad.preview.step_source import _Topology, measure_g1

    for seed in (11, 12):
        m = make_mesh(SPLIT_CASES[name](), random_similarity(seed))
        plain = interpolate_linnor(m, split="none")
        assert len(plain.inconsistent_vertices) > 0
        assert measure_linnor(plain).g1_angle > 1e-6
        s = interpolate_linnor(m)
        assert 0 < s.n_split <= len(plain.inconsistent_vertices)
        assert len(s.inconsistent_vertices) == 0
        assert any("split into cubic pieces" in n for n in s.notes)
        _exact_core(s, (name, seed))
        size = s.bbox_diagonal()
        for merge in (False, True):
            desc = s.to_shell_description(merge_grids=merge)
            shell, back = _read_back(desc, tmp_path / f"{seed}_{merge}.step")
            g1, gap, _, n_edges = measure_g1(_Topology(back), size)
            assert n_edges > 0
            assert g1 <= G1_SPLIT, (name, seed, merge, g1)
            assert gap <= 1e-11, (name, seed, merge, gap)
            if not merge:
                pos, ang, missing = _step_corner_figures(back, s.vertices, s.normals)
                assert missing == 0 and pos <= 1e-12 and ang <= 1e-10, (pos, ang, missing)
        # and the same edges on the plain surface through the same file path show the defect
        desc = plain.to_shell_description(merge_grids=False)
        _, back = _read_back(desc, tmp_path / f"{seed}_plain.step")
        assert measure_g1(_Topology(back), size)[0] > 1e-6


def test_split_only_where_needed():
    """Meshes whose systems are all consistent are not split (Table 1 shapes, grids on
    quadrics): the surface is Peters' one patch per facet and grids still merge."""
    for name, make in ALL.items():
        s = interpolate_linnor(make_mesh(make(), random_similarity(21)))
        assert s.n_split == 0, name
        assert not any("split" in n for n in s.notes), name
    # on the egg the split facets are few: each opens the cycles of up to 3 (4) points
    m = make_mesh(egg_quarter())
    bad = len(interpolate_linnor(m, split="none").inconsistent_vertices)
    s = interpolate_linnor(m)
    assert bad == 35 and s.n_split <= bad / 2
    note = next(n for n in s.notes if "split into cubic pieces" in n)
    assert note.startswith(f"{s.n_split} facet(s) split") and "35 data point(s)" in note


def test_split_reproduces_consistent_triangles():
    """Split where nothing forces it ("all"), a triangle's three pieces are the plain
    cubic patch (f* from its restriction, (S3) already satisfied)."""
    for name in ("icosahedron", "octahedron", "icosahedron cap"):
        m = make_mesh(ALL[name](), random_similarity(31))
        plain = interpolate_linnor(m, split="none")
        s = interpolate_linnor(m, split="all")
        assert s.n_split == s.n_triangles == plain.n_triangles
        _exact_core(s, name)
        rst = np.array([[0.6, 0.3, 0.1], [0.2, 0.2, 0.6], [0.1, 0.8, 0.1]])
        corners = piece_corners(3)  # (3, 3, 3): facet barycentrics of the piece corners
        for p in range(3):
            parent = rst @ corners[p]
            want = np.einsum("mk,tkd->tmd", tri_basis(3, parent), plain.tri_patches)
            got = np.einsum("mk,tkd->tmd", tri_basis(3, rst), s.tri_pieces[:, p])
            assert np.abs(got - want).max() <= 1e-12 * s.bbox_diagonal()


def test_measure_sees_a_broken_piece():
    """The inner edges are measured: one moved edge coefficient shows as a G¹ defect."""
    from dataclasses import replace

    s = interpolate_linnor(make_mesh(egg_quarter()))
    assert measure_linnor(s).g1_angle <= 1e-11
    pieces = s.tri_pieces.copy()
    pieces[0, 1, 4] += 1e-3 * s.bbox_diagonal()  # b_111 of one piece
    assert measure_linnor(replace(s, tri_pieces=pieces)).g1_angle > 1e-5


def test_split_closed_solid_volume(tmp_path):
    """The closed cube sphere: a valid solid whose OCCT volume is the exact one."""
    pytest.importorskip("OCP")
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    from lnsurf_cad import occ

    s = interpolate_linnor(make_mesh(SPLIT_CASES["cube sphere (quads, 3- and 4-valent)"]()))
    assert s.n_split > 0 and s.is_closed
    shell, _ = _read_back(s.to_shell_description(), tmp_path / "cs.step")
    solid = occ.make_solid(shell, outward=s.facet_volume() > 0)
    props = GProp_GProps()
    BRepGProp.VolumeProperties_s(solid, props, 1e-10)
    exact = enclosed_volume(s)
    assert props.Mass() == pytest.approx(exact, rel=1e-8)
    # the ellipsoid's volume within the interpolation error of 96 patches
    assert exact == pytest.approx(4 / 3 * np.pi * 1.0 * 1.3 * 0.8, rel=5e-3)


def test_cli_linnor_split(tmp_path):
    """``lnsurf-cad interpolate --method linnor``: split by default, reported, G¹ from
    the summary's measurement; ``--linnor-split none`` gives Peters' surface and its
    defect."""
    V, F, N = egg_quarter()
    obj = tmp_path / "egg.obj"
    obj.write_text("".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in V.tolist())
                   + "".join(f"vn {x!r} {y!r} {z!r}\n" for x, y, z in N.tolist())
                   + "".join(f"f {a + 1}//{a + 1} {b + 1}//{b + 1} {c + 1}//{c + 1}\n"
                             for a, b, c in F))

    def run(*extra):
        out = tmp_path / "out.step"
        r = subprocess.run([sys.executable, "-m", "lnsurf_cad.cli", "interpolate", str(obj),
                            "-o", str(out), "--method", "linnor", *extra],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        g1 = float(r.stdout.split("G1 angle")[1].split()[0])
        return r.stdout, g1

    so, g1 = run()
    assert g1 <= 1e-11
    cut = re.search(r"(\d+) facet\(s\) split into cubic pieces", so)
    line = re.search(r"patches +(\d+) bicubic, (\d+) cubic triangles; split into cubic "
                     r"pieces: 0 quad\(s\), (\d+) triangle\(s\)", so)
    assert cut and line, so
    assert int(line[3]) == int(cut[1]) > 0 and int(line[2]) + int(line[3]) == len(F)
    so, g1 = run("--linnor-split", "none")
    assert "split into cubic pieces" not in so and g1 > 1e-5 and "inconsistent" in so
