"""LN construction: exactness properties with explicit tolerances, on moved and scaled shapes."""

import numpy as np
import pytest
import scipy.linalg
from shapes import (
    ellipsoid_patch,
    icosphere,
    mesh,
    random_similarity,
    saddle_patch,
    torus_patch,
)

import lnsurf_cad
from lnsurf_cad import bernstein as bz
from lnsurf_cad.checks import measure_ln, shell_edge_gap
from lnsurf_cad.errors import ConstructionError
from lnsurf_cad.ln import macro
from lnsurf_cad.ln import regularity as rg
from lnsurf_cad.ln.boundary import edge_cubics, ln_residual
from lnsurf_cad.ln.surface import FALLBACK, FOLDED, REGULAR

SHAPES = {
    "ellipsoid-octant": lambda: ellipsoid_patch(10),
    "torus-outer": lambda: torus_patch(9),
    "sphere-closed": lambda: icosphere(2, 5.0),
    "saddle": lambda: saddle_patch(10, 0.1),
}


def _unit(a):
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def test_edge_cubics_satisfy_ln_conditions_and_are_symmetric():
    rng = np.random.default_rng(0)
    v1 = _unit(rng.normal(size=(200, 3)))
    v2 = _unit(v1 + 0.3 * rng.normal(size=(200, 3)))
    m1, m2 = v1 * rng.uniform(0.5, 2, (200, 1)), v2 * rng.uniform(0.5, 2, (200, 1))
    P, par = edge_cubics(v1, v2, m1, m2)
    assert not par.any()
    assert ln_residual(P, m1, m2).max() < 1e-13  # (26)
    Pr, _ = edge_cubics(v2, v1, m2, m1)
    assert np.abs(Pr[:, ::-1] - P).max() < 1e-12  # the edge curve is shared exactly
    # (27): minimal control-polygon length among solutions of (26): perturb along the
    # null space of the constraints and check the length does not decrease
    F = lambda Q: np.sum(np.diff(Q, axis=1) ** 2, axis=(1, 2))  # noqa: E731
    for e in range(5):
        A = np.zeros((4, 6))
        A[0, :3] = m1[e]
        A[1, :3], A[1, 3:] = m2[e] - 2 * m1[e], 2 * m1[e]
        A[2, :3], A[2, 3:] = -2 * m2[e], 2 * m2[e] - m1[e]
        A[3, 3:] = m2[e]
        Z = scipy.linalg.null_space(A)
        for z in Z.T:
            Q = P[e : e + 1].copy()
            Q[0, 1:3] += 1e-3 * z.reshape(2, 3)
            assert F(Q)[0] >= F(P[e : e + 1])[0] - 1e-15


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_edge_cubics_stay_exact_for_nearly_parallel_normals_far_from_the_origin(seed):
    """Estimated normals of an STL cylinder are parallel along a ruling to ~1e-7 and the
    chord is perpendicular to them only as well (float32 positions).  The LN cubic there
    bends strongly, and the KKT solve of (26)-(27) left y'·m residuals of 1e-10 at
    sin = 1.7e-7, which a thin corner (0.02°) of ``samples/occ``-style holed-block STL
    turned into a vertex normal 7e-7 rad off and a G¹ angle of 7e-7 rad.  The null-space
    solve keeps (26) at rounding level, here with coordinates 1e3 × the chord and under a
    random similarity."""
    from shapes import random_similarity

    rng = np.random.default_rng(seed)
    n = 200
    m = _unit(rng.normal(size=(n, 3)))
    c = _unit(np.cross(m, rng.normal(size=(n, 3))))  # chords perpendicular to m ...
    tilt = rng.uniform(-1e-7, 1e-7, (n, 1))
    c = _unit(c + tilt * m)  # ... to ~1e-7
    axis = _unit(np.cross(m, c))
    sin = rng.uniform(1e-8, 1e-6, (n, 1))
    m2 = _unit(m + sin * axis)  # normals turning by ~1e-7 about the chord's normal
    Rm, t, scale = random_similarity(seed)
    v1 = (1e3 + rng.normal(size=(n, 3))) @ Rm.T * scale + t
    v2 = v1 + scale * c @ Rm.T
    m1, m2 = m @ Rm.T, m2 @ Rm.T
    P, par = edge_cubics(v1, v2, m1, m2)
    ok = ~par & np.isfinite(P).all(axis=(1, 2))
    assert ok.sum() > 150
    assert ln_residual(P[ok], m1[ok], m2[ok]).max() < 1e-12
    for end, mm in ((P[ok, 1] - P[ok, 0], m1[ok]), (P[ok, 3] - P[ok, 2], m2[ok])):
        cos = np.abs(np.einsum("ed,ed->e", _unit(end), mm))
        assert cos.max() < 1e-12  # the end tangents lie in the tangent planes


