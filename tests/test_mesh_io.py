"""Reading, validating and writing meshes with vertex normals (lnsurf_cad.mesh)."""

from __future__ import annotations

import importlib.util
import os
import struct
from pathlib import Path

import numpy as np
import pytest

from lnsurf_cad import mesh as M
from lnsurf_cad.errors import InputError
from lnsurf_cad.mesh import (
    Mesh,
    edge_face_table,
    estimate_normals,
    mesh_edges,
    read_mesh,
    validate_mesh,
    write_obj,
    write_ply,
)
from lnsurf_cad.mesh.normals import NOTE_ESTIMATED

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "samples"


@pytest.fixture(scope="module")
def ms():
    """samples/make_samples.py imported as a module."""
    spec = importlib.util.spec_from_file_location("make_samples", SAMPLES / "make_samples.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def error_of(fn, *args, **kw) -> str:
    with pytest.raises(InputError) as info:
        fn(*args, **kw)
    msg = str(info.value)
    assert "\n" not in msg and "\r" not in msg, msg
    return msg


# A small spherical cap: centre (0,0,1) and a ring of 4 points on the unit sphere, so the
# exact normal of every vertex is its position.  Faces counter-clockwise from outside.
CAP_V = np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], dtype=float)
CAP_F = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1]])


def cap_obj(corner=lambda v, n: f"{v}//{n}", faces=CAP_F, extra="") -> str:
    """OBJ of the cap with the normals listed in REVERSED order (vn k+1 belongs to v 5-k),
    so a reader that pairs normals with vertices by index gets them wrong."""
    out = ["# cap"]
    out += [f"v {x} {y} {z}" for x, y, z in CAP_V]
    out += [f"vn {x} {y} {z}" for x, y, z in CAP_V[::-1]]
    for f in faces:
        out.append("f " + " ".join(corner(i + 1, 5 - i) for i in f))
    return "\n".join(out) + "\n" + extra


def cap_mesh(**kw) -> Mesh:
    return Mesh.from_arrays(CAP_V, CAP_F, normals=CAP_V, **kw)


# --------------------------------------------------------------------------- OBJ


def test_obj_v_vn_normals_attached_to_the_right_vertices(tmp_path):
    m = read_mesh(write(tmp_path, "cap.obj", cap_obj()))
    assert (m.n_vertices, m.n_faces) == (5, 4)
    np.testing.assert_array_equal(m.vertices, CAP_V)
    np.testing.assert_allclose(m.normals, CAP_V, atol=1e-15)
    np.testing.assert_array_equal(m.faces, CAP_F)
    assert not m.normals_estimated and m.split_quads == 0 and m.quads is None
    assert m.notes == ()
    assert m.source.endswith("cap.obj")
    np.testing.assert_array_equal(m.face_lines, [12, 13, 14, 15])
    np.testing.assert_array_equal(m.vertex_lines, [2, 3, 4, 5, 6])
    np.testing.assert_array_equal(m.normal_lines, [11, 10, 9, 8, 7])


def test_obj_v_vt_vn(tmp_path):
    text = cap_obj(lambda v, n: f"{v}/{(v % 3) + 1}/{n}", extra="")
    text = text.replace("# cap\n", "# cap\nvt 0 0\nvt 1 0\nvt 0 1\n")
    m = read_mesh(write(tmp_path, "cap.obj", text))
    np.testing.assert_allclose(m.normals, CAP_V, atol=1e-15)
    np.testing.assert_array_equal(m.faces, CAP_F)


def test_obj_negative_indices(tmp_path):
    # all v and vn lines come before the faces: v k is -(6-k), vn k is -(6-k)
    m = read_mesh(write(tmp_path, "cap.obj", cap_obj(lambda v, n: f"{v - 6}//{n - 6}")))
    np.testing.assert_allclose(m.normals, CAP_V, atol=1e-15)
    np.testing.assert_array_equal(m.faces, CAP_F)


def test_obj_negative_indices_are_relative_to_the_current_line(tmp_path):
    text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\nv 1 1 0.5\nf -3 -1 -2\n"
    m = read_mesh(write(tmp_path, "rel.obj", text))
    np.testing.assert_array_equal(m.faces, [[0, 1, 2], [1, 3, 2]])


def test_obj_corner_forms_mixed_give_the_same_mesh(tmp_path):
    forms = [lambda v, n: f"{v}//{n}", lambda v, n: f"{v}/1/{n}", lambda v, n: f"{v - 6}//{n - 6}"]
    lines = cap_obj().splitlines()[:11] + ["vt 0.5 0.5"]
    for k, f in enumerate(CAP_F):  # every face written differently (careful parser path)
        form = forms[k % 3]
        lines.append("f " + " ".join(form(i + 1, 5 - i) for i in f))
    m = read_mesh(write(tmp_path, "mixed.obj", "\n".join(lines) + "\n"))
    np.testing.assert_allclose(m.normals, CAP_V, atol=1e-15)
    np.testing.assert_array_equal(m.faces, CAP_F)


def test_obj_comments_continuations_and_ignored_statements(tmp_path):
    text = cap_obj().replace("f 1//5 2//4 3//3", "f 1//5 \\\n 2//4 3//3  # first face")
    text = "mtllib x.mtl\no cap\ng g1\ns 1\nusemtl red\n" + text + "l 1 2\n"
    m = read_mesh(write(tmp_path, "cap.obj", text))
    np.testing.assert_array_equal(m.faces, CAP_F)
    assert m.face_lines[0] == 17 and m.face_lines[1] == 19


