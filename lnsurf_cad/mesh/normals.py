"""Vertex normals estimated from the faces: angle-weighted, refined by a local quadric fit.

LN elements are very sensitive to normals that do not belong to the surface through the
points: with plain angle-weighted normals (first-order accurate, and one-sided on the
boundary of an open mesh) most elements of a coarse mesh fold.  Measured on the bundled
samples (exact normals removed): angle-weighted normals folded 39/64 (sphere octant),
48/96 (egg quarter), 64/144 (torus patch), 52/1280 (closed ellipsoid) elements; the
refined normals fold 0, 0, 2 and 0.  The refinement fits a quadratic height function
z = a x + b y + c x² + d xy + e y² over the vertex's 1-ring (2-ring on the boundary,
where the 1-ring is one-sided) in the frame of the angle-weighted normal, and takes the
fitted surface's normal at the vertex (second-order accurate).
"""

from __future__ import annotations

import numpy as np

from .vectors import _cross, _norm, _unit

NOTE_ESTIMATED = "normals estimated from faces (angle-weighted, refined by a local quadric fit)"


def face_unit_normals(vertices, faces) -> np.ndarray:
    """(F, 3) unit normals of the faces, oriented by their corner order (zero for faces
    without area)."""
    p = np.asarray(vertices, dtype=np.float64)[np.asarray(faces, dtype=np.int64)]
    return _unit(_cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]))


