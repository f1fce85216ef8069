"""Previews and reports: zebra images of the samples, a deliberately broken surface whose
stripes break, exact curvatures (against formulas and OCCT), the STEP path, the HTML
report's figures against the CLI summary, the commands' errors, and speed."""

import base64
import dataclasses
import glob
import io
import json
import os
import re
import subprocess
import sys
import time

import numpy as np
import pytest

import lnsurf_cad
from lnsurf_cad.bernstein import idx, tri_basis, tri_indices
from lnsurf_cad.checks import measure_ln
from lnsurf_cad.cli import main
from lnsurf_cad.preview.ln_source import (
    base_layer,
    curvature,
    differential,
    element_g1_angles,
    scene_from_surface,
    stripe_discontinuity,
)
from lnsurf_cad.preview.raster import rasterize
from lnsurf_cad.preview.scene import View, phase_jump, stripe_phase

pytest.importorskip("matplotlib")

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SAMPLES = os.path.join(ROOT, "samples")
SMOOTH = sorted(glob.glob(os.path.join(SAMPLES, "*.obj"))) + [
    os.path.join(SAMPLES, "ellipsoid.ply")]
SMALL = dict(width=900, height=460)


def _surface(name):
    mesh = lnsurf_cad.read_mesh(os.path.join(SAMPLES, name))
    return mesh, lnsurf_cad.interpolate(mesh)


def _image(png: bytes) -> np.ndarray:
    from matplotlib.image import imread

    return imread(io.BytesIO(png), format="png")[..., :3]


def _zebra_transitions(img: np.ndarray) -> int:
    """Dark/light changes along the middle row of the zebra panel (left 44 % of the
    image), where most of the surface is."""
    h, w = img.shape[:2]
    best = 0
    for frac in (0.4, 0.5, 0.6):
        row = img[int(h * (0.09 + 0.8 * frac)), : int(0.45 * w)]
        lum = row.mean(axis=1)
        surface = lum < 0.985  # not the white background
        dark = lum < 0.4
        changes = np.count_nonzero((dark[1:] != dark[:-1]) & surface[1:] & surface[:-1])
        best = max(best, int(changes))
    return best


# ------------------------------------------------------------------ import hygiene


