"""``lnsurf-cad convert SCAN.obj|ply|stl --tol T``: a scan to an LN surface within T.

Thin: read the mesh, :func:`~lnsurf_cad.scan.convert_mesh`, the exact offsets, the STEP
(native writer, as ``interpolate``), and the summary the issue asks for: input
triangles, output elements, deviation both ways, exact-offset share, STEP size, time and
peak memory.  Exit 0 when within the tolerance, 2 (with the file written and the
deviation reached said) when the rounds or the limits ran out first.
"""

from __future__ import annotations

import os
import resource
import sys
import time

import numpy as np

MESH_SUFFIXES = (".obj", ".ply", ".stl")


def is_mesh(path) -> bool:
    return str(path).lower().endswith(MESH_SUFFIXES)


def run(args, out_path, times, prog) -> int:
    """Handler of ``convert`` for a mesh input."""
    from .. import read_mesh
    from ..cli import base_and_offsets, crease_blend_bodies
    from ..occ import build_shell
    from ..step_writer import write_step_native
    from .pipeline import convert_mesh

    t = time.perf_counter()
    mesh = read_mesh(args.input, normal_tol=0.0)  # the scan's normals only orient the fits
    times["read"] = time.perf_counter() - t
    t = time.perf_counter()
    res = convert_mesh(mesh, args.tol, max_triangles=args.max_elements,
                       time_limit=args.time_limit,
                       progress=lambda s, f: prog(s, 0.05 + 0.6 * f))
    times["scan"] = time.perf_counter() - t
    bodies, offsets = base_and_offsets(res.surface, args.offset, times,
                                       lambda: prog("offsets", 0.7),
                                       getattr(args, "offset_tol", None))
    # rolling-ball blends along the kept creases, within 1e-6 x size of the exact ones
    blends = crease_blend_bodies(res.surface, args.offset, 1e-6, times) if args.offset else []
    bodies += [b.description for b in blends if b.description is not None]
    prog("OCCT shells", 0.8)
    t = time.perf_counter()
    for b in bodies:  # topology checked by OCCT (the STEP is written from the same data)
        build_shell(b)
    times["occt"] = time.perf_counter() - t
    prog("STEP", 0.85)
    t = time.perf_counter()
    write_step_native(bodies, out_path, schema=args.schema, digits=args.digits,
                      progress=lambda f: prog("STEP", 0.85 + 0.14 * f))
    times["step"] = time.perf_counter() - t
    prog.close()
    if not args.quiet:
        summary(args, res, offsets, out_path, times, sys.stdout, blends)
    if not res.within_tolerance:
        worst = max(res.to_surface, res.to_scan)
        print(f"lnsurf-cad: not within --tol {args.tol:g}: deviation {worst:.3g} after "
              f"{len(res.rounds)} round(s) (the closest surface is written)", file=sys.stderr)
        return 2
    return 0


def summary(args, res, offsets, out_path, times, o, blends=()) -> None:
    """The summary lines of a scan conversion."""
    s = res.surface
    size = max(s.bbox_diagonal(), 1e-300)
    areas = s.element_areas()
    exact = float(areas[np.asarray(s.exact, bool)].sum() / max(areas.sum(), 1e-300))
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # KiB -> GiB
    mb = os.path.getsize(out_path) / 1e6
    ok = "within" if res.within_tolerance else "NOT within"
    print(f"lnsurf-cad convert: {args.input} -> {out_path} (scan, tolerance {args.tol:g})",
          file=o)
    print(f"  scan        {res.input_vertices} vertices, {res.input_triangles} triangles, "
          f"model size {size:.4g}", file=o)
    for note in res.notes:
        print(f"  note        {note}", file=o)
    print(f"  LN surface  {s.n_elements} elements ({res.reduction:.1f}x fewer than the scan's "
          f"triangles), {len(res.rounds)} round(s)", file=o)
    print(f"  deviation   scan vertices to surface {res.to_surface:.3g}, surface to scan "
          f"{res.to_scan:.3g} ({ok} {args.tol:g}; {max(res.to_surface, res.to_scan) / size:.1e}"
          " x size)", file=o)
    fac = res.faceting
    below = (f"; --tol {args.tol:g} is below it: not reachable against the flat triangles "
             "where they stand that far off") if args.tol < fac else ""
    print(f"  faceting    the scan's triangles stand up to {fac:.3g} ({fac / size:.1e} x size) "
          f"off a smooth surface through their vertices and normals (PN triangles){below}",
          file=o)
    n_crease = int(np.count_nonzero(s.crease_edges))
    n_planar = int(np.count_nonzero(np.asarray(s.region) >= 0))
    print(f"  features    {n_crease} crease edge(s) kept as C0 curves (each side its own "
          f"normals), {len(s.regions)} planar region(s) of {n_planar} element(s) written as "
          "exact plane faces", file=o)
    if res.undone_splits:
        print(f"  refinement  {res.undone_splits} split(s) undone: they made elements fold",
              file=o)
    print(f"  offsets     exact rational on {100 * exact:.1f} % of the area (the rest: "
          "fallback elements, approximated)", file=o)
    blends = list(blends) + [None] * (len(offsets) - len(blends))
    for (d, _off, _desc, err, si), b in zip(offsets, blends, strict=True):
        warn = f", WARNING: singular/self-intersecting at {len(si)} element(s)" if len(si) else ""
        fill = ""
        if b is not None and b.description is not None:
            fill = (f"; rolling-ball blends on {len(b.edges)} convex crease edge(s) (body "
                    f"'{b.description.name}', approximated within {b.max_error / size:.1e} "
                    "x size)")
        print(f"  offset {d:<+8g} forward error {err:.1e} x size{fill}{warn}", file=o)
    for k, r in enumerate(res.rounds):
        what = r.failure or (f"deviation {r.to_surface:.3g} / {r.to_scan:.3g}")
        print(f"  round {k + 1:<5d} {r.triangles} triangles, {r.elements} elements: {what} "
              f"({r.seconds:.1f} s)", file=o)
    tt = ", ".join(f"{k} {v:.2f}s" for k, v in times.items())
    print(f"  output      {mb:.2f} MB STEP, peak memory {peak:.2f} GB", file=o)
    print(f"  time        {tt}", file=o)