def test_obj_without_normals_estimates_them(tmp_path):
    text = "".join(f"v {x} {y} {z}\n" for x, y, z in CAP_V)
    text += "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in CAP_F)
    m = read_mesh(write(tmp_path, "cap.obj", text), crease_angle=180)  # all smooth
    assert m.normals_estimated
    assert NOTE_ESTIMATED in m.notes
    np.testing.assert_allclose(m.normals[0], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(m.normals, axis=1), 1.0)
    # by default the cap's 90-degree dihedral angles (> 60) are creases: each face keeps
    # its own normal at the apex, and the summary says so
    m = read_mesh(write(tmp_path, "cap.obj", text))
    assert any(n.startswith("creases: 4 edges") for n in m.notes)
    apex = m.corner_normals[m.faces == 0]
    assert len(np.unique(np.round(apex, 12), axis=0)) == 4


def test_obj_quads_split_along_the_shorter_diagonal(tmp_path):
    # quad 0 (0,1,2,3): |v1-v3| = sqrt 2 < |v0-v2| = sqrt 10 -> (0,1,3), (1,2,3)
    # quad 1 (1,4,5,2): |v4-v2| = sqrt 5 < |v1-v5| = sqrt 17 -> (1,4,2), (4,5,2)
    text = (
        "v 0 0 0\nv 2 0 0\nv 3 1 0\nv 1 1 0\nv 5 0 0\nv 6 1 0\nv 4 2 0\n"
        "vn 0 0 1\n"
        "f 1//1 2//1 3//1 4//1\n"
        "f 2//1 5//1 6//1 3//1\n"
        "f 3//1 6//1 7//1\n"
    )
    m = read_mesh(write(tmp_path, "quads.obj", text))
    assert m.split_quads == 2 and m.n_quads == 2
    assert "2 quads split into triangles along the shorter diagonal" in m.notes
    np.testing.assert_array_equal(m.quads, [[0, 1, 2, 3], [1, 4, 5, 2]])
    np.testing.assert_array_equal(m.faces, [[0, 1, 3], [1, 2, 3], [1, 4, 2], [4, 5, 2], [2, 5, 6]])
    np.testing.assert_array_equal(m.face_quads, [0, 0, 1, 1, -1])
    np.testing.assert_array_equal(m.face_lines, [9, 9, 10, 10, 11])


def test_obj_vertex_with_two_different_normals_is_a_crease(tmp_path):
    """Per-corner normals (as CAD exporters write them): each face keeps its normal."""
    tilted = np.array([0.0, -0.6, 0.8])  # the apex of face 1 gets its own normal (vn 6)
    text = cap_obj().replace("f 1//5 3//3 4//2", "f 1//6 3//3 4//2") + "vn 0 -0.6 0.8\n"
    m = read_mesh(write(tmp_path, "two.obj", text))
    assert m.n_vertices == 5 and m.cleaned
    np.testing.assert_allclose(m.corner_normals[1, 0], tilted)
    np.testing.assert_allclose(m.corner_normals[0, 0], CAP_V[0])
    assert any(n.startswith("creases:") for n in m.notes)


def test_obj_vertex_with_two_different_normals_is_an_error_when_strict(tmp_path):
    text = cap_obj().replace("f 1//5 3//3 4//2", "f 1//4 3//3 4//2")  # v1 gets normal 4
    msg = error_of(read_mesh, write(tmp_path, "two.obj", text), strict=True)
    assert "vertex 0 (line 2) has different normals in different faces" in msg
    assert "normal 5 (line 11) in face 0 (line 12)" in msg
    assert "normal 4 (line 10) in face 1 (line 13)" in msg


def test_obj_same_normal_twice_through_different_vn_lines_is_fine(tmp_path):
    # vn 6 (after the faces: a forward reference) repeats vn 5, the normal of vertex 0
    text = cap_obj().replace("f 1//5 3//3 4//2", "f 1//6 3//3 4//2") + "vn 0 0 1\n"
    m = read_mesh(write(tmp_path, "two.obj", text))
    np.testing.assert_allclose(m.normals, CAP_V, atol=1e-15)


def test_obj_duplicate_positions_are_merged(tmp_path):
    # OBJ vertex 6 repeats the position (and normal) of vertex 2: the faces get joined
    text = cap_obj().replace("f 1//5 5//1 2//4", "f 1//5 5//1 6//4")
    text = text.replace("vn 0.0 -1.0 0.0", "v 1.0 0.0 0.0\nvn 0.0 -1.0 0.0")
    m = read_mesh(write(tmp_path, "dup.obj", text), strict=True)
    assert m.n_vertices == 5 and "1 duplicate vertex merged (same position)" in m.notes
    np.testing.assert_array_equal(m.faces, CAP_F)
    np.testing.assert_allclose(m.normals, CAP_V)
    m = read_mesh(write(tmp_path, "dup.obj", text))  # merged (position and normal agree)
    assert m.n_vertices == 5 and "1 duplicate vertex merged (same position)" in m.notes
    np.testing.assert_array_equal(m.faces, CAP_F)
    np.testing.assert_allclose(m.normals, CAP_V)


