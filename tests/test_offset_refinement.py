"""Approximated offset faces refined to ``--offset-tol`` (``ln/offset_approx.py``).

On ``fuze.obj`` (a real mesh made by others: 926 fallback elements) one (10, 10) face per
sub-patch left faces of elements with a regular offset up to 4.5e-6 × size off x + d·N̂,
above the default tolerance of 1e-6.  Those faces are now degree-10 B-splines with 2-16
uniform spans and the same four sides."""

from __future__ import annotations

import os

import numpy as np
import pytest

from lnsurf_cad.bspline import BSplineSurface
from lnsurf_cad.ln.build import interpolate_ln
from lnsurf_cad.ln.offset import offset_family
from lnsurf_cad.ln.offset_approx import DEG
from lnsurf_cad.ln.offset_shell import approximate_part
from lnsurf_cad.mesh import read_mesh

HERE = os.path.dirname(os.path.abspath(__file__))
FUZE = os.path.join(os.path.dirname(HERE), "samples", "real", "fuze.obj")


@pytest.fixture(scope="module")
def fuze_offsets():
    surface = interpolate_ln(read_mesh(FUZE))
    size = surface.bbox_diagonal()
    fam = offset_family(surface)
    d = 0.01 * size
    return surface, size, fam.at(d), fam.at(d, approx_tol=np.inf)


def _regular_errors(off, size):
    part = approximate_part(off)
    regular = ~np.isin(part.elements, off.self_intersections())
    return part, part.faces.error[regular] / size


def test_faces_of_regular_offsets_meet_the_tolerance(fuze_offsets):
    _surface, size, off, unrefined = fuze_offsets
    _p0, before = _regular_errors(unrefined, size)
    assert before.max() > 1e-6  # one face per sub-patch does not reach it here
    part, after = _regular_errors(off, size)
    assert after.max() <= 1e-6
    assert sum(len(r.face) for r in part.faces.refined) >= int((before > 1e-6).sum())
    assert {r.spans for r in part.faces.refined} <= {2, 4, 8, 16}
    # where the offset is singular no smooth face follows it: those faces are not refined
    refined_elements = part.elements[np.concatenate([r.face for r in part.faces.refined]) // 3]
    singular = off.self_intersections()
    assert len(singular) and not np.isin(refined_elements, singular).any()


def _spline(r, k):
    knots, mults = r.knots
    return BSplineSurface(r.poles[k], None, knots, mults, knots, mults, DEG, DEG)


def test_refined_faces_keep_the_sides_they_share(fuze_offsets):
    """The sides of a refined face are its Bézier face's sides (shared with the
    neighbours and the edges of the shell), only written with interior knots."""
    from lnsurf_cad.bernstein import bernstein_1d

    _surface, size, off, _u = fuze_offsets
    part = approximate_part(off)
    flat = part.faces.poles.reshape(-1, DEG + 1, DEG + 1, 3)
    t = np.linspace(0.0, 1.0, 37)
    B = bernstein_1d(DEG, t)
    worst = 0.0
    for r in part.faces.refined:
        for k, f in enumerate(r.face[:40]):
            sp = _spline(r, k)
            P = flat[f]
            for uv, side in (((t, 0 * t), P[:, 0]), ((0 * t, t), P[0, :]),
                             ((0 * t + 1, t), P[DEG, :]), ((t, 0 * t + 1), P[:, DEG])):
                got, _du, _dv = sp.d1(np.stack(uv, axis=1))
                worst = max(worst, float(np.abs(got - B @ side).max()))
    assert worst <= 1e-12 * size
    # and the shell's faces meet its edges: the refined faces evaluated by their knots
    # (the gap measure read every face as one Bézier span, 8e-3 × size here)
    from lnsurf_cad.checks import shell_edge_gap

    assert shell_edge_gap(off.to_shell_description()) <= 1e-8  # (measured 1.7e-9)


def test_occt_evaluates_the_refined_faces_as_the_core(fuze_offsets):
    pytest.importorskip("OCP")
    from OCP.BRepCheck import BRepCheck_Analyzer
    from OCP.Geom import Geom_BSplineSurface

    from lnsurf_cad.occ.shell import build_shell, face_surfaces

    _surface, size, off, _u = fuze_offsets
    part = approximate_part(off)
    shell = build_shell(off.to_shell_description())
    assert BRepCheck_Analyzer(shell).IsValid()
    refined = [(r, k) for r in part.faces.refined for k in range(len(r.face))]
    centres = np.array([r.poles[k].reshape(-1, 3).mean(axis=0) for r, k in refined])
    rng = np.random.default_rng(3)
    uv = rng.random((25, 2))
    found, worst = 0, 0.0
    for _face, surf in face_surfaces(shell):
        if not isinstance(surf, Geom_BSplineSurface) or surf.NbUKnots() <= 2:
            continue
        bs = surf
        poles = np.array([[bs.Pole(i, j).Coord() for j in range(1, bs.NbVPoles() + 1)]
                          for i in range(1, bs.NbUPoles() + 1)])
        r, k = refined[int(np.argmin(np.linalg.norm(centres - poles.reshape(-1, 3).mean(0),
                                                    axis=1)))]
        ours = _spline(r, k).d1(uv)[0]
        occ = np.array([bs.Value(u, v).Coord() for u, v in uv])
        worst = max(worst, float(np.abs(occ - ours).max()))
        found += 1
    assert found == len(refined) and worst <= 1e-12 * size
