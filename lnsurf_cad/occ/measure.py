"""Independent measurements with OCCT: the backward distance of offset faces to the base.

Points are taken on the offset faces as OCCT evaluates them and projected by OCCT
(GeomAPI_ProjectPointOnSurf) onto the base sub-patch they came from; the distance must
be |d|.  Nothing of the core's offset formula is used, so this checks the whole chain.
"""

from __future__ import annotations

import numpy as np
from OCP.BRep import BRep_Tool
from OCP.GeomAPI import GeomAPI_ProjectPointOnSurf
from OCP.gp import gp_Pnt
from OCP.TopAbs import TopAbs_FACE
from OCP.TopExp import TopExp_Explorer
from OCP.TopoDS import TopoDS


def _faces(shape):
    out = []
    exp = TopExp_Explorer(shape, TopAbs_FACE)
    while exp.More():
        out.append(BRep_Tool.Surface_s(TopoDS.Face_s(exp.Current())))
        exp.Next()
    return out


def offset_backward_error(base_shape, offset_shape, distance: float, size: float,
                          samples: int = 200, seed: int = 0) -> float:
    """Max | dist(offset point, base) - |d| | / size over sampled offset points.

    Args:
        base_shape: OCCT shell of the LN base (one face per sub-patch, element order).
        offset_shape: OCCT shell of its offset (two faces per sub-patch, same order).
        distance: the offset distance d.
        size: model size for the relative figure.
        samples: number of offset points.

    Returns:
        The maximum relative deviation; points whose projection falls outside the base
        sub-patch's triangle (u, v >= 0, u + v <= 1) are skipped.
    """
    base = _faces(base_shape)
    off = _faces(offset_shape)
    if len(off) != 2 * len(base) or not base:
        raise ValueError("offset shell does not match its base (2 faces per sub-patch)")
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, len(off), size=samples)
    xy = rng.random((samples, 2)) * 0.9 + 0.05
    worst = 0.0
    p = gp_Pnt()
    for f, (x, y) in zip(picks.tolist(), xy.tolist(), strict=True):
        off[f].D0(x, y, p)
        proj = GeomAPI_ProjectPointOnSurf(p, base[f // 2])
        if proj.NbPoints() == 0:
            continue
        u, v = proj.LowerDistanceParameters()
        if u < -1e-9 or v < -1e-9 or u + v > 1 + 1e-9:
            continue
        worst = max(worst, abs(proj.LowerDistance() - abs(distance)))
    return worst / size
