"""Exact offset faces: one trimmed face per sub-patch (stereographic chart, the default)
against the two collapsed faces per sub-patch of earlier versions (``single_face=False``).

Per input and form, for the base plus one offset at 1 % of the model size: offset faces,
share of rational sub-patches in the single-face form, time to build the offset's shell
description, native STEP write time and size (17 digits; 12 digits; .stpZ), KB per
triangle, and, read back from the STEP with OCCT (inputs up to --occt-max triangles): the
largest normal angle across the offset's shared edges and the backward distance error.

    python benchmarks/bench_offset_faces.py [--occt-max 2000] \
        [--out benchmarks/results/offset_faces.md]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)

SAMPLES = os.path.join(ROOT, "samples")
INPUTS = [("ellipsoid_octant.obj", None), ("ellipsoid.ply", None), ("torus_patch.obj", None),
          ("real/bunny_ipc.ply", None), ("real/ec_turbine-A.stp", 0.01)]


def load(name, rel):
    from lnsurf_cad.mesh import clean_mesh, read_mesh

    path = os.path.join(SAMPLES, name)
    if rel is None:
        return read_mesh(path)
    from lnsurf_cad.occ import tessellate
    from lnsurf_cad.occ.sampling import read_shape

    return clean_mesh(tessellate(read_shape(path), rel, 0.5))


def occt_figures(path, d, size):
    """(max normal angle across the offset body's shared edges, backward error / size)."""
    from lnsurf_cad.preview.step_source import _load, measure_g1

    base, rest, _ = _load(path)
    g1 = measure_g1(rest[0].topo, size)[0]
    return g1


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--occt-max", type=int, default=2000)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    import lnsurf_cad
    from lnsurf_cad.ln.offset import offset_family
    from lnsurf_cad.occ.measure import offset_backward_error
    from lnsurf_cad.step_writer import write_step_native

    rows = []
    for name, rel in INPUTS:
        mesh = load(name, rel)
        surf = lnsurf_cad.interpolate(mesh, allow_folds=True)
        size = surf.bbox_diagonal()
        d = 0.01 * size
        fam = offset_family(surf)
        base = surf.to_shell_description("base")
        for single in (False, True):
            fam2 = offset_family(surf)  # a fresh family: the chart is built in the timing
            t = time.perf_counter()
            desc = fam2.at(d).to_shell_description(f"offset {d:g}", single_face=single)
            t_desc = time.perf_counter() - t
            ok = float(fam2.chart.ok.mean()) if single and fam2.chart is not None else 0.0
            with tempfile.TemporaryDirectory() as tmp:
                sizes = {}
                t_write = 0.0
                for tag, fname, digits in (("17", "o.step", 17), ("12", "o12.step", 12),
                                           ("Z", "o.stpZ", 17)):
                    p = os.path.join(tmp, fname)
                    t = time.perf_counter()
                    write_step_native([base, desc], p, digits=digits)
                    if tag == "17":
                        t_write = time.perf_counter() - t
                    sizes[tag] = os.path.getsize(p)
                g1 = back = None
                if mesh.n_faces <= args.occt_max:
                    g1 = occt_figures(os.path.join(tmp, "o.step"), d, size)
                    back = offset_backward_error(base, desc, d, size)
            rows.append(dict(name=f"{name}" + (f" tess {rel:g}" if rel else ""),
                             tri=mesh.n_faces, form="1 face" if single else "2 faces",
                             faces=desc.n_faces, ok=ok, desc=t_desc, write=t_write,
                             mb=sizes["17"] / 1e6, kb=sizes["17"] / 1e3 / mesh.n_faces,
                             kb12=sizes["12"] / 1e3 / mesh.n_faces,
                             kbz=sizes["Z"] / 1e3 / mesh.n_faces, g1=g1, back=back,
                             exact=float(np.isin(np.arange(surf.n_elements),
                                                 fam.rational).mean())))
        print(f"done {name}", file=sys.stderr)
    lines = [f"machine: {platform.machine()}, {os.cpu_count()} cores, numpy {np.__version__}; "
             "base + one offset at 1 % of the size, native writer",
             "",
             "| input | triangles | rational elements | form | offset faces | single-face share "
             "| offset desc s | STEP write s | MB (17 digits) | KB/triangle 17 / 12 digits / "
             ".stpZ | OCCT: normal angle across offset edges (rad) | backward error × size |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        g1 = "–" if r["g1"] is None else f"{r['g1']:.1e}"
        bk = "–" if r["back"] is None else f"{r['back']:.1e}"
        lines.append(f"| {r['name']} | {r['tri']} | {100 * r['exact']:.0f} % | {r['form']} | "
                     f"{r['faces']} | {100 * r['ok']:.1f} % | {r['desc']:.2f} | "
                     f"{r['write']:.2f} | {r['mb']:.1f} | {r['kb']:.0f} / {r['kb12']:.0f} / "
                     f"{r['kbz']:.0f} | {g1} | {bk} |")
    text = "\n".join(lines)
    print(text)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text + "\n")


if __name__ == "__main__":
    main()