def test_preview_imports_without_matplotlib_or_occ():
    code = ("import sys, lnsurf_cad.preview, lnsurf_cad.preview.cli, lnsurf_cad.cli\n"
            "lnsurf_cad.cli._parser()\n"
            "bad = [m for m in ('OCP', 'matplotlib') if m in sys.modules]\n"
            "print(','.join(bad))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == ""


# ------------------------------------------------------------------ samples


@pytest.mark.parametrize("path", SMOOTH, ids=os.path.basename)
def test_sample_preview_has_continuous_stripes(path):
    mesh = lnsurf_cad.read_mesh(path)
    surface = lnsurf_cad.interpolate(mesh)
    scene = scene_from_surface(surface, mesh, title=os.path.basename(path))
    from lnsurf_cad.preview.render import render_scene

    pv = render_scene(scene, **SMALL)
    assert pv.png[:8] == b"\x89PNG\r\n\x1a\n"
    img = _image(pv.png)
    assert img.shape[:2] == (460, 900)
    assert img.std() > 0.1  # not a single colour
    assert len(np.unique((img * 15).astype(int).reshape(-1, 3), axis=0)) > 50
    assert _zebra_transitions(img) >= 8, "no stripes on the scanlines"
    # the stripes run on across the patch boundaries: in the image and from the normals
    assert pv.stripe_break < 0.05, pv.stripe_break
    jump, _ = stripe_discontinuity(surface, pv.view)
    assert jump < 1e-6
    # the curvature panel has a colour scale with a real range
    lo, hi = pv.curvature_range
    assert np.isfinite(lo) and np.isfinite(hi) and hi > lo


def _broken(surface, element, amount=0.003):
    """Lift the three interior control points of each sub-patch of one element along its
    normal: positions stay C0, the normals jump across all of its edges."""
    P = surface.patches.copy()
    n = surface.normals[surface.faces[element]].mean(axis=0)
    n /= np.linalg.norm(n)
    for l in range(3):
        for ijk in ((2, 1, 1), (1, 2, 1), (1, 1, 2)):
            P[element, l, idx(4, *ijk)] += amount * surface.bbox_diagonal() * n
    return dataclasses.replace(surface, patches=P)


def test_broken_surface_breaks_the_stripes(tmp_path):
    from lnsurf_cad.preview.render import render_scene

    mesh, good = _surface("ellipsoid_octant.obj")
    centre = good.vertices[good.faces].mean(axis=1)
    t = int(np.argmin(np.linalg.norm(centre - good.vertices.mean(axis=0), axis=1)))
    bad = _broken(good, t)
    ex_good, ex_bad = measure_ln(good), measure_ln(bad)
    assert ex_good.g1_angle < 1e-10 and ex_bad.g1_angle > 1e-2
    assert ex_bad.position_gap < 1e-12  # still C0: only the normals jump

    view = View.auto(scene_from_surface(good).base)
    j_good, _ = stripe_discontinuity(good, view)
    j_bad, per_el = stripe_discontinuity(bad, view)
    assert j_good < 1e-8 and j_bad > 0.1 and j_bad > 1e6 * j_good
    assert per_el[t] == per_el.max()
    assert element_g1_angles(bad)[t] == pytest.approx(ex_bad.g1_angle)

    pv_good = render_scene(scene_from_surface(good, mesh, title="G1"), view, **SMALL)
    pv_bad = render_scene(scene_from_surface(bad, mesh, title="broken"), view, **SMALL)
    assert pv_good.stripe_break < 0.05
    assert pv_bad.stripe_break > 0.15
    assert pv_bad.stripe_break > 10 * pv_good.stripe_break
    # the images differ only around the broken element
    a, b = _image(pv_good.png), _image(pv_bad.png)
    changed = np.abs(a - b).max(axis=2) > 0.3
    assert 0 < changed.mean() < 0.05


def _coarse_folding_mesh():
    """Three triangles over an ellipsoid octant: too coarse, elements fold with the
    paper's scheme (the case of tests/test_cli.py)."""
    from lnsurf_cad.mesh import Mesh

    a = np.array([3.5, 5.0, 7.5])
    P = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], float)
    P = P / np.linalg.norm(P / a, axis=1, keepdims=True)
    return Mesh.from_arrays(P, np.array([[0, 1, 3], [1, 2, 3], [2, 0, 3]]), P / a**2)


def test_flagged_elements_are_outlined_in_red(tmp_path):
    from lnsurf_cad.preview.render import render_scene

    mesh = _coarse_folding_mesh()  # the paper's scheme only: elements stay folded
    surface = lnsurf_cad.interpolate(mesh, allow_folds=True, fallback=False)
    flagged = np.nonzero(surface.status >= 3)[0]
    assert len(flagged)
    scene = scene_from_surface(surface, mesh)
    assert np.array_equal(scene.flagged, flagged)
    pv = render_scene(scene, **SMALL)
    img = _image(pv.png)
    red = (img[..., 0] > 0.85) & (img[..., 1] < 0.2) & (img[..., 2] < 0.2)
    assert red.sum() > 200
    assert any("flagged" in n for n in pv.notes)
    # and through the command line (mesh input, --allow-folds), with the report
    from lnsurf_cad.mesh import write_obj

    src = tmp_path / "coarse.obj"
    write_obj(src, mesh)
    page = tmp_path / "coarse.html"
    assert main(["report", str(src), "--allow-folds", "--no-fallback", "-o", str(page),
                 "-q"]) == 0
    figs = _figures(page.read_text(encoding="utf-8"))
    assert figs["elements"]["flagged"] == len(flagged)
    assert figs["worst_elements"]["by_jacobian"][0]["element"] in flagged.tolist()


