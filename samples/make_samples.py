"""Write the small sample meshes in ``samples/``, with EXACT analytic vertex normals.

Run ``python3 samples/make_samples.py [output_dir]``.  Needs numpy and lnsurf_cad only.

Files (all consistently oriented, normals pointing outward / away from the centre):

* ``sphere_octant.obj``    octant x, y, z >= 0 of the sphere of radius 10 (``f v//vn``)
* ``bump.stl``             the same triangles as binary STL (normals to be estimated)
* ``ellipsoid.ply``        closed ellipsoid, semi-axes 3.5, 5, 7.5 (binary PLY)
* ``ellipsoid_octant.obj`` octant of the same ellipsoid
* ``egg_quarter.obj``      quarter of an egg-shaped surface of revolution, 8 x 6 QUADS
* ``torus_patch.obj``      outer part of the torus R = 10, r = 3 (|tube angle| <= 55°, so
  the Gaussian curvature is positive), 60° around the axis

Tests import this file with importlib and use :func:`icosphere`, :func:`octant_grid`,
:func:`mesh_quality`, and the ``make_*`` functions.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
if str(HERE.parent) not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, str(HERE.parent))

from lnsurf_cad.mesh import Mesh, write_obj, write_ply  # noqa: E402

ELLIPSOID_AXES = (3.5, 5.0, 7.5)
SPHERE_RADIUS = 10.0
TORUS_R, TORUS_r = 10.0, 3.0
QUAD_FILE = "egg_quarter.obj"  # the one sample written with quads (the others: triangles)


# --------------------------------------------------------------------------- building blocks


def icosphere(level: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit icosphere: the icosahedron with each triangle split into 4 ``level`` times,
    vertices projected radially onto the unit sphere.  Faces counter-clockwise seen from
    outside.  (10 * 4**level + 2 vertices, 20 * 4**level faces.)"""
    t = (1.0 + 5.0**0.5) / 2.0
    v = np.array(
        [
            [-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0],
            [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
            [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1],
        ],
        dtype=float,
    )  # fmt: skip
    f = np.array(
        [
            [0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
            [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
            [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
            [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1],
        ],
        dtype=np.int64,
    )  # fmt: skip
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    for _ in range(level):
        e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        key = np.sort(e, axis=1)
        uniq, inv = np.unique(key, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        mid = v[uniq[:, 0]] + v[uniq[:, 1]]
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        m = len(v) + inv.reshape(3, -1).T  # midpoints of edges 01, 12, 20
        v = np.concatenate([v, mid])
        a, b, c = f[:, 0], f[:, 1], f[:, 2]
        m01, m12, m20 = m[:, 0], m[:, 1], m[:, 2]
        f = np.concatenate(
            [
                np.stack([a, m01, m20], 1),
                np.stack([b, m12, m01], 1),
                np.stack([c, m20, m12], 1),
                np.stack([m01, m12, m20], 1),
            ]
        )
    return v, f


def octant_grid(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The planar triangle (1,0,0), (0,1,0), (0,0,1) split into n² triangles; faces
    counter-clockwise seen from the side of (1, 1, 1).  Points on its edges have exact
    zero coordinates."""
    idx = {}
    pts = []
    for i in range(n + 1):
        for j in range(n + 1 - i):
            idx[i, j] = len(pts)
            pts.append(((n - i - j) / n, i / n, j / n))
    faces = []
    for i in range(n):
        for j in range(n - i):
            faces.append((idx[i, j], idx[i + 1, j], idx[i, j + 1]))
            if i + j + 2 <= n:
                faces.append((idx[i + 1, j], idx[i + 1, j + 1], idx[i, j + 1]))
    v = np.array(pts, dtype=float)
    f = np.array(faces, dtype=np.int64)
    nrm = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    flip = nrm @ np.ones(3) < 0
    f[flip] = f[flip][:, [0, 2, 1]]
    return v, f


def grid_quads(nu: int, nv: int) -> np.ndarray:
    """(nu*nv, 4) quads of a (nu+1) x (nv+1) vertex grid numbered i*(nv+1) + j, in the
    cyclic order (i,j), (i+1,j), (i+1,j+1), (i,j+1)."""
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    i, j = i.ravel(), j.ravel()
    k = nv + 1
    return np.stack([i * k + j, (i + 1) * k + j, (i + 1) * k + j + 1, i * k + j + 1], axis=1)


def project_ellipsoid(p: np.ndarray, axes=ELLIPSOID_AXES) -> np.ndarray:
    """Radial projection (along the ray from the centre) onto the ellipsoid."""
    a = np.asarray(axes, dtype=float)
    return p / np.sqrt(((p / a) ** 2).sum(axis=1, keepdims=True))


def ellipsoid_normals(p: np.ndarray, axes=ELLIPSOID_AXES) -> np.ndarray:
    """Unit outward normals of the ellipsoid at points p on it (the implicit gradient)."""
    g = p / np.asarray(axes, dtype=float) ** 2
    return g / np.linalg.norm(g, axis=1, keepdims=True)


def mesh_quality(v: np.ndarray, f: np.ndarray) -> tuple[float, float]:
    """(smallest angle in degrees, largest edge-length ratio longest/shortest of a face)."""
    p = v[f]
    angles = []
    lengths = []
    for k in range(3):
        a = p[:, (k + 1) % 3] - p[:, k]
        b = p[:, (k + 2) % 3] - p[:, k]
        cosang = (a * b).sum(1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
        angles.append(np.degrees(np.arccos(np.clip(cosang, -1, 1))))
        lengths.append(np.linalg.norm(a, axis=1))
    lengths = np.stack(lengths, 1)
    return float(np.min(angles)), float((lengths.max(1) / lengths.min(1)).max())


# --------------------------------------------------------------------------- the samples


def make_sphere_octant(n: int = 8, radius: float = SPHERE_RADIUS) -> Mesh:
    g, f = octant_grid(n)
    u = g / np.linalg.norm(g, axis=1, keepdims=True)  # zero coordinates stay exactly 0
    return Mesh.from_arrays(radius * u, f, normals=u)


def make_ellipsoid(level: int = 3, axes=ELLIPSOID_AXES) -> Mesh:
    u, f = icosphere(level)
    v = project_ellipsoid(u, axes)  # radial projection keeps the triangles well shaped
    return Mesh.from_arrays(v, f, normals=ellipsoid_normals(v, axes))


def make_ellipsoid_octant(n: int = 10, axes=ELLIPSOID_AXES) -> Mesh:
    g, f = octant_grid(n)
    v = project_ellipsoid(g, axes)
    return Mesh.from_arrays(v, f, normals=ellipsoid_normals(v, axes))


def egg_profile(t: np.ndarray, width: float = 4.0, height: float = 5.5, e: float = 0.15):
    """Convex egg profile (rho(t), z(t)) and its derivatives, t in (0, pi): blunt end at
    the bottom (z = -height at t = 0)."""
    rho = width * np.sin(t) * (1.0 + e * np.cos(t))
    drho = width * (np.cos(t) * (1.0 + e * np.cos(t)) - e * np.sin(t) ** 2)
    z = -height * np.cos(t)
    dz = height * np.sin(t)
    return rho, drho, z, dz


def make_egg_quarter(nt: int = 8, nphi: int = 6, t0: float = 0.8) -> Mesh:
    """Quarter (0 <= phi <= 90°) of the egg of revolution, band t0 <= t <= pi - t0 around
    the waist (the poles would give degenerate quads), as nt x nphi quads."""
    t = np.linspace(t0, np.pi - t0, nt + 1)
    phi = np.linspace(0.0, np.pi / 2, nphi + 1)
    T, P = np.meshgrid(t, phi, indexing="ij")
    T, P = T.ravel(), P.ravel()
    rho, drho, z, dz = egg_profile(T)
    c, s = np.cos(P), np.sin(P)
    c[P == np.pi / 2] = 0.0  # exact on the plane x = 0
    v = np.stack([rho * c, rho * s, z], axis=1)
    nrm = np.stack([dz * c, dz * s, -drho], axis=1)  # outward: (S_phi x S_t) / |...|
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    q = grid_quads(nt, nphi)[:, ::-1]  # reversed: counter-clockwise seen from outside
    return Mesh.from_arrays(v, q, normals=nrm)


def make_torus_patch(
    nu: int = 12, nv: int = 6, u_max_deg: float = 60.0, v_max_deg: float = 55.0
) -> Mesh:
    """Outer part of the torus R = 10, r = 3: 0 <= u <= u_max around the axis and
    |v| <= v_max around the tube (v = 0 on the outer equator), so K > 0."""
    u = np.radians(np.linspace(0.0, u_max_deg, nu + 1))
    w = np.radians(np.linspace(-v_max_deg, v_max_deg, nv + 1))
    U, W = np.meshgrid(u, w, indexing="ij")
    U, W = U.ravel(), W.ravel()
    ring = TORUS_R + TORUS_r * np.cos(W)
    v = np.stack([ring * np.cos(U), ring * np.sin(U), TORUS_r * np.sin(W)], axis=1)
    nrm = np.stack([np.cos(W) * np.cos(U), np.cos(W) * np.sin(U), np.sin(W)], axis=1)
    q = grid_quads(nu, nv)  # (u, v) order: S_u x S_v points outward
    return Mesh.from_arrays(v, q, normals=nrm)


def write_binary_stl(path, vertices: np.ndarray, faces: np.ndarray, title: str = "") -> None:
    """Binary STL (float32), facet normals from the vertex order.  Atomic."""
    p = vertices[faces]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    rec = np.zeros(len(faces), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["n"] = n
    rec["v"] = p
    header = title.encode("ascii", "replace")[:80].ljust(80, b" ")
    payload = header + np.uint32(len(faces)).astype("<u4").tobytes() + rec.tobytes()
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix="." + path.name + ".", dir=path.parent)
    with os.fdopen(fd, "wb") as fh:
        fh.write(payload)
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)


def write_samples(out_dir=HERE) -> dict[str, Mesh]:
    """Write all sample files into out_dir; returns {file name: mesh}."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    a, b, c = ELLIPSOID_AXES
    meshes = {
        "sphere_octant.obj": (make_sphere_octant(), "octant of the sphere x²+y²+z² = 10²"),
        "ellipsoid.ply": (make_ellipsoid(), f"ellipsoid (x/{a})²+(y/{b})²+(z/{c})² = 1"),
        "ellipsoid_octant.obj": (
            make_ellipsoid_octant(),
            f"octant x,y,z >= 0 of the ellipsoid (x/{a})²+(y/{b})²+(z/{c})² = 1",
        ),
        "egg_quarter.obj": (
            make_egg_quarter(),
            "quarter of an egg of revolution: rho = 4 sin t (1 + 0.15 cos t), "
            "z = -5.5 cos t, 0.8 <= t <= pi - 0.8, 0 <= phi <= 90 deg (quads)",
        ),
        "torus_patch.obj": (
            make_torus_patch(),
            "torus R = 10, r = 3, 0 <= u <= 60 deg, |v| <= 55 deg (outer, K > 0)",
        ),
    }
    for name, (mesh, what) in meshes.items():
        comment = f"{what}\nexact analytic unit normals; written by samples/make_samples.py"
        if name.endswith(".ply"):
            write_ply(out / name, mesh, comment=comment.replace("²", "^2"))
        else:
            write_obj(out / name, mesh, keep_quads=name == QUAD_FILE, comment=comment)
    sphere = meshes["sphere_octant.obj"][0]
    write_binary_stl(out / "bump.stl", sphere.vertices, sphere.faces, "octant of sphere r=10")
    result = {name: m for name, (m, _) in meshes.items()}
    result["bump.stl"] = sphere
    return result


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else HERE
    meshes = write_samples(out)
    for name, m in meshes.items():
        angle, ratio = mesh_quality(m.vertices, m.faces)
        size = (out / name).stat().st_size
        print(
            f"{name:22s} {size:7d} bytes  {m.n_vertices:4d} vertices  {m.n_faces:5d} triangles"
            f"{f'  ({m.n_quads} quads)' if name == QUAD_FILE else '':12s}"
            f"  min angle {angle:5.1f}°  max edge ratio {ratio:4.2f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