def test_obj_duplicate_positions_with_different_normals(tmp_path):
    text = cap_obj().replace("f 1//5 5//1 2//4", "f 1//5 5//1 6//5")
    text = text.replace("vn 0.0 -1.0 0.0", "v 1.0 0.0 0.0\nvn 0.0 -1.0 0.0")
    m = read_mesh(write(tmp_path, "dup.obj", text))  # joined, with a crease at vertex 1
    assert m.n_vertices == 5 and any(n.startswith("creases:") for n in m.notes)
    msg = error_of(read_mesh, write(tmp_path, "dup.obj", text), strict=True)
    assert "vertices 1 (line 3) and 5 (line 7) are at the same position" in msg


# --------------------------------------------------------------------------- PLY


@pytest.mark.parametrize("binary", [False, True])
def test_ply_round_trip(tmp_path, ms, binary):
    src = validate_mesh(ms.make_ellipsoid(level=2))
    path = tmp_path / "e.ply"
    write_ply(path, src, binary=binary)
    m = read_mesh(path)
    np.testing.assert_array_equal(m.vertices, src.vertices)
    np.testing.assert_array_equal(m.normals, src.normals)
    np.testing.assert_array_equal(m.faces, src.faces)
    assert (m.face_lines is not None) == (not binary)
    assert m.notes == ()


@pytest.mark.parametrize("binary", [False, True])
def test_ply_quads_round_trip(tmp_path, ms, binary):
    src = validate_mesh(ms.make_egg_quarter())
    path = tmp_path / "egg.ply"
    write_ply(path, src, binary=binary)
    m = read_mesh(path)
    assert m.split_quads == src.split_quads == 48
    np.testing.assert_array_equal(m.quads, src.quads)
    np.testing.assert_array_equal(m.faces, src.faces)
    np.testing.assert_array_equal(m.normals, src.normals)


def test_ply_mixed_triangles_and_quads_keep_face_order(tmp_path):
    mesh = Mesh.from_arrays(
        [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0]],
        [[0, 1, 2, 3], [1, 4, 2], [4, 5, 2]],
        normals=[[0, 0, 1]] * 6,
    )
    for binary in (True, False):
        write_ply(tmp_path / "mix.ply", mesh, binary=binary)
        m = read_mesh(tmp_path / "mix.ply")
        np.testing.assert_array_equal(m.faces, mesh.faces)
        np.testing.assert_array_equal(m.face_quads, [0, 0, -1, -1])


def test_ply_ascii_with_extra_properties(tmp_path):
    text = (
        "ply\nformat ascii 1.0\ncomment made by hand\n"
        "element vertex 5\nproperty float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty float nx\nproperty float ny\nproperty float nz\n"
        "element face 4\nproperty list uchar int vertex_indices\nproperty int flags\n"
        "end_header\n"
        + "".join(f"{x} {y} {z} 255 {x} {y} {z}\n" for x, y, z in CAP_V)
        + "".join(f"3 {a} {b} {c} 7\n" for a, b, c in CAP_F)
    )
    m = read_mesh(write(tmp_path, "cap.ply", text))
    np.testing.assert_array_equal(m.faces, CAP_F)
    np.testing.assert_allclose(m.normals, CAP_V)
    np.testing.assert_array_equal(m.vertex_lines, [16, 17, 18, 19, 20])
    np.testing.assert_array_equal(m.face_lines, [21, 22, 23, 24])


def test_ply_binary_big_endian_by_hand(tmp_path):
    head = (
        b"ply\nformat binary_big_endian 1.0\nelement vertex 5\n"
        b"property double x\nproperty double y\nproperty double z\n"
        b"property double nx\nproperty double ny\nproperty double nz\n"
        b"element face 4\nproperty list uchar uint vertex_indices\nend_header\n"
    )
    body = b"".join(struct.pack(">6d", *p, *p) for p in CAP_V)
    body += b"".join(struct.pack(">B3I", 3, *f) for f in CAP_F)
    p = tmp_path / "be.ply"
    p.write_bytes(head + body)
    m = read_mesh(p)
    np.testing.assert_array_equal(m.faces, CAP_F)
    np.testing.assert_array_equal(m.normals, CAP_V)


def test_ply_without_normals_estimates_them(tmp_path):
    text = (
        "ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\n"
        "property float z\nelement face 4\nproperty list uchar int vertex_indices\n"
        "end_header\n"
        + "".join(f"{x} {y} {z}\n" for x, y, z in CAP_V)
        + "".join(f"3 {a} {b} {c}\n" for a, b, c in CAP_F)
    )
    m = read_mesh(write(tmp_path, "cap.ply", text))
    assert m.normals_estimated and M.NOTE_ESTIMATED in m.notes


# --------------------------------------------------------------------------- STL


