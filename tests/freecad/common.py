"""Helpers shared by the FreeCAD test scripts (run inside FreeCAD's Python, not pytest).

Only numpy and FreeCAD modules; the ``lnsurf_cad`` package is reached through the
workbench (which FreeCAD found in its Mod folder), never through this folder.
"""

from __future__ import annotations

import json
import math
import os
import sys
import traceback

import numpy as np

AXES = (3.5, 5.0, 7.5)


def octant_grid(n: int):
    """The triangle (1,0,0), (0,1,0), (0,0,1) split into n² triangles, counter-clockwise
    seen from (1, 1, 1)."""
    idx, pts = {}, []
    for i in range(n + 1):
        for j in range(n + 1 - i):
            idx[i, j] = len(pts)
            pts.append(((n - i - j) / n, i / n, j / n))
    faces = []
    for i in range(n):
        for j in range(n - i):
            faces.append((idx[i, j], idx[i + 1, j], idx[i, j + 1]))
            if i + j + 2 <= n:
                faces.append((idx[i + 1, j], idx[i + 1, j + 1], idx[i, j + 1]))
    v = np.array(pts, dtype=float)
    f = np.array(faces, dtype=np.int64)
    nrm = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    flip = nrm @ np.ones(3) < 0
    f[flip] = f[flip][:, [0, 2, 1]]
    return v, f


def icosphere(level: int):
    """Unit icosphere (vertices on the unit sphere, faces counter-clockwise outside)."""
    t = (1.0 + 5.0**0.5) / 2.0
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                  [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]],
                 dtype=float)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9],
                  [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2],
                  [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
                  [8, 6, 7], [9, 8, 1]], dtype=np.int64)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    for _ in range(level):
        e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        uniq, inv = np.unique(np.sort(e, axis=1), axis=0, return_inverse=True)
        mid = v[uniq[:, 0]] + v[uniq[:, 1]]
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        m = len(v) + inv.reshape(3, -1).T
        v = np.concatenate([v, mid])
        a, b, c = f.T
        f = np.concatenate([np.stack([a, m[:, 0], m[:, 2]], 1), np.stack([b, m[:, 1], m[:, 0]], 1),
                            np.stack([c, m[:, 2], m[:, 1]], 1), m])
    return v, f


def ellipsoid_octant(n: int = 10, axes=AXES):
    """Vertices on the ellipsoid octant (radial projection of the grid), faces, and the
    exact unit normals (gradient of the implicit equation)."""
    g, f = octant_grid(n)
    a = np.asarray(axes, dtype=float)
    v = g / np.sqrt(((g / a) ** 2).sum(axis=1, keepdims=True))
    nrm = v / a**2
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    return v, f, nrm


def write_obj(path, v, f, n=None) -> None:
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in v.tolist()]
    if n is not None:
        lines += [f"vn {x!r} {y!r} {z!r}" for x, y, z in n.tolist()]
        lines += [f"f {a + 1}//{a + 1} {b + 1}//{b + 1} {c + 1}//{c + 1}" for a, b, c in f.tolist()]
    else:
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f.tolist()]
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")


def mesh_feature(doc, v, f, name="Mesh"):
    """A Mesh::Feature made with Mesh.Mesh(list of triangles)."""
    import Mesh

    tris = [[tuple(v[i]) for i in tri] for tri in f.tolist()]
    obj = doc.addObject("Mesh::Feature", name)
    obj.Mesh = Mesh.Mesh(tris)
    return obj


