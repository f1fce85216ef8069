"""LN crease curves (a crease edge that is an LN edge for both sides) and the exact
cylinder elements of tessellated CAD (:mod:`lnsurf_cad.ln.crease_curves`,
:mod:`lnsurf_cad.ln.ruled`): the curve properties on random data, then a box with a
cylindrical hole and a boss as OCCT tessellates it, under random similarities: the
cylinder triangles are exact LN elements, the rims' crease curves are LN for both
sides, and OCCT's evaluation of the faces equals the core's patches."""

from __future__ import annotations

import numpy as np
import pytest
from shapes import random_similarity

from lnsurf_cad.ln.crease_curves import crease_ln_cubics, crease_ratios
from lnsurf_cad.ln.ruled import lifted_ln_cubics


def _unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def _bezier_derivative(cub, t):
    """(E, M, 3) derivative of cubic Bézier curves at parameters t (M,)."""
    d = 3 * np.diff(cub, axis=1)  # (E, 3, 3) quadratic
    b = np.stack([(1 - t) ** 2, 2 * t * (1 - t), t**2], axis=1)  # (M, 3)
    return np.einsum("mk,ekd->emd", b, d)


def _fields(m1, m2, t):
    return (1 - t)[None, :, None] * m1[:, None] + t[None, :, None] * m2[:, None]


def test_lifted_cubics_are_ln_curves_with_a_linear_component_along_the_ruling():
    rng = np.random.default_rng(3)
    n = 200
    m1 = _unit(rng.normal(size=(n, 3)))
    m2 = _unit(m1 + 0.6 * rng.normal(size=(n, 3))) * rng.uniform(0.5, 2.0, (n, 1))
    v1 = rng.normal(size=(n, 3))
    # an end point the tangent planes admit: a chord perpendicular to neither normal
    tang = np.cross(m1, rng.normal(size=(n, 3))) + np.cross(m2, rng.normal(size=(n, 3)))
    v2 = v1 + tang
    cub = lifted_ln_cubics(v1, v2, m1, m2)
    assert np.abs(cub[:, 0] - v1).max() == 0 and np.abs(cub[:, 3] - v2).max() == 0
    t = np.linspace(0, 1, 11)
    d = _bezier_derivative(cub, t)
    N = _fields(m1, m2, t)
    cos = np.einsum("emd,emd->em", _unit(d), _unit(N))
    assert np.abs(cos).max() <= 1e-12  # y'(t) ⟂ (1 - t) m1 + t m2: an LN cubic (26)
    w = _unit(np.cross(m1, m2))
    along = np.einsum("ekd,ed->ek", cub, w)  # control points along w: equally spaced
    assert np.abs(np.diff(along, 2, axis=1)).max() <= 1e-12 * np.abs(along).max()


def _crease_data(seed, n=300):
    """Random crease edges whose LN crease curve exists: y' = λ N_A × N_B integrated with
    known ratios from v1; the given normals are the unit ones."""
    rng = np.random.default_rng(seed)
    a1 = _unit(rng.normal(size=(n, 3)))
    b1 = _unit(a1 + rng.normal(size=(n, 3)))
    a2 = _unit(a1 + 0.3 * rng.normal(size=(n, 3)))
    b2 = _unit(b1 + 0.3 * rng.normal(size=(n, 3)))
    rA, rB = rng.uniform(0.6, 1.6, (n, 1)), rng.uniform(0.6, 1.6, (n, 1))
    lam = rng.uniform(0.5, 3.0, n) * rng.choice([-1, 1], n)
    v1 = rng.normal(size=(n, 3)) * 10
    A2, B2 = rA * a2, rB * b2
    G = np.cross(a1, b1) + 0.5 * (np.cross(a1, B2) + np.cross(A2, b1)) + np.cross(A2, B2)
    v2 = v1 + lam[:, None] * G / 3
    return v1, v2, a1, a2, b1, b2


