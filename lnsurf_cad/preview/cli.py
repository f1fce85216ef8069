"""Command-line hooks (found by :func:`lnsurf_cad.cli._extensions`).

* ``lnsurf-cad interpolate ... --preview out.png --report report.html``
* ``lnsurf-cad preview FILE -o out.png`` (FILE: a STEP file, or a mesh interpolated in memory)
* ``lnsurf-cad report FILE -o report.html``

This module imports nothing heavy at import time (the CLI imports it for every command):
matplotlib and OCP are imported when a preview or a STEP file is actually asked for.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import time

from ..errors import InputError
from ..paths import HTML_SUFFIXES, PNG_SUFFIXES, STEP_SUFFIXES, check_output

STEP_READBACK_FACES = 20000  # --report reads the written STEP back when it is this small


def _out_path(kind: str):
    def check(path: str) -> str:
        folder = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(folder):
            raise argparse.ArgumentTypeError(f"{path}: output folder {folder} does not exist")
        if os.path.isdir(path):
            raise argparse.ArgumentTypeError(f"{path} is a folder")
        if importlib.util.find_spec("matplotlib") is None:  # previews and reports draw
            raise argparse.ArgumentTypeError(f"{kind} output needs matplotlib "
                                             "(pip install matplotlib)")
        return path

    return check


def _vector(text: str):
    try:
        v = [float(x) for x in text.replace(" ", "").split(",")]
    except ValueError:
        v = []
    if len(v) != 3 or not any(v) or not all(abs(x) < float("inf") for x in v):
        raise argparse.ArgumentTypeError(f"expected a direction X,Y,Z (not all zero), got {text!r}")
    return v


def _size(text: str):
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        w = h = 0
    if not (400 <= w <= 6000 and 300 <= h <= 4000):
        raise argparse.ArgumentTypeError(
            f"expected an image size WxH between 400x300 and 6000x4000, got {text!r}")
    return w, h


def _stripes(text: str) -> int:
    try:
        k = int(text)
    except ValueError:
        k = 0
    if not 1 <= k <= 200:
        raise argparse.ArgumentTypeError(f"stripes must be an integer 1..200, got {text!r}")
    return k


def _look_options(p, prefix: str = "") -> None:
    p.add_argument(f"--{prefix}view", type=_vector, metavar="X,Y,Z", default=None,
                   help="view direction, from the model towards the viewer (default: a "
                   "three-quarter view onto the side the normals face)")
    p.add_argument(f"--{prefix}curvature", choices=["gauss", "mean"], default="gauss",
                   help="curvature shown in the second panel (default gauss)")
    p.add_argument(f"--{prefix}stripes", type=_stripes, default=24, metavar="K",
                   help="zebra stripes per 180 degrees of reflected angle (default 24)")
    p.add_argument(f"--{prefix}zebra", choices=["reflection", "isophote"], default="reflection",
                   help="zebra mapping: reflection lines (the default) or isophotes")
    p.add_argument(f"--{prefix}size", type=_size, default=(1500, 760), metavar="WxH",
                   help="image size in pixels (default 1500x760)")


def add_interpolate_options(ip) -> None:
    """``--preview PNG`` and ``--report HTML`` on ``interpolate``."""
    g = ip.add_argument_group("preview and report")
    g.add_argument("--preview", type=_out_path("png"), metavar="PNG", default=None,
                   help="also write a preview image: zebra stripes, curvature, offsets, "
                   "flagged elements")
    g.add_argument("--report", type=_out_path("html"), metavar="HTML", default=None,
                   help="also write a self-contained HTML report (previews and measured "
                   "figures; the STEP file is read back and checked with OCCT when it has at "
                   f"most {STEP_READBACK_FACES} faces)")
    _look_options(g, prefix="preview-")


def register(sub) -> None:
    """The ``preview`` and ``report`` commands."""
    common = {}  # defaults are written in the help texts (no "(default: None)" lines)
    pp = sub.add_parser(
        "preview", help="zebra/curvature preview image of a STEP file or a mesh",
        description="Render a surface headless: zebra stripes (reflection lines) with patch "
        "boundaries, input points and translucent offsets, and a curvature map with its "
        "legend. FILE is a STEP file written by lnsurf-cad (bodies 'base' and 'offset D', "
        "read with OCCT) or a mesh (OBJ/PLY/STL, interpolated in memory, nothing written).",
        **common)
    pp.add_argument("file", help="STEP file (.step/.stp) or mesh (OBJ/PLY/STL)")
    pp.add_argument("-o", "--output", required=True, type=_out_path("png"), help="PNG file")
    _mesh_options(pp)
    _look_options(pp)
    pp.add_argument("-q", "--quiet", action="store_true", help="print nothing")
    pp.add_argument("--debug", action="store_true",
                   help="show tracebacks of internal errors and the whole text of refusals")
    pp.set_defaults(handler=_preview_command)

    rp = sub.add_parser(
        "report", help="self-contained HTML report of a STEP file or a mesh",
        description="Write one HTML page (images embedded) with the preview and the "
        "measured figures. For a STEP file everything is measured on its B-rep with OCCT "
        "(faces, validity, G1 angle across shared edges, offset distances); for a mesh the "
        "surface is interpolated in memory and the LN figures are reported.", **common)
    rp.add_argument("file", help="STEP file (.step/.stp) or mesh (OBJ/PLY/STL)")
    rp.add_argument("-o", "--output", required=True, type=_out_path("html"), help="HTML file")
    _mesh_options(rp)
    _look_options(rp)
    rp.add_argument("-q", "--quiet", action="store_true", help="print nothing")
    rp.add_argument("--debug", action="store_true",
                   help="show tracebacks of internal errors and the whole text of refusals")
    rp.set_defaults(handler=_report_command)


def _mesh_options(p) -> None:
    p.add_argument("--method", default="ln", choices=["ln", "linnor"],
                   help="mesh input: construction (ln, the default: quartic LN macro elements "
                   "with exact offsets; linnor: Peters' cubic/bicubic patches)")
    p.add_argument("--offset", type=float, action="append", default=[], metavar="D",
                   help="mesh input: also show the exact offset at distance D (repeatable)")
    p.add_argument("--allow-folds", action="store_true",
                   help="mesh input: show the surface even if elements stay folded (they are "
                   "outlined in red)")
    p.add_argument("--no-fallback", action="store_true",
                   help="mesh input: LN elements only (the paper's scheme), as in interpolate")
    p.add_argument("--linnor-split", default="needed", choices=["needed", "none", "all"],
                   help="mesh input, linnor: split facets where needed for G1 (default), "
                   "none (Peters' one patch per facet) or all, as in interpolate")


def _look(args, prefix: str = "") -> dict:
    g = lambda name: getattr(args, (prefix + name).replace("-", "_"))  # noqa: E731
    return dict(view=g("view"), curvature=g("curvature"), stripes=g("stripes"),
                zebra=g("zebra"), size=g("size"))


def _say(args, text: str) -> None:
    if not getattr(args, "quiet", False):
        print(text, file=sys.stdout)


# ------------------------------------------------------------------ rendering helpers


def render_ln(context, look: dict, title: str):
    """Preview of an interpolation context (LN or LINNOR surface) -> (Preview, stripe jump
    across the patch boundaries from the normals on both sides)."""
    from .linnor_source import is_linnor, scene_from_linnor, stripe_discontinuity_linnor
    from .ln_source import scene_from_surface, stripe_discontinuity
    from .render import render_scene
    from .scene import View

    surface = context["surface"]
    if is_linnor(surface):
        scene = scene_from_linnor(surface, context["mesh"], title=title)
        jumps = stripe_discontinuity_linnor
    else:
        scene = scene_from_surface(surface, context["mesh"], context["offsets"], title=title)
        jumps = stripe_discontinuity
    view = View.auto(scene.base, eye=look["view"])
    jump, _ = jumps(surface, view, look["stripes"], look["zebra"])
    w, h = look["size"]
    pv = render_scene(scene, view, width=w, height=h, stripes=look["stripes"],
                      zebra=look["zebra"], curvature=look["curvature"])
    return pv, jump


def _title(context, path: str) -> str:
    from .linnor_source import is_linnor, n_elements

    s, ex = context["surface"], context["exactness"]
    offs = ", ".join(f"{item[0]:+g}" for item in context["offsets"])
    kind = (f"LINNOR, {s.n_quads} quads + {s.n_triangles} triangles" if is_linnor(s)
            else f"{n_elements(s)} elements")
    return (f"{os.path.basename(path)}: {kind}, max G1 angle {ex.g1_angle:.1e} rad"
            + (f", offsets {offs}" if offs else ""))


def _interpolate_in_memory(args) -> dict:
    """The CLI's interpolation without writing STEP (for ``preview``/``report`` of a mesh)."""
    from .. import interpolate, read_mesh
    from ..cli import check_offsets, exactness, offset_bodies

    check_offsets(args)
    times = {}
    t = time.perf_counter()
    mesh = read_mesh(args.file)
    times["read"] = time.perf_counter() - t
    if args.method == "linnor" and args.offset:
        raise InputError("--offset: LINNOR surfaces have no exactly rational offsets; use "
                         "--method ln")
    t = time.perf_counter()
    surface = interpolate(mesh, method=args.method, allow_folds=args.allow_folds,
                          fallback=not args.no_fallback,
                          linnor_split=getattr(args, "linnor_split", "needed"))
    times["core"] = time.perf_counter() - t
    bodies = [surface.to_shell_description("base")]
    offsets = []
    if args.offset:
        t = time.perf_counter()
        offsets = offset_bodies(surface, args.offset)
        bodies += [o[2] for o in offsets]
        times["offsets"] = time.perf_counter() - t
    ex, gaps = exactness(surface, bodies, args.method)
    return dict(mesh=mesh, surface=surface, bodies=bodies, offsets=offsets, exactness=ex,
                edge_gaps=gaps, times=times)


