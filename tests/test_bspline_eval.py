"""The numpy B-spline evaluator used to sample CAD faces, against OCCT's own D1."""

import numpy as np
import pytest

pytest.importorskip("OCP", reason="OCP (cadquery-ocp) is not installed")

from lnsurf_cad.occ.sampling import OccShape, _occt_d1, bspline_bump_face, read_shape  # noqa: E402
from tests.test_convert import _data  # noqa: E402


@pytest.mark.parametrize("name", ["Ball.brep", "shell1.brep", "terrain.brep", "bump"])
def test_numpy_evaluation_matches_occt(name):
    shape = bspline_bump_face() if name == "bump" else read_shape(_data(name))
    faces = [f for f in OccShape(shape).faces if f.kind in ("bspline", "bezier")]
    assert faces and all(f._fast is not None for f in faces)
    rng = np.random.default_rng(5)
    for f in faces[:12]:
        a, b, c, d = f.surface.Bounds()
        g = rng.random((400, 2))
        uv = np.column_stack([a + (b - a) * g[:, 0], c + (d - c) * g[:, 1]])
        # knot values and the ends exactly
        ku, kv = f._fast.knots_u, f._fast.knots_v
        at_knots = np.column_stack([np.resize(ku, 40), np.resize(kv[::-1], 40)])
        uv = np.vstack([uv, at_knots, [[a, c], [b, d], [a, d], [b, c]]])
        for r, x in zip(_occt_d1(f.surface, uv), f.eval(uv), strict=True):
            assert np.abs(r - x).max() <= 1e-11 * max(1.0, np.abs(r).max())
    # rational faces are among them (Ball.brep's B-spline faces are rational)
    if name == "Ball.brep":
        assert any(f._fast.weights is not None for f in faces)
