"""LN crease curves: one cubic per crease edge that is an LN edge for *both* sides.

Along a crease edge the two sides have linear normal fields of their own,
N_A(t) = (1 − t)·A₁ + t·A₂ and N_B(t) = (1 − t)·B₁ + t·B₂ (the side normals with their
lengths).  A curve y with y′·N_A ≡ 0 and y′·N_B ≡ 0 has y′ = λ(t)·N_A × N_B; with λ
constant y′ is quadratic,

    y′(t) = λ·[(1 − t)²·A₁×B₁ + 2t(1 − t)·(A₁×B₂ + A₂×B₁)/2 + t²·A₂×B₂],

so y is a cubic whose end tangents are the crease directions A_k × B_k (the tangents
the crease curves of :mod:`.edges` have too).  It must reach the other end,
∫y′ = v₂ − v₁ = c, three equations.  With A₁, B₁ unit and A₂ = r_A·a₂, B₂ = r_B·b₂
the unknowns are λ and the two length ratios: G(r_A, r_B) = A₁×B₁ + (A₁×B₂ + A₂×B₁)/2
+ A₂×B₂ must be parallel to c (two equations, solved by damped Gauss–Newton from
r = (1, 1), batched), and λ = 3·(c·G)/|G|².  Both sides' LN elements then see their own
linear field along the shared curve, so the crease needs no fallback element (issue 15,
item 2).

The ratios are realised by the wedge lengths: a crease line's sides form chains of
wedges, and ``crease_scales`` sets their lengths along a spanning forest of the
constraint graph (one constraint per non-parallel side of every crease edge).  A side
whose two normals are parallel (a plane) takes any ratio: its field keeps its direction,
and the ratio is only the curve's own parameter speed, so it is kept per edge instead.
Constraints off the forest (a closed crease loop) are not met, and their edges keep the
Hermite crease curve of :mod:`.edges`.
"""

from __future__ import annotations

import numpy as np

RATIO_RANGE = (0.25, 4.0)  # length ratios outside this are not used
CLOSURE_TOL = 1e-11  # |y(1) − v₂| / |c| above this: no LN crease curve with these lengths
MIN_SIN = 1e-3  # sides' normals closer than this at an end: no crease direction there
_ITER = 30


def _unit(x):
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-300)


def _g(A1, A2, B1, B2):
    """G = 3·∫(N_A × N_B) dt for linear fields with end values A₁, A₂ and B₁, B₂."""
    return (np.cross(A1, B1) + 0.5 * (np.cross(A1, B2) + np.cross(A2, B1))
            + np.cross(A2, B2))


def crease_ratios(c, a1, a2, b1, b2, free=None):
    """Length ratios (r_A, r_B) that make G parallel to the chord c (unit normals a, b).

    Gauss–Newton from r = (1, 1) with minimum-norm steps in the weighted variables
    (r − 1)/σ: where the equations leave a ratio free, the step moves the ratios with
    the larger σ.  ``free`` (E, 2) marks the sides whose ratio costs nothing to move (a
    plane side: σ = 100), so a curved side keeps the lengths of its own LN edges.

    Returns:
        r (E, 2) and ok (E,): converged, ratios in RATIO_RANGE.
    """
    a1, a2, b1, b2 = (_unit(np.asarray(x, float)) for x in (a1, a2, b1, b2))
    ch = _unit(np.asarray(c, float))
    P, Q, R, S = np.cross(a1, b1), np.cross(a1, b2), np.cross(a2, b1), np.cross(a2, b2)

    def perp(x):
        return x - np.einsum("ed,ed->e", x, ch)[:, None] * ch

    P, Q, R, S = perp(P), perp(Q), perp(R), perp(S)
    scale = np.maximum(np.linalg.norm(np.cross(a1, b1), axis=1), 1e-300)[:, None]
    sigma = np.ones((len(ch), 2)) if free is None else np.where(free, 100.0, 1.0)
    r = np.ones((len(ch), 2))
    for _ in range(_ITER):
        rA, rB = r[:, :1], r[:, 1:]
        g = (P + 0.5 * (rB * Q + rA * R) + rA * rB * S) / scale
        J = np.stack([(0.5 * R + rB * S) / scale, (0.5 * Q + rA * S) / scale], axis=2)
        step = -sigma * np.einsum("eid,ed->ei", np.linalg.pinv(J * sigma[:, None, :],
                                                                rcond=1e-10), g)
        big = np.abs(step).max(axis=1, keepdims=True)
        step *= np.minimum(1.0, 0.5 / np.maximum(big, 1e-300))  # at most 0.5 per step
        r = np.clip(r + step, 0.05, 20.0)
    rA, rB = r[:, :1], r[:, 1:]
    res = np.linalg.norm(P + 0.5 * (rB * Q + rA * R) + rA * rB * S, axis=1) / scale[:, 0]
    lo, hi = RATIO_RANGE
    ok = (res < 1e-12) & (r >= lo).all(axis=1) & (r <= hi).all(axis=1)
    return r, ok