def _is_step(path: str) -> bool:
    return os.path.splitext(path)[1].lower() in STEP_SUFFIXES


def _check_input(path: str) -> None:
    if not os.path.isfile(path):
        raise InputError(f"{path}: no such file")


def _render_step(path: str, look: dict, scene=None):
    from .render import render_scene
    from .scene import View
    from .step_source import scene_from_step

    if scene is None:
        scene = scene_from_step(path)
    view = View.auto(scene.base, eye=look["view"])
    w, h = look["size"]
    return render_scene(scene, view, width=w, height=h, stripes=look["stripes"],
                        zebra=look["zebra"], curvature=look["curvature"])


# ------------------------------------------------------------------ commands


def _preview_command(args) -> int:
    _check_input(args.file)
    check_output(args.output, [args.file], PNG_SUFFIXES, "PNG image")
    look = _look(args)
    t = time.perf_counter()
    if _is_step(args.file):
        pv = _render_step(args.file, look)
    else:
        ctx = _interpolate_in_memory(args)
        pv, _ = render_ln(ctx, look, _title(ctx, args.file))
    pv.save(args.output)
    _say(args, f"lnsurf-cad: preview {args.file} -> {args.output} "
               f"({time.perf_counter() - t:.1f} s; stripe break {pv.stripe_break:.3f})")
    return 0


