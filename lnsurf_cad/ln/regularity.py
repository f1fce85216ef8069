"""Exact regularity certificate of LN sub-patches.

A sub-patch folds where its Jacobian against the linear normal field,
J = (x_1 × x_2) · N, changes sign (x_1, x_2 the directional derivatives (2), N the
field (7)); in a milling surface a fold is a gouge.  J is a polynomial of degree
3 + 3 + 1 = 7, computed exactly in Bernstein form from the control points.  All
coefficients positive proves J > 0 on the whole triangle; where coefficients are mixed
the patch is subdivided (1-to-4 midpoint split) until each piece is certified or a
negative value (a corner coefficient is a value of J) proves a fold.

With counter-clockwise mesh triangles and normals on the side they face, x_1 × x_2 points
along N, so a regular sub-patch has J > 0.
"""

from __future__ import annotations

import numpy as np

from ..bernstein import derivative_matrices, midpoint_split_matrices, tri_product

DEG_J = 7
REGULAR, FOLDED, UNDECIDED = 0, 1, 2


def jacobian_coefficients(patches: np.ndarray, patch_normals: np.ndarray) -> np.ndarray:
    """Bernstein coefficients of J = (x_1 × x_2)·N.

    Args:
        patches: (..., 15, 3) quartic sub-patch control points.
        patch_normals: (..., 3, 3) vertex normals n1, n2, n3 of each sub-patch.

    Returns:
        (..., 36) degree-7 coefficients.
    """
    lead = patches.shape[:-2]
    b = patches.reshape(-1, 15, 3)
    nrm = patch_normals.reshape(-1, 3, 3)
    out = np.empty((len(b), 36))
    for a in range(0, len(b), 1024):  # blocks that stay in cache
        out[a : a + 1024] = _jacobian_block(b[a : a + 1024], nrm[a : a + 1024])
    return out.reshape(lead + (36,))


def _jacobian_block(b: np.ndarray, nrm: np.ndarray) -> np.ndarray:
    """J for a block of patches with exact sparse Bernstein products (coefficient-major)."""
    D1, D2, _ = derivative_matrices(4)
    X1 = np.einsum("ab,mbd->dam", D1, b)  # (3, 10, M): x_1 (2), coordinate-major
    X2 = np.einsum("ab,mbd->dam", D2, b)

    def prod(f, g):  # degree 3 x degree 3 -> 6
        return tri_product(f, 3, g, 3)

    C6 = [
        prod(X1[1], X2[2]) - prod(X1[2], X2[1]),
        prod(X1[2], X2[0]) - prod(X1[0], X2[2]),
        prod(X1[0], X2[1]) - prod(X1[1], X2[0]),
    ]  # x_1 × x_2, degree 6, (28, M) each
    J = sum(tri_product(C6[d], 6, np.ascontiguousarray(nrm[:, :, d].T), 1) for d in range(3))
    return J.T  # (M, 36)


def corner_positions() -> np.ndarray:
    """Indices of the three corner coefficients (values at the vertices) in degree 7."""
    from ..bernstein import idx

    return np.array([idx(DEG_J, 7, 0, 0), idx(DEG_J, 0, 7, 0), idx(DEG_J, 0, 0, 7)])


def certify(J: np.ndarray, scale: np.ndarray, max_depth: int = 5, rel_tol: float = 1e-12):
    """Classify each polynomial J (given by Bernstein coefficients) on its triangle.

    Args:
        J: (P, 36) coefficients.
        scale: (P,) magnitude of J used for the tolerance (e.g. max |coefficient|).
        max_depth: subdivision levels for mixed-sign coefficients.
        rel_tol: values below rel_tol * scale count as not positive.

    Returns:
        status: (P,) REGULAR, FOLDED or UNDECIDED.
        min_value: (P,) smallest value of J found at a (sub-)triangle corner, relative to
            scale (negative for folds).
    """
    P = len(J)
    status = np.full(P, REGULAR)
    corners = corner_positions()
    tol = rel_tol * scale
    min_value = J[:, corners].min(axis=1) / scale
    pending_id = np.arange(P)
    pending = J
    S = midpoint_split_matrices(DEG_J)  # (4, 36, 36)
    for depth in range(max_depth + 1):
        if len(pending) == 0:
            break
        t = tol[pending_id]
        vals = pending[:, corners].min(axis=1)
        np.minimum.at(min_value, pending_id, vals / scale[pending_id])
        folded = vals <= t
        status[pending_id[folded]] = FOLDED
        positive = pending.min(axis=1) > t
        open_ = ~folded & ~positive
        # drop pieces of patches already proven folded
        open_ &= status[pending_id] != FOLDED
        if depth == max_depth:
            status[np.unique(pending_id[open_])] = np.where(
                status[np.unique(pending_id[open_])] == FOLDED, FOLDED, UNDECIDED
            )
            break
        sub = np.einsum("kij,pj->pki", S, pending[open_]).reshape(-1, J.shape[1])
        pending_id = np.repeat(pending_id[open_], 4)
        pending = sub
    return status, min_value