@pytest.mark.parametrize("seed", [0, 1])
def test_crease_curves_are_ln_for_both_sides_and_close(seed):
    v1, v2, a1, a2, b1, b2 = _crease_data(seed)
    r, ok = crease_ratios(v2 - v1, a1, a2, b1, b2)
    assert ok.mean() >= 0.95  # Gauss-Newton from r = (1, 1) finds a solution
    A2, B2 = r[:, :1] * a2, r[:, 1:] * b2
    cub, good = crease_ln_cubics(v1, v2, a1, A2, b1, B2)
    assert good[ok].all()  # (a closing curve with ratios out of RATIO_RANGE is not used)
    c = cub[ok]
    assert np.abs(c[:, 3] - v2[ok]).max() == 0  # the curve ends exactly at v2 ...
    t = np.linspace(0, 1, 11)
    d = _unit(_bezier_derivative(c, t))
    for m1, m2 in ((a1, A2), (b1, B2)):  # ... and is an LN edge for both sides
        cos = np.einsum("emd,emd->em", d, _unit(_fields(m1[ok], m2[ok], t)))
        assert np.abs(cos).max() <= 1e-11
    # its end tangents are the crease directions A_k × B_k, as the C0 crease curves'
    for k, (A, B) in enumerate(((a1, b1), (A2, B2))):
        tan = _unit(3 * (c[:, 1] - c[:, 0]) if k == 0 else 3 * (c[:, 3] - c[:, 2]))
        cr = _unit(np.cross(A[ok], B[ok]))
        assert (np.linalg.norm(np.cross(tan, cr), axis=1) <= 1e-9).all()


def test_crease_curve_with_wrong_lengths_is_refused():
    v1, v2, a1, a2, b1, b2 = _crease_data(4, n=50)
    _, ok = crease_ln_cubics(v1, v2, a1, 1.7 * a2, b1, 0.7 * b2)
    assert not ok.any()  # the cubic does not close: never used as an LN edge


# --- a part with cylinders, as OCCT tessellates it -----------------------------------


def _holed_block(seed, deflection=0.01):
    """:func:`lnsurf_cad.occ.sample_parts.holed_block` tessellated by OCCT (per-face
    normals), moved by a random similarity."""
    return _tessellated("holed_block", seed, deflection)


def _tessellated(name, seed, deflection=0.01):
    pytest.importorskip("OCP")
    from lnsurf_cad.mesh import Mesh
    from lnsurf_cad.occ import tessellate
    from lnsurf_cad.occ.sample_parts import PARTS

    raw = tessellate(PARTS[name](), deflection, 0.5)
    R, t, s = random_similarity(seed)
    return Mesh(raw.vertices * s @ R.T + t, raw.normals @ R.T, raw.faces), (R, t, s)


