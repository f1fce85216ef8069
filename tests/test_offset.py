"""Exact rational offsets in the core: (38), forward exactness, d = 0, symmetry, invariance."""

import numpy as np
import pytest
from shapes import ellipsoid_patch, icosphere, mesh, random_similarity, saddle_patch, torus_patch

import lnsurf_cad
from lnsurf_cad import bernstein as bz
from lnsurf_cad.checks import shell_edge_gap
from lnsurf_cad.ln.offset import forward_error, offset_family
from lnsurf_cad.ln.sphere import spherical_triangle_patches

SHAPES = {
    "ellipsoid-octant": lambda: ellipsoid_patch(9),
    "torus-outer": lambda: torus_patch(8),
    "saddle": lambda: saddle_patch(9, 0.1),
    "sphere-closed": lambda: icosphere(1, 3.0),
}


def _random_normals(p, spread, seed):
    rng = np.random.default_rng(seed)
    c = rng.normal(size=(p, 3))
    c /= np.linalg.norm(c, axis=1, keepdims=True)
    n = c[:, None, :] + spread * rng.normal(size=(p, 3, 3))
    return n * rng.uniform(0.3, 3.0, size=(p, 3, 1))  # lengths other than 1 too


@pytest.mark.parametrize("spread", [0.05, 0.2, 0.4])
def test_gramian_ellipsoid_patches(spread):
    """|U| = W, identity (38) (ρστ)ᵀQ(ρστ) = ξ², (ρ,σ,τ) ≥ 0, shared edge, collapse."""
    n = _random_normals(500, spread, 7)
    n1, n2, n3 = n[:, 0], n[:, 1], n[:, 2]
    S = spherical_triangle_patches(n1, n2, n3)
    M = np.stack([n1, n2, n3], axis=2)
    Q = np.einsum("pdi,pdj->pij", M, M)  # Gramian
    uvw = np.random.default_rng(0).dirichlet(np.ones(3), 40)
    for key in ("R", "B"):
        U, W = S[key]
        Ue, We = bz.tri_eval(U, uvw, 2), bz.tri_eval(W[..., None], uvw, 2)[..., 0]
        assert np.abs(np.linalg.norm(Ue, axis=-1) / We - 1).max() < 1e-14
        rho = np.linalg.solve(M[:, None], Ue[..., None])[..., 0]
        lhs = np.einsum("pmi,pij,pmj->pm", rho, Q, rho)
        # (38) to 1e-14, up to the round-off of the test's own solve with M (cond(M))
        cond = np.linalg.cond(M)[:, None]
        assert (np.abs(lhs / We**2 - 1) <= 1e-14 * np.maximum(1, cond / 10)).all()
        assert (rho >= -1e-12 * np.abs(rho).max()).all()  # inside the first octant
        assert W.min() > 0
    t = np.linspace(0, 1, 9)
    eR, eB = np.stack([1 - t, 0 * t, t], 1), np.stack([0 * t, 1 - t, t], 1)
    xR = bz.tri_eval(S["R"][0], eR, 2) / bz.tri_eval(S["R"][1][..., None], eR, 2)
    xB = bz.tri_eval(S["B"][0], eB, 2) / bz.tri_eval(S["B"][1][..., None], eB, 2)
    assert np.abs(xR - xB).max() < 1e-13  # R and B share the small circle, same parameter
    e0 = np.stack([1 - t, t, 0 * t], 1)
    xc = bz.tri_eval(S["B"][0], e0, 2) / bz.tri_eval(S["B"][1][..., None], e0, 2)
    a1 = n1 / np.linalg.norm(n1, axis=1, keepdims=True)
    assert np.abs(xc - a1[:, None]).max() < 1e-14  # the biangle's collapsed side


@pytest.mark.parametrize("name", list(SHAPES))
def test_offsets_are_exact_forward(name):
    V, F, N = SHAPES[name]()
    s = lnsurf_cad.interpolate(mesh(V, F, N, random_similarity(11)))
    fam = offset_family(s)
    size = s.bbox_diagonal()
    assert fam.base_error < 1e-13
    for d in (0.0, 0.01 * size, -0.02 * size, 0.3 * size):
        rel, _ = forward_error(fam.at(d), samples=8)
        assert rel <= 1e-12
    desc = fam.at(0.05 * size).to_shell_description()
    assert shell_edge_gap(desc) <= 1e-12
    assert desc.blocks[0].weights.min() > 0  # OCCT needs strictly positive weights
    base = s.to_shell_description()
    assert len(desc.boundary_edges) == len(base.boundary_edges)