def _report_command(args) -> int:
    from .report import report_from_interpolation, report_from_step, write_html

    _check_input(args.file)
    check_output(args.output, [args.file], HTML_SUFFIXES, "HTML")
    look = _look(args)
    t = time.perf_counter()
    if _is_step(args.file):
        from .step_source import measure_step

        figures, scene = measure_step(args.file)
        pv = _render_step(args.file, look, scene)
        page = report_from_step(args.file, figures, pv, time.perf_counter() - t)
    else:
        ctx = _interpolate_in_memory(args)
        pv, jump = render_ln(ctx, look, _title(ctx, args.file))
        ctx["times"]["preview"] = pv.seconds
        page = report_from_interpolation(
            ctx, input_path=args.file, output_path="", preview=pv, stripe_jump=jump,
            step=None, step_note="no STEP file: the mesh was interpolated in memory "
            "(run 'lnsurf-cad interpolate ... --report' to check the written file)")
    write_html(page, args.output)
    _say(args, f"lnsurf-cad: report {args.file} -> {args.output} "
               f"({time.perf_counter() - t:.1f} s)")
    return 0


def after_interpolate(args, context) -> None:
    """Write ``--preview`` and ``--report`` after a successful ``interpolate``."""
    png = getattr(args, "preview", None)
    page_path = getattr(args, "report", None)
    if not png and not page_path:
        return
    look = _look(args, prefix="preview-")
    pv, jump = render_ln(context, look, _title(context, args.input))
    if png:
        pv.save(png)
        _say(args, f"  preview     {png} ({pv.seconds:.1f} s, stripe break in the image "
                   f"{pv.stripe_break:.3f} stripe widths)")
    if page_path:
        from .report import report_from_interpolation, write_html

        t = time.perf_counter()
        step, note = None, ""
        n_faces = sum(b.n_faces for b in context["bodies"])
        if n_faces <= STEP_READBACK_FACES:
            from .step_source import measure_step

            step, _scene = measure_step(args.output)
        else:
            note = (f"not read back: {n_faces} faces (more than {STEP_READBACK_FACES}); run "
                    f"'lnsurf-cad report {args.output} -o ...' to measure the file with OCCT")
        times = dict(context["times"], preview=pv.seconds)
        ctx = dict(context, times=times)
        page = report_from_interpolation(ctx, input_path=args.input, output_path=args.output,
                                         preview=pv, stripe_jump=jump, step=step,
                                         step_note=note)
        write_html(page, page_path)
        _say(args, f"  report      {page_path} ({time.perf_counter() - t:.1f} s)")