def _cylinder_elements(surface, frame):
    """(T,) the elements on the hole's and the boss's cylinders (in the part's frame: all
    corners on the circle, horizontal corner normals)."""
    R, t, s = frame
    X = (surface.vertices[surface.faces] - t) @ R / s
    rho_hole = np.linalg.norm(X[..., :2] - [1.2, 1.5], axis=-1)
    rho_boss = np.linalg.norm(X[..., :2] - [2.9, 1.5], axis=-1)
    horizontal = (np.abs(surface.corner_normals @ R[:, 2]) < 1e-9).all(axis=1)
    return horizontal & ((np.abs(rho_hole - 0.6) < 1e-6).all(axis=1)
                         | (np.abs(rho_boss - 0.5) < 1e-6).all(axis=1))


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_cylinder_triangles_of_a_cad_part_are_exact_ln_elements(seed):
    from lnsurf_cad.checks import measure_ln
    from lnsurf_cad.ln.build import interpolate_ln
    from lnsurf_cad.mesh import clean_mesh

    mesh, (R, t, s) = _holed_block(seed)
    surface = interpolate_ln(clean_mesh(mesh))
    assert surface.info["ruled_elements"] > 0
    # the ruled elements: the triangles on the cylinders (distance to the axis)
    on_cyl = _cylinder_elements(surface, (R, t, s))
    assert on_cyl.sum() >= 40
    exact = np.asarray(surface.exact, bool)
    assert exact[on_cyl].all()  # every cylinder triangle: an exact LN element
    assert exact.mean() == 1.0  # planes and cylinders only: nothing is a fallback element
    ex = measure_ln(surface)
    assert ex.interpolation_error <= 1e-12
    assert ex.normal_angle <= 1e-10
    assert ex.g1_angle <= 1e-9 and ex.position_gap <= 1e-12
    assert ex.ln_angle <= 1e-9  # LN inside every element, the cylinder ones included
    # the cylinder pieces lie on the cylinders (sampled inside the ruled elements)
    rst = np.random.default_rng(seed).dirichlet(np.ones(3), 12)
    P = (surface.evaluate(rst)[on_cyl] - t) @ R / s  # (n, 3, 12, 3)
    rho = np.minimum(np.abs(np.linalg.norm(P[..., :2] - [1.2, 1.5], axis=-1) - 0.6),
                     np.abs(np.linalg.norm(P[..., :2] - [2.9, 1.5], axis=-1) - 0.5))
    # a cubic cylinder piece through the tessellation's vertices is not the round
    # cylinder, but within the chord error of the tessellation
    assert rho.max() <= 0.01 * 0.6
    # the rims of the hole and the boss: crease edges whose curves are LN for both sides
    assert surface.info["ln_crease_edges"] >= on_cyl.sum() // 2
    assert surface.info["ruled_elements"] == on_cyl.sum()


@pytest.mark.parametrize("seed", [21])
def test_occt_faces_of_cylinder_elements_equal_the_core_patches(seed):
    from OCP.BRepCheck import BRepCheck_Analyzer

    from lnsurf_cad.ln.build import interpolate_ln
    from lnsurf_cad.mesh import clean_mesh
    from lnsurf_cad.occ import build_shell, make_solid
    from lnsurf_cad.occ.shell import face_surfaces

    mesh, mesh_frame = _holed_block(seed)
    surface = interpolate_ln(clean_mesh(mesh))
    desc = surface.to_shell_description()
    shell = build_shell(desc)
    assert BRepCheck_Analyzer(shell).IsValid()
    assert desc.is_closed and BRepCheck_Analyzer(make_solid(shell)).IsValid()
    # the patch faces (planar regions are plane faces): OCCT's evaluation of each face
    # built equals the core's sub-patch it came from, the cylinder pieces among them
    block = desc.blocks[0]
    faces = face_surfaces(shell)[:block.n_faces]  # one face per description face, in order
    elem, part = np.asarray(block.element), np.asarray(block.part)
    ruled = _cylinder_elements(surface, mesh_frame)
    assert np.isin(np.nonzero(ruled)[0], elem).all()
    rst = np.random.default_rng(seed).dirichlet(np.ones(3), 10)
    core = surface.evaluate(rst)[elem, part]  # (F, M, 3)
    occ = np.array([[tuple(_xyz(srf.Value(u, v))) for u, v in rst[:, 1:].tolist()]
                    for _face, srf in faces])
    assert np.abs(occ - core).max() <= 1e-12 * surface.bbox_diagonal()


def _xyz(p):
    return p.X(), p.Y(), p.Z()