@pytest.mark.parametrize("name", list(SHAPES))
def test_single_face_offsets_exact_oriented_and_shared(name):
    """Issue 11 item 1: one trimmed (10, 10) face per sub-patch over the stereographic
    chart. Under a random similarity, on elliptic, hyperbolic and closed data: every
    sub-patch is in that form (positive weights), its points at the chart parameter of a
    base point are x + d n̂ there (≤ 1e-12 × size), the face normal x_u × x_v points along
    the base normal (the chart keeps the orientation, also where the Gauss map reverses
    it), and the faces meet their shared edge curves along their conic pcurves."""
    from lnsurf_cad.bernstein import tri_basis
    from lnsurf_cad.ln.offset_chart import evaluate, face_parameters

    V, F, N = SHAPES[name]()
    s = lnsurf_cad.interpolate(mesh(V, F, N, random_similarity(12)))
    fam = offset_family(s)
    size = s.bbox_diagonal()
    chart = fam.chart
    assert chart.ok.all() and (chart.D > 0).all()
    pn = s.patch_normals[fam.rational].reshape(-1, 3, 3)
    pts = s.patches[fam.rational].reshape(-1, 15, 3)
    rst = np.random.default_rng(4).dirichlet(np.ones(3), size=10)
    uv = face_parameters(chart, pn, rst)
    assert uv.min() > 0 and uv.max() < 1  # the chart rectangle covers the sub-patch
    x = np.einsum("mn,pnd->pmd", tri_basis(4, rst), pts)
    Nf = np.einsum("mk,pkd->pmd", rst, pn)
    n = Nf / np.linalg.norm(Nf, axis=-1, keepdims=True)
    for d in (0.01 * size, -0.02 * size, 0.3 * size):
        assert np.abs(evaluate(chart, d, uv) - (x + d * n)).max() <= 1e-12 * size
    d, h = 0.01 * size, 1e-6
    xu = evaluate(chart, d, uv + [h, 0]) - evaluate(chart, d, uv - [h, 0])
    xv = evaluate(chart, d, uv + [0, h]) - evaluate(chart, d, uv - [0, h])
    assert (np.einsum("pmd,pmd->pm", np.cross(xu, xv), n) > 0).all()
    desc = fam.at(0.05 * size).to_shell_description()
    assert desc.n_faces == 3 * s.n_elements and desc.blocks[0].pcurve_conic is not None
    assert shell_edge_gap(desc) <= 1e-12
    assert desc.edge_degenerate is None or not desc.edge_degenerate.any()


@pytest.mark.parametrize("spread", [0.05, 0.3, 0.8])
def test_chart_faces_of_random_sub_patches(spread):
    """Random quartic sub-patches with random normal triples: the chart faces reproduce
    x + d·N/|N| wherever their weights are positive.  Positive weights need Σ > 0 over
    the whole chart rectangle, i.e. the great circle Σ = 0 away from the rectangle's
    corners; it comes close where the vertex normal lengths differ a lot or the normals
    are nearly coplanar.  Real LN surfaces have length ratios of 1.0-1.3 and 99.9-100 %
    of their sub-patches in this form (benchmarks/bench_offset_faces.py); with the random
    lengths 0.85-1.15 here at least 90 %, the rest keep the two-face form."""
    from lnsurf_cad.bernstein import tri_basis
    from lnsurf_cad.ln.offset_chart import chart_faces, evaluate, face_parameters

    rng = np.random.default_rng(7)
    pn = _random_normals(300, spread, 8)
    pn = pn / np.linalg.norm(pn, axis=-1, keepdims=True) * rng.uniform(0.85, 1.15, (300, 3, 1))
    pts = rng.normal(size=(300, 15, 3))
    chart = chart_faces(pts, pn)
    ok = chart.ok
    assert ok.mean() >= (0.9 if spread <= 0.3 else 0.6)
    assert (chart.D[ok] > 0).all()
    rst = rng.dirichlet(np.ones(3), size=8)
    uv = face_parameters(chart, pn, rst)
    x = np.einsum("mn,pnd->pmd", tri_basis(4, rst), pts)
    Nf = np.einsum("mk,pkd->pmd", rst, pn)
    ref = x + 0.7 * Nf / np.linalg.norm(Nf, axis=-1, keepdims=True)
    err = np.abs(evaluate(chart, 0.7, uv) - ref)[ok].max()
    assert err <= 1e-11 * np.abs(pts).max()


def test_zero_offset_reproduces_base_and_offsets_are_symmetric():
    V, F, N = ellipsoid_patch(8)
    s = lnsurf_cad.interpolate(mesh(V, F, N))
    fam = offset_family(s)
    uvw = np.random.default_rng(3).dirichlet(np.ones(3), 25)
    x0 = fam.at(0.0).evaluate(uvw)
    rst = fam.at(0.0).base_parameters(uvw)
    B = bz.tri_basis(4, rst)
    base = np.einsum("tlqmn,tlnd->tlqmd", B, s.patches)
    size = s.bbox_diagonal()
    assert np.abs(x0 - base).max() <= 1e-13 * size
    d = 0.7
    xp, xm = fam.at(d).evaluate(uvw), fam.at(-d).evaluate(uvw)
    assert np.abs(xp + xm - 2 * x0).max() <= 1e-13 * size
    nrm = s.normal_field(np.eye(3))  # unit normal field at sub-patch corners
    assert np.isfinite(nrm).all()
    assert np.abs(np.linalg.norm(xp - x0, axis=-1) - d).max() <= 1e-13 * size


