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
        ring_start, ring_half: the half-edges from each vertex to its neighbours P_1..P_k
            in counter-clockwise order are ``ring_half[ring_start[v]:ring_start[v+1]]``
            (see :meth:`vertex_tangents`).
        vertex_residual: (V,) residual of the tangent system (4) after (5), relative to
            the mean edge length at the vertex (0 where (4) is consistent).
        vertex_S: (V,) S^k of Theorem 4.2 at interior even points (NaN elsewhere),
            relative to the mean edge length.
        inconsistent_vertices: vertices whose (4) is inconsistent (least-squares
            tangents used), with inconsistent_g1 the measured max G¹ angle (rad) on
            the edges of their facets.
        quad_residual, tri_residual: residual of (7) / (6), relative to the facet size.
        quad_orientation, tri_orientation: min cosine between the patch normal and the
            blend of its corner normals (sampled, boundary and corners included); <= 0 is
            a fold or cusp.
        split_quads, split_triangles: (Sq,), (St,) facets split into cubic pieces
            (:mod:`lnsurf_cad.linnor.split`); their ``quad_patches`` / ``tri_patches``
            entries are NaN.
        quad_pieces: (Sq, 4, 10, 3), tri_pieces: (St, 3, 10, 3): the cubic triangular
            nets of the pieces; piece s of a facet has the corners (P_s, P_{s+1}, C) as
            barycentric (r, s, t) = e_0, e_1, e_2, so its side 0 is the facet's side s
            and C is the facet's centre.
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
    ring_start: np.ndarray
    ring_half: np.ndarray
    vertex_residual: np.ndarray
    vertex_S: np.ndarray
    inconsistent_vertices: np.ndarray
    inconsistent_g1: np.ndarray
    quad_residual: np.ndarray
    tri_residual: np.ndarray
    quad_orientation: np.ndarray
    tri_orientation: np.ndarray
    split_quads: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    quad_pieces: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 10, 3)))
    split_triangles: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    tri_pieces: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 10, 3)))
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
    def n_split(self) -> int:
        """Number of facets split into cubic pieces."""
        return int(len(self.split_quads) + len(self.split_triangles))

    def split_mask(self) -> np.ndarray:
        """(Q + T,) bool: which elements (quads, then triangles) are split."""
        out = np.zeros(self.n_quads + self.n_triangles, dtype=bool)
        out[self.split_quads] = True
        out[self.n_quads + self.split_triangles] = True
        return out

    def piece_index(self) -> np.ndarray:
        """(Q + T,) row of each split element in ``quad_pieces`` (quads) or
        ``tri_pieces`` (triangles), -1 for plain facets."""
        out = np.full(self.n_quads + self.n_triangles, -1, dtype=np.int64)
        out[self.split_quads] = np.arange(len(self.split_quads))
        out[self.n_quads + self.split_triangles] = np.arange(len(self.split_triangles))
        return out

    @property
    def halfedges(self) -> np.ndarray:
        """(2E, 2) start and end vertex of every half-edge (rows of ``tangents``)."""
        out = np.empty((2 * len(self.edges), 2), dtype=np.int64)
        out[0::2] = self.edges
        out[1::2] = self.edges[:, ::-1]
        return out

    def vertex_tangents(self, v: int) -> tuple[np.ndarray, np.ndarray]:
        """Neighbours P_1..P_k of vertex v (counter-clockwise about its normal, from the
        boundary for boundary vertices) and the tangents u_i at v towards them (k, 3)."""
        h = self.ring_half[self.ring_start[v]:self.ring_start[v + 1]]
        return self.halfedges[h, 1], self.tangents[h]

    @property
    def is_closed(self) -> bool:
        return bool(np.all(self.edge_faces[:, 1] >= 0))

    def facet_volume(self) -> float:
        """Signed volume enclosed by the facets (quads split at a diagonal): positive when
        the facets, hence the patch normals, face outwards.  For closed surfaces pass
        ``outward=surface.facet_volume() > 0`` to :func:`lnsurf_cad.occ.make_solid`:
        the fan of a merged grid face's many-vertex loop is no reliable orientation test."""
        V = self.vertices
        tris = [self.triangles, self.quads[:, [0, 1, 2]], self.quads[:, [0, 2, 3]]]
        t = np.concatenate([x for x in tris if len(x)]) if (self.n_quads or self.n_triangles) \
            else np.zeros((0, 3), dtype=np.int64)
        a, b, c = V[t[:, 0]], V[t[:, 1]], V[t[:, 2]]
        return float(np.einsum("ij,ij->", a, np.cross(b, c))) / 6.0

    def bbox_diagonal(self) -> float:
        used = self.vertex_valence > 0
        v = self.vertices[used] if used.any() else self.vertices
        return float(np.linalg.norm(v.max(axis=0) - v.min(axis=0))) if len(v) else 0.0

    # ------------------------------------------------------------------ evaluation
    def evaluate_quads(self, uv) -> np.ndarray:
        """Points of every bicubic patch at parameters uv (M, 2): (Q, M, 3)."""
        return quad_eval(self.quad_patches, np.asarray(uv, dtype=float).reshape(-1, 2))

    def evaluate_triangles(self, rst) -> np.ndarray:
        """Points of every cubic triangle at barycentric parameters rst (M, 3): (T, M, 3)."""
        return tri_eval_pp(self.tri_patches, np.asarray(rst, dtype=float).reshape(-1, 3))

    def quad_normals(self, uv) -> np.ndarray:
        """Unit normals x_u × x_v of every bicubic patch at uv (M, 2): (Q, M, 3)."""
        return quad_points_normals(self.quad_patches, np.asarray(uv, float).reshape(-1, 2))[1]

    def triangle_normals(self, rst) -> np.ndarray:
        """Unit normals of every cubic triangle at rst (M, 3): (T, M, 3)."""
        return tri_points_normals(self.tri_patches, np.asarray(rst, float).reshape(-1, 3))[1]

    def to_shell_description(self, name: str = "base", merge_grids: bool | None = None):
        """Kernel-neutral :class:`~lnsurf_cad.faces.ShellDescription` (see
        :func:`lnsurf_cad.linnor.shell.linnor_shell_description`)."""
        from .shell import linnor_shell_description

        return linnor_shell_description(
            self, name=name, merge_grids=self.merge_grids if merge_grids is None else merge_grids
        )