@pytest.mark.parametrize("seed", [31, 32])
def test_cylinder_elements_have_exact_rational_offsets(seed):
    """(O2) of :mod:`lnsurf_cad.ln.offset_ruled`: every cylinder element's offset is one
    rational (1, 8) face, exact (forward: x + d·N̂ at its parameters; backward: OCCT's
    evaluation of the faces it built, projected by OCCT onto the base faces), and the
    offset shell is valid with shared edges -- planes and cylinders only, so nothing of
    the offset is approximated."""
    from OCP.BRepCheck import BRepCheck_Analyzer

    from lnsurf_cad.ln.build import interpolate_ln
    from lnsurf_cad.ln.offset import forward_error, offset_family
    from lnsurf_cad.mesh import clean_mesh
    from lnsurf_cad.occ import build_shell
    from lnsurf_cad.occ.measure import offset_backward_error

    mesh, frame = _holed_block(seed)
    surface = interpolate_ln(clean_mesh(mesh))
    size = surface.bbox_diagonal()
    fam = offset_family(surface)
    cyl = np.nonzero(_cylinder_elements(surface, frame))[0]
    assert set(fam.ruled_elements) == set(cyl) and len(cyl) > 0
    assert not fam.approximate.any()
    s = frame[2]
    for d in (0.05 * s, -0.05 * s):
        off = fam.at(d)
        assert off.approx_error == 0.0
        assert forward_error(off)[0] <= 1e-11
        desc = off.to_shell_description("offset")
        faces = [b for b in desc.blocks if b.layout.degree_u == 1]  # the cylinder faces
        assert sum(b.n_faces for b in faces) == len(cyl)
        assert all((b.weights > 0).all() for b in faces)
        shell = build_shell(desc)
        assert BRepCheck_Analyzer(shell).IsValid()
        back = offset_backward_error(surface.to_shell_description(), desc, d, size,
                                     samples=400, seed=seed)
        assert back <= 1e-11


def test_cylinder_offsets_meet_approximate_and_rational_neighbours_on_a_real_part(tmp_path):
    """featuretype.STEP (samples/real) as OCCT tessellates it: cylinder elements next to
    fallback elements (approximated offsets that follow the cylinder faces' edge
    parameter) and to rational LN elements (shared exact edges); the offset shell is
    valid and within the measured error, forward and backward."""
    pytest.importorskip("OCP")
    import os

    from OCP.BRepCheck import BRepCheck_Analyzer

    from lnsurf_cad.ln.build import interpolate_ln
    from lnsurf_cad.ln.offset import forward_error, offset_family
    from lnsurf_cad.mesh import clean_mesh, edge_face_table
    from lnsurf_cad.occ import build_shell, tessellate
    from lnsurf_cad.occ.measure import offset_backward_error
    from lnsurf_cad.occ.sampling import read_shape

    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    raw = tessellate(read_shape(os.path.join(here, "samples", "real", "featuretype.STEP")),
                     0.01, 0.5)
    surface = interpolate_ln(clean_mesh(raw))
    size = surface.bbox_diagonal()
    fam = offset_family(surface)
    cyl = fam.ruled_elements
    assert len(cyl) >= 0.3 * surface.n_elements
    ef = edge_face_table(surface.face_edges, len(surface.edges))
    smooth = ~np.asarray(surface.crease_edges, bool) & (ef >= 0).all(axis=1)
    is_cyl = np.zeros(surface.n_elements, bool)
    is_cyl[cyl] = True
    pairs = ef[smooth]
    other = np.where(is_cyl[pairs[:, 0]], pairs[:, 1], pairs[:, 0])[is_cyl[pairs].any(axis=1)]
    assert fam.approximate[other].any()  # the phi path of the approximate faces
    for d in (0.001 * size, -0.001 * size):  # (at 1 % the offsets of the small holes are
        off = fam.at(d)                        # singular: no foot point to measure against)
        assert len(off.self_intersections()) == 0
        err = off.approx_error
        assert err <= 1e-6 * size
        assert forward_error(off)[0] <= 1e-11
        desc = off.to_shell_description("offset")
        assert BRepCheck_Analyzer(build_shell(desc)).IsValid()
        back = offset_backward_error(surface.to_shell_description(), desc, d, size,
                                     samples=600)
        assert back <= err / size + 1e-11