def test_offsets_drawn_translucent():
    from lnsurf_cad.ln.offset import offset_family
    from lnsurf_cad.preview.render import OFFSET_COLOURS, render_scene

    mesh, s = _surface("ellipsoid_octant.obj")
    fam = offset_family(s)
    scene = scene_from_surface(s, mesh, [fam.at(2.0), fam.at(-1.5)])
    assert [o.name for o in scene.offsets] == ["offset +2", "offset -1.5"]
    # offset points are at distance |d| from the base points they come from
    off = fam.at(2.0)
    uvw = np.array([[0.2, 0.3, 0.5]])
    x = off.evaluate(uvw)[:, :, 0, 0]
    rst = off.base_parameters(uvw)[:, :, 0, 0]
    xb = np.einsum("tln,tlnd->tld", tri_basis(4, rst), s.patches)
    assert np.allclose(np.linalg.norm(x - xb, axis=-1), 2.0, atol=1e-9)
    img = _image(render_scene(scene, **SMALL).png)
    # orange tint of the +2 offset around the base (translucent over white)
    c = np.array(OFFSET_COLOURS[0])
    tint = np.abs(img - (0.3 * c + 0.7)).max(axis=2) < 0.12
    assert tint.sum() > 2000


# ------------------------------------------------------------------ curvature


def _graph_patch(f):
    """A quartic triangular patch (over (u, v) = (s, t)) that is exactly the graph z = f
    for a quadratic f; returns control points (1, 15, 3)."""
    ijk = tri_indices(4)
    dom = ijk / 4.0
    u, v = dom[:, 1], dom[:, 2]
    X = np.stack([u, v, f(u, v)], axis=1)
    return np.linalg.solve(tri_basis(4, dom), X)[None]


def test_curvature_formulas_on_an_exact_graph():
    a, b, c = 0.7, -0.3, 0.4

    def f(u, v):
        return a * u * u + b * u * v + c * v * v

    P = _graph_patch(f)
    rng = np.random.default_rng(3)
    rst = rng.dirichlet(np.ones(3), size=20)
    x, xu, xv, xuu, xuv, xvv = differential(P, rst)
    n, K, H = curvature(xu, xv, xuu, xuv, xvv)
    u, v = rst[:, 1], rst[:, 2]
    fu, fv = 2 * a * u + b * v, b * u + 2 * c * v
    fuu, fuv, fvv = 2 * a, b, 2 * c
    W2 = 1 + fu**2 + fv**2
    K_ref = (fuu * fvv - fuv**2) / W2**2
    H_ref = ((1 + fv**2) * fuu - 2 * fu * fv * fuv + (1 + fu**2) * fvv) / (2 * W2**1.5)
    assert np.allclose(x[0, :, 2], f(u, v), atol=1e-14)
    assert np.allclose(K[0], K_ref, rtol=1e-10, atol=1e-13)
    assert np.allclose(H[0], H_ref, rtol=1e-10, atol=1e-13)
    assert np.allclose(n[0], np.stack([-fu, -fv, np.ones_like(fu)], 1) / np.sqrt(W2)[:, None])


def test_sphere_sample_curvature():
    _, s = _surface("sphere_octant.obj")  # radius 10, outward normals
    L = base_layer(s, 6)
    assert np.median(L.gauss) == pytest.approx(0.01, rel=0.01)
    assert np.median(L.mean) == pytest.approx(-0.1, rel=0.01)
    assert np.percentile(np.abs(L.gauss - 0.01), 99) < 0.001


def test_curvature_agrees_with_occt():
    pytest.importorskip("OCP")
    from OCP.GeomLProp import GeomLProp_SLProps

    from lnsurf_cad.occ import build_shell, face_surfaces

    _, s = _surface("torus_patch.obj")
    faces = face_surfaces(build_shell(s.to_shell_description()))
    rng = np.random.default_rng(0)
    picks = rng.choice(len(faces), size=12, replace=False)
    uv = rng.dirichlet(np.ones(3), size=len(picks))[:, 1:]
    for f, (u, v) in zip(picks, uv, strict=True):
        props = GeomLProp_SLProps(faces[f][1], float(u), float(v), 2, 1e-12)
        t, l = divmod(int(f), 3)
        rst = np.array([[1 - u - v, u, v]])
        _, xu, xv, xuu, xuv, xvv = differential(s.patches[t, l][None], rst)
        n, K, H = curvature(xu, xv, xuu, xuv, xvv)
        d = props.Normal()
        assert np.allclose(n[0, 0], [d.X(), d.Y(), d.Z()], atol=1e-10)
        assert K[0, 0] == pytest.approx(props.GaussianCurvature(), rel=1e-7, abs=1e-12)
        assert H[0, 0] == pytest.approx(props.MeanCurvature(), rel=1e-7, abs=1e-12)


