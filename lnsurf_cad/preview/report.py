"""One self-contained HTML page (previews embedded as base64 PNG) with the measured figures
of an interpolation or of a STEP file — something a CAM engineer can mail to a colleague.

Every figure says where it comes from: the in-memory LN data (the same
:func:`lnsurf_cad.checks.measure_ln` figures the CLI summary prints), or the STEP file
read back through OCCT (:mod:`.step_source`).  The figures are also embedded as JSON
(``<script type="application/json" id="lnsurf-figures">``) for tools.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import json
import math

import numpy as np

SRC_LN_OWN = "LN data in memory (Bézier derivatives)"
SRC_CLI = "construction (as in the CLI summary)"
SRC_STEP = "STEP file read back with OCCT"
SRC_IMG = "preview image"


def _e(x, digits: int = 1) -> str:
    """Numbers as the CLI summary prints them (``1.2e-14``)."""
    if x is None:
        return "–"
    x = float(x)
    if not math.isfinite(x):
        return "n/a"
    return f"{x:.{digits}e}"


def _esc(x) -> str:
    return html.escape(str(x))


def _table(headers, rows, cls: str = "") -> str:
    h = "".join(f"<th>{_esc(c)}</th>" for c in headers)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f'<table class="{cls}"><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>'


def _img(png: bytes, alt: str) -> str:
    b64 = base64.b64encode(png).decode("ascii")
    return f'<img alt="{_esc(alt)}" src="data:image/png;base64,{b64}">'


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:2em auto;
max-width:1520px;padding:0 1em;color:#222;line-height:1.4}
h1{font-size:1.5em;margin-bottom:.2em} h2{font-size:1.15em;margin-top:1.6em;
border-bottom:1px solid #ccc;padding-bottom:.2em}
.meta{color:#666;font-size:.9em} .verdict{background:#f3f7fb;border-left:4px solid #2a7ab8;
padding:.6em 1em;margin:1em 0}
.warn{background:#fff4f0;border-left-color:#d9480f}
table{border-collapse:collapse;margin:.5em 0;font-size:.92em}
th,td{border:1px solid #d5d5d5;padding:.25em .6em;text-align:left;vertical-align:top}
th{background:#f0f0f0} td.num{text-align:right;font-variant-numeric:tabular-nums}
td.src,span.src{color:#666;font-size:.85em}
img{max-width:100%;border:1px solid #ddd}
code{background:#f4f4f4;padding:0 .2em}
"""


def _page(title: str, sections: list[str], figures: dict) -> str:
    data = json.dumps(figures, default=_json_default, allow_nan=False, indent=1)
    data = data.replace("</", "<\\/")
    return (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
        f"<title>{_esc(title)}</title><style>{_CSS}</style></head><body>\n"
        + "\n".join(sections)
        + f'\n<script type="application/json" id="lnsurf-figures">\n{data}\n</script>\n'
        "</body></html>\n"
    )


def _json_default(o):
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o).__name__)


