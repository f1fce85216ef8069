"""Deviation between an LN surface and the faces it converts, in both directions.

At sample points of every macro element (fixed barycentric positions β in the element,
mapped to the sub-patch that contains them):

* **LN → face**: the LN point x(β) is projected onto the face by Gauss–Newton in the
  face's (u, v), starting at the (u, v) of β in the element's domain triangle; the
  distance |x - S(u*, v*)| to the foot point and the angle between the LN normal (its
  linear field, exactly the surface normal of an LN patch) and the face normal there.
* **face → LN**: the face point S(u(β), v(β)) is projected onto the LN macro element by
  Gauss–Newton over the element's barycentric coordinates (across its three sub-patches,
  clamped to the element, so the distance can only be over-estimated).

Both are foot-point distances (the projection is orthogonal at convergence); points of
an element are compared with its own face only.  The maxima are measured values at the
sample points, not bounds: :func:`sample_betas` gives denser sets for the final figures,
and the OCCT adapter has an independent check (``GeomAPI_ProjectPointOnSurf``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from ..bernstein import idx, tri_basis, tri_indices

_GN_ITER = 8


@cache
def sample_betas(level: int = 1) -> np.ndarray:
    """Barycentric sample positions in a macro element (corners excluded: they are exact).

    level 1: 3 points on each edge (1/4, 1/2, 3/4), the centre, the three sub-patch
    centroids and three points towards the corners (16 points); level ≥ 2: a regular
    grid of step 1/(2·level + 2) without the corners.
    """
    if level <= 1:
        pts = []
        for i in range(3):
            a, b = i, (i + 1) % 3
            for s in (0.25, 0.5, 0.75):
                p = np.zeros(3)
                p[a], p[b] = 1 - s, s
                pts.append(p)
        pts.append(np.full(3, 1 / 3))
        for i in range(3):
            p = np.full(3, 4 / 9)
            p[i] = 1 / 9  # centroid of sub-patch i (corners i+1, i+2, centre)
            pts.append(p)
            q = np.full(3, 1 / 6)
            q[i] = 2 / 3
            pts.append(q)
        out = np.array(pts)
    else:
        n = 2 * level + 2
        ijk = tri_indices(n) / n
        corner = (ijk == 1).any(axis=1)
        out = ijk[~corner]
    out.setflags(write=False)
    return out


def _sub_patch(beta):
    """Sub-patch l (the one not touching corner l, where β_l is smallest) and its local
    (r, s, t): β = r e_{l+1} + s e_{l+2} + t (1/3, 1/3, 1/3)."""
    l = np.argmin(beta, axis=-1)
    b_l = np.take_along_axis(beta, l[..., None], -1)[..., 0]
    b_1 = np.take_along_axis(beta, ((l + 1) % 3)[..., None], -1)[..., 0]
    b_2 = np.take_along_axis(beta, ((l + 2) % 3)[..., None], -1)[..., 0]
    rst = np.stack([b_1 - b_l, b_2 - b_l, 3 * b_l], axis=-1)
    return l, np.clip(rst, 0.0, 1.0)


@cache
def _partials4():
    """(3, 10, 15): ∂/∂r, ∂/∂s, ∂/∂t of a quartic in homogeneous Bernstein form."""
    lo = tri_indices(3)
    P = np.zeros((3, len(lo), 15))
    for m, (i, j, k) in enumerate(lo):
        P[0, m, idx(4, i + 1, j, k)] = 4
        P[1, m, idx(4, i, j + 1, k)] = 4
        P[2, m, idx(4, i, j, k + 1)] = 4
    P.setflags(write=False)
    return P


def ln_points(surface, elem, beta, derivatives=False):
    """LN points at macro-barycentric β (P, 3) of elements ``elem`` (P,), with unit normals
    of the linear field; optionally the derivatives along β1 - β0 and β2 - β0."""
    l, rst = _sub_patch(beta)
    b = surface.patches[elem, l]  # (P, 15, 3)
    B = tri_basis(4, rst)  # (P, 15)
    x = np.matmul(B[:, None, :], b)[:, 0]
    pn = surface.patch_normals[elem, l]  # (P, 3, 3)
    N = np.einsum("pk,pkd->pd", rst, pn)
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    if not derivatives:
        return x, N
    B3 = tri_basis(3, rst)  # (P, 10)
    W = np.einsum("pm,cmn->pcn", B3, _partials4())  # (P, 3 [r s t], 15)
    D = np.matmul(W, b)  # (P, 3, 3): ∂x/∂r, ∂x/∂s, ∂x/∂t
    # dβ directions (-1, 1, 0) and (-1, 0, 1) mapped to (dr, ds, dt)
    out = []
    for dirv in (np.array([-1.0, 1.0, 0.0]), np.array([-1.0, 0.0, 1.0])):
        d_l = dirv[l]
        d_1 = dirv[(l + 1) % 3]
        d_2 = dirv[(l + 2) % 3]
        drst = np.stack([d_1 - d_l, d_2 - d_l, 3 * d_l], axis=-1)  # (P, 3)
        out.append(np.einsum("pc,pcd->pd", drst, D))
    return x, N, out[0], out[1]


def project_to_face(face, x, uv0, tol_uv=1e-10):
    """Foot points of x (M, 3) on the face surface by damped Gauss–Newton from uv0.

    Returns (uv, foot points, distances).  Non-periodic parameters are kept inside the
    surface's ``param_bounds`` (not the trims: the face border is measured separately,
    :func:`boundary_deviation`)."""
    uv = np.array(uv0, float, copy=True)
    u0, u1, v0, v1 = face.param_bounds
    pu, pv = face.periodic
    lo = np.array([u0 if not pu else -np.inf, v0 if not pv else -np.inf])
    hi = np.array([u1 if not pu else np.inf, v1 if not pv else np.inf])
    span = np.array([u1 - u0, v1 - v0])
    uv = np.clip(uv, lo, hi)
    active = np.arange(len(x))
    P = np.empty_like(x)
    for _ in range(_GN_ITER):
        if not len(active):
            break
        p, su, sv = face.eval(uv[active])
        P[active] = p
        r = x[active] - p
        a, b, c = (su * su).sum(1), (su * sv).sum(1), (sv * sv).sum(1)
        g1, g2 = (su * r).sum(1), (sv * r).sum(1)
        lam = 1e-10 * (a + c) + 1e-300
        det = (a + lam) * (c + lam) - b * b
        du = ((c + lam) * g1 - b * g2) / det
        dv = ((a + lam) * g2 - b * g1) / det
        step = np.stack([du, dv], 1)
        step = np.clip(step, -0.25 * span, 0.25 * span)
        uv[active] = np.clip(uv[active] + step, lo, hi)
        done = (np.abs(step) <= tol_uv * span).all(axis=1)
        active = active[~done]
    p, _, _ = face.eval(uv)
    return uv, p, np.linalg.norm(x - p, axis=1)


def _gn_ln(surface, elem, beta, p):
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return _gn_ln_steps(surface, elem, beta, p)


def _gn_ln_steps(surface, elem, beta, p):
    beta = np.array(beta, float, copy=True)
    active = np.arange(len(p))  # points still moving (converged ones drop out)
    for _ in range(_GN_ITER):
        if not len(active):
            break
        e, bt = elem[active], beta[active]
        x, _, d1, d2 = ln_points(surface, e, bt, derivatives=True)
        r = p[active] - x
        a, b, c = (d1 * d1).sum(1), (d1 * d2).sum(1), (d2 * d2).sum(1)
        g1, g2 = (d1 * r).sum(1), (d2 * r).sum(1)
        det = a * c - b * b
        det = np.where(np.abs(det) > 1e-300, det, 1e-300)
        s1 = (c * g1 - b * g2) / det
        s2 = (a * g2 - b * g1) / det
        s1, s2 = np.clip(s1, -0.5, 0.5), np.clip(s2, -0.5, 0.5)
        s1 = np.where(np.isfinite(s1), s1, 0.0)
        s2 = np.where(np.isfinite(s2), s2, 0.0)
        bt = bt + np.stack([-s1 - s2, s1, s2], axis=1)
        bt = np.clip(bt, 0.0, None)
        bt /= bt.sum(axis=1, keepdims=True)
        beta[active] = bt
        active = active[np.maximum(np.abs(s1), np.abs(s2)) >= 1e-13]
    x, _ = ln_points(surface, elem, beta)
    return beta, np.linalg.norm(p - x, axis=1)


def element_neighbours(surface) -> np.ndarray:
    """(T, 3): the element across the edge opposite each corner, -1 on the border."""
    from ..mesh import edge_face_table

    ef = edge_face_table(surface.face_edges, len(surface.edges))  # (E, 2)
    other = ef[surface.face_edges]  # (T, 3, 2)
    me = np.arange(surface.n_elements)[:, None]
    return np.where(other[..., 0] == me, other[..., 1], other[..., 0])


def project_to_ln(surface, elem, beta0, p, neighbours=None, walks: int = 3,
                  return_elements: bool = False):
    """Closest points to p (M, 3) on the LN macro elements ``elem`` (Gauss–Newton over the
    element's barycentric coordinates, clamped to the element).  Where it stops on an
    edge, it continues in the element across that edge; where it stops at a corner, in
    every other element around that vertex (from just inside them: started exactly on
    the shared point, the clamped iteration cannot leave it); up to ``walks`` times.
    Returns (β, distances) (β in the element where the best point was found), and those
    elements too with ``return_elements``."""
    elem = np.asarray(elem).copy()
    beta, d = _gn_ln(surface, elem, np.array(beta0, float, copy=True), p)
    if neighbours is None:
        return (beta, d, elem) if return_elements else (beta, d)
    F = surface.faces
    fans = None
    for _ in range(walks):
        on = beta <= 1e-12
        n_on = on.sum(axis=1)
        cand_w, cand_t2, cand_start = [], [], []
        for i in range(3):  # on edge i (opposite corner i): the neighbour across it
            w = np.nonzero(on[:, i] & (n_on == 1) & (neighbours[elem, i] >= 0))[0]
            if not len(w):
                continue
            t, t2 = elem[w], neighbours[elem[w], i]
            start = np.zeros((len(w), 3))
            for off in (1, 2):  # the two corners of the shared edge keep their weights
                v = F[t, (i + off) % 3]
                pos = np.argmax(F[t2] == v[:, None], axis=1)
                start[np.arange(len(w)), pos] = beta[w, (i + off) % 3]
            start /= np.maximum(start.sum(axis=1, keepdims=True), 1e-300)
            cand_w.append(w)
            cand_t2.append(t2)
            cand_start.append(0.9 * start + 0.1 / 3)
        corner = np.nonzero(n_on == 2)[0]
        if len(corner):  # at a vertex: every other element around it
            if fans is None:
                from ..mesh import vertex_faces

                fans = vertex_faces(F, int(F.max()) + 1)
            fan_el, fan_start = fans
            v = F[elem[corner], np.argmax(~on[corner], axis=1)]
            cnt = fan_start[v + 1] - fan_start[v]
            w = np.repeat(corner, cnt)
            first = np.repeat(fan_start[v] - np.concatenate([[0], np.cumsum(cnt)[:-1]]), cnt)
            t2 = fan_el[first + np.arange(len(w))]
            keep = t2 != elem[w]
            w, t2 = w[keep], t2[keep]
            pos = np.argmax(F[t2] == np.repeat(v, cnt)[keep][:, None], axis=1)
            start = np.full((len(w), 3), 0.05)
            start[np.arange(len(w)), pos] = 0.9
            cand_w.append(w)
            cand_t2.append(t2)
            cand_start.append(start)
        if not cand_w:
            break
        w = np.concatenate(cand_w)
        t2 = np.concatenate(cand_t2)
        b2, d2 = _gn_ln(surface, t2, np.concatenate(cand_start), p[w])
        better = d2 < d[w] - 1e-15
        if not better.any():
            break
        # keep the best improving candidate per point
        j = np.nonzero(better)[0]
        j = j[np.lexsort((d2[j], w[j]))]
        j = j[np.concatenate([[True], w[j][1:] != w[j][:-1]])]
        q = w[j]
        d[q], beta[q], elem[q] = d2[j], b2[j], t2[j]
    return (beta, d, elem) if return_elements else (beta, d)


def _angle(a, b):
    return 2 * np.arctan2(np.linalg.norm(a - b, axis=-1), np.linalg.norm(a + b, axis=-1))


@dataclass
class Deviation:
    """Per-element maxima at the sample points (lengths in model units, angles in rad).

    ``boundary`` is the distance of the element's LN border curves (where the element is
    on the border of the LN surface: a free face edge or a crease) from the face's
    border curve, 0 elsewhere.
    """

    ln_to_face: np.ndarray
    face_to_ln: np.ndarray
    normal_angle: np.ndarray
    samples_per_element: int
    boundary: np.ndarray | None = None

    @property
    def distance(self) -> np.ndarray:
        d = np.maximum(self.ln_to_face, self.face_to_ln)
        return d if self.boundary is None else np.maximum(d, self.boundary)


def boundary_deviation(surface, faces, items, samples=(0.125, 0.25, 0.5, 0.75, 0.875),
                       with_angle: bool = False):
    """Distance of LN border curves from the face border curves (per element, max).

    Args:
        items: list of (element, LN edge index, face number, BoundaryCurve, t at the LN
            edge's first vertex, t at its second vertex).
        with_angle: also the angle between the LN normal field on the border curve and
            the face normal at the foot point on the face border.
    Returns:
        (T,) maxima (0 for elements without border edges); with ``with_angle``, a pair
        (distances, angles in radians).
    """
    from ..bernstein import bernstein_1d

    out = np.zeros(surface.n_elements)
    ang = np.zeros(surface.n_elements)
    if not items:
        return (out, ang) if with_angle else out
    s = np.asarray(samples, float)
    B = bernstein_1d(3, s)  # (S, 4)
    groups: dict = {}
    for it in items:
        groups.setdefault(id(it[3]), []).append(it)
    for its in groups.values():
        curve = its[0][3]
        face = faces[its[0][2]]
        el = np.array([it[0] for it in its])
        e = np.array([it[1] for it in its])
        ta = np.array([it[4] for it in its])
        tb = np.array([it[5] for it in its])
        x = np.einsum("si,eid->esd", B, surface.edge_cubics[e]).reshape(-1, 3)
        t = (ta[:, None] + s[None, :] * (tb - ta)[:, None]).ravel()
        lo = np.repeat(np.minimum(ta, tb), len(s))
        hi = np.repeat(np.maximum(ta, tb), len(s))
        dt = 1e-7 * np.maximum(hi - lo, 1e-300)
        for _ in range(6):
            uv3 = curve.uv(np.concatenate([t - dt, t, t + dt]))
            p3, _, _ = face.eval(uv3)
            pm, p0, pp = np.split(p3, 3)
            c1 = (pp - pm) / (2 * dt[:, None])
            r = x - p0
            step = (r * c1).sum(1) / np.maximum((c1 * c1).sum(1), 1e-300)
            t = np.clip(t + step, lo, hi)
            if np.all(np.abs(step) <= 1e-12 * (hi - lo)):
                break
        uvt = curve.uv(t)
        p, _, _ = face.eval(uvt)
        d = np.linalg.norm(x - p, axis=1).reshape(len(its), len(s)).max(axis=1)
        np.maximum.at(out, el, d)
        if with_angle:
            # the LN point at edge parameter s is β = (1 - s) at the edge's first vertex,
            # s at its second, in the element's corners
            F = surface.faces[el]  # (n, 3)
            va, vb = surface.edges[e, 0], surface.edges[e, 1]
            ia = np.argmax(F == va[:, None], axis=1)
            ib = np.argmax(F == vb[:, None], axis=1)
            beta = np.zeros((len(its), len(s), 3))
            rows = np.arange(len(its))[:, None]
            beta[rows, :, ia[:, None]] += 1 - s[None, :]
            beta[rows, :, ib[:, None]] += s[None, :]
            _, n_ln = ln_points(surface, np.repeat(el, len(s)), beta.reshape(-1, 3))
            a = _angle(n_ln, face.normals(uvt)).reshape(len(its), len(s)).max(axis=1)
            np.maximum.at(ang, el, a)
    return (out, ang) if with_angle else out


def measure(surface, faces, elem_face, elem_uv, level: int = 1, elements=None) -> Deviation:
    """Deviation of the LN elements from their faces (see the module doc).

    Args:
        surface: the LNSurface.
        faces: face sources, indexed by ``elem_face``.
        elem_face: (T,) face of each element; elem_uv: (T, 3, 2) its corners' (u, v).
        level: sample density (:func:`sample_betas`).
        elements: optional subset of element indices to measure (others get 0).
    """
    T = surface.n_elements
    betas = sample_betas(level)
    K = len(betas)
    ln2f = np.zeros(T)
    f2ln = np.zeros(T)
    ang = np.zeros(T)
    sel = np.arange(T) if elements is None else np.asarray(elements, int)
    nbrs = element_neighbours(surface)
    for k in np.unique(elem_face[sel]):
        els = sel[elem_face[sel] == k]
        if not len(els):
            continue
        face = faces[int(k)]
        elem = np.repeat(els, K)
        beta = np.tile(betas, (len(els), 1))
        uv0 = np.einsum("pk,pkd->pd", beta, elem_uv[elem])
        # LN -> face
        x, nx = ln_points(surface, elem, beta)
        uv, _, d = project_to_face(face, x, uv0)
        nf = face.normals(uv)
        a = _angle(nx, nf)
        ln2f[els] = d.reshape(-1, K).max(axis=1)
        ang[els] = a.reshape(-1, K).max(axis=1)
        # face -> LN
        p, _, _ = face.eval(uv0)
        _, d2 = project_to_ln(surface, elem, beta, p, nbrs)
        f2ln[els] = d2.reshape(-1, K).max(axis=1)
    bad = ~np.isfinite(ln2f) | ~np.isfinite(f2ln)  # diverged projections: no figure
    ln2f[bad] = np.inf
    f2ln[bad] = np.inf
    ang[~np.isfinite(ang)] = np.pi
    return Deviation(ln2f, f2ln, ang, K)


def measure_changed(surface, faces, tf, uv, ids, level, cache, items=()):
    """Measure only the elements that changed since the last round (same mesh triangle and
    bit-identical Bézier patches: the construction is local, so most are unchanged)."""
    T = surface.n_elements
    P = surface.patches.reshape(T, -1)
    todo = np.arange(T)
    old = None
    if cache is not None:
        pos = {int(t): i for i, t in enumerate(cache["ids"].tolist())}
        j = np.array([pos.get(int(t), -1) for t in ids.tolist()])
        has = j >= 0
        same = np.zeros(T, bool)
        same[has] = (cache["patches"][j[has]] == P[has]).all(axis=1)
        todo = np.nonzero(~same)[0]
        old = (j, same)
    dev = measure(surface, faces, tf, uv, level=level, elements=todo)
    if old is not None:
        j, same = old
        for name in ("ln_to_face", "face_to_ln", "normal_angle"):
            getattr(dev, name)[same] = cache[name][j[same]]
    new_cache = {"ids": ids.copy(), "patches": P.copy(), "ln_to_face": dev.ln_to_face.copy(),
                 "face_to_ln": dev.face_to_ln.copy(), "normal_angle": dev.normal_angle.copy()}
    bd, b_ang = boundary_deviation(surface, faces, list(items), with_angle=True)
    return Deviation(dev.ln_to_face, dev.face_to_ln, np.maximum(dev.normal_angle, b_ang),
                     dev.samples_per_element, bd), new_cache


def border_items(cm, surface, tf, uv):
    """LN border edges (one element: free face edges and creases) with the face border
    curve they follow and its parameters at their two vertices."""
    from ..mesh import edge_face_table

    ef = edge_face_table(surface.face_edges, len(surface.edges))
    border = np.nonzero((ef >= 0).sum(axis=1) == 1)[0]
    items = []
    for e in border.tolist():
        el = int(ef[e].max())
        k = int(tf[el])
        ga, gb = (int(v) for v in surface.edges[e])
        common = cm.common_edge(ga, gb)
        if common is None:
            continue
        edge, ta, tb = common
        cs = cm.curves.get((k, edge), [])
        if not cs:
            continue
        curve = cs[0]
        if len(cs) > 1:  # a seam used as a border: the pcurve nearest to the element
            c0 = uv[el].mean(axis=0)
            curve = min(cs, key=lambda c: float(np.sum((c.uv(np.array([ta]))[0] - c0) ** 2)))
        items.append((el, e, k, curve, ta, tb))
    return items

