"""Scenes and measurements from the in-memory LN data (no OCP, no matplotlib).

Normals and curvatures are computed exactly from the Bézier derivatives of the quartic
sub-patches, in the parameters (u, v) = (s, t) of the trimmed faces: first and second
fundamental forms from x_u, x_v, x_uu, x_uv, x_vv.  The normal is x_u × x_v (it equals
the LN normal field on a correct surface, and shows any kink of a perturbed one).
"""

from __future__ import annotations

from functools import cache

import numpy as np

from ..bernstein import bernstein_1d, derivative_matrices, tri_basis
from .scene import Curves, Layer, Scene, View, merge_grid, phase_jump, stripe_phase, triangle_grid

FLAGGED_STATUS = 3  # FOLDED and worse (lnsurf_cad.ln.surface)

BASE_BUDGET = 300_000  # small triangles of the base surface
OFFSET_BUDGET = 120_000  # small triangles per offset
MIN_RES = 6  # intervals per sub-patch side on small models
MAX_RES = 32
STEP_DEGREES = 1.5  # normal turn per small triangle aimed at
MAX_POINTS = 4000  # input points marked (every k-th beyond this)


@cache
def _uv_derivative_coeffs(n: int = 4):
    """Matrices (N_{n-k}, N_n) giving the Bézier coefficients of x_u, x_v, x_uu, x_uv, x_vv
    of a degree-n triangular patch in (u, v) = (s, t), r = 1 - u - v."""
    _, D2_n, D3_n = derivative_matrices(n)
    _, D2_m, D3_m = derivative_matrices(n - 1)
    Du, Dv = D3_n, -D2_n  # x_3 = ∂s - ∂r = x_u ; x_2 = ∂r - ∂t = -x_v
    Du1, Dv1 = D3_m, -D2_m
    return Du, Dv, Du1 @ Du, Du1 @ Dv, Dv1 @ Dv


def _bases(rst: np.ndarray, n: int = 4):
    """Evaluation matrices (..., N_n) of x, x_u, x_v, x_uu, x_uv, x_vv at ``rst`` (..., 3)."""
    Du, Dv, Duu, Duv, Dvv = _uv_derivative_coeffs(n)
    B0, B1, B2 = tri_basis(n, rst), tri_basis(n - 1, rst), tri_basis(n - 2, rst)
    return B0, B1 @ Du, B1 @ Dv, B2 @ Duu, B2 @ Duv, B2 @ Dvv


def differential(patches: np.ndarray, rst: np.ndarray, degree: int = 4):
    """Points and derivatives of triangular Bézier patches.

    Args:
        patches: (P, N, 3) control points of degree ``degree`` (N = 15 for quartics).
        rst: (M, 3) shared barycentric parameters, or (P, M, 3) per patch.

    Returns:
        x, x_u, x_v, x_uu, x_uv, x_vv, each (P, M, 3), in (u, v) = (s, t).
    """
    rst = np.asarray(rst, dtype=float)
    out = []
    for B in _bases(rst, degree):
        if B.ndim == 2:
            out.append(np.einsum("mn,pnd->pmd", B, patches))
        else:
            out.append(np.einsum("pmn,pnd->pmd", B, patches))
    return tuple(out)


def curvature(xu, xv, xuu, xuv, xvv):
    """Unit normal x_u × x_v / |.|, Gaussian and mean curvature from the fundamental forms.

    K = (LN − M²)/(EG − F²), H = (EN − 2FM + GL) / (2(EG − F²)) with the second form
    taken against the unit normal (a sphere with outward normals has H = −1/R, as OCCT's
    GeomLProp_SLProps).
    """
    c = np.cross(xu, xv)
    cl = np.linalg.norm(c, axis=-1)
    n = c / np.maximum(cl, 1e-300)[..., None]
    E = np.sum(xu * xu, -1)
    F = np.sum(xu * xv, -1)
    G = np.sum(xv * xv, -1)
    L = np.sum(xuu * n, -1)
    M = np.sum(xuv * n, -1)
    N = np.sum(xvv * n, -1)
    det = E * G - F * F
    with np.errstate(divide="ignore", invalid="ignore"):
        K = (L * N - M * M) / det
        H = (E * N - 2 * F * M + G * L) / (2 * det)
    return n, K, H


