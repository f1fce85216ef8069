"""What the conversion needs to know about a CAD face: a kernel-neutral interface.

The conversion core (this package) never talks to a CAD kernel directly.  It asks a
*face source* for points, first derivatives, oriented unit normals, Gaussian curvature
and an inside/outside test in the face's (u, v) domain, and for the face's boundary as
pcurves of shared *edges* (integer ids, so that two faces bounded by the same edge can be
sampled at the very same edge parameters and give one mesh with shared vertices).

:mod:`lnsurf_cad.occ.sampling` implements it with OCCT (``OccFace``, ``OccShape``);
:class:`ParametricFace` below implements it with numpy callables (tests, analytic
surfaces, other kernels).

Conventions:

* ``eval(uv)`` returns the surface point and its partial derivatives ``S_u``, ``S_v``;
  the face normal is ``sign * (S_u × S_v) / |S_u × S_v|`` (``sign = -1`` for a face that
  is reversed in its shell), and ``normals(uv)`` returns exactly that (robust at
  singular points such as poles).
* A boundary curve runs from vertex ``v0`` at edge parameter ``t0`` to ``v1`` at ``t1``
  in the edge's own parametrisation; ``uv(t)`` is the face's pcurve of that edge.
  A seam edge appears twice on its face (two pcurves, the same edge id).  A degenerate
  edge (a pole) has a pcurve but its 3D image is the single vertex ``v0 == v1``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class BoundaryCurve:
    """One edge occurrence on a face's boundary (see the module conventions)."""

    edge: int
    v0: int
    v1: int
    t0: float
    t1: float
    uv: Callable[[np.ndarray], np.ndarray]
    degenerate: bool = False


