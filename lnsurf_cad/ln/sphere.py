"""Rational quadratic patches covering a spherical triangle (Jüttler–Sampoli, Sec. 5.2).

For an LN sub-patch with vertex normals n1, n2, n3 and M = [n1 n2 n3], the map p ↦ M p
sends the Gramian ellipsoid pᵀQp = 1 (42), Q = MᵀM, to the unit sphere and its first
octant to the spherical triangle spanned by a_i = n_i / |n_i|.  So any rational
parametrisation U/W of that spherical triangle with |U| = W gives the ellipsoid patch
(ρ, σ, τ) = M⁻¹ U, ξ = W of (36)–(41), and the identity (38) holds by construction.

The triangle is covered by two quadratic rational Bézier triangles, both obtained by
inverse stereographic projection of linear triangles (cf. (47)–(53)):

* the regular patch R, from the antipode -a2: the arcs a2a1 and a2a3 (great circles
  through a2, hence through -a2) become lines through the origin of the image plane, the
  third side is replaced by the chord A1A3, whose preimage is the small circle C through
  a1, a3 and -a2 — this is (49)–(50);
* the biangle B between C and the great arc a1a3, from the vertex a1: both circles pass
  through a1 and become two rays from A3' (image of a3); a1 itself is at infinity, so B
  is the linear patch with two vertices at infinity, (52)–(53); its side between those
  two vertices collapses to the point a1.

Inverse stereographic projection from a unit vector P of the plane ⟂ P through the
origin, in homogeneous coordinates (h, Q) (point Q/h):  U = 2 h Q + P (|Q|² - h²),
W = h² + |Q|², a quadratic form; the Bézier coefficients of a linear triangle's image
are its polarisations (the mixed terms).  The vertex weights are chosen equal (W = 1 at
the three vertices): the standard form (54), which also makes every edge arc the unique
standard-form parametrisation of its circle, so neighbouring patches share edge curves.
"""

from __future__ import annotations

import numpy as np

# degree-2 index order (bernstein.tri_indices(2)): 200, 110, 101, 020, 011, 002
_PAIRS = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]


def _unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def _stereo(a, P):
    """Image of the sphere point a under stereographic projection from P (plane ⟂ P)."""
    c = np.einsum("pd,pd->p", a, P)[:, None]
    return (a - c * P) / (1.0 - c)


def _inverse_stereo_patch(h, Q, P):
    """Quadratic Bézier coefficients (U (p, 6, 3), W (p, 6)) of the image of a linear patch.

    Args:
        h: (p, 3) homogeneous weights of the three planar vertices.
        Q: (p, 3, 3) homogeneous planar vertices (in 3D coordinates, ⟂ P).
        P: (p, 3) projection centre on the unit sphere.
    """
    U = np.empty((len(h), 6, 3))
    W = np.empty((len(h), 6))
    for m, (i, j) in enumerate(_PAIRS):
        QQ = np.einsum("pd,pd->p", Q[:, i], Q[:, j])
        hh = h[:, i] * h[:, j]
        U[:, m] = h[:, i, None] * Q[:, j] + h[:, j, None] * Q[:, i] + (QQ - hh)[:, None] * P
        W[:, m] = hh + QQ
    return U, W


def spherical_triangle_patches(n1, n2, n3):
    """Regular patch R and biangle B covering the spherical triangle of n1, n2, n3.

    Args:
        n1, n2, n3: (p, 3) vertex normals of the LN sub-patches (any length).

    Returns:
        dict with ``R`` and ``B``, each a tuple (U (p, 6, 3), W (p, 6)) of homogeneous
        quadratic Bézier coefficients on the unit sphere (|U| = W identically).

        R's vertices (u, v, w) are (a1, a2, a3); its edges: u-v the great arc a1a2, v-w
        the great arc a2a3, u-w the small circle C from a1 to a3.
        B's vertices are (a1, a1, a3): its edge u-v collapses to a1, u-w is the great arc
        a1a3, v-w the small circle C from a1 to a3 (shared with R's u-w, same parameter).
        Both map (u, v) orientation-preservingly onto the LN sub-patch's (r, s).
    """
    a1, a2, a3 = _unit(n1), _unit(n2), _unit(n3)
    p = len(a1)
    # regular patch: projection from -a2
    P = -a2
    q1, q3 = _stereo(a1, P), _stereo(a3, P)
    Qv = np.stack([q1, np.zeros_like(q1), q3], axis=1)
    h = 1.0 / np.sqrt(1.0 + np.einsum("pvd,pvd->pv", Qv, Qv))  # standard form: W = 1 at vertices
    R = _inverse_stereo_patch(h, Qv * h[..., None], P)
    # biangle: projection from a1; a3 -> A3, the great arc a1a3 -> ray along A3, the small
    # circle C (through -a2) -> ray from A3 away from the image of -a2
    P1 = a1
    A3 = _stereo(a3, P1)
    Bm = _stereo(-a2, P1)
    f_arc = _unit(A3)
    f_circle = _unit(A3 - Bm)
    h3 = 1.0 / np.sqrt(1.0 + np.einsum("pd,pd->p", A3, A3))
    hb = np.stack([np.zeros(p), np.zeros(p), h3], axis=1)
    # u at infinity along the arc ray, v along the circle ray: this order makes B's
    # parametrisation orientation-preserving like R's (measured on convex and saddle data)
    Qb = np.stack([f_arc, f_circle, A3 * h3[:, None]], axis=1)
    B = _inverse_stereo_patch(hb, Qb, P1)
    return {"R": R, "B": B}
