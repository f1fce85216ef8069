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

    @property
    def index(self) -> np.ndarray:
        """Flat indices of the covered pixels (cached)."""
        cached = self.__dict__.get("_index")
        if cached is None:
            cached = np.flatnonzero(self.tri.reshape(-1) >= 0)
            self.__dict__["_index"] = cached
        return cached

    def sample(self, values: np.ndarray, tris: np.ndarray) -> np.ndarray:
        """Per-vertex ``values`` (Q, ...) interpolated at the covered pixels -> (n, ...),
        in the order of :attr:`index`."""
        i = self.index
        idx = tris[self.tri.reshape(-1)[i]]  # (n, 3)
        b = self.bary.reshape(-1, 3)[i]
        extra = (1,) * (values.ndim - 1)
        out = values[idx[:, 0]] * b[:, 0].reshape((-1,) + extra)
        out += values[idx[:, 1]] * b[:, 1].reshape((-1,) + extra)
        out += values[idx[:, 2]] * b[:, 2].reshape((-1,) + extra)
        return out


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
    j0 = np.maximum(np.ceil(y.min(axis=1) - 0.5), 0)
    j1 = np.minimum(np.floor(y.max(axis=1) - 0.5), H - 1)
    ok = (np.abs(area2) > 1e-12) & np.all(np.isfinite(a), axis=(1, 2))
    ok &= (x.max(axis=1) >= 0) & (x.min(axis=1) <= W)
    rows = np.where(ok, np.maximum(j1 - j0 + 1, 0), 0).astype(np.int64)
    sel = np.nonzero(rows)[0]
    if len(sel) == 0:
        return Raster(tbuf.reshape(H, W), bbuf.reshape(H, W, 3), zbuf.reshape(H, W))
    dz = depth[tris]
    # scanlines: one (triangle, row) per entry, its x-span from the three edges
    csum = np.cumsum(rows[sel])
    cuts = np.searchsorted(csum, np.arange(CHUNK_PIXELS // 8, csum[-1], CHUNK_PIXELS // 8),
                           side="right")
    start = 0
    for stop in list(np.unique(cuts)) + [len(sel)]:
        if stop <= start:
            continue
        s = sel[start:stop]
        start = stop
        c = rows[s]
        rep = np.repeat(np.arange(len(s)), c)
        t = s[rep]
        yc = j0[t] + (np.arange(c.sum()) - (np.cumsum(c) - c)[rep]) + 0.5
        xl = np.full(len(t), np.inf)
        xr = np.full(len(t), -np.inf)
        for e0, e1 in ((0, 1), (1, 2), (2, 0)):
            ya, yb = y[t, e0], y[t, e1]
            xa, xb = x[t, e0], x[t, e1]
            dy = yb - ya
            with np.errstate(divide="ignore", invalid="ignore"):
                u = (yc - ya) / dy
                xe = xa + u * (xb - xa)
            hit = (u >= 0) & (u <= 1) & (dy != 0)
            xl = np.where(hit, np.minimum(xl, xe), xl)
            xr = np.where(hit, np.maximum(xr, xe), xr)
        i0 = np.maximum(np.ceil(xl - 0.5), 0)
        i1 = np.minimum(np.floor(xr - 0.5), W - 1)
        npx = np.where(np.isfinite(i0) & np.isfinite(i1), np.maximum(i1 - i0 + 1, 0), 0)
        npx = npx.astype(np.int64)
        if npx.sum() == 0:
            continue
        rep2 = np.repeat(np.arange(len(t)), npx)
        px = (i0[rep2] + (np.arange(npx.sum()) - (np.cumsum(npx) - npx)[rep2])).astype(np.int64)
        py = (yc[rep2] - 0.5).astype(np.int64)
        t = t[rep2]
        cx, cy = px + 0.5, py + 0.5
        ax_, ay_ = x[t, 0], y[t, 0]
        ux, uy = x[t, 1] - ax_, y[t, 1] - ay_
        vx, vy = x[t, 2] - ax_, y[t, 2] - ay_
        qx, qy = cx - ax_, cy - ay_
        inv = 1.0 / area2[t]
        wb = np.clip((qx * vy - qy * vx) * inv, 0.0, 1.0)
        wc = np.clip((ux * qy - uy * qx) * inv, 0.0, 1.0 - wb)
        wa = 1.0 - wb - wc
        pix = py * W + px
        z = wa * dz[t, 0] + wb * dz[t, 1] + wc * dz[t, 2]
        np.maximum.at(zbuf, pix, z)  # nearest depth per pixel (earlier chunks included)
        win = z >= zbuf[pix]
        pb = pix[win]
        tbuf[pb] = t[win]
        bbuf[pb] = np.stack([wa[win], wb[win], wc[win]], axis=1)
    return Raster(tbuf.reshape(H, W), bbuf.reshape(H, W, 3), zbuf.reshape(H, W))