def test_parallel_normals_give_straight_edge():
    v1, v2 = np.array([[0.0, 0, 0]]), np.array([[1.0, 2, 0]])
    m = np.array([[0.0, 0, 1]])
    P, par = edge_cubics(v1, v2, m, m)
    assert par.all()
    assert np.allclose(P[0, 1], [1 / 3, 2 / 3, 0]) and np.allclose(P[0, 2], [2 / 3, 4 / 3, 0])


def test_straight_ln_edge_needs_a_chord_perpendicular_to_its_normals():
    """Between parallel normals the LN edge is the chord, exact only if the chord is
    perpendicular to them: a tilt of 8e-10 (shell1.brep's flat patches, given normals)
    made the flat elements 8.5e-10 rad off their normal and G¹ 8.4e-9 rad beside a thin
    fallback element, so such an edge is no LN edge (a Hermite curve serves it)."""
    from lnsurf_cad.ln.edges import ln_edge_cubics

    v1 = np.array([[0.0, 0, 0], [0.0, 0, 0]])
    v2 = np.array([[1.0, 2, 8e-10 * np.sqrt(5)], [1.0, 2, 1e-14]])
    m = np.array([[0.0, 0, 1], [0.0, 0, 1]])
    _cub, usable, parallel = ln_edge_cubics(v1, v2, m, m)
    assert parallel.all() and usable.tolist() == [False, True]


def test_fast_element_solve_matches_nullspace_reference():
    """The structured solve equals the textbook route: SVD null space of all LN rows,
    then the minimiser of (33) over it."""
    V, F, N = ellipsoid_patch(6)
    m = mesh(V, F, N)
    s = lnsurf_cad.interpolate(m, allow_folds=True, repair=False)
    tb = macro.tables()
    from lnsurf_cad.ln.build import _element_fixed

    fixed = _element_fixed(s.edge_cubics, s.face_edges, s.face_edge_forward)
    for t in range(0, s.n_elements, 7):
        n4 = np.concatenate([s.normals[s.faces[t]], s.normals[s.faces[t]].mean(0, keepdims=True)])
        f = fixed[t]
        A = np.einsum("rus,sd->rud", tb.Cu, n4).reshape(len(tb.Cu), -1)
        b = -np.einsum("rfs,sd,fd->r", tb.Cf, n4, f)
        sv = np.linalg.svd(A, compute_uv=False)
        assert (sv > 1e-10 * sv[0]).sum() == 54  # 54 independent LN conditions, 3 free
        x0 = np.linalg.lstsq(A, b, rcond=1e-12)[0]
        Z = scipy.linalg.null_space(A, rcond=1e-10)
        h = (f.ravel() @ tb.Hf57.T)
        y = np.linalg.solve(Z.T @ tb.H57 @ Z, -Z.T @ (tb.H57 @ x0 + h))
        x = (x0 + Z @ y).reshape(19, 3)
        ref = np.concatenate([x, f])[tb.gather]
        size = np.ptp(f, axis=0).max()
        assert np.abs(ref - s.patches[t]).max() < 1e-10 * size


@pytest.mark.parametrize("name", list(SHAPES))
@pytest.mark.parametrize("seed", [1, 2])
def test_exactness_under_similarity(name, seed):
    V, F, N = SHAPES[name]()
    m = mesh(V, F, N, random_similarity(seed))
    s = lnsurf_cad.interpolate(m)
    assert (s.status < FOLDED).all()
    ex = measure_ln(s)
    assert ex.interpolation_error <= 1e-9  # relative to the model size
    assert ex.normal_angle <= 1e-8
    assert ex.g1_angle <= 1e-8
    assert ex.position_gap <= 1e-12
    assert ex.ln_angle <= 1e-8
    assert s.ln_residual.max() < 1e-10
    # every written sub-patch is certified regular (J > 0 on the whole triangle)
    J = rg.jacobian_coefficients(s.patches, s.patch_normals).reshape(-1, 36)
    status, _ = rg.certify(J, np.abs(J).max(axis=1))
    assert (status == rg.REGULAR).all()
    assert shell_edge_gap(s.to_shell_description()) < 1e-13


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_construction_is_similarity_invariant(seed):
    V, F, N = ellipsoid_patch(8)
    s0 = lnsurf_cad.interpolate(mesh(V, F, N), allow_folds=True)
    R, t, sc = random_similarity(seed)
    s1 = lnsurf_cad.interpolate(mesh(V, F, N, (R, t, sc)), allow_folds=True)
    moved = sc * s0.patches @ R.T + t
    assert np.abs(moved - s1.patches).max() <= 1e-10 * s1.bbox_diagonal()