# ---------------------------------------------------------------------- evaluators


def _unit(x):
    n = np.sqrt(np.einsum("...d,...d->...", x, x))[..., None]
    return x / np.where(n > 0, n, 1.0)


def quad_bases(uv):
    """Basis matrices (..., M, 16) of the value, d/du and d/dv of a bicubic patch at uv
    (..., M, 2), acting on its net reshaped to (16, 3) (index 4 a + b)."""
    u, v = uv[..., 0], uv[..., 1]
    Bu, Bv = bernstein_1d(3, u), bernstein_1d(3, v)
    Bu2, Bv2 = bernstein_1d(2, u), bernstein_1d(2, v)
    z = np.zeros(Bu2.shape[:-1] + (1,))
    dBu = 3.0 * (np.concatenate([z, Bu2], -1) - np.concatenate([Bu2, z], -1))
    dBv = 3.0 * (np.concatenate([z, Bv2], -1) - np.concatenate([Bv2, z], -1))
    shape = Bu.shape[:-1] + (16,)

    def outer(p, q):
        return (p[..., :, None] * q[..., None, :]).reshape(shape)

    return outer(Bu, Bv), outer(dBu, Bv), outer(Bu, dBv)


def tri_bases(rst):
    """Basis matrices (..., M, 10) of the value, d/du and d/dv ((r, s, t) = (1-u-v, u, v))
    of a cubic triangle at rst (..., M, 3)."""
    _, D2, D3 = derivative_matrices(3)
    B3 = tri_basis(3, rst)
    B2 = tri_basis(2, rst)
    return B3, B2 @ D3, -(B2 @ D2)


def _apply(W, nets):
    """W (M, K) shared or (n, M, K) per patch, nets (n, K, 3) -> (n, M, 3)."""
    if W.ndim == 2:  # one GEMM (M, K) @ (K, 3n) instead of n tiny ones
        n, K, _ = nets.shape
        out = W @ nets.transpose(1, 0, 2).reshape(K, 3 * n)
        return out.reshape(len(W), n, 3).transpose(1, 0, 2)
    return np.matmul(W, nets)


def quad_eval(nets, uv):
    """nets (n, 4, 4, 3), uv (M, 2) shared or (n, M, 2) -> (n, M, 3)."""
    return _apply(quad_bases(uv)[0], nets.reshape(len(nets), 16, 3))


def quad_derivatives(nets, uv):
    """Points, x_u, x_v of bicubic nets at uv (M, 2) shared or (n, M, 2) per patch."""
    n16 = nets.reshape(len(nets), 16, 3)
    return tuple(_apply(W, n16) for W in quad_bases(uv))


def quad_points_normals(nets, uv):
    x, xu, xv = quad_derivatives(nets, uv)
    return x, _unit(np.cross(xu, xv))


def tri_eval_pp(nets, rst):
    """nets (n, 10, 3), rst (M, 3) shared or (n, M, 3) -> (n, M, 3)."""
    return _apply(tri_basis(3, rst), nets)


def tri_derivatives(nets, rst):
    """Points, x_u, x_v ((r, s, t) = (1-u-v, u, v)) of cubic triangles at rst (M, 3)
    shared or (n, M, 3) per patch."""
    return tuple(_apply(W, nets) for W in tri_bases(rst))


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