def _clean(x):
    """JSON-safe copy: non-finite floats become None."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def _header(kind: str, title: str, lines: list[str]) -> str:
    from .. import __version__

    now = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    meta = "<br>".join(_esc(s) for s in lines)
    return (f"<h1>{_esc(title)}</h1><p class=\"meta\">{_esc(kind)} — lnsurf-cad {__version__}, "
            f"{_esc(now)}<br>{meta}</p>")


# ------------------------------------------------------------------ interpolation


def parabolic_elements(surface) -> np.ndarray:
    """Elements with a sub-patch whose unit vertex normals are (nearly) linearly dependent
    (no exact offset; see lnsurf_cad.ln.offset.PARABOLIC_DET)."""
    from ..ln.offset import PARABOLIC_DET

    pn = surface.patch_normals
    unit = pn / np.linalg.norm(pn, axis=-1, keepdims=True)
    det = np.abs(np.linalg.det(unit.reshape(-1, 3, 3))).reshape(-1, 3)
    return np.nonzero((det < PARABOLIC_DET).any(axis=1))[0]


def _ln_elements(surface, samples: int):
    """Element figures and worst-element rows of an LN surface."""
    from ..ln.surface import FOLDED, STATUS_NAMES
    from .ln_source import element_g1_angles

    status = np.asarray(surface.status)
    counts = np.bincount(status, minlength=len(STATUS_NAMES))
    g1e = element_g1_angles(surface, samples)
    jmin = np.asarray(surface.jacobian_min).min(axis=1)

    def row(t):
        return dict(element=int(t), vertices=[int(v) for v in surface.faces[t]],
                    status=STATUS_NAMES[int(status[t])], g1_angle=float(g1e[t]),
                    jacobian_min=float(jmin[t]), ln_residual=float(surface.ln_residual[t]),
                    centre=[float(c) for c in surface.vertices[surface.faces[t]].mean(axis=0)])

    k = min(10, surface.n_elements)
    elements = dict(method="ln", count=int(surface.n_elements),
                    status={STATUS_NAMES[i]: int(c) for i, c in enumerate(counts) if c},
                    folded=int(counts[FOLDED]), flagged=int((status >= FOLDED).sum()),
                    parabolic=int(len(parabolic_elements(surface))))
    worst = dict(by_g1_angle=[row(t) for t in np.argsort(-g1e, kind="stable")[:k]],
                 by_jacobian=[row(t) for t in np.argsort(jmin, kind="stable")[:k]])
    return elements, worst


def _linnor_elements(surface, samples: int):
    """Patch figures and worst-patch rows of a LINNOR surface (quads first)."""
    from .linnor_source import element_g1_angles_linnor, flagged_elements, n_elements

    Q = surface.n_quads
    g1e = element_g1_angles_linnor(surface, samples)
    orient = np.concatenate([surface.quad_orientation, surface.tri_orientation]).astype(float)
    flagged = flagged_elements(surface)

    def row(t):
        quad = t < Q
        corners = surface.quads[t] if quad else surface.triangles[t - Q]
        return dict(element=int(t), kind="quad" if quad else "triangle",
                    vertices=[int(v) for v in corners],
                    status="flagged" if t in set(flagged.tolist()) else "ok",
                    g1_angle=float(g1e[t]), orientation=float(orient[t]),
                    centre=[float(c) for c in surface.vertices[corners].mean(axis=0)])

    k = min(10, n_elements(surface))
    o = np.where(np.isfinite(orient), orient, -np.inf)
    elements = dict(method="linnor", count=int(n_elements(surface)), quads=int(Q),
                    triangles=int(surface.n_triangles),
                    status={"ok": int(n_elements(surface) - len(flagged)),
                            "flagged (fold or cusp)": int(len(flagged))},
                    folded=int(len(flagged)), flagged=int(len(flagged)))
    elements["status"] = {k_: v for k_, v in elements["status"].items() if v}
    worst = dict(by_g1_angle=[row(t) for t in np.argsort(-g1e, kind="stable")[:k]],
                 by_orientation=[row(t) for t in np.argsort(o, kind="stable")[:k]])
    return elements, worst


def interpolation_figures(context, input_path: str = "", output_path: str = "",
                          stripe_jump: float | None = None,
                          preview=None, step=None) -> dict:
    """All figures of an interpolation (the CLI's ``after_interpolate`` context) as a dict."""
    from dataclasses import asdict

    from .linnor_source import is_linnor

    mesh, surface = context["mesh"], context["surface"]
    ex = context["exactness"]
    linnor = is_linnor(surface)
    elements, worst = (_linnor_elements if linnor else _ln_elements)(
        surface, ex.samples_per_edge)
    figs = dict(
        source="interpolation",
        method="linnor" if linnor else "ln",
        input=str(input_path),
        output=str(output_path),
        mesh=dict(vertices=int(mesh.n_vertices), triangles=int(mesh.n_faces),
                  quads_split=0 if linnor else int(getattr(mesh, "split_quads", 0)),
                  model_size=float(surface.bbox_diagonal()),
                  notes=[n for n in mesh.notes if not (linnor and "quads split" in n)]
                  + list(surface.notes)),
        elements=elements,
        bodies=[dict(name=b.name, faces=int(b.n_faces), edge_gap=float(g))
                for b, g in zip(context["bodies"], context["edge_gaps"], strict=True)],
        exactness={k: v for k, v in asdict(ex).items()},
        offsets=[_offset_dict(item) for item in context["offsets"]],
        times={k: float(v) for k, v in context["times"].items()},
        zebra=dict(stripe_jump_normals=stripe_jump,
                   stripe_break_image=None if preview is None else preview.stripe_break),
        worst_elements=worst,
        step=None if step is None else [_body_dict(b) for b in step],
    )
    return _clean(figs)


def _offset_dict(item) -> dict:
    """One offset of the CLI context: (d, LNOffset, ShellDescription, forward error,
    self-intersection elements[, backward error by OCCT projection or None])."""
    d, _off, desc, err, si = item[:5]
    back = item[5] if len(item) > 5 else None
    return dict(distance=float(d), forward_error=float(err),
                backward_error_cli=None if back is None else float(back),
                self_intersection_elements=int(len(si)), faces=int(desc.n_faces))


def _body_dict(b) -> dict:
    from dataclasses import asdict

    d = asdict(b)
    d["worst_edges"] = [dict(edge=r[0], faces=[r[1], r[2]], angle=r[3], at=list(r[4:7]))
                        for r in b.worst_edges]
    return d


def _status_text(figs) -> str:
    el = figs["elements"]
    return ", ".join(f"{k} {v}" for k, v in el["status"].items())


def report_from_interpolation(context, *, input_path: str = "", output_path: str = "",
                              preview=None, stripe_jump: float | None = None,
                              step=None, step_note: str = "") -> str:
    """The HTML page of an interpolation.

    Args:
        context: the CLI's ``after_interpolate`` context (mesh, surface, bodies, offsets,
            exactness, edge_gaps, times).
        preview: a :class:`~.render.Preview` to embed.
        stripe_jump: stripe jump across patch boundaries from the normals (see
            :func:`~.ln_source.stripe_discontinuity`).
        step: figures measured on the written STEP file (list of BodyFigures), or None.
        step_note: why the STEP figures are missing, if they are.
    """
    figs = interpolation_figures(context, input_path, output_path, stripe_jump, preview, step)
    ex, el, me = figs["exactness"], figs["elements"], figs["mesh"]
    sec = [_header("interpolation report", f"lnsurf-cad report: {input_path or 'surface'}",
                   [f"input {input_path}", f"output {output_path}"] if output_path
                   else [f"input {input_path}"])]
    bad = el["flagged"] > 0 or any(o["self_intersection_elements"] for o in figs["offsets"])
    linnor = figs["method"] == "linnor"
    what = (f"{el['quads']} bicubic and {el['triangles']} cubic triangular LINNOR patches"
            if linnor else f"{el['count']} macro elements")
    verdict = (f"{what} ({_status_text(figs)}); G¹ angle "
               f"{_e(ex['g1_angle'])} rad across all patch boundaries; the points are "
               f"interpolated to {_e(ex['interpolation_error'])} × model size and the normals "
               f"to {_e(ex['normal_angle'])} rad.")
    if figs["offsets"]:
        worst = max(o["forward_error"] for o in figs["offsets"])
        verdict += (f" {len(figs['offsets'])} exact rational offset(s), forward error ≤ "
                    f"{_e(worst)} × size.")
    if el["flagged"]:
        verdict += (f" {el['flagged']} {'patch(es) fold or cusp' if linnor else 'element(s)'}"
                    f"{'' if linnor else ' are flagged (folded or undecided)'}.")
    sec.append(f'<div class="verdict{" warn" if bad else ""}">{_esc(verdict)}</div>')
    if preview is not None:
        sec.append("<h2>Preview</h2>" + _img(preview.png, "zebra and curvature preview")
                   + "<p class=\"meta\">Left: zebra stripes (reflection lines) — they run on "
                   "without a break across the patch boundaries of a G¹ surface; offsets "
                   "translucent. Right: curvature from the exact second derivatives. "
                   "Flagged elements outlined in red.</p>")
    src_ex = ("LN" if not linnor else "LINNOR") + " data in memory (" + (
        "lnsurf_cad.checks.measure_ln" if not linnor else "lnsurf_cad.linnor.measure_linnor"
    ) + ", as in the CLI summary)"
    rows = [("input points (mesh vertices)", me["vertices"], SRC_CLI)]
    if linnor:
        rows += [("bicubic patches (quads)", el["quads"], SRC_CLI),
                 ("cubic triangular patches", el["triangles"], SRC_CLI)]
    else:
        rows += [("mesh triangles", me["triangles"], SRC_CLI),
                 ("quads split into triangles", me["quads_split"], SRC_CLI)]
    rows += [("model size (bounding-box diagonal)", f"{me['model_size']:.4g}", SRC_CLI),
             ("patches" if linnor else "macro elements", el["count"], SRC_CLI),
             ("patch status" if linnor else "element status", _status_text(figs), SRC_CLI)]
    if linnor:
        rows.append(("folded or cusped patches (orientation ≤ 0)", el["flagged"],
                     "construction (quad_orientation, tri_orientation)"))
    else:
        rows += [("folded elements", el["folded"], SRC_CLI),
                 ("parabolic elements (no exact offset)", el["parabolic"], SRC_LN_OWN)]
    for b in figs["bodies"]:
        rows.append((f"faces of body '{b['name']}'", b["faces"], SRC_CLI))
        rows.append((f"edge gap of '{b['name']}' (× size)", _e(b["edge_gap"]),
                     "shell description (edge curves against the faces)"))
    labels = dict(
        interpolation_error="interpolation error (× size)",
        normal_angle="vertex normal angle (rad)",
        g1_angle="max G¹ angle across patch boundaries (rad)",
        position_gap="position gap along patch boundaries (× size)",
        ln_angle="LN angle: derivative normal vs. linear normal field (rad)",
        boundary_normal_angle="boundary normal vs. its linear blend (rad)",
        min_orientation="smallest cos(patch normal, corner-normal blend)",
    )
    for k_, v in ex.items():
        if k_ == "samples_per_edge":
            continue
        rows.append((labels.get(k_, k_.replace("_", " ")),
                     _e(v) if isinstance(v, float) else v, src_ex))
    z = figs["zebra"]
    if z["stripe_jump_normals"] is not None:
        rows.append(("zebra stripe jump at patch boundaries (stripe widths)",
                     _e(z["stripe_jump_normals"]), "normals on both sides of every boundary"))
    if z["stripe_break_image"] is not None:
        rows.append(("zebra stripe break in the image (stripe widths)",
                     f"{z['stripe_break_image']:.3f}", SRC_IMG))
    for k_, v in figs["times"].items():
        rows.append((f"time: {k_}", f"{v:.2f} s", "this run"))
    sec.append("<h2>Summary</h2>" + _table(
        ["figure", "value", "source"],
        [(_esc(a), f'<span class="num">{_esc(b)}</span>', f'<span class="src">{_esc(c)}</span>')
         for a, b, c in rows]))
    if me["notes"]:
        sec.append("<p class=\"meta\">" + "<br>".join(_esc(n) for n in me["notes"]) + "</p>")
    if figs["offsets"]:
        step_by_d = {}
        for b in figs["step"] or []:
            if b.get("distance") is not None:
                step_by_d[round(b["distance"], 12)] = b
        orows = []
        for o in figs["offsets"]:
            sb = step_by_d.get(round(o["distance"], 12))
            orows.append((f"{o['distance']:+g}", o["faces"], _e(o["forward_error"]),
                          _e(o["backward_error_cli"]),
                          (f"{_e(sb['backward_error'])} ({sb['backward_samples']} points)"
                           if sb and sb["backward_error"] is not None else "–"),
                          o["self_intersection_elements"]))
        sec.append("<h2>Offsets</h2>" + _table(
            ["distance", "faces", "forward error (× size)",
             "backward error, OCCT projection (× size)",
             "backward error, STEP read back (× max(size, |d|))",
             "singular / self-intersecting elements"], orows)
            + "<p class=\"meta\">Forward: the exact rational offset against x + d·N̂ at random "
            "parameters (LN data in memory, as in the CLI summary). Backward, OCCT projection: "
            "as in the CLI summary — points of the OCCT offset faces projected onto the base "
            "sub-patch they come from (GeomAPI_ProjectPointOnSurf), distance compared with |d| "
            "(– where not measured, e.g. self-intersecting offsets). Backward, STEP read back: "
            "points on the offset body of the written file, their distance to the whole base "
            "body (BRepExtrema_DistShapeShape) compared with |d|.</p>")
    sec.append(_step_section(figs["step"], step_note))
    sec.append(_worst_section(figs))
    sec.append(_sources_section(ln=True, step=figs["step"] is not None,
                                linnor=figs["method"] == "linnor"))
    return _page(f"lnsurf-cad report: {input_path}", sec, figs)


def _worst_section(figs) -> str:
    w = figs["worst_elements"]
    if figs["method"] == "linnor":
        def lrows(lst):
            return [(str(r["element"]), r["kind"], ", ".join(map(str, r["vertices"])),
                     _esc(r["status"]), _e(r["g1_angle"]), f"{r['orientation']:.3g}",
                     ", ".join(f"{c:.4g}" for c in r["centre"])) for r in lst]

        head = ["patch", "kind", "vertices", "status", "max G¹ angle on its edges (rad)",
                "orientation (min cos; ≤ 0: fold)", "centre (x, y, z)"]
        return ("<h2>Worst patches</h2><p>By G¹ angle on their edges:</p>"
                + _table(head, lrows(w["by_g1_angle"]))
                + "<p>By orientation (patch normal against the blend of its corner normals):"
                "</p>" + _table(head, lrows(w["by_orientation"])))

    def rows(lst):
        return [(str(r["element"]), ", ".join(map(str, r["vertices"])), _esc(r["status"]),
                 _e(r["g1_angle"]), f"{r['jacobian_min']:.3g}", _e(r["ln_residual"]),
                 ", ".join(f"{c:.4g}" for c in r["centre"])) for r in lst]

    head = ["element", "vertices", "status", "max G¹ angle on its edges (rad)",
            "smallest Jacobian (relative)", "LN residual", "centre (x, y, z)"]
    return ("<h2>Worst elements</h2><p>By G¹ angle on their edges (mesh edges to the "
            "neighbours and the inner edges):</p>" + _table(head, rows(w["by_g1_angle"]))
            + "<p>By smallest Jacobian J = (x₁ × x₂)·N (negative: folded):</p>"
            + _table(head, rows(w["by_jacobian"])))


def _step_section(step, note: str) -> str:
    if step is None:
        return ("<h2>STEP file read back</h2><p>" + _esc(note or "not measured") + "</p>")
    rows = []
    for b in step:
        rows.append((_esc(b["name"]), _esc(b["shape_type"]), b["n_faces"], b["n_edges"],
                     b["n_free_edges"], "yes" if b["valid"] else "<b>NO</b>",
                     _e(b["g1_angle"]), _e(b["position_gap"]),
                     "–" if b["distance"] is None else f"{b['distance']:+g}",
                     _e(b["backward_error"]) if b["backward_error"] is not None else "–"))
    out = ("<h2>STEP file read back</h2>" + _table(
        ["body", "type", "faces", "edges", "free edges", "valid (BRepCheck)",
         "max G¹ angle across shared edges (rad)", "position gap (× size)", "offset distance",
         "backward error (× max(size, |d|))"], rows)
        + "<p class=\"meta\">Measured on the B-rep as OCCT reads it: G¹ angle = angle of the "
        "two faces' normals at 5 points of every shared edge, each face evaluated at its own "
        "pcurve; position gap = distance between those two surface points. Exact offsets "
        "written by lnsurf-cad since 2026-12-17 are one trimmed face per sub-patch without "
        "collapsed sides (angles read back about 1e-13 rad); older files had thin biangles "
        "and collapsed sides, where OCCT's angle is accurate to about 1e-6 rad only (the "
        "offset itself is G¹ exactly, its normals are the base's).</p>")
    base = step[0]
    if base["worst_edges"]:
        out += (f"<p>Worst shared edges of '{_esc(base['name'])}':</p>" + _table(
            ["edge", "faces", "angle (rad)", "at (x, y, z)"],
            [(str(r["edge"]), f"{r['faces'][0]}, {r['faces'][1]}", _e(r["angle"]),
              ", ".join(f"{c:.4g}" for c in r["at"])) for r in base["worst_edges"]]))
    return out


def _sources_section(ln: bool = True, step: bool = False, linnor: bool = False) -> str:
    items = []
    if ln and linnor:
        items += [
            "<b>LINNOR data in memory</b>: the figures the CLI summary prints, computed by "
            "<code>lnsurf_cad.linnor.measure_linnor</code> on the patches' Bézier nets "
            "(positions and normals at the data points, on both sides of every shared edge "
            "at 9 points, the boundary normal against its linear blend).",
            "<b>Worst patches</b>: the same edge samples per patch "
            "(<code>lnsurf_cad.linnor.edge_g1</code>) and the patch orientation found by the "
            "construction.",
        ]
    elif ln:
        items += [
            "<b>LN data in memory</b>: the figures the CLI summary prints, computed by "
            "<code>lnsurf_cad.checks.measure_ln</code> on the surface's Bézier nets "
            "(positions and derivative normals at the mesh vertices, on both sides of every "
            "shared edge at 9 points, and the LN property at random points).",
            "<b>Worst elements</b>: the same edge samples per element, and the smallest "
            "Jacobian found by the construction's regularity certificate "
            "(<code>jacobian_min</code>).",
        ]
    items.append("<b>Preview image</b>: zebra stripes evaluated per pixel from the surface "
                 "normals; the stripe-break figure is measured on the rendered image (phase "
                 "step at the patch boundaries against the steps beside them).")
    if step:
        items.append("<b>STEP file read back</b>: the file read with "
                     "<code>lnsurf_cad.occ.read_step</code>; validity by "
                     "<code>BRepCheck_Analyzer</code>, normals by "
                     "<code>BRepLProp_SLProps</code>, distances by "
                     "<code>BRepExtrema_DistShapeShape</code>.")
    return "<h2>Where the figures come from</h2><ul>" + "".join(
        f"<li>{i}</li>" for i in items) + "</ul>"


# ------------------------------------------------------------------ STEP only


def step_figures(path, bodies, preview=None) -> dict:
    return _clean(dict(source="step", input=str(path), step=[_body_dict(b) for b in bodies],
                       zebra=dict(stripe_break_image=None if preview is None
                                  else preview.stripe_break)))


def report_from_step(path, bodies, preview=None, seconds: float | None = None) -> str:
    """The HTML page of a STEP file: what can be measured on its B-rep."""
    figs = step_figures(path, bodies, preview)
    sec = [_header("STEP report", f"lnsurf-cad report: {path}", [f"file {path}"])]
    base = figs["step"][0]
    offs = [b for b in figs["step"] if b["distance"] is not None]
    bad = not all(b["valid"] for b in figs["step"])
    verdict = (f"Body '{base['name']}': {base['n_faces']} faces, "
               f"{'valid' if base['valid'] else 'NOT valid'} (BRepCheck); G¹ angle "
               f"{_e(base['g1_angle'])} rad across its {base['edges_sampled']} shared edges "
               "(sampled with OCCT).")
    if offs:
        worst = max((b["backward_error"] or 0.0) for b in offs)
        verdict += (f" {len(offs)} offset bod{'y' if len(offs) == 1 else 'ies'}: distance to "
                    f"the base within {_e(worst)} × max(size, |d|) of |d|.")
    sec.append(f'<div class="verdict{" warn" if bad else ""}">{_esc(verdict)}</div>')
    sec.append("<p>A STEP file holds no mesh, element status or construction data: every "
               "figure on this page is measured on the B-rep as OCCT reads it. Interpolation "
               "error, element status and LN figures are in the report of "
               "<code>lnsurf-cad interpolate ... --report</code>.</p>")
    if preview is not None:
        sec.append("<h2>Preview</h2>" + _img(preview.png, "zebra and curvature preview")
                   + "<p class=\"meta\">Faces tessellated by BRepMesh; normals and curvature "
                   "from BRepLProp_SLProps at the triangulation nodes. Stripe break in the "
                   f"image: {preview.stripe_break:.3f} stripe widths.</p>")
    sec.append(_step_section(figs["step"], ""))
    if seconds is not None:
        sec.append(f"<p class=\"meta\">measured in {seconds:.1f} s</p>")
    sec.append(_sources_section(ln=False, step=True))
    return _page(f"lnsurf-cad report: {path}", sec, figs)


def write_html(text: str, path) -> None:
    """Write the page atomically (temporary file + rename)."""
    from ._files import write_bytes

    write_bytes(path, text.encode("utf-8"))
