"""Regenerate the LINNOR sample meshes (exact normals, quads kept as quads).

    python samples/linnor_make_samples.py

* ``linnor_saddle.obj``: Peters Fig. 6.2, the four-patch saddle: 3 × 3 points of
  z = (x² - y²)/2 over [-1, 1]² (one 4-valent even point, consistent by symmetry).
* ``linnor_cube.obj``: Table 1, the 8 vertices of the cube on the unit sphere with the
  sphere's normals (6 quads, closed).
* ``linnor_even_point.obj``: an inconsistent even point: 3 × 3 points on the ellipsoid
  x² + y²/2 + z² = 4 with the centre moved to (0.3, -0.15); S^k ≠ 0 there (Theorem 4.2),
  LINNOR reports the least-squares tangents and the measured G¹ defect.
* ``linnor_mixed.obj``: quads and triangles on z = 0.3 x² + 0.2 y² + 0.1 x y (a 5 × 5
  grid whose middle row of quads is split into triangles; all points stay consistent).
"""

from __future__ import annotations

import os

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def _grid_quads(n: int) -> np.ndarray:
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    a = (i * n + j).ravel()
    return np.stack([a, a + n, a + n + 1, a + 1], axis=1)


def saddle():
    x, y = np.meshgrid(np.linspace(-1, 1, 3), np.linspace(-1, 1, 3), indexing="ij")
    V = np.stack([x, y, 0.5 * (x * x - y * y)], -1).reshape(-1, 3)
    N = np.stack([-x, y, np.ones_like(x)], -1).reshape(-1, 3)
    return V, [list(q) for q in _grid_quads(3)], N / np.linalg.norm(N, axis=1, keepdims=True)


def cube():
    V = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    V /= np.sqrt(3.0)
    F = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    return V, F, V.copy()


def even_point():
    x, y = np.meshgrid([-1.0, 0.0, 1.0], [-1.0, 0.0, 1.0], indexing="ij")
    x[1, 1], y[1, 1] = 0.3, -0.15
    z = np.sqrt(4.0 - x * x - 0.5 * y * y)
    V = np.stack([x, y, z], -1).reshape(-1, 3)
    N = np.stack([x, 0.5 * y, z], -1).reshape(-1, 3)
    return V, [list(q) for q in _grid_quads(3)], N / np.linalg.norm(N, axis=1, keepdims=True)


def mixed():
    n = 5
    x, y = np.meshgrid(np.linspace(-1, 1, n), np.linspace(-1, 1, n), indexing="ij")
    V = np.stack([x, y, 0.3 * x * x + 0.2 * y * y + 0.1 * x * y], -1).reshape(-1, 3)
    N = np.stack([-(0.6 * x + 0.1 * y), -(0.4 * y + 0.1 * x), np.ones_like(x)], -1)
    N = N.reshape(-1, 3)
    polys = []
    for q in _grid_quads(n):
        i = q[0] // n
        if i == 2:  # middle row: split along the same diagonal direction
            polys += [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
        else:
            polys.append(list(q))
    return V, polys, N / np.linalg.norm(N, axis=1, keepdims=True)


def main() -> None:
    import sys

    sys.path.insert(0, os.path.dirname(HERE))
    from lnsurf_cad.mesh import Mesh, validate_mesh, write_obj

    for name, make, comment in (
        ("linnor_saddle.obj", saddle, "Peters 1990 Fig. 6.2: four-patch saddle z=(x^2-y^2)/2"),
        ("linnor_cube.obj", cube, "Peters 1990 Table 1: 8 points of the unit sphere (cube)"),
        ("linnor_even_point.obj", even_point, "inconsistent even point (Peters Thm 4.2)"),
        ("linnor_mixed.obj", mixed, "quads and triangles on z=0.3x^2+0.2y^2+0.1xy"),
    ):
        V, F, N = make()
        mesh = validate_mesh(Mesh.from_arrays(V, F, N))
        write_obj(os.path.join(HERE, name), mesh, comment=comment)


if __name__ == "__main__":
    main()
