"""Repairs for what CAD tessellators leave at degenerate spots (found on OCCT tessellations
of ``samples/occ/shell1.brep`` and ``wing.brep``): given normals edge-on to their faces,
fold-over slivers next to good normals, knots of folded faces and caps, strips of needles
without normals.  Every case runs under a random similarity."""

from __future__ import annotations

import os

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


def _per_corner(V, F, CN):
    """One vertex per face corner, as a CAD system's export writes them."""
    return V[F].reshape(-1, 3), np.arange(3 * len(F)).reshape(-1, 3), CN.reshape(-1, 3)


@pytest.mark.parametrize("seed", [0, 1])
def test_stray_normal_of_one_side_joins_the_side_that_fits_its_faces(seed):
    """OCCT's normal at the collapsed corner of a CAD face is arbitrary (shell1.brep: four
    of eight nodes at one point 24-60° off the plane every face there lies in).  The side
    of faces with that normal joins the other side: no false crease, the exact normal."""
    V, F, N = _cap()
    CN = N[F].copy()
    stray = np.array([np.sin(np.radians(40)), 0.0, np.cos(np.radians(40))])
    CN[:2, 0] = stray  # the pole's corners of two neighbouring faces: 40° off
    V, N, Rm = _moved(V, N, seed)
    CN = CN @ Rm.T
    m = clean_mesh(Mesh.from_arrays(*_per_corner(V, F, CN)))
    assert any("false crease is gone" in n for n in m.notes), m.notes
    assert not any(n.startswith("creases") for n in m.notes), m.notes
    pole = m.corner_normals[np.all(np.isclose(m.vertices[m.faces], V[0], atol=1e-9), axis=-1)]
    assert len(pole) == 6
    np.testing.assert_allclose(pole, np.broadcast_to(Rm @ [0, 0, 1.0], pole.shape), atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1])
def test_real_crease_keeps_both_sides(seed):
    """A ridge (two planes at 120°): each side's normal fits its own faces and is 60° from
    the other's, so nothing is joined."""
    x, y = np.meshgrid(np.linspace(-2, 2, 5), np.linspace(0, 2, 3), indexing="ij")
    V = np.stack([x.ravel(), y.ravel(), -np.tan(np.radians(30)) * np.abs(x.ravel())], 1)
    idx = np.arange(15).reshape(5, 3)
    F = np.array([t for i in range(4) for j in range(2) for t in
                  ([idx[i, j], idx[i + 1, j], idx[i + 1, j + 1]],
                   [idx[i, j], idx[i + 1, j + 1], idx[i, j + 1]])])
    side = np.sign(V[F].mean(axis=1)[:, 0])
    fn = np.stack([-side * np.sin(np.radians(30)), 0 * side,
                   np.full_like(side, np.cos(np.radians(30)))], 1)
    CN = np.repeat(fn[:, None], 3, axis=1)
    Rm, t, s = random_similarity(seed)
    m = clean_mesh(Mesh.from_arrays(*_per_corner(s * V @ Rm.T + t, F, CN @ Rm.T)))
    assert not any("false crease" in n for n in m.notes), m.notes
    assert any(n.startswith("creases: 2 edges, 3 vertices") for n in m.notes), m.notes


def test_exact_normals_next_to_caps_of_a_cad_tessellation_are_kept():
    """A cap's normal is rounding, and its corner of nearly 180° outweighed the other
    faces: on OCCT's tessellation of shell1.brep a cap of 179.3° had the exact normals of
    two smooth vertices replaced, 57° off every other face around them.  Now every vertex
    whose copies carry one normal keeps it."""
    pytest.importorskip("OCP")
    import os

    from scipy.spatial import cKDTree

    from lnsurf_cad.occ import tessellate
    from lnsurf_cad.occ.sampling import read_shape

    path = os.path.join(os.path.dirname(__file__), "..", "samples", "occ", "shell1.brep")
    raw = tessellate(read_shape(path), 0.01, 0.5)
    m = clean_mesh(raw)
    size = np.linalg.norm(np.ptp(raw.vertices, axis=0))
    copies = cKDTree(raw.vertices).query_ball_point(m.vertices, 1e-9 * size)
    changed = 0
    for v, js in enumerate(copies):
        given = raw.normals[js]
        if (given @ given[0]).min() < np.cos(np.radians(0.5)):
            continue  # a crease or a singular point: several normals
        mine = m.corner_normals[m.faces == v]
        changed += int((mine @ given[0]).min() < np.cos(np.radians(1.0)))
    assert changed == 0
    assert any("false crease is gone" in n for n in m.notes), m.notes


