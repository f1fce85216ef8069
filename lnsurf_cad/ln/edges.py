"""Edge curves and the normal fields along them: the G¹ framework shared by LN and
fallback elements.

Every mesh edge gets one cubic curve y(u), shared by the (one or two) elements on it, and
every element side gets a normal field n(u) along it with y'(u)·n(u) ≡ 0; elements on the
two sides of a smooth edge use the same field, so they meet G¹ whatever their interiors
are (Proposition 8 for LN elements, :mod:`.fallback` for the others).  Three kinds:

* **LN edges** -- Jüttler–Sampoli's cubic (26)–(27) with the linear field
  (1 − u)·m₁ + u·m₂ (m the vertex normals, with their lengths).  Both kinds of element
  accept them; an LN element needs all three of its edges to be LN edges.
* **Hermite edges** -- where the LN cubic does not exist (parallel normals on a chord that
  is not perpendicular to them, Lemma 5) or runs backwards (``real-mesh-folds.md``): the
  cubic Hermite curve whose end tangents are the chord projected onto the tangent planes,
  each of length |chord|/3.  Its control polygon has a positive component along the chord
  in every leg (|chord|(1 − (cos α₁ + cos α₂)/3) ≥ |chord|/3 in the middle one), so it
  always runs forward.  Its normal field is n = y' × g with g linear,
  g(0) = m₁ × y'(0), g(1) = m₂ × y'(1): cubic, ⟂ y' identically, and n(0) ∥ m₁,
  n(1) ∥ m₂.
* **Crease edges** -- an edge whose two sides have different normals at an end: the curve
  must lie in both tangent planes there, so its end tangents run along m_A × m_B (the
  projected chord where the two normals agree); each side gets its own cubic field
  y' × g built from its own normals.  The surface is C⁰ there (one shared curve).

Normal fields are stored as cubic Bernstein coefficients (linear fields elevated) so that
the fallback elements treat every kind alike.
"""

from __future__ import annotations

import numpy as np

from .boundary import PARALLEL_SIN, edge_cubics

LN, HERMITE, CREASE = 0, 1, 2
KIND_NAMES = {LN: "LN", HERMITE: "Hermite", CREASE: "crease"}
FORWARD_MIN = 0.02  # y'(u)·chord / |chord|² below this somewhere: the curve doubles back
# a straight edge between parallel normals is an LN edge only if its chord is perpendicular
# to them within this (relative): its tangent's error, divided by the sine of a thin
# corner, is the element's normal error there (1e-9 let shell1.brep's flat patches be
# 8.5e-10 off their normal and G¹ reach 8.4e-9 rad beside them; 1e-12 gives 1.3e-10)
PERPENDICULAR_TOL = 1e-12


def _unit(x):
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-300)


def linear_field(m1: np.ndarray, m2: np.ndarray) -> np.ndarray:
    """(E, 4, 3) the linear field (1 − u) m₁ + u m₂ elevated to a cubic."""
    return np.stack([m1, (2 * m1 + m2) / 3, (m1 + 2 * m2) / 3, m2], axis=1)


def cross_field(cubics: np.ndarray, m1: np.ndarray, m2: np.ndarray) -> np.ndarray:
    """(E, 4, 3) the cubic field y' × g along cubics (E, 4, 3), g linear from m₁ × y'(0)
    to m₂ × y'(1); ⟂ y' identically, parallel to m₁, m₂ at the ends (|y'|² times)."""
    q = 3 * np.diff(cubics, axis=1)  # y' Bernstein coefficients (degree 2)
    g0 = np.cross(m1, q[:, 0])
    g1 = np.cross(m2, q[:, 2])
    return np.stack(
        [
            np.cross(q[:, 0], g0),
            (2 * np.cross(q[:, 1], g0) + np.cross(q[:, 0], g1)) / 3,
            (np.cross(q[:, 2], g0) + 2 * np.cross(q[:, 1], g1)) / 3,
            np.cross(q[:, 2], g1),
        ],
        axis=1,
    )


