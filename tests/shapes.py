"""Analytic test shapes with exact normals, and random similarity transforms."""

from __future__ import annotations

import numpy as np

from lnsurf_cad.mesh import Mesh, validate_mesh


def grid_faces(nu: int, nv: int) -> np.ndarray:
    """Triangles of an nu × nv vertex grid (row-major), counter-clockwise in (i, j)."""
    i, j = np.meshgrid(np.arange(nu - 1), np.arange(nv - 1), indexing="ij")
    a = (i * nv + j).ravel()
    b, c, d = a + nv, a + nv + 1, a + 1
    return np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def ellipsoid_patch(n=10, axes=(3.5, 5.0, 7.5), theta=(0.05, np.pi / 2 - 0.05),
                    phi=(0.05, np.pi / 2 - 0.05)):
    """Grid over an ellipsoid (octant by default), outward normals from the gradient."""
    t, p = np.meshgrid(np.linspace(*theta, n), np.linspace(*phi, n), indexing="ij")
    u = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1).reshape(-1, 3)
    a = np.asarray(axes, float)
    V = u * a
    N = u / a
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    F = grid_faces(n, n)
    # orient counter-clockwise seen from the normals
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    flip = np.einsum("ij,ij->i", fn, N[F].sum(1)) < 0
    F[flip] = F[flip][:, ::-1]
    return V, F, N


def torus_patch(n=10, R=10.0, r=3.0, tube=(-0.9, 0.9), around=(0.0, 1.2)):
    """Outer (elliptic) part of a torus: K > 0 for |tube angle| < π/2."""
    a, b = np.meshgrid(np.linspace(*around, n), np.linspace(*tube, n), indexing="ij")
    N = np.stack([np.cos(b) * np.cos(a), np.cos(b) * np.sin(a), np.sin(b)], -1).reshape(-1, 3)
    c = np.stack([np.cos(a), np.sin(a), 0 * a], -1).reshape(-1, 3)
    V = R * c + r * N
    F = grid_faces(n, n)
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    flip = np.einsum("ij,ij->i", fn, N[F].sum(1)) < 0
    F[flip] = F[flip][:, ::-1]
    return V, F, N


def saddle_patch(n=12, h=0.15):
    """Graph z = h (x² - y²) over [-1, 1]²: hyperbolic everywhere (K < 0)."""
    x, y = np.meshgrid(np.linspace(-1, 1, n), np.linspace(-1, 1, n), indexing="ij")
    z = h * (x**2 - y**2)
    V = np.stack([x, y, z], -1).reshape(-1, 3)
    N = np.stack([-2 * h * x, 2 * h * y, np.ones_like(x)], -1).reshape(-1, 3)
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    return V, grid_faces(n, n), N


def icosphere(level=2, radius=1.0):
    """Closed sphere mesh: subdivided icosahedron, exact normals."""
    t = (1 + 5**0.5) / 2
    V = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                  [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], float)
    F = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9],
                  [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2],
                  [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
                  [8, 6, 7], [9, 8, 1]])
    V = list(V / np.linalg.norm(V, axis=1, keepdims=True))
    for _ in range(level):
        cache = {}

        def mid(a, b, cache=cache):
            k = (min(a, b), max(a, b))
            if k not in cache:
                m = V[a] + V[b]
                V.append(m / np.linalg.norm(m))
                cache[k] = len(V) - 1
            return cache[k]

        nf = []
        for a, b, c in F:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            nf += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
        F = np.array(nf)
    V = np.array(V)
    return V * radius, F, V.copy()


def random_similarity(seed: int, scale_range=(0.01, 100.0)):
    """(R, t, s): random rotation, translation and uniform scale."""
    rng = np.random.default_rng(seed)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    a, b, c, d = q
    R = np.array([[a*a+b*b-c*c-d*d, 2*(b*c-a*d), 2*(b*d+a*c)],
                  [2*(b*c+a*d), a*a-b*b+c*c-d*d, 2*(c*d-a*b)],
                  [2*(b*d-a*c), 2*(c*d+a*b), a*a-b*b-c*c+d*d]])
    s = float(np.exp(rng.uniform(np.log(scale_range[0]), np.log(scale_range[1]))))
    t = rng.normal(size=3) * 100 * s
    return R, t, s


