"""Tests of LINNOR (Peters 1990): cubic/bicubic C¹ interpolation with linear boundary normal.

Core checks on the surface's own Bézier data (interpolation, normals, G¹ across every
shared edge, the linear boundary normal, orientation), the re-derived formulas (Claim
2.2, Theorem 4.2), Table 1 of the paper, the saddle of Fig. 6.2, the report of an
inconsistent even point, and the way through real OCCT: BRepCheck, solids and volumes,
STEP write/read with the same face count, merged grids evaluated by OCCT.
"""

from __future__ import annotations

import os
import time

import numpy as np
import pytest
from shapes import grid_faces, random_similarity

import lnsurf_cad
from lnsurf_cad.bernstein import tri_indices
from lnsurf_cad.errors import ConstructionError, InputError
from lnsurf_cad.linnor import (
    description_edge_gap,
    enclosed_volume,
    interpolate_linnor,
    measure_linnor,
)
from lnsurf_cad.linnor import tangents as tg
from lnsurf_cad.linnor.topology import build_topology
from lnsurf_cad.mesh import Mesh, validate_mesh

SAMPLES = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "samples")
G1_TOL = 1e-10  # rad (issue 12: no LINNOR defect above it on any test mesh)
SPHERE = 4.0 / 3.0 * np.pi


# ---------------------------------------------------------------------------- data


def tetrahedron():
    V = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float) / np.sqrt(3)
    return V, [[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]], V.copy()


def octahedron(top=1.0):
    V = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    F = [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]]
    N = V.copy()
    V[4, 2] = top  # Example 5.2: the top pushed down, normals kept
    return V, F, N


def cube():
    V = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    V /= np.sqrt(3)
    F = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    return V, F, V.copy()


def icosahedron():
    t = (1 + 5**0.5) / 2
    V = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                  [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], float)
    V /= np.linalg.norm(V, axis=1, keepdims=True)
    F = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
         [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
         [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]]
    return V, F, V.copy()


def cuboctahedron():
    """12 points, 8 triangles + 6 squares: a closed mixed mesh of 4-valent even points."""
    V = []
    for i in range(3):
        for a in (1, -1):
            for b in (1, -1):
                v = [0.0, 0.0, 0.0]
                v[(i + 1) % 3], v[(i + 2) % 3] = a, b
                V.append(v)
    V = np.array(V) / np.sqrt(2)
    polys = []
    for n in np.eye(3).tolist() + (-np.eye(3)).tolist():  # squares
        polys.append(np.flatnonzero(np.isclose(V @ np.array(n), 1 / np.sqrt(2))))
    for s in np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]):
        polys.append(np.flatnonzero(np.isclose(V @ s, np.sqrt(2))))  # triangles
    return V, [_ccw(V, p) for p in polys], V.copy()


def prism(h=0.45):
    """6 points of the unit sphere: 2 triangles and 3 quads, all points 3-valent."""
    a = np.arange(3) * 2 * np.pi / 3
    r = np.sqrt(1 - h * h)
    V = np.concatenate([np.stack([r * np.cos(a), r * np.sin(a), np.full(3, h)], 1),
                        np.stack([r * np.cos(a), r * np.sin(a), np.full(3, -h)], 1)])
    F = [[0, 1, 2], [3, 5, 4]] + [[i, i + 3, (i + 1) % 3 + 3, (i + 1) % 3] for i in range(3)]
    return V, [_ccw(V, p) for p in F], V.copy()


def _ccw(V, poly):
    poly = np.asarray(poly)
    c = V[poly].mean(axis=0)
    n = c / np.linalg.norm(c)
    e1 = V[poly[0]] - c
    e2 = np.cross(n, e1)
    ang = np.arctan2((V[poly] - c) @ e2, (V[poly] - c) @ e1)
    return [int(i) for i in poly[np.argsort(ang)]]


