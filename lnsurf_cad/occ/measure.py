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


def _plane(pf):
    from OCP.Geom import Geom_Plane
    from OCP.gp import gp_Ax3, gp_Dir

    u, v = np.asarray(pf.axes, float)
    return Geom_Plane(gp_Ax3(gp_Pnt(*np.asarray(pf.origin, float)), gp_Dir(*np.cross(u, v)),
                             gp_Dir(*u)))


def _base_index(block, sub_patch: int) -> int:
    """Position of sub-patch 3·element + l among the base block's faces (faces of planar
    regions are not in the block)."""
    key = 3 * np.asarray(block.element) + np.asarray(block.part)
    if len(key) > sub_patch and key[sub_patch] == sub_patch:
        return sub_patch
    return int(np.searchsorted(key, sub_patch))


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
    base_block = next((b for b in base_desc.blocks if b.n_faces), None)
    base_planes = {int(e): pf for pf in base_desc.planar_faces for e in pf.element}
    rng = np.random.default_rng(seed)
    sizes = np.array([b.n_faces for b in offset_desc.blocks] + [len(offset_desc.planar_faces)])
    if sizes.sum() == 0:
        raise ValueError("offset without faces")
    picks = rng.integers(0, sizes.sum(), size=samples)
    starts = np.concatenate([[0], np.cumsum(sizes)])
    xy = rng.random((samples, 2)) * 0.9 + 0.05
    worst = 0.0
    p = gp_Pnt()
    for g, (x, y) in zip(picks.tolist(), xy.tolist(), strict=True):
        b = int(np.searchsorted(starts, g, side="right") - 1)
        f = g - starts[b]
        if b == len(offset_desc.blocks):  # a plane face: at a point over one of its elements
            pf = offset_desc.planar_faces[f]
            i = int(rng.integers(len(pf.element)))
            surf, base = _plane(pf), _plane(base_planes[int(pf.element[i])])
            w = np.array([x, y, 1.0]) / (x + y + 1.0)
            uv = pf.to_uv(w @ pf.triangles[i])
            surf.D0(float(uv[0]), float(uv[1]), p)
            proj = GeomAPI_ProjectPointOnSurf(p, base)
            if proj.NbPoints():
                worst = max(worst, abs(proj.LowerDistance() - abs(distance)))
            continue
        blk = offset_desc.blocks[b]
        trimmed = blk.layout.degree_u == 4  # the translated planar faces: u + v <= 1
        if trimmed and x + y > 1:
            x, y = 1 - x, 1 - y
        if blk.pcurve_conic is not None:  # trimmed by arcs: a point of their corners' hull
            corners = np.where(blk.loop_forward[f][:, None], blk.pcurve_uv[f, :, 0],
                               blk.pcurve_uv[f, :, 1])
            w = 0.1 + 0.7 * rng.dirichlet(np.ones(len(corners)))
            x, y = (w @ corners).tolist()
        _face_surface(blk, f).D0(x, y, p)
        # a face of one sub-patch, or of a whole element (the cylinder faces): the base
        # sub-patch its point projects into
        parts = [int(blk.part[f])] if blk.part is not None else [0, 1, 2]
        dist = [_projected_distance(p, base_block, 3 * int(blk.element[f]) + k) for k in parts]
        dist = [x for x in dist if x is not None]
        if dist:
            worst = max(worst, abs(min(dist) - abs(distance)))
    return worst / size


def _projected_distance(p, base_block, base_face: int):
    """Distance from p to base sub-patch ``base_face`` where p projects inside its
    triangle, else None."""
    proj = GeomAPI_ProjectPointOnSurf(p, _face_surface(base_block, _base_index(
        base_block, base_face)))
    if proj.NbPoints() == 0:
        return None
    u, v = proj.LowerDistanceParameters()
    if u < -1e-9 or v < -1e-9 or u + v > 1 + 1e-9:
        return None
    return proj.LowerDistance()


def solid_volume(shape) -> tuple[float, bool]:
    """(volume by OCCT's adaptive integration over the faces, BRepCheck validity) of a
    solid."""
    from OCP.BRepCheck import BRepCheck_Analyzer
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    props = GProp_GProps()
    BRepGProp.VolumeProperties_s(shape, props, 1e-10)
    return float(props.Mass()), bool(BRepCheck_Analyzer(shape).IsValid())
