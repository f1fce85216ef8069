"""``lnsurf-cad convert``: CAD faces (STEP/BREP) → LN surfaces within a tolerance → STEP.

    lnsurf-cad convert part.step -o part-ln.step --tol 0.01 [--offset D ...] [--faces 3,7]

Writes one STEP file with the body ``base`` (the LN surface of the converted faces, plus
the faces kept as they are) and one body ``offset D`` per distance (the exact rational
offsets of the LN surface, plus the offsets of the kept faces: translated planes and
OCCT's analytic offsets, exact; OCCT's procedural offset for kept free-form faces).
Prints, per face, what happened: elements, max deviation, normal angle, time — or why it
was kept.  Register with :func:`register` (``set_defaults(handler=run)``).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from ..errors import ConstructionError, InputError, group_reasons


def register(subparsers) -> None:
    """Add the ``convert`` command to an argparse subparsers object."""
    p = subparsers.add_parser(
        "convert",
        help="convert the faces of a STEP/BREP file to LN surfaces (exact offsets)",
        description="Sample the faces of a STEP or BREP file with exact normals, convert them "
        "to G1 LN spline surfaces within a tolerance (adaptive refinement, deviation measured "
        "both ways), and write them and their exact rational offsets to STEP.  Faces that LN "
        "patches cannot represent (parabolic: planes, cylinders, developables) are kept as "
        "they are, with their exact analytic offsets where OCCT has them.",
    )
    p.add_argument("input", help="STEP (.step/.stp) or BREP (.brep/.brp) file, or a mesh "
                   "(.obj/.ply/.stl: a scan, approximated within --tol by an LN surface on "
                   "far fewer vertices)")
    p.add_argument("-o", "--output", required=True, help="output STEP file")
    p.add_argument("--tol", type=float, required=True,
                   help="maximum deviation from the faces (model units), both directions")
    p.add_argument("--offset", type=float, action="append", default=[], metavar="D",
                   help="also write the offset at distance D along the face normals; repeat")
    p.add_argument("--faces", default=None, metavar="LIST",
                   help="face numbers to convert (0-based, exploration order), e.g. 3,7 or 0-5")
    p.add_argument("--angle-tol", type=float, default=None, metavar="DEG",
                   help="also refine until the normal angle is below DEG degrees")
    p.add_argument("--g1-angle", type=float, default=0.05, metavar="DEG",
                   help="merge shared edges whose face normals differ by at most DEG degrees "
                   "(G1 in the result; default 0.05)")
    p.add_argument("--max-elements", type=int, default=60000, metavar="N",
                   help="limit on LN elements in all (default 60000)")
    p.add_argument("--max-face-elements", type=int, default=10000, metavar="N",
                   help="limit on LN elements per face (default 10000)")
    p.add_argument("--time-limit", type=float, default=None, metavar="S",
                   help="stop refining after S seconds (faces not within --tol are kept)")
    p.add_argument("--keep-analytic", action="store_true",
                   help="keep planes, cylinders, cones, spheres and tori as they are")
    p.add_argument("--window", default=None, metavar="U0,U1,V0,V1",
                   help="convert only this part of the (single) selected face: fractions of "
                   "its uv bounds, e.g. 0.4,0.5,0.4,0.5")
    p.add_argument("--strict", action="store_true",
                   help="fail (exit 2) unless every selected face is converted")
    p.add_argument("--schema", default="AP214", choices=["AP214", "AP242"],
                   help="STEP application protocol (default AP214)")
    p.add_argument("--step-writer", default="native", choices=["native", "occt"],
                   help="native (default): the LN bodies written straight "
                   "from the exact data (17 digits, fast), kept faces through OCCT's writer "
                   "as a second shell of their body; occt: everything through OCCT shells "
                   "and its STEP writer")
    from ..cli import add_step_size_options

    add_step_size_options(p)
    p.add_argument("-q", "--quiet", action="store_true", help="no summary")
    p.add_argument("--debug", action="store_true",
                  help="show tracebacks of internal errors and the whole text of refusals")
    p.set_defaults(handler=run)


def parse_faces(text: str | None) -> list[int] | None:
    """``"3,7"`` / ``"0-5,9"`` → face numbers (None for all)."""
    if text is None:
        return None
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        try:
            if "-" in part:
                a, b = (int(x) for x in part.split("-", 1))
                if b < a:
                    raise ValueError
                out.extend(range(a, b + 1))
            else:
                out.append(int(part))
        except ValueError:
            raise InputError(
                f"--faces: {part!r} is not a face number or range (e.g. 3,7 or 0-5)"
            ) from None
    if not out:
        raise InputError("--faces: no face numbers given")
    if min(out) < 0:
        raise InputError(f"--faces: face numbers start at 0, got {min(out)}")
    return sorted(set(out))


def _window(text: str):
    try:
        vals = [float(x) for x in text.split(",")]
    except ValueError:
        vals = []
    if len(vals) != 4 or not (0 <= vals[0] < vals[1] <= 1 and 0 <= vals[2] < vals[3] <= 1):
        raise InputError("--window: give U0,U1,V0,V1 with 0 <= U0 < U1 <= 1 and 0 <= V0 < V1 <= 1")
    return (vals[0], vals[1]), (vals[2], vals[3])


def run(args) -> int:
    """Handler of ``lnsurf-cad convert``; returns the exit status."""
    from pathlib import Path

    from ..cli import check_offsets, check_step_size_options
    from ..occ.sampling import (
        OccShape,
        face_window,
        read_shape,
        shape_faces,
    )

    check_step_size_options(args)
    check_offsets(args)
    if not (args.tol > 0 and np.isfinite(args.tol)):
        raise InputError(f"--tol must be a positive number, got {args.tol}")
    from ..paths import STEP_SUFFIXES, check_output

    out = Path(args.output)
    check_output(out, [args.input], STEP_SUFFIXES, "STEP")
    times: dict[str, float] = {}
    from ..cli import _Progress
    from ..scan.cli import is_mesh

    if is_mesh(args.input):
        if args.faces or args.window or args.keep_analytic:
            raise InputError("--faces, --window and --keep-analytic apply to CAD faces, "
                             "not to a mesh")
        from ..scan import cli as scan_cli

        prog = _Progress(not args.quiet)
        try:
            return scan_cli.run(args, out, times, prog)
        finally:
            prog.close()
    t = time.perf_counter()
    shape = read_shape(args.input)
    faces = parse_faces(args.faces)
    label = Path(args.input).name
    if args.window:
        if faces is None or len(faces) != 1:
            raise InputError("--window needs exactly one face in --faces")
        all_faces = shape_faces(shape)
        if faces[0] >= len(all_faces):
            raise InputError(
                f"{label}: face {faces[0]} does not exist (faces 0-{len(all_faces) - 1})")
        u, v = _window(args.window)
        src = OccShape(face_window(all_faces[faces[0]], u, v), label=label)
        src.faces[0].index = faces[0]
        src.faces[0].name = f"face {faces[0]} window ({src.faces[0].kind})"
    else:
        src = OccShape(shape, faces, label)
    times["read"] = time.perf_counter() - t
    prog = _Progress(not args.quiet)
    try:
        return _run(args, src, label, out, times, prog)
    finally:
        prog.close()


def _face_reasons(faces) -> str:
    return "\n".join(f"  face {r.index}: {r.reason}" for r in faces)


def _run(args, src, label, out, times, prog) -> int:
    from ..occ import build_shell, write_step
    from ..occ.sampling import make_compound, offset_face_error, offset_kept_face
    from .pipeline import convert

    t = time.perf_counter()
    res = convert(
        src, args.tol, progress=lambda stage, f: prog(stage, 0.8 * f),
        angle_tol=None if args.angle_tol is None else np.radians(args.angle_tol),
        g1_angle=np.radians(args.g1_angle),
        max_elements=args.max_elements, max_face_elements=args.max_face_elements,
        time_limit=args.time_limit, keep_analytic=args.keep_analytic,
    )
    times["convert"] = time.perf_counter() - t
    if not res.converted:
        raise ConstructionError(
            f"{label}: no face can be converted to LN form — "
            f"{group_reasons((r.index, r.reason) for r in res.faces)}",
            details=_face_reasons(res.faces))
    if args.strict and res.kept:
        raise ConstructionError(
            f"{label}: {len(res.kept)} face(s) not converted (--strict) — "
            f"{group_reasons((r.index, r.reason) for r in res.kept)}",
            details=_face_reasons(res.kept))

    kept = [(r, f) for r, f in zip(res.faces, src.faces, strict=True) if not r.converted]
    writer = args.step_writer
    descs = [res.to_shell_description("base")]
    kept_shapes = {"base": [f.face for _, f in kept]}  # per body: the kept faces' shapes
    offsets = []
    if args.offset:
        from ..ln.offset import forward_error

        t = time.perf_counter()
        fam = res.offset_family()
        times["offset family"] = time.perf_counter() - t
        for d in args.offset:
            prog(f"offset {d:g}", 0.85)
            t = time.perf_counter()
            off = fam.at(d)
            descs.append(off.to_shell_description(f"offset {d:g}"))
            fallbacks, shapes = [], []
            for r, f in kept:
                s, how = offset_kept_face(f, d, max_tolerance=args.tol)
                err = offset_face_error(f, s, d) if s is not None else float("nan")
                fallbacks.append((r.index, how, err))
                shapes.append(s)
            kept_shapes[descs[-1].name] = shapes
            local = off.self_intersections()
            offsets.append((d, forward_error(off)[1], len(local), fallbacks,
                            len(off.global_overlaps(local=local))))
            times[f"offset {d:g}"] = time.perf_counter() - t
    prog("STEP", 0.9)
    t = time.perf_counter()
    if writer == "native":
        # the LN bodies straight from the exact data; the kept faces through OCCT's writer,
        # carried in as a second shell of their body
        from ..occ.step import step_faces
        from ..step_writer import write_step_native

        extra = {name: step_faces(shapes) for name, shapes in kept_shapes.items()
                 if any(s is not None for s in shapes)}
        write_step_native(descs, out, schema=args.schema, extra_faces=extra,
                          digits=args.digits, progress=lambda f: prog("STEP", 0.9 + 0.09 * f))
    else:
        bodies = []
        for desc in descs:
            shell = build_shell(desc)
            parts = [s for s in kept_shapes.get(desc.name, []) if s is not None]
            bodies.append((desc.name, make_compound([shell] + parts) if parts else shell))
        write_step(bodies, out, schema=args.schema)
    times[f"step ({writer})"] = time.perf_counter() - t
    if not args.quiet:
        _summary(args, label, res, offsets, times, out)
    return 0


def _summary(args, label, res, offsets, times, out) -> None:
    o = sys.stdout
    n_conv = len(res.converted)
    print(f"lnsurf-cad convert: {label} -> {out} (tolerance {args.tol:g})", file=o)
    print(f"  faces       {len(res.faces)} selected: {n_conv} converted, {len(res.kept)} kept",
          file=o)
    for r in res.faces:
        print(f"  {r.summary()}", file=o)
    print(f"  LN surface  {res.elements} elements ({3 * res.elements} B-spline faces, degree "
          f"4x4), max deviation {res.max_deviation:.2e}, normal angle "
          f"{np.degrees(res.max_normal_angle):.3f} deg, {res.rounds} refinement rounds", file=o)
    if res.g1_edges or res.crease_edges:
        print(f"  shared      {res.g1_edges} edge(s) merged G1 (input normals within "
              f"{np.degrees(res.max_g1_input_angle):.3f} deg), {res.crease_edges} crease(s) "
              f"kept apart (C0 within the tolerance)", file=o)
    for note in res.notes:
        print(f"  note        {note}", file=o)
    for d, err, si, fallbacks, closer in offsets:
        warn = f", WARNING: singular/self-intersecting at {si} element(s)" if si else ""
        if closer:
            warn += (f", WARNING: comes closer than |d| to the surface at {closer} element(s) "
                     "(it bends back within |d|: global self-intersection, trim the "
                     "tool-centre surface)")
        print(f"  offset {d:<+8g} LN: exact rational (degree 10), forward error {err:.1e}{warn}",
              file=o)
        for idx, how, e in fallbacks:
            err = "" if np.isnan(e) else f", measured error {e:.1e}"
            print(f"  offset {d:<+8g} face {idx} kept: {how}{err}", file=o)
    tt = ", ".join(f"{k} {v:.2f}s" for k, v in times.items())
    print(f"  time        {tt}", file=o)
