"""Consistency checks of a :class:`~lnsurf_cad.faces.ShellDescription` (numpy only).

:func:`~lnsurf_cad.occ.build_shell` trusts the description's topology (it builds it
directly, without sewing), so an inconsistent description would give an invalid shell
that BRepCheck reports without saying why.  These vectorised checks name the offending
edge or mesh element instead; they cost a few milliseconds for 30,000 faces.
"""

from __future__ import annotations

import numpy as np

from lnsurf_cad.errors import InputError
from lnsurf_cad.faces import FaceBlock, ShellDescription

__all__ = ["check_description"]

_UV_GAP = 1e-9  # relative to the parameter domain size


def _first(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def _check_block(desc: ShellDescription, b: int, block: FaceBlock) -> None:
    where = f"shell {desc.name!r}"
    lay = block.layout
    nu = int(np.sum(lay.mults_u)) - lay.degree_u - 1
    nv = int(np.sum(lay.mults_v)) - lay.degree_v - 1
    nf = block.n_faces
    if block.poles.shape[1:] != (nu, nv, 3):
        raise InputError(
            f"{where} block {b}: poles {block.poles.shape[1:]} do not fit the layout "
            f"({nu}, {nv}, 3)"
        )
    if block.weights is not None:
        if block.weights.shape != block.poles.shape[:3]:
            raise InputError(f"{where} block {b}: weights must have shape (F, nu, nv)")
        bad = np.any(block.weights.reshape(nf, -1) <= 0, axis=1)
        if bad.any():
            el = int(block.element[_first(bad)])
            raise InputError(f"{where}: face of element {el} has a non-positive weight")
    le, fw, uv = block.loop_edges, block.loop_forward, block.pcurve_uv
    if le.shape != fw.shape or uv.shape != le.shape + (2, 2) or len(le) != nf:
        raise InputError(f"{where} block {b}: loop_edges, loop_forward, pcurve_uv disagree")
    if nf == 0:
        return
    if block.pcurve_conic is not None:
        h = np.asarray(block.pcurve_conic)
        if h.shape != le.shape + (3, 3) or not np.isfinite(h).all() or (h[..., 2] <= 0).any():
            raise InputError(f"{where} block {b}: conic pcurves need shape {le.shape + (3, 3)}"
                             " and positive weights")
        ends = h[:, :, [0, 2], :2] / h[:, :, [0, 2], 2:]
        if np.abs(ends - uv).max() > _UV_GAP * max(np.ptp(lay.knots_u), 1e-300):
            raise InputError(f"{where} block {b}: conic pcurves do not end at pcurve_uv")
    if le.min() < 0 or le.max() >= len(desc.edge_vertices):
        raise InputError(f"{where} block {b}: loop_edges refer to missing edges")
    srt = np.sort(le, axis=1)
    repeated = np.any(srt[:, 1:] == srt[:, :-1], axis=1)
    if repeated.any():
        el = int(block.element[_first(repeated)])
        raise InputError(f"{where}: the loop of element {el} uses an edge twice")
    ev = desc.edge_vertices[le]  # (F, L, 2)
    start = np.where(fw, ev[..., 0], ev[..., 1])
    end = np.where(fw, ev[..., 1], ev[..., 0])
    open_loop = np.any(end != np.roll(start, -1, axis=1), axis=1)
    if open_loop.any():
        el = int(block.element[_first(open_loop)])
        raise InputError(f"{where}: the loop of element {el} is not closed (vertices)")
    uv_start = np.where(fw[..., None], uv[:, :, 0], uv[:, :, 1])
    uv_end = np.where(fw[..., None], uv[:, :, 1], uv[:, :, 0])
    span = max(np.ptp(lay.knots_u), np.ptp(lay.knots_v), 1e-300)
    gap = np.abs(uv_end - np.roll(uv_start, -1, axis=1)).max(axis=(1, 2))
    if np.any(gap > _UV_GAP * span):
        el = int(block.element[_first(gap > _UV_GAP * span)])
        raise InputError(f"{where}: the pcurves of element {el} do not form a closed loop")


def _check_planar(desc: ShellDescription, k: int, pf) -> None:
    """Loops of a planar face: closed chains of existing edges."""
    where = f"shell {desc.name!r}, planar face {k}"
    ne = len(desc.edge_vertices)
    for ids, fw in pf.loops:
        if len(ids) == 0 or ids.min() < 0 or ids.max() >= ne:
            raise InputError(f"{where}: a loop refers to missing edges")
        ev = desc.edge_vertices[ids]
        start = np.where(fw, ev[:, 0], ev[:, 1])
        end = np.where(fw, ev[:, 1], ev[:, 0])
        if not np.array_equal(end, np.roll(start, -1)):
            raise InputError(f"{where}: a loop is not closed")


def check_description(desc: ShellDescription) -> None:
    """Check array shapes, indices, weights, loops and boundary edges of ``desc``.

    Raises:
        InputError: naming the first problem found (block, edge or mesh element).
    """
    where = f"shell {desc.name!r}"
    nv, ne = len(desc.vertices), len(desc.edge_vertices)
    if desc.vertices.ndim != 2 or desc.vertices.shape[1] != 3:
        raise InputError(f"{where}: vertices must have shape (V, 3)")
    if desc.edge_vertices.shape != (ne, 2):
        raise InputError(f"{where}: edge_vertices must have shape (E, 2)")
    if desc.edge_poles.ndim != 3 or desc.edge_poles.shape[0] != ne or desc.edge_poles.shape[2] != 3:
        raise InputError(f"{where}: edge_poles must have shape (E, k+1, 3) with E={ne}")
    if ne and (desc.edge_vertices.min() < 0 or desc.edge_vertices.max() >= nv):
        raise InputError(f"{where}: edge_vertices refer to missing vertices")
    if desc.edge_weights is not None:
        if desc.edge_weights.shape != desc.edge_poles.shape[:2]:
            raise InputError(f"{where}: edge_weights must have shape (E, k+1)")
        bad = np.any(desc.edge_weights <= 0, axis=1)
        if bad.any():
            raise InputError(f"{where}: edge {_first(bad)} has a non-positive weight")
    if not np.all(np.isfinite(desc.vertices)) or not np.all(np.isfinite(desc.edge_poles)):
        raise InputError(f"{where}: vertices or edge poles are not finite")
    for b, block in enumerate(desc.blocks):
        _check_block(desc, b, block)
        if not np.all(np.isfinite(block.poles)):
            el = int(
                block.element[
                    _first(~np.isfinite(block.poles).reshape(block.n_faces, -1).all(axis=1))
                ]
            )
            raise InputError(f"{where}: face of element {el} has non-finite poles")
    uses = np.zeros(ne, dtype=np.int64)
    for block in desc.blocks:
        uses += np.bincount(block.loop_edges.reshape(-1), minlength=ne)
    for k, pf in enumerate(desc.planar_faces):
        _check_planar(desc, k, pf)
        for ids, _fw in pf.loops:
            uses += np.bincount(ids, minlength=ne)
    if np.any(uses > 2):
        raise InputError(f"{where}: edge {_first(uses > 2)} is used by more than two faces")
    real = (
        np.ones(ne, dtype=bool)
        if desc.edge_degenerate is None
        else ~np.asarray(desc.edge_degenerate, dtype=bool)
    )
    free = np.flatnonzero((uses == 1) & real)
    if not np.array_equal(free, np.sort(np.asarray(desc.boundary_edges, dtype=np.int64))):
        raise InputError(
            f"{where}: boundary_edges ({len(desc.boundary_edges)}) are not the edges used "
            f"by a single face ({len(free)})"
        )
