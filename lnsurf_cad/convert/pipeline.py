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
from dataclasses import dataclass

import numpy as np

from ..errors import ConstructionError, InputError
from ..ln.offset import PARABOLIC_DET, sub_patch_normal_dets
from .curvature import PARABOLIC_EPS, classify
from .measure import border_items, measure_changed
from .mesh_checks import flattest_face, mesh_problems
from .meshing import ConversionMesh
from .result import ConversionResult, ConversionResultDraft, FaceReportDraft
from .spacing import initial_spacing, levels, spacing_for_count

#: Surface kinds that OCCT offsets exactly (into a surface of the same kind).
ANALYTIC = ("plane", "cylinder", "cone", "sphere", "torus")
def _build(V, F, N, repair=True):
    from .. import interpolate
    from ..mesh import Mesh, validate_mesh

    mesh = validate_mesh(Mesh.from_arrays(V, F, N))
    return mesh, interpolate(mesh, allow_folds=True, repair=repair, fallback=False)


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
    opt = _Options(tol, angle_tol, g1_angle, max_elements, max_face_elements, max_rounds,
                   target_elements, refine, divisions, keep_analytic, parabolic_eps,
                   verify_level, time_limit)
    run = _Run(opt, list(source.faces), progress)
    if not run.faces:
        raise InputError("no faces to convert")
    run.result = ConversionResultDraft(tol=tol, faces=run.reports, source=source, history=[])
    _classify(run)
    if run.candidates:
        _sample(run)
        while run.rounds <= opt.max_rounds and _refinement_round(run):
            pass
        _repair_last(run)
        if run.surface is not None:
            _decide_faces(run)
            _rebuild_converted(run)
    return _finish(run)


# ---------------------------------------------------------------------------- state


@dataclass(frozen=True)
class _Options:
    """The options of :func:`convert` (see there)."""

    tol: float
    angle_tol: float | None
    g1_angle: float
    max_elements: int
    max_face_elements: int
    max_rounds: int
    target_elements: int | None
    refine: bool
    divisions: float
    keep_analytic: bool
    parabolic_eps: float
    verify_level: int
    time_limit: float | None


class _Run:
    """State of one conversion; the stages below read and edit it.

    Faces are numbered twice: ``faces`` / ``reports`` are all input faces, ``mfaces`` the
    candidates in the conversion mesh (``k``, the mesh's face number; ``candidates[k]``
    is its report)."""

    def __init__(self, opt: _Options, faces: list, progress):
        self.opt = opt
        self.faces = faces
        self.report = (lambda s, f: progress(s, f)) if progress else (lambda s, f: None)
        self.t_all = time.perf_counter()
        self.timings = {"classify": 0.0, "sampling": 0.0, "core": 0.0, "measure": 0.0,
                        "refine": 0.0}
        self.result = None
        self.reports: list = []
        self.candidates: list[int] = []
        self.mfaces: list = []
        self.cm: ConversionMesh | None = None
        self.active: list[int] = []  # mesh faces that could be sampled
        self.dropped: dict[int, str] = {}  # mesh face -> why it left the conversion
        self.attempts: dict[int, tuple] = {}  # dropped face -> (elements, deviation)
        self.limit_hit: set[int] = set()  # faces not refined further
        self.fold_history: dict[int, int] = {}
        self.fold_trend: dict[int, list[int]] = {}
        self.fold_share: dict[int, list] = {}
        self.repair = False  # the fold repairs are costly: first let refinement work
        self.fold_rounds = self.problem_rounds = self.rounds = 0
        self.timed_out = False
        self.last_build_seconds = 0.0
        self.final_faces: list[int] = []  # mesh faces converted (:func:`_decide_faces`)
        self.surface = self.mesh = self.dev = self.cache = None
        self.arrays = None  # (V, F, N, ids, tf, uv) of the last assembled mesh

    def elapsed(self) -> float:
        return time.perf_counter() - self.t_all

    def out_of_time(self, ahead: float = 0.0) -> bool:
        """The time limit is reached, or would be by work expected to take ``ahead`` s."""
        lim = self.opt.time_limit
        return lim is not None and self.elapsed() + ahead > lim

    def keep_faces(self) -> list[int]:
        return [k for k in self.active if k not in self.dropped]


