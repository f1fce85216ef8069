"""The figures of an interpolation, for the command line's summary, ``--summary-json`` and
scripts: what was repaired, how much of the surface is exact, what was measured.

:func:`surface_figures` and :func:`offset_figures` return plain dicts (JSON-ready);
:func:`summary_lines` turns them into the summary the command line prints.  The first line
says whether the result can be used as it is: ``ok``, or what is wrong with it.
"""

from __future__ import annotations

import numpy as np

from .ln.surface import BAD_STATUS, FALLBACK, STATUS_NAMES


def surface_figures(mesh, surface, exactness=None) -> dict:
    """Figures of an LN surface built from ``mesh`` (``exactness``: from
    :func:`lnsurf_cad.checks.measure_ln`)."""
    info = dict(getattr(surface, "info", {}) or {})
    status = np.asarray(surface.status)
    areas = surface.element_areas()
    total = float(areas.sum()) or 1.0
    exact = np.asarray(surface.exact, bool)
    bad = np.isin(status, BAD_STATUS)
    counts = np.bincount(status, minlength=len(STATUS_NAMES))
    kinds = np.bincount(np.asarray(surface.edge_kind), minlength=3)
    figs = {
        "input": {
            "file": str(mesh.source),
            "vertices": int(info.get("input_vertices", mesh.n_vertices)),
            "triangles": int(mesh.n_faces),
            "normals": "estimated" if mesh.normals_estimated else "given",
            "model_size": float(surface.bbox_diagonal()),
        },
        "cleaning": list(mesh.notes),
        "creases": {"edges": int(kinds[2]),
                    "vertices": int(_crease_vertices(surface))},
        "elements": {
            "total": int(surface.n_elements),
            "ln": int(np.count_nonzero(exact)),
            "fallback": int(counts[FALLBACK]),
            "not_regular": int(bad.sum()),
            "by_status": {STATUS_NAMES[k]: int(c) for k, c in enumerate(counts) if c},
            "exact_area_share": float(areas[exact].sum() / total),
            "cylinder": int(info.get("ruled_elements", 0)),  # exact cylinder elements
        },
        "edges": {"ln": int(kinds[0]), "hermite": int(kinds[1]), "crease": int(kinds[2]),
                  "ln_crease": int(info.get("ln_crease_edges", 0))},
        "normals_changed": _normal_changes(mesh, info),
        "inserted_vertices": int(info.get("inserted_vertices", 0)),
        "flipped_edges": int(info.get("flipped_edges", 0)),
        # elements that folded after every repair (ln.build._last_resort): edges flipped
        # (vertices and normals kept), normals replaced by estimates from the faces (given
        # ones too), flat facets (C0, exact)
        "last_resort": {"edge_flips": int(info.get("fold_flips", 0)),
                        "normals_from_faces": int(info.get("last_resort_normals", 0)),
                        "flat_facets": int(info.get("flat_facets", 0)),
                        "max_change_deg": float(info.get("last_resort_angle_deg", 0.0))},
        "notes": list(surface.notes),
    }
    if exactness is not None:
        figs["exactness"] = {
            "interpolation_error": float(exactness.interpolation_error),
            "normal_angle": float(exactness.normal_angle),
            "g1_angle": float(exactness.g1_angle),
            "position_gap": float(exactness.position_gap),
            "ln_angle": float(exactness.ln_angle),
        }
    figs["status"] = _status(figs)
    return figs


def _crease_vertices(surface) -> int:
    e = np.asarray(surface.edge_kind) == 2
    return len(np.unique(surface.edges[e])) if e.any() else 0


def _status(figs) -> str:
    bad = figs["elements"]["not_regular"]
    if bad:
        return (f"NOT REGULAR: {bad} element(s) fold or are undecided (written because of "
                "--allow-folds); the surface is not usable as it is there — their faces "
                "are named 'FOLDED element N' (or UNDECIDED, FAILED) in the STEP file")
    return "ok"


