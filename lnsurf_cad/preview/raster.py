"""A small vectorised z-buffer rasteriser (numpy): which triangle is nearest at each pixel,
and where in it (barycentric coordinates), so attributes such as normals are
interpolated per pixel and zebra stripes are evaluated per pixel, sharp at any size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CHUNK_PIXELS = 3_000_000  # candidate pixels processed at once (memory bound)


@dataclass
class Raster:
    """Per-pixel result of :func:`rasterize` (row-major, row 0 at the top).

    Attributes:
        tri: (H, W) index of the nearest triangle, -1 for background.
        bary: (H, W, 3) barycentric coordinates in that triangle.
        depth: (H, W) its depth (larger = nearer), -inf for background.
    """

    tri: np.ndarray
    bary: np.ndarray
    depth: np.ndarray

    @property
    def covered(self) -> np.ndarray:
        return self.tri >= 0

    def interpolate(self, values: np.ndarray, tris: np.ndarray) -> np.ndarray:
        """Per-pixel interpolation of per-vertex ``values`` (Q, ...) -> (H, W, ...) (zeros
        on the background)."""
        H, W = self.tri.shape
        out = np.zeros((H * W,) + values.shape[1:])
        t = self.tri.reshape(-1)
        m = t >= 0
        idx = tris[t[m]]  # (n, 3)
        b = self.bary.reshape(-1, 3)[m]
        v = values[idx]  # (n, 3, ...)
        out[m] = np.einsum("nk,nk...->n...", b, v)
        return out.reshape((H, W) + values.shape[1:])


def rasterize(xy: np.ndarray, depth: np.ndarray, tris: np.ndarray, width: int,
              height: int) -> Raster:
    """Rasterise triangles given in pixel coordinates.

    Args:
        xy: (Q, 2) vertex positions in pixels (x to the right, y downwards; the centre of
            pixel (row j, column i) is (i + 0.5, j + 0.5)).
        depth: (Q,) vertex depths (larger = nearer to the viewer).
        tris: (P, 3) vertex indices.
        width, height: image size in pixels.
    """
    W, H = int(width), int(height)
    zbuf = np.full(W * H, -np.inf)
    tbuf = np.full(W * H, -1, dtype=np.int64)
    bbuf = np.zeros((W * H, 3))
    if len(tris) == 0:
        return Raster(tbuf.reshape(H, W), bbuf.reshape(H, W, 3), zbuf.reshape(H, W))
    a = xy[tris]  # (P, 3, 2)
    x, y = a[..., 0], a[..., 1]
    area2 = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0])
    i0 = np.maximum(np.ceil(x.min(axis=1) - 0.5), 0).astype(np.int64)
    i1 = np.minimum(np.floor(x.max(axis=1) - 0.5), W - 1).astype(np.int64)
    j0 = np.maximum(np.ceil(y.min(axis=1) - 0.5), 0).astype(np.int64)
    j1 = np.minimum(np.floor(y.max(axis=1) - 0.5), H - 1).astype(np.int64)
    nx = np.maximum(i1 - i0 + 1, 0)
    ny = np.maximum(j1 - j0 + 1, 0)
    ok = (np.abs(area2) > 1e-12) & np.all(np.isfinite(x), axis=1) & np.all(np.isfinite(y), axis=1)
    count = np.where(ok, nx * ny, 0)
    sel = np.nonzero(count)[0]
    if len(sel) == 0:
        return Raster(tbuf.reshape(H, W), bbuf.reshape(H, W, 3), zbuf.reshape(H, W))
    csum = np.cumsum(count[sel])
    # chunks of triangles with at most CHUNK_PIXELS candidate pixels
    bounds = np.searchsorted(csum, np.arange(CHUNK_PIXELS, csum[-1] + CHUNK_PIXELS,
                                             CHUNK_PIXELS), side="right")
    start = 0
    dz = depth[tris]
    for stop in np.unique(np.concatenate([bounds, [len(sel)]])):
        if stop <= start:
            continue
        s = sel[start:stop]
        start = stop
        c = count[s]
        rep = np.repeat(np.arange(len(s)), c)
        first = np.cumsum(c) - c
        k = np.arange(c.sum()) - first[rep]
        t = s[rep]
        w = nx[t]
        px = (i0[t] + k % w).astype(np.int64)
        py = (j0[t] + k // w).astype(np.int64)
        cx, cy = px + 0.5, py + 0.5
        ax_, ay_ = x[t, 0], y[t, 0]
        ux, uy = x[t, 1] - ax_, y[t, 1] - ay_
        vx, vy = x[t, 2] - ax_, y[t, 2] - ay_
        qx, qy = cx - ax_, cy - ay_
        inv = 1.0 / area2[t]
        wb = (qx * vy - qy * vx) * inv
        wc = (ux * qy - uy * qx) * inv
        wa = 1.0 - wb - wc
        eps = -1e-9
        inside = (wa >= eps) & (wb >= eps) & (wc >= eps)
        if not inside.any():
            continue
        t, wa, wb, wc = t[inside], wa[inside], wb[inside], wc[inside]
        pix = py[inside] * W + px[inside]
        z = wa * dz[t, 0] + wb * dz[t, 1] + wc * dz[t, 2]
        order = np.lexsort((-z, pix))  # per pixel, nearest first
        pix_s = pix[order]
        head = np.ones(len(order), dtype=bool)
        head[1:] = pix_s[1:] != pix_s[:-1]
        best = order[head]
        pb = pix[best]
        closer = z[best] > zbuf[pb]
        best, pb = best[closer], pb[closer]
        zbuf[pb] = z[best]
        tbuf[pb] = t[best]
        bbuf[pb] = np.stack([wa[best], wb[best], wc[best]], axis=1)
    return Raster(tbuf.reshape(H, W), bbuf.reshape(H, W, 3), zbuf.reshape(H, W))