def write_stl(path: Path, v: np.ndarray, f: np.ndarray, ascii_: bool = False) -> Path:
    p = v[f]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    if ascii_:
        out = ["solid test"]
        for k in range(len(f)):
            out += [f"facet normal {n[k, 0]} {n[k, 1]} {n[k, 2]}", "outer loop"]
            out += [f"vertex {x!r} {y!r} {z!r}" for x, y, z in p[k].tolist()]
            out += ["endloop", "endfacet"]
        path.write_text("\n".join(out + ["endsolid test"]) + "\n")
    else:
        rec = np.zeros(len(f), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
        rec["n"], rec["v"] = n, p
        path.write_bytes(b"x" * 80 + struct.pack("<I", len(f)) + rec.tobytes())
    return path


@pytest.mark.parametrize("ascii_", [False, True])
def test_stl_normals_estimated_on_a_fine_sphere(tmp_path, ms, ascii_):
    pytest.importorskip("trimesh")
    v, f = ms.icosphere(4 if not ascii_ else 3)
    m = read_mesh(write_stl(tmp_path / "s.stl", 5.0 * v, f, ascii_))
    assert m.normals_estimated and NOTE_ESTIMATED in m.notes
    assert (m.n_vertices, m.n_faces) == (len(v), len(f))  # corners merged into vertices
    exact = m.vertices / np.linalg.norm(m.vertices, axis=1, keepdims=True)
    angle = np.degrees(np.arccos(np.clip((m.normals * exact).sum(axis=1), -1, 1)))
    assert angle.max() < (1.0 if not ascii_ else 2.0)


def test_stl_inward_closed_surface_is_turned_outward(tmp_path, ms):
    pytest.importorskip("trimesh")
    v, f = ms.icosphere(2)
    m = read_mesh(write_stl(tmp_path / "in.stl", v, f[:, ::-1]))
    assert f"{len(f)} faces re-oriented consistently" in m.notes
    assert (np.einsum("ij,ij->i", m.normals, m.vertices) > 0.99).all()


def test_sample_bump_stl():
    pytest.importorskip("trimesh")
    m = read_mesh(SAMPLES / "bump.stl")
    assert m.normals_estimated and (m.n_vertices, m.n_faces) == (45, 64)


# --------------------------------------------------------------------------- geometry


def test_estimate_normals_is_angle_weighted():
    # vertex 0 has one 90-degree face (normal +z) and two 45-degree faces (normal -x):
    # angle weighting gives (pi/2) z + (pi/4 + pi/4) (-x), i.e. 45 degrees between them
    # (face-count weighting would give 2 (-x) + z instead)
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, -1], [0, 1, -1]], dtype=float)
    f = np.array([[0, 1, 2], [0, 2, 4], [0, 4, 3]])
    n = estimate_normals(v, f)
    np.testing.assert_allclose(n[0], [-(0.5**0.5), 0, 0.5**0.5], atol=1e-15)
    assert estimate_normals(v, f[:0]).shape == (5, 3)


def test_mesh_edges_conventions():
    f = np.array([[0, 1, 2], [2, 1, 3]])
    edges, fe, fwd, cnt = mesh_edges(f)
    np.testing.assert_array_equal(edges, [[0, 1], [0, 2], [1, 2], [1, 3], [2, 3]])
    np.testing.assert_array_equal(cnt, [1, 1, 2, 1, 1])
    for i in range(2):
        for k in range(3):
            a, b = f[i, (k + 1) % 3], f[i, (k + 2) % 3]
            e = edges[fe[i, k]]
            assert sorted((a, b)) == list(e)
            assert fwd[i, k] == ((a, b) == tuple(e))
    np.testing.assert_array_equal(
        edge_face_table(fe, len(edges)), [[0, -1], [0, -1], [0, 1], [1, -1], [1, -1]]
    )


def test_python_bfs_fallback_matches_scipy(ms):
    v, f = ms.icosphere(3)
    e, fe, fwd, cnt = mesh_edges(f)
    _, g1, g2, _ = M._interior_pairs(fe, fwd, cnt)
    a = M._bfs_forest(len(f), g1, g2)
    b = M._bfs_forest_python(len(f), g1, g2)
    assert (a < 0).sum() == (b < 0).sum() == 1 and a[0] == b[0] == -1


def test_validate_without_scipy_fixes_orientation(monkeypatch, ms):
    monkeypatch.setattr(M, "_bfs_forest", M._bfs_forest_python)
    v, f = ms.icosphere(2)
    rng = np.random.default_rng(1)
    flip = rng.random(len(f)) < 0.4
    g = f.copy()
    g[flip] = g[flip][:, ::-1]
    m = validate_mesh(Mesh.from_arrays(v, g, normals=v))
    # reversed (c, b, a) re-oriented by swapping two corners: (c, a, b), a rotation of f
    np.testing.assert_array_equal(m.faces[flip], np.roll(f[flip], 1, axis=1))
    np.testing.assert_array_equal(m.faces[~flip], f[~flip])
    assert f"{int(flip.sum())} faces re-oriented consistently" in m.notes
    p = v[m.faces]
    nrm = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    assert (np.einsum("ij,ij->i", nrm, p.mean(axis=1)) > 0).all()


# --------------------------------------------------------------------------- validation


def test_inconsistent_orientation_is_fixed_and_noted(tmp_path):
    faces = CAP_F.copy()
    faces[2] = faces[2][::-1]
    m = read_mesh(write(tmp_path, "cap.obj", cap_obj(faces=faces)))
    assert "1 face re-oriented consistently" in m.notes
    np.testing.assert_array_equal(np.sort(m.faces, axis=1), np.sort(CAP_F, axis=1))
    edges, fe, fwd, cnt = mesh_edges(m.faces)
    _, _, _, same = M._interior_pairs(fe, fwd, cnt)
    assert not same.any()


