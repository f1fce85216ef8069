"""Speed of LINNOR on quad grids of about 1,000 / 10,000 / 100,000 vertices.

Prints, per size: the tangent-system rate (vertices per second, best of 3, with BLAS
limited to one thread as in the library and, for comparison, unlimited), the time of
each stage of ``interpolate_linnor`` (from its progress callback), the total, the
shell description (merged: one face), and with ``--occ`` the OCCT shell and STEP write
of the merged face.

    python benchmarks/bench_linnor.py [--sizes 1000,10000,100000] [--occ]

The grid is z = 0.3 x² + 0.2 y² + 0.1 x y over [-1, 1]² with exact normals (every
interior point is a consistent 4-valent even point, so the SVD path of (5) is timed).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from lnsurf_cad.linnor import interpolate_linnor, measure_linnor  # noqa: E402
from lnsurf_cad.linnor import tangents as tg  # noqa: E402
from lnsurf_cad.linnor.topology import build_topology  # noqa: E402
from lnsurf_cad.mesh import Mesh  # noqa: E402


def grid_mesh(n: int) -> Mesh:
    x, y = np.meshgrid(np.linspace(-1, 1, n), np.linspace(-1, 1, n), indexing="ij")
    V = np.stack([x, y, 0.3 * x * x + 0.2 * y * y + 0.1 * x * y], -1).reshape(-1, 3)
    N = np.stack([-(0.6 * x + 0.1 * y), -(0.4 * y + 0.1 * x), np.ones_like(x)], -1)
    N = N.reshape(-1, 3)
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    a = (i * n + j).ravel()
    Q = np.stack([a, a + n, a + n + 1, a + 1], 1)
    return Mesh(vertices=V, normals=N, faces=np.zeros((0, 3), np.int64), quads=Q,
                face_quads=np.zeros(0, np.int64))


def tangent_rate(mesh: Mesh, limit_threads: bool) -> float:
    V, N = mesh.vertices, mesh.normals
    topo = build_topology(mesh.quads, np.zeros((0, 3), np.int64), len(V))
    wh = tg.half_weights(tg.shape_values(V, N, topo.edges)[2])
    saved = tg.single_blas_thread
    if not limit_threads:
        import contextlib

        tg.single_blas_thread = contextlib.nullcontext
    try:
        best = np.inf
        for _ in range(3):
            t = time.perf_counter()
            tg.solve_tangents(topo, V, N, wh)
            best = min(best, time.perf_counter() - t)
    finally:
        tg.single_blas_thread = saved
    return len(V) / best


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="1000,10000,100000")
    ap.add_argument("--occ", action="store_true", help="also build the OCCT shell, write STEP")
    args = ap.parse_args()
    for target in [int(s) for s in args.sizes.split(",")]:
        n = max(3, int(round(np.sqrt(target))))
        mesh = grid_mesh(n)
        r1 = tangent_rate(mesh, True)
        r2 = tangent_rate(mesh, False)
        stamps = []
        t0 = time.perf_counter()
        surface = interpolate_linnor(
            mesh, progress=lambda s, f, st=stamps: st.append((s, time.perf_counter())))
        total = time.perf_counter() - t0
        t = time.perf_counter()
        desc = surface.to_shell_description()
        t_desc = time.perf_counter() - t
        t = time.perf_counter()
        meas = measure_linnor(surface)
        t_meas = time.perf_counter() - t
        print(f"\n{n * n:,} vertices ({(n - 1) ** 2:,} bicubic patches, {desc.n_faces} face)")
        print(f"  tangent systems: {r1:,.0f} vertices/s (1 BLAS thread), "
              f"{r2:,.0f} vertices/s (unlimited)")
        for (s, a), (_, b) in zip(stamps[:-1], stamps[1:], strict=True):
            print(f"  {s:<22s} {b - a:8.3f} s")
        print(f"  {'interpolate_linnor':<22s} {total:8.3f} s total")
        print(f"  {'shell description':<22s} {t_desc:8.3f} s")
        print(f"  {'measure_linnor':<22s} {t_meas:8.3f} s   (G1 {meas.g1_angle:.1e} rad)")
        if args.occ:
            from lnsurf_cad.occ import build_shell, write_step

            t = time.perf_counter()
            shell = build_shell(desc)
            t_b = time.perf_counter() - t
            with tempfile.TemporaryDirectory() as td:
                t = time.perf_counter()
                write_step([("base", shell)], os.path.join(td, "b.step"))
                t_w = time.perf_counter() - t
                size = os.path.getsize(os.path.join(td, "b.step"))
            print(f"  {'OCCT shell':<22s} {t_b:8.3f} s")
            print(f"  {'STEP write':<22s} {t_w:8.3f} s   ({size / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
