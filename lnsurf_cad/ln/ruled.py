"""Ruled LN elements: exact cylinder pieces where the macro element (9) is singular.

Tessellated CAD cylinders (holes, bosses, extrusions) have triangles whose corner normals
are coplanar -- det(m₀, m₁, m₂) = 0, where the Jüttler–Sampoli system has no solution
-- and two of whose corners lie on one ruling: their normals are parallel, m_r, and their
chord is parallel to ŵ = m_r × m_a / |m_r × m_a| (m_a the normal at the third corner, the
*apex*).  Such a triangle is spanned exactly by the general cylinder

    x(u) = σ(u_a) + h(u)·ŵ,    h(u) = Σ u_i (v_i·ŵ),                         (R1)

u the barycentric coordinates, u_a the apex's, and σ the planar LN cubic from the
common projection of the ruling corners to the apex's projection onto the plane ⟂ ŵ,
with the normals ρ_r·m_r, ρ_a·m_a (its in-plane shape is unique, see
docs/real-meshes.md).  Then x_u × x_v = (s_u h_v − s_v h_u)·σ′(u_a) × ŵ, which is
parallel to N(u) = (1 − u_a)·ρ_r m_r + u_a·ρ_a m_a because σ′ ⟂ N and ŵ ⟂ N: x is a
cubic LN patch whose normal field is *linear* with exactly the corner normals (when the
two ruling corners have equal lengths ρ_r), so it is an LN macro element with centre
normal N(centroid) (19), G¹ to every neighbour that shares its edge curves and fields.

Its edge curves are LN cubics of the form (26) whose component along ŵ is linear (the
"lifted" planar LN cubic: α constant in y′ = α·w + γ(t)·((1 − t)T₁ + tT₂)); the edge
between the ruling corners is the straight segment.  Both elements on a shared edge use
the lifted cubic, so a row of cylinder triangles is a strip of exact cylinder pieces.
The patch is regular iff σ′ ≠ 0 and it faces its normals, which the Bernstein
certificate checks like every element.

Their offsets are not built as rational faces here (the normals are coplanar, so the
Section 5 charts degenerate); they go through :mod:`.offset_approx` like other
parabolic elements, with the measured error.
"""

from __future__ import annotations

import numpy as np

from ..bernstein import elevation_matrix, subtriangle_matrix, tri_indices
from .boundary import PARALLEL_SIN
from .elements import certify_patches, sub_patch_normals

RULING_SIN = 1e-11  # |ruling chord × ŵ| / |chord| above this: not on one ruling
LENGTH_TOL = 1e-10  # relative difference of the ruling corners' normal lengths allowed


def _unit(x):
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-300)


def lifted_ln_cubics(v1, v2, m1, m2) -> np.ndarray:
    """(E, 4, 3) LN cubics (26) from (v1, m1) to (v2, m2) whose component along
    w = m1 × m2 is linear: y′ = α·w + γ(t)·((1 − t)·T₁ + t·T₂), T_k = w × m_k, α the
    constant c·w/|w|² and γ linear from the in-plane chord (non-parallel normals)."""
    w = np.cross(m1, m2)
    ww = np.maximum(np.einsum("ed,ed->e", w, w), 1e-300)
    T1, T2 = np.cross(w, m1), np.cross(w, m2)
    c = v2 - v1
    alpha = np.einsum("ed,ed->e", c, w) / ww
    cP = c - alpha[:, None] * w
    M = np.stack([(2 * T1 + T2) / 6, (T1 + 2 * T2) / 6], axis=2)  # (E, 3, 2)
    MtM = np.einsum("edi,edj->eij", M, M)
    g = np.linalg.solve(MtM, np.einsum("edi,ed->ei", M, cP)[..., None])[..., 0]
    aw = alpha[:, None] * w
    d0 = g[:, :1] * T1 + aw
    d1 = 0.5 * (g[:, :1] * T2 + g[:, 1:] * T1) + aw
    p1 = v1 + d0 / 3
    p2 = p1 + d1 / 3
    return np.stack([v1, p1, p2, v2], axis=1)