class FaceSource:
    """Base class of face sources (documentation of the interface; see the module doc).

    Attributes:
        index: the face number in its shape (0-based), used in messages and reports.
        name: a short label for reports (e.g. ``face 3 (BSplineSurface)``).
        kind: surface type: ``plane``, ``cylinder``, ``cone``, ``sphere``, ``torus``,
            ``bspline``, ``bezier``, ``revolution``, ``extrusion``, ``offset``, ``other``.
        sign: +1, or -1 where the face is reversed (normal = sign * S_u × S_v).
        uv_bounds: (u0, u1, v0, v1) bounding box of the face's domain.
        boundary: the face's boundary curves (all wires).
    """

    index: int = 0
    name: str = "face"
    kind: str = "other"
    sign: float = 1.0
    uv_bounds: tuple[float, float, float, float] = (0.0, 1.0, 0.0, 1.0)
    boundary: Sequence[BoundaryCurve] = ()

    def eval(self, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(M, 2) parameters -> points, S_u, S_v, each (M, 3)."""
        raise NotImplementedError

    def normals(self, uv: np.ndarray) -> np.ndarray:
        """(M, 2) -> oriented unit normals (M, 3), also at singular points."""
        _, su, sv = self.eval(uv)
        return self.sign * _unit_rows(np.cross(su, sv))

    def curvature(self, uv: np.ndarray) -> np.ndarray:
        """(M, 2) -> Gaussian curvature (M,), NaN where undefined."""
        raise NotImplementedError

    def fundamental_forms(self, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(M, 2) -> first and second fundamental forms in (u, v), two (M, 2, 2) arrays
        (second derivatives by central differences of :meth:`eval` unless overridden)."""
        uv = np.asarray(uv, float).reshape(-1, 2)
        u0, u1, v0, v1 = self.uv_bounds
        h = 1e-4 * np.array([max(u1 - u0, 1e-300), max(v1 - v0, 1e-300)])
        _, su, sv = self.eval(uv)
        _, su_p, sv_p = self.eval(uv + [h[0], 0.0])
        _, su_m, sv_m = self.eval(uv - [h[0], 0.0])
        _, su_q, sv_q = self.eval(uv + [0.0, h[1]])
        _, su_n, sv_n = self.eval(uv - [0.0, h[1]])
        suu = (su_p - su_m) / (2 * h[0])
        svv = (sv_q - sv_n) / (2 * h[1])
        suv = 0.5 * ((su_q - su_n) / (2 * h[1]) + (sv_p - sv_m) / (2 * h[0]))
        return _forms(su, sv, suu, suv, svv)

    def inside(self, uv: np.ndarray) -> np.ndarray:
        """(M, 2) -> bool (M,): the parameter is inside the trimmed face (or on its border)."""
        u0, u1, v0, v1 = self.uv_bounds
        uv = np.asarray(uv, float)
        return (uv[:, 0] >= u0) & (uv[:, 0] <= u1) & (uv[:, 1] >= v0) & (uv[:, 1] <= v1)

    @property
    def periodic(self) -> tuple[float, float]:
        """(u period, v period), 0 where not periodic."""
        return (0.0, 0.0)

    @property
    def param_bounds(self) -> tuple[float, float, float, float]:
        """Where the underlying surface may be evaluated (at least ``uv_bounds``): foot
        points of the surface deviation stay in here, not inside the trims, since the
        border of the face is measured separately (boundary deviation)."""
        return self.uv_bounds


def cell_grid(uv_bounds, n: int) -> np.ndarray:
    """(n², 2) centres of the n × n cells of the parameter rectangle ``uv_bounds``
    (u0, u1, v0, v1), u-major: the sample grid of a face before its trim test."""
    u0, u1, v0, v1 = uv_bounds
    g = (np.arange(n) + 0.5) / n
    uv = np.stack(np.meshgrid(u0 + (u1 - u0) * g, v0 + (v1 - v0) * g, indexing="ij"), -1)
    return uv.reshape(-1, 2)


def _forms(su, sv, suu, suv, svv):
    n = _unit_rows(np.cross(su, sv))
    first = np.empty((len(su), 2, 2))
    first[:, 0, 0] = (su * su).sum(1)
    first[:, 0, 1] = first[:, 1, 0] = (su * sv).sum(1)
    first[:, 1, 1] = (sv * sv).sum(1)
    second = np.empty_like(first)
    second[:, 0, 0] = (suu * n).sum(1)
    second[:, 0, 1] = second[:, 1, 0] = (suv * n).sum(1)
    second[:, 1, 1] = (svv * n).sum(1)
    return first, second


def _unit_rows(x: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(x, axis=-1, keepdims=True)
    return x / np.where(n > 0, n, 1.0)


@dataclass
class ParametricFace(FaceSource):
    """A face given by numpy callables over a rectangle (untrimmed), for tests and scripts.

    Args:
        point: f(u, v) -> (..., 3) for arrays u, v.
        bounds: (u0, u1, v0, v1).
        du, dv: partial derivatives (same signature); central differences when omitted.
        sign: +1 or -1 (orientation).
        index, name, kind: labels.

    The boundary is the four sides of the rectangle as edges ``4*index + 0..3`` (bottom,
    right, top, left) with corners ``4*index + 0..3``, so faces built separately never
    share edges (give them explicit ``boundary`` curves to share).
    """

    point: Callable = None
    bounds: tuple[float, float, float, float] = (0.0, 1.0, 0.0, 1.0)
    du: Callable | None = None
    dv: Callable | None = None
    sign: float = 1.0
    index: int = 0
    name: str = "parametric face"
    kind: str = "other"
    boundary: Sequence[BoundaryCurve] = field(default=())

    #: how far (fraction of the span) the callables may be evaluated beyond the bounds
    margin: float = 0.05

    def __post_init__(self):
        self.uv_bounds = tuple(float(x) for x in self.bounds)
        if not self.boundary:
            self.boundary = _rectangle_boundary(self.uv_bounds, 4 * self.index)
        u0, u1, v0, v1 = self.uv_bounds
        self._h = 1e-5 * max(u1 - u0, v1 - v0)

    @property
    def param_bounds(self):
        u0, u1, v0, v1 = self.uv_bounds
        du, dv = self.margin * (u1 - u0), self.margin * (v1 - v0)
        return (u0 - du, u1 + du, v0 - dv, v1 + dv)

    def _d(self, uv, which):
        u, v = uv[:, 0], uv[:, 1]
        f = self.du if which == 0 else self.dv
        if f is not None:
            return np.asarray(f(u, v), float)
        h = self._h
        if which == 0:
            return (np.asarray(self.point(u + h, v)) - np.asarray(self.point(u - h, v))) / (2 * h)
        return (np.asarray(self.point(u, v + h)) - np.asarray(self.point(u, v - h))) / (2 * h)

    def eval(self, uv):
        uv = np.asarray(uv, float).reshape(-1, 2)
        p = np.asarray(self.point(uv[:, 0], uv[:, 1]), float)
        return p, self._d(uv, 0), self._d(uv, 1)

    def curvature(self, uv):
        """Gaussian curvature from the fundamental forms (second derivatives by differences)."""
        uv = np.asarray(uv, float).reshape(-1, 2)
        h = self._h * 10
        _, su, sv = self.eval(uv)
        e = np.array([h, 0.0])
        f = np.array([0.0, h])
        suu = (self.eval(uv + e)[1] - self.eval(uv - e)[1]) / (2 * h)
        svv = (self.eval(uv + f)[2] - self.eval(uv - f)[2]) / (2 * h)
        suv = (self.eval(uv + f)[1] - self.eval(uv - f)[1]) / (2 * h)
        n = _unit_rows(np.cross(su, sv))
        E, F, G = (su * su).sum(1), (su * sv).sum(1), (sv * sv).sum(1)
        L, M, N = (suu * n).sum(1), (suv * n).sum(1), (svv * n).sum(1)
        with np.errstate(invalid="ignore", divide="ignore"):
            return (L * N - M * M) / (E * G - F * F)


def _rectangle_boundary(bounds, base: int) -> list[BoundaryCurve]:
    u0, u1, v0, v1 = bounds

    def seg(a, b):
        a, b = np.asarray(a, float), np.asarray(b, float)
        return lambda t: a + (np.asarray(t, float)[:, None]) * (b - a)

    c = [(u0, v0), (u1, v0), (u1, v1), (u0, v1)]
    return [
        BoundaryCurve(base + k, base + k, base + (k + 1) % 4, 0.0, 1.0, seg(c[k], c[(k + 1) % 4]))
        for k in range(4)
    ]


class ShapeSource:
    """A set of faces to convert together (shared edge ids give shared mesh vertices).

    Attributes:
        faces: the face sources, in the order of the report.
        label: a name for messages (usually the file name).
    """

    def __init__(self, faces: Sequence[FaceSource], label: str = ""):
        self.faces = list(faces)
        self.label = label

    def __len__(self) -> int:
        return len(self.faces)
