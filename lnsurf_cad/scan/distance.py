"""Distances from points to a triangle mesh (vectorised; k-d tree of the triangles).

:func:`closest_on_triangles` is the closest-point test of Ericson, *Real-Time Collision
Detection* (2005), Sec. 5.1.5, vectorised over point–triangle pairs: the Voronoi region
of the point (a vertex, an edge or the inside) decides the closest point.  A
:class:`TriangleSet` checks, for every query point, the triangles whose centres are
among its nearest ones and whose bounding spheres can still hold a closer point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


def _dot(a, b):
    return np.einsum("...d,...d->...", a, b)


def closest_on_triangles(P, A, B, C) -> np.ndarray:
    """Closest points (n, 3) on the triangles (A, B, C) to the points P (all (n, 3))."""
    ab, ac, ap = B - A, C - A, P - A
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    bp = P - B
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    cp = P - C
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    denom = va + vb + vc
    with np.errstate(divide="ignore", invalid="ignore"):
        v = vb / denom
        w = vc / denom
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    Q = A + v[:, None] * ab + w[:, None] * ac  # inside
    regions = [
        (vc <= 0) & (d1 >= 0) & (d3 <= 0), A + t_ab[:, None] * ab,  # edge AB
        (vb <= 0) & (d2 >= 0) & (d6 <= 0), A + t_ac[:, None] * ac,  # edge AC
        (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), B + t_bc[:, None] * (C - B),  # edge BC
        (d6 >= 0) & (d5 <= d6), C,
        (d3 >= 0) & (d4 <= d3), B,
        (d1 <= 0) & (d2 <= 0), A,
    ]
    # later entries take precedence (vertex regions over edges over the inside)
    for mask, point in zip(regions[0::2], regions[1::2], strict=True):
        Q = np.where(mask[:, None], point, Q)
    return Q


@dataclass(frozen=True)
class TriangleSet:
    """Triangles (V, F) with a k-d tree of their centres for distance queries."""

    vertices: np.ndarray
    faces: np.ndarray
    centres: np.ndarray
    radius: float  # largest distance from a centre to its corners
    tree: cKDTree

    @classmethod
    def of(cls, vertices, faces) -> TriangleSet:
        V = np.asarray(vertices, dtype=float)
        F = np.asarray(faces, dtype=np.int64)
        c = V[F].mean(axis=1)
        r = float(np.linalg.norm(V[F] - c[:, None, :], axis=2).max()) if len(F) else 0.0
        return cls(vertices=V, faces=F, centres=c, radius=r, tree=cKDTree(c))

    def distance(self, points, k: int = 8, chunk: int = 20000) -> np.ndarray:
        """(M,) distance of every point to the triangles (see :meth:`closest`)."""
        return self.closest(points, k, chunk)[0]

    def closest(self, points, k: int = 8, chunk: int = 20000):
        """(M,) distance of every point to the triangles and (M,) the nearest triangle.

        The k triangles with the nearest centres are tested; a point whose result could
        still be beaten by a triangle outside them (its distance exceeds the k-th centre
        distance minus the largest triangle radius) is tested again with 4 k."""
        P = np.asarray(points, dtype=float)
        out = np.empty(len(P))
        which = np.empty(len(P), dtype=np.int64)
        k = int(min(k, len(self.faces)))
        for s in range(0, len(P), chunk):
            out[s:s + chunk], which[s:s + chunk] = self._closest(P[s:s + chunk], k)
        return out, which

    def _closest(self, P, k):
        dc, idx = self.tree.query(P, k)
        dc, idx = dc.reshape(len(P), k), idx.reshape(len(P), k)
        d, t = self._exact(P, idx)
        unsure = d > dc[:, -1] - self.radius
        kk = int(min(4 * k, len(self.faces)))
        if unsure.any() and kk > k:
            sel = np.flatnonzero(unsure)
            _, idx2 = self.tree.query(P[sel], kk)
            d[sel], t[sel] = self._exact(P[sel], idx2.reshape(len(sel), kk))
        return d, t

    def _exact(self, P, idx):
        n, k = idx.shape
        tri = self.vertices[self.faces[idx.ravel()]]  # (n k, 3, 3)
        Q = closest_on_triangles(np.repeat(P, k, axis=0), tri[:, 0], tri[:, 1], tri[:, 2])
        d = np.linalg.norm(Q - np.repeat(P, k, axis=0), axis=1).reshape(n, k)
        d = np.where(np.isnan(d), np.inf, d)  # nan: degenerate triangle
        j = np.argmin(d, axis=1)
        return d[np.arange(n), j], idx[np.arange(n), j]
