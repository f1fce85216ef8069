"""End tangents of the Hermite edges: a proper fan around every vertex side.

At a mesh vertex the edge curves leave in the tangent plane of the vertex (of one side,
at a crease); each face corner there is regular only if, seen along the normal, its two
edges leave in counter-clockwise order at an angle between 0 and 180° (its corner
Jacobian is |t₁||t₂| sin of that angle).  The chord projected onto the tangent plane
gives that order whenever the normal is within 90° of the faces and the fan is not too
thin; on real data (thin triangles next to a crease whose tangent m_A × m_B is fixed by
the normals, normals far from their faces) it often does not.

:func:`fix_fans` measures every corner.  In each vertex side with a bad corner the
*free* end tangents (those of Hermite edges; LN and crease tangents are fixed) are
spread over the angle left between the fixed ones, in proportion to the faces' own
corner angles, with the rotation that best matches the projected chords (a closed fan
without fixed tangents).  Corners that stay bad -- a fan of one face between two crease
tangents 180° apart (an "ear" on a smooth crease), or fixed tangents out of order -- are
returned for the caller (:mod:`.build` inserts a vertex there, or turns the LN edge
into a Hermite one).
"""

from __future__ import annotations

import numpy as np

from . import edges as ek

MIN_ANGLE = np.radians(2.0)  # corner angles kept within [MIN_ANGLE, 180° - MIN_ANGLE]


def _unit(x):
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-300)


def corner_ends(faces, edges, face_edges):
    """For every face corner (F, 3): the (edge, end) of its two edges at the corner vertex,
    ``into`` towards the next corner (k+1) and ``out`` towards the previous one (k+2)."""
    F = len(faces)
    k = np.arange(3)
    e_in = face_edges[:, (k + 2) % 3]  # edge (v_k, v_{k+1}) is opposite corner k+2
    e_out = face_edges[:, (k + 1) % 3]
    v = faces
    end_in = (edges[e_in, 0] != v).astype(np.int64)
    end_out = (edges[e_out, 0] != v).astype(np.int64)
    assert e_in.shape == (F, 3)
    return e_in, end_in, e_out, end_out


def end_directions(cubics: np.ndarray) -> np.ndarray:
    """(E, 2, 3) unit tangent directions leaving each end of the cubics into the edge."""
    return _unit(np.stack([cubics[:, 1] - cubics[:, 0], cubics[:, 2] - cubics[:, 3]], axis=1))


def corner_angles(dirs, normals, e_in, end_in, e_out, end_out) -> np.ndarray:
    """(F, 3) signed angle from the 'into' tangent to the 'out' tangent around the corner
    normal (positive counter-clockwise)."""
    a = dirs[e_in, end_in]
    b = dirs[e_out, end_out]
    s = np.einsum("fkd,fkd->fk", np.cross(a, b), normals)
    c = np.einsum("fkd,fkd->fk", a, b)
    return np.arctan2(s, c)


