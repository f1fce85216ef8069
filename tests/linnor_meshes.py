"""Meshes on which Peters' one-patch-per-facet LINNOR is not G¹: inconsistent even points.

Exact normals everywhere; the surfaces are not quadrics (on the graph of a quadratic
polynomial the curvature weights make 4-valent grid points consistent).
"""

from __future__ import annotations

import numpy as np


def _grid_quads(nu: int, nv: int) -> np.ndarray:
    i, j = np.meshgrid(np.arange(nu - 1), np.arange(nv - 1), indexing="ij")
    a = (i * nv + j).ravel()
    return np.stack([a, a + nv, a + nv + 1, a + 1], 1)


def _orient(V, F, N):
    """Facets counter-clockwise seen from the normals."""
    F = np.array(F)
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, -1]] - V[F[:, 0]])
    flip = np.einsum("ij,ij->i", fn, N[F[:, 0]]) < 0
    F[flip] = F[flip][:, ::-1]
    return F


def egg_quarter(nu: int = 9, nv: int = 7, triangles: bool = True):
    """A quarter of an egg (surface of revolution ρ(θ) = a (1 + k cos θ) sin θ,
    z = c cos θ) sampled on an (nu - 1) × (nv - 1) grid of quads; with ``triangles``
    every quad is cut along the same diagonal, so the interior points are 6-valent
    (the issue's 8 × 6 grid: 96 triangles)."""
    a, c, k = 3.0, 4.0, 0.25
    th, ph = np.meshgrid(np.linspace(0.25, np.pi - 0.35, nu), np.linspace(0.1, np.pi / 2 - 0.1, nv),
                         indexing="ij")
    rho = a * (1 + k * np.cos(th)) * np.sin(th)
    drho = a * ((1 + k * np.cos(th)) * np.cos(th) - k * np.sin(th) ** 2)
    V = np.stack([rho * np.cos(ph), 1.1 * rho * np.sin(ph), c * np.cos(th)], -1).reshape(-1, 3)
    xt = np.stack([drho * np.cos(ph), 1.1 * drho * np.sin(ph), -c * np.sin(th)], -1)
    xp = np.stack([-rho * np.sin(ph), 1.1 * rho * np.cos(ph), 0 * th], -1)
    N = np.cross(xp, xt).reshape(-1, 3)  # outwards
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    Q = _orient(V, _grid_quads(nu, nv), N)
    F = np.concatenate([Q[:, [0, 1, 2]], Q[:, [0, 2, 3]]]) if triangles else Q
    return V, F, N


def cube_sphere(n: int = 4, axes=(1.0, 1.3, 0.8)):
    """Closed quad mesh: the six faces of a cube as n × n grids, projected onto an
    ellipsoid (8 points of valence 3, the others 4)."""
    g = np.linspace(-1.0, 1.0, n + 1)
    pts, index, quads = [], {}, []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            ids = np.empty((n + 1, n + 1), dtype=np.int64)
            for i, u in enumerate(g):
                for j, v in enumerate(g):
                    p = np.zeros(3)
                    p[axis], p[(axis + 1) % 3], p[(axis + 2) % 3] = sign, u, v
                    key = tuple(np.round(p, 9))
                    if key not in index:
                        index[key] = len(pts)
                        pts.append(p)
                    ids[i, j] = index[key]
            quads += [[ids[i, j], ids[i + 1, j], ids[i + 1, j + 1], ids[i, j + 1]]
                      for i in range(n) for j in range(n)]
    U = np.array(pts)
    U /= np.linalg.norm(U, axis=1, keepdims=True)
    ax = np.asarray(axes, dtype=float)
    V = U * ax
    N = V / ax**2
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    return V, _orient(V, quads, N), N


def _cubic_graph(x, y):
    z = 0.5 * (x * x + y * y) + 0.3 * x * x * y
    N = np.stack([-(x + 0.6 * x * y), -(y + 0.3 * x * x), np.ones_like(x)], -1)
    return z, N / np.linalg.norm(N, axis=-1, keepdims=True)


def perturbed_grid(n: int = 7, seed: int = 1, amount: float = 0.25):
    """Quad grid on z = (x² + y²)/2 + 0.3 x² y with the interior points moved by up to
    ``amount`` × spacing: 4-valent interior points at irregular places."""
    x, y = np.meshgrid(np.linspace(-1, 1, n), np.linspace(-1, 1, n), indexing="ij")
    h = 2.0 / (n - 1)
    d = np.random.default_rng(seed).uniform(-amount * h, amount * h, (2, n, n))
    d[:, [0, -1], :] = 0.0
    d[:, :, [0, -1]] = 0.0
    x, y = x + d[0], y + d[1]
    z, N = _cubic_graph(x, y)
    V = np.stack([x, y, z], -1).reshape(-1, 3)
    N = N.reshape(-1, 3)
    return V, _orient(V, _grid_quads(n, n), N), N


def mixed_mesh(n: int = 7, seed: int = 2):
    """The perturbed grid with about a third of its quads cut into two triangles (both
    diagonals): 3- to 6-valent points, quads and triangles side by side."""
    V, Q, N = perturbed_grid(n, seed)
    rng = np.random.default_rng(seed)
    polys = []
    for q in Q.tolist():
        r = rng.random()
        if r < 0.17:
            polys += [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
        elif r < 0.33:
            polys += [[q[0], q[1], q[3]], [q[1], q[2], q[3]]]
        else:
            polys.append(q)
    return V, polys, N


SPLIT_CASES = {"egg quarter (96 triangles, 6-valent)": egg_quarter,
               "egg quarter (48 quads)": lambda: egg_quarter(triangles=False),
               "cube sphere (quads, 3- and 4-valent)": cube_sphere,
               "perturbed quad grid": perturbed_grid,
               "mixed quads and triangles": mixed_mesh}
