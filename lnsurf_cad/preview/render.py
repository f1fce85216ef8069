"""Draw a :class:`~.scene.Scene` headless: zebra panel (with translucent offsets) and a
curvature panel with its colour bar, as one PNG.

The surfaces are rasterised by :mod:`.raster` (own orthographic projection and z-buffer,
normals interpolated and stripes evaluated per pixel, 2× supersampled), and matplotlib
(Agg canvas, no pyplot, no display) composes the panels, boundary lines, points, legend
and colour bar.
"""

from __future__ import annotations

import io
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from .raster import Raster, rasterize
from .scene import Scene, View, phase_jump, stripe_phase

OFFSET_COLOURS = [(0.95, 0.45, 0.10), (0.15, 0.55, 0.95), (0.25, 0.75, 0.30),
                  (0.75, 0.30, 0.80), (0.85, 0.75, 0.10), (0.10, 0.75, 0.75)]
EDGE_COLOUR = (0.05, 0.55, 0.95)
CURVATURE_KINDS = ("gauss", "mean")


@dataclass
class Preview:
    """A rendered preview.

    Attributes:
        png: the image file contents.
        width, height: image size in pixels.
        seconds: time to render (rasterising and composing).
        stripe_break: image-based stripe-break score — at every patch boundary inside the
            image, the zebra phase step across the boundary divided by the steps just
            beside it inside the patches (median per boundary, the largest over the
            boundaries): about 1 where the stripes run on continuously, large where they
            jump.
        curvature_range: (low, high) of the colour scale.
        notes: what was drawn, subsampled or left out.
        view: the view used.
    """

    png: bytes
    width: int
    height: int
    seconds: float
    stripe_break: float
    curvature_range: tuple[float, float]
    notes: list[str] = field(default_factory=list)
    view: View | None = None

    def save(self, path) -> None:
        """Write the PNG atomically (temporary file + rename)."""
        from ..atomic import atomic_output

        with atomic_output(path) as tmp, open(tmp, "wb") as f:
            f.write(self.png)


def _import_matplotlib():
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise InputError("previews need matplotlib (pip install matplotlib)") from exc
    return Figure, FigureCanvasAgg


class _Frame:
    """Screen fit of the scene: model → raster pixel coordinates."""

    def __init__(self, view: View, pts: np.ndarray, w: int, h: int, margin: float = 0.04):
        xy, _ = view.project(pts)
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        span = np.maximum(hi - lo, 1e-12)
        self.scale = float(min(w * (1 - 2 * margin) / span[0], h * (1 - 2 * margin) / span[1]))
        self.centre = (lo + hi) / 2
        self.view, self.w, self.h = view, w, h

    def pixels(self, x: np.ndarray):
        xy, z = self.view.project(x)
        px = (xy[..., 0] - self.centre[0]) * self.scale + self.w / 2
        py = (self.centre[1] - xy[..., 1]) * self.scale + self.h / 2
        return np.stack([px, py], axis=-1), z


def _neighbour_min(z: np.ndarray) -> np.ndarray:
    """3×3 minimum of a depth buffer (background −inf makes silhouettes count visible)."""
    p = np.pad(z, 1, mode="edge")
    H, W = z.shape
    out = z.copy()
    for dj in range(3):
        for di in range(3):
            np.minimum(out, p[dj:dj + H, di:di + W], out=out)
    return out


def _visible(frame: _Frame, zmin: np.ndarray, x: np.ndarray, tol: float) -> np.ndarray:
    pix, z = frame.pixels(x)
    i = np.clip(pix[..., 0].astype(np.int64), 0, frame.w - 1)
    j = np.clip(pix[..., 1].astype(np.int64), 0, frame.h - 1)
    inside = (pix[..., 0] >= 0) & (pix[..., 0] < frame.w) & (pix[..., 1] >= 0) & (
        pix[..., 1] < frame.h)
    return ~inside | (z >= zmin[j, i] - tol)


def _downsample(img: np.ndarray, s: int) -> np.ndarray:
    if s == 1:
        return img
    H, W = img.shape[0] // s, img.shape[1] // s
    return img[: H * s, : W * s].reshape(H, s, W, s, -1).mean(axis=(1, 3))


