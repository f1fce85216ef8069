"""LN macro elements for a batch of triangles: boundary points, solve, certificate.

Shared by the build pipeline (:mod:`.build`) and its repairs (:mod:`.repair`).  An
element's data are its outer boundary (three degree-elevated edge cubics, oriented along
its sub-patches) and its four normals [m0, m1, m2, c] (corner normals with their lengths
and the centre normal (19)).
"""

from __future__ import annotations

import numpy as np

from ..bernstein import elevate_curve, tri_indices
from . import regularity as rg
from .macro import solve_elements
from .surface import FAILED, FOLDED, REGULAR, UNDECIDED

RESIDUAL_TOL = 1e-9  # relative LN residual above which an element counts as failed
_SUB_ORDER = np.array([[1, 2, 3], [2, 0, 3], [0, 1, 3]])


def sub_patch_normals(normals4: np.ndarray) -> np.ndarray:
    """(T, 3, 3, 3): n1, n2, n3 of sub-patch l = (m[(l+1)%3], m[(l+2)%3], c), eq. (19)."""
    return normals4[:, _SUB_ORDER]


def element_fixed(cubics, face_edges, forward):
    """(T, 15, 3) outer-boundary points: the degree-elevated edge cubics, oriented."""
    q = elevate_curve(cubics)[face_edges]  # (T, 3, 5, 3)
    q = np.where(forward[..., None, None], q, q[:, :, ::-1])
    return q.reshape(len(face_edges), 15, 3)


def certify_patches(patches, pn):
    """Bernstein certificate of J = (x_1 × x_2)·N for (T, 3) sub-patches: element status
    (REGULAR, UNDECIDED or FOLDED) and (T, 3) smallest relative J found."""
    J = rg.jacobian_coefficients(patches, pn).reshape(-1, 36)
    finite = np.isfinite(J).all(axis=1)
    scale = np.abs(np.nan_to_num(J, nan=0.0, posinf=0.0, neginf=0.0)).max(axis=1)
    scale[~finite] = 1.0
    scale = np.maximum(scale, 1e-300)
    status_p = np.full(len(J), rg.FOLDED)
    jmin = np.full(len(J), -np.inf)
    if finite.any():
        status_p[finite], jmin[finite] = rg.certify(J[finite], scale[finite])
    T = len(patches)
    status_p = status_p.reshape(T, 3)
    status = np.full(T, REGULAR)
    status[(status_p == rg.UNDECIDED).any(axis=1)] = UNDECIDED
    status[(status_p == rg.FOLDED).any(axis=1)] = FOLDED
    return status, jmin.reshape(T, 3)


def solve_and_certify(fixed, normals4):
    """LN elements (19)–(23), (9), (33) and their certificate.

    Returns patches (T, 3, 15, 3), sub-patch normals (T, 3, 3, 3), status (T,),
    LN residual (T,) and (T, 3) smallest relative J."""
    patches, resid = solve_elements(fixed, normals4)
    pn = sub_patch_normals(normals4)
    status, jmin = certify_patches(patches, pn)
    status[~(resid < RESIDUAL_TOL)] = FAILED
    return patches, pn, status, resid, jmin


def corner_jacobians(fixed, normals4):
    """J at the six outer corners of each element (2 per sub-patch), relative scale."""
    patches, _ = solve_elements(fixed, normals4)
    J = rg.jacobian_coefficients(patches, sub_patch_normals(normals4))  # (T, 3, 36)
    return J[:, :, rg.corner_positions()[:2]].reshape(len(fixed), 6)


def flat_patches(V3: np.ndarray, m: np.ndarray):
    """Planar LN elements: three parallel normals and straight edges (the general system
    is degenerate there: every point of the plane satisfies (9)).  The exact element is
    the flat Clough–Tocher split (constant normal), elevated to degree 4.

    Args:
        V3: (f, 3, 3) corner positions; m: (f, 3, 3) corner normals.

    Returns:
        patches (f, 3, 15, 3), sub-patch normals (f, 3, 3, 3), status (f,), jmin (f, 3).
    """
    c = V3.mean(axis=1)
    ijk = tri_indices(4) / 4.0  # linear patch: b_ijk = (i r + j s + k t)/4 corners
    patches = np.empty((len(V3), 3, 15, 3))
    for l in range(3):
        corners = np.stack([V3[:, (l + 1) % 3], V3[:, (l + 2) % 3], c], axis=1)
        patches[:, l] = np.einsum("mk,fkd->fmd", ijk, corners)
    n4 = np.concatenate([m, m.mean(axis=1, keepdims=True)], axis=1)
    pn = sub_patch_normals(n4)
    status, jmin = certify_patches(patches, pn)
    status = np.where(status == REGULAR, REGULAR, FOLDED)
    return patches, pn, status, jmin