def mesh(V, F, N, motion=None) -> Mesh:
    """Validated Mesh, optionally moved by a similarity (R, t, s)."""
    if motion is not None:
        R, t, s = motion
        V = s * V @ R.T + t
        N = N @ R.T
    return validate_mesh(Mesh.from_arrays(V, F, N))


def without_normals(src: str, out) -> str:
    """Write the mesh file ``src`` to ``out`` (an OBJ path) with only its v/f lines (no
    normals: they are estimated when it is read).  Returns ``out`` as a string."""
    from pathlib import Path

    from lnsurf_cad.mesh import read_mesh

    m = read_mesh(src)
    Path(out).write_text(
        "".join(f"v {float(x)!r} {float(y)!r} {float(z)!r}\n" for x, y, z in m.vertices)
        + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in m.faces))
    return str(out)


CYL_R, CYL_H = 1.0, 1.5


def capped_cylinder_scan(h=0.04, noise=1e-4, motion=None):
    """A closed cylinder (radius CYL_R, height CYL_H) sampled at spacing h as a scanner
    would (a ring grid on the side, concentric rings on the caps, Delaunay), vertices
    moved by Gaussian noise of ``noise`` × size, no normals: sharp rims and planar caps.
    Returns (V, F, size, distance to the true surface in the moved frame)."""
    from scipy.spatial import Delaunay

    n, nz = int(round(2 * np.pi * CYL_R / h)), int(round(CYL_H / h))
    th = 2 * np.pi * np.arange(n) / n
    z = np.linspace(-CYL_H / 2, CYL_H / 2, nz + 1)
    side = np.stack(np.broadcast_arrays(CYL_R * np.cos(th), CYL_R * np.sin(th),
                                        z[:, None]), axis=-1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nz), np.arange(n), indexing="ij")
    a, b = i * n + j, i * n + (j + 1) % n
    faces = [np.stack([a, b, b + n], -1).reshape(-1, 3), np.stack([a, b + n, a + n],
                                                                   -1).reshape(-1, 3)]
    points = [side]
    rings = int(round(CYL_R / h))
    for zc, rim, up in ((-CYL_H / 2, 0, False), (CYL_H / 2, nz * n, True)):
        inner = [np.zeros((1, 2))]
        for k in range(1, rings):
            r = CYL_R * k / rings
            m = max(6, int(round(2 * np.pi * r / h)))
            t = 2 * np.pi * (np.arange(m) + 0.5 * k) / m
            inner.append(np.stack([r * np.cos(t), r * np.sin(t)], axis=1))
        inner = np.concatenate(inner)
        tri = Delaunay(np.concatenate([inner, side[:n, :2]])).simplices
        first = sum(len(p) for p in points)
        ids = np.concatenate([first + np.arange(len(inner)), rim + np.arange(n)])
        T = ids[tri]
        faces.append(T if up else T[:, ::-1])  # counter-clockwise seen from outside
        points.append(np.concatenate([inner, np.full((len(inner), 1), zc)], axis=1))
    V = np.concatenate(points)
    size = float(np.linalg.norm(V.max(0) - V.min(0)))
    V = V + np.random.default_rng(1).normal(scale=noise * size, size=V.shape)
    R, t, s = motion if motion is not None else (np.eye(3), np.zeros(3), 1.0)

    def truth(X):
        u = ((X - t) @ R) / s
        dr, dz = np.hypot(u[:, 0], u[:, 1]) - CYL_R, np.abs(u[:, 2]) - CYL_H / 2
        out = np.hypot(np.maximum(dr, 0), np.maximum(dz, 0))
        return s * np.abs(np.minimum(np.maximum(dr, dz), 0) + out)

    return s * V @ R.T + t, np.concatenate(faces), s * size, truth