def forward_margin(cubics: np.ndarray) -> np.ndarray:
    """(E,) min over u of y'(u)·c / |c|² (c the chord; exact minimum of the quadratic;
    1 for a straight, uniformly parametrised segment, negative where it doubles back)."""
    c = cubics[:, 3] - cubics[:, 0]
    cc = np.maximum(np.einsum("ed,ed->e", c, c), 1e-300)
    q = 3 * np.diff(cubics, axis=1)
    a0, a1, a2 = (np.einsum("ed,ed->e", q[:, i], c) / cc for i in range(3))
    # f(u) = a0 (1-u)² + 2 a1 u(1-u) + a2 u², minimum over [0, 1]
    low = np.minimum(a0, a2)
    den = a0 - 2 * a1 + a2
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(np.abs(den) > 1e-300, (a0 - a1) / den, -1.0)
    inside = (u > 0) & (u < 1)
    fu = a0 * (1 - u) ** 2 + 2 * a1 * u * (1 - u) + a2 * u**2
    return np.where(inside, np.minimum(low, fu), low)


def hermite_cubics(v1, v2, t1, t2) -> np.ndarray:
    """(E, 4, 3) cubics from v1 to v2 with unit end directions t1, t2, legs |chord|/3."""
    L = np.linalg.norm(v2 - v1, axis=1, keepdims=True) / 3.0
    return np.stack([v1, v1 + L * t1, v2 - L * t2, v2], axis=1)


def projected_chord(c: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Unit projection of the chords c onto the planes ⟂ m (the chord itself where it is
    parallel to m, which the caller avoids)."""
    mu = _unit(m)
    t = c - np.einsum("ed,ed->e", c, mu)[:, None] * mu
    bad = np.linalg.norm(t, axis=1) <= 1e-12 * np.linalg.norm(c, axis=1)
    t[bad] = c[bad]
    return _unit(t)


def crease_direction(c: np.ndarray, ma: np.ndarray, mb: np.ndarray) -> np.ndarray:
    """Unit tangent of a crease curve at an end with side normals ma, mb: ±ma × mb oriented
    along the chord c; the projected chord where the two normals agree."""
    w = np.cross(_unit(ma), _unit(mb))
    s = np.linalg.norm(w, axis=1)
    t = _unit(w) * np.sign(np.einsum("ed,ed->e", w, c) + 1e-300)[:, None]
    flat = s < 1e-6
    t[flat] = projected_chord(c[flat], ma[flat])
    return t


def ln_edge_cubics(v1, v2, m1, m2):
    """LN cubics (26)–(27) and whether they are usable by LN elements.

    Returns:
        cubics (E, 4, 3), usable (E,) bool (exists by Lemma 5 and runs forward),
        parallel (E,) bool (straight edge between parallel normals).
    """
    cub, parallel = edge_cubics(v1, v2, m1, m2)
    c = v2 - v1
    n1 = _unit(m1)
    perpendicular = (np.abs(np.einsum("ed,ed->e", c, n1))
                     <= PERPENDICULAR_TOL * np.linalg.norm(c, axis=1))
    usable = np.where(parallel, perpendicular, forward_margin(cub) > FORWARD_MIN)
    usable &= np.isfinite(cub).all(axis=(1, 2))
    return cub, usable, parallel


def non_ln_cubics(v1, v2, side_normals: list[tuple[np.ndarray, np.ndarray]]):
    """Hermite (one set of normals) or crease (two sets) cubics from v1 to v2.

    Args:
        side_normals: [(m1, m2)] for an edge with one normal per end, or
            [(a1, a2), (b1, b2)] for the two sides of a crease.
    """
    c = v2 - v1
    if len(side_normals) == 1:
        (m1, m2), = side_normals
        return hermite_cubics(v1, v2, projected_chord(c, m1), projected_chord(c, m2))
    (a1, a2), (b1, b2) = side_normals
    return hermite_cubics(v1, v2, crease_direction(c, a1, b1), crease_direction(c, a2, b2))


def parallel_normals(m1, m2) -> np.ndarray:
    s = np.linalg.norm(np.cross(m1, m2), axis=1)
    return s < PARALLEL_SIN * np.linalg.norm(m1, axis=1) * np.linalg.norm(m2, axis=1)