def test_all_faces_against_the_normals_are_flipped():
    m = validate_mesh(Mesh.from_arrays(CAP_V, CAP_F[:, ::-1], normals=CAP_V))
    assert "4 faces re-oriented consistently" in m.notes
    p = CAP_V[m.faces]
    nrm = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    assert (np.einsum("ij,ij->i", nrm, p.mean(axis=1)) > 0).all()


def test_quads_follow_their_flipped_triangles():
    v = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0]]
    m = validate_mesh(Mesh.from_arrays(v, [[0, 3, 2, 1], [1, 2, 4]], normals=[[0, 0, 1]] * 5))
    assert "3 faces re-oriented consistently" in m.notes
    np.testing.assert_array_equal(m.quads, [[1, 2, 3, 0]])


def test_validate_is_idempotent_and_keeps_unused_vertices():
    v = np.vstack([CAP_V, [[5, 5, 5]]])
    n = np.vstack([CAP_V, [[0, 0, 0]]])  # the unused vertex may have any normal
    m = validate_mesh(Mesh.from_arrays(v, CAP_F[:, ::-1], normals=2 * n))
    assert m.n_vertices == 6 and "1 unused vertex ignored" in m.notes
    assert "5 normals not of unit length, normalised" in m.notes
    m2 = validate_mesh(m)
    assert m2.notes == m.notes
    np.testing.assert_array_equal(m2.faces, m.faces)
    assert m.bbox_diagonal() == pytest.approx(np.sqrt(4 + 4 + 1))


def test_moebius_strip_is_not_orientable():
    n = 12
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    top = np.stack(
        [np.cos(t) * (3 + np.cos(t / 2)), np.sin(t) * (3 + np.cos(t / 2)), np.sin(t / 2)], 1
    )
    bot = np.stack(
        [np.cos(t) * (3 - np.cos(t / 2)), np.sin(t) * (3 - np.cos(t / 2)), -np.sin(t / 2)], 1
    )
    v = np.vstack([top, bot])
    faces = []
    for i in range(n):
        j = (i + 1) % n
        a, b = i, n + i
        c, d = (j, n + j) if j else (n + j, j)  # the half twist swaps the sides
        faces += [[a, b, d], [a, d, c]]
    msg = error_of(validate_mesh, Mesh.from_arrays(v, faces))
    assert "not orientable" in msg and "edge (" in msg


def test_lemma5_parallel_normals_on_a_non_perpendicular_edge(tmp_path):
    """No LN edge exists (Lemma 5): refused with --strict-input, else a Hermite edge."""
    text = "v 0 0 0\nv 1 0 0\nv 0 1 0.5\nvn 0 0 1\nf 1//1 2//1 3//1\n"
    assert read_mesh(write(tmp_path, "l5.obj", text)).n_faces == 1
    msg = error_of(read_mesh, write(tmp_path, "l5.obj", text), strict=True)
    assert "edge (0, 2) (vertex lines 1, 3)" in msg
    assert "no LN boundary curve exists (Jüttler–Sampoli Lemma 5)" in msg


def test_parallel_normals_on_a_perpendicular_edge_are_fine():
    m = validate_mesh(
        Mesh.from_arrays([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], normals=[[0, 0, 1]] * 3)
    )
    assert m.n_faces == 1


def test_normal_against_its_faces(tmp_path):
    text = cap_obj().replace("vn 0.0 1.0 0.0", "vn 0.0 -1.0 0.0")  # normal of vertex 2
    path = write(tmp_path, "against.obj", text)
    msg = error_of(lambda p: read_mesh(p, strict=True), path)
    assert msg.split(": ", 1)[1].startswith("vertex 2 (line 4, normal line 9): normal")
    assert "points against all 2 adjacent faces" in msg
    # by default it is replaced by an estimate from the faces, and the note says where
    notes = read_mesh(path).notes
    assert any(n.startswith("1 given normal more than 90°") and "vertex 2 (line 4, normal "
               "line 9)" in n for n in notes), notes


# --------------------------------------------------------------------------- bad input


def test_missing_file(tmp_path):
    msg = error_of(read_mesh, tmp_path / "nope.obj")
    assert "nope.obj: file not found" in msg


def test_directory_and_unknown_format(tmp_path):
    assert "is a directory" in error_of(read_mesh, tmp_path)
    assert "unsupported mesh format '.xyz'" in error_of(read_mesh, write(tmp_path, "a.xyz", "1"))


def test_garbage_files(tmp_path):
    rng = np.random.default_rng(0)
    junk = rng.integers(0, 256, 3000, dtype=np.uint8).tobytes()
    for name, expect in [
        ("g.obj", "not a text OBJ file"),
        ("g.ply", "not a PLY file"),
        ("g.stl", ""),
    ]:
        if name.endswith(".stl"):
            pytest.importorskip("trimesh")
        (tmp_path / name).write_bytes(junk)
        msg = error_of(read_mesh, tmp_path / name)
        assert name in msg and expect in msg
    msg = error_of(read_mesh, write(tmp_path, "t.obj", "hello world\nthis is not a mesh\n"))
    assert "no vertices" in msg
    msg = error_of(read_mesh, write(tmp_path, "t.ply", "ply\nformat ascii 1.0\nelement vertex 1"))
    assert "no 'end_header'" in msg


