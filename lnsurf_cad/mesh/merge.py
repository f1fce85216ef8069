"""Last step of the file readers: merge vertices at identical positions, build the Mesh."""

from __future__ import annotations

import numpy as np

from .messages import _count, _err, _fmt_vec
from .model import _assemble
from .tolerances import NORMAL_TOL
from .vectors import _norm, _unit


def _merge_duplicates(
    source: str,
    vertices: np.ndarray,
    normals: np.ndarray | None,
    has_normal: np.ndarray | None,
    polys: np.ndarray,
    vertex_lines: np.ndarray | None,
    normal_lines: np.ndarray | None,
    strict: bool = True,
):
    """Merge vertices at bit-identical positions (first occurrence kept, order kept).

    With ``strict`` their normals (where given) must agree.  Otherwise vertices at one
    position with different normals stay apart (a crease: :func:`lnsurf_cad.mesh.clean`
    joins them with one normal per side).  Returns the new arrays and the merge count."""
    V = len(vertices)
    if V < 2 or not np.isfinite(vertices).all():
        return vertices, normals, polys, vertex_lines, normal_lines, 0
    key = vertices + 0.0
    if not strict and normals is not None:
        with np.errstate(invalid="ignore"):
            un = np.where(has_normal[:, None], _unit(normals), 0.0)
        key = np.concatenate([key, np.round(np.nan_to_num(un) / NORMAL_TOL)], axis=1)
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inv = inv.reshape(-1)
    G = len(first)
    if G == V:
        return vertices, normals, polys, vertex_lines, normal_lines, 0
    if normals is not None:
        idx = np.nonzero(has_normal)[0]
        grp = inv[idx]
        ug, pos = np.unique(grp, return_index=True)
        rep = np.full(G, -1, dtype=np.int64)
        rep[ug] = idx[pos]  # first vertex with a normal in each group
        with np.errstate(invalid="ignore"):
            un = _unit(normals)
            diff = _norm(un[idx] - un[rep[grp]]) > NORMAL_TOL
        if strict and diff.any():
            j = int(idx[np.argmax(diff)])
            i = int(rep[inv[j]])

            def ref(k):
                ln = 0 if vertex_lines is None else int(vertex_lines[k])
                return f"{k} (line {ln})" if ln > 0 else f"{k}"

            raise _err(
                source,
                f"vertices {ref(i)} and {ref(j)} are at the same position "
                f"{_fmt_vec(vertices[i])} but have different normals "
                f"{_fmt_vec(un[i])} and {_fmt_vec(un[j])}",
            )
        src_n = np.where(rep >= 0, rep, first)
    rank = np.empty(G, dtype=np.int64)
    rank[np.argsort(first)] = np.arange(G)
    remap = rank[inv]
    keep = np.sort(first)
    new_v = vertices[keep]
    new_n = None
    new_nl = None
    if normals is not None:
        order_src = src_n[np.argsort(first)]
        new_n = normals[order_src]
        new_nl = None if normal_lines is None else normal_lines[order_src]
    new_vl = None if vertex_lines is None else vertex_lines[keep]
    return new_v, new_n, remap[polys], new_vl, new_nl, V - G


def _finish(
    source, vertices, vertex_lines, polys, sizes, poly_lines, normals, has_normal, normal_lines,
    strict: bool = True,
):
    vertices, normals, polys, vertex_lines, normal_lines, merged = _merge_duplicates(
        source, vertices, normals, has_normal, polys, vertex_lines, normal_lines, strict
    )
    notes = (f"{_count(merged, 'duplicate vertex')} merged (same position)",) if merged else ()
    return _assemble(
        vertices,
        polys,
        sizes,
        normals,
        source=source,
        poly_lines=poly_lines,
        vertex_lines=vertex_lines,
        normal_lines=normal_lines,
        notes=notes,
    )