def _cylinder_strip(seed, n_around=7, n_up=3, radius=1.3, height=1.0, arc=1.6):
    """A quarter-ish cylinder as a grid of quads split by diagonals (every triangle has
    two corners on one ruling), exact radial normals, moved by a random similarity."""
    from shapes import grid_faces, mesh

    a, z = np.meshgrid(np.linspace(0, arc, n_around), np.linspace(0, height, n_up),
                       indexing="ij")
    V = np.stack([radius * np.cos(a), radius * np.sin(a), z], axis=-1).reshape(-1, 3)
    N = np.stack([np.cos(a), np.sin(a), 0 * a], axis=-1).reshape(-1, 3)
    return mesh(V, grid_faces(n_around, n_up), N, random_similarity(seed, (0.05, 50)))


@pytest.mark.parametrize("sign", [1, -1])
def test_thick_solid_over_cylinder_elements_is_exact(sign):
    """The side walls along the curved sides of cylinder elements follow the faces (O2)
    in their arc parameter: the thick solid is closed and valid and has the volume of
    Steiner's formula from the core's exact curvatures."""
    pytest.importorskip("OCP")
    from lnsurf_cad.checks import shell_edge_gap
    from lnsurf_cad.ln.build import interpolate_ln
    from lnsurf_cad.ln.thicken import steiner_volume
    from lnsurf_cad.occ import build_shell
    from lnsurf_cad.occ.measure import solid_volume

    surface = interpolate_ln(_cylinder_strip(41))
    assert len(surface.offset(0.1).family.ruled_elements) == surface.n_elements
    d = sign * 0.05 * surface.bbox_diagonal()
    desc = surface.thicken(d)
    assert desc.solid and desc.is_closed
    assert shell_edge_gap(desc) <= 1e-12
    volume, valid = solid_volume(build_shell(desc))
    exact = steiner_volume(surface, d)
    assert valid and volume > 0 and abs(volume - exact) <= 1e-9 * exact


def test_command_line_reports_cylinder_elements_and_writes_their_exact_offsets(tmp_path, capsys):
    """`lnsurf-cad interpolate` on the holed block: the summary (and its JSON) counts the
    cylinder elements and the LN crease curves, the offset is exact on all of the area, and
    the STEP file reads back as valid shells."""
    import json

    from OCP.BRepCheck import BRepCheck_Analyzer

    from lnsurf_cad.cli import main
    from lnsurf_cad.mesh import write_obj
    from lnsurf_cad.occ import read_step

    mesh, (_R, _t, s) = _holed_block(51)
    src = tmp_path / "holed.obj"
    write_obj(src, mesh, keep_quads=False)
    out, js = tmp_path / "out.step", tmp_path / "s.json"
    d = 0.02 * s
    assert main(["interpolate", str(src), "-o", str(out), "--offset", repr(d),
                 "--summary-json", str(js)]) == 0
    text = capsys.readouterr().out
    figs = json.loads(js.read_text())
    n = figs["elements"]["cylinder"]
    assert n > 0 and f"{n} of them cylinder pieces" in text
    assert figs["edges"]["ln_crease"] > 0 and "LN for both sides" in text
    off = figs["offsets"][0]
    assert off["cylinder_elements"] == n and off["exact_area_share"] == 1.0
    assert off["approximate_elements"] == 0 and off["forward_error"] <= 1e-12
    shapes = dict(read_step(out))
    assert {"base", f"offset {d:g}"} <= set(shapes)
    assert all(BRepCheck_Analyzer(sh).IsValid() for sh in shapes.values())


def _filleted_box(seed):
    """:func:`lnsurf_cad.occ.sample_parts.filleted_box` as OCCT tessellates it: planes,
    cylinder fillets tangent to them across their ruling edges and sphere corners next
    to the fillets' curved sides -- no crease at all."""
    mesh, (_R, _t, s) = _tessellated("filleted_box", seed)
    return mesh, s