def quad_grid(n, f, grad, lo=-1.0, hi=1.0):
    """n × n points of the graph z = f(x, y) as quads, exact normals."""
    x, y = np.meshgrid(np.linspace(lo, hi, n), np.linspace(lo, hi, n), indexing="ij")
    V = np.stack([x, y, f(x, y)], -1).reshape(-1, 3)
    gx, gy = grad(x, y)
    N = np.stack([-gx, -gy, np.ones_like(x)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    a = (i * n + j).ravel()
    return V, np.stack([a, a + n, a + n + 1, a + 1], 1), N / np.linalg.norm(N, axis=1)[:, None]


def paraboloid(n=6):
    return quad_grid(n, lambda x, y: 0.3 * x * x + 0.2 * y * y + 0.1 * x * y,
                     lambda x, y: (0.6 * x + 0.1 * y, 0.4 * y + 0.1 * x))


def saddle(n=3):
    return quad_grid(n, lambda x, y: 0.5 * (x * x - y * y), lambda x, y: (x, -y))


def mixed_grid(n=6):
    """Paraboloid grid whose middle row of quads is split into triangles (same diagonal
    direction, so every point stays 3-, 4- (consistent) or 5-valent)."""
    V, Q, N = paraboloid(n)
    polys = []
    for q in Q:
        if q[0] // n == n // 2 - 1:
            polys += [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
        else:
            polys.append(list(q))
    return V, polys, N


def icosahedron_cap():
    """Open triangle mesh: the icosahedron without the fan of vertex 0."""
    V, F, N = icosahedron()
    return V, [f for f in F if 0 not in f], N


def make_mesh(data, motion=None) -> Mesh:
    V, F, N = data
    if motion is not None:
        R, t, s = motion
        V = s * V @ R.T + t
        N = N @ R.T
    return validate_mesh(Mesh.from_arrays(V, F, N))


CLOSED = {"tetrahedron": tetrahedron, "octahedron": octahedron, "cube": cube,
          "icosahedron": icosahedron, "cuboctahedron": cuboctahedron, "prism": prism}
OPEN = {"saddle": saddle, "paraboloid": paraboloid, "mixed": mixed_grid,
        "icosahedron cap": icosahedron_cap}
ALL = {**CLOSED, **OPEN}


def assert_exact(surface, what=""):
    m = measure_linnor(surface)
    assert m.interpolation_error <= 1e-12, (what, m)
    assert m.normal_angle <= 1e-10, (what, m)
    assert m.g1_angle <= G1_TOL, (what, m)
    assert m.position_gap <= 1e-12, (what, m)
    assert m.boundary_normal_angle <= 1e-9, (what, m)
    assert m.min_orientation > 0, (what, m)
    return m


# ---------------------------------------------------------------------------- formulas


def test_claim_2_2_boundary_coplanarity():
    """(E_u^2') / (E_u^3') (re-derived) are equivalent to the middle Bernstein coefficients
    of n·p_u vanishing, n ~ (N^0, ω N^1) linear, p the cubic (P0, P0+u0, P1+u1', P1)."""
    rng = np.random.default_rng(5)
    for _ in range(50):
        N0, N1 = (x / np.linalg.norm(x) for x in rng.normal(size=(2, 3)))
        P0, P1 = rng.normal(size=(2, 3))
        w = float(np.exp(rng.normal()))
        D = P1 - P0
        M1 = w * N1
        # u0 (= b1 - b0): N0 u0 = 0, M1 u0 = 2/3 D (N0 + 2 M1); u1 (= b3 - b2):
        # M1 u1 = 0, N0 u1 = 2/3 D (M1 + 2 N0)
        u0 = np.linalg.lstsq(np.stack([N0, M1]), [0, 2 / 3 * D @ (N0 + 2 * M1)], rcond=None)[0]
        u1 = np.linalg.lstsq(np.stack([M1, N0]), [0, 2 / 3 * D @ (M1 + 2 * N0)], rcond=None)[0]
        ub = D - u0 - u1
        coeffs = [N0 @ u0, 2 * N0 @ ub + M1 @ u0, 2 * M1 @ ub + N0 @ u1, M1 @ u1]
        assert np.abs(coeffs).max() <= 1e-12 * (1 + np.abs(D).max())
        # and the normal along the curve is parallel to n (sampled)
        b = np.stack([P0, P0 + u0, P1 - u1, P1])
        for t in np.linspace(0, 1, 7):
            d = 3 * ((1 - t) ** 2 * (b[1] - b[0]) + 2 * t * (1 - t) * (b[2] - b[1])
                     + t * t * (b[3] - b[2]))
            assert abs(((1 - t) * N0 + t * M1) @ d) <= 1e-12 * (1 + np.abs(D).max())


def _ring(k, rng, symmetric=False):
    """Random even-point data: P at the origin, N = e_z, k neighbours around it."""
    ang = np.sort(rng.uniform(0, 2 * np.pi, k)) if not symmetric else None
    if symmetric:  # point-symmetric about the normal axis (consistent, see Thm 4.2)
        half = np.sort(rng.uniform(0, np.pi, k // 2))
        ang = np.concatenate([half, half + np.pi])
    r = rng.uniform(0.5, 1.5, k)
    h = -rng.uniform(0.1, 0.4, k)
    tilt = rng.uniform(0.2, 0.6, k)
    if symmetric:
        r[k // 2:], h[k // 2:], tilt[k // 2:] = r[:k // 2], h[:k // 2], tilt[:k // 2]
    P = np.stack([r * np.cos(ang), r * np.sin(ang), h], 1)
    N = np.stack([tilt * np.cos(ang), tilt * np.sin(ang), np.ones(k)], 1)
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    return P, N


def test_theorem_4_2_even_point_condition():
    """S^k = -Σ (-1)^i κ_i r_i (Thm 4.2, signs re-derived) is, up to the factor D_k, the
    component of R along the left null vector y of (4): y_b,i = -(-1)^i D_k κ_i,
    y_c,i = (-1)^i D_k / D_i.  So the least-squares residual of (4) is |D_k S^k| / |y|;
    it vanishes for point-symmetric rings with k = 4 or 6."""
    rng = np.random.default_rng(11)
    for k in (4, 6, 8):
        for symmetric in (False, True):
            P, Nn = _ring(k, rng, symmetric)
            V0, N0 = np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]])
            e1, e2 = np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]])
            nb = np.stack([P, Nn], axis=1)[None]
            w = np.exp(rng.normal(size=(1, k)) * 0.3)
            if symmetric:
                w[0, k // 2:] = w[0, :k // 2]
            A, R, x0 = tg.assemble(V0, N0, e1, e2, nb, w, boundary=False, scaled=False)
            _, res, rank = tg.min_norm_solve(A, R, x0, try_fast=False)
            assert rank[0] == 2 * k - 1  # Theorem 4.1: rank deficient by one
            S = tg.even_point_S(V0, N0, e1, e2, nb, w)[0]
            n2 = (Nn * w[0][:, None])[:, :2]
            D = n2[:, 0] * np.roll(n2, -1, 0)[:, 1] - n2[:, 1] * np.roll(n2, -1, 0)[:, 0]
            Dm = np.roll(D, 1)
            nm, npl = np.roll(n2, 1, 0), np.roll(n2, -1, 0)
            B = nm[:, 0] * npl[:, 1] - nm[:, 1] * npl[:, 0]
            kappa = B / (Dm * D)
            sign = (-1.0) ** np.arange(1, k + 1)
            y = np.concatenate([-sign * D[-1] * kappa, -sign * D[-1] / D])  # (C) rows negated
            assert np.abs(y @ A[0]).max() <= 1e-9 * np.abs(y).max()
            lsq = abs(D[-1] * S) / np.linalg.norm(y)
            assert res[0] == pytest.approx(lsq, rel=1e-6, abs=1e-14)
            if symmetric and k in (4, 6):
                # point symmetry: k = 6 pairs terms i, i + 3 of opposite sign; k = 4 has
                # n_{i-1} ∥ n_{i+1}, so every κ_i = 0 (Corollary 4.3)
                assert abs(S) <= 1e-12 and res[0] <= 1e-12
            else:
                assert abs(S) > 1e-6


# ---------------------------------------------------------------------------- exactness


@pytest.mark.parametrize("name", sorted(ALL))
def test_interpolation_and_g1(name):
    for seed in (0, 1, 2):
        motion = None if seed == 0 else random_similarity(100 + seed)
        for weights in (True, False):
            s = interpolate_linnor(make_mesh(ALL[name](), motion), curvature_weights=weights)
            assert_exact(s, (name, seed, weights))
            assert len(s.inconsistent_vertices) == 0
            # boundary cubics are shared bit for bit by both facets (same half-edge data)
            q = s.evaluate_quads(np.array([[0.0, 0.0], [1.0, 1.0]]))
            t = s.evaluate_triangles(np.eye(3))
            assert q.shape == (s.n_quads, 2, 3) and t.shape == (s.n_triangles, 3, 3)


def test_quads_are_native():
    """Quads of the input become bicubic patches (their diagonals are not edges)."""
    m = make_mesh(cube())
    assert m.n_quads == 6 and m.n_faces == 12  # the Mesh splits them for the LN method
    s = interpolate_linnor(m)
    assert s.n_quads == 6 and s.n_triangles == 0 and len(s.edges) == 12
    assert s.quad_patches.shape == (6, 4, 4, 3)
    s = interpolate_linnor(make_mesh(mixed_grid()))
    assert s.n_quads == 20 and s.n_triangles == 10
    assert s.tri_patches.shape == (10, len(tri_indices(3)), 3)


def test_vertex_tangent_data():
    """Per-vertex tangents: in the tangent plane, satisfying (E_u^2') and (C) as derived."""
    s = interpolate_linnor(make_mesh(icosahedron(), random_similarity(9)))
    size = s.bbox_diagonal()
    for v in range(12):
        nb, u = s.vertex_tangents(v)
        assert len(nb) == 5 and np.abs(u @ s.normals[v]).max() <= 1e-12 * np.abs(u).max()
        P, N = s.vertices[v], s.normals[v]
        rhs = 2 / 3 * np.einsum("kd,kd->k", s.vertices[nb] - P, N + 2 * s.normals[nb])
        assert np.abs(np.einsum("kd,kd->k", s.normals[nb], u) - rhs).max() <= 1e-12 * size
        # counter-clockwise about N
        d = s.vertices[nb] - P
        assert np.all(np.einsum("kd,d->k", np.cross(d, np.roll(d, -1, 0)), N) > 0)
        # the boundary cubics start with these tangents
        e = np.searchsorted(s.edges[:, 0] * 12 + s.edges[:, 1],
                            np.minimum(v, nb) * 12 + np.maximum(v, nb))
        first = np.where(s.edges[e, 0] == v, 1, 2)
        inner = s.edge_cubics[e, first]
        assert np.abs(inner - P - u).max() <= 1e-13 * np.abs(P).max()


def test_example_5_2_curvature_weights_prevent_the_cusp():
    """Peters Example 5.2: the squashed octahedron (top at z = 0.5, normals kept) cusps
    without curvature weights (Fig. 5.4) and is C¹ with ω = shape(i, j) (Fig. 5.5)."""
    m = make_mesh(octahedron(top=0.5))
    with pytest.raises(ConstructionError, match="fold or cusp.*curvature weights"):
        interpolate_linnor(m, curvature_weights=False)
    bad = interpolate_linnor(m, curvature_weights=False, allow_folds=True)
    assert measure_linnor(bad).min_orientation < 0 and any("cusp" in n for n in bad.notes)
    good = interpolate_linnor(m)
    assert_exact(good)
    assert good.edge_weights.max() == pytest.approx(2.0)
    for top in (0.2, 0.05):  # C¹ until the top is pushed below its neighbours' plane
        assert_exact(interpolate_linnor(make_mesh(octahedron(top=top))))


def test_table_1_relative_volumes():
    """Peters Table 1: relative volume of the interpolants of 4, 6, 8, 12 points of the
    unit sphere with the sphere's normals.  Exact volume (divergence theorem) cross-checked
    with OCCT (GProp, adaptive) on the solid built from the shell.

    The paper prints 1.558, 1.102, 1.161, 1.043.  We get 1.5589 (tetrahedron), 1.1611
    (octahedron, 6 points), 1.1020 (cube, 8 points), 1.0320 (icosahedron).  The 6- and
    8-point values are the paper's with the two rows exchanged (to 4 digits; ours then
    decrease monotonically with the number of points).  The icosahedron differs by 1.1%:
    every system there is uniquely solvable (5-valent points: (4) has full rank, Thm 4.1;
    (6) is 3 × 3 with det ≠ 0; ω = shape = 1 on the sphere), so no choice of U*, T* or ω
    (Secs. 3, 5) can change it; our G¹ is 1e-15 and the two volume computations agree.

    Table 1 is Peters' one patch per facet (``split="none"``; no point of these meshes is
    inconsistent, so the default is the same surface).  Beside it the variant with every
    facet split (``split="all"``): a split triangle reproduces the plain cubic exactly
    (1.5589, 1.1611, 1.0320), the cube's split quads give 1.1560 instead of 1.1020 (four
    cubic pieces are no bicubic)."""
    _occ()
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    from lnsurf_cad.occ import build_shell, make_solid

    paper = {4: 1.558, 6: 1.102, 8: 1.161, 12: 1.043}
    ours, split_all = {}, {}
    for pts, make in ((4, tetrahedron), (6, octahedron), (8, cube), (12, icosahedron)):
        s = interpolate_linnor(make_mesh(make()), split="none")
        assert interpolate_linnor(make_mesh(make())).n_split == 0
        cut = interpolate_linnor(make_mesh(make()), split="all")
        assert_exact(cut)
        split_all[pts] = enclosed_volume(cut) / SPHERE
        assert_exact(s)
        vol = enclosed_volume(s)
        shell = build_shell(s.to_shell_description())
        solid = make_solid(shell, outward=s.facet_volume() > 0)
        props = GProp_GProps()
        BRepGProp.VolumeProperties_s(solid, props, 1e-10)
        assert props.Mass() == pytest.approx(vol, rel=1e-9)
        ours[pts] = vol / SPHERE
    print("\nTable 1 (relative volume)   points: paper / LINNOR here / every facet split")
    for p in (4, 6, 8, 12):
        print(f"    {p:2d}: {paper[p]:.3f} / {ours[p]:.4f} / {split_all[p]:.4f}")
    for p in (4, 6, 12):  # triangles: the pieces are the plain patch
        assert split_all[p] == pytest.approx(ours[p], rel=1e-12)
    assert split_all[8] == pytest.approx(1.1560, abs=5e-4)
    assert ours[4] == pytest.approx(paper[4], rel=1e-3)
    assert ours[6] == pytest.approx(paper[8], rel=1e-3)  # rows 6 and 8 exchanged
    assert ours[8] == pytest.approx(paper[6], rel=1e-3)
    assert ours[12] == pytest.approx(1.0320, abs=5e-5)
    assert abs(ours[12] / paper[12] - 1) < 0.012


# ---------------------------------------------------------------------------- assumptions


def test_inconsistent_even_point_is_reported():
    """Peters' one patch per facet (split="none") at an inconsistent even point: the
    defect is measured and reported; by default the facets are split there instead."""
    m = lnsurf_cad.read_mesh(os.path.join(SAMPLES, "linnor_even_point.obj"))
    split = interpolate_linnor(m)
    assert split.n_split == 1 and len(split.inconsistent_vertices) == 0
    assert measure_linnor(split).g1_angle <= 1e-12
    s = interpolate_linnor(m, split="none")
    assert s.inconsistent_vertices.tolist() == [4]
    assert s.vertex_residual[4] > 1e-4 and np.isfinite(s.vertex_S[4]) and s.vertex_S[4] != 0
    note = next(n for n in s.notes if "inconsistent" in n)
    assert "\n" not in note and "vertex 4" in note and "S^k" in note and "G1 defect" in note
    meas = measure_linnor(s)
    # the reported defect is the measured one, and it is real
    assert s.inconsistent_g1[0] == pytest.approx(meas.g1_angle, rel=1e-12)
    assert 1e-5 < meas.g1_angle < 1e-2
    # points and normals are still interpolated exactly (E_u^1 is always imposed)
    assert meas.interpolation_error <= 1e-12 and meas.normal_angle <= 1e-10
    with pytest.raises(ConstructionError, match="vertex 4"):
        interpolate_linnor(m, strict=True, split="none")


def test_curvature_weights_make_grid_points_consistent():
    """On z = (x² + y²)/2 + 0.3 x² y the 4-valent grid points are consistent with ω = shape
    (Thm 5.1-like) but not without: the unweighted defect is measured and reported."""
    data = quad_grid(6, lambda x, y: 0.5 * (x * x + y * y) + 0.3 * x * x * y,
                     lambda x, y: (x + 0.6 * x * y, y + 0.3 * x * x))
    m = make_mesh(data)
    assert_exact(interpolate_linnor(m))
    s = interpolate_linnor(m, curvature_weights=False, split="none")
    assert len(s.inconsistent_vertices) == 16  # all interior points
    assert measure_linnor(s).g1_angle == pytest.approx(s.inconsistent_g1.max(), rel=1e-12)


def test_inflection_is_refused():
    """Assumption 1.1: an edge whose data imply an inflection (shape(i, j) < 0)."""
    x, y = np.meshgrid([-0.8, -0.3, 0.2, 0.7], [0.0, 1.0], indexing="ij")
    V = np.stack([x, y, x**3], -1).reshape(-1, 3)
    N = np.stack([-3 * x * x, 0 * x, np.ones_like(x)], -1).reshape(-1, 3)
    Q = [[0, 2, 3, 1], [2, 4, 5, 3], [4, 6, 7, 5]]
    m = make_mesh((V, Q, N / np.linalg.norm(N, axis=1)[:, None]))
    with pytest.raises(InputError, match=r"inflection.*Assumption 1\.1.*edge \(2, 4\)") as e:
        interpolate_linnor(m)
    assert "\n" not in str(e.value)


def test_bad_topology_is_refused():
    V = np.array([[0, 0, 0], [1, 0, 0], [1.3, 0.8, 0], [0.5, 1.3, 0], [-0.3, 0.8, 0]], float)
    with pytest.raises(InputError, match="polygon with 5 sides"):
        Mesh.from_arrays(V, [[0, 1, 2, 3, 4]], np.tile([0, 0, 1.0], (5, 1)))
    with pytest.raises(InputError, match="inconsistent orientation"):
        build_topology(np.zeros((0, 4), int), np.array([[0, 1, 2], [0, 2, 3], [0, 4, 3]]), 5)
    with pytest.raises(InputError, match="non-manifold"):
        build_topology(np.zeros((0, 4), int), np.array([[0, 1, 2], [0, 3, 4]]), 5)
    with pytest.raises(InputError, match="non-manifold edge"):
        build_topology(np.zeros((0, 4), int),
                       np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]]), 5)


