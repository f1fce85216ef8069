"""LINNOR surface -> kernel-neutral shell description.

* every bicubic patch not in a merged grid: an untrimmed Bézier (3, 3) face, its loop
  the four mesh edges (corner s -> s+1 at uv (0,0) -> (1,0) -> (1,1) -> (0,1));
* every cubic triangle: rewritten without loss as a tensor (3, 3) Bézier face over
  [0, 1]² with (r, s, t) = (1 - u - v, u, v) (:func:`bernstein.tri_to_tensor_matrix`),
  trimmed by its three mesh edges with straight pcurves (0,0) -> (1,0) -> (0,1);
* every structured grid of nu × nv quads: ONE cubic B-spline face on [0, nu] × [0, nv]
  with knots 0, 1, ..., nu (multiplicity 4 at the ends, 3 inside), whose poles are the
  patches' Bézier nets put side by side: exactly the same surface (Prautzsch–Boehm–
  Paluszny Sec. 5.10: a spline of degree n with n-fold knots is piecewise Bézier, its
  B-spline and Bézier points coincide).  Its loop keeps the mesh edges of the grid's
  border as separate edges, each with a straight pcurve on an iso-line of the domain
  boundary, [i, i+1] × {0} etc., linear in the edge parameter (the span is the patch
  reparametrised by a translation, so surface(pcurve(t)) == curve(t) exactly).

* every split facet (:mod:`lnsurf_cad.linnor.split`): one face per cubic piece
  (P_s, P_{s+1}, C), written like a cubic triangle, its loop the mesh edge of side s and
  the two inner edges P_{s+1} -> C and C -> P_s; the inner edges are cubics (the
  pieces' common boundary, shared by the two pieces on it) and the centres C are new
  vertices after the mesh vertices.

Edges are the mesh edges used by some loop (the inner edges of a merged grid disappear),
each the cubic of its boundary curve, then the inner edges of split facets; vertices
are the mesh vertices (indices kept), then the centres of the split facets.
"""

from __future__ import annotations

import numpy as np

from ..bernstein import idx, tri_to_tensor_matrix
from ..faces import BSplineLayout, FaceBlock, ShellDescription

_QUV = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
_TUV = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])