def test_element_g1_angles_match_measure_ln():
    for name in ("ellipsoid_octant.obj", "torus_patch.obj"):
        _, s = _surface(name)
        assert element_g1_angles(s).max() == measure_ln(s).g1_angle


# ------------------------------------------------------------------ building blocks


def test_rasterizer_depth_and_coverage():
    # two overlapping squares of two triangles each, the second nearer
    sq = np.array([[10, 10], [50, 10], [50, 50], [10, 50]], float)
    xy = np.concatenate([sq, sq + 20])
    depth = np.array([0.0] * 4 + [1.0] * 4)
    tris = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    r = rasterize(xy, depth, tris, 100, 80)
    assert r.covered.sum() == 40 * 40 * 2 - 20 * 20
    assert r.tri[40, 40] in (2, 3) and r.tri[15, 15] in (0, 1) and r.tri[5, 5] == -1
    b = r.bary[r.covered]
    assert np.allclose(b.sum(axis=1), 1) and (b >= 0).all()
    assert np.allclose(r.sample(depth, tris), r.depth[r.covered])


def test_stripe_phase_is_periodic_and_continuous():
    v = View.from_direction([1.0, 1.0, 1.0])
    rng = np.random.default_rng(1)
    n = rng.normal(size=(2000, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    for mode in ("reflection", "isophote"):
        p = stripe_phase(n, v, 24, mode)
        q = stripe_phase(n + 1e-9 * rng.normal(size=n.shape), v, 24, mode)
        assert phase_jump(p, q).max() < 1e-5  # a tiny normal change: a tiny shift
    assert phase_jump(np.array([0.1]), np.array([2.1]))[0] == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError):
        stripe_phase(n, v, 24, "rainbow")


# ------------------------------------------------------------------ CLI, STEP, report


def _figures(html_text: str) -> dict:
    m = re.search(r'<script type="application/json" id="lnsurf-figures">\s*(.*?)\s*</script>',
                  html_text, re.S)
    assert m, "no embedded figures"
    return json.loads(m.group(1).replace("<\\/", "</"))


def _embedded_pngs(html_text: str) -> list[bytes]:
    return [base64.b64decode(b) for b in re.findall(r"data:image/png;base64,([A-Za-z0-9+/=]+)",
                                                     html_text)]


@pytest.fixture(scope="module")
def octant_run(tmp_path_factory):
    """The README's command, with --preview and --report."""
    pytest.importorskip("OCP")
    d = tmp_path_factory.mktemp("octant")
    out, png, page = d / "x.step", d / "preview.png", d / "report.html"
    src = os.path.join(SAMPLES, "ellipsoid_octant.obj")
    r = subprocess.run([sys.executable, "-m", "lnsurf_cad.cli", "interpolate", src,
                        "-o", str(out), "--offset", "2", "--offset", "-1.5",
                        "--preview", str(png), "--report", str(page)],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    return dict(src=src, step=out, png=png, page=page, stdout=r.stdout, dir=d)


def test_interpolate_preview_and_report(octant_run):
    png = octant_run["png"].read_bytes()
    img = _image(png)
    assert img.shape[:2] == (760, 1500) and _zebra_transitions(img) >= 8
    assert (octant_run["png"].stat().st_mode & 0o777) != 0o600  # usual permissions
    text = octant_run["page"].read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>") and "</html>" in text
    pngs = _embedded_pngs(text)
    assert len(pngs) == 1 and pngs[0][:8] == b"\x89PNG\r\n\x1a\n"
    figs = _figures(text)

    # the same data as the CLI summary: measure_ln of the same (deterministic) surface
    mesh = lnsurf_cad.read_mesh(octant_run["src"])
    surface = lnsurf_cad.interpolate(mesh)
    ex = measure_ln(surface)
    for k in ("interpolation_error", "normal_angle", "g1_angle", "position_gap", "ln_angle"):
        assert figs["exactness"][k] == getattr(ex, k), k
    summary = octant_run["stdout"]
    for value in (ex.g1_angle, ex.interpolation_error, ex.ln_angle):
        s = f"{value:.1e}"
        assert s in summary and f'<span class="num">{s}</span>' in text
    assert figs["mesh"]["vertices"] == mesh.n_vertices == 66
    assert figs["mesh"]["triangles"] == mesh.n_faces == 100
    assert figs["elements"] == dict(method="ln", count=100, status={"regular": 100}, folded=0,
                                    flagged=0, parabolic=0)
    assert [b["faces"] for b in figs["bodies"]] == [300, 300, 300]
    assert [o["distance"] for o in figs["offsets"]] == [2.0, -1.5]
    for o, line in zip(figs["offsets"], [ln for ln in summary.splitlines()
                                         if ln.strip().startswith("offset")], strict=True):
        assert f"forward error {o['forward_error']:.1e}" in line
        assert o["forward_error"] < 1e-12 and o["self_intersection_elements"] == 0
    # worst elements: 10 rows each, the largest G1 angle is the measured maximum
    w = figs["worst_elements"]
    assert len(w["by_g1_angle"]) == 10 and len(w["by_jacobian"]) == 10
    assert w["by_g1_angle"][0]["g1_angle"] == ex.g1_angle
    jmin = surface.jacobian_min.min(axis=1)
    assert w["by_jacobian"][0]["jacobian_min"] == jmin.min()
    # the STEP file read back with OCCT
    step = figs["step"]
    assert [b["name"] for b in step] == ["base", "offset 2", "offset -1.5"]
    assert all(b["valid"] for b in step)
    assert step[0]["g1_angle"] < 1e-8 and step[0]["n_faces"] == 300
    assert all(b["backward_error"] < 1e-10 for b in step[1:])
    assert figs["zebra"]["stripe_break_image"] < 0.05
    for words in ("STEP file read back", "LN data in memory", "Worst elements"):
        assert words in text


def test_preview_and_report_of_a_step_file(octant_run, capsys):
    d = octant_run["dir"]
    png, page = d / "from_step.png", d / "from_step.html"
    assert main(["preview", str(octant_run["step"]), "-o", str(png), "-q"]) == 0
    img = _image(png.read_bytes())
    assert img.std() > 0.1 and _zebra_transitions(img) >= 8
    assert main(["report", str(octant_run["step"]), "-o", str(page)]) == 0
    out = capsys.readouterr().out
    assert "report" in out and str(page) in out
    text = page.read_text(encoding="utf-8")
    figs = _figures(text)
    assert figs["source"] == "step"
    assert [(b["name"], b["n_faces"], b["valid"]) for b in figs["step"]] == [
        ("base", 300, True), ("offset 2", 300, True), ("offset -1.5", 300, True)]
    assert figs["step"][0]["g1_angle"] < 1e-8
    assert [b["distance"] for b in figs["step"]] == [None, 2.0, -1.5]
    assert all(b["backward_error"] < 1e-10 for b in figs["step"][1:])
    assert figs["zebra"]["stripe_break_image"] < 0.05
    assert "holds no mesh" in text and len(_embedded_pngs(text)) == 1
    # the STEP path's curvature agrees with the LN path's: both exact but sampled
    # differently, so compare the integrals over the surface (area, total curvature ∫K dA)
    from lnsurf_cad.preview.step_source import scene_from_step

    sc = scene_from_step(octant_run["step"])
    _, s = _surface("ellipsoid_octant.obj")

    def integrals(layer):
        p = layer.points[layer.tris]
        area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
        return area.sum(), (area * layer.gauss[layer.tris].mean(axis=1)).sum()

    a_step, k_step = integrals(sc.base)
    a_ln, k_ln = integrals(base_layer(s, 12))
    assert a_step == pytest.approx(a_ln, rel=1e-3)
    assert k_step == pytest.approx(k_ln, rel=1e-2)
    assert k_ln == pytest.approx(np.pi / 2, rel=0.02)  # an octant of a convex closed surface


def test_report_of_a_mesh_in_memory(tmp_path):
    page = tmp_path / "torus.html"
    assert main(["report", os.path.join(SAMPLES, "torus_patch.obj"), "-o", str(page),
                 "--offset", "1", "-q"]) == 0
    figs = _figures(page.read_text(encoding="utf-8"))
    _, s = _surface("torus_patch.obj")
    assert figs["exactness"]["g1_angle"] == measure_ln(s).g1_angle
    assert figs["step"] is None and figs["offsets"][0]["distance"] == 1.0


def test_command_errors(tmp_path, capsys):
    code = main(["preview", str(tmp_path / "missing.step"), "-o", str(tmp_path / "a.png")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "missing.step" in err[0]
    assert not (tmp_path / "a.png").exists()
    for argv in (["preview", "x.step", "-o", str(tmp_path / "no" / "a.png")],
                 ["preview", "x.step", "-o", str(tmp_path / "a.png"), "--view", "0,0,0"],
                 ["preview", "x.step", "-o", str(tmp_path / "a.png"), "--stripes", "0"],
                 ["interpolate", "x.obj", "-o", "x.step", "--preview",
                  str(tmp_path / "no" / "a.png")]):
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 2
    capsys.readouterr()
    # an unreadable mesh: one line, exit 2, nothing written
    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\n")
    assert main(["preview", str(bad), "-o", str(tmp_path / "b.png")]) == 2
    assert not (tmp_path / "b.png").exists()
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".lnsurf-")]


def test_ten_thousand_triangles_render_in_seconds():
    from shapes import ellipsoid_patch

    from lnsurf_cad.mesh import Mesh
    from lnsurf_cad.preview.render import render_scene

    V, F, N = ellipsoid_patch(n=71)  # 9800 triangles
    mesh = Mesh.from_arrays(V, F, N)
    s = lnsurf_cad.interpolate(mesh)
    t = time.perf_counter()
    scene = scene_from_surface(s, mesh)
    pv = render_scene(scene)
    seconds = time.perf_counter() - t
    assert seconds < 15, seconds  # about 2 s on a 2-core machine; generous for CI
    assert scene.base.n_triangles <= 300_000
    assert any("3x3 grids" in n for n in scene.notes)
    assert any("not drawn" in n for n in pv.notes) and any("input points marked" in n
                                                           for n in pv.notes)
    assert pv.stripe_break < 0.05 and _zebra_transitions(_image(pv.png)) >= 8


# ------------------------------------------------------------------ LINNOR surfaces


def test_linnor_preview_report_and_broken_patch(tmp_path, capsys):
    pytest.importorskip("OCP")
    from lnsurf_cad.linnor import measure_linnor
    from lnsurf_cad.preview.linnor_source import (
        element_g1_angles_linnor,
        scene_from_linnor,
        stripe_discontinuity_linnor,
    )
    from lnsurf_cad.preview.render import render_scene

    src = os.path.join(SAMPLES, "linnor_mixed.obj")
    out, png, page = tmp_path / "m.step", tmp_path / "m.png", tmp_path / "m.html"
    assert main(["interpolate", src, "--method", "linnor", "-o", str(out), "--preview",
                 str(png), "--report", str(page)]) == 0
    summary = capsys.readouterr().out
    assert _zebra_transitions(_image(png.read_bytes())) >= 8
    figs = _figures(page.read_text(encoding="utf-8"))
    mesh = lnsurf_cad.read_mesh(src)
    s = lnsurf_cad.interpolate(mesh, method="linnor")
    ex = measure_linnor(s)
    assert figs["method"] == "linnor"
    assert figs["elements"]["quads"] == s.n_quads and figs["elements"]["triangles"] == s.n_triangles
    for k in ("interpolation_error", "normal_angle", "g1_angle", "boundary_normal_angle"):
        assert figs["exactness"][k] == getattr(ex, k)
    assert f"G1 angle {ex.g1_angle:.1e}" in summary
    assert figs["worst_elements"]["by_g1_angle"][0]["g1_angle"] == ex.g1_angle
    assert figs["step"][0]["valid"] and figs["step"][0]["g1_angle"] < 1e-8
    assert element_g1_angles_linnor(s).max() == ex.g1_angle

    # lift the inner control points of one bicubic patch: C0 kept, normals jump
    q = s.n_quads // 2
    nets = s.quad_patches.copy()
    n = s.normals[s.quads[q]].mean(axis=0)
    nets[q, 1:3, 1:3] += 0.01 * s.bbox_diagonal() * n / np.linalg.norm(n)
    bad = dataclasses.replace(s, quad_patches=nets)
    view = View.auto(scene_from_linnor(s).base)
    j_good, _ = stripe_discontinuity_linnor(s, view)
    j_bad, per = stripe_discontinuity_linnor(bad, view)
    assert j_good < 1e-8 and j_bad > 0.05 and per[q] == per.max()
    pv_good = render_scene(scene_from_linnor(s, mesh), view, **SMALL)
    pv_bad = render_scene(scene_from_linnor(bad, mesh), view, **SMALL)
    assert pv_good.stripe_break < 0.05 and pv_bad.stripe_break > 10 * max(pv_good.stripe_break,
                                                                          0.005)


def test_linnor_curvature_of_the_cube_sample():
    from lnsurf_cad.preview.linnor_source import scene_from_linnor

    # ∫K dA over a closed surface is 4π (Gauss–Bonnet), whatever the patches
    s = lnsurf_cad.interpolate(lnsurf_cad.read_mesh(os.path.join(SAMPLES, "linnor_cube.obj")),
                               method="linnor")
    L = scene_from_linnor(s).base
    p = L.points[L.tris]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    assert (area * L.gauss[L.tris].mean(axis=1)).sum() == pytest.approx(4 * np.pi, rel=1e-2)


def test_preview_of_a_converted_part(tmp_path):
    """Issue 13 item 14: the preview of a ``convert`` result is framed on the converted
    faces (the kept ones drawn grey around them, not striped), the legend sits above the
    panels, input points are thinned to one per few pixels, and the translucent offset
    leaves the zebra stripes of the base untouched."""
    pytest.importorskip("OCP")
    from dataclasses import replace

    from lnsurf_cad.preview.render import render_scene
    from lnsurf_cad.preview.step_source import scene_from_step

    ball = os.path.join(os.path.dirname(HERE), "samples", "occ", "Ball.brep")
    out = tmp_path / "ball.step"
    assert main(["convert", ball, "-o", str(out), "--tol", "0.01", "--faces", "0,2,14,15",
                 "--offset", "0.5", "-q"]) == 0
    scene = scene_from_step(out)
    assert scene.context is not None and len(scene.context) == 2  # the kept faces
    kept = np.isin(scene.base.patch, scene.context)
    ln_pts = scene.base.points[np.unique(scene.base.tris[~kept])]
    assert scene.focus is not None and len(scene.focus) == len(ln_pts)
    pv = render_scene(scene, **SMALL)
    img = _image(pv.png)
    H, W = img.shape[:2]
    panel = img[int(0.09 * H):int(0.89 * H), int(0.01 * W):int(0.455 * W)]
    dark = panel.max(axis=2) < 0.25  # black stripes: LN faces only (kept ones are grey)
    rows, cols = np.nonzero(dark)
    assert dark.sum() > 500
    # framed on the converted faces: their stripes span most of the panel
    assert max((rows.max() - rows.min()) / panel.shape[0],
               (cols.max() - cols.min()) / panel.shape[1]) > 0.7
    # the legend is above the panels: the offset's legend patch in the top band only
    orange = (np.abs(img[..., 0] - 0.99) < 0.08) & (np.abs(img[..., 1] - 0.75) < 0.12) & (
        img[..., 2] < 0.6)
    top = orange[: int(0.06 * H)].sum()
    assert top > 10
    assert any("input points marked (at most one per" in n for n in pv.notes)
    # the offset does not tint the base: the zebra of the base alone is the same image
    # there, apart from the offset's outline drawn over it
    alone = _image(render_scene(replace(scene, offsets=[], curves=[
        c for c in scene.curves if c.style != "offset"]), view=pv.view, **SMALL).png)
    alone_panel = alone[int(0.09 * H):int(0.89 * H), int(0.01 * W):int(0.455 * W)]
    striped = alone_panel.max(axis=2) < 0.25
    same = np.abs(panel - alone_panel).max(axis=2) < 0.02
    assert same[striped].mean() > 0.9