def test_vertices_inserted_on_unusable_edges_raise_the_exact_share(monkeypatch):
    """bug28366_fuselage.stp (samples/real) as OCCT tessellates it: smooth edges whose LN
    cubic runs backwards next to fallback elements get a vertex on their curve; the
    exact share rises (measured 25.2 → 33.6 %, 36 vertices) with no fold, every input vertex and
    normal is kept, and the surface stays G¹."""
    pytest.importorskip("OCP")
    import lnsurf_cad.ln.build as build
    from lnsurf_cad.checks import measure_ln
    from lnsurf_cad.mesh import clean_mesh
    from lnsurf_cad.occ import tessellate
    from lnsurf_cad.occ.sampling import read_shape

    path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                        "samples", "real", "bug28366_fuselage.stp")
    mesh = clean_mesh(tessellate(read_shape(path), 0.01, 0.5))
    with_splits = build.interpolate_ln(mesh)
    monkeypatch.setattr(build, "EDGE_SPLIT_ROUNDS", 0)
    without = build.interpolate_ln(mesh)
    assert with_splits.exact_area_share() >= without.exact_area_share() + 0.05
    assert with_splits.info["inserted_vertices"] > without.info["inserted_vertices"]
    n = len(mesh.vertices)
    assert np.array_equal(with_splits.vertices[:n], np.asarray(mesh.vertices, float))
    ex = measure_ln(with_splits)
    assert ex.interpolation_error <= 1e-12 and ex.normal_angle <= 1e-10
    assert ex.g1_angle <= 1e-8 and ex.position_gap <= 1e-12


@pytest.mark.parametrize("seed", [0, 1])
def test_fatter_flips_remove_a_cap_and_keep_vertices_normals_and_creases(seed):
    """The last resort's flips (``ln.build._fold_flips``): a cap of 177.7° on a gently
    curved sheet gets the flip of its long edge, which makes the smallest angle of the
    pair grow from 3° to 26°; vertices and the normal at every vertex are kept, and a
    crease edge is never flipped."""
    from lnsurf_cad.mesh.slivers import fatter_flips, smallest_angles

    V = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [1.0, 0.02, 0.0], [1.0, -1.0, 0.0]])
    V[:, 2] = 0.05 * (V[:, 0] ** 2 + V[:, 1] ** 2)  # a paraboloid, normals from it
    N = np.stack([-0.1 * V[:, 0], -0.1 * V[:, 1], np.ones(4)], axis=1)
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    V, N, _ = _moved(V, N, seed)
    F = np.array([[0, 1, 2], [0, 3, 1]])  # the cap (angle at vertex 2) and its neighbour
    cn = N[F]
    wedge = F.copy()  # one side per vertex: no crease
    before = np.degrees(smallest_angles(V, F).min())
    faces, cn2, _, n = fatter_flips(V, F, cn, wedge, targets=np.array([0]))
    assert n == 1 and before < 3.1
    assert sorted(map(sorted, faces.tolist())) == [[0, 2, 3], [1, 2, 3]]
    assert np.degrees(smallest_angles(V, faces).min()) > 25.0
    np.testing.assert_array_equal(cn2, N[faces])  # each corner keeps its vertex's normal
    crease = wedge.copy()
    crease[1, 0] = 4  # vertex 0 on two sides of a crease: edge (0, 1) is a crease
    _, _, _, n = fatter_flips(V, F, cn, crease, targets=np.array([0]))
    assert n == 0


