"""Convert faces to one LN spline surface within a tolerance (adaptive refinement).

Pipeline (Jüttler–Sampoli, Section 5.5: "approximately converting any given surface
(without parabolic points) into an integral spline surface with rational offsets"):

1. **Classify** every face by its sampled Gaussian curvature (:mod:`.curvature`).
   Parabolic faces (planes, cylinders, cones, developables) are refused and kept as they
   are; optionally all analytic faces are kept (their offsets are exact in OCCT anyway).
2. **Sample and triangulate** the other faces into one mesh with exact points and
   normals (:mod:`.meshing`); shared G¹ edges give shared vertices.
3. **Build** the LN surface (:func:`lnsurf_cad.interpolate`, with the fold repairs).
4. **Measure** the deviation per element in both directions, the border deviation and
   the normal angle (:mod:`.measure`), and **refine** the elements above the tolerance
   and the folded ones (new points on a sub-grid of each, then Delaunay again); repeat
   until every element is within the tolerance, or a face reaches its element limit, the
   round limit or the time limit.  The fold repairs of the construction (centre normal,
   normal lengths; ``ln-regularity.md``) are switched on once only a few folds are left,
   since they are costly; a face whose elements keep folding (a third of them for three
   rounds: near-parabolic data) drops out early.
5. **Decide per face**: a face is converted when all its elements are regular, within
   the tolerance (measured again with denser samples) and have linearly independent
   vertex normals (so the exact offset of Section 5 exists).  Otherwise it is kept as it
   is (the fallback), with the reason; the LN surface is rebuilt without it.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from ..errors import ConstructionError, InputError
from ..ln.offset import PARABOLIC_DET, sub_patch_normal_dets
from .curvature import PARABOLIC_EPS, classify
from .measure import measure
from .meshing import ConversionMesh
from .result import ConversionResult, ConversionResultDraft, FaceReportDraft

#: Surface kinds that OCCT offsets exactly (into a surface of the same kind).
ANALYTIC = ("plane", "cylinder", "cone", "sphere", "torus")
def _initial_spacing(face, metric, info, tol, divisions):
    """Start coarse: about ``divisions`` edges across the face, and at most about a third
    of a typical curvature radius (so normals turn by < 20° per element)."""
    size = max(metric.size, 1e-300)
    h = size / divisions
    if np.isfinite(info.radius):
        h = min(h, 0.35 * info.radius)
    return max(h, size / 400)


def _spacing_for_count(metrics, faces, n_target):
    """Uniform spacing (mesh metric) giving about ``n_target`` triangles over all faces."""
    area = sum(max(m.metric_area, 1e-300) for m in metrics)
    h = float(np.sqrt(4 * area / (np.sqrt(3) * max(n_target, 1))))
    return [h for _ in faces]


def _mesh_problems(V, F, N):
    """Faces of the mesh the LN construction cannot take (the checks of validate_mesh):
    zero-area triangles, normals against all adjacent triangles, and edges whose normals
    are parallel while the edge is not perpendicular to them (Lemma 5).  Returns
    (bad triangles mask, reasons per triangle)."""
    from ..mesh import AREA_TOL, PARALLEL_TOL, mesh_edges

    bad = np.zeros(len(F), bool)
    why = {}
    diag = float(np.linalg.norm(V.max(0) - V.min(0))) if len(V) else 1.0
    cr = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    area = 0.5 * np.linalg.norm(cr, axis=1)
    z = area <= AREA_TOL * diag * diag
    bad |= z
    for t in np.nonzero(z)[0]:
        why[int(t)] = "degenerate triangle"
    edges, face_edges, _, _ = mesh_edges(F)
    na, nb = N[edges[:, 0]], N[edges[:, 1]]
    d = V[edges[:, 1]] - V[edges[:, 0]]
    sin = np.linalg.norm(np.cross(na, nb), axis=1)
    # parallel normals need an edge perpendicular to them (Lemma 5); nearly parallel ones
    # (the data are flat to 1e-6 rad along the edge) make the boundary system singular
    perp = np.abs((d * na).sum(1)) <= PARALLEL_TOL * np.linalg.norm(d, axis=1)
    lem = ((sin < PARALLEL_TOL) & ~perp) | ((sin >= PARALLEL_TOL) & (sin < 1e-6))
    if lem.any():
        hit = np.isin(face_edges, np.nonzero(lem)[0]).any(axis=1)
        bad |= hit
        for t in np.nonzero(hit)[0]:
            why.setdefault(int(t), "an edge with parallel normals that is not perpendicular to "
                                   "them (flat data, no LN boundary curve)")
    fn = cr / np.maximum(np.linalg.norm(cr, axis=1, keepdims=True), 1e-300)
    dots = np.einsum("fkj,fj->fk", N[F], fn)
    ok = np.bincount(F.ravel(), weights=(dots >= 0).ravel(), minlength=len(V))
    used = np.bincount(F.ravel(), minlength=len(V)) > 0
    badv = used & (ok == 0)
    if badv.any():
        hit = badv[F].any(axis=1)
        bad |= hit
        for t in np.nonzero(hit)[0]:
            why.setdefault(int(t), "a normal more than 90° from all its triangles (mesh too "
                                   "coarse for the curvature)")
    return bad, why


def _build(V, F, N, repair=True):
    from .. import interpolate
    from ..mesh import Mesh, validate_mesh

    mesh = validate_mesh(Mesh.from_arrays(V, F, N))
    return mesh, interpolate(mesh, allow_folds=True, repair=repair, fallback=False)


def _levels(dev, tol):
    """Refinement levels per element (each halves its size): about enough for the error
    to drop below tol if it shrinks like h³ (a factor 8 per level), 1 to 3."""
    r = np.maximum(dev / tol, 1.0)
    return np.clip(np.ceil(np.log(r) / np.log(8.0)), 1, 3).astype(int)


def convert(
    source,
    tol: float,
    *,
    angle_tol: float | None = None,
    g1_angle: float = np.radians(0.05),
    max_elements: int = 60000,
    max_face_elements: int = 10000,
    max_rounds: int = 10,
    target_elements: int | None = None,
    refine: bool = True,
    divisions: float = 5.0,
    keep_analytic: bool = False,
    parabolic_eps: float = PARABOLIC_EPS,
    verify_level: int = 2,
    time_limit: float | None = None,
    progress: Callable[[str, float], None] | None = None,
) -> ConversionResult:
    """Convert the faces of ``source`` (a :class:`~lnsurf_cad.convert.source.ShapeSource`)
    to one LN spline surface within ``tol`` (see the module doc).

    Args:
        tol: maximum deviation (model units), both directions, measured per element.
        angle_tol: optional maximum normal angle (radians), refined like the deviation.
        g1_angle: shared edges whose face normals differ by at most this are merged
            (one normal per vertex: the LN surface is G¹ across them).
        max_elements: limit on all elements; max_face_elements: per face.
        max_rounds: limit on refinement rounds.
        target_elements: start from a uniform mesh of about this many triangles (over all
            faces) instead of the coarse curvature-based start.
        refine: refine adaptively (False: one build at the starting resolution).
        divisions: starting edges across a face (coarse start).
        keep_analytic: keep planes, cylinders, cones, spheres and tori as they are.
        parabolic_eps: |K|·L² below which a point counts as parabolic.
        verify_level: sample density of the measurement (:func:`.measure.sample_betas`).
        time_limit: stop refining after this many seconds (faces not within the tolerance
            by then are kept, and the reason says so).
        progress: optional callable(stage, fraction).

    Returns:
        :class:`~lnsurf_cad.convert.result.ConversionResult` (``surface`` is None when no
        face could be converted; the reports say why).
    """
    if not (tol > 0 and np.isfinite(tol)):
        raise InputError(f"tolerance must be a positive number, got {tol!r}")
    report = (lambda s, f: progress(s, f)) if progress else (lambda s, f: None)
    t_all = time.perf_counter()
    faces = list(source.faces)
    if not faces:
        raise InputError("no faces to convert")
    timings = {"classify": 0.0, "sampling": 0.0, "core": 0.0, "measure": 0.0, "refine": 0.0}
    t0 = time.perf_counter()
    reports = []
    candidates = []
    for f in faces:
        info = classify(f, eps=parabolic_eps)
        rep = FaceReportDraft(index=f.index, name=f.name, kind=f.kind, curvature=info)
        if info.kind == "parabolic":
            rep.status, rep.reason = "kept", (
                f"parabolic everywhere ({info.describe()}; planar, cylindrical, ruled or "
                "developable): an LN patch with a parabolic point is parabolic everywhere and "
                "has no exact offset (Jüttler–Sampoli, Section 4.3, Remark 1)")
        elif keep_analytic and f.kind in ANALYTIC:
            rep.status, rep.reason = "kept", f"analytic {f.kind}: kept (its offset is exact)"
        elif f.kind in ANALYTIC and info.kind in ("mixed", "partly parabolic"):
            rep.status, rep.reason = "kept", (
                f"analytic {f.kind} with parabolic points ({info.kind}: {info.describe()}): "
                "kept, since its offset is an exact analytic surface already")
        else:
            candidates.append(len(reports))
        reports.append(rep)
    timings["classify"] = time.perf_counter() - t0
    report("classify", 0.05)
    result = ConversionResultDraft(tol=tol, faces=reports, source=source, history=[])
    if not candidates:
        result.seconds = time.perf_counter() - t_all
        result.timings = timings
        return result.freeze()

    # ------------------------------------------------------------------ mesh
    t0 = time.perf_counter()
    mfaces = [faces[i] for i in candidates]
    cm = ConversionMesh(mfaces, g1_angle)
    if target_elements:
        hs = _spacing_for_count(cm.metrics, mfaces, target_elements)
    else:
        hs = [_initial_spacing(f, cm.metrics[k], reports[candidates[k]].curvature, tol, divisions)
              for k, f in enumerate(mfaces)]
    cm.plan_edges(hs)
    active = []
    for k, _f in enumerate(mfaces):
        try:
            cm.init_face(k, hs[k])
            active.append(k)
        except InputError as exc:
            reports[candidates[k]].status = "kept"
            reports[candidates[k]].reason = f"cannot sample it: {exc}"
    timings["sampling"] = time.perf_counter() - t0
    report("sampling", 0.15)

    limit_hit = set()
    dropped: dict[int, str] = {}
    surface = mesh = dev = None
    cache = None
    rounds = 0
    repair = False  # the fold repairs are costly: first let refinement remove most folds
    fold_rounds = 0
    repair_rounds = 0
    fold_history: dict[int, int] = {}
    fold_trend: dict[int, list[int]] = {}
    fold_share: dict[int, list] = {}
    attempts: dict[int, tuple] = {}
    problem_rounds = 0
    timed_out = False
    while rounds <= max_rounds:
        keep_faces = [k for k in active if k not in dropped]
        if not keep_faces:
            break
        t0 = time.perf_counter()
        for k in list(keep_faces):
            try:
                cm.triangulate([k])
            except InputError as exc:
                dropped[k] = str(exc)
        keep_faces = [k for k in active if k not in dropped]
        if not keep_faces:
            break
        cm.triangulate(keep_faces)
        V, F, N, ids, tf, uv = cm.assemble(keep_faces)
        timings["sampling"] += time.perf_counter() - t0
        bad, why = _mesh_problems(V, F, N)
        if bad.any():
            # flat or too coarse data: refine there (a few times), else drop those faces
            problem_rounds += 1
            if refine and problem_rounds <= 3 and len(F) < max_elements:
                cm.refine({int(t): 1 for t in np.nonzero(bad)[0]})
            else:
                for t in np.nonzero(bad)[0]:
                    dropped.setdefault(int(tf[t]), why[int(t)])
            continue
        if rounds and time_limit is not None and time.perf_counter() - t_all > time_limit:
            timed_out = True
            break
        rounds += 1
        t0 = time.perf_counter()
        try:
            mesh, surface = _build(V, F, N, repair)
        except (np.linalg.LinAlgError, ConstructionError, InputError) as exc:
            # a degenerate linear system somewhere: drop the face with the flattest edge
            k = _flattest_face(V, F, N, tf)
            dropped[k] = f"the LN construction failed ({type(exc).__name__}: {exc})"
            surface = None
            continue
        timings["core"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        items = _boundary_items(cm, surface, tf, uv)
        dev, cache = _measure_changed(surface, mfaces, tf, uv, ids, verify_level, cache, items)
        timings["measure"] += time.perf_counter() - t0
        report("refine", min(0.9, 0.2 + 0.07 * rounds))
        err = dev.distance
        folded = surface.status >= 3
        result.history.append((len(F), float(err.max()), int(folded.sum()),
                               int((surface.status > 0).sum()), repair))
        over = (err > tol) & ~folded
        if angle_tol is not None:
            over |= (dev.normal_angle > angle_tol) & ~folded
        counts = np.bincount(tf, minlength=len(mfaces))
        fcount = np.bincount(tf[folded], minlength=len(mfaces))
        for k in keep_faces:
            if counts[k] >= max_face_elements:
                limit_hit.add(k)
            # folds that survive the repairs for five rounds, or whose number has not
            # gone down for two rounds of repairs: refinement does not help
            fold_history[k] = fold_history.get(k, 0) + 1 if (repair and fcount[k]) else 0
            if repair:
                trend = fold_trend.setdefault(k, [])
                trend.append(int(fcount[k]))
                stuck = len(trend) >= 3 and trend[-1] > 0 and trend[-1] >= min(trend[-3:-1])
            else:
                stuck = False
            if fold_history[k] >= 5 or stuck:
                limit_hit.add(k)
            # a third of the elements folded for three rounds, not halving: near-parabolic
            # data that refinement does not fix (it multiplies the folds); the face drops
            # out, so that it costs no repairs
            frac = fcount[k] / max(counts[k], 1)
            sh = fold_share.setdefault(k, [])
            sh.append(frac)
            if len(sh) >= 3 and min(sh[-3:]) >= 0.3 and sh[-1] >= 0.5 * sh[-3]:
                sel = tf == k
                dropped[k] = (
                    f"{int(fcount[k])} of {int(counts[k])} LN elements fold and refining does "
                    f"not remove the folds ({reports[candidates[k]].curvature.kind} "
                    "curvature: parabolic or near-parabolic points)")
                attempts[k] = (int(counts[k]), float(err[sel].max()))
        capped = np.isin(tf, list(limit_hit))
        over &= ~capped
        folded_open = folded & ~capped
        repair_rounds += int(repair)
        if not refine or rounds > max_rounds:
            break
        if not over.any():
            if not folded_open.any():
                break
            few = folded_open.sum() <= max(50, 0.05 * len(F))
            if not repair and (few or fold_rounds >= 6):
                repair = True  # few folds left, all else within tolerance: repair them
                continue
        if len(F) >= max_elements:
            limit_hit.update(keep_faces)
            break
        if time_limit is not None and time.perf_counter() - t_all > time_limit:
            timed_out = True
            break
        marks = np.nonzero(over | folded_open)[0]
        fold_rounds += int(folded_open.any())
        lv = _levels(np.where(folded, 2 * tol, err), tol)
        # stay within the element budget: worst elements first (~4^level new triangles each)
        order = marks[np.argsort(-err[marks])]
        growth = np.cumsum(4.0 ** lv[order])
        order = order[growth <= max(max_elements - len(F), 4 ** lv[order[0]])]
        t0 = time.perf_counter()
        cm.refine({int(t): int(lv[t]) for t in order})
        timings["refine"] += time.perf_counter() - t0
    if surface is not None and not repair and (surface.status >= 3).any():
        t0 = time.perf_counter()  # stopped by a limit with folds left: try the repairs
        mesh, surface = _build(V, F, N, True)
        timings["core"] += time.perf_counter() - t0
        items = _boundary_items(cm, surface, tf, uv)
        dev, cache = _measure_changed(surface, mfaces, tf, uv, ids, verify_level, cache, items)
    result.rounds = rounds
    result.attempt = (surface, tf if surface is not None else None,
                      uv if surface is not None else None)

    # ------------------------------------------------------------------ decide per face
    if surface is None:
        for k in active:
            r = reports[candidates[k]]
            why = dropped.get(k, "no LN surface could be built")
            r.status, r.reason = "kept", f"{why}{_curvature_hint(r)}"
        result.seconds = time.perf_counter() - t_all
        result.timings = timings
        return result.freeze()
    _threshold = PARABOLIC_DET
    det = _element_det(surface)
    keep_faces = [k for k in active if k not in dropped]
    final_faces = []
    for k in keep_faces:
        r = reports[candidates[k]]
        sel = tf == k
        _fill(r, dev, sel, surface, det)
        if (surface.status[sel] >= 3).any():
            r.status, r.reason = "kept", (
                f"{int((surface.status[sel] >= 3).sum())} LN element(s) stay folded at "
                f"{int(sel.sum())} elements")
        elif r.max_deviation > tol or (angle_tol is not None and r.max_normal_angle > angle_tol):
            lim = " (element limit reached)" if k in limit_hit else ""
            lim = " (time limit reached)" if timed_out and not lim else lim
            r.status, r.reason = "kept", (
                f"not within the tolerance: max deviation {r.max_deviation:.3g} > {tol:g} with "
                f"{r.elements} elements{lim}")
        elif r.min_det < _threshold:
            nb = int((det[sel] < _threshold).sum())
            r.status, r.reason = "kept", (
                f"within the tolerance, but {nb} element(s) have (nearly) linearly dependent "
                f"vertex normals (min |det| {r.min_det:.1e} < {_threshold:g}: parabolic "
                f"points, {r.curvature.kind} curvature), so the exact offset does not exist there")
        else:
            r.status = "converted"
            final_faces.append(k)
    for k, why in dropped.items():
        r = reports[candidates[k]]
        if k in attempts:
            r.status, r.reason = "kept", why
            r.elements, r.max_deviation = attempts[k]
        else:
            r.status, r.reason = "kept", f"cannot build LN elements: {why}{_curvature_hint(r)}"

    if final_faces and set(final_faces) != set(keep_faces):
        # rebuild without the faces that fall back (their shared vertices now take the
        # normals of the remaining faces only)
        V, F, N, ids, tf, uv = cm.assemble(final_faces)
        t0 = time.perf_counter()
        mesh, surface = _build(V, F, N)
        timings["core"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        items = _boundary_items(cm, surface, tf, uv)
        dev, _ = _measure_changed(surface, mfaces, tf, uv, ids, verify_level, None, items)
        timings["measure"] += time.perf_counter() - t0
        det = _element_det(surface)
        for k in final_faces:
            _fill(reports[candidates[k]], dev, tf == k, surface, det)
    if not final_faces:
        surface = mesh = None
    else:
        result.surface = surface
        result.mesh = mesh
        result.element_face = np.array([mfaces[k].index for k in tf])
        result.element_uv = uv
        result.deviation = dev
        result.g1_edges = sum(1 for e, g in cm.edge_g1.items()
                              if g and len(cm.edge_faces[e] & set(final_faces)) == 2)
        result.crease_edges = sum(1 for e, g in cm.edge_g1.items()
                                  if not g and len(cm.edge_faces[e] & set(final_faces)) == 2)
        shared = [cm.edge_angle[e] for e, g in cm.edge_g1.items()
                  if g and len(cm.edge_faces[e] & set(final_faces)) == 2]
        result.max_g1_input_angle = max(shared) if shared else 0.0
    result.notes = list(cm.notes)
    # time per face: its own kernel time plus a share of the shared stages by elements
    shared_time = timings["core"] + timings["refine"]
    tot = max(1, sum(r.elements for r in reports))
    for r, f in zip(reports, faces, strict=True):
        r.seconds = float(getattr(f, "seconds", 0.0)) + shared_time * r.elements / tot
    result.timings = timings
    result.seconds = time.perf_counter() - t_all
    report("done", 1.0)
    return result.freeze()


def _measure_changed(surface, faces, tf, uv, ids, level, cache, items=()):
    """Measure only the elements that changed since the last round (same mesh triangle and
    bit-identical Bézier patches: the construction is local, so most are unchanged)."""
    from .measure import Deviation

    T = surface.n_elements
    P = surface.patches.reshape(T, -1)
    todo = np.arange(T)
    old = None
    if cache is not None:
        pos = {int(t): i for i, t in enumerate(cache["ids"].tolist())}
        j = np.array([pos.get(int(t), -1) for t in ids.tolist()])
        has = j >= 0
        same = np.zeros(T, bool)
        same[has] = (cache["patches"][j[has]] == P[has]).all(axis=1)
        todo = np.nonzero(~same)[0]
        old = (j, same)
    dev = measure(surface, faces, tf, uv, level=level, elements=todo)
    if old is not None:
        j, same = old
        for name in ("ln_to_face", "face_to_ln", "normal_angle"):
            getattr(dev, name)[same] = cache[name][j[same]]
    new_cache = {"ids": ids.copy(), "patches": P.copy(), "ln_to_face": dev.ln_to_face.copy(),
                 "face_to_ln": dev.face_to_ln.copy(), "normal_angle": dev.normal_angle.copy()}
    from .measure import boundary_deviation

    bd, b_ang = boundary_deviation(surface, faces, list(items), with_angle=True)
    return Deviation(dev.ln_to_face, dev.face_to_ln, np.maximum(dev.normal_angle, b_ang),
                     dev.samples_per_element, bd), new_cache


def _boundary_items(cm, surface, tf, uv):
    """LN border edges (one element: free face edges and creases) with the face border
    curve they follow and its parameters at their two vertices."""
    from ..mesh import edge_face_table

    ef = edge_face_table(surface.face_edges, len(surface.edges))
    border = np.nonzero((ef >= 0).sum(axis=1) == 1)[0]
    items = []
    for e in border.tolist():
        el = int(ef[e].max())
        k = int(tf[el])
        ga, gb = (int(v) for v in surface.edges[e])
        common = cm.common_edge(ga, gb)
        if common is None:
            continue
        edge, ta, tb = common
        cs = cm.curves.get((k, edge), [])
        if not cs:
            continue
        curve = cs[0]
        if len(cs) > 1:  # a seam used as a border: the pcurve nearest to the element
            c0 = uv[el].mean(axis=0)
            curve = min(cs, key=lambda c: float(np.sum((c.uv(np.array([ta]))[0] - c0) ** 2)))
        items.append((el, e, k, curve, ta, tb))
    return items


def _curvature_hint(r) -> str:
    """Why a face whose elements cannot be built is probably out of reach: its curvature."""
    c = r.curvature
    if c is None or c.kind not in ("mixed", "partly parabolic"):
        return ""
    return (f"; the face has {c.kind} curvature ({c.describe()}): LN elements cannot cross "
            "its parabolic curves")


def _flattest_face(V, F, N, tf) -> int:
    from ..mesh import mesh_edges

    edges, face_edges, _, _ = mesh_edges(F)
    sin = np.linalg.norm(np.cross(N[edges[:, 0]], N[edges[:, 1]]), axis=1)
    e = int(np.argmin(sin))
    t = int(np.nonzero((face_edges == e).any(axis=1))[0][0])
    return int(tf[t])


def _element_det(surface):
    """Per element, the smallest |det| of its sub-patches' unit vertex normals."""
    return sub_patch_normal_dets(surface).reshape(surface.n_elements, 3).min(axis=1)


def _fill(r, dev, sel, surface, det):
    r.elements = int(sel.sum())
    if not r.elements:
        return
    r.ln_to_face = float(dev.ln_to_face[sel].max())
    r.face_to_ln = float(dev.face_to_ln[sel].max())
    r.boundary = float(dev.boundary[sel].max()) if dev.boundary is not None else 0.0
    r.max_deviation = max(r.ln_to_face, r.face_to_ln, r.boundary)
    r.max_normal_angle = float(dev.normal_angle[sel].max())
    r.min_det = float(det[sel].min())
    r.folded = int((surface.status[sel] >= 3).sum())
    r.repaired = int(((surface.status[sel] == 1) | (surface.status[sel] == 2)).sum())
    r.samples_per_element = dev.samples_per_element
