"""Normals chosen for the edge curves (``lnsurf_cad.mesh.normal_fit``): within the
tolerance, only for estimated normals by default, and they make the LN edge cubics run
forward where the estimate does not."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from lnsurf_cad.mesh import read_mesh
from lnsurf_cad.mesh.normal_fit import ESTIMATED_NORMAL_TOL

HERE = os.path.dirname(os.path.abspath(__file__))
SAMPLES = os.path.join(os.path.dirname(HERE), "samples")
BUNNY = os.path.join(SAMPLES, "real", "bunny_ipc.ply")


def _angles(a, b):
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1),
                                 np.einsum("...d,...d->...", a, b)))


def _ln_forward_share(mesh) -> float:
    from lnsurf_cad.ln.build import _State

    st = _State(mesh, True)
    return float(st.ln_usable[~st.crease].mean())


def _symmetric_tilt(mesh) -> np.ndarray:
    """|ĉ·(m_a + m_b)| over the face sides (the residual of (N1))."""
    V, F, cn = mesh.vertices, mesh.faces, mesh.face_corner_normals()
    k = np.arange(3)
    c = V[F[:, (k + 1) % 3]] - V[F]
    c /= np.linalg.norm(c, axis=2, keepdims=True)
    return np.abs(np.einsum("fkd,fkd->fk", c, cn + cn[:, (k + 1) % 3])).ravel()


def test_estimated_normals_move_within_the_tolerance_and_edges_run_forward():
    est = read_mesh(BUNNY, normal_tol=0)
    fit = read_mesh(BUNNY)
    assert est.normal_estimate is None and fit.normal_estimate is not None
    assert np.array_equal(est.faces, fit.faces)
    moved = _angles(fit.face_corner_normals(), est.face_corner_normals())
    assert moved.max() <= ESTIMATED_NORMAL_TOL + 1e-9
    assert np.median(moved) > 1.0  # they did move
    assert np.allclose(fit.normal_estimate, est.face_corner_normals())
    # the chords' tilt is more symmetric, and many more LN cubics run forward
    assert np.median(_symmetric_tilt(fit)) < 0.6 * np.median(_symmetric_tilt(est))
    f_est, f_fit = _ln_forward_share(est), _ln_forward_share(fit)
    assert f_fit > f_est + 0.2, (f_est, f_fit)
    assert any("normals changed" in n and "within 20°" in n for n in fit.notes)


def test_tolerance_is_respected_and_given_normals_stay_exact_by_default():
    path = os.path.join(SAMPLES, "ellipsoid_octant.obj")
    given = read_mesh(path)
    assert given.normal_estimate is None
    raw = read_mesh(path, validate=False)
    assert len(given.vertices) == len(raw.vertices)
    assert _angles(given.face_corner_normals(), raw.normals[given.faces]).max() < 1e-12
    loose = read_mesh(path, normal_tol=2.0)  # asked for: given normals may move too
    moved = _angles(loose.face_corner_normals(), given.face_corner_normals())
    assert moved.max() <= 2.0 + 1e-9
    tight = read_mesh(BUNNY, normal_tol=5.0)
    est = read_mesh(BUNNY, normal_tol=0)
    assert _angles(tight.face_corner_normals(), est.face_corner_normals()).max() <= 5.0 + 1e-9


def test_exact_sphere_normals_already_satisfy_the_symmetric_tilt():
    """On a sphere the true normals solve (N1) exactly: the fit must leave them alone
    (a fit that just smooths would move them)."""
    path = os.path.join(SAMPLES, "ellipsoid_octant.obj")
    raw = read_mesh(path, validate=False)
    V = raw.vertices
    c = V.mean(axis=0)  # make it a sphere octant: project onto a sphere about the origin
    r = np.linalg.norm(V, axis=1).mean()
    from lnsurf_cad.mesh import Mesh

    sph = V / np.linalg.norm(V, axis=1, keepdims=True) * r
    n = sph / r
    mesh = Mesh(vertices=sph + 0 * c, normals=n, faces=raw.faces)
    from lnsurf_cad.mesh import clean_mesh

    fit = clean_mesh(mesh, normal_tol=10.0)
    assert _angles(fit.face_corner_normals(), n[fit.faces]).max() < 1e-9


def test_cli_reports_the_change_in_the_summary_and_json(tmp_path):
    pytest.importorskip("OCP")
    import subprocess
    import sys

    out, js = tmp_path / "b.step", tmp_path / "b.json"
    r = subprocess.run([sys.executable, "-m", "lnsurf_cad.cli", "interpolate", BUNNY, "-o",
                        str(out), "--normal-tol", "10", "--summary-json", str(js)],
                       capture_output=True, text=True, cwd=os.path.dirname(HERE))
    assert r.returncode == 0, r.stderr
    figs = json.loads(js.read_text())
    nc = figs["normals_changed"]
    assert nc["vertices"] > 1000 and 5.0 < nc["max_deg"] <= 10.0 + 1e-9
    assert any(line.strip().startswith("normals") and "moved for the edge curves" in line
               for line in r.stderr.splitlines() + r.stdout.splitlines())
    assert figs["elements"]["not_regular"] == 0
