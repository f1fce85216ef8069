"""CAD face → LN conversion + exact offsets, against OCCT's offsets, on the same faces.

    python3 benchmarks/bench_convert.py            # full run (about 10 minutes, 2 cores)
    python3 benchmarks/bench_convert.py --quick    # smaller: 2 faces, scaling to 10k

Part 1 (comparison).  Base faces: a bicubic B-spline dome (built here), face 20 of
shell1.brep and a hyperbolic window of terrain.brep (real data, bundled in samples/occ).
Per face and offset distance d:

* this project: ``convert`` at two tolerances, then the exact rational offset (degree-10
  faces) — time (conversion + offset family + offset description; no STEP), faces and
  poles of the offset, size of its STEP file (native writer, as the command line writes);
* OCCT ``BRepOffsetAPI_MakeOffsetShape`` on the original face (procedural offset surface);
* OCCT ``Geom_OffsetSurface`` → ``GeomConvert_ApproxSurface`` at 1e-3, 1e-5, 1e-7.

Errors are measured here, not taken from OCCT: at 3,000 random points p of the ORIGINAL face
and 1,000 random points on its boundary curves,
with its unit normal n, q = p + d·n is the true offset point; the error is the distance
from q to the offset surface (for the LN offset: | dist(q, LN base) − d |, exact for a
regular offset since its points are y + d·N(y); for OCCT's surfaces: projection).  So the
LN conversion error counts against us.  "vs base" is the error against the surface the
offset was made from (ours: the LN base, exact up to round-off).  "valid" is
``BRepCheck_Analyzer`` on the shape read back from the STEP file.

Part 2 (scaling).  Uniform conversions of about 100 … 100,000 triangles of the dome:
time and memory per stage (sampling + triangulation, LN core, measurement, offset
family, shell descriptions, the native STEP writer; OCCT shells and OCCT's STEP writer
up to ``--step-limit`` triangles, default 10,000), and the cProfile top entries of the
10k run.  Each conversion writes the base and its offset at d = 1 into one file.

Writes benchmarks/results/convert_vs_occt.png (error vs time and vs poles),
benchmarks/results/convert_vs_occt.md (part 1) and benchmarks/results/convert_scaling.md
(part 2); ``--no-scaling`` / ``--no-compare`` run one part.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import platform
import pstats
import resource
import sys
import tempfile
import threading
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, ".."))

from lnsurf_cad.convert import convert  # noqa: E402
from lnsurf_cad.convert.measure import element_neighbours, project_to_ln  # noqa: E402
from lnsurf_cad.occ import sampling as S  # noqa: E402

DATA = os.path.join(HERE, "..", "samples", "occ")  # bundled copies of OCCT data/occ files
RESULTS = os.path.join(HERE, "results")


def rss_mb() -> float:
    """Peak resident set size of this process so far (MB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _rss_now() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


class PeakRSS:
    """Peak resident memory above the start while the block runs (MB), sampled every 5 ms
    by a thread (no allocation hooks: the timings stay undisturbed)."""

    def __enter__(self):
        self.base = self.peak = _rss_now()
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()
        return self

    def _run(self):
        while not self._stop.wait(0.005):
            self.peak = max(self.peak, _rss_now())

    def __exit__(self, *exc):
        self._stop.set()
        self._t.join()
        self.peak = max(self.peak, _rss_now())
        self.growth = self.peak - self.base


# --------------------------------------------------------------------------- faces
def base_faces(quick: bool):
    out = [("dome (B-spline)", S.bspline_bump_face())]
    if os.path.isfile(os.path.join(DATA, "shell1.brep")):
        sh = S.read_shape(os.path.join(DATA, "shell1.brep"))
        out.append(("shell1 face 20", S.shape_faces(sh)[20]))
    if not quick and os.path.isfile(os.path.join(DATA, "terrain.brep")):
        t = S.shape_faces(S.read_shape(os.path.join(DATA, "terrain.brep")))[0]
        out.append(("terrain window", S.face_window(t, (0.3, 0.303), (0.703, 0.706))))
    return out


def true_offset_points(src, d, n=3000, n_border=1000, seed=7):
    """q = p + d·n at ``n`` random points p of the original face (uniform in its uv box,
    those inside the trims kept) and ``n_border`` random points on its boundary curves,
    with p and uv.  Random, not a grid: a regular grid can coincide with the conversion's
    sample points, where the LN surface interpolates the face exactly, and would
    understate its error.  The border is sampled on its own because the conversion's
    largest deviations sit there (the LN border curves between boundary samples)."""
    u0, u1, v0, v1 = src.uv_bounds
    rng = np.random.default_rng(seed)
    uv = rng.random((n, 2)) * [u1 - u0, v1 - v0] + [u0, v0]
    uv = uv[src.inside(uv)]
    curves = [c for c in src.boundary if not c.degenerate]
    if curves and n_border:
        pick = rng.integers(len(curves), size=n_border)
        lam = rng.random(n_border)
        border = np.empty((n_border, 2))
        for k, c in enumerate(curves):
            sel = pick == k
            if sel.any():
                t = c.t0 + (c.t1 - c.t0) * lam[sel]
                border[sel] = c.uv(t)
        uv = np.vstack([uv, border])
    p, _, _ = src.eval(uv)
    return uv, p, p + d * src.normals(uv)


def ln_offset_error(res, src, d, uv, q, starts: int = 6):
    """Distance from q to the LN offset surface {y + d·N(y)}: the LN foot point y* of q is
    found by Gauss–Newton (crossing element edges) from each of the ``starts`` nearest
    dense LN samples (the least distance wins: one start can stop at a local minimum on
    an element edge); the error is |q − (y* + d·N(y*))|.  Inside, that is |dist(q, LN) − d|;
    at the border it also counts a gap between the LN border and the face border (where
    |dist − d| would hide it for d larger than the gap)."""
    from scipy.spatial import cKDTree

    from lnsurf_cad.convert.measure import ln_points, sample_betas

    s = res.surface
    betas = sample_betas(3)
    T = s.n_elements
    elem = np.repeat(np.arange(T), len(betas))
    beta = np.tile(betas, (T, 1))
    x, _ = ln_points(s, elem, beta)
    _, j = cKDTree(x).query(q, k=starts)
    j = j.reshape(-1)
    nb = element_neighbours(s)
    qq = np.repeat(q, starts, axis=0)
    b, dist, el = project_to_ln(s, elem[j], beta[j], qq, nb, return_elements=True)
    y, n = ln_points(s, el, b)
    err = np.linalg.norm(qq - (y + d * n), axis=1)
    best = np.argmin(dist.reshape(len(q), starts), axis=1)
    return float(err.reshape(len(q), starts)[np.arange(len(q)), best].max())


def occt_face_error(shape, q):
    return float(S.distance_to_shape(shape, q).max())


def step_roundtrip(bodies, tmp):
    """Write (``(name, shape)`` pairs through OCCT's writer, or ShellDescriptions through
    the native writer, as the command line does), measure the size, read back, check
    validity."""
    from lnsurf_cad.occ import read_step, write_step
    from lnsurf_cad.step_writer import write_step_native

    path = os.path.join(tmp, "b.step")
    t = time.perf_counter()
    if isinstance(bodies[0], tuple):
        write_step(bodies, path)
    else:
        write_step_native(bodies, path)
    t_write = time.perf_counter() - t
    size = os.path.getsize(path) / 1e6
    back = read_step(path)
    valid = all(S.is_valid(s) for _, s in back)
    return size, valid, t_write


def poles_of(shape) -> int:
    from OCP.BRepAdaptor import BRepAdaptor_Surface
    from OCP.GeomAbs import GeomAbs_SurfaceType as T

    n = 0
    for f in S.shape_faces(shape):
        a = BRepAdaptor_Surface(f)
        t = a.GetType()
        if t == T.GeomAbs_BSplineSurface:
            b = a.BSpline()
            n += b.NbUPoles() * b.NbVPoles()
        elif t == T.GeomAbs_BezierSurface:
            b = a.Bezier()
            n += b.NbUPoles() * b.NbVPoles()
        elif t == T.GeomAbs_OffsetSurface:
            bs = a.BasisSurface()
            if bs.GetType() == T.GeomAbs_BSplineSurface:
                b = bs.BSpline()
                n += b.NbUPoles() * b.NbVPoles()
    return n


# --------------------------------------------------------------------------- part 1
def compare(faces, tols_rel, dists_rel, tmp):
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace
    from OCP.Geom import Geom_OffsetSurface, Geom_RectangularTrimmedSurface
    from OCP.GeomAbs import GeomAbs_C1
    from OCP.GeomConvert import GeomConvert_ApproxSurface

    from lnsurf_cad.ln.offset import forward_error

    rows = []
    for name, face in faces:
        from lnsurf_cad.convert.meshing import FaceMetric

        src = S.OccShape(face).faces[0]
        L = FaceMetric(src).size
        base_poles = poles_of(face)
        for tr in tols_rel:
            tol = tr * L
            t = time.perf_counter()
            res = convert(S.OccShape(face), tol, max_face_elements=40000, max_elements=40000)
            t_conv = time.perf_counter() - t
            rep = res.faces[0]
            if not rep.converted:
                print(f"  {name}: not converted at tol {tol:g}: {rep.reason}", file=sys.stderr)
                continue
            t = time.perf_counter()
            fam = res.offset_family()
            t_fam = time.perf_counter() - t
            for dr in dists_rel:
                d = dr * L
                t = time.perf_counter()
                off = fam.at(d)
                desc = off.to_shell_description(f"offset {d:g}")
                t_off = time.perf_counter() - t
                uv, _, q = true_offset_points(src, d)
                err = ln_offset_error(res, src, d, uv, q)
                size_mb, valid, _ = step_roundtrip([desc], tmp)
                nf = sum(b.n_faces for b in desc.blocks)
                npoles = sum(int(np.prod(b.poles.shape[:3])) for b in desc.blocks)
                rows.append(dict(face=name, d=d, method=f"LN tol {tol:.1e}",
                                 time=t_conv + t_fam / len(dists_rel) + t_off,
                                 faces=nf, poles=npoles, mb=size_mb, err=err,
                                 vs_base=forward_error(off)[1], valid=valid, family="LN",
                                 note=f"{res.elements} el., dev {rep.max_deviation:.1e}"))
        for dr in dists_rel:
            d = dr * L
            uv, _, q = true_offset_points(src, d)
            # OCCT procedural offset of the face
            t = time.perf_counter()
            shape, how = S.offset_kept_face(src, d)
            t_mk = time.perf_counter() - t
            if shape is not None:
                size_mb, valid, _ = step_roundtrip([("offset", shape)], tmp)
                rows.append(dict(face=name, d=d, method="OCCT MakeOffsetShape", time=t_mk,
                                 faces=len(S.shape_faces(shape)), poles=poles_of(shape),
                                 mb=size_mb, err=occt_face_error(shape, q), vs_base=float("nan"),
                                 valid=valid, family="OCCT-offset", note=how))
            # OCCT approximation of Geom_OffsetSurface
            for atol in (1e-3, 1e-5, 1e-7):
                t = time.perf_counter()
                u0, u1, v0, v1 = src.uv_bounds
                srf = Geom_RectangularTrimmedSurface(src.surface, u0, u1, v0, v1)
                offs = Geom_OffsetSurface(srf, d * src.sign)
                ap = GeomConvert_ApproxSurface(offs, atol * L, GeomAbs_C1, GeomAbs_C1, 14, 14,
                                               400, 0)
                ok = ap.HasResult()
                t_ap = time.perf_counter() - t
                if not ok:
                    rows.append(dict(face=name, d=d, method=f"OCCT approx {atol:.0e}·L",
                                     time=t_ap, faces=0, poles=0, mb=0, err=float("nan"),
                                     vs_base=float("nan"), valid=False, family="OCCT-approx",
                                     note="no result"))
                    continue
                appr = ap.Surface()
                fshape = BRepBuilderAPI_MakeFace(appr, u0, u1, v0, v1, 1e-7).Face()
                size_mb, valid, _ = step_roundtrip([("approx", fshape)], tmp)
                rows.append(dict(face=name, d=d, method=f"OCCT approx {atol:.0e}·L", time=t_ap,
                                 faces=1, poles=appr.NbUPoles() * appr.NbVPoles(), mb=size_mb,
                                 err=occt_face_error(fshape, q), vs_base=float("nan"),
                                 valid=valid, family="OCCT-approx",
                                 note=f"OCCT MaxError {ap.MaxError():.1e}"))
        rows.append(dict(face=name, d=0.0, method="(base face)", time=0.0, faces=1,
                         poles=base_poles, mb=0.0, err=0.0, vs_base=0.0, valid=True,
                         family="base", note=f"size L = {L:.3g}"))
        print(f"done {name}", file=sys.stderr)
    return rows


# --------------------------------------------------------------------------- part 2
def pipeline(face, n, tmp, stage, occt: bool):
    """One uniform conversion of about n triangles, stage by stage (``stage(name, f, *a)``
    runs and records one stage); returns (triangles, STEP MB of the native file)."""
    from lnsurf_cad.convert.measure import measure
    from lnsurf_cad.convert.meshing import ConversionMesh
    from lnsurf_cad.convert.pipeline import _build
    from lnsurf_cad.convert.spacing import spacing_for_count as _spacing_for_count
    from lnsurf_cad.ln.offset import offset_family
    from lnsurf_cad.occ import build_shell, write_step
    from lnsurf_cad.step_writer import write_step_native

    src = S.OccShape(face).faces[0]

    def sample():
        cm = ConversionMesh([src], np.radians(0.05))
        hs = _spacing_for_count(cm.metrics, [src], n)
        cm.plan_edges(hs)
        cm.init_face(0, hs[0])
        cm.triangulate([0])
        return cm.assemble([0])

    V, F, N, ids, tf, uv = stage("sample+mesh", sample)
    _, surf = stage("LN core", _build, V, F, N, False)
    stage("measure", measure, surf, [src], tf, uv, 1)
    fam = stage("offset family", offset_family, surf)

    def describe():
        return (surf.to_shell_description("base"), fam.at(1.0).to_shell_description("offset 1"))

    descs = stage("descriptions", describe)
    path = os.path.join(tmp, "s.step")
    stage("STEP native", write_step_native, list(descs), path)
    mb = os.path.getsize(path) / 1e6
    os.remove(path)
    if occt:
        shells = stage("OCCT shells", lambda: [build_shell(d) for d in descs])
        stage("STEP OCCT", write_step, [("base", shells[0]), ("offset 1", shells[1])], path)
        os.remove(path)
    return len(F), mb


def scaling(sizes, step_limit, tmp, profile_at=10000):
    """Time and peak memory per stage for each size; then one extra run at ``profile_at``
    under cProfile (the command line's path: native STEP, no OCCT shells)."""
    face = S.bspline_bump_face()
    rows = []
    for n in sizes:
        stages, mem = {}, {}

        def stage(name, f, *a, stages=stages, mem=mem):
            with PeakRSS() as m:
                t = time.perf_counter()
                out = f(*a)
                stages[name] = time.perf_counter() - t
            mem[name] = m.growth
            return out

        tri, mb = pipeline(face, n, tmp, stage, occt=n <= step_limit)
        rows.append(dict(tri=tri, sub=3 * tri, stages=stages, mem=mem, mb=mb, rss=rss_mb()))
        print(f"done scaling {tri}", file=sys.stderr)
    prof = cProfile.Profile()
    prof.enable()
    pipeline(face, profile_at, tmp, lambda name, f, *a: f(*a), occt=False)
    prof.disable()
    out = io.StringIO()
    pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(16)
    return rows, out.getvalue()


# --------------------------------------------------------------------------- output
def table_compare(rows):
    out = ["| face | d | method | time s | faces | poles | STEP MB | error vs true offset | "
           "vs its base | valid (STEP) | note |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]  # time: no STEP writing
    for r in rows:
        vb = "—" if not np.isfinite(r["vs_base"]) else f"{r['vs_base']:.1e}"
        out.append(f"| {r['face']} | {r['d']:.3g} | {r['method']} | {r['time']:.3f} | "
                   f"{r['faces']} | {r['poles']} | {r['mb']:.2f} | {r['err']:.1e} | {vb} | "
                   f"{'yes' if r['valid'] else 'NO'} | {r['note']} |")
    return "\n".join(out)


def table_scaling(rows):
    names = ["sample+mesh", "LN core", "measure", "offset family", "descriptions",
             "STEP native", "OCCT shells", "STEP OCCT"]
    out = ["| triangles | " + " | ".join(f"{n} s" for n in names) + " | STEP MB | peak RSS MB |",
           "|---" * (len(names) + 3) + "|"]
    for r in rows:
        cells = [f"{r['stages'][n]:.2f}" if n in r["stages"] else "—" for n in names]
        out.append(f"| {r['tri']} | " + " | ".join(cells) + f" | {r['mb']:.1f} | {r['rss']:.0f} |")
    out.append("")
    out.append("| triangles | " + " | ".join(f"{n} MB" for n in names) + " |")
    out.append("|---" * (len(names) + 1) + "|")
    for r in rows:
        cells = [f"{r['mem'][n]:.0f}" if n in r["mem"] else "—" for n in names]
        out.append(f"| {r['tri']} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(13, 5.2))
    styles = {"LN": ("o", "C0"), "OCCT-offset": ("s", "C3"), "OCCT-approx": ("^", "C2")}
    floor = 1e-16
    for fam, (mk, col) in styles.items():
        rs = [r for r in rows if r["family"] == fam and np.isfinite(r["err"])]
        if not rs:
            continue
        err = np.maximum([r["err"] for r in rs], floor)
        label = {"LN": "LN convert + exact offset (this project)",
                 "OCCT-offset": "OCCT MakeOffsetShape (procedural)",
                 "OCCT-approx": "OCCT Geom_OffsetSurface → ApproxSurface"}[fam]
        axes[0].scatter([max(r["time"], 1e-4) for r in rs], err, marker=mk, c=col, label=label,
                        alpha=0.8)
        axes[1].scatter([max(r["poles"], 1) for r in rs], err, marker=mk, c=col, label=label,
                        alpha=0.8)
    for ax, xl in zip(axes, ("time (s): conversion + offset, no STEP", "poles of the offset"),
                      strict=True):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(xl)
        ax.set_ylabel("max distance to the true offset p + d·n of the original face")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8, loc="center right")
    fig.suptitle("Offsets of CAD faces: LN conversion (exact rational offsets) vs OCCT "
                 f"(procedural values shown at ≥ {floor:g})")
    fig.tight_layout()
    fig.savefig(path, dpi=130)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 faces, scaling to 10k")
    ap.add_argument("--sizes", default=None, help="scaling sizes (default 100,...,100000)")
    ap.add_argument("--step-limit", type=int, default=10000,
                    help="largest mesh for the OCCT shell and STEP stages")
    ap.add_argument("--no-scaling", action="store_true")
    ap.add_argument("--no-compare", action="store_true")
    args = ap.parse_args()
    os.makedirs(RESULTS, exist_ok=True)
    sizes = ([int(s) for s in args.sizes.split(",")] if args.sizes
             else ([100, 1000, 10000] if args.quick else [100, 1000, 10000, 100000]))
    head = (f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
            f"python {platform.python_version()}, numpy {np.__version__}")
    print(head)
    with tempfile.TemporaryDirectory() as tmp:
        if not args.no_compare:
            rows = compare(base_faces(args.quick), (1e-3, 1e-4), (0.02, 0.05, 0.1), tmp)
            t = table_compare(rows)
            print(t)
            md = [f"# Convert vs OCCT offsets\n\n{head}\n",
                  "## Comparison (L = face size; tolerances 1e-3·L and 1e-4·L; d = 0.02, 0.05, "
                  "0.1·L)\n", t, ""]
            _write(os.path.join(RESULTS, "convert_vs_occt.md"), md)
            png = os.path.join(RESULTS, "convert_vs_occt.png")
            plot(rows, png)
            print(f"plot: {png}")
        if not args.no_scaling:
            srows, prof = scaling(sizes, args.step_limit, tmp)
            t = table_scaling(srows)
            print(t)
            print(prof)
            md = [f"# Convert: scaling\n\n{head}\n",
                  "## Uniform conversions of the dome (no refinement), base + offset d = 1\n",
                  t, "", "Memory: peak resident memory above the stage's start (MB), sampled "
                  "every 5 ms.\n", "### cProfile, 10k run, command-line path (tottime)\n",
                  "```", prof.strip(), "```", ""]
            _write(os.path.join(RESULTS, "convert_scaling.md"), md)


def _write(path, lines):
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