def _stripe_break(phase: np.ndarray, patch: np.ndarray, covered: np.ndarray,
                  adjacent: np.ndarray | None, n_patch: int) -> float:
    """Image-based score: phase step across boundaries / steps beside them (see Preview)."""
    if adjacent is not None and len(adjacent):
        a = np.minimum(adjacent[:, 0], adjacent[:, 1]).astype(np.int64)
        b = np.maximum(adjacent[:, 0], adjacent[:, 1]).astype(np.int64)
        adj_keys = np.unique(a * n_patch + b)
    else:
        adj_keys = None
    ratios, keys = [], []
    for axis in (0, 1):
        ph = np.moveaxis(phase, axis, -1)
        pa = np.moveaxis(patch, axis, -1)
        cv = np.moveaxis(covered, axis, -1)
        if ph.shape[-1] < 4:
            continue
        # pairs (i, i+1) crossing a boundary, with same-patch pairs (i-1, i), (i+1, i+2)
        c0, c1, c2, c3 = (cv[..., k:ph.shape[-1] - 3 + k] for k in range(4))
        p0, p1, p2, p3 = (pa[..., k:ph.shape[-1] - 3 + k] for k in range(4))
        f0, f1, f2, f3 = (ph[..., k:ph.shape[-1] - 3 + k] for k in range(4))
        ok = c0 & c1 & c2 & c3 & (p1 != p2) & (p0 == p1) & (p2 == p3)
        if not ok.any():
            continue
        step = phase_jump(f1[ok], f2[ok])
        beside = np.maximum(phase_jump(f0[ok], f1[ok]), phase_jump(f2[ok], f3[ok]))
        lo = np.minimum(p1[ok], p2[ok]).astype(np.int64)
        hi = np.maximum(p1[ok], p2[ok]).astype(np.int64)
        key = lo * n_patch + hi
        if adj_keys is not None:
            m = np.isin(key, adj_keys)
            step, beside, key = step[m], beside[m], key[m]
        ratios.append(step / np.maximum(beside, 2e-3))
        keys.append(key)
    if not ratios:
        return float("nan")
    r = np.concatenate(ratios)
    k = np.concatenate(keys)
    order = np.argsort(k, kind="stable")
    k, r = k[order], r[order]
    uniq, start, cnt = np.unique(k, return_index=True, return_counts=True)
    worst = 0.0
    for s, c in zip(start[cnt >= 4], cnt[cnt >= 4], strict=True):
        worst = max(worst, float(np.median(r[s:s + c])))
    return worst


def _curvature_norm(values: np.ndarray, kind: str):
    v = values[np.isfinite(values)]
    if len(v) == 0:
        return -1.0, 1.0, "RdBu_r"
    lo, hi = np.percentile(v, [1.0, 99.0])
    if lo < 0 < hi and min(-lo, hi) > 0.05 * max(-lo, hi):
        lim = max(-lo, hi)
        return -lim, lim, "RdBu_r"
    if hi - lo < 1e-9 * max(abs(hi), abs(lo), 1e-300):
        pad = max(abs(hi), 1e-12) * 0.05
        lo, hi = lo - pad, hi + pad
    return float(lo), float(hi), "viridis"


