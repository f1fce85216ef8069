"""Our exact offsets against OCCT's own offset algorithms on the same LN surfaces.

For every input the LN base shell is built once (OCP); then, at distance d = 1 % of the
model size:

* ours: the exact rational offset shell (``offset_family(...).at(d)``, built with
  ``build_shell``);
* OCCT ``BRepOffsetAPI_MakeOffsetShape`` (PerformByJoin, intersection mode, tolerance
  1e-7 × size) on the base shell;
* OCCT ``BRepOffsetAPI_MakeThickSolid`` (MakeThickSolidBySimple) on the base shell.

Per method: whether it succeeded, time, BRepCheck validity, face count, surface types of
the faces, and the measured distance error: points sampled on the result's faces (OCCT
evaluation) projected by OCCT onto the base shell (BRepExtrema), | dist − |d| | / size.
For the thick solid only the faces that are not the base's are sampled (the offset side).

    python benchmarks/bench_offset_vs_occt.py [--out benchmarks/results/offset_vs_occt.md]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)
SAMPLES = os.path.join(ROOT, "samples")
INPUTS = ["ellipsoid_octant.obj", "torus_patch.obj", "ellipsoid.ply", "real/fuze.obj"]


def _faces(shape):
    from OCP.TopAbs import TopAbs_FACE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    out, exp = [], TopExp_Explorer(shape, TopAbs_FACE)
    while exp.More():
        out.append(TopoDS.Face_s(exp.Current()))
        exp.Next()
    return out


def _kinds(faces) -> str:
    from OCP.BRepAdaptor import BRepAdaptor_Surface

    names = {}
    for f in faces:
        t = str(BRepAdaptor_Surface(f).GetType()).split(".")[-1].replace("GeomAbs_", "")
        names[t] = names.get(t, 0) + 1
    return ", ".join(f"{k} {v}" for k, v in sorted(names.items(), key=lambda kv: -kv[1]))


def distance_error(faces, base, d, size, n=60, seed=0) -> float:
    """max | dist(p, base) − |d| | / size over n points inside the faces (OCCT)."""
    from OCP.BRep import BRep_Tool
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeVertex
    from OCP.BRepClass import BRepClass_FaceClassifier
    from OCP.BRepExtrema import BRepExtrema_DistShapeShape
    from OCP.BRepTools import BRepTools
    from OCP.gp import gp_Pnt, gp_Pnt2d
    from OCP.TopAbs import TopAbs_IN

    rng = np.random.default_rng(seed)
    worst, got, tries = 0.0, 0, 0
    while got < n and tries < 40 * n:
        tries += 1
        f = faces[int(rng.integers(len(faces)))]
        u0, u1, v0, v1 = BRepTools.UVBounds_s(f)
        u, v = u0 + (u1 - u0) * rng.random(), v0 + (v1 - v0) * rng.random()
        if BRepClass_FaceClassifier(f, gp_Pnt2d(u, v), 1e-9).State() != TopAbs_IN:
            continue
        p = gp_Pnt()
        BRep_Tool.Surface_s(f).D0(u, v, p)
        dist = BRepExtrema_DistShapeShape(BRepBuilderAPI_MakeVertex(p).Vertex(), base)
        if not dist.IsDone():
            continue
        worst = max(worst, abs(dist.Value() - abs(d)))
        got += 1
    return worst / size


def run_occt(kind, base, d, size):
    from OCP.BRepCheck import BRepCheck_Analyzer
    from OCP.BRepOffset import BRepOffset_Skin
    from OCP.BRepOffsetAPI import BRepOffsetAPI_MakeOffsetShape, BRepOffsetAPI_MakeThickSolid
    from OCP.GeomAbs import GeomAbs_Intersection

    t = time.perf_counter()
    try:
        if kind == "MakeOffsetShape":
            mk = BRepOffsetAPI_MakeOffsetShape()
            mk.PerformByJoin(base, d, 1e-7 * size, BRepOffset_Skin, False, False,
                             GeomAbs_Intersection)
        else:
            mk = BRepOffsetAPI_MakeThickSolid()
            mk.MakeThickSolidBySimple(base, d)
        ok = mk.IsDone()
        shape = mk.Shape() if ok else None
    except Exception as exc:  # noqa: BLE001 - OCCT raises Standard_Failure subclasses
        return dict(ok=False, why=type(exc).__name__, s=time.perf_counter() - t)
    sec = time.perf_counter() - t
    if not ok or shape is None or shape.IsNull():
        return dict(ok=False, why="not done", s=sec)
    faces = _faces(shape)
    out = dict(ok=True, s=sec, valid=BRepCheck_Analyzer(shape).IsValid(), faces=len(faces),
               kinds=_kinds(faces))
    if kind == "MakeThickSolid":  # the offset side: its offset faces (not base, not walls)
        from OCP.BRepAdaptor import BRepAdaptor_Surface
        from OCP.GeomAbs import GeomAbs_OffsetSurface

        faces = [f for f in faces if BRepAdaptor_Surface(f).GetType() == GeomAbs_OffsetSurface]
        out["volume"] = _volume(shape)
    out["err"] = distance_error(faces, base, d, size) if faces else float("nan")
    return out


def _volume(shape) -> float:
    from lnsurf_cad.occ.measure import solid_volume

    return solid_volume(shape)[0]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    from OCP.BRepCheck import BRepCheck_Analyzer

    import lnsurf_cad
    from lnsurf_cad.ln.offset import offset_family
    from lnsurf_cad.mesh import read_mesh
    from lnsurf_cad.occ import build_shell

    rows = []
    for name in INPUTS:
        surf = lnsurf_cad.interpolate(read_mesh(os.path.join(SAMPLES, name)))
        size = surf.bbox_diagonal()
        d = 0.01 * size
        base = build_shell(surf.to_shell_description("base"))
        t = time.perf_counter()
        ours = build_shell(offset_family(surf).at(d).to_shell_description("o"))
        sec = time.perf_counter() - t
        faces = _faces(ours)
        rows.append(dict(name=name, tri=surf.n_elements, method="lnsurf_cad exact offset",
                         ok=True, s=sec, valid=BRepCheck_Analyzer(ours).IsValid(),
                         faces=len(faces), kinds=_kinds(faces),
                         err=distance_error(faces, base, d, size)))
        from lnsurf_cad.errors import ConstructionError
        from lnsurf_cad.ln.thicken import steiner_volume

        exact = None
        t = time.perf_counter()
        try:
            solid = build_shell(surf.thicken(d))
            sec = time.perf_counter() - t
            faces = _faces(solid)
            exact = steiner_volume(surf, d)
            rows.append(dict(name=name, tri=surf.n_elements, method="lnsurf_cad thicken",
                             ok=True, s=sec, valid=BRepCheck_Analyzer(solid).IsValid(),
                             faces=len(faces), kinds=_kinds(faces), volume=_volume(solid),
                             exact=exact, err=float("nan")))
        except ConstructionError as exc:
            rows.append(dict(name=name, tri=surf.n_elements, method="lnsurf_cad thicken",
                             ok=False, why=f"refused: {str(exc)[:60]}",
                             s=time.perf_counter() - t))
        for kind in ("MakeOffsetShape", "MakeThickSolid"):
            r = run_occt(kind, base, d, size)
            if exact is not None and "volume" in r:
                r["exact"] = exact
            rows.append(dict(name=name, tri=surf.n_elements, method=f"OCCT {kind}", **r))
        print(f"done {name}", file=sys.stderr)
    lines = [f"machine: {platform.machine()}, {os.cpu_count()} cores; offset at 1 % of the "
             "size of the LN base shell; distance error = max | dist(p, base) − |d| | / size "
             "over 60 points inside the result's (offset-side) faces, by OCCT; volume error = "
             "| V − V_exact | / V_exact with V_exact from Steiner's formula on the exact LN "
             "curvatures", "",
             "| input | elements | method | result | s | valid | faces | surface types | "
             "distance error × size | volume error |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if not r["ok"]:
            lines.append(f"| {r['name']} | {r['tri']} | {r['method']} | failed ({r['why']}) | "
                         f"{r['s']:.2f} | – | – | – | – | – |")
            continue
        err = "–" if not np.isfinite(r["err"]) else f"{r['err']:.1e}"
        vol = "–"
        if r.get("exact") and "volume" in r:
            v, ve = r["volume"], r["exact"]
            vol = (f"{abs(v - ve) / ve:.1e}" if v > 0 else
                   f"inside out (V = {v:.6g}); |V|: {abs(abs(v) - ve) / ve:.1e}")
        lines.append(f"| {r['name']} | {r['tri']} | {r['method']} | done | {r['s']:.2f} | "
                     f"{'yes' if r['valid'] else 'NO'} | {r['faces']} | {r['kinds']} | "
                     f"{err} | {vol} |")
    text = "\n".join(lines)
    print(text)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text + "\n")


if __name__ == "__main__":
    main()