def fix_fans(st, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Respread the free (Hermite) end tangents of vertex sides with a bad corner.

    Args:
        st: the build state (faces, edges, face_edges, wedge, cn, kind, V).
        dirs: (E, 2, 3) current end directions (edited in place for free ends).

    Returns:
        (F, 3) corner angles after the fix, and (F, 3) bool corners still bad.
    """
    faces, edges = st.faces, st.edges
    e_in, end_in, e_out, end_out = corner_ends(faces, edges, st.face_edges)
    ang = corner_angles(dirs, st.cn, e_in, end_in, e_out, end_out)
    lo, hi = corner_bounds(st.V, faces)
    bad = (ang < lo) | (ang > hi)
    if not bad.any():
        return ang, bad
    free = st.kind == ek.HERMITE  # per edge: both ends free
    chord = st.V[edges[:, 1]] - st.V[edges[:, 0]]
    for w in np.unique(st.wedge[bad]):
        f, k = np.nonzero(st.wedge == w)
        _respread(st, dirs, free, chord, f, k, e_in, end_in, e_out, end_out, lo[f, k], hi[f, k])
    ang = corner_angles(dirs, st.cn, e_in, end_in, e_out, end_out)
    bad = (ang < lo) | (ang > hi)
    return ang, bad


def corner_bounds(V, faces):
    """(F, 3) allowed range of every corner's tangent angle: [lo, hi] with
    lo = min(MIN_ANGLE, half the face's own corner angle) and hi likewise from 180°, so
    that thin faces keep their thin corners (turning a long edge to widen one would bend
    it across the face)."""
    k = np.arange(3)
    a = V[faces[:, (k + 1) % 3]] - V[faces]
    b = V[faces[:, (k + 2) % 3]] - V[faces]
    alpha = np.arctan2(np.linalg.norm(np.cross(a, b), axis=2), np.einsum("fkd,fkd->fk", a, b))
    lo = np.minimum(MIN_ANGLE, 0.5 * alpha)
    hi = np.pi - np.minimum(MIN_ANGLE, 0.5 * (np.pi - alpha))
    return lo, hi


def _respread(st, dirs, free, chord, f, k, e_in, end_in, e_out, end_out, lo, hi) -> None:
    """One vertex side: order its corners into a fan and move the free tangents."""
    m = st.cn[f[0], k[0]]
    b1 = _unit(np.cross(m, [1.0, 0, 0] if abs(m[0]) < 0.9 else [0, 1.0, 0]))
    b2 = np.cross(m, b1)
    ins = list(zip(e_in[f, k].tolist(), end_in[f, k].tolist(), strict=True))
    outs = list(zip(e_out[f, k].tolist(), end_out[f, k].tolist(), strict=True))
    order, closed = _fan_order(ins, outs)
    if order is None:
        return  # not a simple fan (does not happen on a cleaned mesh)
    chain = [ins[j] for j in order] + ([] if closed else [outs[order[-1]]])

    def angle_of(d):
        return float(np.arctan2(d @ b2, d @ b1))

    theta = [angle_of(dirs[e[0], e[1]]) for e in chain]
    is_free = [bool(free[e[0]]) for e in chain]
    length = [float(np.linalg.norm(chord[e[0]])) for e in chain]
    new = least_change_angles(theta, is_free, length, closed, lo[order], hi[order])
    if new is None:
        return
    for e, t, fr in zip(chain, new, is_free, strict=True):
        if fr:
            dirs[e[0], e[1]] = np.cos(t) * b1 + np.sin(t) * b2


def least_change_angles(theta, is_free, weight, closed: bool, lo=MIN_ANGLE,
                        hi=np.pi - MIN_ANGLE):
    """Smallest weighted change of the free angles that puts every corner of a fan within
    [lo, hi].

    Args:
        theta: current angles of the fan's edges in counter-clockwise order.
        is_free: which of them may move.
        weight: their weights (the edge lengths: turning a long edge bends it more).
        closed: the fan goes all around (corner n-1 joins the last edge to the first,
            one full turn).
        lo, hi: bounds of the corner angles (scalars or one per corner).

    Returns:
        The new angles (fixed ones unchanged), or None where no choice works (fixed
        tangents out of order or too far apart, e.g. a one-face fan between two crease
        tangents 180° apart).
    """
    from scipy.optimize import minimize

    n = len(theta)
    th = np.array(theta, float)
    # unwrap: consecutive differences in (-pi, pi]
    for j in range(1, n):
        th[j] = th[j - 1] + (th[j] - th[j - 1] + np.pi) % (2 * np.pi) - np.pi
    corners = [(j, j + 1, 0.0) for j in range(n - 1)]
    if closed:
        total = th[-1] - th[0] + (th[0] + 2 * np.pi - th[-1] + np.pi) % (2 * np.pi) - np.pi
        if abs(total - 2 * np.pi) > 1e-6:  # the projected fan does not wind once
            th = th[0] + 2 * np.pi * np.arange(n) / n
        corners.append((n - 1, 0, 2 * np.pi))
    fr = np.nonzero(is_free)[0]
    if len(fr) == 0:
        return None
    w = np.maximum(np.asarray(weight, float)[fr], 1e-300)
    w = w / w.max()

    def full(x):
        out = th.copy()
        out[fr] = x
        return out

    # the corner angles are linear in the free angles: gaps = G x + c
    C = np.zeros((len(corners), n))
    wraps = np.zeros(len(corners))
    for i, (j0, j1, wrap) in enumerate(corners):
        C[i, j1] += 1.0
        C[i, j0] -= 1.0
        wraps[i] = wrap
    G = C[:, fr]
    fixed = np.setdiff1d(np.arange(n), fr)
    c = C[:, fixed] @ th[fixed] + wraps

    def gaps(x):
        return G @ x + c

    lo = np.broadcast_to(np.asarray(lo, float), (len(corners),))
    hi = np.broadcast_to(np.asarray(hi, float), (len(corners),))
    cons = [{"type": "ineq", "fun": lambda x: gaps(x) - lo, "jac": lambda x: G},
            {"type": "ineq", "fun": lambda x: hi - gaps(x), "jac": lambda x: -G}]
    x0 = th[fr]
    res = minimize(lambda x: float(np.sum(w * (x - x0) ** 2)), x0, jac=lambda x: 2 * w * (x - x0),
                   constraints=cons, method="SLSQP", options={"maxiter": 200, "ftol": 1e-12})
    g = gaps(res.x)
    if not (g >= lo - 1e-9).all() or not (g <= hi + 1e-9).all():
        return None
    return full(res.x)


def _fan_order(ins, outs):
    """Corners of a vertex side in counter-clockwise order: corner j's 'out' edge is the
    next corner's 'in' edge.  Returns (order, closed) or (None, False)."""
    by_in = {e[0]: j for j, e in enumerate(ins)}
    out_edges = {o[0] for o in outs}
    starts = [j for j, e in enumerate(ins) if e[0] not in out_edges]
    closed = not starts
    order = [starts[0] if starts else 0]
    while len(order) < len(ins):
        j = by_in.get(outs[order[-1]][0])
        if j is None or j in order:
            return None, False
        order.append(j)
    return order, closed
