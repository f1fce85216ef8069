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