def _resolution(n_patches: int, budget: int, n_max: int = MAX_RES) -> int:
    n = int(np.sqrt(budget / max(n_patches, 1)))
    return int(np.clip(n, 1, n_max))


def normal_spread(surface) -> float:
    """Largest angle (degrees) between the vertex normals of a sub-patch (95th percentile
    over the sub-patches): how much the normal turns across one sub-patch."""
    pn = surface.patch_normals / np.linalg.norm(surface.patch_normals, axis=-1, keepdims=True)
    c = np.stack([np.sum(pn[:, :, a] * pn[:, :, b], axis=-1) for a, b in ((0, 1), (1, 2), (2, 0))])
    ang = np.degrees(np.arccos(np.clip(c, -1.0, 1.0))).max(axis=0)
    return float(np.percentile(ang, 95)) if ang.size else 0.0


def _offset_items(offsets):
    """(distance, LNOffset) from LNOffset objects or the CLI's offset tuples."""
    out = []
    for item in offsets or ():
        off = item if hasattr(item, "evaluate") else item[1]
        out.append((float(off.distance), off))
    return out


def base_layer(surface, n: int) -> Layer:
    rst, tl = triangle_grid(n)
    P = surface.patches.reshape(-1, 15, 3)
    x, xu, xv, xuu, xuv, xvv = differential(P, rst)
    nrm, K, H = curvature(xu, xv, xuu, xuv, xvv)
    return Layer(
        name="base",
        points=x.reshape(-1, 3),
        normals=nrm.reshape(-1, 3),
        tris=merge_grid(x, tl),
        patch=np.repeat(np.arange(len(P)), len(tl)),
        gauss=K.reshape(-1),
        mean=H.reshape(-1),
    )


def offset_layer(off, n: int, name: str) -> Layer:
    """An exact offset sampled on its rational pieces (two per sub-patch); the normals are
    the base normals at the corresponding parameters (offsets share them)."""
    uvw, tl = triangle_grid(n)
    x = off.evaluate(uvw)  # (T, 3, 2, M, 3)
    rst = off.base_parameters(uvw)  # (T, 3, 2, M, 3)
    pn = off.family.surface.patch_normals  # (T, 3, 3, 3)
    N = np.einsum("tlqmk,tlkd->tlqmd", rst, pn)
    N = N / np.linalg.norm(N, axis=-1, keepdims=True)
    x = x.reshape(-1, len(uvw), 3)
    return Layer(
        name=name,
        points=x.reshape(-1, 3),
        normals=N.reshape(-1, 3),
        tris=merge_grid(x, tl),
        patch=np.repeat(np.arange(len(x)), len(tl)),
    )


def _curve_eval(poles: np.ndarray, m: int) -> np.ndarray:
    t = np.linspace(0.0, 1.0, m)
    return np.einsum("mi,eid->emd", bernstein_1d(poles.shape[-2] - 1, t), poles)


def _boundary_edges(surface):
    from ..mesh import edge_face_table

    ef = edge_face_table(surface.face_edges, len(surface.edges))
    return ef, np.nonzero(ef[:, 1] < 0)[0]


def patch_adjacency(surface) -> np.ndarray:
    """(K, 2) pairs of sub-patch ids (3·element + l) that share an edge."""
    T = surface.n_elements
    t = np.arange(T)
    pairs = ((0, 1), (1, 2), (2, 0))
    inner = np.concatenate([np.stack([3 * t + a, 3 * t + b], 1) for a, b in pairs])
    ef, _ = _boundary_edges(surface)
    e = np.nonzero(ef[:, 1] >= 0)[0]
    ids = []
    for c in range(2):
        tt = ef[e, c]
        k = np.argmax(surface.face_edges[tt] == e[:, None], axis=1)
        ids.append(3 * tt + k)
    outer = np.stack(ids, axis=1)
    return np.concatenate([inner, outer]).astype(np.int64)