def crease_ln_cubics(v1, v2, A1, A2, B1, B2):
    """The cubic y′ = λ·N_A × N_B from v1 to v2 for the given (scaled) side normals.

    Returns:
        cubics (E, 4, 3) ending exactly at v2, and ok (E,): the curve closes within
        CLOSURE_TOL, both sides' normals differ at both ends (MIN_SIN) and λ is finite.
    """
    c = v2 - v1
    d0 = np.cross(A1, B1)
    d1 = 0.5 * (np.cross(A1, B2) + np.cross(A2, B1))
    d2 = np.cross(A2, B2)
    G = d0 + d1 + d2
    GG = np.einsum("ed,ed->e", G, G)
    lam = 3.0 * np.einsum("ed,ed->e", c, G) / np.maximum(GG, 1e-300)
    p1 = v1 + lam[:, None] * d0 / 3
    p2 = p1 + lam[:, None] * d1 / 3
    end = p2 + lam[:, None] * d2 / 3
    cl = np.linalg.norm(c, axis=1)
    closure = np.linalg.norm(end - v2, axis=1) / np.maximum(cl, 1e-300)

    def sin(x, y):
        return np.linalg.norm(np.cross(_unit(x), _unit(y)), axis=1)

    ok = ((closure <= CLOSURE_TOL) & (sin(A1, B1) > MIN_SIN) & (sin(A2, B2) > MIN_SIN)
          & np.isfinite(lam) & (GG > 0))
    return np.stack([v1, p1, p2, v2], axis=1), ok


def crease_scales(V, edges, crease, wedge_ends, normals, parallel_sides, links=None):
    """Wedge lengths that realise the crease ratios along a spanning forest.

    Args:
        V: (n, 3) vertices; edges (E, 2).
        crease: (E,) bool, the crease edges.
        wedge_ends: (E, 2, 2) wedge of (side, end) for every edge (side 0/1: its faces).
        normals: (E, 2, 2, 3) unit normals of (side, end).
        parallel_sides: (E, 2) bool, sides whose two normals are parallel.
        links: optional (L, 2) wedge pairs that should have equal lengths (the two
            ruling corners of a cylinder candidate, :mod:`.ruled`); they enter the forest
            after the crease constraints.

    Returns:
        scale_of: dict wedge -> length for the wedges set (the others keep 1), and
        free_ratio (E, 2): the solved ratio per side (used on parallel sides), NaN where
        no crease ratio exists.
    """
    E = len(edges)
    free_ratio = np.full((E, 2), np.nan)
    ce = np.nonzero(crease)[0]
    constraints: list[tuple[int, int, float]] = []  # log s(w1) - log s(w0) = log ratio
    if len(ce):
        n = normals[ce]
        r, ok = crease_ratios(V[edges[ce, 1]] - V[edges[ce, 0]], n[:, 0, 0], n[:, 0, 1],
                              n[:, 1, 0], n[:, 1, 1], parallel_sides[ce])
        free_ratio[ce[ok]] = r[ok]
        for i in np.nonzero(ok)[0]:
            e = ce[i]
            for side in (0, 1):
                if not parallel_sides[e, side]:
                    constraints.append((int(wedge_ends[e, side, 0]),
                                        int(wedge_ends[e, side, 1]), float(r[i, side])))
    if not constraints:
        return {}, free_ratio  # (links alone: every wedge keeps 1, equal already)
    if links is not None:
        constraints += [(int(a), int(b), 1.0) for a, b in np.asarray(links).reshape(-1, 2)]
    return _forest_scales(constraints), free_ratio


def _forest_scales(constraints) -> dict[int, float]:
    """Scales from ratio constraints (w0, w1, r): s(w1) = r·s(w0) on a spanning forest
    chosen in the given order (union–find), propagated from a root of 1 per tree."""
    parent: dict[int, int] = {}

    def find(w):
        parent.setdefault(w, w)
        while parent[w] != w:
            parent[w] = parent[parent[w]]
            w = parent[w]
        return w

    adj: dict[int, list[tuple[int, float]]] = {}
    for w0, w1, ratio in constraints:
        a, b = find(w0), find(w1)
        adj.setdefault(w0, [])
        adj.setdefault(w1, [])
        if a == b:
            continue  # off the forest: not met
        parent[a] = b
        adj[w0].append((w1, ratio))
        adj[w1].append((w0, 1.0 / ratio))
    scale_of: dict[int, float] = {}
    for root in adj:
        if root in scale_of:
            continue
        scale_of[root] = 1.0
        stack = [root]
        while stack:
            w = stack.pop()
            for u, ratio in adj[w]:
                if u not in scale_of:
                    scale_of[u] = scale_of[w] * ratio
                    stack.append(u)
    return scale_of
