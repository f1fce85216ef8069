"""Scans within a tolerance (issue 14): ``convert_mesh`` and ``lnsurf-cad convert SCAN``.

Synthetic noisy scans of an ellipsoid (known truth: the deviation from the true surface
is measured too), under a random similarity; the parts checked alone: distances to
triangles against brute-force sampling, the conforming bisection, the MLS reference on a
quadric and under noise.  The real bunnies are measured in ``benchmarks/bench_scan.py``
(they do not reach the tolerance yet: see the README).
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial import cKDTree
from shapes import CYL_H, CYL_R, capped_cylinder_scan, icosphere, random_similarity

from lnsurf_cad.mesh import Mesh
from lnsurf_cad.scan import SmoothReference, convert_mesh
from lnsurf_cad.scan.distance import TriangleSet, closest_on_triangles
from lnsurf_cad.scan.refine import bisect_longest_edges

AXES = np.array([1.0, 1.4, 0.8])


def noisy_ellipsoid(level=4, noise=1e-4, motion=None):
    """Icosphere on the ellipsoid with axes AXES, vertices moved by Gaussian noise of
    ``noise`` × size, no normals (a scan).  Returns (mesh, size, truth distance)."""
    V, F, _ = icosphere(level)
    V = V * AXES
    size = float(np.linalg.norm(V.max(0) - V.min(0)))
    V = V + np.random.default_rng(0).normal(scale=noise * size, size=V.shape)
    R, t, s = motion if motion is not None else (np.eye(3), np.zeros(3), 1.0)

    def truth(X):
        """Distance of points X (moved frame) to the ellipsoid, to first order."""
        u = ((X - t) @ R) / s / AXES
        g = np.linalg.norm(u / AXES, axis=1)  # |∇| of |u|² / 2 over the axes
        return s * np.abs(np.linalg.norm(u, axis=1) ** 2 - 1) / (2 * g)

    return Mesh.from_arrays(s * V @ R.T + t, F), s * size, truth


def test_closest_point_on_triangles():
    rng = np.random.default_rng(4)
    n = 3000
    A, B, C, P = (rng.normal(size=(n, 3)) for _ in range(4))
    d = np.linalg.norm(closest_on_triangles(P, A, B, C) - P, axis=1)
    g = np.linspace(0, 1, 121)
    u, v = np.meshgrid(g, g)
    inside = (u + v) <= 1
    u, v = u[inside], v[inside]
    X = A[:, None] + u[None, :, None] * (B - A)[:, None] + v[None, :, None] * (C - A)[:, None]
    sampled = np.linalg.norm(X - P[:, None], axis=2).min(axis=1)
    assert np.all(d <= sampled + 1e-12)  # never farther than a point of the triangle
    assert np.all(sampled - d <= 0.02 * np.linalg.norm(B - A, axis=1).max())
    # and the set query agrees with the pairwise one
    V, F, _ = icosphere(3)
    ts = TriangleSet.of(V, F)
    Q = rng.normal(size=(500, 3)) * 1.5
    tri = V[F]
    brute = np.min([np.linalg.norm(closest_on_triangles(
        Q, *(np.broadcast_to(tri[f, i], Q.shape) for i in range(3))) - Q, axis=1)
        for f in range(len(F))], axis=0)
    assert np.abs(ts.distance(Q) - brute).max() <= 1e-14


def test_bisection_is_conforming():
    V, F, _ = icosphere(2)
    marked = np.random.default_rng(1).choice(len(F), 60, replace=False)
    new, F2 = bisect_longest_edges(V, F, marked)
    V2 = np.concatenate([V, new])
    assert len(F2) > len(F) + 60
    # closed and consistently oriented: every directed edge once, its reverse once
    e = np.concatenate([F2[:, [0, 1]], F2[:, [1, 2]], F2[:, [2, 0]]])
    keys = {tuple(x) for x in e.tolist()}
    assert len(keys) == len(e) and all((b, a) in keys for a, b in keys)
    # flat subdivision: the polyhedron is unchanged (same area, same volume)
    def area_volume(V, F):
        a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
        return (np.linalg.norm(np.cross(b - a, c - a), axis=1).sum() / 2,
                np.einsum("ij,ij->", a, np.cross(b, c)) / 6)
    assert np.allclose(area_volume(V, F), area_volume(V2, F2), rtol=1e-13)
    # a vertex copy (two ids at one point, as clean_mesh makes for non-manifold sheets):
    # the edge through it gets one midpoint for both of its triangles, no crack
    s = int(np.argmax(np.linalg.norm(V[np.roll(F[0], -1)] - V[F[0]], axis=1)))
    Vc = np.concatenate([V, V[F[:1, s]]])
    Fc = F.copy()
    Fc[0, s] = len(V)  # face 0 uses the copy at an end of its longest edge
    new, F3 = bisect_longest_edges(Vc, Fc, [0])
    _, canon = np.unique(np.concatenate([Vc, new]), axis=0, return_inverse=True)
    C = canon.reshape(-1)[F3]
    e = np.concatenate([C[:, [0, 1]], C[:, [1, 2]], C[:, [2, 0]]])
    keys = {tuple(x) for x in e.tolist()}
    assert all((b, a) in keys for a, b in keys)


def test_reference_on_a_quadric_and_under_noise():
    x, y = np.meshgrid(np.linspace(-1, 1, 60), np.linspace(-1, 1, 60), indexing="ij")

    def f(x, y):
        return 0.3 * x * x - 0.2 * y * y + 0.1 * x * y

    V = np.stack([x, y, f(x, y)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(59), np.arange(59), indexing="ij")
    a = (i * 60 + j).ravel()
    F = np.concatenate([np.stack([a, a + 60, a + 61], 1), np.stack([a, a + 61, a + 1], 1)])
    q = np.random.default_rng(2).uniform(-0.8, 0.8, (200, 2))
    start = np.stack([q[:, 0], q[:, 1], f(q[:, 0], q[:, 1]) + 0.01], -1)
    X, N = SmoothReference.from_mesh(V, F).project(start)
    assert np.abs(X[:, 2] - f(X[:, 0], X[:, 1])).max() <= 1e-5
    n_true = np.stack([-(0.6 * X[:, 0] + 0.1 * X[:, 1]), 0.4 * X[:, 1] - 0.1 * X[:, 0],
                       np.ones(len(X))], -1)
    n_true /= np.linalg.norm(n_true, axis=1, keepdims=True)
    assert np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", N, n_true), -1, 1))).max() < 0.05
    # noisy samples: the projection is closer to the true surface than the samples (away
    # from the border; 12 neighbours for 6 coefficients trade noise for features)
    Vn = V + np.random.default_rng(3).normal(scale=2e-3, size=V.shape)
    Xn, _ = SmoothReference.from_mesh(Vn, F).project(Vn)
    inner = np.abs(V[:, :2]).max(axis=1) < 0.9
    raw = np.abs(Vn[inner, 2] - f(Vn[inner, 0], Vn[inner, 1]))
    fit = np.abs(Xn[inner, 2] - f(Xn[inner, 0], Xn[inner, 1]))
    print(f"\nMLS reference: rms height error {np.sqrt(np.mean(fit**2)):.2e} from noise "
          f"{np.sqrt(np.mean(raw**2)):.2e}")
    assert np.sqrt(np.mean(fit**2)) < 0.75 * np.sqrt(np.mean(raw**2))


def test_reference_follows_the_sheet_of_a_thin_part():
    """Two parallel sheets 0.02 apart with opposite normals (a thin ear, under a random
    similarity), and scan vertex copies at one position with opposite normals (the folded
    sheets of a split non-manifold vertex, as at bunny.ply's holes).  A point nearer the
    lower sheet goes onto the upper one when its mesh's normal says so (``sheet``); the
    copies are left out of the reference, copies that agree become one point."""
    R, t, sc = random_similarity(11)
    g = np.linspace(-1, 1, 21)
    x, y = (a.ravel() for a in np.meshgrid(g, g, indexing="ij"))
    top = np.stack([x, y, np.full_like(x, 0.01)], -1)
    bottom = np.stack([x, y, np.full_like(x, -0.01)], -1)
    P = np.concatenate([top, bottom])
    N = np.concatenate([np.tile([0, 0, 1.0], (len(x), 1)), np.tile([0, 0, -1.0], (len(x), 1))])
    ref = SmoothReference(points=(P @ R.T) * sc + t, normals=N @ R.T,
                          tree=cKDTree((P @ R.T) * sc + t))
    q = (np.array([[0.05, 0.05, -0.003], [-0.3, 0.2, -0.002]]) @ R.T) * sc + t
    up = np.tile(np.array([0, 0, 1.0]) @ R.T, (2, 1))
    X, n = ref.project(q, sheet=up)
    assert np.abs((((X - t) / sc) @ R)[:, 2] - 0.01).max() < 1e-9  # on the upper sheet
    assert np.einsum("pd,pd->p", n, up).min() > 1 - 1e-9
    X0, _ = ref.project(q)  # the nearest vertex's sheet: the lower one
    assert np.abs((((X0 - t) / sc) @ R)[:, 2] + 0.01).max() < 1e-9
    # vertex copies at one position: opposite normals dropped, agreeing ones merged
    from lnsurf_cad.scan.reference import _one_point_per_position

    Pc = np.array([[0, 0, 0], [0, 0, 0], [1, 0, 0], [1, 0, 0], [2, 0, 0.0]])
    Nc = np.array([[0, 0, 1], [0, 0, -1], [0, 0.1, 1], [0, -0.1, 1], [0, 0, 1.0]])
    Nc /= np.linalg.norm(Nc, axis=1, keepdims=True)
    Pm, Nm = _one_point_per_position(Pc, Nc)
    assert Pm.tolist() == [[1, 0, 0], [2, 0, 0]]
    assert np.allclose(Nm, [[0, 0, 1], [0, 0, 1]])


def test_noisy_ellipsoid_within_tolerance():
    """A scan of 5,120 triangles with noise 1e-4 × size, moved by a similarity: within
    tol = 1e-3 × size both ways, at least 10× fewer elements, regular, G¹, and within
    the tolerance of the true ellipsoid too."""
    from lnsurf_cad.bernstein import tri_eval
    from lnsurf_cad.checks import measure_ln
    from lnsurf_cad.ln.surface import BAD_STATUS

    mesh, size, truth = noisy_ellipsoid(motion=random_similarity(8))
    tol = 1e-3 * size
    res = convert_mesh(mesh, tol)
    s = res.surface
    assert res.within_tolerance and max(res.to_surface, res.to_scan) <= tol
    assert res.reduction >= 10 and res.input_triangles == 5120
    assert not np.isin(s.status, BAD_STATUS).any()
    m = measure_ln(s)
    assert m.g1_angle <= 1e-8 and m.interpolation_error <= 1e-9
    X = tri_eval(s.patches.reshape(-1, 15, 3),
                 np.random.default_rng(5).dirichlet(np.ones(3), 30), 4).reshape(-1, 3)
    assert truth(X).max() <= tol
    # the reported deviation is sampled: independent samples find at most a little more,
    # and still within the tolerance (the elements are refined to SAFETY × tol)
    scan = TriangleSet.of(mesh.vertices, mesh.faces)
    d = scan.distance(X).max()
    assert d <= tol and d <= 1.1 * res.to_scan


def test_refinement_rounds_reach_a_tight_tolerance():
    """Starting coarse (100 triangles) at tol = 5e-4 × size, the local bisection rounds
    get within the tolerance, and every round is recorded."""
    mesh, size, _ = noisy_ellipsoid(noise=2e-5)
    res = convert_mesh(mesh, 5e-4 * size, start=100)
    assert len(res.rounds) >= 2 and res.within_tolerance
    assert res.rounds[0].triangles < res.rounds[-1].triangles
    assert max(res.rounds[0].to_surface, res.rounds[0].to_scan) > 5e-4 * size


def test_cli_convert_scan(tmp_path):
    pytest.importorskip("OCP")
    from lnsurf_cad import occ

    mesh, size, _ = noisy_ellipsoid()
    obj = tmp_path / "scan.obj"
    obj.write_text("".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in mesh.vertices.tolist())
                   + "".join(f"f {a} {b} {c}\n" for a, b, c in (mesh.faces + 1).tolist()))
    out = tmp_path / "scan.step"
    cmd = [sys.executable, "-m", "lnsurf_cad.cli", "convert", str(obj), "-o", str(out),
           "--tol", f"{1e-3 * size!r}", "--offset", "0.05"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    for key in ("5120 triangles", "fewer than the scan's triangles", "within", "faceting",
                "0 crease edge(s) kept",
                "exact rational on 100.0 %", "MB STEP, peak memory"):
        assert key in r.stdout, (key, r.stdout)
    bodies = dict(occ.read_step(out))
    assert set(bodies) == {"base", "offset 0.05"}
    from OCP.BRepCheck import BRepCheck_Analyzer

    assert all(BRepCheck_Analyzer(b).IsValid() for b in bodies.values())
    # CAD-face options are refused for a mesh, in one line, nothing written
    bad = tmp_path / "bad.step"
    r = subprocess.run(cmd[:4] + [str(obj), "-o", str(bad), "--tol", "0.01", "--faces", "1"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "apply to CAD faces" in r.stderr
    assert not os.path.exists(bad)


def _sphere_triangles(level, motion):
    """Icosphere triangles with their exact normals, moved by a similarity."""
    V, F, N = icosphere(level)
    R, t, s = motion
    return (s * V @ R.T + t)[F], (N @ R.T)[F], s


def test_pn_triangle_offset_on_a_sphere():
    """The PN offset vanishes at the corners, is zero for a flat triangle, and on a sphere
    it is the sagitta of the circle through the corners to first order (measured to 2 %)."""
    from lnsurf_cad.scan.facets import pn_normal_offset

    for seed in (1, 2):
        motion = random_similarity(seed)
        P, N, s = _sphere_triangles(3, motion)
        n = len(P)
        for k in range(3):  # corners
            b = np.zeros((n, 3))
            b[:, k] = 1
            assert np.abs(pn_normal_offset(P, N, b)).max() <= 1e-12 * s
        c = np.full((n, 3), 1 / 3)
        off = pn_normal_offset(P, N, c)
        centroid = P.mean(axis=1)
        centre = motion[1]
        sagitta = s - np.linalg.norm(centroid - centre, axis=1)  # true, outwards
        assert np.all(off > 0)
        assert np.abs(off / sagitta - 1).max() < 0.02
        flat = np.repeat(np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])[:, None], 3, axis=1)
        flat /= np.linalg.norm(flat, axis=2, keepdims=True)
        assert np.abs(pn_normal_offset(P, flat, c)).max() <= 1e-12 * s


def test_curved_scan_distance_and_faceting():
    """Points of a finer sphere are at the sagitta from the flat triangles and much
    closer to the curved ones; the faceting is the largest sagitta."""
    from lnsurf_cad.scan.facets import CurvedScan

    motion = random_similarity(5)
    R, t, s = motion
    V, F, N = icosphere(2)
    scan = CurvedScan(TriangleSet.of(s * V @ R.T + t, F), (N @ R.T)[F])
    Vf, _, _ = icosphere(5)
    X = s * Vf @ R.T + t
    flat, curved = scan.distances(X)
    fac = scan.faceting()
    assert 0.5 * fac.max() < flat.max() <= 1.02 * fac.max()
    assert curved.max() < 0.1 * flat.max()
    edge = s * np.linalg.norm(V[F[:, 1]] - V[F[:, 0]], axis=1).max()
    assert fac.max() < edge**2 / (4 * s)  # h² / 8R with h the longest edge, twice over


def test_folding_splits_are_undone_and_not_redone():
    """A refinement step whose splits made elements fold is redone without the splits
    near the folds, and those are never tried again."""
    from types import SimpleNamespace

    from lnsurf_cad import interpolate
    from lnsurf_cad.scan import pipeline as P

    mesh, size, _ = noisy_ellipsoid(level=3)
    run = P._start(mesh, 1e-3 * size)
    surface = interpolate(run.scan, allow_folds=True)
    V = np.asarray(surface.vertices)
    marked = np.arange(0, len(surface.faces), 7)
    X, F, N, step = P._refine(run, surface, marked)
    assert len(step.midpoints) > 10 and len(X) == len(V) + len(step.midpoints)
    # pretend the first new triangle folded
    folded = SimpleNamespace(vertices=X, faces=F)
    first_new = np.flatnonzero((F >= len(V)).any(axis=1))[:1]
    X2, F2, N2, step2 = P._undo_folding_splits(run, folded, first_new, step)
    assert run.undone > 0 and len(step2.midpoints) == len(step.midpoints) - run.undone
    near = np.linalg.norm(step.midpoints - X[F[first_new[0]]].mean(axis=0), axis=1)
    kept = {tuple(p) for p in step2.midpoints.round(12)}
    assert tuple(step.midpoints[np.argmin(near)].round(12)) not in kept
    assert kept <= {tuple(p) for p in step.midpoints.round(12)}
    # every frozen midpoint stays frozen: marking everything again leaves them out
    X3, F3, N3, step3 = P._refine(run, surface, np.arange(len(surface.faces)))
    d, _ = cKDTree(run.frozen).query(step3.midpoints)
    assert d.min() > 1e-9 * size


def test_scan_with_creases_and_planes():
    """A noisy scan of a capped cylinder: the rims stay C⁰ creases on the true rims, the
    caps become two exact plane faces on the true caps, the surface is regular and within
    the tolerance of the scan and of the true surface, under random similarities."""
    from lnsurf_cad.bernstein import tri_eval
    from lnsurf_cad.ln.surface import BAD_STATUS
    from lnsurf_cad.preview.scene import triangle_grid

    for seed in (3, 4):
        R, t, s = motion = random_similarity(seed)
        V, F, size, truth = capped_cylinder_scan(motion=motion)
        mesh = Mesh.from_arrays(V, F)
        tol = 1e-3 * size
        res = convert_mesh(mesh, tol)
        surf = res.surface
        assert res.within_tolerance, (res.to_surface / size, res.to_scan / size)
        assert not np.isin(surf.status, BAD_STATUS).any()
        assert res.reduction >= 10
        # the rims: C0 crease edges whose ends lie on the true rims
        ce = surf.edges[surf.crease_edges]
        assert len(ce) >= 2 * 2 * np.pi * CYL_R / 0.3
        u = ((surf.vertices[np.unique(ce)] - t) @ R) / s
        assert np.abs(np.hypot(u[:, 0], u[:, 1]) - CYL_R).max() * s <= tol
        assert np.abs(np.abs(u[:, 2]) - CYL_H / 2).max() * s <= tol
        # the caps: two planar regions, exact, on the true caps
        assert len(surf.regions) == 2
        cap = surf.region >= 0
        assert surf.exact[cap].all()
        u = ((surf.vertices[np.unique(surf.faces[cap])] - t) @ R) / s
        assert np.abs(np.abs(u[:, 2]) - CYL_H / 2).max() * s <= 0.5 * tol
        # the surface samples against the truth (noise 1e-4 x size on top of the tolerance)
        rst, _ = triangle_grid(6)
        X = tri_eval(surf.patches.reshape(-1, 15, 3), rst, 4).reshape(-1, 3)
        assert truth(X).max() <= tol
        # the outward offset: every rim edge convex, filled by a rolling-ball blend
        from lnsurf_cad.ln.crease_blends import crease_blends

        blends = crease_blends(surf, 10 * tol, 1e-6 * size)
        assert len(blends.edges) == len(ce) and len(blends.skipped) == 0
        assert blends.max_error <= 1e-6 * size


def test_too_coarse_a_first_decimation_starts_again_finer():
    """bunny.ply (16,211 triangles, thin ears, holes): its coarse decimations fold in every
    round; the conversion starts again from twice the triangles each time instead of
    giving up, until one gives a regular surface (written, and reported as not within the
    tolerance: the scan is coarser than 1e-3 x size there).  Which one depends on the
    decimation's and the solvers' rounding: 1,296 triangles until 2026-12-18; on a fresh
    install of 2026-12-22 (numpy 2.4.6, scipy 1.17.1, fast-simplification 0.2.0) 1,296 left
    22 elements folded and 2,592 gave the surface (2,689 elements, 6.0x fewer)."""
    from lnsurf_cad import read_mesh
    from lnsurf_cad.ln.surface import BAD_STATUS

    src = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                       "samples", "real", "bunny.ply")
    mesh = read_mesh(src, normal_tol=0.0)
    res = convert_mesh(mesh, 1e-3 * mesh.bbox_diagonal(), max_rounds=2)
    assert sum("started again from" in n for n in res.notes) >= 1
    s = res.surface
    assert not np.isin(s.status, BAD_STATUS).any()
    assert res.input_triangles >= 5 * s.n_elements
    # the first round folded; the surface returned is a regular round's (a refinement
    # round after it may fold again and be undone)
    assert res.rounds[0].not_regular and any(not r.not_regular for r in res.rounds)