@pytest.mark.parametrize("seed", [61, 62])
def test_filleted_box_is_exact_everywhere_with_exact_offsets(seed):
    """Measured 57.9 % exact before the cylinder elements (2026-12-22), 100 % now: the
    fillets meet the planes G¹ across their straight sides and the sphere corners across
    their curved ones, and the offset is exact rational everywhere (OCCT backward check)."""
    from OCP.BRepCheck import BRepCheck_Analyzer

    from lnsurf_cad.checks import measure_ln
    from lnsurf_cad.ln.build import interpolate_ln
    from lnsurf_cad.ln.offset import forward_error, offset_family
    from lnsurf_cad.mesh import clean_mesh
    from lnsurf_cad.occ import build_shell, make_solid
    from lnsurf_cad.occ.measure import offset_backward_error

    mesh, s = _filleted_box(seed)
    surface = interpolate_ln(clean_mesh(mesh))
    size = surface.bbox_diagonal()
    assert not np.asarray(surface.crease_edges, bool).any()
    assert surface.exact_area_share() == 1.0 and surface.info["ruled_elements"] > 0
    ex = measure_ln(surface)
    assert ex.interpolation_error <= 1e-12 and ex.normal_angle <= 1e-10
    assert ex.g1_angle <= 1e-9 and ex.ln_angle <= 1e-9 and ex.position_gap <= 1e-12
    base = surface.to_shell_description()
    assert BRepCheck_Analyzer(make_solid(build_shell(base))).IsValid()
    fam = offset_family(surface)
    assert not fam.approximate.any() and len(fam.ruled_elements) == surface.info["ruled_elements"]
    for d in (0.1 * s, -0.1 * s):  # (the fillets' radius is 0.3 s: both offsets regular)
        off = fam.at(d)
        assert forward_error(off)[0] <= 1e-11
        desc = off.to_shell_description("offset")
        assert desc.is_closed and BRepCheck_Analyzer(build_shell(desc)).IsValid()
        assert offset_backward_error(base, desc, d, size, samples=400, seed=seed) <= 1e-11


@pytest.mark.parametrize("seed", [71, 72, 73])
def test_sphere_with_a_hole_is_exact_everywhere(seed):
    """A sphere with a cylindrical through hole as OCCT tessellates it (measured 71.0 %
    exact before the cylinder elements, 76.9 % with the gap limit of 1e-10 that OCCT's
    normals, consistent only to ~1e-7, exceed; 100 % now): the rims' LN crease curves
    stand off the cylinder pieces (R1) by the measured gap, within RULED_GAP, and the
    offsets are exact on all of the area within that gap."""
    from OCP.BRepCheck import BRepCheck_Analyzer

    from lnsurf_cad.checks import measure_ln
    from lnsurf_cad.ln.build import RULED_GAP, interpolate_ln
    from lnsurf_cad.ln.offset import forward_error, offset_family
    from lnsurf_cad.mesh import clean_mesh
    from lnsurf_cad.occ import build_shell

    mesh, (_R, _t, s) = _tessellated("sphere_with_hole", seed)
    surface = interpolate_ln(clean_mesh(mesh))
    assert surface.exact_area_share() == 1.0
    assert surface.info["ruled_elements"] > 0 and surface.info["ln_crease_edges"] > 0
    ex = measure_ln(surface)
    assert ex.g1_angle <= 1e-9 and ex.ln_angle <= 1e-9 and ex.normal_angle <= 1e-10
    fam = offset_family(surface)
    assert not fam.approximate.any()
    off = fam.at(0.03 * s)
    assert forward_error(off)[0] <= RULED_GAP  # (the rims' gap, see the docstring)
    assert BRepCheck_Analyzer(build_shell(off.to_shell_description("offset"))).IsValid()