def test_badly_distributed_data_fold_and_are_named():
    """Assumption 1.2 (b): a quad whose corner is reflex in the tangent plane folds; the
    error names the patch and the vertex (allow_folds returns it, flagged)."""
    x, y = np.meshgrid([0.0, 0.5, 1.0], [0.0, 0.5, 1.0], indexing="ij")
    x[1, 1] = y[1, 1] = 0.9
    V = np.stack([x, y, 0.2 * (x * x + y * y)], -1).reshape(-1, 3)
    N = np.stack([-0.4 * V[:, 0], -0.4 * V[:, 1], np.ones(9)], -1)
    m = make_mesh((V, [[0, 3, 4, 1], [3, 6, 7, 4], [4, 7, 8, 5], [1, 4, 5, 2]],
                   N / np.linalg.norm(N, axis=1)[:, None]))
    with pytest.raises(ConstructionError, match=r"quad 2 .*Assumption 1\.2 \(b\)\) at vertex 4"):
        interpolate_linnor(m)
    s = interpolate_linnor(m, allow_folds=True)
    assert s.quad_orientation[2] <= 0 < s.quad_orientation[[0, 1, 3]].min()


def test_dependent_normals_planar_and_cylindrical():
    """Theorem 4.5: planar and cylindrical data (D_i = 0) are solvable; (5) picks the free
    components.  Quads and triangles, G¹ to round-off."""
    n = 5
    th, z = np.meshgrid(np.linspace(0, 1.5, n), np.linspace(0, 2, n), indexing="ij")
    V = np.stack([np.cos(th), np.sin(th), z], -1).reshape(-1, 3)
    N = np.stack([np.cos(th), np.sin(th), 0 * z], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    a = (i * n + j).ravel()
    Q = np.stack([a, a + n, a + n + 1, a + 1], 1)
    for F in (Q, grid_faces(n, n)):
        s = interpolate_linnor(make_mesh((V, F, N)))
        assert_exact(s)
        assert any("dependent normals" in x for x in s.notes)
    flat = np.stack([th.ravel(), z.ravel(), 0 * z.ravel()], 1)
    s = interpolate_linnor(make_mesh((flat, Q, np.tile([0, 0, 1.0], (n * n, 1)))))
    assert_exact(s)
    assert np.abs(s.quad_patches[..., 2]).max() == 0.0  # the patches are exactly planar


# ---------------------------------------------------------------------------- output / OCCT


def _occ():
    pytest.importorskip("OCP")
    from OCP.BRepCheck import BRepCheck_Analyzer

    from lnsurf_cad import occ

    return occ, BRepCheck_Analyzer


def _n_faces(shape):
    from OCP.TopAbs import TopAbs_FACE
    from OCP.TopExp import TopExp_Explorer

    exp, n = TopExp_Explorer(shape, TopAbs_FACE), 0
    while exp.More():
        n += 1
        exp.Next()
    return n


@pytest.mark.parametrize("name", sorted(ALL))
def test_through_step(name, tmp_path):
    occ, Analyzer = _occ()
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    for seed in (0, 7):
        motion = None if seed == 0 else random_similarity(seed)
        s = interpolate_linnor(make_mesh(ALL[name](), motion))
        for merge in (True, False):
            desc = s.to_shell_description("base", merge_grids=merge)
            assert description_edge_gap(desc) <= 1e-12
            shell = occ.build_shell(desc)
            assert Analyzer(shell).IsValid(), (name, seed, merge)
            path = tmp_path / f"{seed}_{merge}.step"
            occ.write_step(desc, path)
            back = occ.read_step(path)
            assert [b[0] for b in back] == ["base"]
            assert _n_faces(back[0][1]) == desc.n_faces == _n_faces(shell)
            assert Analyzer(back[0][1]).IsValid()
            if s.is_closed:
                solid = occ.make_solid(shell, outward=s.facet_volume() > 0)
                props = GProp_GProps()
                BRepGProp.VolumeProperties_s(solid, props, 1e-10)
                assert props.Mass() == pytest.approx(enclosed_volume(s), rel=1e-8)


def test_saddle_fig_6_2_and_merged_grids(tmp_path):
    """Peters Fig. 6.2: the four-patch saddle (open, one even point, boundary points by
    the min-norm choice).  Merged it is ONE B-spline face with triple interior knots,
    exactly the four patches (evaluated by OCCT after a STEP round trip)."""
    occ, Analyzer = _occ()
    m = lnsurf_cad.read_mesh(os.path.join(SAMPLES, "linnor_saddle.obj"))
    s = interpolate_linnor(m)
    assert s.n_quads == 4 and s.vertex_boundary.sum() == 8
    assert_exact(s)
    desc = s.to_shell_description()
    assert desc.n_faces == 1
    blk = desc.blocks[0]
    assert blk.layout.mults_u.tolist() == [4, 3, 4] and blk.poles.shape == (1, 7, 7, 3)
    assert len(desc.boundary_edges) == 8 == blk.loop_edges.shape[1]
    assert occ.build_shell(s.to_shell_description(merge_grids=False)) is not None
    path = tmp_path / "saddle.step"
    occ.write_step(desc, path)
    (_, shape), = occ.read_step(path)
    assert _n_faces(shape) == 1 and Analyzer(shape).IsValid()
    _assert_merged_face_is_the_patches(s, s.grids[0], shape)


def _assert_merged_face_is_the_patches(s, g, shape):
    """OCCT's merged surface at (i + u, j + v) == patch of cell (i, j) at its (u, v)."""
    from lnsurf_cad.linnor.shell import rotate_nets
    from lnsurf_cad.linnor.surface import quad_eval

    occ, _ = _occ()
    uv = np.random.default_rng(0).uniform(0, 1, (12, 2))
    nu, nv = g.shape
    ii, jj = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    nets = rotate_nets(s.quad_patches[g.cells.ravel()], g.frames.ravel())
    want = quad_eval(nets, np.broadcast_to(uv, (len(nets),) + uv.shape))
    pts = (uv[None] + np.stack([ii.ravel(), jj.ravel()], -1)[:, None, :]).reshape(1, -1, 2)
    got = occ.evaluate_faces(shape, pts)[0].reshape(want.shape)
    assert np.abs(got - want).max() <= 1e-12 * max(1.0, np.abs(want).max())
    # and the grid corners are the mesh vertices
    assert np.array_equal(nets[:, 0, 0], s.vertices[g.vertices[:-1, :-1].ravel()])


def test_height_field_is_one_face(tmp_path):
    occ, Analyzer = _occ()
    s = interpolate_linnor(make_mesh(paraboloid(41)))  # 1600 bicubic patches
    assert_exact(s)
    assert len(s.grids) == 1 and s.grids[0].shape == (40, 40)
    desc = s.to_shell_description()
    assert desc.n_faces == 1 and description_edge_gap(desc) <= 1e-12
    assert s.to_shell_description(merge_grids=False).n_faces == 1600
    shell = occ.build_shell(desc)
    assert Analyzer(shell).IsValid()
    path = tmp_path / "hf.step"
    occ.write_step(desc, path)
    assert _n_faces(occ.read_step(path)[0][1]) == 1


def test_merged_grid_with_rotated_quads(tmp_path):
    """Quads stored with arbitrary starting corners: the grid frames differ from cell to
    cell and the nets are re-indexed; the merged face is still exactly the patches."""
    occ, Analyzer = _occ()
    V, Q, N = paraboloid(7)
    rng = np.random.default_rng(3)
    Q = np.array([np.roll(q, int(r)) for q, r in zip(Q, rng.integers(0, 4, len(Q)), strict=True)])
    s = interpolate_linnor(make_mesh((V, Q, N), random_similarity(4)))
    (g,) = s.grids
    assert len(np.unique(g.frames)) == 4
    desc = s.to_shell_description()
    assert desc.n_faces == 1 and description_edge_gap(desc) <= 1e-12
    shell = occ.build_shell(desc)
    assert Analyzer(shell).IsValid()
    path = tmp_path / "rot.step"
    occ.write_step(desc, path)
    (_, shape), = occ.read_step(path)
    _assert_merged_face_is_the_patches(s, g, shape)


def test_grids_on_irregular_quad_meshes():
    """Grids stop at triangles, at boundaries and before closing on themselves."""
    s = interpolate_linnor(make_mesh(cube()))
    sizes = sorted(g.cells.size for g in s.grids)
    assert sum(sizes) <= 6 and all(x >= 2 for x in sizes)
    for g in s.grids:  # grid points are distinct vertices
        assert len(np.unique(g.vertices)) == g.vertices.size
    s = interpolate_linnor(make_mesh(mixed_grid()))
    assert sum(g.cells.size for g in s.grids) == s.n_quads == 20
    assert s.to_shell_description().n_faces == len(s.grids) + s.n_triangles


# ---------------------------------------------------------------------------- speed


def test_tangent_system_rate():
    """The tangent systems of a 200 × 200 grid are consistent to round-off; the rate is
    printed (its target lives in benchmarks/bench_linnor.py: no timed assertions in
    tests, the machines are noisy)."""
    V, Q, N = paraboloid(200)
    topo = build_topology(Q, np.zeros((0, 3), np.int64), len(V))
    _, _, om, _, _ = tg.shape_values(V, N, topo.edges)
    wh = tg.half_weights(om)
    best = np.inf
    for _ in range(3):
        t = time.perf_counter()
        _, res, _, _ = tg.solve_tangents(topo, V, N, wh)
        best = min(best, time.perf_counter() - t)
    rate = len(V) / best
    print(f"\ntangent systems: {rate:,.0f} vertices/s ({len(V)} vertices in {best:.3f} s)")
    assert res.max() <= 1e-12
