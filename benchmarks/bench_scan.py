"""Scans within a tolerance (issue 14): triangles in, elements out, deviation, exact
share, STEP size, time and peak memory, per scan.

    python benchmarks/bench_scan.py [--levels 4,5,6,7] [--real] [--rel-tol 1e-3]

Synthetic scans: icospheres of the given subdivision levels on an ellipsoid with
Gaussian noise of 1e-4 × size and no normals (20 · 4^level triangles; level 8 is
1.3M); ``--cylinders`` adds noisy scans of a capped cylinder (sharp rims, planar
caps).  ``--real`` adds the bunnies of ../shared/data/real.  Every row runs in a fresh
process (``lnsurf-cad convert``) so that its peak memory is its own.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [os.path.join(HERE, ".."), os.path.join(HERE, "..", "tests")]
REAL = os.path.join(HERE, "..", "..", "shared", "data", "real")


def synthetic(level: int, path: str) -> float:
    from shapes import icosphere

    V, F, _ = icosphere(level)
    V = V * np.array([1.0, 1.4, 0.8])
    size = float(np.linalg.norm(V.max(0) - V.min(0)))
    V = V + np.random.default_rng(0).normal(scale=1e-4 * size, size=V.shape)
    with open(path, "w") as f:
        f.write("".join(f"v {x:.17g} {y:.17g} {z:.17g}\n" for x, y, z in V.tolist()))
        f.write("".join(f"f {a} {b} {c}\n" for a, b, c in (F + 1).tolist()))
    return size


def cylinder(h: float, path: str) -> float:
    from shapes import capped_cylinder_scan

    V, F, size, _ = capped_cylinder_scan(h)
    with open(path, "w") as f:
        f.write("".join(f"v {x:.17g} {y:.17g} {z:.17g}\n" for x, y, z in V.tolist()))
        f.write("".join(f"f {a} {b} {c}\n" for a, b, c in (F + 1).tolist()))
    return size


def run(path: str, tol: float, out: str, offset: bool = True) -> dict:
    t = time.perf_counter()
    extra = ["--offset", repr(10 * tol)] if offset else []
    r = subprocess.run([sys.executable, "-m", "lnsurf_cad.cli", "convert", path, "-o", out,
                        "--tol", repr(tol), *extra], capture_output=True, text=True)
    wall = time.perf_counter() - t
    so = r.stdout
    g = {"code": r.returncode, "s": wall, "err": r.stderr.strip().splitlines()[-1:]}
    patterns = (("tri", r"(\d+) triangles, model size"), ("el", r"LN surface  (\d+) elements"),
                ("red", r"\(([\d.]+)x fewer"), ("d1", r"scan vertices to surface ([\d.e+-]+)"),
                ("d2", r"surface to scan ([\d.e+-]+)"),
                ("exact", r"exact rational on ([\d.]+) %"),
                ("mb", r"([\d.]+) MB STEP"), ("gb", r"peak memory ([\d.]+) GB"),
                ("fac", r"stand up to [\d.e+-]+ \(([\d.e+-]+) x size\)"),
                ("crease", r"(\d+) crease edge\(s\) kept"), ("planes", r"(\d+) planar region"))
    for key, pat in patterns:
        m = re.search(pat, so)
        g[key] = m.group(1) if m else "–"
    return g


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", default="4,5,6")
    ap.add_argument("--real", action="store_true")
    ap.add_argument("--cylinders", default="", help="spacings of capped-cylinder scans, e.g. "
                    "0.04,0.02 (sharp rims, planar caps)")
    ap.add_argument("--rel-tol", type=float, default=1e-3)
    ap.add_argument("--no-offset", action="store_true", help="base surface only (large scans)")
    args = ap.parse_args()
    tmp = tempfile.mkdtemp()
    rows = ["| scan | triangles in | elements out | reduction | deviation scan→LN / LN→scan "
            "(× size) | scan faceting (× size) | crease edges | planar regions | exact share "
            "| STEP MB | time s | peak GB | exit |", "|" + "---|" * 13]
    cases = []
    for lv in filter(None, args.levels.split(",")):
        p = os.path.join(tmp, f"ellipsoid{lv}.obj")
        cases.append((f"noisy ellipsoid, level {lv}", p, synthetic(int(lv), p)))
    for h in filter(None, args.cylinders.split(",")):
        p = os.path.join(tmp, f"cylinder{h}.obj")
        cases.append((f"noisy capped cylinder, spacing {h}", p, cylinder(float(h), p)))
    if args.real:
        import lnsurf_cad

        for name in ("bunny_ipc.ply", "bunny.ply"):
            p = os.path.join(REAL, name)
            V = np.asarray(lnsurf_cad.read_mesh(p).vertices)
            cases.append((name, p, float(np.linalg.norm(V.max(0) - V.min(0)))))
    for name, path, size in cases:
        g = run(path, args.rel_tol * size, os.path.join(tmp, "out.step"), not args.no_offset)
        dev = ("–" if g["d1"] == "–"
               else f"{float(g['d1']) / size:.1e} / {float(g['d2']) / size:.1e}")
        note = "" if g["code"] == 0 else f" ({g['err'][0][:80] if g['err'] else ''})"
        rows.append(f"| {name} | {g['tri']} | {g['el']} | {g['red']} | {dev} | {g['fac']} "
                    f"| {g['crease']} | {g['planes']} "
                    f"| {g['exact']} % | {g['mb']} | {g['s']:.1f} | {g['gb']} "
                    f"| {g['code']}{note} |")
        print(rows[-1], flush=True)
    print("\n".join(rows))


if __name__ == "__main__":
    main()
