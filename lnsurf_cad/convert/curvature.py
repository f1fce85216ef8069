"""Where LN patches can work: Gaussian curvature sampled over a face.

An LN patch with a parabolic point is parabolic everywhere (Jüttler–Sampoli, Remark 1
after the Conjecture in Section 4.3): its vertex normals are linearly dependent and its
exact offset (Section 5) does not exist.  So a face is classified from its Gaussian
curvature K at a grid of points inside it, made scale-free by the face size L (bounding
box diagonal of the samples): ``k = K·L²``.

* ``parabolic``: |k| < ``eps`` everywhere (planes, cylinders, cones, developable and
  ruled-straight B-splines): LN cannot represent it — refused.
* ``mixed``: k > eps somewhere and k < -eps elsewhere: the face has parabolic curves
  (inflections); conversion is attempted, but elements across those curves get nearly
  dependent normals and may have no usable exact offset (measured per element).
* ``partly parabolic``: one sign, with |k| < eps in part of the face.
* ``elliptic`` / ``hyperbolic``: one sign, |k| ≥ eps everywhere sampled.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .source import cell_grid

#: |K|·L² below this counts as parabolic (flat at the scale of the face).
PARABOLIC_EPS = 1e-6


@dataclass(frozen=True)
class CurvatureInfo:
    """Sampled Gaussian curvature of a face (k = K·L², dimensionless)."""

    kind: str
    k_min: float
    k_max: float
    parabolic_fraction: float
    size: float
    samples: int
    undefined: int = 0
    #: a typical radius of curvature, L / sqrt(90th percentile of |k|) (inf if flat)
    radius: float = float("inf")

    def describe(self) -> str:
        return (f"K·L² from {self.k_min:.3g} to {self.k_max:.3g}, "
                f"{100 * self.parabolic_fraction:.0f}% of {self.samples} samples with "
                f"|K|·L² < {PARABOLIC_EPS:g}")


def classify(face, n: int = 15, eps: float = PARABOLIC_EPS) -> CurvatureInfo:
    """Classify a face source by its Gaussian curvature at an n × n grid inside it and at
    7 points on every border curve."""
    uv = cell_grid(face.uv_bounds, n)
    inside = face.inside(uv)
    if inside.sum() < 4:  # very thin trimmed face: sample densely
        uv = cell_grid(face.uv_bounds, 3 * n)
        inside = face.inside(uv)
    uv = uv[inside] if inside.any() else uv
    # and on the border (a parabolic border line, like the top circle of a torus half)
    border = [b.uv(b.t0 + (b.t1 - b.t0) * (np.arange(7) + 0.5) / 7)
              for b in face.boundary if not b.degenerate]
    if border:
        uv = np.concatenate([uv] + border)
    p, _, _ = face.eval(uv)
    size = point_set_size(p)
    K = np.asarray(face.curvature(uv), float)
    undefined = int((~np.isfinite(K)).sum())
    k = K[np.isfinite(K)] * size * size
    if len(k) == 0:
        return CurvatureInfo("parabolic", 0.0, 0.0, 1.0, size, len(uv), undefined)
    flat = np.abs(k) < eps
    pos, neg = (k >= eps).any(), (k <= -eps).any()
    if flat.all():
        kind = "parabolic"
    elif pos and neg:
        kind = "mixed"
    elif flat.any():
        kind = "partly parabolic"
    else:
        kind = "elliptic" if pos else "hyperbolic"
    q = float(np.percentile(np.abs(k), 90))
    return CurvatureInfo(kind, float(k.min()), float(k.max()), float(flat.mean()), size,
                         len(uv), undefined, size / np.sqrt(q) if q > 0 else float("inf"))


def point_set_size(p: np.ndarray) -> float:
    """Diameter (largest distance between two of the points p): a size of the face that
    does not change when it is rotated (an axis-aligned box's diagonal does, and so would
    a principal-axes box of a symmetric face); the mesh spacing and the curvature classes
    scale with it."""
    from scipy.spatial import ConvexHull
    from scipy.spatial.distance import pdist

    p = np.asarray(p, float).reshape(-1, 3)
    if len(p) < 2:
        return 0.0
    if len(p) > 400:  # the diameter is attained at hull vertices
        try:
            p = p[ConvexHull(p).vertices]
        except Exception:  # noqa: BLE001 - flat or degenerate point sets: all points
            pass
    return float(pdist(p).max())
