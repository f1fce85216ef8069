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
from .raster import rasterize
from .scene import Scene, View, stripe_phase, stripe_singular

OFFSET_COLOURS = [(0.95, 0.45, 0.10), (0.15, 0.55, 0.95), (0.25, 0.75, 0.30),
                  (0.75, 0.30, 0.80), (0.85, 0.75, 0.10), (0.10, 0.75, 0.75)]
EDGE_COLOUR = (0.05, 0.55, 0.95)
POINT_COLOUR = (1.0, 0.3, 0.3)
MAX_MARKERS = 1500
MARKER_CELL = 9  # at most one input-point marker per cell of this many pixels
CURVATURE_KINDS = ("gauss", "mean")


@dataclass
class Preview:
    """A rendered preview.

    Attributes:
        png: the image file contents.
        width, height: image size in pixels.
        seconds: time to render (rasterising and composing).
        stripe_break: image-based stripe-break score: how far the zebra stripes jump at
            the patch boundaries in the image, in stripe widths (median per boundary, the
            largest over the boundaries; see :func:`_stripe_break`): near 0 where they run
            on continuously, a sizeable fraction of a stripe where they break.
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
        from ._files import write_bytes

        write_bytes(path, self.png)


def _import_matplotlib():
    try:
        # the Agg canvas directly: no pyplot, no global backend switch, no display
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


def _thin(pix: np.ndarray, cell: float) -> np.ndarray:
    """The first of the points (n, 2) in every cell × cell pixel square."""
    if not len(pix):
        return pix
    key = np.floor(pix / cell).astype(np.int64)
    _, first = np.unique(key[:, 0] * 1_000_003 + key[:, 1], return_index=True)
    return pix[np.sort(first)]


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


def _wrap(d):
    return np.mod(d + 1.0, 2.0) - 1.0


def _stripe_break(phase: np.ndarray, patch: np.ndarray, covered: np.ndarray,
                  adjacent: np.ndarray | None, n_patch: int) -> float:
    """Image-based stripe-break score (see :class:`Preview`).

    For every pair of neighbouring pixels (rows and columns) that straddles a boundary
    between two adjacent patches, with two more pixels of the same patches beyond them,
    the phase step across the boundary is compared with the linear prediction from the
    steps beside it: residual = |Δ₁₂ − (Δ₀₁ + Δ₂₃)/2| in stripe widths (phase differences
    taken modulo the pattern period).  Where the stripes run on, the residual is a few
    thousandths; a kink shifts them by a fraction of a stripe.  The score is the median
    residual of each boundary (at least 4 pixel pairs), the largest over the boundaries.
    Pairs where the stripes are too dense to resolve (> 1/4 stripe per pixel) are skipped,
    and so are the pixels near the zebra mapping's own poles (``covered`` excludes them).
    """
    if adjacent is not None and len(adjacent):
        a = np.minimum(adjacent[:, 0], adjacent[:, 1]).astype(np.int64)
        b = np.maximum(adjacent[:, 0], adjacent[:, 1]).astype(np.int64)
        adj_keys = np.unique(a * n_patch + b)
    else:
        adj_keys = None
    res, keys = [], []
    for axis in (0, 1):
        ph = np.moveaxis(phase, axis, -1)
        pa = np.moveaxis(patch, axis, -1)
        cv = np.moveaxis(covered, axis, -1)
        L = ph.shape[-1]
        if L < 4:
            continue
        c0, c1, c2, c3 = (cv[..., k:L - 3 + k] for k in range(4))
        p0, p1, p2, p3 = (pa[..., k:L - 3 + k] for k in range(4))
        ok = c0 & c1 & c2 & c3 & (p1 != p2) & (p0 == p1) & (p2 == p3)
        if not ok.any():
            continue
        f0, f1, f2, f3 = (ph[..., k:L - 3 + k][ok] for k in range(4))
        d01, d12, d23 = _wrap(f1 - f0), _wrap(f2 - f1), _wrap(f3 - f2)
        r = np.abs(_wrap(d12 - 0.5 * (d01 + d23)))
        fine = (np.abs(d01) < 0.25) & (np.abs(d23) < 0.25)
        lo = np.minimum(p1[ok], p2[ok]).astype(np.int64)
        hi = np.maximum(p1[ok], p2[ok]).astype(np.int64)
        key = lo * n_patch + hi
        m = fine if adj_keys is None else fine & np.isin(key, adj_keys)
        res.append(r[m])
        keys.append(key[m])
    if not res or not sum(len(r) for r in res):
        return float("nan")
    r = np.concatenate(res)
    k = np.concatenate(keys)
    order = np.lexsort((r, k))
    k, r = k[order], r[order]
    _, start, cnt = np.unique(k, return_index=True, return_counts=True)
    big = cnt >= 4
    if not big.any():
        return float("nan")
    med = r[start[big] + (cnt[big] - 1) // 2]  # lower median of each boundary
    return float(med.max())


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


def _polylines(fr: _Frame, zmin: np.ndarray, curves: np.ndarray, tol: float, ss: int,
               hidden: bool = False) -> np.ndarray:
    """One (K, 2) array of panel pixel coordinates for many curves (S, m, 3), NaN rows
    separating the curves and cutting out the points that are hidden (or, with
    ``hidden``, those that are visible): one matplotlib path for all of them."""
    S, m = curves.shape[:2]
    pts = curves.reshape(-1, 3)
    vis = _visible(fr, zmin, pts, tol)
    pix, _ = fr.pixels(pts)
    pix = pix / ss
    keep = ~vis if hidden else vis
    pix[~keep] = np.nan
    out = np.full((S, m + 1, 2), np.nan)
    out[:, :m] = pix.reshape(S, m, 2)
    return out.reshape(-1, 2)


def _shaded_zebra(phase, front, lam):
    """RGB of zebra pixels: white/black stripes, light ones shaded; blue on the back side."""
    light = (np.floor(phase) % 2) == 0
    grey = np.where(light, 0.80 + 0.18 * lam, 0.07)
    rgb = np.repeat(grey[:, None], 3, axis=1)
    back = ~front
    if back.any():
        rgb[back] = np.where(light[back, None], [0.62, 0.70, 0.92], [0.05, 0.08, 0.30])
    return rgb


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
    if int(stripes) < 1:
        raise InputError(f"stripes must be a positive integer, got {stripes}")
    Figure, FigureCanvasAgg = _import_matplotlib()
    import matplotlib
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    t0 = time.perf_counter()
    base = scene.base
    view = view or View.auto(base)
    ss = max(int(supersample), 1)
    W, H = int(width), int(height)
    pw, ph = int(W * 0.445), int(H * 0.80)
    rw, rh = pw * ss, ph * ss
    notes = list(scene.notes)
    light_dir = view.light()

    def finite(p):
        return p[np.all(np.isfinite(p), axis=1)]

    # ---- zebra panel: base + translucent offsets, framed on all of them (on the focus:
    # the converted faces of a converted part)
    focus = None if scene.focus is None or not len(scene.focus) else finite(scene.focus)
    frame = _Frame(view, focus if focus is not None else finite(
        np.concatenate([base.points] + [o.points for o in scene.offsets])), rw, rh)
    xy, z = frame.pixels(base.points)
    rb = rasterize(xy, z, base.tris, rw, rh)
    ib = rb.index
    n = rb.sample(base.normals, base.tris)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    ph_b = stripe_phase(n, view, stripes, zebra)
    lam = np.abs(n @ light_dir)
    front = (n @ view.eye) >= 0
    zimg = np.ones((rh * rw, 3))
    zimg[ib] = _shaded_zebra(ph_b, front, lam)
    grey = np.zeros(len(ib), dtype=bool)
    if scene.context is not None and len(scene.context):
        # kept faces: context only, plain grey (no stripes, not scored)
        grey = np.isin(base.patch[rb.tri.reshape(-1)[ib]], scene.context)
        zimg[ib[grey]] = (0.72 + 0.22 * lam[grey])[:, None] * np.array([0.86, 0.86, 0.84])
    if (~front).sum() > 0.01 * max(len(ib), 1):
        notes.append("blue-tinted stripes: back side of the surface (normals facing away)")
    off_legend, off_rasters = [], []
    zb_flat = rb.depth.reshape(-1)
    for i, layer in enumerate(scene.offsets):
        col = np.array(OFFSET_COLOURS[i % len(OFFSET_COLOURS)])
        oxy, oz = frame.pixels(layer.points)
        ro = rasterize(oxy, oz, layer.tris, rw, rh)
        off_rasters.append(ro)
        io_ = ro.index
        on = ro.sample(layer.normals, layer.tris)
        on /= np.maximum(np.linalg.norm(on, axis=1, keepdims=True), 1e-300)
        shade = (0.55 + 0.45 * np.abs(on @ light_dir))[:, None] * col
        # tinted only where no base is drawn: over the base the stripes stay clean (a
        # translucent layer in front or behind greys them out); the offset's outline
        # (solid where visible, dashed where hidden) shows where it lies there
        alpha = np.where(np.isfinite(zb_flat[io_]), 0.0, 0.30)[:, None]
        zimg[io_] = zimg[io_] * (1 - alpha) + shade * alpha
        off_legend.append((layer.name, tuple(col)))

    phase_img = np.zeros(rh * rw)
    phase_img[ib] = ph_b
    patch_img = np.full(rh * rw, -1, dtype=np.int64)
    patch_img[ib] = base.patch[rb.tri.reshape(-1)[ib]]
    npatch = int(base.patch.max()) + 1 if len(base.patch) else 1
    scored = np.zeros(rh * rw, dtype=bool)
    scored[ib] = ~stripe_singular(n, view, zebra) & ~grey
    score = _stripe_break(phase_img.reshape(rh, rw), patch_img.reshape(rh, rw),
                          scored.reshape(rh, rw), scene.adjacent, npatch)

    # ---- curvature panel: the base alone, framed on itself
    if scene.offsets:
        cframe = _Frame(view, focus if focus is not None else finite(base.points), rw, rh)
        cxy, cz = cframe.pixels(base.points)
        rc = rasterize(cxy, cz, base.tris, rw, rh)
        cn = rc.sample(base.normals, base.tris)
        clam = np.abs(cn @ light_dir) / np.maximum(np.linalg.norm(cn, axis=1), 1e-300)
    else:
        cframe, rc, clam = frame, rb, lam
    vals = base.gauss if curvature == "gauss" else base.mean
    if vals is None:
        vals = np.zeros(len(base.points))
        notes.append("no curvature data")
    vals = np.where(np.isfinite(vals), vals, np.nan)
    cmin, cmax, cmap_name = _curvature_norm(vals, curvature)
    cmap = matplotlib.colormaps[cmap_name]
    cv = rc.sample(np.nan_to_num(vals), base.tris)
    tval = np.clip((cv - cmin) / (cmax - cmin), 0, 1)
    cimg = np.ones((rh * rw, 3))
    cimg[rc.index] = cmap(tval)[:, :3] * (0.62 + 0.38 * clam)[:, None]

    zimg = _downsample(zimg.reshape(rh, rw, 3), ss)
    cimg = _downsample(cimg.reshape(rh, rw, 3), ss)

    # ---- matplotlib composition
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
    ax2.set_title(ckind.split("  ")[0] + (" (exact, per patch)" if base.gauss is not None
                                          else ""), fontsize=10)
    fin = vals[np.isfinite(vals)]
    lo_v, hi_v = (fin.min(), fin.max()) if len(fin) else (0.0, 0.0)
    extend = ("both" if lo_v < cmin and hi_v > cmax else "min" if lo_v < cmin
              else "max" if hi_v > cmax else "neither")
    cb = fig.colorbar(ScalarMappable(norm=Normalize(cmin, cmax), cmap=cmap), cax=cax,
                      extend=extend)
    cb.set_label(ckind + ("   (1st-99th percentile)" if extend != "neither" else ""),
                 fontsize=9)
    cb.ax.tick_params(labelsize=8)

    panels = [(ax1, frame, _neighbour_min(rb.depth)), (ax2, cframe, _neighbour_min(rc.depth))]

    def tol(fr):  # depth tolerance of the visibility test, model units
        return 0.006 * max(scene.size, 1e-300) + 3.0 / fr.scale

    by_style: dict[tuple, list] = {}
    for c in scene.curves:
        by_style.setdefault((c.style, c.layer), []).append(c.points)
    dense_inner = dense_edges = False
    edge_len = None
    if ("edge", -1) in by_style:
        e = np.concatenate(by_style[("edge", -1)])
        pe, _ = frame.pixels(e[:, [0, -1]])
        edge_len = float(np.median(np.linalg.norm(pe[:, 1] - pe[:, 0], axis=-1))) / ss
        dense_inner = edge_len < 9
        dense_edges = edge_len < 3.5
    styles = {
        "edge": dict(color=EDGE_COLOUR, lw=0.45, alpha=0.85),
        "inner": dict(color=EDGE_COLOUR, lw=0.3, alpha=0.4),
        "border": dict(color="0.15", lw=0.9, alpha=0.9),
    }
    if edge_len is not None and edge_len < 8:
        styles["edge"].update(lw=0.3, alpha=0.6)
    for style in ("inner", "edge", "border"):
        plist = by_style.get((style, -1))
        if not plist:
            continue
        if style == "inner" and dense_inner:
            notes.append("inner edges of the macro elements not drawn (too dense at this size)")
            continue
        if style == "edge" and dense_edges:
            notes.append("patch boundaries not drawn (too dense at this size)")
            continue
        curves = np.concatenate(plist)
        for ax, fr, zm in panels:
            pl = _polylines(fr, zm, curves, tol(fr), ss)
            ax.plot(pl[:, 0], pl[:, 1], solid_capstyle="butt", **styles[style])
    zmin = panels[0][2]
    for (style, li), plist in by_style.items():
        if style != "offset":
            continue
        curves = np.concatenate(plist)
        col = OFFSET_COLOURS[li % len(OFFSET_COLOURS)]
        zo = np.maximum(zmin, _neighbour_min(off_rasters[li].depth))
        vis = _polylines(frame, zo, curves, tol(frame), ss)
        hid = _polylines(frame, zo, curves, tol(frame), ss, hidden=True)
        ax1.plot(vis[:, 0], vis[:, 1], color=col, lw=1.0, alpha=0.9)
        ax1.plot(hid[:, 0], hid[:, 1], color=col, lw=0.9, alpha=0.8, ls=(0, (3, 2)))
    if ("flagged", -1) in by_style:
        curves = np.concatenate(by_style[("flagged", -1)])
        for ax, fr, zm in panels:
            vis = _polylines(fr, zm, curves, tol(fr), ss)
            hid = _polylines(fr, zm, curves, tol(fr), ss, hidden=True)
            ax.plot(vis[:, 0], vis[:, 1], color="red", lw=1.5, zorder=6)
            ax.plot(hid[:, 0], hid[:, 1], color="red", lw=0.8, ls="--", alpha=0.5, zorder=6)

    pts = scene.points
    step = 1
    if len(pts) > MAX_MARKERS:
        step = int(np.ceil(len(pts) / MAX_MARKERS))
    if len(pts):
        p = pts[::step]
        msize = 9 if len(p) < 400 else 4
        shown = []
        for (ax, fr, zm), kw in zip(panels, (
                dict(s=msize, c=[POINT_COLOUR], edgecolors="k", linewidths=0.3),
                dict(s=msize * 0.6, c="k", linewidths=0)), strict=True):
            vis = _visible(fr, zm, p, tol(fr))
            pix, _ = fr.pixels(p[vis])
            pix = _thin(pix / ss, MARKER_CELL)
            shown.append((len(pix), int(vis.sum())))
            ax.scatter(pix[:, 0], pix[:, 1], zorder=5, **kw)
        if step > 1 or shown[0][0] < shown[0][1]:
            notes.append(f"{shown[0][0]} of the {len(pts)} input points marked (at most one per "
                         f"{MARKER_CELL} pixels, so that the surface stays visible)")

    handles = []
    if len(pts):
        handles.append(Line2D([], [], ls="", marker="o", mfc=POINT_COLOUR, mec="k", mew=0.3,
                              ms=4, label="input points"))
    if ("edge", -1) in by_style and not dense_edges:
        handles.append(Line2D([], [], color=EDGE_COLOUR, lw=0.8, label="patch boundaries"))
    for name, col in off_legend:
        handles.append(Patch(fc=col, ec=col, alpha=0.5,
                             label=f"{name} (tinted off the base; edge dashed where hidden)"))
    if len(scene.flagged):
        handles.append(Line2D([], [], color="red", lw=1.5,
                              label=f"flagged elements ({len(scene.flagged)})"))
    if handles:  # above the panels, off the geometry
        fig.legend(handles=handles, loc="upper right", bbox_to_anchor=(0.995, 0.962),
                   ncol=len(handles), fontsize=7.5, frameon=False, borderaxespad=0.0,
                   handlelength=1.5, columnspacing=1.2)
    fig.text(0.01, 0.975, scene.title, fontsize=11, va="top", ha="left", weight="bold")
    seconds = time.perf_counter() - t0
    foot = notes + [f"stripe break measured in the image: {score:.3f} stripe widths at the "
                    f"worst patch boundary (0 = continuous); rendered in {seconds:.1f} s"]
    fig.text(0.01, 0.01, "\n".join(foot[-6:]), fontsize=7.5, va="bottom", ha="left",
             color="0.25")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    seconds = time.perf_counter() - t0
    return Preview(buf.getvalue(), W, H, seconds, score, (cmin, cmax), notes, view)
