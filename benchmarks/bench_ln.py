"""Speed of the pipeline for meshes of about 100, 1,000, 10,000 (and more) triangles.

Prints a table: core LN construction (edge cubics, macro elements, certificate), exact
offset family, OCCT shell construction and STEP write for the base and for one offset,
and beside them OCCT's own route on the same base faces (Geom_OffsetSurface converted by
GeomConvert_ApproxSurface at tolerance 1e-7, on a sample of faces) with its time, poles
and measured error.

    python benchmarks/bench_ln.py [--sizes 100,1000,10000] [--occ-sample 50]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))

from shapes import ellipsoid_patch, mesh  # noqa: E402

import lnsurf_cad  # noqa: E402
from lnsurf_cad.ln.offset import forward_error, offset_family  # noqa: E402


def grid_for(n_tri: int) -> int:
    return max(3, int(round(np.sqrt(n_tri / 2))) + 1)


def timed(f, *a, **k):
    t = time.perf_counter()
    r = f(*a, **k)
    return r, time.perf_counter() - t


def occt_approx_offsets(desc, d, n_faces, tol=1e-7):
    """OCCT's route on a sample of base faces: Geom_OffsetSurface -> ApproxSurface(tol)."""
    from OCP.Geom import Geom_OffsetSurface
    from OCP.GeomAbs import GeomAbs_C2
    from OCP.GeomConvert import GeomConvert_ApproxSurface
    from OCP.gp import gp_Pnt

    from lnsurf_cad.occ.shell import make_bspline_surface

    blk = desc.blocks[0]
    rng = np.random.default_rng(0)
    pick = rng.choice(blk.n_faces, size=min(n_faces, blk.n_faces), replace=False)
    t_total, poles, errs = 0.0, [], []
    for f in pick:
        srf = make_bspline_surface(blk.poles[f], None if blk.weights is None else blk.weights[f],
                                   blk.layout)
        t = time.perf_counter()
        off = Geom_OffsetSurface(srf, d)
        ap = GeomConvert_ApproxSurface(off, tol, GeomAbs_C2, GeomAbs_C2, 14, 14, 200, 0)
        t_total += time.perf_counter() - t
        if not ap.HasResult():
            errs.append(np.inf)
            continue
        res = ap.Surface()
        poles.append(res.NbUPoles() * res.NbVPoles())
        # measured error: |S_approx(u,v) - (S + d n)(u,v)| at random (u,v) inside the triangle
        e = 0.0
        for u, v in rng.dirichlet(np.ones(3), size=20)[:, 1:]:
            p_ref = gp_Pnt()
            off.D0(u, v, p_ref)
            p = res.Value(u, v)
            e = max(e, p.Distance(p_ref))
        errs.append(e)
    return t_total / len(pick), float(np.mean(poles)) if poles else 0.0, max(errs)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="100,1000,10000")
    ap.add_argument("--occ-sample", type=int, default=30, help="faces for OCCT's approx route")
    ap.add_argument("--no-occ", action="store_true")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    rows = []
    for n in sizes:
        g = grid_for(n)
        V, F, N = ellipsoid_patch(g)
        m = mesh(V, F, N)
        surf, t_core = timed(lnsurf_cad.interpolate, m, allow_folds=True)
        fam, t_fam = timed(offset_family, surf)
        d = 0.5
        off = fam.at(d)
        desc_b, t_db = timed(surf.to_shell_description, "base")
        desc_o, t_do = timed(off.to_shell_description, "offset 0.5")
        row = dict(tri=m.n_faces, sub=surf.n_patches, core=t_core,
                   core_rate=m.n_faces / t_core, fam=t_fam, fam_rate=surf.n_patches / t_fam,
                   desc=t_db + t_do, err=forward_error(off)[0])
        if not args.no_occ:
            from lnsurf_cad.occ import build_shell, write_step

            sb, t_sb = timed(build_shell, desc_b)
            so, t_so = timed(build_shell, desc_o)
            from lnsurf_cad.step_writer import write_step_native

            with tempfile.TemporaryDirectory() as tmp:
                _, t_wb = timed(write_step, [("base", sb)], os.path.join(tmp, "b.step"))
                _, t_wo = timed(write_step, [("offset", so)], os.path.join(tmp, "o.step"))
                sz = os.path.getsize(os.path.join(tmp, "o.step"))
                _, t_nb = timed(write_step_native, [desc_b], os.path.join(tmp, "nb.step"))
                _, t_no = timed(write_step_native, [desc_o], os.path.join(tmp, "no.step"))
            row.update(native_b=t_nb, native_o=t_no)
            occ_t, occ_poles, occ_err = occt_approx_offsets(desc_b, d, args.occ_sample)
            row.update(occ_b=t_sb, occ_o=t_so, step_b=t_wb, step_o=t_wo, step_mb=sz / 1e6,
                       appx_face=occ_t, appx_all=occ_t * desc_b.n_faces, appx_poles=occ_poles,
                       appx_err=occ_err)
        rows.append(row)
        print(f"done {n}", file=sys.stderr)
    import platform

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"numpy {np.__version__}")
    hdr = ("triangles sub-patches | core s (tri/s) | offset family s (sub/s) | desc s | "
           "fwd err | OCCT base s | STEP base s | OCCT off s | STEP off s (MB) | "
           "OCCT approx 1e-7: s/face, est. all faces s, poles/face, measured err | "
           "native STEP base s, offset s")
    print(hdr)
    for r in rows:
        line = (f"{r['tri']:>9} {r['sub']:>11} | {r['core']:.3f} ({r['core_rate']:.0f}) | "
                f"{r['fam']:.3f} ({r['fam_rate']:.0f}) | {r['desc']:.3f} | {r['err']:.1e}")
        if "occ_b" in r:
            line += (f" | {r['occ_b']:.2f} | {r['step_b']:.2f} | {r['occ_o']:.2f} | "
                     f"{r['step_o']:.2f} ({r['step_mb']:.1f}) | {r['appx_face']*1e3:.1f} ms, "
                     f"{r['appx_all']:.1f}, {r['appx_poles']:.0f}, {r['appx_err']:.1e} | "
                     f"{r['native_b']:.2f}, {r['native_o']:.2f}")
        print(line)


if __name__ == "__main__":
    main()
