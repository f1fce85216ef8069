"""What a preview draws, as plain arrays: sampled surfaces, boundary curves, points, view.

A :class:`Scene` is built either from the in-memory LN data (:mod:`.ln_source`) or from
the B-rep of a STEP file (:mod:`.step_source`) and drawn by :mod:`.render`.  Everything
here is numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Layer:
    """A sampled surface: small triangles with per-vertex normal and curvature.

    Attributes:
        name: legend label (``base``, ``offset +2``).
        points: (Q, 3) sample points.
        normals: (Q, 3) unit normals (oriented like the surface).
        tris: (P, 3) indices into ``points`` (counter-clockwise seen from the normals).
        patch: (P,) id of the face / sub-patch each small triangle lies on; vertices are
            never shared between patches, so values may jump at patch boundaries.
        gauss, mean: (Q,) Gaussian and mean curvature (mean with the sign of the normal:
            -1/R on a sphere with outward normals), or None.
    """

    name: str
    points: np.ndarray
    normals: np.ndarray
    tris: np.ndarray
    patch: np.ndarray
    gauss: np.ndarray | None = None
    mean: np.ndarray | None = None

    @property
    def n_triangles(self) -> int:
        return int(len(self.tris))


@dataclass
class Curves:
    """Polylines drawn over the surface: (S, m, 3) points of S curves, with a style key.

    Styles: ``edge`` (element / face boundaries), ``inner`` (inner edges of the macro
    elements), ``border`` (free boundary), ``flagged`` (outline of a flagged element),
    ``offset`` (boundary of an offset, drawn in the offset's colour; ``layer`` = its index).
    """

    points: np.ndarray
    style: str
    layer: int = -1


@dataclass
class Scene:
    """Everything one preview image shows.

    Attributes:
        title: first line of the image title.
        base: the surface (zebra and curvature panels).
        offsets: translucent offset layers.
        curves: boundary polylines.
        points: (V, 3) input points (mesh vertices), marked.
        flagged: element ids outlined in red (status ≥ FOLDED).
        notes: short lines printed under the image (subsampling, sources of data).
        adjacent: (K, 2) pairs of ``patch`` ids that share a boundary (for the image-based
            stripe-break score), or None (then neighbouring pixels of different patches
            count as adjacent where their depths agree).
        size: model size (bounding-box diagonal) used for tolerances.
        context: ``base.patch`` ids drawn as context only (grey, no stripes, not
            scored): the faces a ``convert`` kept as they were; None: none.
        focus: (M, 3) points the view is framed on (the converted faces of a converted
            part), or None (everything).
    """

    title: str
    base: Layer
    offsets: list[Layer] = field(default_factory=list)
    curves: list[Curves] = field(default_factory=list)
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    flagged: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    notes: list[str] = field(default_factory=list)
    adjacent: np.ndarray | None = None
    size: float = 1.0
    context: np.ndarray | None = None
    focus: np.ndarray | None = None


def _unit(x):
    x = np.asarray(x, dtype=float)
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-300)


@dataclass(frozen=True)
class View:
    """Orthographic view: ``eye`` points from the model towards the viewer.

    ``axis`` is the direction of the zebra's light lines (see :func:`stripe_phase`); None
    means the screen's vertical.
    """

    eye: np.ndarray
    right: np.ndarray
    up: np.ndarray
    axis: np.ndarray | None = None

    @staticmethod
    def from_direction(eye) -> View:
        """View from direction ``eye`` (model → viewer), world z up where possible."""
        e = np.asarray(eye, dtype=float).reshape(3)
        if not np.all(np.isfinite(e)) or np.linalg.norm(e) < 1e-12:
            raise ValueError("view direction must be a non-zero vector")
        e = _unit(e)
        z = np.array([0.0, 0.0, 1.0]) if abs(e[2]) < 0.95 else np.array([0.0, 1.0, 0.0])
        up = _unit(z - np.dot(z, e) * e)
        right = np.cross(up, e)
        return View(e, right, up)

    @staticmethod
    def auto(layer: Layer, eye=None) -> View:
        """A three-quarter view onto the side the normals face (open surfaces), or a fixed
        oblique view for closed ones (mean normal near zero); ``eye`` overrides the
        direction.  The zebra axis is fitted to the surface (:meth:`fit_axis`)."""
        if eye is not None:
            return View.from_direction(eye).fit_axis(layer)
        p = layer.points[layer.tris]
        area_n = 0.5 * np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        total = area_n.sum(axis=0)
        area = np.linalg.norm(area_n, axis=1).sum()
        if area > 0 and np.linalg.norm(total) > 0.25 * area:
            m = _unit(total)
            # tilt a little so the view is not exactly along the mean normal (shows depth)
            z = np.array([0.0, 0.0, 1.0]) if abs(m[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
            side = _unit(np.cross(z, m))
            v = View.from_direction(m + 0.25 * side + 0.15 * z)
        else:
            v = View.from_direction([0.62, -0.55, 0.56])
        return v.fit_axis(layer)

    def fit_axis(self, layer: Layer, samples: int = 4000) -> View:
        """This view with the zebra light lines along the direction farthest from every
        reflected view ray of the surface's front side, so the stripes' two poles
        (where they converge, r = ±axis) fall outside the surface where possible."""
        n = layer.normals
        if len(n) > samples:
            n = n[np.linspace(0, len(n) - 1, samples).astype(np.int64)]
        ne = n @ self.eye
        n = np.where(ne[:, None] < 0, -n, n)
        r = 2.0 * np.abs(ne)[:, None] * n - self.eye
        cand = _fibonacci_hemisphere(300)
        cand = cand[np.abs(cand @ self.eye) < 0.97]
        score = np.abs(r @ cand.T).max(axis=0) if len(r) else np.zeros(len(cand))
        # prefer lines across the view a little (a pole behind the viewer is harmless)
        a = cand[int(np.argmin(score + 0.02 * np.abs(cand @ self.eye)))]
        return View(self.eye, self.right, self.up, a)

    def project(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Screen coordinates (..., 2) (right, up) and depth (...) (larger = nearer)."""
        xy = np.stack([x @ self.right, x @ self.up], axis=-1)
        return xy, x @ self.eye

    def light(self) -> np.ndarray:
        return _unit(self.eye + 0.45 * self.up + 0.3 * self.right)

    def zebra_frame(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(a, b, c): light-line direction a and an orthonormal b, c ⟂ a (c towards eye)."""
        a = self.up if self.axis is None else _unit(self.axis)
        c = _unit(self.eye - np.dot(self.eye, a) * a)
        if np.linalg.norm(self.eye - np.dot(self.eye, a) * a) < 1e-9:
            c = self.up
        b = np.cross(a, c)
        return a, b, c


def _fibonacci_hemisphere(n: int) -> np.ndarray:
    """n roughly uniform unit vectors with z ≥ 0 (a and −a are the same light axis)."""
    i = np.arange(n) + 0.5
    z = i / n
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    rho = np.sqrt(1.0 - z * z)
    return np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)


ZEBRA_MODES = ("reflection", "isophote")


def stripe_phase(normals: np.ndarray, view: View, stripes: int = 24,
                 mode: str = "reflection") -> np.ndarray:
    """Zebra phase of unit normals: stripe index is ``floor(phase)``, colour its parity.

    * ``reflection``: reflection lines of straight light lines at infinity along
      ``view.axis`` (a cylindrical zebra environment), seen along the view: with the
      reflected view ray r = 2(n·e)n − e, phase = ``stripes`` · (angle of r about the
      axis) / π — continuous where the normal is; an integer ``stripes`` keeps it
      periodic across ±π.
    * ``isophote``: phase = ``stripes`` · angle(n, light) / π.

    A jump of the normal by δ across a boundary shifts the reflection stripes by about
    2·stripes·δ/π stripe widths, so a G¹ surface has continuous stripes and a kink breaks
    them.
    """
    n = np.asarray(normals, dtype=float)
    k = int(stripes)
    if mode == "reflection":
        ne = n @ view.eye
        r = 2.0 * ne[..., None] * n - view.eye
        _a, b, c = view.zebra_frame()
        return k * np.arctan2(r @ b, r @ c) / np.pi
    if mode == "isophote":
        c = np.clip(n @ view.light(), -1.0, 1.0)
        return k * np.arccos(c) / np.pi
    raise ValueError(f"unknown zebra mode {mode!r} (use one of {ZEBRA_MODES})")


def stripe_singular(normals: np.ndarray, view: View, mode: str = "reflection",
                    degrees: float = 12.0) -> np.ndarray:
    """Where the zebra mapping itself is singular (within ``degrees`` of its poles: the
    reflected ray along the light lines, or the isophotes' centre), so that stripes there
    converge or turn however smooth the surface is — left out of stripe-break scores."""
    n = np.asarray(normals, dtype=float)
    c = np.cos(np.radians(degrees))
    if mode == "reflection":
        r = 2.0 * (n @ view.eye)[..., None] * n - view.eye
        a, _, _ = view.zebra_frame()
        return np.abs(r @ a) > c
    return np.abs(n @ view.light()) > c


def phase_jump(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a − b| of zebra phases modulo the pattern period 2 (black + white), in [0, 1]."""
    d = np.mod(np.asarray(a) - np.asarray(b) + 1.0, 2.0) - 1.0
    return np.abs(d)


def triangle_grid(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Barycentric grid of a triangle with n intervals per side.

    Returns:
        rst (M, 3) with M = (n+1)(n+2)/2, and tris (n², 3) indices, counter-clockwise in
        (s, t) (i.e. with the orientation of the patch's (u, v) = (s, t)).
    """
    n = max(int(n), 1)
    pts, index = [], {}
    for j in range(n + 1):  # t = j / n
        for i in range(n + 1 - j):  # s = i / n
            index[(i, j)] = len(pts)
            pts.append((n - i - j, i, j))
    rst = np.array(pts, dtype=float) / n
    tris = []
    for j in range(n):
        for i in range(n - j):
            a, b, c = index[(i, j)], index[(i + 1, j)], index[(i, j + 1)]
            tris.append((a, b, c))
            if i + j + 1 < n:
                d = index[(i + 1, j + 1)]
                tris.append((b, d, c))
    return rst, np.array(tris, dtype=np.int64)


def merge_grid(points: np.ndarray, tris_local: np.ndarray) -> np.ndarray:
    """Triangle indices for P patches sampled on the same grid: points (P, M, ...)."""
    P, M = points.shape[:2]
    return (np.arange(P)[:, None, None] * M + tris_local[None]).reshape(-1, 3)
