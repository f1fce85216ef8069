"""What an offset does along the creases: gaps at convex creases, overlaps at concave ones.

Along a crease edge the two sides have different normals n_A, n_B, both perpendicular to
the shared crease curve y.  Their offsets end at the two curves y + d·n_A and y + d·n_B
(:mod:`.offset_shell`: each side has its own edge there).  Seen from the side the
offset goes to, the crease is

* **convex** when the two sides bend away from the offset direction
  (d·(n_A · (c_B − y)) < 0, c_B a point of side B): the offsets leave a gap of width
  2|d|·sin(θ/2), θ the angle between n_A and n_B, that the centre of a ball of radius |d|
  rolling over the edge sweeps on a circular arc around y.  That rolling-ball surface
  is not built (it is not rational in the crease parameter: its two boundary curves
  need |n_A| and |n_B| rational at once, an intersection of two quadrics), so the
  tool-centre body is open there and the summary says how wide;
* **concave** otherwise: the two offsets cross each other (the tool touches both sides
  at once) and have to be trimmed against each other; the summary reports those edges.

Measured at a few points along every crease edge, vectorised over the edges.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: parameters along each crease edge where the normals are compared
_SAMPLES = np.linspace(0.0, 1.0, 5)
#: creases whose sides' normals differ by less than this (radians) are ignored (flat)
_FLAT = 1e-9


@dataclass(frozen=True)
class CreaseOffsetGaps:
    """The creases of one offset distance.

    Attributes:
        distance: the offset distance d.
        gap_edges: mesh edges (indices into ``surface.edges``) along convex creases,
            where the two sides' offsets leave a gap.
        overlap_edges: mesh edges along concave creases, where they cross.
        max_gap: widest gap 2|d|·sin(θ/2) over the gap edges (model units).
        max_angle: largest angle θ between the sides' normals over all crease edges
            (radians).
    """

    distance: float
    gap_edges: np.ndarray
    overlap_edges: np.ndarray
    max_gap: float
    max_angle: float


@dataclass(frozen=True)
class CreaseSides:
    """The two sides of every interior crease edge.

    Attributes:
        edges: (E,) crease edges (indices into ``surface.edges``) with two faces.
        elements: (E, 2) the element on each side; sub_patches: (E, 2) the sub-patch of
            that element whose outer edge lies on the crease; reverse: (E, 2) whether
            that sub-patch runs from ``edges[e, 1]`` to ``edges[e, 0]``.
    """

    edges: np.ndarray
    elements: np.ndarray
    sub_patches: np.ndarray
    reverse: np.ndarray


def crease_sides(surface) -> CreaseSides:
    """The sides of the crease edges of ``surface`` that have two faces."""
    crease = np.nonzero(surface.crease_edges)[0]
    fe = surface.face_edges
    order = np.argsort(fe.ravel(), kind="stable")
    counts = np.bincount(fe.ravel(), minlength=len(surface.edges))
    start = np.cumsum(counts) - counts
    crease = crease[counts[crease] == 2]  # (a crease on the boundary has one side)
    c = np.stack([order[start[crease]], order[start[crease] + 1]], axis=1)
    t, k = c // 3, c % 3
    # sub-patch k runs from corner k+1 to k+2 of its element; along edges[e] or back
    reverse = surface.faces[t, (k + 1) % 3] != surface.edges[crease, 0][:, None]
    return CreaseSides(crease, t, k, reverse)


def side_normals(surface, t: np.ndarray, k: np.ndarray, reverse: np.ndarray,
                 samples: np.ndarray = _SAMPLES) -> np.ndarray:
    """Surface normals (E, S, 3) of elements t along their outer edge k (sub-patch k),
    at the edge parameters ``samples`` ((S,) for all, or (E, S)) from ``edges[e, 0]``
    (reversed where ``reverse``)."""
    samples = np.atleast_2d(np.asarray(samples, float))  # (S,) shared, or (E, S) per edge
    s = np.where(reverse[:, None], 1.0 - samples, samples)  # (E, S)
    rst = np.stack([1.0 - s, s, np.zeros_like(s)], axis=-1)  # sub-patch corners r -> s
    from ..bernstein import derivative_matrices, tri_basis

    P = surface.patches[t, k]  # (E, 15, 3)
    D1, D2, _ = derivative_matrices(4)
    B = tri_basis(3, rst)  # (E, S, 10): each edge at its own parameters
    x1 = np.einsum("esn,ead,na->esd", B, P, D1)
    x2 = np.einsum("esn,ead,na->esd", B, P, D2)
    n = np.cross(x1, x2)
    return n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-300)


def crease_points(surface, edges: np.ndarray, samples: np.ndarray = _SAMPLES) -> np.ndarray:
    """Points (E, S, 3) of the crease curves of ``edges`` at ``samples``."""
    from ..bernstein import bernstein_1d

    return np.einsum("si,eid->esd", bernstein_1d(3, tuple(np.asarray(samples, float))),
                     surface.edge_cubics[edges])


def crease_offset_gaps(surface, distance: float,
                       sides: CreaseSides | None = None) -> CreaseOffsetGaps:
    """Gaps and overlaps of the offset at ``distance`` along the crease edges of an
    :class:`~lnsurf_cad.ln.surface.LNSurface` (``sides``: its :func:`crease_sides`, if
    already found)."""
    d = float(distance)
    empty = np.zeros(0, np.int64)
    if sides is None:
        sides = crease_sides(surface)
    if len(sides.edges) == 0 or d == 0.0:
        return CreaseOffsetGaps(d, empty, empty, 0.0, 0.0)
    crease = sides.edges
    t1, t2 = sides.elements[:, 0], sides.elements[:, 1]
    nA = side_normals(surface, t1, sides.sub_patches[:, 0], sides.reverse[:, 0])
    nB = side_normals(surface, t2, sides.sub_patches[:, 1], sides.reverse[:, 1])
    cos = np.clip(np.einsum("esd,esd->es", nA, nB), -1.0, 1.0)
    theta = np.arccos(cos).max(axis=1)  # (E,)
    # a point of each side: its element's vertex mean
    y = crease_points(surface, crease)
    cB = surface.vertices[surface.faces[t2]].mean(axis=1)
    cA = surface.vertices[surface.faces[t1]].mean(axis=1)
    bend = (np.einsum("esd,esd->es", nA, cB[:, None] - y)
            + np.einsum("esd,esd->es", nB, cA[:, None] - y)).mean(axis=1)
    sharp = theta > _FLAT
    convex = sharp & (d * bend < 0)
    concave = sharp & ~convex
    gap = 2.0 * abs(d) * np.sin(theta / 2.0)
    return CreaseOffsetGaps(
        distance=d,
        gap_edges=crease[convex],
        overlap_edges=crease[concave],
        max_gap=float(gap[convex].max()) if convex.any() else 0.0,
        max_angle=float(theta.max()),
    )
