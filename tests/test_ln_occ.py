"""LN base surfaces through OCCT: valid shells with shared edges, OCCT's own evaluation of the
faces equals the core's Bézier patches, closed meshes give solids, STEP round trip."""

import numpy as np
import pytest
from shapes import ellipsoid_patch, icosphere, mesh, random_similarity

import lnsurf_cad

pytest.importorskip("OCP")

from OCP.BRepCheck import BRepCheck_Analyzer  # noqa: E402
from OCP.BRepGProp import BRepGProp  # noqa: E402
from OCP.GProp import GProp_GProps  # noqa: E402
from OCP.TopAbs import TopAbs_EDGE, TopAbs_VERTEX  # noqa: E402
from OCP.TopExp import TopExp  # noqa: E402
from OCP.TopTools import TopTools_IndexedMapOfShape  # noqa: E402

from lnsurf_cad.occ import (  # noqa: E402
    build_shell,
    make_solid,
    read_step,
    to_build123d,
    to_cadquery,
    write_step,  # noqa: E402
)
from lnsurf_cad.occ.shell import evaluate_faces  # noqa: E402


def _count(shape, kind):
    m = TopTools_IndexedMapOfShape()
    TopExp.MapShapes_s(shape, kind, m)
    return m.Extent()


@pytest.mark.parametrize("seed", [7, 8])
def test_occt_faces_equal_core_patches(seed):
    V, F, N = ellipsoid_patch(8)
    s = lnsurf_cad.interpolate(mesh(V, F, N, random_similarity(seed)))
    desc = s.to_shell_description()
    shell = build_shell(desc)
    assert BRepCheck_Analyzer(shell).IsValid()
    # topology built from the mesh: shared edges and vertices, no sewing
    assert _count(shell, TopAbs_EDGE) == len(desc.edge_vertices)
    assert _count(shell, TopAbs_VERTEX) == len(desc.vertices)
    rst = np.random.default_rng(seed).dirichlet(np.ones(3), 15)
    uv = rst[:, 1:]  # (r, s, t) = (1-u-v, u, v)
    occ = evaluate_faces(shell, uv).reshape(s.n_elements, 3, len(uv), 3)
    core = s.evaluate(rst)
    assert np.abs(occ - core).max() <= 1e-12 * s.bbox_diagonal()


def test_closed_mesh_gives_closed_shell_and_solid(tmp_path):
    V, F, N = icosphere(2, 10.0)
    s = lnsurf_cad.interpolate(mesh(V, F, N))
    desc = s.to_shell_description()
    assert desc.is_closed
    shell = build_shell(desc)
    solid = make_solid(shell)
    assert BRepCheck_Analyzer(solid).IsValid()
    props = GProp_GProps()
    BRepGProp.VolumeProperties_s(solid, props)
    vol = props.Mass()
    assert abs(vol / (4 / 3 * np.pi * 1000) - 1) < 2e-3  # the LN sphere is close to the sphere
    # native CadQuery / build123d objects around the same shapes
    cq = to_cadquery(shell)
    b3 = to_build123d(shell)
    assert cq.isValid() and len(cq.Faces()) == desc.n_faces
    assert b3.is_valid and len(b3.faces()) == desc.n_faces
    path = tmp_path / "sphere.step"
    write_step([("base", shell)], path)
    (name, back), = read_step(path)
    assert name == "base" and _count(back, TopAbs_EDGE) == len(desc.edge_vertices)
    assert BRepCheck_Analyzer(back).IsValid()