def test_affine_image_is_ln_but_min_norm_choices_are_not_affine_invariant():
    """The LN class is affine invariant (normals map by A^-T), but the minimum-norm choices
    (27) and (33) are only similarity invariant: measured, not assumed."""
    V, F, N = ellipsoid_patch(7)
    s0 = lnsurf_cad.interpolate(mesh(V, F, N), allow_folds=True)
    A = np.array([[1.0, 0.3, 0.0], [0.0, 1.5, 0.2], [0.1, 0.0, 0.8]])
    Ait = np.linalg.inv(A).T
    # the affine image of the LN surface: control points A b, normals A^-T n — still LN
    img = s0.patches @ A.T
    pn = s0.patch_normals @ Ait.T
    D1, D2, _ = bz.derivative_matrices(4)
    rst = np.random.default_rng(0).dirichlet(np.ones(3), 20)
    x1 = bz.tri_eval(np.einsum("ab,tlbd->tlad", D1, img), rst, 3)
    Nf = np.einsum("mk,tlkd->tlmd", rst, pn)
    assert np.abs(np.sum(x1 * Nf, -1)).max() < 1e-12 * np.abs(x1).max() * np.abs(Nf).max()
    # rebuilding from the moved data gives a different (also exact) surface
    s1 = lnsurf_cad.interpolate(mesh(V @ A.T, F, _unit(N @ Ait.T)), allow_folds=True)
    assert np.abs(img - s1.patches).max() > 1e-6 * s1.bbox_diagonal()


def test_jacobian_coefficients_match_sampled_values():
    V, F, N = torus_patch(6)
    s = lnsurf_cad.interpolate(mesh(V, F, N), allow_folds=True)
    J = rg.jacobian_coefficients(s.patches, s.patch_normals)
    rst = np.random.default_rng(1).dirichlet(np.ones(3), 30)
    x1, x2 = s.tangents(rst)
    Nf = s.normal_field(rst, unit=False)
    direct = np.sum(np.cross(x1, x2) * Nf, -1)
    via = bz.tri_eval(J[..., None], rst, 7)[..., 0]
    assert np.abs(direct - via).max() <= 1e-12 * np.abs(direct).max()


def test_certificate_detects_a_fold_and_proves_regularity():
    # a linear function r - s + 0.2 t elevated to degree 7 changes sign: FOLDED
    coeff = np.array([1.0, -1.0, 0.2])  # linear: values at the vertices r, s, t
    for n in range(1, 7):
        coeff = bz.elevation_matrix(n) @ coeff
    st, mv = rg.certify(coeff[None], np.array([1.0]))
    assert st[0] == rg.FOLDED and mv[0] < 0
    # positive function with mixed coefficients: (r - s)^2 + 0.01, degree 2 -> elevated
    P = bz.product_tensor(1, 1)
    sq = np.einsum("gab,a,b->g", P, [1.0, -1.0, 0.0], [1.0, -1.0, 0.0]) + 0.01
    coeff = sq
    for n in range(2, 7):
        coeff = bz.elevation_matrix(n) @ coeff
    assert coeff.min() < 0  # mixed coefficients: only subdivision can prove positivity
    st, mv = rg.certify(coeff[None], np.array([np.abs(coeff).max()]), max_depth=8)
    assert st[0] == rg.REGULAR


def test_coarse_octant_gets_fallback_elements_the_paper_scheme_refuses():
    """Three triangles over an ellipsoid octant cannot be made regular LN elements by the
    paper's scheme (ln-regularity.md): without fallback elements it refuses with the
    elements named; by default they are regular (LN or G1 fallback elements)."""
    a = np.array([3.5, 5.0, 7.5])
    P = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], float)
    P = P / np.linalg.norm(P / a, axis=1, keepdims=True)  # on the ellipsoid
    V = P.copy()
    N = _unit(V / a**2)
    F = np.array([[0, 1, 3], [1, 2, 3], [2, 0, 3]])
    m = mesh(V, F, N)
    with pytest.raises(ConstructionError) as e:
        lnsurf_cad.interpolate(m, fallback=False)
    assert "element" in str(e.value) and "vertices" in str(e.value)
    assert "\n" not in str(e.value)
    s = lnsurf_cad.interpolate(m, fallback=False, allow_folds=True)
    assert (s.status >= FOLDED).any()
    s = lnsurf_cad.interpolate(m)
    # the corner-symmetric end tangents make two of the three LN elements regular; the
    # third becomes a fallback element
    assert (s.status == FALLBACK).sum() == 1 and s.exact.sum() == 2
    assert s.info["symmetric_ends"] > 0 and not np.isin(s.status, [FOLDED]).any()
    ex = measure_ln(s)
    assert ex.interpolation_error <= 1e-12 and ex.normal_angle <= 1e-10
    assert ex.g1_angle <= 1e-8 and ex.position_gap <= 1e-12


