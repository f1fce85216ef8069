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
    used = np.zeros(len(faces), dtype=bool)
    chosen = []
    for e in dict.fromkeys(longest.tolist()):  # first occurrence order
        f = st.ef[e]
        f = f[f >= 0]
        if used[f].any():
            continue
        used[f] = True
        chosen.append(e)
    if not chosen:
        return mesh, 0
    return _split_edges(mesh, st, np.array(chosen, dtype=np.int64))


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


def _split_edges(mesh, st, split):
    """Split exactly the given edges (no face has two of them)."""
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
        normal_lines=None, quads=None, face_quads=None,
    )
    return out, len(split)