def _stl_of_real_part(name, tmp_path):
    """OCCT's tessellation (0.01, 0.5) of a STEP part of ``samples/real`` and that mesh
    written as STL (no normals) and read back (cleaned, normals estimated)."""
    pytest.importorskip("OCP")
    import trimesh

    from lnsurf_cad.mesh import read_mesh
    from lnsurf_cad.occ import tessellate
    from lnsurf_cad.occ.sampling import read_shape

    here = os.path.dirname(os.path.abspath(__file__))
    occ = tessellate(read_shape(os.path.join(os.path.dirname(here), "samples", "real", name)),
                     0.01, 0.5)
    path = tmp_path / "part.stl"
    trimesh.Trimesh(occ.vertices, occ.faces, process=False).export(path)
    return occ, clean_mesh(read_mesh(str(path)))


def test_flat_sides_of_an_stl_part_keep_their_plane_normal(tmp_path):
    """STL of a CAD part (no normals): the fit of the estimated normals for the edge curves
    (``mesh/normal_fit.py``) moved the normals of sides whose faces all lie in one plane,
    by up to 4.8° on ``featuretype.STEP`` written as STL; the planes became curved needles
    and caps, and 9 elements folded.  Flat sides now keep their estimate, exactly the
    plane's normal, while the curved sides are still fitted."""
    from lnsurf_cad.mesh.normals import face_unit_normals

    _occ, m = _stl_of_real_part("featuretype.STEP", tmp_path)
    assert m.normals_estimated and any("chosen for the edge curves" in n for n in m.notes)
    wedge, n_w = wedges_of(m)
    fn = face_unit_normals(np.asarray(m.vertices, float), m.faces)
    cn = m.face_corner_normals()
    flat_sides = moved_curved = 0
    for w in range(n_w):
        f, k = np.nonzero(wedge == w)
        if np.linalg.norm(fn[f] - fn[f[0]], axis=1).max() < 1e-9:  # faces in one plane
            flat_sides += 1
            assert np.linalg.norm(cn[f, k] - fn[f[0]], axis=1).max() < 1e-9  # (radians)
        elif (np.abs(cn[f, k] - m.normal_estimate[f, k]) > 1e-9).any():
            moved_curved += 1
    assert flat_sides > 50 and moved_curved > 0


def test_lone_cap_on_a_real_crease_keeps_its_side(tmp_path):
    """STL of ``ec_soapbox-A.stp``: at four vertices of a fillet's rim the plane's side is a
    single face with a 167° corner (a cap) whose edges there are creases (111–123° to the
    fillet's faces).  The rule for a scan's noisy caps joined the two sides, and the one
    estimated normal was 48° from both of OCCT's normals there.  A cap whose face continues
    flat across its opposite edge is a real side and stays one: every estimated normal is
    now within 15° of OCCT's normal of its face at that node (measured 11.3°)."""
    from scipy.spatial import cKDTree

    occ, m = _stl_of_real_part("ec_soapbox-A.stp", tmp_path)
    assert m.normals_estimated
    # OCCT's normals at each node: one per face around it (per-corner)
    occ_cn = np.asarray(occ.face_corner_normals(), float)
    nodes = np.asarray(occ.vertices, float)
    size = np.linalg.norm(np.ptp(nodes, axis=0))
    at_node = [[] for _ in range(len(nodes))]
    for f, tri in enumerate(occ.faces):
        for k in range(3):
            at_node[tri[k]].append(occ_cn[f, k])
    points = np.asarray(m.vertices, float)[m.faces].reshape(-1, 3)
    near = cKDTree(nodes).query_ball_point(points, 1e-6 * size)  # OCCT's copies of a node
    cn = m.face_corner_normals().reshape(-1, 3)
    worst = 0.0
    for c, copies in zip(cn, near, strict=True):
        cos = max(float(np.dot(c, t)) for i in copies for t in at_node[i])
        worst = max(worst, float(np.degrees(np.arccos(min(cos, 1.0)))))
    assert 1.0 < worst < 15.0  # (the estimates are not exact; the joined sides gave 48.6°)
