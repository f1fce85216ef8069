"""Numerical tolerances of mesh reading and validation (shared by the mesh modules)."""

from __future__ import annotations

#: Two normals given to one vertex (or to two vertices at the same position) count as
#: different when their unit vectors differ by more than this.
NORMAL_TOL = 1e-6
#: A face is degenerate when its area is below AREA_TOL * (bounding-box diagonal)².
AREA_TOL = 1e-14
#: Lemma 5 tolerance: normals parallel when sin(angle) < this; edge not perpendicular
#: when |(v2 - v1)·n| > this * |v2 - v1|.
PARALLEL_TOL = 1e-9
#: Quad diagonals whose lengths differ by less than this (relative) count as equal.
QUAD_TIE = 1e-12
#: A normal shorter than this cannot be normalised.
ZERO_NORMAL = 1e-12