# ---------------------------------------------------------------------------- stages


def _classify(run: _Run) -> None:
    """1. Classify every face; parabolic (and optionally analytic) ones are kept."""
    t0 = time.perf_counter()
    opt = run.opt
    for f in run.faces:
        info = classify(f, eps=opt.parabolic_eps)
        rep = FaceReportDraft(index=f.index, name=f.name, kind=f.kind, curvature=info)
        if info.kind == "parabolic":
            rep.status, rep.reason = "kept", (
                f"parabolic everywhere ({info.describe()}; planar, cylindrical, ruled or "
                "developable): an LN patch with a parabolic point is parabolic everywhere and "
                "has no exact offset (Jüttler–Sampoli, Section 4.3, Remark 1)")
        elif opt.keep_analytic and f.kind in ANALYTIC:
            rep.status, rep.reason = "kept", f"analytic {f.kind}: kept (its offset is exact)"
        elif f.kind in ANALYTIC and info.kind in ("mixed", "partly parabolic"):
            rep.status, rep.reason = "kept", (
                f"analytic {f.kind} with parabolic points ({info.kind}: {info.describe()}): "
                "kept, since its offset is an exact analytic surface already")
        else:
            run.candidates.append(len(run.reports))
        run.reports.append(rep)
    run.timings["classify"] = time.perf_counter() - t0
    run.report("classify", 0.05)


def _sample(run: _Run) -> None:
    """2. The conversion mesh of the candidate faces, at the starting spacing."""
    t0 = time.perf_counter()
    opt = run.opt
    run.mfaces = [run.faces[i] for i in run.candidates]
    cm = run.cm = ConversionMesh(run.mfaces, opt.g1_angle)
    if opt.target_elements:
        hs = spacing_for_count(cm.metrics, run.mfaces, opt.target_elements)
    else:
        hs = [initial_spacing(f, cm.metrics[k], run.reports[run.candidates[k]].curvature,
                               opt.tol, opt.divisions) for k, f in enumerate(run.mfaces)]
    cm.plan_edges(hs)
    for k, _f in enumerate(run.mfaces):
        try:
            cm.init_face(k, hs[k])
            run.active.append(k)
        except InputError as exc:
            rep = run.reports[run.candidates[k]]
            rep.status, rep.reason = "kept", f"cannot sample it: {exc}"
    run.timings["sampling"] = time.perf_counter() - t0
    run.report("sampling", 0.15)


def _refinement_round(run: _Run) -> bool:
    """3–4. One round: triangulate, build, measure, refine.  False when done."""
    t_round = time.perf_counter()
    state = _triangulate(run)
    if state != "ok":
        return state == "again"
    if run.rounds and run.out_of_time():
        run.timed_out = True
        return False
    run.rounds += 1
    if not _build_round(run):
        return True  # a face was dropped: triangulate again without it
    over, folded, folded_open = _measure_round(run)
    return _next_refinement(run, over, folded, folded_open, t_round)


def _triangulate(run: _Run) -> str:
    """The union mesh of the faces still in ("ok"); "again" after refining or dropping
    faces the mesh check refused, "stop" when no face is left."""
    t0 = time.perf_counter()
    cm, opt = run.cm, run.opt
    keep = run.keep_faces()
    if not keep:
        return "stop"
    for k in list(keep):
        try:
            cm.triangulate([k])
        except InputError as exc:
            run.dropped[k] = str(exc)
    keep = run.keep_faces()
    if not keep:
        return "stop"
    cm.triangulate(keep)
    run.arrays = cm.assemble(keep)
    V, F, N, _ids, tf, _uv = run.arrays
    run.timings["sampling"] += time.perf_counter() - t0
    bad, why = mesh_problems(V, F, N)
    if not bad.any():
        return "ok"
    # flat or too coarse data: refine there (a few times, and not past the time limit:
    # each of these rounds triangulates the grown mesh again), else drop those faces
    run.problem_rounds += 1
    ahead = 2.0 * (time.perf_counter() - t0)
    if (opt.refine and run.problem_rounds <= 3 and len(F) < opt.max_elements
            and not run.out_of_time(ahead)):
        cm.refine({int(t): 1 for t in np.nonzero(bad)[0]})
    else:
        for t in np.nonzero(bad)[0]:
            run.dropped.setdefault(int(tf[t]), why[int(t)])
    return "again"