def rotate_nets(nets: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Bicubic nets re-indexed so that corner ``frames[q]`` of each quad sits at (0, 0)
    (corners a, a+1, a+2, a+3 at (0,0), (1,0), (1,1), (0,1)); same surface."""
    out = np.empty_like(nets)
    for a in range(4):
        sel = frames == a
        if sel.any():
            # one step: new (u', v') -> old (u, v) = (1 - v', u'), net'[i, j] = net[3-j, i]
            out[sel] = np.rot90(nets[sel], k=-a, axes=(1, 2))
    return out


def _pcurves(uv_a, uv_b, forward):
    """(n, 2, 2) pcurve ends in the edge's own direction from loop-direction ends."""
    start = np.where(forward[:, None], uv_a, uv_b)
    end = np.where(forward[:, None], uv_b, uv_a)
    return np.stack([start, end], axis=1)


def grid_face(surface, grid):
    """Poles (3nu+1, 3nv+1, 3), layout, loop edges/forward/pcurves of one merged grid."""
    nu, nv = grid.shape
    nets = rotate_nets(surface.quad_patches[grid.cells.ravel()], grid.frames.ravel())
    nets = nets.reshape(nu, nv, 4, 4, 3)
    poles = np.empty((3 * nu + 1, 3 * nv + 1, 3))
    # B-spline points = Bézier points; neighbouring spans share their boundary rows
    # (bit-identical: both come from the same edge cubic)
    poles[:-1, :-1] = nets[:, :, :3, :3].transpose(0, 2, 1, 3, 4).reshape(3 * nu, 3 * nv, 3)
    poles[-1, :-1] = nets[-1, :, 3, :3].reshape(3 * nv, 3)
    poles[:-1, -1] = nets[:, -1, :3, 3].reshape(3 * nu, 3)
    poles[-1, -1] = nets[-1, -1, 3, 3]
    mu = np.full(nu + 1, 3)
    mu[[0, -1]] = 4
    mv = np.full(nv + 1, 3)
    mv[[0, -1]] = 4
    layout = BSplineLayout(3, 3, np.arange(nu + 1, dtype=float), mu,
                           np.arange(nv + 1, dtype=float), mv)
    # loop: bottom (d=0) left to right, right (d=1) upwards, top (d=2) right to left,
    # left (d=3) downwards
    ii, jj, dd = [], [], []
    ii += list(range(nu))
    jj += [0] * nu
    dd += [0] * nu
    ii += [nu - 1] * nv
    jj += list(range(nv))
    dd += [1] * nv
    ii += list(range(nu - 1, -1, -1))
    jj += [nv - 1] * nu
    dd += [2] * nu
    ii += [0] * nv
    jj += list(range(nv - 1, -1, -1))
    dd += [3] * nv
    ii, jj, dd = np.array(ii), np.array(jj), np.array(dd)
    q = grid.cells[ii, jj]
    s = (grid.frames[ii, jj] + dd) % 4
    e = surface.quad_edges[q, s]
    fwd = surface.quad_forward[q, s]
    base = np.stack([ii, jj], -1).astype(float)
    uv_a = base + _QUV[dd]
    uv_b = base + _QUV[(dd + 1) % 4]
    return poles, layout, e, fwd, _pcurves(uv_a, uv_b, fwd), int(grid.cells.min())


def linnor_shell_description(surface, name: str = "base", merge_grids: bool = True
                             ) -> ShellDescription:
    """Shell description of a :class:`~lnsurf_cad.linnor.LinnorSurface` (module doc).

    ``FaceBlock.element`` numbers the mesh facets as the surface's element ids: quads
    0..Q-1, triangles Q..Q+T-1 (a merged grid face carries its lowest quad).
    """
    Q, T = surface.n_quads, surface.n_triangles
    grids = surface.grids if merge_grids else ()
    in_grid = np.zeros(Q, dtype=bool)
    for g in grids:
        in_grid[g.cells.ravel()] = True
    blocks_raw = []  # (layout, poles, loop_edges (old ids), forward, pcurves, element)
    single = np.flatnonzero(~in_grid & ~surface.split_mask()[:Q])
    if len(single):
        fw = surface.quad_forward[single]  # (n, 4)
        uv_a = np.broadcast_to(_QUV, (len(single), 4, 2))
        uv_b = np.broadcast_to(np.roll(_QUV, -1, axis=0), (len(single), 4, 2))
        pc = _pcurves(uv_a.reshape(-1, 2), uv_b.reshape(-1, 2), fw.ravel())
        blocks_raw.append((BSplineLayout.bezier(3, 3), surface.quad_patches[single],
                           surface.quad_edges[single], fw, pc.reshape(len(single), 4, 2, 2),
                           single))
    Tm = tri_to_tensor_matrix(3)  # (4, 4, 10)
    plain_t = np.setdiff1d(np.arange(T), surface.split_triangles)
    if len(plain_t):
        poles = np.einsum("abn,tnd->tabd", Tm, surface.tri_patches[plain_t])
        fw = surface.tri_forward[plain_t]
        n = len(plain_t)
        uv_a = np.broadcast_to(_TUV, (n, 3, 2))
        uv_b = np.broadcast_to(np.roll(_TUV, -1, axis=0), (n, 3, 2))
        pc = _pcurves(uv_a.reshape(-1, 2), uv_b.reshape(-1, 2), fw.ravel())
        blocks_raw.append((BSplineLayout.bezier(3, 3), poles, surface.tri_edges[plain_t], fw,
                           pc.reshape(n, 3, 2, 2), Q + plain_t))
    inner = _split_faces(surface, Tm, blocks_raw)
    for g in grids:
        poles, layout, e, fwd, pc, el = grid_face(surface, g)
        blocks_raw.append((layout, poles[None], e[None], fwd[None], pc[None],
                           np.array([el])))
    # mesh edges used by some loop, renumbered, then the inner edges of split facets
    E_mesh = len(surface.edges)
    loops = [b[2].ravel() for b in blocks_raw]
    mesh_used = np.concatenate(loops) if loops else np.zeros(0, dtype=np.int64)
    used = np.unique(mesh_used[mesh_used < E_mesh])
    n_inner = len(inner[0])
    new_id = np.full(E_mesh + n_inner, -1, dtype=np.int64)
    new_id[used] = np.arange(len(used))
    new_id[E_mesh:] = len(used) + np.arange(n_inner)
    n_edges = len(used) + n_inner
    blocks = []
    uses = np.zeros(n_edges, dtype=np.int64)
    for layout, poles, le, fw, pc, el, *part in blocks_raw:
        le2 = new_id[le]
        uses += np.bincount(le2.ravel(), minlength=n_edges)
        blocks.append(FaceBlock(
            layout=layout,
            poles=np.ascontiguousarray(poles, dtype=float),
            weights=None,
            loop_edges=np.ascontiguousarray(le2),
            loop_forward=np.ascontiguousarray(fw, dtype=bool),
            pcurve_uv=np.ascontiguousarray(pc, dtype=float),
            element=np.asarray(el, dtype=np.int64),
            part=np.asarray(part[0], dtype=np.int64) if part else None,
        ))
    inner_vertices, inner_poles, centres = inner
    return ShellDescription(
        name=name,
        vertices=np.concatenate([np.asarray(surface.vertices, dtype=float), centres]),
        edge_vertices=np.concatenate([surface.edges[used], inner_vertices]),
        edge_poles=np.ascontiguousarray(np.concatenate([surface.edge_cubics[used],
                                                        inner_poles])),
        edge_weights=None,
        blocks=tuple(blocks),
        boundary_edges=np.flatnonzero(uses == 1),
    )


_P300, _P201, _P102, _P003 = (idx(3, 3, 0, 0), idx(3, 2, 0, 1), idx(3, 1, 0, 2),
                              idx(3, 0, 0, 3))


def _split_faces(surface, Tm, blocks_raw):
    """Append one block per kind of split facet (quads, triangles) to ``blocks_raw``.

    Loop edges of the pieces: mesh edge ids, and E + k for the inner edge k (numbered
    after the E mesh edges, renumbered by the caller).  Inner edge of facet f at its
    corner s runs P_s -> C: piece s's side 2 reversed, piece s-1's side 1.

    Returns:
        (inner edge vertices (K, 2), inner edge poles (K, 4, 3), centres (S, 3)).
    """
    E, nV, Q = len(surface.edges), len(surface.vertices), surface.n_quads
    ev, ep, centres = [], [], []
    k0, c0 = 0, 0
    for facets, ids, nets, F, fwd, base in (
            (surface.quads, surface.split_quads, surface.quad_pieces, surface.quad_edges,
             surface.quad_forward, 0),
            (surface.triangles, surface.split_triangles, surface.tri_pieces,
             surface.tri_edges, surface.tri_forward, Q)):
        n = len(ids)
        if not n:
            continue
        m = nets.shape[1]
        centre_id = nV + c0 + np.arange(n)
        inner_id = E + k0 + np.arange(n * m).reshape(n, m)  # facet corner s: P_s -> C
        ev.append(np.stack([facets[ids].ravel(), np.repeat(centre_id, m)], axis=1))
        ep.append(nets[:, :, [_P300, _P201, _P102, _P003]].reshape(-1, 4, 3))
        centres.append(nets[:, 0, _P003])
        nxt = (np.arange(m) + 1) % m
        loop = np.stack([F[ids], inner_id[:, nxt], inner_id], axis=2)  # (n, m, 3)
        forward = np.stack([fwd[ids], np.ones((n, m), bool), np.zeros((n, m), bool)], axis=2)
        uv_a = np.broadcast_to(_TUV, (n * m, 3, 2))
        uv_b = np.broadcast_to(np.roll(_TUV, -1, axis=0), (n * m, 3, 2))
        pc = _pcurves(uv_a.reshape(-1, 2), uv_b.reshape(-1, 2), forward.ravel())
        poles = np.einsum("abn,tnd->tabd", Tm, nets.reshape(-1, 10, 3))
        blocks_raw.append((BSplineLayout.bezier(3, 3), poles, loop.reshape(n * m, 3),
                           forward.reshape(n * m, 3), pc.reshape(n * m, 3, 2, 2),
                           np.repeat(base + ids, m), np.tile(np.arange(m), n)))
        k0 += n * m
        c0 += n
    if not ev:
        return np.zeros((0, 2), np.int64), np.zeros((0, 4, 3)), np.zeros((0, 3))
    return np.concatenate(ev), np.concatenate(ep), np.concatenate(centres)