@pytest.mark.parametrize("seed", [21, 22])
def test_offsets_are_similarity_invariant(seed):
    V, F, N = torus_patch(7)
    s0 = lnsurf_cad.interpolate(mesh(V, F, N))
    R, t, sc = random_similarity(seed)
    s1 = lnsurf_cad.interpolate(mesh(V, F, N, (R, t, sc)))
    d = 0.8
    uvw = np.random.default_rng(5).dirichlet(np.ones(3), 10)
    x0 = offset_family(s0).at(d).evaluate(uvw)
    x1 = offset_family(s1).at(sc * d).evaluate(uvw)
    assert np.abs(sc * x0 @ R.T + t - x1).max() <= 1e-10 * s1.bbox_diagonal()


def test_planar_mesh_is_one_plane_face_offset_by_translation():
    """A plane has linearly dependent normals (no Gramian ellipsoid, Section 5): it is
    written as one trimmed plane face, and its offset is that face translated -- exact."""
    x, y = np.meshgrid(np.linspace(0, 1, 4), np.linspace(0, 1, 4), indexing="ij")
    V = np.stack([x, y, 0 * x], -1).reshape(-1, 3)
    from shapes import grid_faces

    N = np.tile([0.0, 0, 1], (len(V), 1))
    s = lnsurf_cad.interpolate(mesh(V, grid_faces(4, 4), N))
    assert s.exact.all() and len(s.regions) == 1
    base = s.to_shell_description()
    assert base.n_faces == 1 and len(base.planar_faces) == 1
    assert len(base.planar_faces[0].loops) == 1 and len(base.planar_faces[0].loops[0][0]) == 12
    fam = offset_family(s)
    assert len(fam.rational) == 0 and fam.planar.all() and not fam.approximate.any()
    off = fam.at(0.25).to_shell_description("o")
    (pf,) = off.planar_faces
    assert np.allclose(pf.origin[2], 0.25) and np.allclose(off.vertices[:, 2], 0.25)
    assert np.abs(off.edge_poles[..., 2] - 0.25).max() <= 1e-15


def test_large_inner_offset_self_intersects_but_stays_exact():
    """The paper's Figure 13 example: ellipsoid octant (3.5, 5, 7.5), inner offset 6.5."""
    V, F, N = ellipsoid_patch(10)
    s = lnsurf_cad.interpolate(mesh(V, F, N))
    fam = offset_family(s)
    inner = fam.at(-6.5)
    assert forward_error(inner, samples=8)[0] <= 1e-12
    assert len(inner.self_intersections()) > 0  # reported as a warning by the CLI
    assert len(fam.at(0.5).self_intersections()) == 0  # below the smallest radius (1.63)
    # issue 13 item 2: beyond both principal radii the offset Jacobian (1 - dκ₁)(1 - dκ₂)
    # is positive again, and a test of its sign alone found nothing at -17, -20, -100
    radius = 7.5 ** 2 / 3.5  # the largest principal radius on the octant
    for d in (-17.0, -20.0, -100.0, -1.01 * radius):
        assert len(fam.at(d).self_intersections()) == s.n_elements, d
    assert len(fam.at(3.0).self_intersections()) == 0  # outwards: never


def test_offsets_closer_than_d_to_the_surface_are_found():
    """Issue 13 item 7: an offset that is locally regular (1 − d·κ > 0) can still come
    closer than |d| to the surface where it bends back (a thin part): a thin ellipsoid
    (5 × 5 × 1) offset inwards by 0.8 meets the opposite side near the rim.  Every element
    reported has a proven closer base point (checked here by dense sampling), the middle
    of the flat sides (remaining thickness > 0.8) is not reported, and clean offsets report
    nothing."""
    from scipy.spatial import cKDTree

    from lnsurf_cad.ln.offset import _grid_barycentrics

    V, F, N = icosphere(2, 1.0)
    ax = np.array([5.0, 5.0, 1.0])
    V = V * ax
    N = V / ax**2
    s = lnsurf_cad.interpolate(mesh(V, F, N / np.linalg.norm(N, axis=1, keepdims=True)))
    fam = offset_family(s)
    assert len(fam.at(1.0).global_overlaps()) == 0
    off = fam.at(-0.8)
    found = off.global_overlaps()
    local = off.self_intersections()
    assert len(set(found) - set(local)) > 0.2 * s.n_elements  # not seen by the local test
    dense = cKDTree(s.evaluate(_grid_barycentrics(24)).reshape(-1, 3))
    r, _ = dense.query(off.sample(_grid_barycentrics(4)).reshape(-1, 3))
    r = r.reshape(s.n_elements, -1).min(axis=1)
    assert np.all(r[found] < 0.8 + 1e-3)  # proven closer (up to the dense sampling)
    centre = np.linalg.norm(s.patches[:, 0, 0, :2], axis=1) < 2.0
    assert centre.any() and not np.isin(np.nonzero(centre)[0], found).any()
