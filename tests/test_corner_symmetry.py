"""Corner-symmetric end tangents of the LN edge cubics (``lnsurf_cad.ln.corner_symmetry``):
the moved curves are still LN edges (26), the corner relation β = S⁻ᵀSα the module rests
on holds for the macro element, and on a real tessellation more LN elements are regular
than with the paper's curves (27)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from lnsurf_cad.bernstein import idx
from lnsurf_cad.ln import macro
from lnsurf_cad.ln.boundary import edge_cubics, ln_residual
from lnsurf_cad.ln.corner_symmetry import symmetric_cubics

HERE = os.path.dirname(os.path.abspath(__file__))
REAL = os.path.join(os.path.dirname(HERE), "samples", "real")


def _unit(a):
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def _ellipsoid_triangle(rng, axes=(1.0, 1.6, 2.3), h=0.25):
    """Three points of an ellipsoid with their (unit) normals, around a random point."""
    uv = rng.uniform([0.3, 0.2], [2.7, 1.3]) + h * np.array([[0, 0], [1, 0.1], [0.3, 0.9]])
    th, ph = uv[:, 0], uv[:, 1]
    a = np.array(axes)
    p = np.stack([np.cos(th) * np.sin(ph), np.sin(th) * np.sin(ph), np.cos(ph)], 1) * a
    return p, _unit(p / a**2)


def test_moving_an_end_along_m1_x_m2_keeps_the_ln_conditions():
    rng = np.random.default_rng(3)
    v1, v2 = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    m1 = _unit(rng.normal(size=(50, 3)))
    m2 = _unit(m1 + 0.4 * rng.normal(size=(50, 3)))
    cub, _ = edge_cubics(v1, v2, m1, m2)
    w = np.cross(m1, m2)
    moved = cub.copy()
    moved[:, 1] += rng.normal(size=(50, 1)) * w
    moved[:, 2] += rng.normal(size=(50, 1)) * w
    assert np.abs(moved - cub).max() > 0.1
    assert ln_residual(moved, m1, m2).max() <= 1e-12
    # ... and nothing else does: a move out of that line breaks (26)
    off = cub.copy()
    off[:, 1] += 1e-3 * _unit(np.cross(w, m1))
    assert ln_residual(off, m1, m2).min() > 1e-5


def test_inner_edge_tangent_is_s_inverse_transpose_s_alpha():
    """At corner v0 of a macro element, the inner edge v0 → centre leaves along
    β1 x1 + β2 x2 with Sᵀβ = Sα (S_ij = x_i·N_j): β = α iff S is symmetric."""
    rng = np.random.default_rng(11)
    for _ in range(5):
        P, m = _ellipsoid_triangle(rng)
        m = m * rng.uniform(0.7, 1.4, size=(3, 1))  # lengths are free data
        pairs = [(1, 2), (2, 0), (0, 1)]  # outer edge of sub-patch l: v[l+1] → v[l+2]
        cub, _ = edge_cubics(P[[a for a, _ in pairs]], P[[b for _, b in pairs]],
                             m[[a for a, _ in pairs]], m[[b for _, b in pairs]])
        alpha = rng.dirichlet([4, 4, 4])
        n4 = np.concatenate([m, (alpha @ m)[None]])[None]
        fixed = macro.outer_fixed_points(macro.elevate_edges(cub)[None])
        patches, resid = macro.solve_elements(fixed, n4)
        assert resid[0] < 1e-10
        # corner v0: x1 towards v1 (edge 2: v0 → v1), x2 towards v2 (edge 1: v2 → v0)
        x1 = 3 * (cub[2, 1] - cub[2, 0])
        x2 = 3 * (cub[1, 2] - cub[1, 3])
        sub = patches[0, 2]  # sub-patch 2: r = v0, s = v1, t = centre
        xw = 4 * (sub[idx(4, 3, 0, 1)] - sub[idx(4, 4, 0, 0)])
        N1, N2 = m[1] - m[0], m[2] - m[0]
        S = np.array([[x1 @ N1, x1 @ N2], [x2 @ N1, x2 @ N2]])
        a = alpha[1:]  # N_w = c − m0 = α1 N1 + α2 N2
        beta = np.linalg.solve(S.T, S @ a)
        assert np.linalg.norm(xw - (beta[0] * x1 + beta[1] * x2)) <= 1e-9 * np.linalg.norm(xw)


def test_symmetric_ends_reduce_the_corner_asymmetry_and_stay_ln():
    from lnsurf_cad.ln.build import _State
    from lnsurf_cad.mesh import read_mesh

    mesh = read_mesh(os.path.join(REAL, "bunny_ipc.ply"))
    st = _State(mesh, True)
    tris = np.nonzero(st.ln_ok)[0]
    E = len(st.edges)
    movable = np.repeat((st.ln_usable & ~st.parallel)[:, None], 2, axis=1)
    m1, m2 = st.end_normals(np.arange(E))
    cub, before, after = symmetric_cubics(st.V, st.faces, st.face_edges, st.edges,
                                          st.ln_cubics, (m1, m2), st.corner_m(tris), tris,
                                          movable)
    assert after < 0.75 * before
    moved = np.abs(cub - st.ln_cubics).max(axis=(1, 2)) > 0
    assert moved.sum() > 0.5 * movable[:, 0].sum()
    assert ln_residual(cub[moved], m1[moved], m2[moved]).max() <= 1e-12
    assert not (cub[~movable[:, 0]] != st.ln_cubics[~movable[:, 0]]).any()


def test_more_regular_ln_elements_on_a_real_tessellation():
    pytest.importorskip("OCP")
    import lnsurf_cad.ln.build as build
    from lnsurf_cad.mesh import clean_mesh
    from lnsurf_cad.occ import tessellate
    from lnsurf_cad.occ.sampling import read_shape

    mesh = clean_mesh(tessellate(read_shape(os.path.join(REAL, "bug28366_fuselage.stp")),
                                 0.01, 0.5))
    with_sym = build.interpolate_ln(mesh, allow_folds=True)
    original = build._symmetric_corners
    build._symmetric_corners = lambda st, tris, res: (res, 0)
    try:
        without = build.interpolate_ln(mesh, allow_folds=True)
    finally:
        build._symmetric_corners = original
    assert with_sym.info["symmetric_ends"] > 0 and without.info["symmetric_ends"] == 0
    assert any("corners symmetric" in n for n in with_sym.notes)
    # measured: 165 exact elements against 115
    assert with_sym.exact.sum() >= 1.2 * without.exact.sum()
    assert not np.isin(with_sym.status, build.BAD_STATUS).any()