def test_empty_meshes(tmp_path):
    assert "mesh is empty: no vertices" in error_of(
        read_mesh, write(tmp_path, "e.obj", "# nothing\n")
    )
    assert "mesh is empty: no faces" in error_of(
        read_mesh, write(tmp_path, "e.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    )
    assert "no faces" in error_of(validate_mesh, Mesh.from_arrays(CAP_V, []))
    assert "no vertices" in error_of(validate_mesh, Mesh.from_arrays([], []))


def test_nan_coordinate(tmp_path):
    text = cap_obj().replace("v 0.0 1.0 0.0", "v nan 1.0 0.0")
    msg = error_of(read_mesh, write(tmp_path, "nan.obj", text))
    assert "vertex 2 (line 4): coordinate is not finite (nan, 1, 0)" in msg


def test_nan_normal(tmp_path):
    text = cap_obj().replace("vn 0.0 1.0 0.0", "vn 0.0 inf 0.0")
    msg = error_of(read_mesh, write(tmp_path, "nan.obj", text))
    assert "vertex 2 (line 4, normal line 9): normal is not finite" in msg


def test_zero_normal(tmp_path):
    text = cap_obj().replace("vn 1.0 0.0 0.0", "vn 0 0 0")
    msg = error_of(read_mesh, write(tmp_path, "zero.obj", text))
    assert "vertex 1 (line 3, normal line 10): zero-length normal" in msg


def test_index_out_of_range_names_the_file_line(tmp_path):
    text = cap_obj().replace("f 1//5 4//2 5//1", "f 1//5 4//2 99//1")
    msg = error_of(read_mesh, write(tmp_path, "oor.obj", text))
    assert "face 2 (line 14): vertex index 99 out of range (file has 5 vertices)" in msg
    text = cap_obj().replace("f 1//5 4//2 5//1", "f 1//5 4//2 5//0")
    msg = error_of(read_mesh, write(tmp_path, "oor.obj", text))
    assert "face 2 (line 14): normal index 0 is invalid" in msg
    text = cap_obj().replace("f 1//5 4//2 5//1", "f 1//5 4//2 -9//1")
    msg = error_of(read_mesh, write(tmp_path, "oor.obj", text))
    assert "face 2 (line 14): vertex index -9 out of range (only 5 vertices before it)" in msg
    msg = error_of(validate_mesh, Mesh(CAP_V, CAP_V, [[0, 1, 2], [0, 2, 7]]))
    assert "face 1: vertex index 7 out of range (mesh has 5 vertices)" in msg
    msg = error_of(Mesh.from_arrays, CAP_V, [[0, 1, 2], [0, 2, 3, 9]])
    assert "face 1: vertex index 9 out of range" in msg


def test_ply_index_out_of_range_and_polygon_size(tmp_path):
    head = (
        "ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\n"
        "property float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n"
    )
    body = "".join(f"{x} {y} {z}\n" for x, y, z in CAP_V)
    msg = error_of(read_mesh, write(tmp_path, "a.ply", head + body + "3 0 1 2\n3 0 2 42\n"))
    assert "face 1 (line 16): vertex index 42 out of range (file has 5 vertices)" in msg
    msg = error_of(read_mesh, write(tmp_path, "b.ply", head + body + "3 0 1 2\n5 0 1 2 3 4\n"))
    assert "face 1 (line 16): polygon with 5 sides" in msg
    msg = error_of(read_mesh, write(tmp_path, "c.ply", head + body + "3 0 1 2\n"))
    assert "ends early" in msg


def test_repeated_vertex(tmp_path):
    text = cap_obj().replace("f 1//5 4//2 5//1", "f 1//5 4//2 4//2")
    m = read_mesh(write(tmp_path, "rep.obj", text))
    assert m.n_faces == 3 and "1 degenerate face (its corners coincide) removed" in m.notes
    msg = error_of(read_mesh, write(tmp_path, "rep.obj", text), strict=True)
    assert "face 2 (line 14): vertex 3 appears twice (degenerate triangle)" in msg


def test_zero_area_face(tmp_path):
    text = "v 0 0 0\nv 1 0 0\nv 2 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 4//1 2//1\nf 1//1 2//1 3//1\n"
    m = read_mesh(write(tmp_path, "flat.obj", text))
    assert m.n_faces == 1 and "1 zero-area face removed" in m.notes
    assert "1 unused vertex removed" not in m.notes  # the vertex of the removed face
    msg = error_of(read_mesh, write(tmp_path, "flat.obj", text), strict=True)
    assert "face 1 (line 7): zero area" in msg


def test_duplicate_face():
    m = M.clean_mesh(Mesh.from_arrays(CAP_V, [[0, 1, 2], [1, 2, 0], [2, 1, 0]], CAP_V))
    assert m.n_faces == 1 and "2 duplicate faces removed" in m.notes  # either orientation
    msg = error_of(validate_mesh, Mesh.from_arrays(CAP_V, [[0, 1, 2], [1, 2, 0]]))
    assert "face 1 has the same three vertices as face 0" in msg


def test_non_manifold_edge(tmp_path):
    text = cap_obj(faces=[[0, 1, 2], [0, 2, 3], [2, 0, 4]])
    m = read_mesh(write(tmp_path, "nm.obj", text))  # three sheets along edge (0, 2)
    assert m.n_faces == 3 and m.n_vertices == 9
    assert any("1 non-manifold edge" in n and "split into manifold sheets" in n
               for n in m.notes)
    edges, _, _, counts = mesh_edges(m.faces)
    assert counts.max() == 1  # no face shares an edge any more
    msg = error_of(read_mesh, write(tmp_path, "nm.obj", text), strict=True)
    assert "edge (0, 2) (vertex lines 2, 4) is shared by 3 faces" in msg
    assert "face 0 (line 12), face 1 (line 13), face 2 (line 14)" in msg
    assert "non-manifold" in msg


def test_polygon_with_five_sides(tmp_path):
    text = cap_obj() + "f 1//5 2//4 3//3 4//2 5//1\n"
    msg = error_of(read_mesh, write(tmp_path, "penta.obj", text))
    assert "face 4 (line 16): polygon with 5 sides (only triangles and quads" in msg
    assert "face 0: polygon with 5 sides" in error_of(Mesh.from_arrays, CAP_V, [[0, 1, 2, 3, 4]])


def test_unreadable_numbers(tmp_path):
    text = cap_obj().replace("v 0.0 1.0 0.0", "v 0.0 abc 0.0")
    msg = error_of(read_mesh, write(tmp_path, "bad.obj", text))
    assert "line 4: 'v' needs 3 numbers" in msg
    text = cap_obj().replace("f 1//5 4//2 5//1", "f 1//5 4//x 5//1")
    msg = error_of(read_mesh, write(tmp_path, "bad.obj", text))
    assert "face 2 (line 14): cannot read corner '4//x'" in msg


def test_vertex_without_normal_when_others_have_one(tmp_path):
    text = cap_obj().replace("f 1//5 4//2 5//1", "f 1//5 4//2 5")
    text = text.replace("f 1//5 5//1 2//4", "f 1//5 5 2//4")
    msg = error_of(read_mesh, write(tmp_path, "mix.obj", text))
    assert "vertex 4 (line 6) has no normal" in msg


def test_bad_arrays():
    assert "(N, 3)" in error_of(Mesh.from_arrays, [[0, 0]], [[0, 0, 0]])
    assert "not an integer" in error_of(Mesh, CAP_V, CAP_V, [[0, 1, 2.5]])


# --------------------------------------------------------------------------- writing


def test_write_obj_round_trip_is_exact_and_atomic(tmp_path, ms):
    src = validate_mesh(ms.make_egg_quarter())
    path = tmp_path / "egg.obj"
    path.write_text("old content")
    write_obj(path, src, comment="egg\nsecond line")
    assert sorted(os.listdir(tmp_path)) == ["egg.obj"]  # no temporary file left
    text = path.read_text()
    assert text.startswith("# egg\n# second line\nv ")
    assert sum(1 for s in text.splitlines() if s.startswith("f ")) == 48  # quads kept
    m = read_mesh(path)
    np.testing.assert_array_equal(m.vertices, src.vertices)
    np.testing.assert_array_equal(m.normals, src.normals)
    np.testing.assert_array_equal(m.faces, src.faces)
    write_obj(path, src, keep_quads=False)
    assert read_mesh(path).split_quads == 0


def test_failed_write_leaves_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "cap.obj"
    path.write_text("old")

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(M.os, "replace", boom)
    with pytest.raises(OSError):
        write_obj(path, cap_mesh())
    assert path.read_text() == "old" and os.listdir(tmp_path) == ["cap.obj"]


# --------------------------------------------------------------------------- samples


def test_sample_files_exist_and_are_valid():
    expected = {
        "sphere_octant.obj": (45, 64, 0),
        "ellipsoid.ply": (642, 1280, 0),
        "ellipsoid_octant.obj": (66, 100, 0),
        "egg_quarter.obj": (63, 96, 48),
        "torus_patch.obj": (91, 144, 0),
    }
    for name, (nv, nf, nq) in expected.items():
        path = SAMPLES / name
        assert path.stat().st_size < 60_000
        m = read_mesh(path)
        assert (m.n_vertices, m.n_faces, m.split_quads) == (nv, nf, nq), name
        assert not m.normals_estimated
        np.testing.assert_allclose(np.linalg.norm(m.normals, axis=1), 1.0, atol=1e-15)


def test_sample_normals_are_exact(ms):
    s = read_mesh(SAMPLES / "sphere_octant.obj")
    np.testing.assert_allclose(np.linalg.norm(s.vertices, axis=1), 10.0, rtol=1e-15)
    np.testing.assert_allclose(s.normals, s.vertices / 10.0, atol=1e-15)
    assert (s.vertices >= 0).all()
    a = np.array(ms.ELLIPSOID_AXES)
    for name in ("ellipsoid.ply", "ellipsoid_octant.obj"):
        e = read_mesh(SAMPLES / name)
        np.testing.assert_allclose(((e.vertices / a) ** 2).sum(axis=1), 1.0, rtol=1e-14)
        g = e.vertices / a**2
        np.testing.assert_allclose(e.normals, g / np.linalg.norm(g, axis=1)[:, None], atol=1e-15)
    t = read_mesh(SAMPLES / "torus_patch.obj")
    c = t.vertices.copy()
    ring = np.hypot(c[:, 0], c[:, 1])
    np.testing.assert_allclose(np.hypot(ring - 10.0, c[:, 2]), 3.0, rtol=1e-14)
    tube = np.stack([c[:, 0] * (1 - 10 / ring), c[:, 1] * (1 - 10 / ring), c[:, 2]], 1) / 3
    np.testing.assert_allclose(t.normals, tube, atol=1e-14)
    assert (t.normals[:, 2] ** 2 < np.sin(np.radians(60)) ** 2).all()  # K > 0 region


def test_sample_triangles_are_well_shaped(ms):
    for name in (
        "sphere_octant.obj",
        "ellipsoid.ply",
        "ellipsoid_octant.obj",
        "egg_quarter.obj",
        "torus_patch.obj",
    ):
        m = read_mesh(SAMPLES / name)
        angle, ratio = ms.mesh_quality(m.vertices, m.faces)
        assert angle > 30 and ratio < 2, name


def test_make_samples_writes_the_same_files(tmp_path, ms):
    # same meshes as the committed files (not necessarily the same bytes: sin/cos may differ
    # in the last bit between numpy builds)
    ms.write_samples(tmp_path)
    names = ["sphere_octant.obj", "ellipsoid.ply", "ellipsoid_octant.obj", "egg_quarter.obj"]
    names += ["torus_patch.obj"]
    for name in names:
        new, old = read_mesh(tmp_path / name), read_mesh(SAMPLES / name)
        np.testing.assert_array_equal(new.faces, old.faces)
        np.testing.assert_allclose(new.vertices, old.vertices, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(new.normals, old.normals, rtol=1e-14, atol=1e-14)
        assert new.notes == old.notes
    assert (tmp_path / "bump.stl").stat().st_size == (SAMPLES / "bump.stl").stat().st_size


def test_given_normal_against_a_face_is_replaced_and_reported(tmp_path):
    """A given normal more than 90° from one of its faces (a CAD surface's singular point)
    folds every G¹ interpolant there: it is replaced by an estimate, and the note says so."""
    from lnsurf_cad.mesh import read_mesh

    src = read_mesh(os.path.join(SAMPLES, "ellipsoid_octant.obj"), validate=False)
    n = src.normals.copy()
    v = int(src.faces[len(src.faces) // 2, 0])
    n[v] = -n[v] + 0.1 * np.cross(n[v], [0.3, 0.5, 0.8])  # turned by about 170°
    path = tmp_path / "flipped.obj"
    n = n / np.linalg.norm(n, axis=1)[:, None]
    lines = ["v " + " ".join(repr(float(x)) for x in p) for p in src.vertices]
    lines += ["vn " + " ".join(repr(float(x)) for x in q) for q in n]
    lines += [f"f {a + 1}//{a + 1} {b + 1}//{b + 1} {c + 1}//{c + 1}" for a, b, c in src.faces]
    path.write_text("\n".join(lines) + "\n")
    mesh = read_mesh(path)
    note = [x for x in mesh.notes if "more than 90°" in x]
    assert len(note) == 1 and note[0].startswith("1 given normal") and f"vertex {v}" in note[0]
    cn = mesh.face_corner_normals()
    at = mesh.faces == v
    assert np.all(cn[at] @ src.normals[v] > 0.99)  # back to the surface's side
    assert np.all(cn[~at] == n[mesh.faces[~at]])


def test_only_the_normals_facing_away_are_replaced(tmp_path):
    """The replacement of normals facing away from a face must leave every other given
    normal exact, also one that is steep (75° from a face) but within 90° of all."""
    from lnsurf_cad.mesh import read_mesh

    src = read_mesh(os.path.join(SAMPLES, "ellipsoid_octant.obj"), validate=False)
    n = src.normals / np.linalg.norm(src.normals, axis=1)[:, None]
    F, V = src.faces, src.vertices
    v = int(F[len(F) // 2, 0])
    n[v] = -n[v]
    # an interior vertex far from v, its normal tilted to 75° from one of its faces
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    fn /= np.linalg.norm(fn, axis=1)[:, None]
    ring = [u for u in range(len(V)) if u != v and not np.isin(F[np.any(F == u, axis=1)],
                                                              v).any()]
    steep = None
    for u in ring:
        faces_u = np.nonzero(np.any(F == u, axis=1))[0]
        if len(faces_u) < 5:
            continue
        f0 = faces_u[0]
        t = np.cross(fn[f0], np.cross(n[u], fn[f0]))
        t /= np.linalg.norm(t)
        cand = np.cos(np.radians(75)) * fn[f0] + np.sin(np.radians(75)) * t
        if (fn[faces_u] @ cand).min() > 0.02:  # within 90° of all its faces
            steep, n[u] = u, cand
            break
    assert steep is not None
    path = tmp_path / "steep.obj"
    lines = ["v " + " ".join(repr(float(x)) for x in p) for p in V]
    lines += ["vn " + " ".join(repr(float(x)) for x in q) for q in n]
    lines += [f"f {a + 1}//{a + 1} {b + 1}//{b + 1} {c + 1}//{c + 1}" for a, b, c in F]
    path.write_text("\n".join(lines) + "\n")
    mesh = read_mesh(path)
    assert any(x.startswith("1 given normal more than 90°") for x in mesh.notes)
    cn = mesh.face_corner_normals()
    assert np.all(cn[mesh.faces == steep] == n[steep])
    assert np.all(cn[mesh.faces != v] == n[mesh.faces[mesh.faces != v]])
