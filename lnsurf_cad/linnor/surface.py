"""The LINNOR surface as plain data (numpy arrays), and its evaluation."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..bernstein import bernstein_1d, derivative_matrices, tri_basis
from .topology import Grid

#: uv of the corners of a bicubic patch (corner i of the quad)
QUAD_CORNER_UV = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
#: (r, s, t) of the corners of a cubic triangle
TRI_CORNER_RST = np.eye(3)


@dataclass(frozen=True)
class LinnorSurface:
    """A LINNOR surface: one bicubic patch per quad, one cubic triangle per triangle.

    Attributes:
        vertices, normals: (V, 3) data points (interpolated) and unit normals (matched).
        quads: (Q, 4) quad facets, counter-clockwise seen from the normals; corner i of
            quad q sits at ``QUAD_CORNER_UV[i]`` of its patch.
        triangles: (T, 3) triangle facets (those not from quads), counter-clockwise;
            corner i at barycentric e_i, (r, s, t) = (1 - u - v, u, v).
        quad_patches: (Q, 4, 4, 3) bicubic Bézier nets, ``[q, a, b]`` the coefficient of
            B_a(u) B_b(v).
        tri_patches: (T, 10, 3) cubic triangular nets in ``bernstein.tri_indices(3)``
            order.
        edges: (E, 2) mesh edges (sorted vertex pairs; quad diagonals are not edges).
        edge_cubics: (E, 4, 3) the cubic boundary curve of each edge, from
            ``edges[e, 0]`` to ``edges[e, 1]``.
        edge_weights: (E,) weight ω of the boundary normal n ~ (N_a, ω N_b) along each
            edge (a, b) (= shape(a, b) with curvature weights, else 1).
        quad_edges, quad_forward: (Q, 4) edge of side s (corner s -> s+1) and whether it
            runs along the edge's direction; tri_edges, tri_forward: (T, 3) the same.
        edge_faces, edge_sides: (E, 2) facets on each edge as element ids (quads
            0..Q-1, triangles Q..Q+T-1; -1 on the boundary) and their side index.
        tangents: (2E, 3) tangent u_ij of every half-edge (h = 2e: edges[e,0] ->
            edges[e,1], h = 2e+1 the reverse): the boundary cubic is
            (P_i, P_i + u_ij, P_j + u_ji, P_j).
        vertex_valence: (V,) number of neighbours; vertex_boundary: (V,) on the boundary.
        vertex_residual: (V,) residual of the tangent system (4) after (5), relative to
            the mean edge length at the vertex (0 where (4) is consistent).
        vertex_S: (V,) S^k of Theorem 4.2 at interior even points (NaN elsewhere),
            relative to the mean edge length.
        inconsistent_vertices: vertices whose (4) is inconsistent (least-squares
            tangents used), with inconsistent_g1 the measured max G¹ angle (rad) on
            the edges of their facets.
        quad_residual, tri_residual: residual of (7) / (6), relative to the facet size.
        grids: structured regions merged into single B-spline faces on output.
        curvature_weights: whether ω = shape(i, j) (Sec. 5) was used.
        merge_grids: default of :meth:`to_shell_description`.
        notes: messages for the user summary (assumptions, inconsistencies, defects).
    """

    vertices: np.ndarray
    normals: np.ndarray
    quads: np.ndarray
    triangles: np.ndarray
    quad_patches: np.ndarray
    tri_patches: np.ndarray
    edges: np.ndarray
    edge_cubics: np.ndarray
    edge_weights: np.ndarray
    quad_edges: np.ndarray
    quad_forward: np.ndarray
    tri_edges: np.ndarray
    tri_forward: np.ndarray
    edge_faces: np.ndarray
    edge_sides: np.ndarray
    tangents: np.ndarray
    vertex_valence: np.ndarray
    vertex_boundary: np.ndarray
    vertex_residual: np.ndarray
    vertex_S: np.ndarray
    inconsistent_vertices: np.ndarray
    inconsistent_g1: np.ndarray
    quad_residual: np.ndarray
    tri_residual: np.ndarray
    grids: tuple[Grid, ...] = field(default=())
    curvature_weights: bool = True
    merge_grids: bool = True
    notes: tuple[str, ...] = field(default=())

    # ------------------------------------------------------------------ sizes
    @property
    def n_quads(self) -> int:
        return int(len(self.quads))

    @property
    def n_triangles(self) -> int:
        return int(len(self.triangles))

    @property
    def halfedges(self) -> np.ndarray:
        """(2E, 2) start and end vertex of every half-edge (rows of ``tangents``)."""
        out = np.empty((2 * len(self.edges), 2), dtype=np.int64)
        out[0::2] = self.edges
        out[1::2] = self.edges[:, ::-1]
        return out

    @property
    def is_closed(self) -> bool:
        return bool(np.all(self.edge_faces[:, 1] >= 0))

    def bbox_diagonal(self) -> float:
        used = self.vertex_valence > 0
        v = self.vertices[used] if used.any() else self.vertices
        return float(np.linalg.norm(v.max(axis=0) - v.min(axis=0))) if len(v) else 0.0

    # ------------------------------------------------------------------ evaluation
    def evaluate_quads(self, uv) -> np.ndarray:
        """Points of every bicubic patch at parameters uv (M, 2): (Q, M, 3)."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        return quad_eval(self.quad_patches, np.broadcast_to(uv, (self.n_quads,) + uv.shape))

    def evaluate_triangles(self, rst) -> np.ndarray:
        """Points of every cubic triangle at barycentric parameters rst (M, 3): (T, M, 3)."""
        rst = np.asarray(rst, dtype=float).reshape(-1, 3)
        return tri_eval_pp(self.tri_patches, np.broadcast_to(rst, (self.n_triangles,) + rst.shape))

    def quad_normals(self, uv) -> np.ndarray:
        """Unit normals x_u × x_v of every bicubic patch at uv (M, 2): (Q, M, 3)."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        _, n = quad_points_normals(self.quad_patches,
                                   np.broadcast_to(uv, (self.n_quads,) + uv.shape))
        return n

    def triangle_normals(self, rst) -> np.ndarray:
        """Unit normals of every cubic triangle at rst (M, 3): (T, M, 3)."""
        rst = np.asarray(rst, dtype=float).reshape(-1, 3)
        _, n = tri_points_normals(self.tri_patches,
                                  np.broadcast_to(rst, (self.n_triangles,) + rst.shape))
        return n

    def to_shell_description(self, name: str = "base", merge_grids: bool | None = None):
        """Kernel-neutral :class:`~lnsurf_cad.faces.ShellDescription` (see
        :func:`lnsurf_cad.linnor.shell.linnor_shell_description`)."""
        from .shell import linnor_shell_description

        return linnor_shell_description(
            self, name=name, merge_grids=self.merge_grids if merge_grids is None else merge_grids
        )


# ---------------------------------------------------------------------- evaluators


def _unit(x):
    n = np.linalg.norm(x, axis=-1, keepdims=True)
    return x / np.where(n > 0, n, 1.0)


def quad_eval(nets, uv):
    """nets (n, 4, 4, 3), uv (n, M, 2) -> (n, M, 3)."""
    Bu = bernstein_1d(3, uv[..., 0])
    Bv = bernstein_1d(3, uv[..., 1])
    return np.einsum("nma,nmb,nabd->nmd", Bu, Bv, nets)


def quad_derivatives(nets, uv):
    """Points, x_u, x_v of bicubic nets at per-patch parameters (n, M, 2)."""
    u, v = uv[..., 0], uv[..., 1]
    Bu, Bv = bernstein_1d(3, u), bernstein_1d(3, v)
    Bu2, Bv2 = bernstein_1d(2, u), bernstein_1d(2, v)
    du = 3.0 * (nets[:, 1:] - nets[:, :-1])
    dv = 3.0 * (nets[:, :, 1:] - nets[:, :, :-1])
    x = np.einsum("nma,nmb,nabd->nmd", Bu, Bv, nets)
    xu = np.einsum("nma,nmb,nabd->nmd", Bu2, Bv, du)
    xv = np.einsum("nma,nmb,nabd->nmd", Bu, Bv2, dv)
    return x, xu, xv


def quad_points_normals(nets, uv):
    x, xu, xv = quad_derivatives(nets, uv)
    return x, _unit(np.cross(xu, xv))


def tri_eval_pp(nets, rst):
    """nets (n, 10, 3), rst (n, M, 3) -> (n, M, 3)."""
    return np.einsum("nmk,nkd->nmd", tri_basis(3, rst), nets)


def tri_derivatives(nets, rst):
    """Points, x_u, x_v ((r, s, t) = (1-u-v, u, v)) of cubic triangles at (n, M, 3)."""
    D1, D2, D3 = derivative_matrices(3)
    B3 = tri_basis(3, rst)
    B2 = tri_basis(2, rst)
    x = np.einsum("nmk,nkd->nmd", B3, nets)
    xu = np.einsum("nmk,kl,nld->nmd", B2, D3, nets)  # d/ds - d/dr
    xv = -np.einsum("nmk,kl,nld->nmd", B2, D2, nets)  # d/dt - d/dr
    return x, xu, xv


def tri_points_normals(nets, rst):
    x, xu, xv = tri_derivatives(nets, rst)
    return x, _unit(np.cross(xu, xv))


def side_parameters(side: np.ndarray, t: np.ndarray, quad: bool) -> np.ndarray:
    """Patch parameters along side s (from corner s to s+1) at side parameters t.

    Args:
        side: (n,) side index; t: (n, M) parameters in [0, 1].

    Returns:
        (n, M, 2) uv for quads, (n, M, 3) rst for triangles.
    """
    s = side[:, None]
    if quad:
        u = np.select([s == 0, s == 1, s == 2], [t, np.ones_like(t), 1 - t], np.zeros_like(t))
        v = np.select([s == 0, s == 1, s == 2], [np.zeros_like(t), t, np.ones_like(t)], 1 - t)
        return np.stack([u, v], axis=-1)
    r = np.select([s == 0, s == 1], [1 - t, np.zeros_like(t)], t)
    ss = np.select([s == 0, s == 1], [t, 1 - t], np.zeros_like(t))
    tt = np.select([s == 0, s == 1], [np.zeros_like(t), t], 1 - t)
    return np.stack([r, ss, tt], axis=-1)
