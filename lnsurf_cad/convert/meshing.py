"""One triangle mesh over several faces: sampling, triangulation and refinement.

Every face is triangulated in its own (u, v) domain, and all faces go into one mesh whose
vertices carry exact points and normals of the faces:

* **Edges first.**  Every boundary edge has one list of curve parameters, shared by all
  faces it bounds, so two adjacent faces have the same points along it.  Where the faces
  meet G¹ (normals within ``g1_angle`` along the edge) those points are *one* mesh vertex
  with the mean of the faces' normals (so the LN surface is G¹ across the edge,
  Jüttler–Sampoli Proposition 8); along creases each face keeps its own vertices.
* **Interior.**  A hexagonal lattice in the face's metric space — (u, v) mapped by the
  Cholesky factor of the mean first fundamental form, so equilateral there is close to
  equilateral in 3D, shear of the parametrisation included (LN elements fold on long thin
  triangles, Remark 1 after Corollary 7) — kept inside the trims
  (:meth:`FaceSource.inside`).
* **Triangulation** is ``scipy.spatial.Delaunay`` of the boundary and interior points in
  that space, redone from the point sets every round; a boundary segment missing from it
  (an interior point too close) is split (Ruppert's rule) until all are present, so the
  faces' triangulations conform along shared edges.  Triangles whose centre is outside
  the trims are dropped; seams give one vertex for both pcurves; a pole (degenerate
  edge) is one vertex, and triangles collapsed onto it are dropped.
* **Refinement** inserts the points of a regular sub-grid (2^level per side, "red"
  refinement) of each marked triangle: interior points in (u, v), boundary points as
  edge parameters (so the neighbour face gets them too).  Delaunay then grades the mesh.

Every triangle has a face and the (u, v) of its corners on that face (the starting guess
for measuring the deviation, :mod:`.measure`).
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from ..errors import InputError
from .source import cell_grid

_ANGLE_SAMPLES = 7
_ROUND = 1e9  # relative rounding of (u, v) for point identity


def _angle(a, b):
    return 2 * np.arctan2(np.linalg.norm(a - b, axis=-1), np.linalg.norm(a + b, axis=-1))


class _UnionFind:
    def __init__(self):
        self.p = {}

    def find(self, x):
        self.p.setdefault(x, x)
        while self.p[x] != x:
            self.p[x] = self.p[self.p[x]]
            x = self.p[x]
        return x

    def union(self, a, b):
        ra, rb = self.find(a), self.find(b)
        if ra != rb:
            self.p[max(ra, rb)] = min(ra, rb)


class FaceMetric:
    """The face's mesh metric, from a sample grid: the mean over the face of the
    curvature metric ``|II| / κ_max`` (II the second fundamental form with its principal
    curvatures replaced by their absolute values, bounded below by κ_max / aspect²), as the
    affine map ``A`` with |A du|² ≈ duᵀ M du.

    Triangles equilateral in this metric have about the 3D size h in the direction of
    the strongest curvature and up to ``aspect`` times that along flatter directions (the
    shape that keeps the Gauss image of an element well shaped: with 3D-equilateral
    triangles, LN elements fold far more often on strongly anisotropic faces).  Where
    the curvature is undefined (or the face is flat), the first fundamental form is used.
    Also the face area and size.
    """

    def __init__(self, face, n: int = 9, aspect: float = 6.0):
        u0, u1, v0, v1 = face.uv_bounds
        uv = cell_grid(face.uv_bounds, n)
        inside = face.inside(uv)
        uv_in = uv[inside] if inside.sum() >= 3 else uv
        p, su, sv = face.eval(uv_in)
        first, second = face.fundamental_forms(uv_in)
        det1 = np.linalg.det(first)
        ok = (det1 > 1e-12 * np.einsum("mii->m", first) ** 2) & np.isfinite(second).all((1, 2))
        M = None
        if ok.any():
            S = np.linalg.solve(first[ok], second[ok])  # shape operators
            w, V = np.linalg.eig(S)
            w, V = np.abs(np.real(w)), np.real(V)
            kmax = float(np.percentile(w.max(axis=1), 90))
            if kmax > 0 and np.isfinite(kmax):
                a = np.maximum(w, kmax / aspect**2) / kmax
                Mi = first[ok] @ V @ (a[:, :, None] * np.linalg.inv(V))
                Mi = 0.5 * (Mi + np.transpose(Mi, (0, 2, 1)))
                M = Mi.mean(axis=0)
        if M is None:
            M = first[ok].mean(axis=0) if ok.any() else np.eye(2)
        try:
            L = np.linalg.cholesky(M)
        except np.linalg.LinAlgError:
            L = np.diag(np.sqrt(np.maximum(np.abs(np.diag(M)), 1e-300)))
        self.A = L.T  # X = A @ uv
        cell = (u1 - u0) * (v1 - v0) / (n * n)
        self.area = float(np.linalg.norm(np.cross(su, sv), axis=1).mean() * cell * n * n
                          * inside.mean())
        self.metric_area = float(abs(np.linalg.det(self.A)) * (u1 - u0) * (v1 - v0)
                                 * inside.mean())
        from .curvature import point_set_size

        self.size = point_set_size(p)

    def to_x(self, uv):
        return np.asarray(uv, float) @ self.A.T

    def to_uv(self, x):
        return np.linalg.solve(self.A, np.asarray(x, float).T).T


class ConversionMesh:
    """Point sets of the faces being converted, and their union mesh (module doc).

    Args:
        faces: face sources (their position in this list is the mesh's face number).
        g1_angle: shared edges whose normals differ by at most this (radians) are merged.
    """

    def __init__(self, faces, g1_angle: float):
        self.faces = list(faces)
        self.g1_angle = float(g1_angle)
        self.metrics = [FaceMetric(f) for f in self.faces]
        self.notes: list[str] = []
        self.curves = defaultdict(list)  # (face, edge) -> [BoundaryCurve]
        self.edge_faces = defaultdict(set)
        for k, f in enumerate(self.faces):
            for c in f.boundary:
                self.curves[(k, c.edge)].append(c)
                if not c.degenerate:
                    self.edge_faces[c.edge].add(k)
        self.edge_params: dict[int, np.ndarray] = {}
        self.edge_version: dict[int, int] = defaultdict(int)
        self.deg_params: dict[tuple[int, int], np.ndarray] = {}
        self.edge_g1: dict[int, bool] = {}
        self.edge_angle: dict[int, float] = {}
        self.interior: dict[int, np.ndarray] = {}
        self._interior_keys: dict[int, set] = defaultdict(set)
        self._cluster = _UnionFind()
        self._cache: dict = {}  # (face, rounded uv) -> (point, normal)
        self._tri_ids: dict = {}
        self._local: dict[int, dict] = {}
        self.h: list[float] = []

    # ------------------------------------------------------------------ keys
    def _span(self, k):
        u0, u1, v0, v1 = self.faces[k].uv_bounds
        s = np.array([u1 - u0, v1 - v0], float)
        return np.where(s > 0, s, 1.0)

    def _ruv(self, k, uv):
        r = np.round(np.asarray(uv, float) / self._span(k) * _ROUND).astype(np.int64)
        return tuple(r.tolist())

    def _vertex_key(self, vtx: int, k: int):
        return ("V", vtx, self._cluster.find(("f", vtx, k)))

    def _edge_key(self, e: int, t: float, k: int):
        return ("E", e, t) if self.edge_g1.get(e, False) else ("E", e, t, k)

    # ------------------------------------------------------------------ setup
    def plan_edges(self, h_face: list[float]) -> None:
        """Parameters of every boundary edge (shared by its faces), spaced about
        min(h of its faces) in 3D, at least two segments; G¹ test of shared edges; vertex
        clusters (faces around a vertex joined by G¹ edges); pole parameters."""
        self.h = list(h_face)
        by_edge = defaultdict(list)
        for (k, e), cs in self.curves.items():
            for c in cs:
                if not c.degenerate:
                    by_edge[e].append((k, c))
        for e, occ in by_edge.items():
            # segments: the most of (metric length / h) over the faces along the edge,
            # spaced evenly in the metric of the face that needs the most
            s = np.linspace(0.0, 1.0, 33)
            best = None
            for k, c in occ:
                ts = c.t0 + (c.t1 - c.t0) * s
                x = self.metrics[k].to_x(c.uv(ts))
                arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(x, axis=0), axis=1))])
                need = arc[-1] / max(h_face[k], 1e-300)
                if best is None or need > best[0]:
                    best = (need, arc, ts, c)
            need, arc, ts, c0 = best
            n = max(2, int(np.ceil(need))) if arc[-1] > 0 else 2
            if arc[-1] > 0:
                params = np.interp(np.linspace(0.0, arc[-1], n + 1), arc, ts)
            else:
                params = np.linspace(c0.t0, c0.t1, n + 1)
            params[0], params[-1] = c0.t0, c0.t1
            self.edge_params[e] = params
            faces_e = sorted({k for k, _ in occ})
            if len(faces_e) == 1:
                # a free edge, or a seam (the same face on both sides): one set of vertices
                self.edge_g1[e] = len(occ) > 1
                self.edge_angle[e] = 0.0
                continue
            if len(faces_e) > 2:
                self.notes.append(f"edge {e} is shared by {len(faces_e)} faces (non-manifold)")
                self.edge_g1[e] = False
                continue
            tm = c0.t0 + (c0.t1 - c0.t0) * (np.arange(_ANGLE_SAMPLES) + 0.5) / _ANGLE_SAMPLES
            ns = []
            for k in faces_e:
                c = next(c for kk, c in occ if kk == k)
                ns.append(self.faces[k].normals(c.uv(tm)))
            ang = float(_angle(ns[0], ns[1]).max())
            self.edge_angle[e] = ang
            self.edge_g1[e] = ang <= self.g1_angle
        for (k, e), cs in self.curves.items():
            for c in cs:
                for vtx in (c.v0, c.v1):
                    self._cluster.find(("f", vtx, k))
                if self.edge_g1.get(e, False):
                    for k2 in self.edge_faces[e]:
                        for vtx in (c.v0, c.v1):
                            self._cluster.union(("f", vtx, k), ("f", vtx, k2))
        for k, f in enumerate(self.faces):
            for ci, c in enumerate(f.boundary):
                if c.degenerate:
                    ends = c.uv(np.array([c.t0, c.t1]))
                    ln = float(np.linalg.norm(self.metrics[k].to_x(ends[1] - ends[0])))
                    m = max(2, int(np.ceil(ln / max(h_face[k], 1e-300))))
                    self.deg_params[(k, ci)] = np.linspace(c.t0, c.t1, m + 1)

    def init_face(self, k: int, h: float) -> int:
        """Interior lattice of face k (spacing h in its metric space, away from the
        boundary, inside the trims).  Returns the number of interior points."""
        from scipy.spatial import cKDTree

        face, met = self.faces[k], self.metrics[k]
        bnd = self._boundary_points(k)
        bx = met.to_x(bnd["uv"])
        dense = _densify_closed(bx, bnd["segs"], h / 4)
        u0, u1, v0, v1 = face.uv_bounds
        corners = met.to_x(np.array([[u0, v0], [u1, v0], [u1, v1], [u0, v1]]))
        lo, hi = corners.min(axis=0), corners.max(axis=0)
        dy = h * np.sqrt(3) / 2
        ys = np.arange(lo[1] + dy / 2, hi[1], dy)
        rows = []
        for j, y in enumerate(ys):
            xs = np.arange(lo[0] + (h / 2) * (j % 2), hi[0], h)
            rows.append(np.stack([xs, np.full_like(xs, y)], 1))
        lat = np.concatenate(rows) if rows else np.zeros((0, 2))
        if len(lat):
            d, _ = cKDTree(dense).query(lat)
            lat = lat[d > 0.55 * h]
        uv = met.to_uv(lat) if len(lat) else np.zeros((0, 2))
        if len(uv):
            inb = ((uv[:, 0] > u0) & (uv[:, 0] < u1) & (uv[:, 1] > v0) & (uv[:, 1] < v1))
            uv = uv[inb]
        if len(uv):
            uv = uv[face.inside(uv)]
        self.interior[k] = np.zeros((0, 2))
        self._add_interior(k, uv)
        return len(self.interior[k])

    def _add_interior(self, k, uv) -> int:
        keys = self._interior_keys[k]
        new = []
        for q in np.asarray(uv, float).reshape(-1, 2):
            r = self._ruv(k, q)
            if r not in keys:
                keys.add(r)
                new.append(q)
        if new:
            self.interior[k] = np.concatenate([self.interior[k], np.array(new)])
        return len(new)

    # ------------------------------------------------------------------ triangulation
    def _boundary_points(self, k):
        """Boundary points of face k from the current parameter lists: uv, vertex keys,
        anchors [(edge, t)], and segments (i, j, (edge or ('D', ci)), t_i, t_j)."""
        face = self.faces[k]
        uv_l, key_l, anc_l, segs_raw = [], [], [], []
        for ci, c in enumerate(face.boundary):
            if c.degenerate:
                ts = self.deg_params[(k, ci)]
                ident = ("D", ci)
            else:
                ts = self.edge_params[c.edge]
                ident = c.edge
            uv = c.uv(ts)
            last = len(ts) - 1
            start = len(uv_l)
            for i, (t, q) in enumerate(zip(ts.tolist(), uv, strict=True)):
                if c.degenerate:
                    key = self._vertex_key(c.v0, k)
                    anc = []
                elif i == 0 or i == last:
                    key = self._vertex_key(c.v0 if i == 0 else c.v1, k)
                    anc = [(c.edge, t)]
                else:
                    key = self._edge_key(c.edge, t, k)
                    anc = [(c.edge, t)]
                uv_l.append(q)
                key_l.append(key)
                anc_l.append(anc)
            for i in range(last):
                segs_raw.append((start + i, start + i + 1, ident, float(ts[i]), float(ts[i + 1])))
        uv_b = np.array(uv_l, float).reshape(-1, 2)
        # one point per vertex key, except copies far apart in (u, v) (seams); pcurves of
        # adjacent edges may miss each other by the edge tolerance, which is merged
        close = 1e-3 * (self.h[k] if self.h else 1.0)
        xb = self.metrics[k].to_x(uv_b)
        reps: dict = defaultdict(list)
        remap = np.empty(len(uv_l), int)
        keep = []
        for i, key in enumerate(key_l):
            j = next((j for j in reps[key] if np.linalg.norm(xb[keep[j]] - xb[i]) <= close), None)
            if j is None:
                j = len(keep)
                reps[key].append(j)
                keep.append(i)
            else:
                for a in anc_l[i]:
                    if a not in anc_l[keep[j]]:
                        anc_l[keep[j]].append(a)
            remap[i] = j
        segs = [(int(remap[a]), int(remap[b]), ident, ta, tb)
                for a, b, ident, ta, tb in segs_raw if remap[a] != remap[b]]
        return {"uv": uv_b[keep], "keys": [key_l[i] for i in keep],
                "anchors": [anc_l[i] for i in keep], "segs": segs}

    def _split_segment(self, k, ident, ta, tb) -> None:
        tm = 0.5 * (ta + tb)
        if isinstance(ident, tuple):
            p = self.deg_params[(k, ident[1])]
            self.deg_params[(k, ident[1])] = np.unique(np.append(p, tm))
        else:
            p = self.edge_params[ident]
            if not np.any(p == tm):
                self.edge_params[ident] = np.sort(np.append(p, tm))
                self.edge_version[ident] += 1

    def _triangulate(self, k):
        """Delaunay of face k's points in its metric space, with every boundary segment
        present (missing ones are split, which may touch shared edges)."""
        from scipy.spatial import Delaunay

        face, met = self.faces[k], self.metrics[k]
        for _attempt in range(12):
            bnd = self._boundary_points(k)
            uv = np.concatenate([bnd["uv"], self.interior.get(k, np.zeros((0, 2)))])
            x = met.to_x(uv)
            if len(x) < 3:
                raise InputError(f"{face.name}: too few sample points")
            try:
                simp = Delaunay(x).simplices.copy()
            except Exception as exc:  # noqa: BLE001 - Qhull errors
                raise InputError(f"{face.name}: cannot triangulate its domain ({exc})") from exc
            ed = set()
            for a, b, c in simp.tolist():
                ed.update(((min(a, b), max(a, b)), (min(b, c), max(b, c)), (min(a, c), max(a, c))))
            missing = [s for s in bnd["segs"] if (min(s[0], s[1]), max(s[0], s[1])) not in ed]
            for _a, _b, ident, ta, tb in missing:
                if np.linalg.norm(x[_a] - x[_b]) > 1e-3 * (self.h[k] if self.h else 1.0):
                    self._split_segment(k, ident, ta, tb)
            if missing:
                continue
            cen_in = face.inside(uv[simp].mean(axis=1))
            if _attempt < 8 and self._improve(k, x, simp[cen_in], bnd):
                continue  # points were added: triangulate again
            break
        if missing:
            self.notes.append(f"{face.name}: {len(missing)} boundary segment(s) not recovered")
        a, b, c = x[simp[:, 0]], x[simp[:, 1]], x[simp[:, 2]]
        area2 = ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
                 - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
        neg = area2 < 0
        simp[neg] = simp[neg][:, ::-1]
        # drop flat triangles: three nearly collinear points of one boundary edge (a
        # pcurve bent inwards by 5e-7 over 0.7 in v = 82.65) form a hull simplex outside
        # the face whose centre the classifier finds ON the boundary, so it passes the
        # inside test; it makes each of the two boundary segments an edge of three
        # triangles in the union mesh (ec_soapbox-A faces 51, 58, 62, 63, 66).  Judged by
        # its shape -- twice the area against the longest edge squared, ~ the smallest
        # angle -- since the refinement keeps real triangles above 20°.
        scale = max(self.h[k] if self.h else 1.0, 1e-300)
        longest2 = np.max([((b - a) ** 2).sum(1), ((c - b) ** 2).sum(1),
                           ((a - c) ** 2).sum(1)], axis=0)
        simp = simp[(np.abs(area2) > 1e-10 * scale * scale)
                    & (np.abs(area2) > 1e-6 * longest2)]
        simp = simp[face.inside(uv[simp].mean(axis=1))]
        if face.sign < 0:
            simp = simp[:, ::-1]
        nb = len(bnd["uv"])
        seg_of = {}
        for s in bnd["segs"]:
            seg_of[(s[0], s[1])] = s
            seg_of[(s[1], s[0])] = (s[1], s[0], s[2], s[4], s[3])
        keys = list(bnd["keys"]) + [("I", k, self._ruv(k, q)) for q in uv[nb:]]
        anchors = list(bnd["anchors"]) + [[] for _ in range(len(uv) - nb)]
        self._local[k] = {"uv": uv, "keys": keys, "anchors": anchors, "simp": simp,
                          "seg_of": seg_of,
                          "versions": {e: self.edge_version[e] for e in self._face_edges(k)}}

    def _improve(self, k, x, simp, bnd, min_angle: float = 24.0) -> bool:
        """Chew/Ruppert step: the circumcentre of every triangle with an angle below
        ``min_angle`` (in the metric space) becomes a point, unless it is outside the face
        or near a point; where it falls in the diametral circle of a boundary segment, that
        segment is split instead.  Returns whether anything was added."""
        face, met = self.faces[k], self.metrics[k]
        P = x[simp]  # (T, 3, 2)
        e = np.stack([P[:, 1] - P[:, 0], P[:, 2] - P[:, 1], P[:, 0] - P[:, 2]], 1)
        ln = np.linalg.norm(e, axis=2)
        cosines = []
        for i in range(3):
            u, v = -e[:, (i + 2) % 3], e[:, i]
            cosines.append((u * v).sum(1) / np.maximum(ln[:, (i + 2) % 3] * ln[:, i], 1e-300))
        worst = np.degrees(np.arccos(np.clip(np.max(cosines, axis=0), -1, 1)))
        bad = np.nonzero(worst < min_angle)[0]
        if not len(bad):
            return False
        a, b, c = P[bad, 0], P[bad, 1], P[bad, 2]
        d = 2 * (a[:, 0] * (b[:, 1] - c[:, 1]) + b[:, 0] * (c[:, 1] - a[:, 1])
                 + c[:, 0] * (a[:, 1] - b[:, 1]))
        ok = np.abs(d) > 1e-300
        a2, b2, c2 = (a * a).sum(1), (b * b).sum(1), (c * c).sum(1)
        cx = a2 * (b[:, 1] - c[:, 1]) + b2 * (c[:, 1] - a[:, 1]) + c2 * (a[:, 1] - b[:, 1])
        cy = a2 * (c[:, 0] - b[:, 0]) + b2 * (a[:, 0] - c[:, 0]) + c2 * (b[:, 0] - a[:, 0])
        cc = np.stack([cx, cy], 1) / np.where(ok, d, 1.0)[:, None]
        cc = cc[ok]
        lmin = ln[bad][ok].min(axis=1)
        if not len(cc):
            return False
        from scipy.spatial import cKDTree

        dist, _ = cKDTree(x).query(cc)
        keep = dist > 0.5 * lmin
        cc, lmin = cc[keep], lmin[keep]
        if not len(cc):
            return False
        cc, lmin = _spread(cc, lmin, 0.5)
        cuv = met.to_uv(cc)
        u0, u1, v0, v1 = face.uv_bounds
        inside = (cuv[:, 0] > u0) & (cuv[:, 0] < u1) & (cuv[:, 1] > v0) & (cuv[:, 1] < v1)
        if inside.any():  # only centres that would become points
            inside[inside] = face.inside(cuv[inside])
        cc, lmin = cc[inside], lmin[inside]
        if not len(cc):
            return False
        # encroached boundary segments are split instead
        segs = bnd["segs"]
        sa = x[[s[0] for s in segs]]
        sb = x[[s[1] for s in segs]]
        mid, rad = 0.5 * (sa + sb), 0.5 * np.linalg.norm(sb - sa, axis=1)
        tree = cKDTree(mid)
        changed = False
        split = set()
        free = np.ones(len(cc), bool)
        for i, p in enumerate(cc):
            for j in tree.query_ball_point(p, float(rad.max()) if len(rad) else 0.0):
                if np.linalg.norm(p - mid[j]) < rad[j]:
                    free[i] = False
                    if j not in split and 2 * rad[j] > 1e-3 * (self.h[k] if self.h else 1.0):
                        split.add(j)
        for j in split:
            _a, _b, ident, ta, tb = segs[j]
            self._split_segment(k, ident, ta, tb)
            changed = True
        if free.any():
            changed |= self._add_interior(k, met.to_uv(cc[free])) > 0
        return changed

    def _face_edges(self, k):
        return {c.edge for c in self.faces[k].boundary if not c.degenerate}

    def triangulate(self, faces=None) -> None:
        """Triangulate the given faces (default all) until their boundary parameters agree."""
        todo = list(range(len(self.faces))) if faces is None else list(faces)
        for k in todo:
            self._triangulate(k)
        for _pass in range(6):
            stale = [k for k in todo
                     if any(self.edge_version[e] != v
                            for e, v in self._local[k]["versions"].items())]
            if not stale:
                return
            for k in stale:
                self._triangulate(k)
        self.notes.append("shared edge points did not settle between faces")

    # ------------------------------------------------------------------ union mesh
    def _evaluate(self, k, uvs):
        """(points, normals) of face k at uvs, cached by rounded (u, v)."""
        keys = [self._ruv(k, q) for q in uvs]
        need = [i for i, r in enumerate(keys) if (k, r) not in self._cache]
        if need:
            q = np.asarray(uvs, float)[need]
            p, _, _ = self.faces[k].eval(q)
            n = self.faces[k].normals(q)
            for i, pi, ni in zip(need, p, n, strict=True):
                self._cache[(k, keys[i])] = (pi, ni)
        P = np.array([self._cache[(k, r)][0] for r in keys]).reshape(-1, 3)
        N = np.array([self._cache[(k, r)][1] for r in keys]).reshape(-1, 3)
        return P, N

    def assemble(self, faces=None):
        """The union mesh of the given faces (default all, after :meth:`triangulate`).

        Vertices take the mean point and normal of the faces of this union that share
        them.  Returns (vertices, triangles, normals, triangle ids (stable across rounds),
        face of each triangle, corner (u, v) (T, 3, 2))."""
        faces = list(range(len(self.faces))) if faces is None else list(faces)
        vid: dict = {}
        acc_x, acc_n, cnt = [], [], []
        self.vanchor: list[list] = []
        tris, tface, tuv, tids = [], [], [], []
        for k in faces:
            loc = self._local[k]
            P, N = self._evaluate(k, loc["uv"])
            g = np.empty(len(loc["uv"]), int)
            for i, key in enumerate(loc["keys"]):
                v = vid.get(key)
                if v is None:
                    v = vid[key] = len(acc_x)
                    acc_x.append(np.zeros(3))
                    acc_n.append(np.zeros(3))
                    cnt.append(0)
                    self.vanchor.append([])
                acc_x[v] = acc_x[v] + P[i]
                acc_n[v] = acc_n[v] + N[i]
                cnt[v] += 1
                for a in loc["anchors"][i]:
                    if a not in self.vanchor[v]:
                        self.vanchor[v].append(a)
                g[i] = v
            uv = loc["uv"]
            for s in loc["simp"].tolist():
                a, b, c = g[s]
                if a == b or b == c or a == c:
                    continue
                tk = tuple(sorted((loc["keys"][s[0]], loc["keys"][s[1]], loc["keys"][s[2]]),
                                  key=repr))
                tid = self._tri_ids.setdefault((k, tk), len(self._tri_ids))
                tris.append((a, b, c))
                tface.append(k)
                tuv.append(uv[s])
                tids.append(tid)
        V = np.array(acc_x).reshape(-1, 3) / np.maximum(np.array(cnt), 1)[:, None]
        N = np.array(acc_n).reshape(-1, 3)
        N /= np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-300)
        self._last = {"tris": np.array(tris, np.int64).reshape(-1, 3),
                      "tface": np.array(tface, np.int64), "tuv": np.array(tuv).reshape(-1, 3, 2),
                      "tids": np.array(tids, np.int64), "vid": vid}
        return (V, self._last["tris"].copy(), N, self._last["tids"].copy(),
                self._last["tface"].copy(), self._last["tuv"].copy())

    def common_edge(self, a, b):
        """(edge, t_a, t_b) of the boundary edge both union vertices a, b lie on, or None."""
        best = None
        for e, ta in self.vanchor[a]:
            for e2, tb in self.vanchor[b]:
                if e == e2 and ta != tb:
                    d = abs(ta - tb)
                    if best is None or d < best[0]:
                        best = (d, e, ta, tb)
        return None if best is None else best[1:]

    # ------------------------------------------------------------------ refinement
    def refine(self, marks: dict[int, int]) -> int:
        """Insert the points of a 2^level sub-grid of each marked triangle (indices into
        the last :meth:`assemble`); returns the number of points added.  A new point closer
        than half its sub-grid spacing to an existing one is skipped (no slivers)."""
        from scipy.spatial import cKDTree

        last = self._last
        added = 0
        per_face = defaultdict(list)
        for t, lv in marks.items():
            per_face[int(last["tface"][t])].append((int(t), int(lv)))
        inv = {v: key for key, v in last["vid"].items()}
        for k, items in per_face.items():
            loc = self._local[k]
            met = self.metrics[k]
            lk = defaultdict(list)
            for i, key in enumerate(loc["keys"]):
                lk[key].append(i)
            new_uv, new_sp = [], []
            for t, lv in items:
                n = 2 ** max(1, min(lv, 4))
                cuv = last["tuv"][t]
                cx = met.to_x(cuv)
                sp = min(np.linalg.norm(cx[i] - cx[(i + 1) % 3]) for i in range(3)) / n
                li = []
                for v, q in zip(last["tris"][t], cuv, strict=True):
                    cand = lk.get(inv[int(v)], [])
                    li.append(min(cand, key=lambda i, q=q: float(np.sum((loc["uv"][i] - q) ** 2)))
                              if cand else None)
                for i in range(n + 1):
                    for j in range(n + 1 - i):
                        l = n - i - j
                        w = np.array([i, j, l], float) / n
                        if (w == 1).any():
                            continue
                        zero = np.nonzero(w == 0)[0]
                        if len(zero) == 1:  # on a triangle edge: a boundary segment?
                            z = int(zero[0])
                            a, b = (z + 1) % 3, (z + 2) % 3
                            seg = None
                            if li[a] is not None and li[b] is not None:
                                seg = loc["seg_of"].get((li[a], li[b]))
                            if seg is not None:
                                s = w[b] / (w[a] + w[b])
                                tnew = seg[3] + s * (seg[4] - seg[3])
                                self._insert_param(k, seg[2], tnew)
                                added += 1
                                continue
                        new_uv.append(w @ cuv)
                        new_sp.append(sp)
            if not new_uv:
                continue
            q = np.array(new_uv)
            sp = np.array(new_sp)
            x = met.to_x(q)
            d, _ = cKDTree(met.to_x(loc["uv"])).query(x)
            ok = d > 0.45 * sp
            q, x, sp = q[ok], x[ok], sp[ok]
            # among the new points, greedily keep those far enough from kept ones
            if len(q) > 1:
                q, _ = _spread(q, sp, 0.45, x)
            if len(q):
                q = q[self.faces[k].inside(q)]
                added += self._add_interior(k, q)
        return added

    def _insert_param(self, k, ident, t):
        if isinstance(ident, tuple):
            p = self.deg_params[(k, ident[1])]
            if not np.any(np.isclose(p, t, rtol=0, atol=1e-14 * (abs(p[-1] - p[0]) + 1))):
                self.deg_params[(k, ident[1])] = np.sort(np.append(p, t))
        else:
            p = self.edge_params[ident]
            if not np.any(np.isclose(p, t, rtol=0, atol=1e-14 * (abs(p[-1] - p[0]) + 1))):
                self.edge_params[ident] = np.sort(np.append(p, t))
                self.edge_version[ident] += 1


def _spread(p, spacing, frac, x=None):
    """Greedy subset of points p (metric coordinates x, default p) in which no two are
    closer than frac × spacing of the first one kept (larger spacings first)."""
    from scipy.spatial import cKDTree

    x = p if x is None else x
    order = np.argsort(spacing, kind="stable")[::-1]
    tree = cKDTree(x)
    taken = np.zeros(len(p), bool)
    blocked = np.zeros(len(p), bool)
    for i in order:
        if blocked[i]:
            continue
        taken[i] = True
        for j in tree.query_ball_point(x[i], frac * spacing[i]):
            blocked[j] = True
    return p[taken], spacing[taken]


def _densify_closed(x, segs, step):
    """Boundary points plus points every ``step`` along every boundary segment."""
    out = [x]
    for a, b, *_ in segs:
        d = x[b] - x[a]
        ln = float(np.linalg.norm(d))
        m = int(ln // step)
        if m > 0:
            s = (np.arange(1, m + 1) / (m + 1))[:, None]
            out.append(x[a] + s * d)
    return np.concatenate(out)
