"""Command line: ``lnsurf-cad interpolate INPUT -o OUT.step [--offset D ...]``.

Errors in the input or in the construction end with a one-line message on stderr and a
non-zero exit status, never a traceback, and never a partial or overwritten output file.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from . import __version__
from .atomic import clear_completed, completed_outputs
from .errors import MESSAGE_LIMIT, InputError, LNSurfError

EXIT_INPUT = 2
EXIT_INTERNAL = 3


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="lnsurf-cad",
        description="Exact CAD surfaces from points with normals (LN splines) and their "
        "exact rational offsets, written as STEP.",
    )
    p.add_argument("--version", action="version", version=f"lnsurf-cad {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    ip = sub.add_parser(
        "interpolate",
        help="interpolate a mesh with normals (OBJ/PLY/STL) and write STEP",
        description="Interpolate every vertex and normal of a triangle mesh by a G1 LN spline "
        "surface (a shell of trimmed B-spline faces) and write it, and optionally its exact "
        "offsets, to one STEP file.",
    )
    ip.add_argument("input", help="mesh file: OBJ (v/vn/f), PLY with normals, or STL")
    ip.add_argument("-o", "--output", required=True, help="output STEP file")
    ip.add_argument("--method", default="ln", choices=["ln", "linnor"],
                    help="ln: quartic LN macro elements with exact rational offsets (default); "
                    "linnor: Peters' cubic/bicubic C1 interpolant, quads natively, no offsets")
    ip.add_argument("--no-curvature-weights", action="store_true",
                    help="linnor: omega = 1 instead of shape(i, j) (Peters, Section 5)")
    ip.add_argument("--no-merge", action="store_true",
                    help="linnor: keep one face per quad instead of merging regular grids")
    ip.add_argument("--linnor-split", default="needed", choices=["needed", "none", "all"],
                    help="linnor: split facets into cubic pieces where the tangent or interior "
                    "systems are inconsistent, so that the surface is exactly G1 (needed, "
                    "default); none: Peters' one patch per facet (G1 defect at inconsistent "
                    "even points, measured and reported); all: split every facet")
    ip.add_argument(
        "--offset", type=float, action="append", default=[], metavar="D",
        help="also write the exact offset at distance D (positive along the normals); "
        "repeat for several",
    )
    ip.add_argument(
        "--solid", type=float, action="append", default=[], metavar="D",
        help="also write the thick solid between the surface and its exact offset at D "
        "(side walls along the mesh boundary, exact where the offset is); repeat for several",
    )
    ip.add_argument("--allow-folds", action="store_true",
                    help="write the surface even if some elements stay folded (flagged)")
    ip.add_argument("--strict-input", action="store_true",
                    help="refuse the input instead of repairing it (duplicate or degenerate "
                    "faces, vertices with several normals, non-manifold edges ...)")
    ip.add_argument("--crease-angle", type=float, default=None, metavar="DEG",
                    help="meshes without normals: a dihedral angle above DEG is a crease "
                    "(default 60)")
    ip.add_argument("--normal-tol", type=float, default=None, metavar="DEG",
                    help="normals may move up to DEG degrees so that the edge curves run "
                    "forward (default: 20 for estimated normals, 0 for normals from the "
                    "file, which stay exact unless this is given)")
    ip.add_argument("--no-fallback", action="store_true",
                    help="LN elements only (the paper's scheme): triangles without a regular "
                    "LN element are folded instead of getting a G1 fallback element")
    ip.add_argument("--offset-tol", type=float, default=1e-6, metavar="REL",
                    help="tolerance of the approximated offset faces, relative to the model "
                    "size (default 1e-6); a face above it is refined (a degree-10 B-spline "
                    "with 2, 4, 8 or 16 spans, the same edges); what stays above is counted in "
                    "the summary")
    ip.add_argument("--no-crease-blends", action="store_true",
                    help="leave the offsets open along convex creases (default: a body "
                    "'offset D crease blends' of rolling-ball faces, approximated within "
                    "--offset-tol, fills each gap)")
    ip.add_argument("--summary-json", metavar="FILE",
                    help="also write the summary's figures as JSON to FILE")
    ip.add_argument("--no-repair", action="store_true",
                    help="use the paper's defaults only (no centre/length repair)")
    ip.add_argument("--schema", default="AP214", choices=["AP214", "AP242"],
                    help="STEP application protocol (default AP214)")
    ip.add_argument("--step-writer", default="native", choices=["native", "occt"],
                    help="native: written straight from the exact data, 17 digits, fast "
                    "(default); occt: OCCT's STEPCAFControl writer (12 digits, with pcurves)")
    add_step_size_options(ip)
    ip.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no summary")
    ip.add_argument("--debug", action="store_true",
                   help="show tracebacks of internal errors and the whole text of refusals")
    for hook in _extensions():
        if hasattr(hook, "add_interpolate_options"):
            hook.add_interpolate_options(ip)
        if hasattr(hook, "register"):
            hook.register(sub)
    return p


def add_step_size_options(parser) -> None:
    """``--digits``: shared by ``interpolate`` and ``convert`` (an output name ending in
    ``.stpZ`` gives gzip-compressed STEP with either writer)."""
    parser.add_argument("--digits", type=int, default=17, metavar="N",
                        help="significant digits of the numbers in the STEP file, 6 to 17 "
                        "(default 17: every double reads back exactly; 12 makes files about "
                        "a quarter smaller, the summary says how far the points moved); "
                        "native writer only")


def check_offsets(args) -> None:
    """``--offset`` values: finite and non-zero (one-line error), each distance once
    (repeats are dropped, keeping the order, so no two bodies share a name)."""
    import math

    for opt, attr in (("--offset", "offset"), ("--solid", "solid")):
        seen: list[float] = []
        for d in getattr(args, attr, None) or []:
            if not math.isfinite(d) or d == 0:
                raise InputError(f"{opt} {d:g}: an offset distance must be a finite, "
                                 "non-zero number (0 is the base surface itself)")
            if d not in seen:
                seen.append(d)
        if getattr(args, attr, None) is not None:
            setattr(args, attr, seen)


def check_step_size_options(args) -> None:
    """One-line errors for --digits outside 6..17 or with the OCCT writer."""
    if not 6 <= args.digits <= 17:
        raise InputError(f"--digits {args.digits}: use 6 to 17 significant digits")
    if args.digits != 17 and args.step_writer != "native":
        raise InputError("--digits needs the native STEP writer (OCCT's writes its own "
                         "12 digits)")


def step_figures(args, bodies, size: float) -> dict:
    """What the STEP file is: digits, how far rounding moved the control points (measured
    on the written numbers, relative to the model size), compression and bytes."""
    from .step_writer import description_rounding_error

    digits = args.digits if args.step_writer == "native" else 12
    moved = (description_rounding_error(bodies, digits) if args.step_writer == "native"
             else None)
    return dict(writer=args.step_writer, digits=digits,
                rounding_error=None if moved is None else moved / max(size, 1e-300),
                compressed=args.output.lower().endswith(".stpz"),
                bytes=os.path.getsize(args.output))


def _extensions():
    """Command modules that plug into the parser: previews and reports, and ``convert``."""
    mods = []
    try:
        from .preview import cli as preview_cli

        mods.append(preview_cli)
    except ImportError:
        pass
    from .convert import cli as convert_cli  # core-only until a STEP/BREP file is read

    mods.append(convert_cli)
    return mods


class _Progress:
    """tqdm bar on stderr that appears only for work longer than about a second."""

    def __init__(self, enabled: bool):
        self.bar = None
        if enabled:
            try:
                from tqdm import tqdm

                self.bar = tqdm(total=100, file=sys.stderr, delay=1.0, leave=False,
                                bar_format="{desc:<18} {bar} {percentage:3.0f}% {elapsed}")
            except ImportError:  # pragma: no cover
                self.bar = None

    def __call__(self, stage: str, fraction: float):
        if self.bar is not None:
            self.bar.set_description_str(stage, refresh=False)
            self.bar.update(max(0, int(100 * fraction) - self.bar.n))  # respects delay

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _interpolate(args) -> int:
    from . import interpolate, read_mesh

    if args.method == "linnor" and args.solid:
        raise InputError("--solid: LINNOR surfaces have no exact offsets; use --method ln")
    if args.method == "linnor" and args.offset:
        raise InputError(
            "--offset: LINNOR surfaces have no exactly rational offsets (their normals are "
            "not linear); use --method ln for exact rational offsets"
        )

    check_step_size_options(args)
    check_offsets(args)
    from .paths import HTML_SUFFIXES, JSON_SUFFIXES, PNG_SUFFIXES, STEP_SUFFIXES, check_output

    check_output(args.output, [args.input], STEP_SUFFIXES, "STEP")
    others = [args.input, args.output]
    for opt, path, suffixes, what in (
            ("--summary-json", args.summary_json, JSON_SUFFIXES, "JSON"),
            ("--preview", getattr(args, "preview", None), PNG_SUFFIXES, "PNG image"),
            ("--report", getattr(args, "report", None), HTML_SUFFIXES, "HTML")):
        if path:
            check_output(path, others, suffixes, what, opt)
    times = {}
    prog = _Progress(not args.quiet)
    try:
        t = time.perf_counter()
        from .mesh import CREASE_ANGLE

        mesh = read_mesh(args.input, strict=args.strict_input,
                         crease_angle=CREASE_ANGLE if args.crease_angle is None
                         else args.crease_angle, normal_tol=args.normal_tol)
        times["read"] = time.perf_counter() - t

        def stage(name, f):
            prog(name, 0.05 + 0.5 * f)

        t = time.perf_counter()
        surface = interpolate(mesh, method=args.method, repair=not args.no_repair,
                              allow_folds=args.allow_folds, progress=stage,
                              curvature_weights=not args.no_curvature_weights,
                              merge_grids=not args.no_merge, fallback=not args.no_fallback,
                              linnor_split=args.linnor_split)
        times["core"] = time.perf_counter() - t
        bodies, offsets = base_and_offsets(surface, args.offset, times,
                                           lambda: prog("offsets", 0.6), args.offset_tol)
        blends = []
        if args.method == "ln" and args.offset and not args.no_crease_blends:
            blends = crease_blend_bodies(surface, args.offset, args.offset_tol, times)
        solids = []
        if args.solid:
            from .ln.thicken import steiner_volume, thick_solid_description

            prog("solids", 0.65)
            t = time.perf_counter()
            for d in args.solid:
                sd = thick_solid_description(surface, d, name=f"solid {d:g}")
                solids.append({"thickness": d, "name": sd.name, "faces": sd.n_faces,
                               "shells": int(sd.face_components()[1]),
                               "volume": steiner_volume(surface, d)})
                bodies.append(sd)
            times["solids"] = time.perf_counter() - t
        bodies += [b.description for b in blends if b.description is not None]
        prog("OCCT shells", 0.7)
        from .occ import build_shell, write_step

        t = time.perf_counter()
        shapes = [(b.name, build_shell(b)) for b in bodies]
        times["occt"] = time.perf_counter() - t
        if solids:
            from .occ.measure import solid_volume

            by_name = dict(shapes)
            for so in solids:
                so["occt_volume"], so["valid"] = solid_volume(by_name[so["name"]])
        if offsets:
            from .occ.measure import offset_backward_error

            t = time.perf_counter()
            size = surface.bbox_diagonal()
            for k, (d, _off, _desc, _err, si) in enumerate(offsets):
                back = (None if len(si) else
                        offset_backward_error(bodies[0], bodies[k + 1], d, size))
                offsets[k] = offsets[k] + (back,)
            times["backward check"] = time.perf_counter() - t
        prog("STEP", 0.85)
        t = time.perf_counter()
        if args.step_writer == "native":
            from .step_writer import write_step_native

            write_step_native(bodies, args.output, schema=args.schema, digits=args.digits,
                              progress=lambda f: prog("STEP", 0.85 + 0.14 * f))
        else:
            write_step(shapes, args.output, schema=args.schema)
        times["step"] = time.perf_counter() - t
    finally:
        prog.close()
    ex, gaps = exactness(surface, bodies, args.method)
    figs = None
    if args.method == "ln":
        from .summary import blend_figures, offset_figures, surface_figures

        figs = surface_figures(mesh, surface, ex)
        creases = [b.gaps for b in blends] or [None] * len(offsets)  # found for the blends
        figs["offsets"] = [offset_figures(surface, o, args.offset_tol, c)
                           for o, c in zip(offsets, creases, strict=True)]
        for fo, b in zip(figs["offsets"], blends, strict=False):
            fo.update(blend_figures(b, surface.bbox_diagonal()))
        figs["solids"] = solids
        figs["step"] = step_figures(args, bodies, surface.bbox_diagonal())
        figs["times"] = times
    if not args.quiet:
        _summary(args, mesh, surface, bodies, offsets, ex, gaps, times, figs)
    if args.summary_json and figs is not None:
        import json

        from .atomic import atomic_output

        with atomic_output(args.summary_json) as tmp, open(tmp, "w") as fh:
            fh.write(json.dumps(figs, indent=1) + "\n")
    context = dict(mesh=mesh, surface=surface, bodies=bodies, offsets=offsets, exactness=ex,
                   edge_gaps=gaps, times=times)
    for hook in _extensions():
        if hasattr(hook, "after_interpolate"):
            hook.after_interpolate(args, context)
    return 0


def base_and_offsets(surface, distances, times: dict, announce=None,
                     approx_tol: float | None = None):
    """The shell descriptions of the base and of its exact offsets at ``distances``, and
    the offsets (:func:`offset_bodies`, approximated faces within ``approx_tol`` × size,
    None: the default of :mod:`lnsurf_cad.ln.offset`);
    the offsets' time goes to ``times["offsets"]`` and ``announce()`` is called before
    them."""
    bodies = [surface.to_shell_description("base")]
    offsets = []
    if distances:
        if announce is not None:
            announce()
        t = time.perf_counter()
        offsets = offset_bodies(surface, distances, approx_tol)
        bodies += [o[2] for o in offsets]
        times["offsets"] = time.perf_counter() - t
    return bodies, offsets


def crease_blend_bodies(surface, distances, rel_tol: float, times: dict) -> list:
    """The rolling-ball blends (:mod:`lnsurf_cad.ln.crease_blends`) of every offset, within
    ``rel_tol`` × the model size; their time goes to ``times["crease blends"]``."""
    from .ln.crease_blends import crease_blends

    t = time.perf_counter()
    size = surface.bbox_diagonal()
    out = [crease_blends(surface, d, rel_tol * size) for d in distances]
    times["crease blends"] = time.perf_counter() - t
    return out


def offset_bodies(surface, distances, approx_tol: float | None = None) -> list[tuple]:
    """The exact offsets at ``distances``: (d, LNOffset, shell description, forward error,
    self-intersecting elements) each, from one offset family."""
    from .ln.offset import forward_error, offset_family

    fam = offset_family(surface)
    out = []
    for d in distances:
        off = fam.at(d) if approx_tol is None else fam.at(d, approx_tol)
        out.append((d, off, off.to_shell_description(f"offset {d:g}"), forward_error(off)[0],
                    off.self_intersections()))
    return out


def exactness(surface, bodies, method: str):
    """Measured exactness figures of the surface and the edge gap of each body."""
    if method == "linnor":
        from .linnor import description_edge_gap, measure_linnor

        return measure_linnor(surface), [description_edge_gap(b) for b in bodies]
    from .checks import measure_ln, shell_edge_gap

    return measure_ln(surface), [shell_edge_gap(b) for b in bodies]


def _summary(args, mesh, surface, bodies, offsets, ex, gaps, times, figs=None):
    import numpy as np

    from .ln.surface import STATUS_NAMES

    out = sys.stdout
    size = surface.bbox_diagonal()
    print(f"lnsurf-cad {__version__}: {args.input} -> {args.output}  (method {args.method})",
          file=out)
    if figs is not None:
        from .summary import summary_lines

        for line in summary_lines(figs, figs["offsets"], bodies, gaps, times):
            print(line, file=out)
        return
    mesh_notes = tuple(mesh.notes)
    if args.method == "linnor":  # LINNOR takes the quads natively
        mesh_notes = tuple(n for n in mesh_notes if "quads split" not in n)
        print(f"  mesh        {mesh.n_vertices} vertices, {surface.n_quads} quads, "
              f"{surface.n_triangles} triangles, model size {size:.4g}", file=out)
    else:
        print(f"  mesh        {mesh.n_vertices} vertices, {mesh.n_faces} triangles, "
              f"model size {size:.4g}", file=out)
    for note in mesh_notes + tuple(surface.notes):
        print(f"  note        {note}", file=out)
    if args.method == "linnor":
        nsq, nst = len(surface.split_quads), len(surface.split_triangles)
        cut = (f"; split into cubic pieces: {nsq} quad(s), {nst} triangle(s)"
               if nsq + nst else "")
        print(f"  patches     {surface.n_quads - nsq} bicubic, {surface.n_triangles - nst} "
              f"cubic triangles{cut}", file=out)
    else:
        counts = np.bincount(surface.status, minlength=len(STATUS_NAMES))
        status = ", ".join(f"{STATUS_NAMES[k]} {c}" for k, c in enumerate(counts) if c)
        print(f"  elements    {surface.n_elements} macro elements: {status}", file=out)
    for b, g in zip(bodies, gaps, strict=True):
        print(f"  body        '{b.name}': {b.n_faces} faces, edge gap {g:.1e} x size", file=out)
    extra = (f"LN {ex.ln_angle:.1e} rad" if hasattr(ex, "ln_angle")
             else f"boundary normal {ex.boundary_normal_angle:.1e} rad")
    print(f"  exactness   interpolation {ex.interpolation_error:.1e} x size, vertex normals "
          f"{ex.normal_angle:.1e} rad, G1 angle {ex.g1_angle:.1e} rad, {extra}", file=out)
    for d, _off, _desc, err, si, *back in offsets:
        warn = f", WARNING: singular/self-intersecting at {len(si)} element(s)" if len(si) else ""
        bk = back[0] if back else None
        bks = f", backward (OCCT projection) {bk:.1e} x size" if bk is not None else ""
        print(f"  offset {d:<+8g} forward error {err:.1e} x size{bks} (exact rational, "
              f"degree 10){warn}", file=out)
    tt = ", ".join(f"{k} {v:.2f}s" for k, v in times.items())
    print(f"  time        {tt}", file=out)


def main(argv=None) -> int:
    """Entry point of the ``lnsurf-cad`` console script."""
    args = _parser().parse_args(argv)
    clear_completed()
    try:
        if args.command == "interpolate":
            return _interpolate(args)
        if hasattr(args, "handler"):  # commands registered by extensions
            return int(args.handler(args) or 0)
    except LNSurfError as e:
        print(f"lnsurf-cad: error: {_refusal(e, getattr(args, 'debug', False))}",
              file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print(f"lnsurf-cad: {_interrupted()}", file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001 - the CLI never shows a traceback by default
        if getattr(args, "debug", False):
            raise
        print(f"lnsurf-cad: internal error: {type(e).__name__}: {_one_line(str(e))} "
              f"(rerun with --debug)", file=sys.stderr)
        return EXIT_INTERNAL
    return 1


def _one_line(s: str) -> str:
    return " ".join(s.split())


def _interrupted() -> str:
    """What an interruption left: which outputs are complete (the summary is not)."""
    done = completed_outputs()
    if not done:
        return ("interrupted before any output was complete: nothing was written, and an "
                "existing file of that name is unchanged")
    return (f"interrupted after writing {', '.join(done)} completely (valid and whole); the "
            "summary was not finished and later outputs were not written")


def _refusal(e: LNSurfError, debug: bool) -> str:
    """The error's one line, cut at MESSAGE_LIMIT characters (its full text and details
    follow on further lines with --debug)."""
    line = _one_line(str(e))
    details = getattr(e, "details", "")
    if debug:
        return line + (f"\n{details}" if details else "")
    if len(line) > MESSAGE_LIMIT:
        line = line[:MESSAGE_LIMIT - 30].rsplit(" ", 1)[0] + " … (rerun with --debug)"
    elif details:
        line += " (details: --debug)"
    return line


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