def _build_round(run: _Run) -> bool:
    """3. The LN surface of the current mesh; False (and the face with the flattest edge
    dropped) where a linear system is degenerate."""
    V, F, N, _ids, tf, _uv = run.arrays
    t0 = time.perf_counter()
    try:
        run.mesh, run.surface = _build(V, F, N, run.repair)
    except (np.linalg.LinAlgError, ConstructionError, InputError) as exc:
        k = flattest_face(V, F, N, tf)
        run.dropped[k] = f"the LN construction failed ({type(exc).__name__}: {exc})"
        run.surface = None
        return False
    finally:
        run.last_build_seconds = time.perf_counter() - t0
        run.timings["core"] += run.last_build_seconds
    return True


def _measure_round(run: _Run):
    """4. Deviation of the changed elements; the faces' limits and fold counts updated.
    Returns (over the tolerance, folded, folded and not capped) per element."""
    opt, surface = run.opt, run.surface
    _V, F, _N, ids, tf, uv = run.arrays
    t0 = time.perf_counter()
    items = border_items(run.cm, surface, tf, uv)
    run.dev, run.cache = measure_changed(surface, run.mfaces, tf, uv, ids, opt.verify_level,
                                          run.cache, items)
    run.timings["measure"] += time.perf_counter() - t0
    run.report("refine", min(0.9, 0.2 + 0.07 * run.rounds))
    err = run.dev.distance
    folded = surface.status >= 3
    run.result.history.append((len(F), float(err.max()), int(folded.sum()),
                               int((surface.status > 0).sum()), run.repair))
    over = (err > opt.tol) & ~folded
    if opt.angle_tol is not None:
        over |= (run.dev.normal_angle > opt.angle_tol) & ~folded
    _update_face_limits(run, folded)
    capped = np.isin(tf, list(run.limit_hit))
    return over & ~capped, folded, folded & ~capped


def _update_face_limits(run: _Run, folded: np.ndarray) -> None:
    """Faces at their element limit, or whose folds refinement does not remove, stop
    being refined; near-parabolic faces whose elements keep folding drop out."""
    tf = run.arrays[4]
    err = run.dev.distance
    n = len(run.mfaces)
    counts = np.bincount(tf, minlength=n)
    fcount = np.bincount(tf[folded], minlength=n)
    for k in run.keep_faces():
        if counts[k] >= run.opt.max_face_elements:
            run.limit_hit.add(k)
        # folds that survive the repairs for five rounds, or whose number has not
        # gone down for two rounds of repairs: refinement does not help
        run.fold_history[k] = run.fold_history.get(k, 0) + 1 if (run.repair and fcount[k]) else 0
        stuck = False
        if run.repair:
            trend = run.fold_trend.setdefault(k, [])
            trend.append(int(fcount[k]))
            stuck = len(trend) >= 3 and trend[-1] > 0 and trend[-1] >= min(trend[-3:-1])
        if run.fold_history[k] >= 5 or stuck:
            run.limit_hit.add(k)
        # a third of the elements folded for three rounds, not halving: near-parabolic
        # data that refinement does not fix (it multiplies the folds); the face drops
        # out, so that it costs no repairs
        sh = run.fold_share.setdefault(k, [])
        sh.append(fcount[k] / max(counts[k], 1))
        if len(sh) >= 3 and min(sh[-3:]) >= 0.3 and sh[-1] >= 0.5 * sh[-3]:
            run.dropped[k] = (
                f"{int(fcount[k])} of {int(counts[k])} LN elements fold and refining does "
                f"not remove the folds ({run.reports[run.candidates[k]].curvature.kind} "
                "curvature: parabolic or near-parabolic points)")
            run.attempts[k] = (int(counts[k]), float(err[tf == k].max()))