def test_repair_reports_counts_on_coarse_mesh():
    """A coarse octant folds with the defaults; the repair keeps every element exact."""
    V, F, N = ellipsoid_patch(5)
    m = mesh(V, F, N)
    s0 = lnsurf_cad.interpolate(m, repair=False, allow_folds=True)
    s1 = lnsurf_cad.interpolate(m, allow_folds=True)
    n0 = int((s0.status != REGULAR).sum())
    n1 = int((s1.status >= FOLDED).sum())
    assert n0 > 0 and n1 < n0
    assert any("repaired" in note for note in s1.notes)
    ok = s1.status < FOLDED
    assert s1.ln_residual[ok].max() < 1e-10


def _lp_alpha_linprog(Jmat: np.ndarray) -> np.ndarray | None:
    """Reference for lnsurf_cad.ln.centre_lp with scipy's linprog, one element at a time
    (the production code until the batched solver replaced it).

    α (Σα = 1) with positive outer-corner Jacobians, as close to 1/3 as a margin allows.

    Jmat (6, 3): corner values are Jmat @ α (linear in the centre normal).
    Returns None when no direction of the centre normal makes them all positive.
    """
    from scipy.optimize import linprog

    s = np.maximum(np.abs(Jmat).max(axis=1), 1e-300)
    Jn = Jmat / s[:, None]
    # 1) maximise the margin t: Jn α >= t, Σα = 1, α in a box around 1/3
    c = np.array([0, 0, 0, -1.0])
    A_ub = np.hstack([-Jn, np.ones((6, 1))])
    bounds = [(-1.0, 2.0)] * 3 + [(None, 1.0)]
    r = linprog(c, A_ub=A_ub, b_ub=np.zeros(6), A_eq=[[1, 1, 1, 0]], b_eq=[1], bounds=bounds)
    if not r.success or r.x[3] <= 1e-9:
        return None
    margin = 0.5 * r.x[3]
    # 2) closest to the mean: min Σ|α - 1/3| subject to Jn α >= margin
    third = np.full(3, 1 / 3)
    c2 = np.concatenate([np.zeros(3), np.ones(3)])
    A2 = np.vstack(
        [
            np.hstack([-Jn, np.zeros((6, 3))]),
            np.hstack([np.eye(3), -np.eye(3)]),
            np.hstack([-np.eye(3), -np.eye(3)]),
        ]
    )
    b2 = np.concatenate([-margin * np.ones(6), third, -third])
    r2 = linprog(
        c2, A_ub=A2, b_ub=b2, A_eq=[[1, 1, 1, 0, 0, 0]], b_eq=[1],
        bounds=[(-1.0, 2.0)] * 3 + [(0, None)] * 3,
    )
    return r2.x[:3] if r2.success else r.x[:3]


def test_batched_centre_lp_matches_linprog():
    """The vectorised vertex enumeration of the centre-normal LP reaches linprog's optimum
    (same L1 cost, feasible with a positive margin) and is infeasible exactly where
    linprog is."""
    from lnsurf_cad.ln.centre_lp import lp_alphas

    rng = np.random.default_rng(11)
    J = rng.normal(size=(150, 6, 3)) + 1.5 * rng.random((150, 1, 1))
    got = lp_alphas(J)
    n_feasible = 0
    for i in range(len(J)):
        ref = _lp_alpha_linprog(J[i])
        if ref is None:
            assert np.isnan(got[i]).all()
            continue
        n_feasible += 1
        assert np.isclose(got[i].sum(), 1.0, atol=1e-12)
        assert (J[i] @ got[i] > 0).all()
        assert (got[i] >= -1 - 1e-9).all() and (got[i] <= 2 + 1e-9).all()
        assert abs(np.abs(got[i] - 1 / 3).sum() - np.abs(ref - 1 / 3).sum()) < 1e-9
    assert 30 < n_feasible < len(J)
