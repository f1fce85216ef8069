"""Inserted vertices: longest-edge bisection of elements that stay folded.

Where no regular element exists for a triangle (a sliver whose apex lies inside the
bulge of a curved crease, a corner squeezed between crease tangents, a triangle whose
normals turn by 40° -- data too coarse for their curvature), the triangle is split at
the midpoint of its longest edge, and so is the triangle across that edge (Rivara's
bisection, which keeps the angles bounded).  The new vertex lies on the current edge
curve, y(½), with the normal of the current surface there: the edge's normal field at
½ on each side (one normal on a smooth edge, where both sides agree; one per side on a
crease, which continues through the new vertex).  The input vertices are kept, with
their normals, and the surface is rebuilt.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from . import edges as ek


def _unit(x):
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-300)


def _field_at_half(st, e, side):
    """Unit normal at u = ½ of edges e as seen by their face ``side``."""
    m1, m2 = st.end_normals(e, side)
    lin = st.kind[e] == ek.LN
    out = _unit(0.5 * (m1 + m2))
    if (~lin).any():
        f = ek.cross_field(st.cubics[e[~lin]], m1[~lin], m2[~lin])
        out[~lin] = _unit((f[:, 0] + 3 * f[:, 1] + 3 * f[:, 2] + f[:, 3]) / 8)
    return out


def bisect_elements(mesh, st, elements: np.ndarray):
    """Split the given elements (and their neighbours) at the midpoint of their longest
    edge; where two chosen edges share a face only the first is split in this call.

    Args:
        mesh: the cleaned mesh the build state ``st`` was made from.
        st: the build state (:class:`lnsurf_cad.ln.build._State`) with its final curves.
        elements: (k,) elements to split.

    Returns:
        The new mesh (input vertices first, then the midpoints) and the number of
        vertices inserted.
    """
    V, faces = st.V, st.faces
    L = np.linalg.norm(V[faces[:, [1, 2, 0]]] - V[faces[:, [2, 0, 1]]], axis=2)  # edge k
    longest = st.face_edges[elements, np.argmax(L[elements], axis=1)]
    chosen = one_edge_per_face(st, list(dict.fromkeys(longest.tolist())))
    if len(chosen) == 0:
        return mesh, 0
    return split_edges(mesh, st, chosen)


def one_edge_per_face(st, edges) -> np.ndarray:
    """The edges (in the given order) kept so that no face has two of them: an edge is
    dropped when one of its faces already has a kept one (:func:`split_edges` needs it)."""
    used = np.zeros(len(st.faces), dtype=bool)
    chosen = []
    for e in edges:
        f = st.ef[e]
        f = f[f >= 0]
        if used[f].any():
            continue
        used[f] = True
        chosen.append(int(e))
    return np.array(chosen, dtype=np.int64)


def _midpoints(st, split, n0, n1):
    """New vertex of each split edge: the chord's midpoint moved by the curve's bulge
    y(½) − chord midpoint, of which only the part across the surface is kept (along the
    normal on a smooth edge, perpendicular to the chord on a crease).  The sideways part
    is dropped: it is what makes a badly bent edge cross its neighbours, and a vertex
    placed there would turn the new faces over."""
    cub = st.cubics[split]
    a, b = cub[:, 0], cub[:, 3]
    c = 0.5 * (a + b)
    bulge = (cub[:, 0] + 3 * cub[:, 1] + 3 * cub[:, 2] + cub[:, 3]) / 8 - c
    crease = st.kind[split] == ek.CREASE
    n = _unit(n0 + n1)
    along_n = np.einsum("ed,ed->e", bulge, n)[:, None] * n
    ch = _unit(b - a)
    across = bulge - np.einsum("ed,ed->e", bulge, ch)[:, None] * ch
    return c + np.where(crease[:, None], across, along_n)


def split_edges(mesh, st, split):
    """Split exactly the given edges (no face has two of them) at their midpoints
    (:func:`_midpoints`), with the normal fields there; (new mesh, vertices inserted)."""
    faces, V, cn = st.faces, st.V, st.cn
    nV = len(V)
    mid_index = np.full(len(st.edges), -1)
    mid_index[split] = nV + np.arange(len(split))
    n0 = _field_at_half(st, split, 0)
    n1 = n0.copy()
    has2 = st.ef[split, 1] >= 0
    if has2.any():
        n1[has2] = _field_at_half(st, split[has2], 1)
    mid = _midpoints(st, split, n0, n1)
    touched = np.zeros(len(faces), dtype=bool)
    new_faces, new_cn, new_lines = [], [], []
    lines = mesh.face_lines if mesh.face_lines is not None and len(mesh.face_lines) == len(
        faces) else np.zeros(len(faces), np.int64)
    for side, nm_all in ((0, n0), (1, n1)):
        t = st.ef[split, side]
        ok = t >= 0
        t, e, nm = t[ok], split[ok], nm_all[ok]
        k = np.argmax(st.face_edges[t] == e[:, None], axis=1)
        a, b = (k + 1) % 3, (k + 2) % 3
        m = mid_index[e]
        new_faces += [np.stack([faces[t, k], faces[t, a], m], axis=1),
                      np.stack([faces[t, k], m, faces[t, b]], axis=1)]
        new_cn += [np.stack([cn[t, k], cn[t, a], nm], axis=1),
                   np.stack([cn[t, k], nm, cn[t, b]], axis=1)]
        new_lines += [lines[t], lines[t]]  # the halves keep their face's file line
        touched[t] = True
    keep = ~touched
    out = replace(
        mesh,
        vertices=np.concatenate([V, mid]),
        normals=np.concatenate([np.asarray(mesh.normals, float), n0]),
        faces=np.concatenate([faces[keep]] + new_faces),
        corner_normals=np.concatenate([cn[keep]] + new_cn),
        face_lines=np.concatenate([lines[keep]] + new_lines),
        vertex_lines=None if mesh.vertex_lines is None else np.concatenate(
            [mesh.vertex_lines, np.zeros(len(split), np.int64)]),
        normal_lines=None, quads=None, face_quads=None, normal_estimate=None,
    )
    return out, len(split)


EAR_ANGLE = np.radians(150.0)  # crease tangents this far apart at a one-face corner


def split_ears(mesh):
    """Split "ears" on smooth creases at an inserted interior point.

    A face whose corner sits between two crease edges, alone on its side of the vertex,
    must turn there between the two crease tangents m_A × m_B -- on a crease that runs on
    smoothly through the vertex these are 180° apart, and no regular patch has a straight
    corner.  Such a face is split in three at its PN-triangle centre point (the cubic
    Bézier triangle of its corners and normals, Vlachos et al. 2001) with the mean of its
    corner normals: the corner is then shared by two faces, each with one crease edge.

    Returns:
        The new mesh (input vertices first) and the number of faces split.
    """
    from ..mesh import crease_edge_mask, mesh_edges, wedges_of

    faces = np.asarray(mesh.faces)
    if len(faces) == 0:
        return mesh, 0
    V = np.asarray(mesh.vertices, float)
    cn = np.asarray(mesh.face_corner_normals(), float)
    wedge, n_w = wedges_of(mesh)
    crease = crease_edge_mask(faces, wedge)
    if not crease.any():
        return mesh, 0
    edges, face_edges, forward, _ = mesh_edges(faces)
    per_wedge = np.bincount(wedge.ravel(), minlength=n_w)
    ears = np.zeros(len(faces), dtype=bool)
    for k in range(3):
        e_in = face_edges[:, (k + 2) % 3]  # edge to corner k+1
        e_out = face_edges[:, (k + 1) % 3]  # edge to corner k+2
        cand = crease[e_in] & crease[e_out] & (per_wedge[wedge[:, k]] == 1)
        if not cand.any():
            continue
        t = np.nonzero(cand)[0]
        v = V[faces[t, k]]
        ta = _crease_tangent(mesh, wedge, faces, cn, t, k, (k + 1) % 3, e_in, edges, V)
        tb = _crease_tangent(mesh, wedge, faces, cn, t, k, (k + 2) % 3, e_out, edges, V)
        ang = np.arccos(np.clip(np.einsum("td,td->t", ta, tb), -1, 1))
        ears[t[ang > EAR_ANGLE]] = True
        del v
    ears = np.nonzero(ears)[0]
    if len(ears) == 0:
        return mesh, 0
    P = V[faces[ears]]  # (n, 3, 3)
    N = cn[ears] / np.linalg.norm(cn[ears], axis=2, keepdims=True)
    centre = _pn_centre(P, N)
    n_c = _unit(N.sum(axis=1))
    new_ids = len(V) + np.arange(len(ears))
    keep = np.ones(len(faces), dtype=bool)
    keep[ears] = False
    tri, tcn = [], []
    for k in range(3):
        a, b = (k + 1) % 3, (k + 2) % 3
        tri.append(np.stack([faces[ears, a], faces[ears, b], new_ids], axis=1))
        tcn.append(np.stack([cn[ears, a], cn[ears, b], n_c], axis=1))
    lines = mesh.face_lines if mesh.face_lines is not None else np.zeros(len(faces), np.int64)
    out = replace(
        mesh,
        vertices=np.concatenate([V, centre]),
        normals=np.concatenate([np.asarray(mesh.normals, float), n_c]),
        faces=np.concatenate([faces[keep]] + tri),
        corner_normals=np.concatenate([cn[keep]] + tcn),
        face_lines=np.concatenate([lines[keep]] + [lines[ears]] * 3),
        vertex_lines=None if mesh.vertex_lines is None else np.concatenate(
            [mesh.vertex_lines, np.zeros(len(ears), np.int64)]),
        normal_lines=None, quads=None, face_quads=None, normal_estimate=None,
    )
    return out, len(ears)


def _crease_tangent(mesh, wedge, faces, cn, t, k, j, e, edges, V):
    """Unit tangent at corner k of faces t of the crease edge towards corner j: along
    m_A × m_B of its two sides at the vertex, oriented along the chord."""
    from ..mesh import edge_face_table

    ef = edge_face_table(np.asarray(_face_edges_of(faces)), len(edges))
    ee = e[t]
    other = np.where(ef[ee, 0] == t, ef[ee, 1], ef[ee, 0])
    v = faces[t, k]
    ko = np.argmax(faces[np.maximum(other, 0)] == v[:, None], axis=1)
    na = cn[t, k]
    nb = cn[np.maximum(other, 0), ko]
    w = np.cross(na, nb)
    c = V[faces[t, j]] - V[v]
    wn = np.linalg.norm(w, axis=1, keepdims=True)
    w = np.where(wn > 1e-9, w / np.maximum(wn, 1e-300), _unit(c))
    return w * np.sign(np.einsum("td,td->t", w, c) + 1e-300)[:, None]


def _face_edges_of(faces):
    from ..mesh import mesh_edges

    return mesh_edges(faces)[1]


def _pn_centre(P, N):
    """Centre control point b111 of the cubic PN triangle of corners P (n, 3, 3) and unit
    normals N: E + (E − V)/2, E the mean of the six edge points, V of the corners; its
    value at the barycentre is (ΣP)/27·... -- the patch point at (1/3, 1/3, 1/3)."""
    def edge_pt(i, j):
        w = np.einsum("nd,nd->n", P[:, j] - P[:, i], N[:, i])[:, None]
        return (2 * P[:, i] + P[:, j] - w * N[:, i]) / 3

    e = [edge_pt(i, j) for i in range(3) for j in range(3) if i != j]
    E = sum(e) / 6
    Vm = P.mean(axis=1)
    b111 = E + (E - Vm) / 2
    # cubic Bézier triangle at the barycentre: (Σ b_ijk · 6/(i!j!k!)) / 27
    corners = P.sum(axis=1)
    edges = sum(e)
    return (corners + 3 * edges + 6 * b111) / 27