def _next_refinement(run: _Run, over, folded, folded_open, t_round: float) -> bool:
    """4. Refine the elements over the tolerance and the folded ones; False when done
    (all within, a limit reached, or the time limit reached or expected to be reached
    during the next round)."""
    opt = run.opt
    F = run.arrays[1]
    err = run.dev.distance
    if not opt.refine or run.rounds > opt.max_rounds:
        return False
    if not over.any():
        if not folded_open.any():
            return False
        few = folded_open.sum() <= max(50, 0.05 * len(F))
        if not run.repair and (few or run.fold_rounds >= 6):
            run.repair = True  # few folds left, all else within tolerance: repair them
            return True
    if len(F) >= opt.max_elements:
        run.limit_hit.update(run.keep_faces())
        return False
    marks = np.nonzero(over | folded_open)[0]
    lv = levels(np.where(folded, 2 * opt.tol, err), opt.tol)
    # stay within the element budget: worst elements first (~4^level new triangles each)
    order = marks[np.argsort(-err[marks])]
    growth = np.cumsum(4.0 ** lv[order])
    order = order[growth <= max(opt.max_elements - len(F), 4 ** lv[order[0]])]
    # the next round costs about this round's time, times the growth of the mesh: stop
    # now rather than overrun the time limit by a round (a round at 50,000 elements
    # takes minutes)
    n_next = len(F) + float(np.sum(4.0 ** lv[order] - 1))
    ahead = (time.perf_counter() - t_round) * n_next / max(len(F), 1)
    if run.out_of_time(ahead):
        run.timed_out = True
        return False
    run.fold_rounds += int(folded_open.any())
    t0 = time.perf_counter()
    run.cm.refine({int(t): int(lv[t]) for t in order})
    run.timings["refine"] += time.perf_counter() - t0
    return True


def _repair_last(run: _Run) -> None:
    """Stopped by a limit with folds left and the repairs not yet on: try them once."""
    surface = run.surface
    run.result.rounds = run.rounds
    wanted = surface is not None and not run.repair and (surface.status >= 3).any()
    # not past the time limit: the repairs cost a few builds (the normal-length search
    # ran 10+ minutes at 50,000 elements of ec_turbine-A)
    if wanted and (run.timed_out or run.out_of_time(4 * run.last_build_seconds)):
        run.timed_out = True
        wanted = False
    if wanted:
        V, F, N, ids, tf, uv = run.arrays
        t0 = time.perf_counter()
        run.mesh, run.surface = _build(V, F, N, True)
        run.timings["core"] += time.perf_counter() - t0
        items = border_items(run.cm, run.surface, tf, uv)
        run.dev, run.cache = measure_changed(run.surface, run.mfaces, tf, uv, ids,
                                              run.opt.verify_level, run.cache, items)
    arrays = run.arrays if run.surface is not None else None
    run.result.attempt = (run.surface, arrays[4] if arrays else None,
                          arrays[5] if arrays else None)


def _decide_faces(run: _Run) -> None:
    """5. Converted: regular, within the tolerance, independent vertex normals; else kept
    with the reason."""
    opt, surface, dev = run.opt, run.surface, run.dev
    tf = run.arrays[4]
    det = _element_det(surface)
    for k in run.keep_faces():
        r = run.reports[run.candidates[k]]
        sel = tf == k
        _fill(r, dev, sel, surface, det)
        if (surface.status[sel] >= 3).any():
            r.status, r.reason = "kept", (
                f"{int((surface.status[sel] >= 3).sum())} LN element(s) stay folded at "
                f"{int(sel.sum())} elements" + (" (time limit reached)" if run.timed_out
                                                else ""))
        elif r.max_deviation > opt.tol or (opt.angle_tol is not None
                                           and r.max_normal_angle > opt.angle_tol):
            lim = " (element limit reached)" if k in run.limit_hit else ""
            lim = " (time limit reached)" if run.timed_out and not lim else lim
            r.status, r.reason = "kept", (
                f"not within the tolerance: max deviation {r.max_deviation:.3g} > "
                f"{opt.tol:g} with {r.elements} elements{lim}")
        elif r.min_det < PARABOLIC_DET:
            nb = int((det[sel] < PARABOLIC_DET).sum())
            r.status, r.reason = "kept", (
                f"within the tolerance, but {nb} element(s) have (nearly) linearly dependent "
                f"vertex normals (min |det| {r.min_det:.1e} < {PARABOLIC_DET:g}: parabolic "
                f"points, {r.curvature.kind} curvature), so the exact offset does not exist "
                "there")
        else:
            r.status = "converted"
            run.final_faces.append(k)