def render_scene(scene: Scene, view: View | None = None, *, width: int = 1500,
                 height: int = 760, stripes: int = 24, zebra: str = "reflection",
                 curvature: str = "gauss", supersample: int = 2, dpi: int = 100) -> Preview:
    """Render the zebra and curvature panels of ``scene`` into a PNG (headless).

    Args:
        scene: what to draw (:func:`.ln_source.scene_from_surface`,
            :func:`.step_source.scene_from_step`).
        view: orthographic view; default :meth:`View.auto` of the base surface.
        width, height: image size in pixels.
        stripes: zebra stripes per π of reflected angle (integer).
        zebra: ``reflection`` (reflection lines) or ``isophote``.
        curvature: ``gauss`` or ``mean``.
        supersample: rasterise at this multiple of the resolution (anti-aliasing).
    """
    if curvature not in CURVATURE_KINDS:
        raise InputError(f"unknown curvature {curvature!r} (use gauss or mean)")
    Figure, FigureCanvasAgg = _import_matplotlib()
    t0 = time.perf_counter()
    view = view or View.auto(scene.base)
    ss = max(int(supersample), 1)
    W, H = int(width), int(height)
    pw, ph = int(W * 0.445), int(H * 0.80)
    rw, rh = pw * ss, ph * ss
    base = scene.base
    all_pts = np.concatenate([base.points] + [o.points for o in scene.offsets])
    frame = _Frame(view, all_pts[np.all(np.isfinite(all_pts), axis=1)], rw, rh)
    notes = list(scene.notes)

    xy, z = frame.pixels(base.points)
    rb = rasterize(xy, z, base.tris, rw, rh)
    cov = rb.covered
    n = rb.interpolate(base.normals, base.tris)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-300)
    phase = stripe_phase(n, view, stripes, zebra)
    lam = np.abs(n @ view.light())
    front = (n @ view.eye) >= 0

    # zebra panel
    light = np.where(np.floor(phase) % 2 == 0, 1.0, 0.0)
    grey = np.where(light > 0, 0.80 + 0.18 * lam, 0.07)
    zimg = np.ones((rh, rw, 3))
    front_rgb = grey[..., None] * np.ones(3)
    back_rgb = np.where(light[..., None] > 0, [0.62, 0.70, 0.92], [0.05, 0.08, 0.30])
    rgb = np.where(front[..., None], front_rgb, back_rgb)
    zimg[cov] = rgb[cov]
    if (~front & cov).sum() > 0.01 * max(cov.sum(), 1):
        notes.append("blue-tinted stripes: back side of the surface (normals facing away)")
    off_legend = []
    off_rasters: list[tuple[Raster, object]] = []
    for i, layer in enumerate(scene.offsets):
        col = np.array(OFFSET_COLOURS[i % len(OFFSET_COLOURS)])
        oxy, oz = frame.pixels(layer.points)
        ro = rasterize(oxy, oz, layer.tris, rw, rh)
        off_rasters.append((ro, layer))
        oc = ro.covered
        on = ro.interpolate(layer.normals, layer.tris)
        on /= np.maximum(np.linalg.norm(on, axis=-1, keepdims=True), 1e-300)
        shade = (0.55 + 0.45 * np.abs(on @ view.light()))[..., None] * col
        alpha = np.where(ro.depth > rb.depth, 0.38, 0.16)[..., None]
        zimg = np.where(oc[..., None], zimg * (1 - alpha) + shade * alpha, zimg)
        off_legend.append((layer.name, tuple(col)))

    # curvature panel
    vals = base.gauss if curvature == "gauss" else base.mean
    if vals is None:
        vals = np.zeros(len(base.points))
    vals = np.where(np.isfinite(vals), vals, np.nan)
    cmin, cmax, cmap_name = _curvature_norm(vals, curvature)
    import matplotlib

    cmap = matplotlib.colormaps[cmap_name]
    cv = rb.interpolate(np.nan_to_num(vals), base.tris)
    t = np.clip((cv - cmin) / (cmax - cmin), 0, 1)
    col = cmap(t)[..., :3] * (0.62 + 0.38 * lam)[..., None]
    cimg = np.ones((rh, rw, 3))
    cimg[cov] = col[cov]

    patch = np.where(cov, base.patch[np.maximum(rb.tri, 0)], -1)
    npatch = int(base.patch.max()) + 1 if len(base.patch) else 1
    score = _stripe_break(phase, patch, cov, scene.adjacent, npatch)

    zimg, cimg = _downsample(zimg, ss), _downsample(cimg, ss)

    # ------------------------------------------------------------- matplotlib part
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    fig = Figure(figsize=(W / dpi, H / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    y0 = int(H * 0.11)
    ax1 = fig.add_axes([int(W * 0.01) / W, y0 / H, pw / W, ph / H])
    ax2 = fig.add_axes([int(W * 0.47) / W, y0 / H, pw / W, ph / H])
    cax = fig.add_axes([int(W * 0.925) / W, (y0 + ph * 0.1) / H, 0.013, ph * 0.8 / H])
    for ax, img in ((ax1, zimg), (ax2, cimg)):
        ax.imshow(np.clip(img, 0, 1), extent=(0, pw, ph, 0), interpolation="nearest")
        ax.set_xlim(0, pw)
        ax.set_ylim(ph, 0)
        ax.set_axis_off()
    mode_txt = "reflection lines" if zebra == "reflection" else "isophotes"
    ax1.set_title(f"zebra: {mode_txt}, {int(stripes)} stripes per π", fontsize=10)
    ckind = ("Gaussian curvature K  [1/length²]" if curvature == "gauss"
             else "mean curvature H  [1/length]")
    ax2.set_title(ckind.split("  ")[0] + " (exact, per sub-patch)"
                  if scene.base.gauss is not None else ckind, fontsize=10)

    from matplotlib.cm import ScalarMappable

    lo_v, hi_v = np.nanmin(vals) if np.isfinite(vals).any() else 0, np.nanmax(vals) if np.isfinite(
        vals).any() else 0
    extend = ("both" if lo_v < cmin and hi_v > cmax else "min" if lo_v < cmin
              else "max" if hi_v > cmax else "neither")
    sm = ScalarMappable(norm=Normalize(cmin, cmax), cmap=cmap)
    cb = fig.colorbar(sm, cax=cax, extend=extend)
    cb.set_label(ckind, fontsize=9)
    cb.ax.tick_params(labelsize=8)

    zmin = _neighbour_min(rb.depth)
    tol = 0.006 * max(scene.size, 1e-300) + 3.0 / frame.scale

    def segments(curves_pts):
        p = curves_pts
        seg = np.stack([p[:, :-1], p[:, 1:]], axis=2).reshape(-1, 2, 3)
        mid = seg.mean(axis=1)
        pix, _ = frame.pixels(seg)
        return pix / ss, mid

    dense_inner = dense_edges = False
    by_style: dict[str, list] = {}
    for c in scene.curves:
        by_style.setdefault((c.style, c.layer), []).append(c.points)
    edge_len = None
    if ("edge", -1) in by_style:
        e = np.concatenate(by_style[("edge", -1)])
        pe, _ = frame.pixels(e[:, [0, -1]])
        edge_len = float(np.median(np.linalg.norm(pe[:, 1] - pe[:, 0], axis=-1))) / ss
        dense_inner = edge_len < 9
        dense_edges = edge_len < 3.5
    styles = {
        "edge": dict(colors=[EDGE_COLOUR], linewidths=0.45, alpha=0.85),
        "inner": dict(colors=[EDGE_COLOUR], linewidths=0.3, alpha=0.4),
        "border": dict(colors=["0.15"], linewidths=0.9, alpha=0.9),
    }
    for (style, li), plist in by_style.items():
        if style in ("flagged", "offset"):
            continue
        if style == "inner" and dense_inner:
            notes.append("inner edges of the macro elements not drawn (too dense at this size)")
            continue
        if style == "edge" and dense_edges:
            notes.append("element boundaries not drawn (too dense at this size)")
            continue
        pix, mid = segments(np.concatenate(plist))
        vis = _visible(frame, zmin, mid, tol)
        kw = dict(styles.get(style, styles["edge"]))
        if style == "edge" and edge_len is not None and edge_len < 8:
            kw["linewidths"], kw["alpha"] = 0.3, 0.6
        for ax in (ax1, ax2):
            ax.add_collection(LineCollection(pix[vis], **kw))
    for (style, li), plist in by_style.items():
        if style != "offset":
            continue
        pix, mid = segments(np.concatenate(plist))
        ro, _layer = off_rasters[li]
        vis = _visible(frame, zmin, mid, tol) & _visible(frame, _neighbour_min(ro.depth), mid,
                                                         tol)
        col = OFFSET_COLOURS[li % len(OFFSET_COLOURS)]
        ax1.add_collection(LineCollection(pix[vis], colors=[col], linewidths=1.0, alpha=0.9))
    if ("flagged", -1) in by_style:
        pix, mid = segments(np.concatenate(by_style[("flagged", -1)]))
        vis = _visible(frame, zmin, mid, tol)
        for ax in (ax1, ax2):
            ax.add_collection(LineCollection(pix[vis], colors=["red"], linewidths=1.5))
            ax.add_collection(LineCollection(pix[~vis], colors=["red"], linewidths=0.8,
                                             linestyles="dashed", alpha=0.5))

    pts = scene.points
    step = 1
    if len(pts) > 4000:
        step = int(np.ceil(len(pts) / 4000))
        notes.append(f"every {step}th input point marked ({len(pts)} points)")
    if len(pts):
        p = pts[::step]
        vis = _visible(frame, zmin, p, tol)
        pix, _ = frame.pixels(p[vis])
        pix = pix / ss
        msize = 9 if len(p) < 500 else 4 if len(p) < 2000 else 2
        ax1.scatter(pix[:, 0], pix[:, 1], s=msize, c=[(1.0, 0.3, 0.3)], edgecolors="k",
                    linewidths=0.3, zorder=5)
        ax2.scatter(pix[:, 0], pix[:, 1], s=msize * 0.6, c="k", linewidths=0, zorder=5)

    handles = []
    if len(pts):
        handles.append(Line2D([], [], ls="", marker="o", mfc=(1.0, 0.3, 0.3), mec="k", mew=0.3,
                              ms=4, label="input points"))
    if ("edge", -1) in by_style and not dense_edges:
        handles.append(Line2D([], [], color=EDGE_COLOUR, lw=0.8, label="patch boundaries"))
    for name, col in off_legend:
        handles.append(Patch(fc=col, ec=col, alpha=0.5, label=f"{name} (translucent)"))
    if len(scene.flagged):
        handles.append(Line2D([], [], color="red", lw=1.5,
                              label=f"flagged elements ({len(scene.flagged)})"))
    if handles:
        ax1.legend(handles=handles, loc="lower left", fontsize=8, framealpha=0.85)
    fig.text(0.01, 0.975, scene.title, fontsize=11, va="top", ha="left", weight="bold")
    seconds = time.perf_counter() - t0
    foot = notes + [f"stripe-break score (image) {score:.2g} (about 1 = continuous stripes); "
                    f"rendered in {seconds:.1f} s"]
    fig.text(0.01, 0.01, "\n".join(foot[-6:]), fontsize=7.5, va="bottom", ha="left",
             color="0.25")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    seconds = time.perf_counter() - t0
    return Preview(buf.getvalue(), W, H, seconds, score, (cmin, cmax), notes, view)