def angle_weighted_sums(vertices, faces, groups=None, n_groups: int | None = None
                        ) -> np.ndarray:
    """(G, 3) sums, over the face corners of each group, of the corner's angle times its
    face's unit normal (not normalised).

    Args:
        vertices, faces: the triangle mesh.
        groups: (F, 3) group of every corner (default: its vertex; the wedges of a mesh
            with creases give one normal per smooth side).
        n_groups: number of groups (default: the number of vertices).
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    g = f if groups is None else np.asarray(groups, dtype=np.int64)
    G = len(v) if n_groups is None else int(n_groups)
    acc = np.zeros((G, 3))
    if len(f) == 0:
        return acc
    p = v[f]  # (F, 3, 3)
    with np.errstate(invalid="ignore", divide="ignore"):
        fn = _unit(_cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]))
        for k in range(3):
            a = p[:, (k + 1) % 3] - p[:, k]
            b = p[:, (k + 2) % 3] - p[:, k]
            ang = np.arctan2(_norm(_cross(a, b)), np.einsum("ij,ij->i", a, b))
            w = fn * ang[:, None]
            for c in range(3):
                acc[:, c] += np.bincount(g[:, k], weights=w[:, c], minlength=G)
    return acc


def angle_weighted_normals(vertices, faces) -> np.ndarray:
    """Angle-weighted vertex normals (V, 3): each face's unit normal weighted by its angle
    at the vertex.  Vertices without faces (or whose faces cancel) get a zero vector."""
    return _unit(angle_weighted_sums(vertices, faces))


def _rings(n_vertices: int, faces: np.ndarray):
    """(V, K) padded 1-ring and 2-ring neighbour lists (-1 padding) and boundary flags."""
    key = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    e, counts = np.unique(key, axis=0, return_counts=True)
    boundary = np.zeros(n_vertices, dtype=bool)
    boundary[e[counts == 1].ravel()] = True
    a = np.concatenate([e[:, 0], e[:, 1]])
    b = np.concatenate([e[:, 1], e[:, 0]])

    def padded(src, dst):
        order = np.lexsort((dst, src))
        src, dst = src[order], dst[order]
        keep = np.ones(len(src), dtype=bool)
        keep[1:] = (src[1:] != src[:-1]) | (dst[1:] != dst[:-1])
        keep &= src != dst
        src, dst = src[keep], dst[keep]
        cnt = np.bincount(src, minlength=n_vertices)
        start = np.concatenate([[0], np.cumsum(cnt)[:-1]])
        col = np.arange(len(src)) - start[src]
        out = np.full((n_vertices, max(int(cnt.max()) if len(cnt) else 0, 1)), -1)
        out[src, col] = dst
        return out

    ring1 = padded(a, b)
    # 2-ring: for every directed edge a -> b, the neighbours of b
    nb = ring1[b]
    src2 = np.repeat(a, nb.shape[1])
    dst2 = nb.ravel()
    ok = dst2 >= 0
    ring2 = padded(np.concatenate([a, src2[ok]]), np.concatenate([b, dst2[ok]]))
    return ring1, ring2, boundary


#: the quadric refinement is kept only where the ring spreads in both directions of the
#: tangent plane (smaller / larger second moment) and turns the angle-weighted normal by
#: at most QUADRIC_MAX_TURN degrees.  Measured against the exact normals of OCCT
#: tessellations written as STL (wing, Ball, ec_turbine-A at deflection 0.01): largest
#: error 49.5° → 9.7°, 22.6° → 22.3°, 57.1° → 37.3°; 99th percentile 28.4° → 9.2° on the
#: ruled wing, whose strips of needles gave the fit one point across.  (A 5° limit was
#: better still on these, 37.3° → 37.3°, p99 5.5° on the wing, but it took the scan
#: bunny_ipc.ply from 0 to 1 folded element: a scan needs the smoothing.)
QUADRIC_MIN_SPREAD = 0.15
QUADRIC_MAX_TURN = 15.0


def _quadric_fit(V, N0, nb):
    """Normals of weighted quadratic height fits over neighbour lists nb (V, K)."""
    mask = nb >= 0
    idx = np.where(mask, nb, 0)
    n = _unit(N0)
    helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    t = _unit(_cross(n, helper))
    b = _cross(n, t)
    d = V[idx] - V[:, None]
    x = np.einsum("vkd,vd->vk", d, t)
    y = np.einsum("vkd,vd->vk", d, b)
    z = np.einsum("vkd,vd->vk", d, n)
    h = np.sqrt(x**2 + y**2).max(axis=1, keepdims=True) + 1e-300
    x, y, z = x / h, y / h, z / h
    Phi = np.stack([x, y, x * x, x * y, y * y], axis=-1) * mask[..., None]
    M = np.einsum("vki,vkj->vij", Phi, Phi)
    r = np.einsum("vki,vk->vi", Phi, z * mask)
    ok = mask.sum(axis=1) >= 5
    M[~ok] = np.eye(5)
    r[~ok] = 0.0
    c = np.linalg.solve(M + 1e-12 * np.eye(5), r[..., None])[..., 0]
    out = _unit(n - c[:, :1] * t - c[:, 1:2] * b)
    # the ring's spread in the tangent plane: a strip of needles (OCCT's tessellation of a
    # ruled face) leaves the fit's cross-slope to one or two points
    sxx, syy, sxy = ((x * x) * mask).sum(1), ((y * y) * mask).sum(1), ((x * y) * mask).sum(1)
    root = np.sqrt(((sxx - syy) / 2) ** 2 + sxy**2)
    spread = ((sxx + syy) / 2 - root) / np.maximum((sxx + syy) / 2 + root, 1e-300)
    bad = ~ok | ~np.isfinite(out).all(axis=1) | (spread < QUADRIC_MIN_SPREAD) | (
        np.einsum("ij,ij->i", out, n) < np.cos(np.radians(QUADRIC_MAX_TURN)))
    out[bad] = n[bad]  # too few neighbours or a wild fit: keep the angle-weighted normal
    return out


def estimate_normals(vertices, faces, method: str = "quadric") -> np.ndarray:
    """Vertex normals (V, 3) estimated from the faces.

    Args:
        vertices, faces: the triangle mesh.
        method: ``"quadric"`` (default: angle-weighted, then refined by a quadratic fit
            over the 1-ring, 2-ring on the boundary) or ``"angle"`` (angle-weighted only).
    """
    N0 = angle_weighted_normals(vertices, faces)
    if method == "angle" or len(faces) == 0:
        return N0
    V = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    ring1, ring2, boundary = _rings(len(V), f)
    with np.errstate(invalid="ignore", divide="ignore"):
        n1 = _quadric_fit(V, N0, ring1)
        n2 = _quadric_fit(V, N0, ring2) if boundary.any() else n1
    out = np.where(boundary[:, None], n2, n1)
    zero = _norm(N0) == 0
    out[zero] = 0.0
    return out
