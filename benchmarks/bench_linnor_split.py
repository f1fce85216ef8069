"""LINNOR before and after splitting facets at inconsistent points (issue 12).

For each mesh of ``tests/linnor_meshes.py`` (plus larger egg grids for the timing):
facets, inconsistent points of Peters' plain scheme, its G¹ defect (core Bézier nets
and, with ``--occ``, measured by OCCT on the STEP read back), the facets the default
splits, the G¹ angle after splitting (core / STEP), build times and STEP sizes.

    python benchmarks/bench_linnor_split.py [--occ] [--sizes 9x7,41x31,161x121]

Writes nothing unless ``--markdown PATH`` is given (the table, for benchmarks/results).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [os.path.join(HERE, ".."), os.path.join(HERE, "..", "tests")]

from linnor_meshes import SPLIT_CASES, egg_quarter  # noqa: E402

from lnsurf_cad.linnor import interpolate_linnor, measure_linnor  # noqa: E402
from lnsurf_cad.mesh import Mesh, validate_mesh  # noqa: E402


def _step_g1(surface, path):
    from lnsurf_cad import occ
    from lnsurf_cad.preview.step_source import _Topology, measure_g1
    from lnsurf_cad.step_writer import write_step_native

    desc = surface.to_shell_description(merge_grids=False)
    write_step_native([desc], path)
    ((_, shape),) = occ.read_step(path)
    g1 = measure_g1(_Topology(shape), surface.bbox_diagonal())[0]
    return g1, os.path.getsize(path) / 1024, desc.n_faces


def _timed(mesh, split):
    best, s = float("inf"), None
    for _ in range(3):
        t = time.perf_counter()
        s = interpolate_linnor(mesh, split=split)
        best = min(best, time.perf_counter() - t)
    return s, best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--occ", action="store_true", help="measure G1 on the STEP with OCCT")
    ap.add_argument("--sizes", default="41x31,161x121",
                    help="extra egg-quarter grids (points u x v), triangles")
    ap.add_argument("--markdown", help="also write the table to this file")
    args = ap.parse_args()
    cases = dict(SPLIT_CASES)
    for size in filter(None, args.sizes.split(",")):
        nu, nv = map(int, size.split("x"))
        cases[f"egg quarter {nu}x{nv} points, triangles"] = (
            lambda nu=nu, nv=nv: egg_quarter(nu, nv))
    head = ("| mesh | facets | inconsistent points | G1 plain core / STEP (rad) | split facets "
            "| G1 split core / STEP (rad) | build plain / split (s) | STEP faces, KB plain / "
            "split |")
    rows = [head, "|" + "---|" * 8]
    tmp = tempfile.mkdtemp()
    for name, make in cases.items():
        V, F, N = make()
        mesh = validate_mesh(Mesh.from_arrays(V, F, N))
        plain, tp = _timed(mesh, "none")
        split, ts = _timed(mesh, "needed")
        gp, gs = measure_linnor(plain).g1_angle, measure_linnor(split).g1_angle
        step = ""
        if args.occ and len(F) <= 5000:
            gpo, kbp, fp = _step_g1(plain, os.path.join(tmp, "p.step"))
            gso, kbs, fs = _step_g1(split, os.path.join(tmp, "s.step"))
            step = (f" / {gpo:.1e}", f" / {gso:.1e}", f"{fp}, {kbp:,.0f} / {fs}, {kbs:,.0f}")
        else:
            step = ("", "", "")
        n_f = plain.n_quads + plain.n_triangles
        rows.append(f"| {name} | {n_f:,} | {len(plain.inconsistent_vertices):,} | {gp:.1e}"
                    f"{step[0]} | {split.n_split:,} | {gs:.1e}{step[1]} | {tp:.3f} / {ts:.3f} "
                    f"| {step[2]} |")
        print(rows[-1], flush=True)
    text = "\n".join(rows)
    print("\n" + text)
    if args.markdown:
        with open(args.markdown, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
