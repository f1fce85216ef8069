"""Dense scans within a tolerance: an LN surface on far fewer vertices than the scan.

:func:`convert_mesh` chooses its own vertices, as ``convert`` does for CAD faces:

1. clean the scan (:func:`lnsurf_cad.clean_mesh`: duplicates, seams, non-manifold
   sheets, orientation, normals estimated where missing, creases);
2. a smooth reference for positions and normals (:mod:`.reference`, MLS quadrics over
   12 scan vertices for positions and 48 for normals, robust to scan noise), and the
   scan's own faceting (:mod:`.facets`);
3. decimate the scan to a target number of triangles (quadric error metrics,
   ``fast_simplification``), cut along its crease chains if it has any (:mod:`.features`:
   the crease vertices are kept), and move the other vertices onto the reference, with
   its normals;
4. give each side of a crease its own normals, flatten planar parts into exact plane
   faces (:mod:`.features`), and build the LN surface (:func:`lnsurf_cad.interpolate`:
   creases, fallback elements, certified regularity);
5. measure the deviation both ways against the **input mesh** (:mod:`.distance`): every
   scan vertex to the LN surface (a fine tessellation plus its measured chordal
   error, an upper bound) and LN samples to the scan's triangles;
6. where the deviation exceeds the tolerance, bisect the longest edge of those
   triangles (:mod:`.refine`, conforming; crease edges at a crease vertex of the scan),
   move the new points onto the reference, and repeat.  A step that makes elements fold
   is redone without its splits near the folds, which are never tried again.

Each stage is a function over the small :class:`_Run` state.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial import cKDTree

from ..errors import ConstructionError, InputError
from ..ln.surface import BAD_STATUS
from ..mesh.normals import angle_weighted_normals
from ..preview.scene import triangle_grid
from .distance import TriangleSet, closest_on_triangles
from .facets import CurvedScan
from .features import (
    ScanCreases,
    crease_midpoints,
    cut_along_creases,
    flatten_planes,
    mean_vertex_normals,
    merge_copies,
    side_corner_normals,
)
from .reference import SmoothReference
from .refine import bisect_longest_edges

#: barycentric levels of the LN samples (per sub-patch) for the deviation
SAMPLE_LEVEL = 8
#: the first target: input triangles / FIRST_REDUCTION (at least MIN_TRIANGLES); local
#: refinement takes it from there
FIRST_REDUCTION = 100
MIN_TRIANGLES = 100
#: elements are refined until their sampled deviation is within SAFETY × tol: between
#: the samples the distance to the scan was measured up to 3 % higher (tests/test_scan.py)
SAFETY = 0.9
#: scan vertices of the fits that give the reference normals (positions: 12)
NORMAL_NEIGHBOURS = 48
#: rounds with folded elements (refined around them) before giving up
FOLD_ROUNDS = 4
#: regular rounds in a row that do not bring the worst deviation down by 1 % end it
STALE_ROUNDS = 3
#: when no round of a decimation is regular, decimate to twice the triangles and start
#: again, this many times at most (bunny.ply: 162 and 648 triangles fold in every round,
#: 1,296 give a regular surface in the second)
RESTARTS = 4
#: ... after this many folded rounds before a regular one (FOLD_ROUNDS when it is the last)
FOLD_ROUNDS_FIRST = 2


@dataclass(frozen=True)
class Round:
    """One refinement round: target and result (deviations absolute, nan: no surface)."""

    target: int
    triangles: int
    elements: int
    to_surface: float
    to_scan: float
    seconds: float
    failure: str = ""
    not_regular: int = 0


@dataclass(frozen=True)
class ScanConversion:
    """The result of :func:`convert_mesh`.

    Attributes:
        surface: the LN surface (:class:`lnsurf_cad.ln.surface.LNSurface`).
        mesh: the mesh it interpolates (decimated scan on the reference, with normals).
        input_vertices, input_triangles: of the cleaned scan.
        tol: the tolerance (absolute).
        to_surface: max distance from a scan vertex to the surface (upper bound).
        to_scan: max distance from a surface sample to the scan's triangles (a sampled
            maximum: elements are refined to SAFETY × tol for what lies between).
        rounds: every round, the last one the result.
        seconds: total time.
        notes: cleaning of the scan.
        faceting: the largest distance between a scan triangle and the cubic PN triangle
            through its vertices and normals (:mod:`.facets`): the scan's own resolution.
            A smooth surface through the scan's vertices stands about this far off its
            flat triangles, so a smaller ``tol`` cannot be met there.
        undone_splits: refinement splits undone because they made elements fold.
    """

    surface: object
    mesh: object
    input_vertices: int
    input_triangles: int
    tol: float
    to_surface: float
    to_scan: float
    rounds: tuple[Round, ...]
    seconds: float
    notes: tuple[str, ...] = ()
    faceting: float = 0.0
    undone_splits: int = 0

    @property
    def within_tolerance(self) -> bool:
        return max(self.to_surface, self.to_scan) <= self.tol

    @property
    def reduction(self) -> float:
        """Input triangles per output element."""
        return self.input_triangles / max(self.surface.n_elements, 1)


@dataclass
class _Run:
    """State of one conversion: the cleaned scan, its reference and triangles."""

    scan: object
    reference: SmoothReference
    triangles: TriangleSet
    tol: float
    size: float
    rounds: list = field(default_factory=list)
    best: tuple | None = None  # (surface, cleaned mesh, Deviation) of the closest round
    faceting: float = 0.0  # largest PN sagitta of the scan's triangles
    creases: ScanCreases | None = None
    crease_moved: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    placed: dict = field(default_factory=dict)  # id(surface) -> its vertices for refining
    frozen: np.ndarray | None = None  # raw midpoints whose split made elements fold
    undone: int = 0  # splits undone
    attempt: int = 0  # first round of the current decimation
    can_restart: bool = False  # a finer decimation may follow this one


def convert_mesh(mesh, tol: float, *, start: int | None = None, max_rounds: int = 12,
                 max_triangles: int | None = None, time_limit: float | None = None,
                 progress=None) -> ScanConversion:
    """LN surface within ``tol`` of a scanned mesh, through vertices it chooses itself.

    Args:
        mesh: a :class:`lnsurf_cad.Mesh` (a scan: normals optional).
        tol: largest deviation, absolute, measured both ways against the input mesh.
        start: triangles of the first decimation (default: input / 100, at least 100).
        max_rounds: rounds (build, measure, refine) at most.
        max_triangles: stop refining at this many triangles (default: the input's).
        time_limit: seconds after which no new round is started.
        progress: optional callable(stage: str, fraction: float).

    Returns:
        :class:`ScanConversion` (check ``within_tolerance``: the last round's deviation
        is measured and reported either way).

    Raises:
        InputError: an unusable mesh or tolerance; ConstructionError: no round gave a
        regular surface.
    """
    t0 = time.perf_counter()
    report = progress or (lambda s, f: None)
    if not np.isfinite(tol) or tol <= 0:
        raise InputError(f"--tol must be a positive distance, not {tol!r}")
    report("scan reference", 0.0)
    run = _start(mesh, tol)
    n_in = len(run.scan.faces)
    cap = int(min(max_triangles or n_in, n_in))
    target = int(min(cap, max(start or n_in // FIRST_REDUCTION, MIN_TRIANGLES)))
    notes = list(run.scan.notes)
    for k in range(RESTARTS + 1):
        run.can_restart = k < RESTARTS and 4 * target <= cap
        _rounds(run, target, cap, max_rounds, t0, time_limit, report)
        timed_out = time_limit is not None and time.perf_counter() - t0 > time_limit
        if run.best is not None or timed_out or not run.can_restart:
            break
        notes.append(f"no regular surface from {target} triangles (the decimation is too "
                     f"coarse for the scan's thin parts): started again from {2 * target}")
        target *= 2
    if run.best is None:
        raise ConstructionError(f"{_src(mesh)}no regular LN surface in {len(run.rounds)} "
                                f"round(s): {run.rounds[-1].failure}")
    surface, dmesh, dev = run.best
    report("done", 1.0)
    return ScanConversion(surface=surface, mesh=dmesh, input_vertices=len(run.scan.vertices),
                          input_triangles=n_in, tol=float(tol), to_surface=dev.to_surface,
                          to_scan=dev.to_scan, rounds=tuple(run.rounds),
                          seconds=time.perf_counter() - t0, notes=tuple(notes),
                          faceting=run.faceting, undone_splits=run.undone)


def _rounds(run: _Run, target: int, cap: int, max_rounds: int, t0: float, time_limit,
            report) -> None:
    """Stages 3-6 from one decimation: rounds of build, measure, refine (``run.rounds``,
    ``run.best``)."""
    run.attempt = len(run.rounds)
    run.frozen = None
    V, F = _decimate(run.scan, run.creases, target)
    X0, N0 = _place(run, V, angle_weighted_normals(V, F))
    mesh_k = (X0, F, N0, None)  # points, faces, normals, the step that made them
    for k in range(max_rounds):
        report(f"round {k + 1}: {len(mesh_k[1])} triangles",
               min(0.9, 0.1 + 0.8 * k / max_rounds))
        r, marked, surface = _round(run, *mesh_k[:3])
        run.rounds.append(r)
        if time_limit is not None and time.perf_counter() - t0 > time_limit:
            break
        mesh_k = _next_mesh(run, r, marked, surface, mesh_k[3], cap)
        if mesh_k is None:
            break


def _src(mesh) -> str:
    s = getattr(mesh, "source", "") or ""
    return f"{s}: " if s else ""


def _start(mesh, tol: float) -> _Run:
    """Stages 1-2: cleaned scan, reference, triangles for the distances."""
    from .. import clean_mesh

    # normal_tol 0: no normals chosen for the scan's own edge curves (the reference gives
    # the normals; fitting them for every scan vertex is the slow part of the cleaning)
    scan = clean_mesh(mesh, normal_tol=0.0)
    V, F = np.asarray(scan.vertices, float), np.asarray(scan.faces, np.int64)
    if len(F) < 4:
        raise InputError(f"{_src(mesh)}a scan needs at least 4 triangles, not {len(F)}")
    normals = mean_vertex_normals(scan)
    ref = SmoothReference.from_mesh(V, F, normals)
    size = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
    triangles = TriangleSet.of(V, F)
    corner = (np.asarray(scan.corner_normals, float) if scan.corner_normals is not None
              else normals[F])
    return _Run(scan=scan, reference=ref, triangles=triangles, tol=float(tol), size=size,
                faceting=float(CurvedScan(triangles, corner).faceting().max()),
                creases=ScanCreases.of(scan))


def _round(run: _Run, X, F, N):
    """Stages 4-5 on one mesh: build, measure.  Returns (round, elements to refine, the
    surface): the folded elements, else those beyond the tolerance; the surface's own
    vertices and faces (it may have inserted vertices) are the next round's mesh."""
    from .. import clean_mesh, interpolate
    from ..mesh import Mesh

    t = time.perf_counter()
    # each side of the scan's creases its own normals; planes made planar (features.py)
    crease = _is_crease(run, X)
    CN = side_corner_normals(run.reference, X, F, N, crease, NORMAL_NEIGHBOURS)
    X0 = np.asarray(X, float)
    X, CN = flatten_planes(X0, F, CN, run.tol, crease)
    moved = crease & np.any(X != X0, axis=1)  # crease vertices moved onto a plane
    if moved.any():
        run.crease_moved = np.concatenate([run.crease_moved, X[moved]])
    mesh = replace(Mesh.from_arrays(X, F, N, source=getattr(run.scan, "source", "")),
                   corner_normals=CN)
    dmesh = clean_mesh(mesh)
    surface = interpolate(dmesh, allow_folds=True, edge_splits=False)  # (on the scan)
    run.placed[id(surface)] = _inserted_on_reference(run, surface, X)
    bad = np.flatnonzero(np.isin(surface.status, BAD_STATUS))
    if len(bad):  # the folded elements and their neighbours
        near_bad = np.flatnonzero(np.isin(surface.faces, surface.faces[bad]).any(axis=1))
        return (Round(len(F), surface.n_elements, surface.n_elements, np.nan, np.nan,
                      time.perf_counter() - t,
                      failure=f"{len(bad)} of {surface.n_elements} elements not regular",
                      not_regular=len(bad)), near_bad, surface)
    dev = deviation(surface, run.scan, run.triangles)
    if run.best is None or dev.worst < run.best[2].worst:
        run.best = (surface, dmesh, dev)
    marked = np.flatnonzero(dev.per_element > SAFETY * run.tol)
    return (Round(len(F), len(surface.faces), surface.n_elements, dev.to_surface,
                  dev.to_scan, time.perf_counter() - t), marked, surface)


def _next_mesh(run: _Run, r: Round, marked, surface, step, cap: int):
    """The next round's mesh (points, faces, normals, step), or None to stop.

    Regular round: bisect the elements beyond the tolerance.  Folded round after a regular
    one: undo the splits of the last step near the folds and redo the others (refining
    around a fold does not cure it: measured on the bunnies), FOLD_ROUNDS times in a row
    at most.  Folded before any regular
    round: refine around the folds, FOLD_ROUNDS times at most.  Stop when nothing is
    marked, at ``cap`` triangles, or after STALE_ROUNDS regular rounds without a closer
    surface."""
    rounds = run.rounds[run.attempt:]  # (of this decimation)
    if r.not_regular:
        in_a_row = next((i for i, q in enumerate(reversed(rounds)) if not q.not_regular),
                        len(rounds))
        if step is not None and in_a_row < FOLD_ROUNDS:
            bad = np.flatnonzero(np.isin(surface.status, BAD_STATUS))
            return _undo_folding_splits(run, surface, bad, step)
        give_up = FOLD_ROUNDS_FIRST if run.can_restart else FOLD_ROUNDS
        if step is not None or sum(1 for q in rounds if q.not_regular) >= give_up:
            return None
        nxt = _refine(run, surface, marked)
        return None if nxt is None else nxt[:3] + (None,)  # nothing regular to go back to
    regular = [q for q in rounds if not q.not_regular]
    worst = [max(q.to_surface, q.to_scan) for q in regular]
    recent, before = worst[-STALE_ROUNDS:], worst[:-STALE_ROUNDS]
    if before and min(recent) >= 0.99 * min(before):
        return None
    if not len(marked) or len(surface.faces) >= cap:
        return None
    return _refine(run, surface, marked)


@dataclass(frozen=True)
class _Step:
    """One refinement step: the regular surface it started from, the triangles marked on
    it and the raw midpoints it inserted (their ids follow the surface's vertices)."""

    surface: object
    marked: np.ndarray
    midpoints: np.ndarray


def _refine(run: _Run, surface, marked):
    """Bisect the longest edge of the marked elements' triangles; the new points go onto
    the reference, with its normals.  Triangles whose split was undone before (it made
    elements fold) are not split again.  Returns (points, faces, normals, step), or None
    when nothing is left to split."""
    V = run.placed.get(id(surface), np.asarray(surface.vertices, float))
    marked = _not_frozen(run, V, surface.faces, marked)
    if not len(marked):
        return None
    new, F = bisect_longest_edges(V, surface.faces, marked, lambda e: _split_points(
        run, surface, V, e))
    Xn, Nn = _place(run, new, angle_weighted_normals(np.concatenate([V, new]), F)[len(V):])
    return (np.concatenate([V, Xn]), F, np.concatenate([surface.normals, Nn]),
            _Step(surface, marked, new))


def _longest_midpoints(V, faces, tris) -> np.ndarray:
    P = V[faces[tris]]
    L = np.linalg.norm(np.roll(P, -1, axis=1) - P, axis=2)
    s = np.argmax(L, axis=1)
    i = np.arange(len(tris))
    return 0.5 * (P[i, s] + np.roll(P, -1, axis=1)[i, s])


def _not_frozen(run: _Run, V, faces, marked) -> np.ndarray:
    """The marked triangles whose longest edge has not been frozen."""
    marked = np.unique(np.asarray(marked, np.int64))
    if run.frozen is None or not len(marked):
        return marked
    d, _ = cKDTree(run.frozen).query(_longest_midpoints(V, faces, marked))
    return marked[d > 1e-9 * run.size]


def _undo_folding_splits(run: _Run, folded_surface, bad, step: _Step):
    """Freeze the midpoints of the last step near the folded elements ``bad`` (within
    twice their longest edge of their centres, at most three median edges of the mesh: a
    sliver's longest edge can span the model) and redo the step without them."""
    V = np.asarray(folded_surface.vertices, float)
    F = folded_surface.faces
    median = float(np.median(np.linalg.norm(V[np.roll(F, -1, axis=1)] - V[F], axis=2)))
    P = V[F[bad]]
    reach = np.minimum(2.0 * np.linalg.norm(np.roll(P, -1, axis=1) - P, axis=2).max(axis=1),
                       3.0 * median)
    d, i = cKDTree(P.mean(axis=1)).query(step.midpoints)
    own = np.flatnonzero(d <= reach[i])
    if not len(own):  # the folds are not near the new points: the nearest ones
        _, own = cKDTree(step.midpoints).query(P.mean(axis=1), k=min(3, len(step.midpoints)))
        own = np.unique(own)
    frozen = step.midpoints[own]
    run.frozen = frozen if run.frozen is None else np.concatenate([run.frozen, frozen])
    run.undone += len(own)
    return _refine(run, step.surface, step.marked)


def _inserted_on_reference(run: _Run, surface, X) -> np.ndarray:
    """The surface's vertices for the next round: the vertices the build inserted (it
    bisects elements that fold, at points of its own curves) moved onto the reference
    where they are more than tol / 4 from the scan (one 2.5 tol inside a cylinder had
    kept its scan from the tolerance; the centres of split crease ears are left alone:
    moved onto the rounded reference they folded)."""
    V = np.asarray(surface.vertices, float).copy()
    if len(V) > len(X):
        d, _ = cKDTree(np.asarray(X, float)).query(V)
        new = np.flatnonzero(d > 1e-12 * run.size)
        if len(new):
            far = new[run.triangles.distance(V[new]) > 0.25 * run.tol]
            V[far] = _place(run, V[far], np.asarray(surface.normals, float)[far])[0]
    return V


def _split_points(run: _Run, surface, V, ends):
    """Where the edges ``ends`` are split: midpoints, on creases a crease vertex of the
    scan (:func:`.features.crease_midpoints`)."""
    n = len(V)
    crease = surface.edges[surface.crease_edges]
    keys = np.sort(ends, axis=1) @ np.array([n, 1])
    on = np.isin(keys, crease[:, 0] * n + crease[:, 1])
    return crease_midpoints(run.creases, V, ends, on)


def _is_crease(run: _Run, X) -> np.ndarray:
    """(n,) bool: the points are crease vertices of the scan (exactly: the decimation
    keeps them and the refinement splits crease edges at them)."""
    if not run.creases.any:
        return np.zeros(len(X), bool)
    X = np.asarray(X, float)
    d, _ = run.creases.tree.query(X)
    out = d <= 1e-12 * run.size
    if len(run.crease_moved):  # ... or such vertices moved onto a plane
        d, _ = cKDTree(run.crease_moved).query(X)
        out |= d <= 1e-12 * run.size
    return out


def _place(run: _Run, points, sheet=None):
    """Points onto the reference (:func:`_on_reference`), except the scan's crease
    vertices, which stay where they are (the reference rounds the crease).  ``sheet``:
    normals of the mesh being placed (angle-weighted), which choose the scan's sheet at
    thin parts: the nearest scan vertex of a point between an ear's two sides may be on
    the other (on ``bunny_ipc.ply`` 15 of 832 decimated faces stood more than 90° from
    the reference normal at a corner)."""
    X, N = _on_reference(run, points, sheet)
    keep = _is_crease(run, points)
    X[keep] = np.asarray(points, float)[keep]
    return X, N


def _on_reference(run: _Run, points, sheet=None):
    """Points moved onto the reference, with its normals (fitted over
    NORMAL_NEIGHBOURS scan vertices); where the reference is more
    than tol / 4 from the scan (a feature its quadrics smooth away) the point goes to
    the nearest point of the scan instead (the normal stays the reference's)."""
    X, _ = run.reference.project(points, sheet=sheet)
    # the normals from a wider fit: the noise of a fit's slope falls with its radius, and
    # the elements span about ten scan spacings (measured on a noisy 327k scan: exact
    # share 20 % with 12 neighbours, 73 % with 48)
    _, N = run.reference.project(X, neighbours=NORMAL_NEIGHBOURS, sheet=sheet)
    d, tri = run.triangles.closest(X)
    far = d > 0.25 * run.tol
    if far.any():
        T = run.triangles
        A, B, C = (T.vertices[T.faces[tri[far], i]] for i in range(3))
        X[far] = closest_on_triangles(X[far], A, B, C)
    return X, N


def _decimate(scan, creases: ScanCreases, target: int):
    """Quadric-error decimation of the scan to about ``target`` triangles.  Cut along its
    creases, if it has any, with the cut borders kept (:mod:`.features`, step 1);
    otherwise borders may move (keeping every border vertex of a scan with holes made
    far more elements fold)."""
    try:
        import fast_simplification
    except ImportError as e:  # pragma: no cover
        raise InputError("converting a mesh needs the package fast-simplification "
                         "(pip install fast-simplification)") from e
    V, F = ((cut_along_creases(scan, creases)) if creases.any
            else (np.asarray(scan.vertices, float), np.asarray(scan.faces)))
    V = np.ascontiguousarray(V, dtype=float)
    F = np.ascontiguousarray(F, dtype=np.int32)
    if target < len(F):
        V, F = fast_simplification.simplify(V, F, target_count=int(target),
                                            preserve_border=creases.any)
    V, F = np.asarray(V, float), np.asarray(F, np.int64)
    return merge_copies(V, F) if creases.any else (V, F)


# ---------------------------------------------------------------------- deviation


@dataclass(frozen=True)
class Deviation:
    """Deviation of an LN surface from a scan, both ways (absolute).

    Attributes:
        to_surface: max distance from a scan vertex to the surface (to a tessellation,
            plus the chordal error of the small triangle nearest to it, measured at
            that triangle's centre).
        to_scan: max distance from a surface sample to the scan's triangles (a sampled
            maximum: elements are refined to SAFETY × tol for what lies between).
        per_element: (E,) the larger of the two over each element (scan vertices are
            attributed to the element nearest to them).
    """

    to_surface: float
    to_scan: float
    per_element: np.ndarray

    @property
    def worst(self) -> float:
        return max(self.to_surface, self.to_scan)


def deviation(surface, scan, triangles: TriangleSet | None = None,
              level: int = SAMPLE_LEVEL) -> Deviation:
    """:class:`Deviation` of the surface from the scan: scan vertices to a tessellation of
    every sub-patch at ``level`` (plus its chordal error), and the tessellation's points
    to the scan's triangles."""
    from ..bernstein import tri_eval

    rst, small = triangle_grid(level)
    P = surface.patches.reshape(-1, 15, 3)
    X = tri_eval(P, rst, 4)  # (S, M, 3)
    centre = tri_eval(P, rst[small].mean(axis=1), 4)  # surface at the small triangles' centres
    chord = np.linalg.norm(centre - X[:, small].mean(axis=2), axis=-1).ravel()
    S, M = X.shape[:2]
    faces = (small[None, :, :] + (np.arange(S) * M)[:, None, None]).reshape(-1, 3)
    tess = TriangleSet.of(X.reshape(-1, 3), faces)
    used = np.unique(np.asarray(scan.faces))
    d_in, near = tess.closest(np.asarray(scan.vertices, float)[used])
    d_in = d_in + chord[near]  # + the chordal error of the nearest small triangle
    tri = triangles or TriangleSet.of(scan.vertices, scan.faces)
    d_out = tri.distance(X.reshape(-1, 3)).reshape(S, M)
    E = surface.n_elements
    per = d_out.max(axis=1).reshape(E, 3).max(axis=1)
    element_of_tri = np.repeat(np.arange(S) // 3, len(small))
    np.maximum.at(per, element_of_tri[near], d_in)
    return Deviation(to_surface=float(d_in.max()), to_scan=float(d_out.max()),
                     per_element=per)
