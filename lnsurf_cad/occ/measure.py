"""Independent measurements with OCCT: the backward distance of offset faces to the base.

Points are taken on the offset faces as OCCT evaluates them and projected by OCCT
(GeomAPI_ProjectPointOnSurf) onto the base sub-patch they came from; the distance must
be |d|.  Nothing of the core's offset formula is used, so this checks the whole chain.
"""

from __future__ import annotations

import numpy as np
from OCP.GeomAPI import GeomAPI_ProjectPointOnSurf
from OCP.gp import gp_Pnt


def _face_surface(block, f):
    from .shell import make_bspline_surface

    w = None if block.weights is None else block.weights[f]
    return make_bspline_surface(block.poles[f], w, block.layout)


def offset_backward_error(base_desc, offset_desc, distance: float, size: float,
                          samples: int = 200, seed: int = 0) -> float:
    """Max | dist(offset point, base) - |d| | / size over sampled offset points.

    Args:
        base_desc: shell description of the LN base (one face per sub-patch, element
            order, :mod:`lnsurf_cad.ln.shell`).
        offset_desc: description of its offset; every face names its element and
            sub-patch (``FaceBlock.element``, ``FaceBlock.part``).
        distance: the offset distance d.
        size: model size for the relative figure.
        samples: number of offset points.

    Returns:
        The maximum relative deviation.  The points are evaluated by OCCT on the offset
        faces (inside their trims) and projected by OCCT onto the base sub-patch they come
        from; projections outside that sub-patch's triangle are skipped.
    """
    (base_block,) = base_desc.blocks
    rng = np.random.default_rng(seed)
    sizes = np.array([b.n_faces for b in offset_desc.blocks])
    if sizes.sum() == 0 or base_block.n_faces == 0:
        raise ValueError("offset or base without faces")
    picks = rng.integers(0, sizes.sum(), size=samples)
    starts = np.concatenate([[0], np.cumsum(sizes)])
    xy = rng.random((samples, 2)) * 0.9 + 0.05
    worst = 0.0
    p = gp_Pnt()
    for g, (x, y) in zip(picks.tolist(), xy.tolist(), strict=True):
        b = int(np.searchsorted(starts, g, side="right") - 1)
        blk = offset_desc.blocks[b]
        f = g - starts[b]
        trimmed = blk.layout.degree_u == 4  # the translated planar faces: u + v <= 1
        if trimmed and x + y > 1:
            x, y = 1 - x, 1 - y
        _face_surface(blk, f).D0(x, y, p)
        base_face = 3 * int(blk.element[f]) + int(blk.part[f])
        proj = GeomAPI_ProjectPointOnSurf(p, _face_surface(base_block, base_face))
        if proj.NbPoints() == 0:
            continue
        u, v = proj.LowerDistanceParameters()
        if u < -1e-9 or v < -1e-9 or u + v > 1 + 1e-9:
            continue
        worst = max(worst, abs(proj.LowerDistance() - abs(distance)))
    return worst / size
