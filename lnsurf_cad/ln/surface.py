"""The LN spline surface as plain data, and its evaluation."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..bernstein import derivative_matrices, tri_eval

# Element status codes
REGULAR = 0  # certified regular with the paper's defaults
REPAIRED_CENTRE = 1  # regular after tilting the centre normal inside its affine plane
REPAIRED_LENGTHS = 2  # regular after rescaling vertex normals
FOLDED = 3  # a sub-patch folds (J < 0 somewhere), not repaired
UNDECIDED = 4  # certificate inconclusive after subdivision
FAILED = 5  # the linear system had no consistent solution (degenerate data)
FALLBACK = 6  # certified regular G¹ fallback element (not LN: approximate offset)
PLANAR_REGION = 7  # inside a planar region, written as one trimmed plane face (exact)

#: statuses of certified regular elements (LN or fallback) and of planar regions
GOOD_STATUS = (REGULAR, REPAIRED_CENTRE, REPAIRED_LENGTHS, FALLBACK, PLANAR_REGION)
#: statuses of elements that are not certified regular
BAD_STATUS = (FOLDED, UNDECIDED, FAILED)

STATUS_NAMES = {
    REGULAR: "regular",
    REPAIRED_CENTRE: "repaired (centre normal)",
    REPAIRED_LENGTHS: "repaired (normal lengths)",
    FOLDED: "folded",
    UNDECIDED: "undecided",
    FAILED: "failed",
    FALLBACK: "fallback (G1, not LN)",
    PLANAR_REGION: "in a planar region (one trimmed plane face)",
}


def flagged_face_names(surface) -> dict[int, str]:
    """Face names marking the elements that are not certified regular (written with
    --allow-folds): ``FOLDED element 12 (face line 521)``, so that a CAM user finds them in
    the STEP file; {} when every element is regular."""
    status = np.asarray(surface.status)
    bad = np.nonzero(np.isin(status, BAD_STATUS))[0]
    if len(bad) == 0:
        return {}
    lines = (getattr(surface, "info", None) or {}).get("face_lines")
    out = {}
    for t in bad.tolist():
        ln = int(lines[t]) if lines is not None and t < len(lines) else 0
        where = f" (face line {ln})" if ln > 0 else ""
        out[t] = f"{STATUS_NAMES[int(status[t])].upper()} element {t}{where}"
    return out


@dataclass(frozen=True)
class LNSurface:
    """An LN spline surface: quartic Clough–Tocher macro elements over a triangle mesh.

    Attributes:
        vertices: (V, 3) mesh vertices (interpolated exactly).
        normals: (V, 3) unit normals at the vertices (matched exactly; at a crease vertex
            one of its normals -- ``corner_normals`` has each side's).
        faces: (T, 3) triangles, counter-clockwise seen from the normals' side.
        normal_scale: (T, 3) length of each corner's normal in the construction (1 = the
            paper's unit normals; other values only change the edge cubics).
        centre_alpha: (T, 3) affine weights of each element's centre normal
            c = Σ α_i m_i (1/3 each is the paper's mean (19)).
        edges: (E, 2) mesh edges (sorted vertex pairs).
        face_edges: (T, 3) edge opposite each corner; face_edge_forward: (T, 3) whether
            sub-patch k's outer boundary (from corner k+1 to corner k+2) runs along it.
        edge_cubics: (E, 4, 3) cubic boundary curve of each edge (26)–(27), from
            ``edges[e, 0]`` to ``edges[e, 1]``.
        patches: (T, 3, 15, 3) control points of the quartic sub-patches (index order
            of :func:`lnsurf_cad.bernstein.tri_indices`); sub-patch l has corners
            (v[(l+1)%3], v[(l+2)%3], centre).
        patch_normals: (T, 3, 3, 3) the vertex normals n1, n2, n3 of the linear normal
            field (7) of every sub-patch.
        status: (T,) element status (REGULAR, REPAIRED_*, FALLBACK, FOLDED, ...).
        ln_residual: (T,) max residual of the LN conditions (9) (relative).
        jacobian_min: (T, 3) smallest value of J = (x_1 × x_2)·N found, relative.
        notes: messages for the user summary.
        corner_normals: (T, 3, 3) unit normal at each element corner (each side of a
            crease its own); None means ``normals[faces]``.
        exact: (T,) bool, the element is an LN element (linear normal field: exactly
            rational offsets); False for fallback elements (G¹ Clough–Tocher elements
            whose ``patch_normals`` are only the reference field of their certificate).
        edge_kind: (E,) kind of each edge curve (:mod:`lnsurf_cad.ln.edges`: LN,
            HERMITE, CREASE), or None (all LN).
        info: counts of the build for summaries (``input_vertices``: the vertices of the
            input come first, inserted ones after; ``inserted_vertices``,
            ``flipped_edges``, repairs).
        region: (T,) planar region of every element (-1: none); regions: the
            :class:`~lnsurf_cad.ln.planar.PlanarRegion` s, each written as one plane face.
    """

    vertices: np.ndarray
    normals: np.ndarray
    faces: np.ndarray
    normal_scale: np.ndarray
    centre_alpha: np.ndarray
    edges: np.ndarray
    face_edges: np.ndarray
    face_edge_forward: np.ndarray
    edge_cubics: np.ndarray
    patches: np.ndarray
    patch_normals: np.ndarray
    status: np.ndarray
    ln_residual: np.ndarray
    jacobian_min: np.ndarray
    notes: tuple[str, ...] = field(default=())
    corner_normals: np.ndarray | None = None
    exact: np.ndarray | None = None
    edge_kind: np.ndarray | None = None
    info: dict = field(default_factory=dict)
    region: np.ndarray | None = None
    regions: tuple = ()

    def __post_init__(self):
        if self.region is None:
            object.__setattr__(self, "region", np.full(len(self.faces), -1, dtype=np.int64))
        if self.corner_normals is None:
            object.__setattr__(self, "corner_normals", self.normals[self.faces])
        if self.exact is None:
            object.__setattr__(self, "exact", np.isin(self.status, GOOD_STATUS[:3]))
        if self.edge_kind is None:
            object.__setattr__(self, "edge_kind", np.zeros(len(self.edges), dtype=np.int64))

    @property
    def crease_edges(self) -> np.ndarray:
        """(E,) bool: edges along which the surface is only C⁰ (creases of the data)."""
        return self.edge_kind == 2

    @property
    def n_exact(self) -> int:
        return int(np.count_nonzero(self.exact))

    def element_areas(self) -> np.ndarray:
        """(T,) area of every macro element (Gauss–Legendre on its sub-patches)."""
        from ..checks import patch_areas

        return patch_areas(self.patches).sum(axis=1)

    def exact_area_share(self) -> float:
        """Share of the surface area covered by LN elements (exact rational offsets)."""
        a = self.element_areas()
        return float(a[self.exact].sum() / max(a.sum(), 1e-300))

    @property
    def n_elements(self) -> int:
        return int(len(self.faces))

    @property
    def n_patches(self) -> int:
        return 3 * self.n_elements

    def bbox_diagonal(self) -> float:
        v = self.vertices
        return float(np.linalg.norm(v.max(axis=0) - v.min(axis=0))) if len(v) else 0.0

    def evaluate(self, rst: np.ndarray) -> np.ndarray:
        """Points of every sub-patch at barycentric parameters ``rst`` (M, 3) -> (T, 3, M, 3)."""
        return tri_eval(self.patches, rst, 4)

    def normal_field(self, rst: np.ndarray, unit: bool = True) -> np.ndarray:
        """The linear normal field N (7) of every sub-patch -> (T, 3, M, 3)."""
        N = np.einsum("mk,tlkd->tlmd", np.asarray(rst, float), self.patch_normals)
        if unit:
            N = N / np.linalg.norm(N, axis=-1, keepdims=True)
        return N

    def normal(self, rst: np.ndarray) -> np.ndarray:
        """Exact unit normal of every sub-patch (its linear field, normalised) -> (T, 3, M, 3)."""
        return self.normal_field(rst, unit=True)

    def tangents(self, rst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Directional derivatives x_1, x_2 of (2) -> two (T, 3, M, 3) arrays."""
        D1, D2, _ = derivative_matrices(4)
        x1 = tri_eval(np.einsum("ab,tlbd->tlad", D1, self.patches), rst, 3)
        x2 = tri_eval(np.einsum("ab,tlbd->tlad", D2, self.patches), rst, 3)
        return x1, x2

    def surface_normal(self, rst: np.ndarray) -> np.ndarray:
        """Unit normal of the patches from their derivatives, x_1 × x_2 / |x_1 × x_2|."""
        x1, x2 = self.tangents(rst)
        n = np.cross(x1, x2)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def offset(self, distance: float):
        """Exact rational offset at ``distance`` along the normals (see lnsurf_cad.ln.offset)."""
        from .offset import offset_surface

        return offset_surface(self, distance)

    def thicken(self, distance: float, name: str | None = None):
        """The thick solid between the surface and its exact offset at ``distance``, with
        side walls along the mesh boundary, as a kernel-neutral closed shell flagged
        ``solid`` (:mod:`.thicken`; ``lnsurf_cad.occ.build_shell`` makes it an OCCT
        solid).  Raises ConstructionError where the offset self-intersects, at creases
        and for closed surfaces."""
        from .thicken import thick_solid_description

        return thick_solid_description(self, distance, name=name)

    def to_shell_description(self, name: str = "base"):
        """The kernel-neutral shell description of the base surface (lnsurf_cad.faces)."""
        from .shell import ln_shell_description

        return ln_shell_description(self, name=name)