def _rebuild_converted(run: _Run) -> None:
    """The LN surface of the converted faces alone (their shared vertices now take the
    normals of the remaining faces only), with its figures in the result."""
    cm, result, final = run.cm, run.result, run.final_faces
    if final and set(final) != set(run.keep_faces()):
        run.arrays = cm.assemble(final)
        V, F, N, ids, tf, uv = run.arrays
        t0 = time.perf_counter()
        run.mesh, run.surface = _build(V, F, N)
        run.timings["core"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        items = border_items(cm, run.surface, tf, uv)
        run.dev, _ = measure_changed(run.surface, run.mfaces, tf, uv, ids,
                                      run.opt.verify_level, None, items)
        run.timings["measure"] += time.perf_counter() - t0
        det = _element_det(run.surface)
        for k in final:
            _fill(run.reports[run.candidates[k]], run.dev, tf == k, run.surface, det)
    if not final:
        return
    tf, uv = run.arrays[4], run.arrays[5]
    result.surface = run.surface
    result.mesh = run.mesh
    result.element_face = np.array([run.mfaces[k].index for k in tf])
    result.element_uv = uv
    result.deviation = run.dev
    finals = set(final)
    shared = [(e, g) for e, g in cm.edge_g1.items() if len(cm.edge_faces[e] & finals) == 2]
    result.g1_edges = sum(1 for _e, g in shared if g)
    result.crease_edges = sum(1 for _e, g in shared if not g)
    angles = [cm.edge_angle[e] for e, g in shared if g]
    result.max_g1_input_angle = max(angles) if angles else 0.0


def _finish(run: _Run) -> ConversionResult:
    """Reasons for the faces that left the conversion, times, the frozen result."""
    result = run.result
    if run.candidates and run.surface is None:  # no LN surface at all
        for k in run.active:
            r = run.reports[run.candidates[k]]
            why = run.dropped.get(k, "no LN surface could be built")
            r.status, r.reason = "kept", f"{why}{_curvature_hint(r)}"
    else:
        for k, why in run.dropped.items():
            r = run.reports[run.candidates[k]]
            if k in run.attempts:
                r.status, r.reason = "kept", why
                r.elements, r.max_deviation = run.attempts[k]
            else:
                r.status, r.reason = "kept", (f"cannot build LN elements: {why}"
                                              f"{_curvature_hint(r)}")
    if run.cm is not None:
        result.notes = list(run.cm.notes)
        # time per face: its own kernel time plus a share of the shared stages by elements
        shared_time = run.timings["core"] + run.timings["refine"]
        tot = max(1, sum(r.elements for r in run.reports))
        for r, f in zip(run.reports, run.faces, strict=True):
            r.seconds = float(getattr(f, "seconds", 0.0)) + shared_time * r.elements / tot
    result.timings = run.timings
    result.seconds = run.elapsed()
    if run.candidates:
        run.report("done", 1.0)
    return result.freeze()


def _curvature_hint(r) -> str:
    """Why a face whose elements cannot be built is probably out of reach: its curvature."""
    c = r.curvature
    if c is None or c.kind not in ("mixed", "partly parabolic"):
        return ""
    return (f"; the face has {c.kind} curvature ({c.describe()}): LN elements cannot cross "
            "its parabolic curves")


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