def offset_figures(surface, item, offset_tol: float, creases=None) -> dict:
    """Figures of one offset of the command line (d, LNOffset, description, forward error,
    self-intersecting elements[, backward error]); ``creases``: its
    :func:`~lnsurf_cad.ln.crease_offsets.crease_offset_gaps`, if already found."""
    from .ln.offset_shell import approximate_part

    d, off, desc, err, si, *back = item
    fam = off.family
    areas = surface.element_areas()
    exact = ~fam.approximate  # rational, cylinder (.ln.offset_ruled) and planar elements
    part = approximate_part(off)
    size = max(surface.bbox_diagonal(), 1e-300)
    approx_err = 0.0 if part is None else float(part.max_error) / size
    above = above_regular = 0
    err_regular = 0.0
    if part is not None:
        face_err = np.maximum(part.faces.error, part.outer_tolerance) / size  # (A, 3)
        above = int(np.count_nonzero(face_err > offset_tol))
        # where the offset itself is singular (1 - d·κ <= 0) no smooth face can follow it:
        # the error on the elements with a regular offset is the approximation's own
        regular = ~np.isin(part.elements, np.asarray(si, np.int64))
        if regular.any():
            err_regular = float(face_err[regular].max())
            above_regular = int(np.count_nonzero(face_err[regular] > offset_tol))
    _label, pieces = desc.face_components()
    if creases is None:
        from .ln.crease_offsets import crease_offset_gaps

        creases = crease_offset_gaps(surface, d)
    return {
        "distance": float(d),
        "exact_area_share": float(areas[exact].sum() / max(areas.sum(), 1e-300)),
        "faces": int(desc.n_faces),
        "rational_elements": int(len(fam.rational)),
        "cylinder_elements": int(len(fam.ruled_elements)),
        "planar_elements": int(np.count_nonzero(fam.planar)),
        "approximate_elements": int(0 if part is None else len(part.elements)),
        "forward_error": float(err),
        "approximation_error": approx_err,
        "approximate_faces_above_tol": above,
        "approximation_error_regular": err_regular,
        "approximate_faces_above_tol_regular": above_regular,
        "offset_tol": float(offset_tol),
        "refined_faces": 0 if part is None else int(sum(len(r.face)
                                                        for r in part.faces.refined)),
        "self_intersecting_elements": int(len(si)),
        "closer_than_d_elements": int(len(off.global_overlaps(local=si))),
        "pieces": int(pieces),
        "crease_gap_edges": int(len(creases.gap_edges)),
        "crease_gap_max": float(creases.max_gap) / size,
        "crease_overlap_edges": int(len(creases.overlap_edges)),
        "open_edges": int(len(desc.boundary_edges)),
        "backward_error": None if not back or back[0] is None else float(back[0]),
    }


def blend_figures(blends, size: float) -> dict:
    """Figures of the rolling-ball blends of one offset (:mod:`lnsurf_cad.ln.crease_blends`)."""
    desc = blends.description
    return {
        "crease_blend_edges": int(len(blends.edges)),
        "crease_blend_faces": 0 if desc is None else int(desc.n_faces),
        "crease_blend_error": float(blends.max_error) / max(size, 1e-300),
        "crease_blend_skipped": int(len(blends.skipped)),
        "crease_blend_corners": int(blends.corners),
        "crease_blend_open_corners": int(blends.open_corners),
        "crease_blend_body": None if desc is None else desc.name,
    }


def _normal_changes(mesh, info: dict) -> dict:
    """How far the normals were moved for the edge curves (:mod:`lnsurf_cad.mesh.normal_fit`),
    in degrees over the mesh's vertices, and how many corners were set back afterwards."""
    est = getattr(mesh, "normal_estimate", None)
    if est is None:
        return {"vertices": 0, "max_deg": 0.0, "median_deg": 0.0, "set_back": 0}
    dots = np.einsum("fkd,fkd->fk", mesh.face_corner_normals(), est)
    ang = np.degrees(np.arccos(np.clip(dots, -1.0, 1.0)))
    per_v = np.zeros(mesh.n_vertices)
    np.maximum.at(per_v, mesh.faces.ravel(), ang.ravel())
    moved = per_v[per_v > 0.01]
    return {"vertices": int(len(moved)), "max_deg": float(moved.max()) if len(moved) else 0.0,
            "median_deg": float(np.median(moved)) if len(moved) else 0.0,
            "set_back": int(info.get("normals_set_back", 0))}


