"""Element sizes of the conversion mesh: the starting spacing and the refinement levels."""

from __future__ import annotations

import numpy as np


def initial_spacing(face, metric, info, tol, divisions):
    """Start coarse: about ``divisions`` edges across the face, and at most about a third
    of a typical curvature radius (so normals turn by < 20° per element)."""
    size = max(metric.size, 1e-300)
    h = size / divisions
    if np.isfinite(info.radius):
        h = min(h, 0.35 * info.radius)
    return max(h, size / 400)


def spacing_for_count(metrics, faces, n_target):
    """Uniform spacing (mesh metric) giving about ``n_target`` triangles over all faces."""
    area = sum(max(m.metric_area, 1e-300) for m in metrics)
    h = float(np.sqrt(4 * area / (np.sqrt(3) * max(n_target, 1))))
    return [h for _ in faces]


def levels(dev, tol):
    """Refinement levels per element (each halves its size): about enough for the error
    to drop below tol if it shrinks like h³ (a factor 8 per level), 1 to 3."""
    r = np.maximum(dev / tol, 1.0)
    return np.clip(np.ceil(np.log(r) / np.log(8.0)), 1, 3).astype(int)

