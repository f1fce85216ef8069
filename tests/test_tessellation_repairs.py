"""Repairs for what CAD tessellators leave at degenerate spots (found on OCCT tessellations
of ``samples/occ/shell1.brep`` and ``wing.brep``): given normals edge-on to their faces,
fold-over slivers next to good normals, knots of folded faces and caps, strips of needles
without normals.  Every case runs under a random similarity."""

from __future__ import annotations

import numpy as np
import pytest
from shapes import random_similarity

from lnsurf_cad.mesh import Mesh, clean_mesh, wedges_of
from lnsurf_cad.mesh.normals import estimate_normals
from lnsurf_cad.mesh.slivers import fold_over_faces


def _cap(R=10.0, tangle=False, polar=(0.1, 0.2)):
    """Vertices, faces and exact normals of two rings of a fan on a sphere of radius R;
    ``tangle`` moves the first inner-ring vertex past its neighbour (a fold-over knot)."""
    def on_sphere(polar, az):
        return R * np.stack([np.sin(polar) * np.cos(az), np.sin(polar) * np.sin(az),
                             np.cos(polar) + 0 * az], axis=-1)
    az1 = np.radians(60.0 * np.arange(6))
    if tangle:
        az1[0] = np.radians(75.0)
    az2 = np.radians(30.0 * np.arange(12))
    V = np.concatenate([[[0, 0, R]], on_sphere(polar[0], az1), on_sphere(polar[1], az2)])
    c, r1, r2 = 0, 1 + np.arange(6), 7 + np.arange(12)
    F = [[c, r1[i], r1[(i + 1) % 6]] for i in range(6)]
    for i in range(6):
        a, b = r1[i], r1[(i + 1) % 6]
        p, q, s = r2[2 * i], r2[2 * i + 1], r2[(2 * i + 2) % 12]
        F += [[a, p, q], [a, q, b], [b, q, s]]
    return V, np.array(F), V / R


def _moved(V, N, seed):
    Rm, t, s = random_similarity(seed)
    return s * V @ Rm.T + t, N @ Rm.T, Rm


@pytest.mark.parametrize("seed", [0, 1])
def test_given_normal_edge_on_to_all_its_faces_is_replaced(seed):
    """OCCT gives the derivative direction at a collapsed corner of a CAD face: a normal
    perpendicular to every face around the vertex (shell1.brep: 86-90°)."""
    V, F, N = _cap(polar=(0.01, 0.02))  # faces within 1.2° of the pole's plane
    N = N.copy()
    N[0] = np.array([1.0, 0.0, 0.05]) / np.hypot(1.0, 0.05)  # 87° off: edge-on, < 90° from all
    V, N, Rm = _moved(V, N, seed)
    m = clean_mesh(Mesh.from_arrays(V, F, N))
    pole = m.corner_normals[F == 0]
    assert np.degrees(np.arccos(np.clip(pole @ (Rm @ [0, 0, 1.0]), -1, 1))).max() < 2.0
    assert any("edge-on" in n and "vertex 0" in n for n in m.notes), m.notes
    other = m.corner_normals[F != 0]
    np.testing.assert_allclose(other, N[F[F != 0]], atol=1e-12)  # the others are kept


@pytest.mark.parametrize("seed", [0, 1])
def test_fold_over_sliver_does_not_turn_the_good_normals_at_its_corners(seed):
    """A face folded over its neighbours is the anomaly, not the exact normals at its
    corners; before, the pole's normal was replaced and turned towards the cone around a
    face and its reverse, 90° off the surface."""
    V, F, N = _cap(tangle=True)
    assert fold_over_faces(V, F)[0]
    V, N, _ = _moved(V, N, seed)
    m = clean_mesh(Mesh.from_arrays(V, F, N))
    kept = m.faces.ravel()
    np.testing.assert_allclose(m.corner_normals.reshape(-1, 3), N[kept], atol=1e-12)
    assert not any("given normal" in n for n in m.notes), m.notes


@pytest.mark.parametrize("seed", [0, 1])
def test_knot_of_folded_faces_is_triangulated_again_and_interpolated(seed):
    from lnsurf_cad.ln.build import BAD_STATUS, interpolate_ln
    from lnsurf_cad.ln.retriangulate import knot_faces, retriangulate_knots

    V, F, N = _cap(tangle=True)
    V, N, _ = _moved(V, N, seed)
    m = clean_mesh(Mesh.from_arrays(V, F, N))
    wedge, _ = wedges_of(m)
    faces, cn, _, knots, replaced = retriangulate_knots(
        m.vertices, m.faces, m.corner_normals, wedge)
    assert knots == 1 and replaced >= 3 and len(faces) == len(F)
    assert not knot_faces(m.vertices, faces).any()
    assert not fold_over_faces(m.vertices, faces).any()
    assert set(np.unique(faces)) == set(range(len(V)))  # every vertex kept
    np.testing.assert_allclose(cn.reshape(-1, 3), N[faces.ravel()], atol=1e-12)
    s = interpolate_ln(m)
    assert s.info["knots_retriangulated"] == 1
    assert any("knot" in n for n in s.notes)
    from lnsurf_cad.checks import measure_ln

    ex = measure_ln(s)
    assert ex.interpolation_error <= 1e-12  # (relative to the size)
    assert ex.normal_angle <= 1e-9 and ex.g1_angle <= 1e-8
    assert not np.isin(s.status, BAD_STATUS).any()


def _needle_strip(nb=9, nt=31, L=10.0, arc=np.pi, seed=0):
    """A half cylinder (radius 1) tessellated as a ruled face is: vertices on its two end
    arcs only, unevenly spaced, joined by needles along the rulings."""
    rng = np.random.default_rng(seed)
    tb = np.sort(np.r_[0, rng.random(nb - 2) * arc, arc])
    tt = np.sort(np.r_[0, rng.random(nt - 2) * arc, arc])
    V = np.concatenate([np.stack([np.cos(tb), np.sin(tb), 0 * tb], 1),
                        np.stack([np.cos(tt), np.sin(tt), L + 0 * tt], 1)])
    F, i, j = [], 0, 0
    while i < nb - 1 or j < nt - 1:
        if j == nt - 1 or (i < nb - 1 and tb[i + 1] < tt[j + 1]):
            F.append([i, i + 1, nb + j])
            i += 1
        else:
            F.append([i, nb + j + 1, nb + j])
            j += 1
    true = V.copy()
    true[:, 2] = 0.0
    return V, np.array(F), true


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_estimated_normals_on_a_strip_of_needles(seed):
    """The quadric refinement is not trusted where the ring has no spread across the
    strip (it gave median errors of 82-84° here, and 49.5° on OCCT's wing)."""
    V, F, true = _needle_strip(seed=seed)
    Rm, t, s = random_similarity(seed)
    N = estimate_normals(s * V @ Rm.T + t, F)
    err = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", N, true @ Rm.T), -1, 1)))
    assert np.median(err) < 3.0 and err.max() < 20.0, (np.median(err), err.max())