def summary_lines(figs: dict, offsets: list[dict], bodies, gaps, times: dict) -> list[str]:
    """The command line's summary of :func:`surface_figures` and :func:`offset_figures`."""
    inp, el = figs["input"], figs["elements"]
    out = [f"  status      {figs['status']}",
           f"  mesh        {inp['vertices']} vertices, {inp['triangles']} triangles, normals "
           f"{inp['normals']}, model size {inp['model_size']:.4g}"]
    out += [f"  cleaning    {n}" for n in figs["cleaning"]]
    out += [f"  note        {n}" for n in figs["notes"]]
    status = ", ".join(f"{k} {c}" for k, c in el["by_status"].items())
    out.append(f"  elements    {el['total']} macro elements: {status}")
    cyl = f", {el['cylinder']} of them cylinder pieces" if el.get("cylinder") else ""
    out.append(f"  exact       {el['ln']} LN elements ({100 * el['exact_area_share']:.1f}% of "
               f"the area: linear normals, exact rational offsets{cyl}), {el['fallback']} "
               "fallback elements (G1, offsets approximated)")
    nc = figs["normals_changed"]
    if nc["vertices"]:
        out.append(f"  normals     {nc['vertices']} moved for the edge curves (largest "
                   f"{nc['max_deg']:.3g}°, median {nc['median_deg']:.3g}°)"
                   + (f"; {nc['set_back']} corners set back around folds" if nc["set_back"]
                      else ""))
    if figs["creases"]["edges"]:
        lnc = figs["edges"].get("ln_crease", 0)
        out.append(f"  creases     {figs['creases']['edges']} crease edges at "
                   f"{figs['creases']['vertices']} vertices: one shared C0 curve each, each "
                   "side G1 to its own normals"
                   + (f"; {lnc} of the curves LN for both sides" if lnc else ""))
    for b, g in zip(bodies, gaps, strict=True):
        out.append(f"  body        '{b.name}': {b.n_faces} faces, edge gap {g:.1e} x size")
    ex = figs.get("exactness")
    if ex:
        out.append(f"  exactness   interpolation {ex['interpolation_error']:.1e} x size, vertex "
                   f"normals {ex['normal_angle']:.1e} rad, G1 angle {ex['g1_angle']:.1e} rad "
                   f"(smooth edges), LN {ex['ln_angle']:.1e} rad (LN elements)")
    for o in offsets:
        warn = (f", WARNING: singular/self-intersecting at {o['self_intersecting_elements']} "
                "element(s)" if o["self_intersecting_elements"] else "")
        bk = o["backward_error"]
        bks = f", backward (OCCT projection) {bk:.1e} x size" if bk is not None else ""
        approx = ""
        if o["approximate_elements"]:
            tol_note = (f", {o['approximate_faces_above_tol']} face(s) above --offset-tol "
                        f"{o['offset_tol']:g} x size" if o["approximate_faces_above_tol"]
                        else f", within --offset-tol {o['offset_tol']:g} x size")
            refined = (f", {o['refined_faces']} face(s) refined to it (B-spline spans)"
                       if o.get("refined_faces") else "")
            approx = (f"; approximated elsewhere ({o['approximate_elements']} elements): "
                      f"max error {o['approximation_error']:.1e} x size{tol_note}{refined}")
            if o["self_intersecting_elements"] and o["approximate_faces_above_tol"]:
                approx += (f" (where the offset is regular: max error "
                           f"{o['approximation_error_regular']:.1e} x size, "
                           f"{o['approximate_faces_above_tol_regular']} face(s) above)")
        if o.get("closer_than_d_elements"):
            warn += (f", WARNING: comes closer than |d| to the surface at "
                     f"{o['closer_than_d_elements']} element(s) (the surface bends back "
                     "within |d|: global self-intersection, trim the tool-centre surface)")
        opened = (f"; {o['pieces']} pieces" if o["pieces"] > 1 else "")
        if o.get("crease_gap_edges"):
            n_gap, n_blend = o["crease_gap_edges"], o.get("crease_blend_edges", 0)
            opened += (f"; {n_gap} convex crease edge(s) (gap up to {o['crease_gap_max']:.2g} "
                       "x size)")
            if n_blend:
                opened += (f" filled by rolling-ball blends ({o['crease_blend_faces']} faces "
                           f"in body '{o['crease_blend_body']}', approximated within "
                           f"{o['crease_blend_error']:.1e} x size)")
                if n_blend < n_gap:
                    opened += f", {n_gap - n_blend} left open"
                if o.get("crease_blend_corners"):
                    opened += (f", {o['crease_blend_corners']} corner(s) closed by sphere "
                               "pieces")
                if o.get("crease_blend_open_corners"):
                    opened += f", {o['crease_blend_open_corners']} corner(s) left open"
            else:
                opened += " left open"
        if o.get("crease_overlap_edges"):
            opened += (f"; crosses itself along {o['crease_overlap_edges']} concave crease "
                       "edge(s) (the two sides' offsets are not trimmed against each other)")
        out.append(f"  offset {o['distance']:<+8g} exact on {100 * o['exact_area_share']:.1f}% "
                   f"of the area (forward error {o['forward_error']:.1e} x size{bks}){approx}"
                   f"{opened}{warn}")
    for so in figs.get("solids", ()):
        rel = abs(so["occt_volume"] - so["volume"]) / max(abs(so["volume"]), 1e-300)
        shells = so.get("shells", 1)
        kind = "closed" if shells == 1 else f"hollow ({shells} closed shells)"
        out.append(f"  solid {so['thickness']:<+9g}{so['faces']} faces, {kind}, "
                   f"{'valid' if so['valid'] else 'NOT VALID'} (BRepCheck), volume "
                   f"{so['volume']:.10g} (Steiner formula; OCCT's {so['occt_volume']:.10g}, "
                   f"relative difference {rel:.1e})")
    st = figs.get("step")
    if st:
        moved = ("every number as the exact double" if st["digits"] >= 17 else
                 f"control points moved by at most {st['rounding_error']:.1e} x size"
                 if st["rounding_error"] is not None else "OCCT's rounding")
        out.append(f"  step        {st['writer']} writer, {st['digits']} significant digits "
                   f"({moved}), {st['bytes'] / 1e6:.1f} MB"
                   + (" gzip-compressed" if st["compressed"] else ""))
    tt = ", ".join(f"{k} {v:.2f}s" for k, v in times.items())
    out.append(f"  time        {tt}")
    return out