def scene_from_surface(surface, mesh=None, offsets=(), title: str = "",
                       base_budget: int = BASE_BUDGET, offset_budget: int = OFFSET_BUDGET,
                       max_points: int = MAX_POINTS) -> Scene:
    """The preview scene of an LN surface, its input points and (optionally) offsets.

    Args:
        surface: :class:`~lnsurf_cad.ln.surface.LNSurface`.
        mesh: the input mesh (points marked); default: the surface's vertices.
        offsets: LNOffset objects or the CLI's ``(d, LNOffset, ...)`` tuples.
        base_budget, offset_budget: small triangles to sample (resolution per sub-patch
            is chosen to stay below; the image says so when it is coarse).
    """
    T = surface.n_elements
    # the normals are interpolated linearly inside each small triangle: keep the normal's
    # turn per small triangle near STEP_DEGREES (the stripes are sensitive to it), within
    # the triangle budget
    want = int(np.clip(np.ceil(normal_spread(surface) / STEP_DEGREES), MIN_RES, MAX_RES))
    n = min(want, _resolution(3 * T, base_budget, MAX_RES))
    notes = [f"{T} elements, {3 * T} sub-patches sampled on {n}x{n} grids, "
             "normals and curvature exact from the Bezier derivatives"]
    if n < min(want, 3):
        notes.append(f"subsampled: only {n} intervals per sub-patch side (large model)")
    base = base_layer(surface, n)
    layers = []
    items = _offset_items(offsets)
    n_off = _resolution(6 * T, offset_budget, n_max=max(2, min(n // 2, 12)))
    for d, off in items:
        layers.append(offset_layer(off, n_off, f"offset {d:+g}"))
    if items and n_off < 2:
        notes.append(f"offsets subsampled: {n_off} interval per piece side")

    m = 9 if T <= 2000 else 5
    curves = [Curves(_curve_eval(surface.edge_cubics, m), "edge")]
    u = np.linspace(0.0, 1.0, m)
    side = np.stack([0 * u, 1 - u, u], axis=-1)  # r = 0: s-corner -> centre
    xi = differential(surface.patches.reshape(-1, 15, 3), side)[0]
    curves.append(Curves(xi, "inner"))
    ef, border = _boundary_edges(surface)
    if len(border):
        curves.append(Curves(_curve_eval(surface.edge_cubics[border], m), "border"))
        tb = ef[border, 0]
        kb = np.argmax(surface.face_edges[tb] == border[:, None], axis=1)
        fwd = surface.face_edge_forward[tb, kb]
        for i, (_d, off) in enumerate(items):
            uvw = np.stack([1 - u, u, 0 * u], axis=-1)
            pts = off.evaluate(uvw)[tb, kb, 0]  # piece R, side w = 0 = outer mesh edge
            pts[~fwd] = pts[~fwd, ::-1]
            curves.append(Curves(pts, "offset", layer=i))
    flagged = np.nonzero(np.asarray(surface.status) >= FLAGGED_STATUS)[0]
    if len(flagged):
        fe = surface.face_edges[flagged].ravel()
        curves.append(Curves(_curve_eval(surface.edge_cubics[fe], m), "flagged"))
        notes.append(f"{len(flagged)} flagged element(s) (folded/undecided/failed) outlined in red")
    pts = np.asarray(mesh.vertices if mesh is not None else surface.vertices, dtype=float)
    return Scene(
        title=title,
        base=base,
        offsets=layers,
        curves=curves,
        points=pts,
        flagged=flagged,
        notes=notes,
        adjacent=patch_adjacency(surface),
        size=surface.bbox_diagonal(),
    )


# ------------------------------------------------------------------ edge measurements


def _angle(a, b):
    return 2 * np.arctan2(np.linalg.norm(a - b, axis=-1), np.linalg.norm(a + b, axis=-1))


def _derivative_normals(patches: np.ndarray, rst: np.ndarray) -> np.ndarray:
    """x_1 × x_2 / |.| of patches (P, 15, 3) at per-patch parameters (P, M, 3), computed
    with the very operations of lnsurf_cad.checks.measure_ln (same numbers)."""
    B3 = tri_basis(3, rst)
    D1, D2, _ = derivative_matrices(4)
    x1 = np.einsum("pmn,pnd->pmd", B3, np.einsum("ab,pbd->pad", D1, patches))
    x2 = np.einsum("pmn,pnd->pmd", B3, np.einsum("ab,pbd->pad", D2, patches))
    n = np.cross(x1, x2)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def edge_normals(surface, samples: int = 9):
    """Derivative normals on both sides of every shared edge at the same points (the
    samples of :func:`lnsurf_cad.checks.measure_ln`).

    Returns:
        list of (element_a, element_b, normals_a (K, m, 3), normals_b (K, m, 3)) for the
        shared mesh edges and for the inner edges of the macro elements.
    """
    u = (np.arange(samples) + 0.5) / samples
    P = surface.patches
    T = surface.n_elements
    out = []
    ef, _ = _boundary_edges(surface)
    e = np.nonzero(ef[:, 1] >= 0)[0]
    if len(e):
        sides = []
        for c in range(2):
            t = ef[e, c]
            k = np.argmax(surface.face_edges[t] == e[:, None], axis=1)
            fwd = surface.face_edge_forward[t, k]
            uu = np.where(fwd[:, None], u[None, :], 1 - u[None, :])
            rst = np.stack([1 - uu, uu, np.zeros_like(uu)], axis=-1)
            sides.append(_derivative_normals(P[t, k], rst))
        out.append((ef[e, 0], ef[e, 1], sides[0], sides[1]))
    t = np.arange(T)
    for l in range(3):
        a = np.broadcast_to(np.stack([0 * u, 1 - u, u], axis=-1), (T, len(u), 3))
        b = np.broadcast_to(np.stack([1 - u, 0 * u, u], axis=-1), (T, len(u), 3))
        out.append((t, t, _derivative_normals(P[:, l], a),
                    _derivative_normals(P[:, (l + 1) % 3], b)))
    return out


def element_g1_angles(surface, samples: int = 9) -> np.ndarray:
    """(T,) largest normal angle (rad) across the edges of each element (mesh edges to
    its neighbours and its own inner edges); its maximum is measure_ln's G1 angle."""
    worst = np.zeros(surface.n_elements)
    for ta, tb, na, nb in edge_normals(surface, samples):
        ang = _angle(na, nb).max(axis=1)
        np.maximum.at(worst, ta, ang)
        np.maximum.at(worst, tb, ang)
    return worst


def stripe_discontinuity(surface, view: View | None = None, stripes: int = 24,
                         mode: str = "reflection", samples: int = 9):
    """How far the zebra stripes jump across patch boundaries, from the normals on both
    sides at the same boundary points.

    Returns:
        (score, per_element): the largest jump in stripe widths (0 = continuous; 1 = a
        whole stripe, the worst possible), and (T,) the largest jump on each element's
        edges.
    """
    if view is None:
        view = View.auto(base_layer(surface, 2))
    worst = np.zeros(surface.n_elements)
    for ta, tb, na, nb in edge_normals(surface, samples):
        j = phase_jump(stripe_phase(na, view, stripes, mode),
                       stripe_phase(nb, view, stripes, mode)).max(axis=1)
        np.maximum.at(worst, ta, j)
        np.maximum.at(worst, tb, j)
    return float(worst.max()) if len(worst) else 0.0, worst
