"""Real meshes made by others through ``lnsurf-cad interpolate`` with default options.

For every mesh of ``samples/real``, OCCT tessellations of its STEP parts and of the small
machined parts of ``lnsurf_cad.occ.sample_parts`` (per-corner normals, as a CAD system's
export), run the command line with one offset (1 % of the
model size) and print one table row: triangles, time, exact share of the area (base, and
offset), fallback elements, inserted vertices, creases, STEP size, and whether anything
stayed folded.  Writes ``benchmarks/results/real_meshes.md``.

    python3 benchmarks/bench_real.py            # ~15 min on 2 cores
    python3 benchmarks/bench_real.py --only fuze bunny_ipc   # re-measure rows in place
    python3 benchmarks/bench_real.py --quick    # the small ones
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
REAL = os.path.join(ROOT, "samples", "real")
OCC = os.path.join(ROOT, "samples", "occ")
OUT = os.path.join(ROOT, "benchmarks", "results", "real_meshes.md")

MESHES = ["fuze.obj", "bunny_ipc.ply", "featuretype.ply", "bunny.ply"]
PARTS = [("ec_turbine-A.stp", 0.01, 0.5), ("bug28366_fuselage.stp", 0.01, 0.5),
         ("ec_soapbox-A.stp", 0.01, 0.5), ("featuretype.STEP", 0.01, 0.5),
         ("ec_turbine-A.stp", 0.002, 0.3), ("bug28366_fuselage.stp", 0.002, 0.3),
         ("ec_soapbox-A.stp", 0.002, 0.3), ("featuretype.STEP", 0.002, 0.3),
         # CAD shapes of samples/occ; STL: no normals (estimated), as from a slicer
         ("Ball.brep", 0.01, 0.5), ("wing.brep", 0.005, 0.4), ("shell1.brep", 0.01, 0.5),
         ("ec_turbine-A.stp", 0.01, 0.5, "stl"), ("wing.brep", 0.01, 0.5, "stl"),
         ("featuretype.STEP", 0.01, 0.5, "stl"), ("ec_soapbox-A.stp", 0.01, 0.5, "stl"),
         ("shell1.brep", 0.01, 0.5, "stl"), ("made:holed_block", 0.01, 0.5, "stl"),
         # small machined parts built with OCCT (lnsurf_cad.occ.sample_parts)
         ("made:holed_block", 0.01, 0.5), ("made:filleted_box", 0.01, 0.5),
         ("made:filleted_boss", 0.01, 0.5), ("made:cone_on_block", 0.01, 0.5),
         ("made:torus", 0.01, 0.5), ("made:sphere_with_hole", 0.01, 0.5)]
QUICK = {"fuze.obj", "bunny_ipc.ply", "featuretype.ply", ("bug28366_fuselage.stp", 0.01),
         ("featuretype.STEP", 0.01)}


def tessellation(tmp: str, part: str, rel: float, ang: float, fmt: str = "obj") -> str:
    sys.path.insert(0, ROOT)
    from lnsurf_cad.occ.sample_parts import tessellation_file

    return tessellation_file(part, rel, ang, fmt, tmp, (REAL, OCC))


def run(src: str, tmp: str) -> dict:
    sys.path.insert(0, ROOT)
    from lnsurf_cad.mesh import read_mesh

    size = read_mesh(src).bbox_diagonal()
    out = os.path.join(tmp, "out.step")
    js = os.path.join(tmp, "s.json")
    for p in (out, js):
        if os.path.exists(p):
            os.remove(p)
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "lnsurf_cad.cli", "interpolate", src, "-o", out,
                        "--offset", repr(0.01 * size), "--summary-json", js, "-q",
                        "--allow-folds"], capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t
    if r.returncode != 0:
        return {"error": r.stderr.strip().splitlines()[-1] if r.stderr.strip() else "failed"}
    figs = json.loads(open(js).read())
    figs["wall"] = wall
    figs["step_mb"] = os.path.getsize(out) / 1e6
    return figs


def row(name: str, f: dict) -> str:
    if "error" in f:
        return f"| {name} |" + " — |" * 12 + f" {f['error'][:80]} |"
    e, o = f["elements"], f["offsets"][0]
    folded = e["not_regular"]
    moved = f.get("normals_changed", {}).get("max_deg", 0.0)
    return (f"| {name} | {f['input']['triangles']:,} | {f['wall']:.1f} | "
            f"{100 * e['exact_area_share']:.1f} % | {100 * o['exact_area_share']:.1f} % | "
            f"{e['fallback']:,} | {f['inserted_vertices']} | {f['creases']['edges']:,} | "
            f"{moved:.3g}° | {o['approximation_error']:.1e} ({o['approximate_faces_above_tol']}) | "
            f"{o.get('approximation_error_regular', 0.0):.1e} "
            f"({o.get('approximate_faces_above_tol_regular', 0)}) | "
            f"{o['self_intersecting_elements']:,} | "
            f"{f['step_mb']:.1f} | {'none' if folded == 0 else f'{folded} FOLDED'} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the small inputs only")
    ap.add_argument("--only", nargs="+", metavar="NAME",
                    help="re-measure the rows whose input name contains one of these and "
                    "replace them in the existing results table")
    args = ap.parse_args()
    head = ("| input | triangles | time s | exact area (base) | exact area (offset) | "
            "fallback elements | inserted vertices | crease edges | normals moved (max) | "
            "approx. offset error × size (faces above 1e-6) | the same where the offset is "
            "regular | elements with a singular offset | STEP MB | folded |")
    lines = [head, "|" + "---|" * 14]
    print(head)
    with tempfile.TemporaryDirectory() as tmp:
        cases = [(m, os.path.join(REAL, m)) for m in MESHES
                 if not args.quick or m in QUICK]
        for part, rel, ang, *fmt in PARTS:
            if args.quick and (part, rel) not in QUICK:
                continue
            cases.append((f"{part} tessellated ({rel:g}, {ang:g} rad)"
                          + (f" as {fmt[0].upper()}" if fmt else ""), (part, rel, ang, *fmt)))
        if args.only:
            cases = [c for c in cases if any(k in c[0] for k in args.only)]
        for name, src in cases:
            if isinstance(src, tuple):
                src = tessellation(tmp, *src)
            line = row(name, run(src, tmp))
            print(line, flush=True)
            lines.append(line)
    if args.only and os.path.exists(OUT):  # merge into the table measured before
        new = {ln.split(" | ")[0]: ln for ln in lines[2:]}
        old = [ln for ln in open(OUT).read().splitlines() if ln.startswith("|")]
        keys = {ln.split(" | ")[0] for ln in old}
        lines = ([new.get(ln.split(" | ")[0], ln) for ln in old]
                 + [ln for key, ln in new.items() if key not in keys])
    stamp = time.strftime("%Y-%m-%d")
    text = (f"# Real meshes through `lnsurf-cad interpolate` (default options)\n\n"
            f"Measured {stamp} on {platform.machine()}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}; one offset at 1 % of the model size; `time` is the "
            "whole command (read, build, offset, OCCT check, STEP).\n\n" + "\n".join(lines)
            + "\n")
    os.makedirs(os.path.dirname(OUT), exist_ok=True)
    with open(OUT, "w") as fh:
        fh.write(text)
    print(f"written {OUT}")


if __name__ == "__main__":
    main()
