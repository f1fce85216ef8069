"""LN surface → kernel-neutral shell description (one trimmed (4,4) face per sub-patch).

Each quartic triangular sub-patch is rewritten without loss as a tensor-product Bézier
surface of bidegree (4, 4) over [0, 1]² with (r, s, t) = (1 - u - v, u, v), trimmed to
the triangle u ≥ 0, v ≥ 0, u + v ≤ 1 by three straight pcurves:

* v = 0 from (0, 0) to (1, 0): the outer mesh edge (r-vertex → s-vertex), shared with the
  neighbouring element;
* u + v = 1 from (1, 0) to (0, 1): the inner edge s-vertex → centre;
* u = 0 from (0, 1) to (0, 0): the inner edge centre → r-vertex.

Vertices: the mesh vertices, then one centre vertex per element.  Edges: the mesh edges
(their exact cubics, degree-elevated to quartics so that every edge has the same
layout), then three inner edges per element (corner k → centre).
"""

from __future__ import annotations

import numpy as np

from ..bernstein import elevate_curve, idx, tri_to_tensor_matrix
from ..faces import BSplineLayout, FaceBlock, PlanarFace, ShellDescription, compact, name_elements


def ln_shell_description(surface, name: str = "base") -> ShellDescription:
    """Shell description of an :class:`~lnsurf_cad.ln.surface.LNSurface`."""
    V = surface.vertices
    T = surface.n_elements
    E = len(surface.edges)
    nV = len(V)
    centres = surface.patches[:, 0, idx(4, 0, 0, 4)]
    vertices = np.concatenate([V, centres])

    # inner edge of element t at corner k: id E + 3t + k, from faces[t, k] to centre t;
    # its poles are b^(l)_{0,4-j,j}, j = 0..4, of the sub-patch l whose s-vertex is corner
    # k, i.e. l = (k + 1) % 3.
    inner_idx = np.array([idx(4, 0, 4 - j, j) for j in range(5)])
    ks = np.arange(3)
    inner_poles = surface.patches[:, (ks + 1) % 3][:, :, inner_idx]  # (T, 3, 5, 3)
    outer_poles = elevate_curve(surface.edge_cubics)  # (E, 5, 3)
    edge_poles = np.concatenate([outer_poles, inner_poles.reshape(3 * T, 5, 3)])
    inner_vertices = np.stack(
        [surface.faces.ravel(), np.repeat(nV + np.arange(T), 3)], axis=1
    )
    edge_vertices = np.concatenate([surface.edges, inner_vertices])

    # faces: sub-patch l of element t
    Tm = tri_to_tensor_matrix(4)  # (5, 5, 15)
    poles = np.einsum("abn,tlnd->tlabd", Tm, surface.patches).reshape(3 * T, 5, 5, 3)
    tt = np.repeat(np.arange(T), 3)
    ll = np.tile(np.arange(3), T)
    outer = surface.face_edges[tt, ll]
    fwd = surface.face_edge_forward[tt, ll]
    s_corner = (ll + 2) % 3
    r_corner = (ll + 1) % 3
    loop_edges = np.stack([outer, E + 3 * tt + s_corner, E + 3 * tt + r_corner], axis=1)
    loop_forward = np.stack([fwd, np.ones_like(fwd), np.zeros_like(fwd)], axis=1)
    p00, p10, p01 = [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]
    uv_outer = np.where(fwd[:, None, None], [[p00, p10]], [[p10, p00]])
    pcurve_uv = np.stack(
        [uv_outer, np.broadcast_to([p10, p01], (3 * T, 2, 2)),
         np.broadcast_to([p00, p01], (3 * T, 2, 2))],
        axis=1,
    )  # (F, 3, 2, 2): uv at edge start, uv at edge end
    block = FaceBlock(
        layout=BSplineLayout.bezier(4, 4),
        poles=poles,
        weights=None,
        loop_edges=loop_edges,
        loop_forward=loop_forward,
        pcurve_uv=np.ascontiguousarray(pcurve_uv, dtype=float),
        element=tt,
        part=ll,
    )
    planar = planar_region_faces(surface)
    if planar:  # the elements of planar regions are not written: one plane face each
        from dataclasses import replace

        keep = np.asarray(surface.region)[tt] < 0
        block = replace(block, poles=block.poles[keep], loop_edges=block.loop_edges[keep],
                        loop_forward=block.loop_forward[keep],
                        pcurve_uv=block.pcurve_uv[keep], element=block.element[keep],
                        part=block.part[keep])
    uses = np.bincount(np.concatenate([block.loop_edges.ravel()] + [
        lp[0] for pf in planar for lp in pf.loops]), minlength=len(edge_vertices))
    desc = ShellDescription(
        name=name,
        vertices=vertices,
        edge_vertices=edge_vertices,
        edge_poles=edge_poles,
        edge_weights=None,
        blocks=(block,) if block.n_faces else (),
        boundary_edges=np.nonzero(uses == 1)[0],
        planar_faces=planar,
    )
    from .surface import flagged_face_names

    desc = name_elements(desc, flagged_face_names(surface))
    return compact(desc) if planar else desc


def planar_region_faces(surface, distance: float = 0.0, edge_id=None) -> tuple:
    """One :class:`~lnsurf_cad.faces.PlanarFace` per planar region of the surface, moved
    by ``distance`` along its normal (offsets); ``edge_id(e, element)`` maps a mesh edge
    to the description's edge (default: the mesh edge index)."""
    out = []
    for reg in surface.regions:
        loops = []
        for ids, fws in reg.loops:
            e = ids if edge_id is None else edge_id(ids, reg.elements)
            loops.append((np.asarray(e, np.int64), np.asarray(fws, bool)))
        tri = surface.vertices[surface.faces[reg.elements]] + distance * reg.normal
        out.append(PlanarFace(origin=reg.origin + distance * reg.normal, axes=reg.axes,
                              loops=tuple(loops), element=reg.elements, triangles=tri))
    return tuple(out)