def ruled_apex(V3: np.ndarray, cn: np.ndarray) -> np.ndarray:
    """(T,) the apex corner of every triangle that is a ruled candidate by its directions
    (two parallel corner normals on one ruling), −1 elsewhere; a triangle has at most one
    such pair (two pairs would make all three normals parallel).

    Args:
        V3: (T, 3, 3) corner positions; cn: (T, 3, 3) unit corner normals.
    """
    T = len(V3)
    apex = np.full(T, -1)
    for a in range(3):
        r0, r1 = (a + 1) % 3, (a + 2) % 3
        mr, ma = cn[:, r0], cn[:, a]
        par = np.linalg.norm(np.cross(mr, cn[:, r1]), axis=1) < PARALLEL_SIN
        par &= np.einsum("td,td->t", mr, cn[:, r1]) > 0
        w = np.cross(mr, ma)
        ws = np.linalg.norm(w, axis=1)
        distinct = ws > 1e-6
        chord = V3[:, r1] - V3[:, r0]
        on_ruling = (np.linalg.norm(np.cross(_unit(chord), _unit(w)), axis=1) < RULING_SIN)
        apex[par & distinct & on_ruling & (apex < 0)] = a
    return apex


def with_equal_lengths(apex: np.ndarray, corner_scale: np.ndarray) -> np.ndarray:
    """``apex`` where the two ruling corners' normal lengths (T, 3) are equal, −1
    elsewhere: only then is the field a function of the apex coordinate alone (R1).
    (Lengths set along a crease line's forest are products of solved ratios: equal ones
    agree to ~1e-11; the field's direction then errs by as little.)"""
    t = np.nonzero(apex >= 0)[0]
    a = apex[t]
    s0, s1 = corner_scale[t, (a + 1) % 3], corner_scale[t, (a + 2) % 3]
    out = apex.copy()
    out[t[np.abs(s0 - s1) > LENGTH_TOL * np.abs(s0)]] = -1
    return out


def ruled_patches(V3, m, apex, fixed):
    """The cylinder elements (R1) as Clough–Tocher sub-patches of degree 4.

    Args:
        V3: (t, 3, 3) corners; m: (t, 3, 3) corner normals with their lengths;
        apex: (t,) apex corner; fixed: (t, 15, 3) outer boundary of the element (its
            edge cubics, elevated and oriented as :func:`.elements.element_fixed`).

    Returns:
        patches (t, 3, 15, 3) with the outer boundary set to ``fixed``, sub-patch normals
        (t, 3, 3, 3), status (t,), jmin (t, 3) and the largest distance between (R1) on
        the boundary and ``fixed``, relative to the element's size (t,).
    """
    t = np.arange(len(V3))
    r0 = (apex + 1) % 3
    va, vr = V3[t, apex], V3[t, r0]
    w = _unit(np.cross(m[t, r0], m[t, apex]))
    h = np.einsum("tkd,td->tk", V3, w)  # (t, 3)
    y = lifted_ln_cubics(vr, va, m[t, r0], m[t, apex])
    k3 = np.arange(4) / 3.0
    hs = h[t, r0][:, None] + k3[None] * (h[t, apex] - h[t, r0])[:, None]
    sigma = y - hs[..., None] * w[:, None]  # (t, 4, 3) in-plane cubic σ_k
    ijk = tri_indices(3)  # cubic triangle b_ijk = σ_(apex exponent) + (i h0 + j h1 + k h2)/3 ŵ
    b = sigma[t[:, None], ijk[None, :, 0] * (apex[:, None] == 0)
              + ijk[None, :, 1] * (apex[:, None] == 1) + ijk[None, :, 2] * (apex[:, None] == 2)]
    b = b + (np.einsum("mk,tk->tm", ijk / 3.0, h))[..., None] * w[:, None]
    b4 = np.einsum("nm,tmd->tnd", elevation_matrix(3), b)
    e = np.eye(3)
    centre = (1 / 3, 1 / 3, 1 / 3)
    patches = np.empty((len(V3), 3, 15, 3))
    for l in range(3):
        corners = (tuple(e[(l + 1) % 3]), tuple(e[(l + 2) % 3]), centre)
        patches[:, l] = np.einsum("nm,tmd->tnd", subtriangle_matrix(4, corners), b4)
    outer = np.nonzero(tri_indices(4)[:, 2] == 0)[0]  # i = 4 … 0: from r to s
    fx = fixed.reshape(len(V3), 3, 5, 3)
    size = np.linalg.norm(V3.max(axis=1) - V3.min(axis=1), axis=1)
    gap = np.linalg.norm(patches[:, :, outer] - fx, axis=-1).max(axis=(1, 2))
    patches[:, :, outer] = fx
    n4 = np.concatenate([m, m.mean(axis=1, keepdims=True)], axis=1)
    pn = sub_patch_normals(n4)
    status, jmin = certify_patches(patches, pn)
    return patches, pn, status, jmin, gap / np.maximum(size, 1e-300)
