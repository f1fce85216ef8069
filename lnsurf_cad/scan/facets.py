"""The scan's own faceting: how far a smooth surface through its vertices stands off
its flat triangles, and distances to the scan measured with it.

A scan's triangles are chords of the scanned surface.  Where they are large against the
curvature (the ears of a decimated bunny), every smooth surface through the scan's
vertices leaves them by the triangles' sagitta: the LN surface through *every* vertex of
``bunny_ipc.ply`` is 1.0e-2 × size from its triangles (44 % of its elements beyond
1e-3 × size), and of ``bunny.ply`` 3.4e-3 × size.  The measure of that is the cubic PN
triangle of Vlachos, Peters, Boyd and Mitchell (2001), which interpolates the three
vertices and is tangent to their normals (its edges depend on the edge's two ends only,
so it is C⁰ across the scan): :func:`pn_normal_offset` gives its offset along the
triangle's normal at a barycentric point, :meth:`CurvedScan.faceting` the largest one of
each triangle (the conversion reports the scan's largest).  :meth:`CurvedScan.distances`
measures points against the flat and the curved triangles (the distance to the curved
scan is that of the closest point of the flat triangle moved by this offset).  It is not
the conversion's criterion: the interpolant of every vertex of ``bunny_ipc.ply`` is still
4.9e-3 × size from the curved scan, as two smooth surfaces through the same coarse
triangles differ by that much; the conversion judges the flat triangles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .distance import TriangleSet, closest_on_triangles


def pn_normal_offset(P, N, bary) -> np.ndarray:
    """Offset of the PN triangle from its flat triangle along the triangle's unit normal.

    Args:
        P: (n, 3, 3) triangle corners; N: (n, 3, 3) unit corner normals (oriented as the
            triangle); bary: (n, 3) barycentric coordinates of the points.

    Returns:
        (n,) signed offsets (positive on the side of the triangle's normal).
    """
    P1, P2, P3 = P[:, 0], P[:, 1], P[:, 2]
    N1, N2, N3 = N[:, 0], N[:, 1], N[:, 2]

    def w(i, j, n):  # (P_j - P_i)·N_i, Vlachos et al. (2001), eq. for b_210 ...
        return np.einsum("nd,nd->n", j - i, n)[:, None]

    b210 = (2 * P1 + P2 - w(P1, P2, N1) * N1) / 3
    b120 = (2 * P2 + P1 - w(P2, P1, N2) * N2) / 3
    b021 = (2 * P2 + P3 - w(P2, P3, N2) * N2) / 3
    b012 = (2 * P3 + P2 - w(P3, P2, N3) * N3) / 3
    b102 = (2 * P3 + P1 - w(P3, P1, N3) * N3) / 3
    b201 = (2 * P1 + P3 - w(P1, P3, N1) * N1) / 3
    E = (b210 + b120 + b021 + b012 + b102 + b201) / 6
    b111 = E + (E - (P1 + P2 + P3) / 3) / 2
    u, v, s = (bary[:, k:k + 1] for k in range(3))
    X = (P1 * u**3 + P2 * v**3 + P3 * s**3
         + 3 * (b210 * u * u * v + b120 * u * v * v + b021 * v * v * s
                + b012 * v * s * s + b102 * u * s * s + b201 * u * u * s)
         + 6 * b111 * u * v * s)
    flat = P1 * u + P2 * v + P3 * s
    n = np.cross(P2 - P1, P3 - P1)
    n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    return np.einsum("nd,nd->n", X - flat, n)


def barycentric(Q, A, B, C) -> np.ndarray:
    """(n, 3) barycentric coordinates of points Q in the planes of triangles (A, B, C)."""
    v0, v1, v2 = B - A, C - A, Q - A
    d00, d01, d11 = (np.einsum("nd,nd->n", a, b) for a, b in ((v0, v0), (v0, v1), (v1, v1)))
    d20, d21 = np.einsum("nd,nd->n", v2, v0), np.einsum("nd,nd->n", v2, v1)
    den = np.where(np.abs(d00 * d11 - d01**2) > 0, d00 * d11 - d01**2, 1.0)
    b1 = (d11 * d20 - d01 * d21) / den
    b2 = (d00 * d21 - d01 * d20) / den
    return np.clip(np.stack([1 - b1 - b2, b1, b2], axis=1), 0.0, 1.0)


@dataclass(frozen=True)
class CurvedScan:
    """A scan's triangles with unit corner normals, for distances to its PN surface."""

    triangles: TriangleSet
    corner_normals: np.ndarray  # (F, 3, 3)

    def distances(self, points, chunk: int = 200000):
        """(flat, curved): (M,) distances of the points to the flat triangles and to the
        triangles curved by the corner normals (see the module docstring)."""
        P = np.asarray(points, float)
        flat, curved = np.empty(len(P)), np.empty(len(P))
        T = self.triangles
        for s in range(0, len(P), chunk):
            X = P[s:s + chunk]
            d, t = T.closest(X)
            A, B, C = (T.vertices[T.faces[t, i]] for i in range(3))
            Q = closest_on_triangles(X, A, B, C)
            a = pn_normal_offset(np.stack([A, B, C], 1), self.corner_normals[t],
                                 barycentric(Q, A, B, C))
            n = np.cross(B - A, C - A)
            n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
            r = X - Q
            h = np.einsum("nd,nd->n", r, n)
            flat[s:s + chunk] = d
            curved[s:s + chunk] = np.sqrt(np.maximum(np.einsum("nd,nd->n", r, r) - h * h, 0)
                                          + (h - a) ** 2)
        return flat, curved

    def faceting(self, level: int = 3, chunk: int = 100000) -> np.ndarray:
        """(F,) largest |offset| of each triangle's PN surface from it, sampled on the
        barycentric grid of ``level`` (the corners are on both)."""
        from ..preview.scene import triangle_grid

        rst, _ = triangle_grid(level)
        F = self.triangles.faces
        out = np.empty(len(F))
        m = len(rst)
        for s in range(0, len(F), chunk):
            P = self.triangles.vertices[F[s:s + chunk]]
            n = len(P)
            off = pn_normal_offset(np.repeat(P, m, 0),
                                   np.repeat(self.corner_normals[s:s + chunk], m, 0),
                                   np.tile(rst, (n, 1)))
            out[s:s + chunk] = np.abs(off).reshape(n, m).max(axis=1)
        return out
