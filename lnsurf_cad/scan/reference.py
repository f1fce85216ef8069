"""A smooth reference surface of a scanned mesh: moving-least-squares quadric fits.

A point X is projected onto the scan by fitting, in the frame of the weighted mean
normal n of its k nearest scan vertices, the height function

    z = c_0 x² + c_1 x y + c_2 y² + c_3 x + c_4 y + c_5

by least squares with Gaussian weights exp(−(|P_i − X| / 0.6 h)²) (h: distance to the
k-th neighbour, coordinates scaled by h; neighbours whose normals turn away from the
nearest vertex's are on another sheet, as at thin parts, and get no weight), and moving
X by c_5 along n; three such steps.
The reference normal is the fitted height field's, (−c_3, −c_4, 1) in that frame.  The
fit over k ≈ 12 vertices (about two rings) averages out scan noise of the order of
the vertex spacing while following curvature (quadratic precision: points of a quadric
sampled densely are reproduced up to the sampling's round-off).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..mesh.normals import angle_weighted_normals

#: neighbours of a fit
NEIGHBOURS = 12
#: projection steps
STEPS = 3
#: neighbours whose normal makes a cosine below this with the nearest vertex's belong to
#: another sheet of the surface and are left out of the fit
SAME_SHEET = 0.3
#: a fit on one side of a crease uses the scan vertices within this angle (degrees) of the
#: side's normal (the scan's crease vertices carry the mean of their sides' normals)
SIDE_ANGLE = 25.0


@dataclass(frozen=True)
class SmoothReference:
    """MLS projection onto a scan (module docstring).

    Attributes:
        points: (P, 3) scan vertices; normals: (P, 3) their unit normals (orientation).
        tree: k-d tree of the points.
        neighbours: k of the fits.
    """

    points: np.ndarray
    normals: np.ndarray
    tree: cKDTree
    neighbours: int = NEIGHBOURS

    @classmethod
    def from_mesh(cls, vertices, faces, normals=None, neighbours: int = NEIGHBOURS):
        """Reference of a triangle mesh (normals: given per vertex, else angle-weighted)."""
        V = np.asarray(vertices, dtype=float)
        F = np.asarray(faces, dtype=np.int64)
        used = np.unique(F)
        N = angle_weighted_normals(V, F) if normals is None else np.asarray(normals, float)
        P, N = _one_point_per_position(V[used], N[used])
        return cls(points=P, normals=N, tree=cKDTree(P), neighbours=int(min(neighbours, len(P))))

    def project(self, X, chunk: int = 20000, neighbours: int | None = None, hint=None,
                sheet=None) -> tuple[np.ndarray, np.ndarray]:
        """Points X (M, 3) moved onto the reference, and the reference normals there
        (fits over ``neighbours`` scan vertices, default :attr:`neighbours`).  With
        ``hint`` (M, 3) unit normals, a fit uses only the scan vertices whose normals are
        within SIDE_ANGLE of its hint: one side of a crease.  ``sheet`` (M, 3) unit
        normals choose the sheet at thin parts (default: the nearest scan vertex's)."""
        X = np.asarray(X, dtype=float)
        k = int(min(neighbours or self.neighbours, len(self.points)))
        chunk = max(1, chunk * self.neighbours // k)
        out, nrm = np.empty_like(X), np.empty_like(X)
        for s in range(0, len(X), chunk):
            h = None if hint is None else np.asarray(hint, float)[s:s + chunk]
            sh = None if sheet is None else np.asarray(sheet, float)[s:s + chunk]
            out[s:s + chunk], nrm[s:s + chunk] = self._project(X[s:s + chunk], k, h, sh)
        return out, nrm

    def _project(self, X, k, hint=None, sheet=None):
        for _ in range(STEPS):
            d, idx = self.tree.query(X, k)
            d, idx = d.reshape(len(X), k), idx.reshape(len(X), k)
            h = np.maximum(d[:, -1:], 1e-300)
            w = np.exp(-(d / (0.6 * h)) ** 2)
            # only the sheet of the nearest vertex: at thin parts (ears, fins) the nearest
            # points include the other side, whose normals point the other way
            Ni = self.normals[idx]
            own = Ni[:, 0] if sheet is None else sheet
            same = np.einsum("pkd,pd->pk", Ni, own) > SAME_SHEET
            same = np.where(same.any(axis=1, keepdims=True), same,
                            np.einsum("pkd,pd->pk", Ni, Ni[:, 0]) > SAME_SHEET)
            if hint is None:
                w = w * same
            else:  # one side of a crease (no scan vertex on it: the plain fit)
                side = np.einsum("pkd,pd->pk", Ni, hint) > np.cos(np.radians(SIDE_ANGLE))
                w = np.where(side.any(axis=1, keepdims=True), w * side, w * same)
            n = np.einsum("pk,pkd->pd", w, Ni)
            n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
            helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
            e1 = np.cross(n, helper)
            e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
            e2 = np.cross(n, e1)
            D = (self.points[idx] - X[:, None, :]) / h[:, :, None]
            x = np.einsum("pkd,pd->pk", D, e1)
            y = np.einsum("pkd,pd->pk", D, e2)
            z = np.einsum("pkd,pd->pk", D, n)
            A = np.stack([x * x, x * y, y * y, x, y, np.ones_like(x)], axis=-1)
            if hint is not None:  # one side only: a plane (a quadric extrapolates badly)
                A = A * np.array([0.0, 0, 0, 1, 1, 1])
            Aw = A * w[..., None]
            G = np.einsum("pki,pkj->pij", Aw, A) + 1e-9 * np.eye(6)
            c = np.linalg.solve(G, np.einsum("pki,pk->pi", Aw, z)[..., None])[..., 0]
            X = X + (c[:, 5] * h[:, 0])[:, None] * n
        normal = n - c[:, 3:4] * e1 - c[:, 4:5] * e2
        return X, normal / np.linalg.norm(normal, axis=1, keepdims=True)


def _one_point_per_position(P, N):
    """Scan vertices at one position (the sheets of a split non-manifold vertex) become
    one point with their mean normal; where a copy's normal is more than 45° from that
    mean (two copies more than 90° apart: sheets folded onto each other, as at
    ``bunny.ply``'s holes, 121 of its 199 such positions) the position is left out, since
    the nearest point decides which sheet a fit follows (:data:`SAME_SHEET`) and either
    copy could be the nearest."""
    _, first, inv, count = np.unique(P, axis=0, return_index=True, return_inverse=True,
                                     return_counts=True)
    inv = inv.reshape(-1)
    if (count == 1).all():
        return P, N
    mean = np.zeros((len(count), 3))
    np.add.at(mean, inv, N)
    mean /= np.maximum(np.linalg.norm(mean, axis=1, keepdims=True), 1e-300)
    agree = np.ones(len(count), bool)
    np.logical_and.at(agree, inv, np.einsum("pd,pd->p", N, mean[inv]) > np.cos(np.pi / 4))
    keep = agree & (np.linalg.norm(mean, axis=1) > 0)
    return P[first[keep]], mean[keep]
