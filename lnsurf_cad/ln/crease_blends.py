"""Rolling-ball blends of an offset along its convex creases (approximated, measured).

Along a convex crease y(t) the two sides' offsets end at y + d·n̂_A(t) and y + d·n̂_B(t)
and leave a gap (:mod:`.crease_offsets`).  A ball of radius |d| rolling over the crease
fills it with its centre: for every t the circular arc of radius |d| around y(t), in the
normal plane of the crease, from n̂_A to n̂_B.  As the rational quadratic circle

    H(t, θ) = (1−θ)²·(P_A, 1) + 2θ(1−θ)·w·(P_M, 1) + θ²·(P_B, 1),

P_A,B = y + d·n̂_A,B, P_M = y + d·(n̂_A + n̂_B)/(1 + n̂_A·n̂_B), w = cos(φ/2) (φ the
angle between the normals), the surface is exact at every t but not rational in t (its
two rows need |N_A| and |N_B| rational at once, a curve of genus 1).  So each of the
three homogeneous rows is fitted, in t, by a Bernstein polynomial of degree
``DEGREE`` that interpolates both ends (least squares inside), and the edge is cut into
2, 4, 8 ... pieces until the fit is within the tolerance, measured against the exact
arcs on a dense (t, θ) grid.  The ends are the exact arcs at the crease vertices, with
the sides' corner normals there, so the blends of consecutive crease edges share them.

The blends are one extra body per offset (``offset d crease blends``): its faces meet
the offset's faces along their crease boundaries within the measured error, not
topologically.  Where three or more convex creases meet (a box corner) the sphere piece
that would close the corner is not built; those arcs stay free edges.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..bernstein import bernstein_1d, elevate_to
from ..faces import BSplineLayout, FaceBlock, ShellDescription
from .crease_offsets import crease_offset_gaps, crease_sides, side_normals

#: degree in the crease parameter of the fitted rows
DEGREE = 7
#: samples per piece for the fit, and for measuring it (t × θ)
_FIT_SAMPLES = 4 * DEGREE
_CHECK = (33, 9)
#: at most this many pieces per crease edge
MAX_PIECES = 16
#: crease ends whose sides' normals are closer than this (radians) get no blend (the gap
#: closes there: the arc would collapse to a point)
MIN_ANGLE = np.radians(0.5)


@dataclass(frozen=True)
class CreaseBlends:
    """The rolling-ball blends of one offset.

    Attributes:
        description: the blend faces as a shell description (None when there are none).
        edges: crease edges blended; skipped: convex crease edges left open (an end
            where the sides' normals meet, or the fit not within the tolerance).
        max_error: largest measured distance of a blend from the exact rolling-ball
            surface (model units).
        pieces: (len(edges),) faces per blended edge.
        corners: vertices where three or more blends meet, closed by sphere pieces;
        open_corners: such vertices left open (above the tolerance, or not one cycle of
            convex creases around the vertex).
    """

    description: ShellDescription | None
    edges: np.ndarray
    skipped: np.ndarray
    max_error: float
    pieces: np.ndarray
    corners: int = 0
    open_corners: int = 0
    gaps: object = None  # the CreaseOffsetGaps they were built for


def _arc_rows(y, a, b, d):
    """Homogeneous rows (..., 3, 4) of the exact arcs around y from y + d a to y + d b."""
    c = np.clip(np.einsum("...d,...d->...", a, b), -1.0, 1.0)
    w = np.sqrt((1.0 + c) / 2.0)
    pm = y + d * (a + b) / (1.0 + c)[..., None]
    one = np.ones_like(c)[..., None]
    return np.stack([np.concatenate([y + d * a, one], -1),
                     np.concatenate([w[..., None] * pm, w[..., None]], -1),
                     np.concatenate([y + d * b, one], -1)], axis=-2)


def _eval_rows(H, theta):
    """Points (..., M, 3) of rational quadratics with homogeneous rows H (..., 3, 4)."""
    B = bernstein_1d(2, tuple(np.asarray(theta, float)))  # (M, 3)
    h = np.einsum("mr,...rk->...mk", B, H)
    return h[..., :3] / h[..., 3:]


def _fit(H_ends, H_inner):
    """Bernstein coefficients (..., DEGREE+1, 3, 4) in the piece parameter of rows given
    at both ends (..., 2, 3, 4) and at the _FIT_SAMPLES inner points (..., S, 3, 4):
    exact at the ends, least squares inside (one solve for every piece)."""
    n = DEGREE
    B = bernstein_1d(n, tuple(_fit_params()))  # (S, n+1)
    target = (H_inner - B[:, :1, None] * H_ends[..., :1, :, :]
              - B[:, -1:, None] * H_ends[..., 1:, :, :])
    lead = target.shape[:-3]
    rhs = np.moveaxis(target.reshape(-1, len(B), 12), 1, 0).reshape(len(B), -1)
    inner, *_ = np.linalg.lstsq(B[:, 1:-1], rhs, rcond=None)
    inner = np.moveaxis(inner.reshape(n - 1, -1, 3, 4), 1, 0).reshape(*lead, n - 1, 3, 4)
    return np.concatenate([H_ends[..., :1, :, :], inner, H_ends[..., 1:, :, :]], axis=-3)


def _fit_params() -> np.ndarray:
    return (np.arange(_FIT_SAMPLES) + 0.5) / _FIT_SAMPLES


class _Rows:
    """The exact arc rows of the convex crease edges at any parameters, vectorised."""

    def __init__(self, surface, sides, sel, d):
        self.surface, self.d = surface, d
        self.edges = sides.edges[sel]
        t, k, rev = sides.elements[sel], sides.sub_patches[sel], sides.reverse[sel]
        # side A first where that makes the face normal (t × θ) point away from the
        # crease towards the offset: det(n_A, y', n_B)·d > 0
        mid = np.array([0.5])
        nA = side_normals(surface, t[:, 0], k[:, 0], rev[:, 0], mid)[:, 0]
        nB = side_normals(surface, t[:, 1], k[:, 1], rev[:, 1], mid)[:, 0]
        c = surface.edge_cubics[self.edges]
        dy = 0.75 * (c[:, 2] + c[:, 3] - c[:, 0] - c[:, 1])  # y'(1/2)
        swap = np.einsum("ed,ed->e", np.cross(nA, dy), nB) * d < 0
        self.t = np.where(swap[:, None], t[:, ::-1], t)
        self.k = np.where(swap[:, None], k[:, ::-1], k)
        self.rev = np.where(swap[:, None], rev[:, ::-1], rev)
        # the sides' corner normals at both crease vertices (the blends of the crease
        # edges that meet there share their arcs), and the corners' wedges
        from ..mesh.clean import corner_wedges

        wedge, _ = corner_wedges(surface.faces, surface.corner_normals)
        ends = surface.edges[self.edges]  # (E, 2)
        corner = np.argmax(surface.faces[self.t][:, :, None, :] == ends[:, None, :, None],
                           axis=-1)  # (E, side, end)
        self.end_normals = surface.corner_normals[self.t[..., None], corner]  # (E, 2, 2, 3)
        self.end_wedges = wedge[self.t[..., None], corner]  # (E, side, end)

    def closing(self) -> np.ndarray:
        """(E,) bool: the sides' normals meet at an end (the gap closes there)."""
        cos = np.einsum("ejd,ejd->ej", self.end_normals[:, 0], self.end_normals[:, 1])
        return (cos > np.cos(MIN_ANGLE)).any(axis=1)

    def at(self, idx, ts) -> np.ndarray:
        """Homogeneous rows (len(idx), S, 3, 4) of edges idx at parameters ts (len(idx), S)
        (the corner normals at exactly 0 and 1)."""
        s = self.surface
        ts = np.asarray(ts, float)
        nA = side_normals(s, self.t[idx, 0], self.k[idx, 0], self.rev[idx, 0], ts)
        nB = side_normals(s, self.t[idx, 1], self.k[idx, 1], self.rev[idx, 1], ts)
        for j, exact in ((0, ts == 0.0), (1, ts == 1.0)):
            rows, cols = np.nonzero(exact)
            nA[rows, cols] = self.end_normals[idx[rows], 0, j]
            nB[rows, cols] = self.end_normals[idx[rows], 1, j]
        from ..bernstein import bernstein_1d as b1

        y = np.einsum("esi,eid->esd", b1(3, tuple(ts.ravel())).reshape(*ts.shape, 4),
                      s.edge_cubics[self.edges[idx]])
        return _arc_rows(y, nA, nB, self.d)


def _fit_pieces(rows: _Rows, idx: np.ndarray, m: int):
    """Coefficients (len(idx), m, DEGREE+1, 3, 4) of every edge in m equal pieces and
    the measured error (len(idx),) against the exact arcs."""
    cuts = np.linspace(0.0, 1.0, m + 1)
    u = _fit_params()
    uc = np.linspace(0.0, 1.0, _CHECK[0])
    E = len(idx)
    t_ends = np.broadcast_to(np.stack([cuts[:-1], cuts[1:]], 1).ravel(), (E, 2 * m))
    t_in = np.broadcast_to((cuts[:-1, None] + (cuts[1:] - cuts[:-1])[:, None] * u).ravel(),
                           (E, m * len(u)))
    t_chk = np.broadcast_to((cuts[:-1, None] + (cuts[1:] - cuts[:-1])[:, None] * uc).ravel(),
                            (E, m * len(uc)))
    H_ends = rows.at(idx, t_ends).reshape(E, m, 2, 3, 4)
    H_in = rows.at(idx, t_in).reshape(E, m, len(u), 3, 4)
    coef = _fit(H_ends, H_in)  # (E, m, n+1, 3, 4)
    th = np.linspace(0.0, 1.0, _CHECK[1])
    fit = _eval_rows(np.einsum("si,emirk->emsrk", bernstein_1d(DEGREE, tuple(uc)), coef), th)
    exact = _eval_rows(rows.at(idx, t_chk).reshape(E, m, len(uc), 3, 4), th)
    err = np.linalg.norm(fit - exact, axis=-1).reshape(E, -1).max(axis=1)
    return coef, err, cuts


def crease_blends(surface, distance: float, tol: float, name: str = "") -> CreaseBlends:
    """Rolling-ball blends of the offset at ``distance`` along the convex creases of
    ``surface``, each within ``tol`` (model units) of the exact rolling-ball surface."""
    d = float(distance)
    sides = crease_sides(surface)
    gaps = crease_offset_gaps(surface, d, sides)
    convex = np.isin(sides.edges, gaps.gap_edges)
    empty = np.zeros(0, np.int64)
    if not convex.any():
        return CreaseBlends(None, empty, empty, 0.0, empty, gaps=gaps)
    rows = _Rows(surface, sides, convex, d)
    closing = rows.closing()
    todo = np.nonzero(~closing)[0]
    done: list = []  # (edge row, cuts, coefficients (m, n+1, 3, 4), error)
    m = 1
    while len(todo) and m <= MAX_PIECES:
        coef, err, cuts = _fit_pieces(rows, todo, m)
        ok = err <= tol
        done += [(int(i), cuts, coef[j], float(err[j]))
                 for j, i in enumerate(todo.tolist()) if ok[j]]
        todo = todo[~ok]
        m *= 2
    skipped = np.concatenate([rows.edges[closing], rows.edges[todo]]).astype(np.int64)
    if not done:
        return CreaseBlends(None, empty, skipped, 0.0, empty, gaps=gaps)
    done.sort()
    desc, corners = _description(surface, rows, done, name or f"offset {d:g} crease blends",
                                 tol)
    return CreaseBlends(desc, rows.edges[[x[0] for x in done]], skipped,
                        max([x[3] for x in done] + [corners.max_error]),
                        np.array([len(x[2]) for x in done], np.int64),
                        corners.filled, corners.open, gaps)


def _description(surface, rows, pieces, name, tol):
    """The blends as one shell description: per piece a rational (DEGREE, 2) face with
    its two long boundaries (the fitted offset curves) and two arcs; the arcs at the
    crease vertices are keyed by (vertex, the two wedges) so that neighbours share them."""
    n = DEGREE
    verts: list = []
    vkey: dict = {}
    edges_v, edges_h = [], []
    arc_key: dict = {}

    def vertex(key, p):
        if key not in vkey:
            if p is None:
                raise KeyError(key)
            vkey[key] = len(verts)
            verts.append(p)
        return vkey[key]

    def add_edge(a, b, H):
        edges_v.append((a, b))
        edges_h.append(elevate_to(H, n))
        return len(edges_v) - 1

    polesF, weightsF, loops, fwd, element = [], [], [], [], []
    wedge_normal: dict = {}  # (vertex, wedge) -> unit normal of that side at the vertex
    for i, cuts, coefs, _err in pieces:
        e = int(rows.edges[i])
        end_wedges = rows.end_wedges[i]  # (side, end)
        v0, v1 = (int(x) for x in surface.edges[e])
        for side in (0, 1):
            for end, v in ((0, v0), (1, v1)):
                wedge_normal[(v, int(end_wedges[side][end]))] = rows.end_normals[i, side, end]
        for j, coef in enumerate(coefs):
            # the four corners: side A / B at both ends of the piece
            at = []
            for end, cut in ((0, cuts[j]), (1, cuts[j + 1])):
                row = coef[0] if end == 0 else coef[-1]  # (3, 4) the arc there
                if cut in (0.0, 1.0):
                    v = v0 if cut == 0.0 else v1
                    end_at = int(cut)  # 0 or 1
                    keys = (("vw", v, int(end_wedges[0][end_at])),
                            ("vw", v, int(end_wedges[1][end_at])))  # v + d·n of that wedge
                else:
                    keys = (("cut", e, j + end, 0), ("cut", e, j + end, 1))
                pa = vertex(keys[0], row[0, :3] / row[0, 3])
                pb = vertex(keys[1], row[2, :3] / row[2, 3])
                akey = tuple(sorted((keys[0], keys[1])))
                if akey not in arc_key:
                    arc_key[akey] = (add_edge(pa, pb, row), pa)
                ae, a_start = arc_key[akey]
                at.append((pa, pb, ae, a_start == pa))
            (a0, b0, arc0, f0), (a1, b1, arc1, f1) = at
            row_a = add_edge(a0, a1, coef[:, 0])
            row_b = add_edge(b0, b1, coef[:, 2])
            # loop (u = t, v = θ): row A (v=0) → arc at u=1 → row B back → arc at u=0 back
            loops.append((row_a, arc1, row_b, arc0))
            fwd.append((True, f1, False, not f0))
            H = coef  # (n+1, 3, 4)
            polesF.append(H[..., :3] / H[..., 3:])
            weightsF.append(H[..., 3])
            element.append(e)
    blocks = [_block(polesF, weightsF, loops, fwd, element)]
    corners = _Corners(surface.vertices, rows.d, tol, vertex, add_edge, arc_key, wedge_normal)
    corner_block = corners.build()
    if corner_block is not None:
        blocks.append(corner_block)
    eh = np.array(edges_h)
    degenerate = np.zeros(len(eh), bool)
    degenerate[corners.degenerate] = True
    uses = np.bincount(np.concatenate([b.loop_edges.ravel() for b in blocks]),
                       minlength=len(eh))
    desc = ShellDescription(
        name=name, vertices=np.array(verts, float), edge_vertices=np.array(edges_v, np.int64),
        edge_poles=eh[..., :3] / eh[..., 3:], edge_weights=eh[..., 3], blocks=tuple(blocks),
        boundary_edges=np.nonzero((uses == 1) & ~degenerate)[0],
        edge_degenerate=degenerate if degenerate.any() else None)
    return desc, corners


_UV = np.array([[[0, 0], [1, 0]], [[1, 0], [1, 1]], [[0, 1], [1, 1]], [[0, 0], [0, 1]]], float)


def _block(polesF, weightsF, loops, fwd, element) -> FaceBlock:
    """A block of rational (DEGREE, 2) faces with loops (v=0 row, u=1 side, v=1 row back,
    u=0 side back); an edge used against its own direction gets its pcurve reversed."""
    fwd = np.array(fwd, bool)
    pc = np.broadcast_to(_UV, (len(loops), 4, 2, 2)).copy()
    for m, runs_along in ((1, True), (3, False)):  # the two sides in v
        flip = fwd[:, m] != runs_along
        pc[flip, m] = pc[flip, m, ::-1]
    return FaceBlock(layout=BSplineLayout.bezier(DEGREE, 2), poles=np.array(polesF),
                     weights=np.array(weightsF), loop_edges=np.array(loops, np.int64),
                     loop_forward=fwd, pcurve_uv=pc, element=np.array(element, np.int64))


class _Corners:
    """Sphere pieces v + d·(spherical polygon of the sides' normals) where the blends of
    three or more convex creases meet at a vertex v.

    The polygon is cut into a fan of triangles (n_a, n_b, n_c), counter-clockwise seen
    from outside.  Each is a rational (DEGREE, 2) face collapsed at n_c: for every u the
    great arc from q(u) (the standard arc n_a → n_b, shared with the blend) to n_c, whose
    homogeneous rows are W(u)·(q̂, 1), W(u)·cos(ψ/2)·(m, 1), W(u)·(n_c, 1) (ψ the angle
    from q̂ to n_c, m the arc's middle control point).  The first and last are
    polynomial; the middle is fitted like the blends' rows, exact at u = 0 and 1 (so
    the two other sides are the exact arcs n_a → n_c and n_b → n_c).  Its error is
    measured as the distance from the sphere; a corner above the tolerance stays open."""

    def __init__(self, V, d, tol, vertex, add_edge, arc_key, wedge_normal):
        self.V, self.d, self.tol = V, d, tol
        self.vertex, self.add_edge, self.arc_key = vertex, add_edge, arc_key
        self.wedge_normal = wedge_normal
        self.degenerate: list[int] = []
        self.filled = self.open = 0
        self.max_error = 0.0

    def _cycles(self):
        """(vertex, [wedges in cycle order]) where the arcs at a vertex form one cycle of
        three or more wedges."""
        at: dict = {}
        for (ka, kb) in self.arc_key:
            if ka[0] == kb[0] == "vw" and ka[1] == kb[1]:
                at.setdefault(ka[1], []).append((ka[2], kb[2]))
        for v, pairs in sorted(at.items()):
            nb: dict = {}
            for a, b in pairs:
                nb.setdefault(a, []).append(b)
                nb.setdefault(b, []).append(a)
            if len(nb) < 3:
                continue
            if any(len(x) != 2 for x in nb.values()):
                self.open += 1
                continue
            start = min(nb)
            cyc, prev = [start], None
            while True:
                nxt = [w for w in nb[cyc[-1]] if w != prev][0]
                if nxt == start:
                    break
                prev = cyc[-1]
                cyc.append(nxt)
            if len(cyc) != len(nb):
                self.open += 1
                continue
            yield v, cyc

    def _arc_edge(self, v, wa, wb):
        """Edge of the standard arc between the sides wa and wb at v, and whether it runs
        from wa to wb."""
        ka, kb = ("vw", v, wa), ("vw", v, wb)
        key = tuple(sorted((ka, kb)))
        if key not in self.arc_key:
            pa = self.vertex(ka, self.V[v] + self.d * self.wedge_normal[(v, wa)])
            pb = self.vertex(kb, self.V[v] + self.d * self.wedge_normal[(v, wb)])
            rows = _arc_rows(self.V[v], self.wedge_normal[(v, wa)],
                             self.wedge_normal[(v, wb)], self.d)
            self.arc_key[key] = (self.add_edge(pa, pb, rows), pa)
        e, start = self.arc_key[key]
        return e, start == self.vkey(ka)

    def vkey(self, key):
        return self.vertex(key, None)

    def _triangle(self, v, a, b, c):
        """Homogeneous rows (DEGREE+1, 3, 4) of the corner triangle and its error."""
        na, nb, nc = (self.wedge_normal[(v, w)] for w in (a, b, c))
        arc = elevate_to(_arc_rows(np.zeros(3), na, nb, 1.0), DEGREE)  # sphere (X, W)

        def middle(u):
            h = np.einsum("si,ik->sk", bernstein_1d(DEGREE, tuple(u)), arc)
            X, W = h[:, :3], h[:, 3]
            q = X / W[:, None]
            cq = np.clip(q @ nc, -1.0, 1.0)
            cw = W * np.sqrt((1.0 + cq) / 2.0)
            return np.concatenate([cw[:, None] * (q + nc) / (1.0 + cq)[:, None],
                                   cw[:, None]], axis=1)

        ends = middle(np.array([0.0, 1.0]))[None, None, :, None, :]  # (1, 1, 2, 1, 4)
        H_in = middle(_fit_params())[None, None, :, None, :]
        mid = _fit(np.repeat(ends, 3, axis=3), np.repeat(H_in, 3, axis=3))[0, 0, :, 0]
        sphere = np.stack([arc, mid, arc[:, 3:] * np.r_[nc, 1.0]], axis=1)  # (n+1, 3, 4)
        # onto the ball of radius d around v: (Y, w) -> (w·v + d·Y, w)
        H = np.concatenate([sphere[..., 3:] * self.V[v] + self.d * sphere[..., :3],
                            sphere[..., 3:]], axis=-1)
        uc, th = np.linspace(0.0, 1.0, _CHECK[0]), np.linspace(0.0, 1.0, _CHECK[1])
        pts = _eval_rows(np.einsum("si,irk->srk", bernstein_1d(DEGREE, tuple(uc)), H), th)
        err = float(np.abs(np.linalg.norm(pts - self.V[v], axis=-1) - abs(self.d)).max())
        return H, err

    def build(self) -> FaceBlock | None:
        polesF, weightsF, loops, fwd, element = [], [], [], [], []
        for v, cyc in self._cycles():
            n = [self.wedge_normal[(v, w)] for w in cyc]
            # counter-clockwise seen from outside: the fan's first triangle decides
            if np.linalg.det(np.array([n[0], n[1], n[2]])) < 0:
                cyc = [cyc[0]] + cyc[:0:-1]
            tris = [(cyc[0], cyc[i], cyc[i + 1]) for i in range(1, len(cyc) - 1)]
            made = [self._triangle(v, *t) for t in tris]
            err = max(m[1] for m in made)
            if err > self.tol:
                self.open += 1
                continue
            self.filled += 1
            self.max_error = max(self.max_error, err)
            for (a, b, c), (H, _e) in zip(tris, made, strict=True):
                ab, f_ab = self._arc_edge(v, a, b)
                bc, f_bc = self._arc_edge(v, b, c)
                ac, f_ac = self._arc_edge(v, a, c)
                pc_ = self.vkey(("vw", v, c))
                self.degenerate.append(self.add_edge(pc_, pc_, np.repeat(
                    np.r_[self.V[v] + self.d * self.wedge_normal[(v, c)], 1.0][None], 3, 0)))
                loops.append((ab, bc, self.degenerate[-1], ac))
                fwd.append((f_ab, f_bc, False, not f_ac))
                polesF.append(H[..., :3] / H[..., 3:])
                weightsF.append(H[..., 3])
                element.append(v)
        if not loops:
            return None
        blk = _block(polesF, weightsF, loops, fwd, element)
        # the v=0 row runs along its edge only when that arc runs from a to b
        flip = ~blk.loop_forward[:, 0]
        blk.pcurve_uv[flip, 0] = blk.pcurve_uv[flip, 0, ::-1]
        return blk