def angle(a, b) -> float:
    """Angle between unit vectors, accurate for tiny angles."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    return float(2 * math.atan2(np.linalg.norm(a - b), np.linalg.norm(a + b)))


def shape_size(shape) -> float:
    return float(shape.BoundBox.DiagonalLength)


def mesh_points(mesh_obj):
    """Vertices of a Mesh::Feature as FreeCAD stores them (single precision, placed)."""
    return np.array([(p.x, p.y, p.z) for p in mesh_obj.Mesh.Topology[0]], dtype=float)


def interpolation_error(shape, points) -> float:
    """max distance from the points to the shape / size (distToShape; measured on the
    shell: a solid's distToShape also classifies the point, slowly and less exactly)."""
    import Part

    size = shape_size(shape)
    if shape.ShapeType == "Solid":
        shape = shape.Shells[0]
    worst = 0.0
    for p in np.asarray(points, float).tolist():
        d = shape.distToShape(Part.Vertex(*p))[0]
        worst = max(worst, d)
    return worst / size


def g1_angle(shape, samples: int = 5) -> tuple[float, int]:
    """max normal angle between the two faces of every shared, non-degenerate edge,
    sampled along the edge with face.Surface.parameter + face.normalAt; and how many
    edges were measured."""
    edge_faces = {}
    for fi, face in enumerate(shape.Faces):
        for e in face.Edges:
            edge_faces.setdefault(e.hashCode(), []).append((fi, e))
    faces = shape.Faces
    worst, count = 0.0, 0
    for uses in edge_faces.values():
        if len(uses) != 2:
            continue
        edge = uses[0][1]
        if edge.Degenerated:
            continue
        count += 1
        a, b = edge.FirstParameter, edge.LastParameter
        for k in range(samples):
            t = a + (b - a) * (k + 0.5) / samples
            p = edge.valueAt(t)
            normals = []
            for fi, _ in uses:
                face = faces[fi]
                u, v = face.Surface.parameter(p)
                n = face.normalAt(u, v)
                normals.append((n.x, n.y, n.z))
            worst = max(worst, angle(*normals))
    return worst, count


def shared_edge_stats(shape) -> dict:
    """Edge-use counts: every edge of a shell used by 1 (boundary) or 2 faces."""
    uses = {}
    for face in shape.Faces:
        for e in face.Edges:
            uses[e.hashCode()] = uses.get(e.hashCode(), 0) + 1
    hist = {}
    for c in uses.values():
        hist[c] = hist.get(c, 0) + 1
    return {str(k): v for k, v in sorted(hist.items())}


def offset_distance_error(offset_shape, base_shape, distance: float, faces: int = 60,
                          per_face: int = 2) -> tuple[float, int]:
    """max | dist(p, base) - |d| | / size over points p inside ``faces`` offset faces
    spread over the shell (``per_face`` each); the distance is measured with distToShape
    to the base faces whose bounding box, enlarged by |d|, contains p (the foot point
    lies on one of them).  Returns (error, number of points)."""
    import Part

    size = shape_size(base_shape)
    base_faces = base_shape.Faces
    boxes = []
    for f in base_faces:
        bb = f.BoundBox
        bb.enlarge(abs(distance) * 1.01 + 1e-6 * size)
        boxes.append(bb)
    off_faces = offset_shape.Faces
    step = max(1, len(off_faces) // faces)
    rng = np.random.default_rng(3)
    worst, count = 0.0, 0
    for face in off_faces[::step]:
        u0, u1, v0, v1 = face.ParameterRange
        for _ in range(per_face):
            a, b = 0.15 + 0.7 * rng.random(2)
            u, v = u0 + (u1 - u0) * a, v0 + (v1 - v0) * b
            if not face.isPartOfDomain(u, v):
                continue
            p = face.valueAt(u, v)
            near = [f for f, bb in zip(base_faces, boxes, strict=True) if bb.isInside(p)]
            d = Part.Compound(near).distToShape(Part.Vertex(p))[0]
            worst = max(worst, abs(d - abs(distance)))
            count += 1
    return worst / size, count


class Results:
    """Collects named results; written as JSON to $LNSURF_RESULT; exits with os._exit."""

    def __init__(self):
        self.data = {"errors": []}

    def __setitem__(self, key, value):
        self.data[key] = value

    def step(self, name: str) -> None:
        """Progress line with the elapsed time (shows where a slow run spends it)."""
        import time

        now = time.time()
        start = self.data.setdefault("_t0", now)
        print(f"LNSURF_STEP {now - start:7.2f}s {name}", flush=True)
        self.data.setdefault("steps", []).append([name, round(now - start, 2)])

    def fail(self, what: str) -> None:
        self.data["errors"].append(what)

    def finish(self, code: int | None = None) -> None:
        path = os.environ.get("LNSURF_RESULT")
        text = json.dumps(self.data, indent=1, default=str)
        if path:
            with open(path, "w") as fh:
                fh.write(text)
        print("LNSURF_RESULT_BEGIN")
        print(text)
        print("LNSURF_RESULT_END")
        sys.stdout.flush()
        sys.stderr.flush()
        if code is None:
            code = 1 if self.data["errors"] else 0
        os._exit(code)

    def run(self, main) -> None:
        try:
            _watchdog()
            main(self)
        except BaseException:  # noqa: BLE001 - report everything, then exit
            self.fail("exception: " + traceback.format_exc())
            traceback.print_exc()
            self.finish(2)
        self.finish()


def _watchdog() -> None:
    """faulthandler on a real file (FreeCAD's GUI replaces sys.stderr by an object without
    fileno): a crash prints the Python stack, and $LNSURF_WATCHDOG seconds end a hang."""
    import faulthandler

    out = getattr(sys, "__stderr__", None)
    try:
        out.fileno()
    except (AttributeError, OSError, ValueError):
        out = open(os.path.join(os.environ.get("LNSURF_TMP", "/tmp"), "faulthandler.log"), "w")
    faulthandler.enable(file=out)
    watchdog = float(os.environ.get("LNSURF_WATCHDOG", "0") or 0)
    if watchdog > 0:
        faulthandler.dump_traceback_later(watchdog, exit=True, file=out)
