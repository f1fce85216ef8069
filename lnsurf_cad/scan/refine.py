"""Local refinement of a triangle mesh by bisecting edges (conforming, no T-junctions).

The longest edge of every marked triangle is bisected; a triangle with split edges is
cut into 2 (one split edge: from its midpoint to the opposite corner), 3 (two: the
midpoints joined, the quadrilateral left cut along its shorter diagonal) or 4 (three:
the red 1-to-4 split).  Orientation is kept.  New points are returned separately so that
the caller can move them onto its reference surface.
"""

from __future__ import annotations

import numpy as np


def bisect_longest_edges(V: np.ndarray, F: np.ndarray, marked: np.ndarray, place=None):
    """Split the longest edge of every marked triangle.

    Args:
        V: (n, 3) points; F: (T, 3) triangles; marked: triangle ids.
        place: optional callable(ends (m, 2) vertex ids) -> (m, 3) the points that split
            those edges (default: their midpoints).

    Returns:
        (new points (m, 3): the edge midpoints, appended after V by the new faces;
        new faces (T', 3)).
    """
    F = np.asarray(F, dtype=np.int64)
    marked = np.unique(np.asarray(marked, dtype=np.int64))
    if not len(marked):
        return np.zeros((0, 3)), F
    # edges are keyed by the positions of their ends: vertex copies at one point (the
    # sheets of a split non-manifold vertex) share their midpoints, so nothing cracks
    _, canon = np.unique(np.asarray(V, float), axis=0, return_inverse=True)
    canon = canon.reshape(-1)
    a, b = canon[F], canon[np.roll(F, -1, axis=1)]  # side s: corner s -> s+1
    length = np.linalg.norm(V[np.roll(F, -1, axis=1)] - V[F], axis=2)
    side = np.argmax(length[marked], axis=1)
    lo = np.minimum(a[marked, side], b[marked, side])
    hi = np.maximum(a[marked, side], b[marked, side])
    n = len(V)
    keys = np.unique(lo * n + hi)
    mid_id = {int(k): n + i for i, k in enumerate(keys)}
    first = np.zeros(int(canon.max()) + 1, dtype=np.int64)
    first[canon[::-1]] = np.arange(len(canon))[::-1]  # a vertex at each position
    ends = np.stack([first[keys // n], first[keys % n]], axis=1)
    new_points = 0.5 * (V[ends[:, 0]] + V[ends[:, 1]]) if place is None else place(ends)
    sk = np.minimum(a, b) * n + np.maximum(a, b)  # (T, 3) side keys
    hit = np.isin(sk, keys)
    out = [F[~hit.any(axis=1)]]
    rows = []
    for t in np.flatnonzero(hit.any(axis=1)).tolist():
        c = F[t].tolist()
        m = [mid_id.get(int(sk[t, s]), -1) for s in range(3)]
        rows += _cut(c, m, V, new_points, n)
    if rows:
        out.append(np.array(rows, dtype=np.int64))
    return new_points, np.concatenate(out)


def _cut(c, m, V, new_points, n):
    """Triangles of one triangle c (3 corners) with midpoints m[s] on side s (-1: none)."""
    k = sum(x >= 0 for x in m)
    if k == 3:
        return [[c[0], m[0], m[2]], [m[0], c[1], m[1]], [m[2], m[1], c[2]], [m[0], m[1], m[2]]]
    if k == 1:
        s = next(i for i in range(3) if m[i] >= 0)
        p, q, r = c[s], c[(s + 1) % 3], c[(s + 2) % 3]
        return [[p, m[s], r], [m[s], q, r]]
    # two split sides: the corner between them gets a triangle, the rest is a quad
    s = next(i for i in range(3) if m[i] < 0)  # the unsplit side s: c[s] -> c[s+1]
    p, q, r = c[s], c[(s + 1) % 3], c[(s + 2) % 3]
    mq, mr = m[(s + 1) % 3], m[(s + 2) % 3]  # on q->r and r->p
    corner = [mq, r, mr]
    quad = [p, q, mq, mr]

    def pt(i):
        return V[i] if i < n else new_points[i - n]

    d02 = np.linalg.norm(pt(quad[0]) - pt(quad[2]))
    d13 = np.linalg.norm(pt(quad[1]) - pt(quad[3]))
    if d02 <= d13:
        return [corner, [quad[0], quad[1], quad[2]], [quad[0], quad[2], quad[3]]]
    return [corner, [quad[0], quad[1], quad[3]], [quad[1], quad[2], quad[3]]]
