"""FreeCAD ``Part`` shells built exactly from a :class:`lnsurf_cad.faces.ShellDescription`.

This is the FreeCAD twin of ``lnsurf_cad.occ.shell.build_shell`` (the OCP adapter): both
take the same kernel-neutral description, so the geometry cannot drift between them.

Why the OCCT BRep format and not ``Part.Face(surface, wire)``: FreeCAD's ``Part`` Python
API has no ``BRep_Builder``.  ``Curve2d.toShape(surface)`` makes a *new* edge for every
face (with a 3D curve approximated by ``BRepLib::BuildCurves3d``), so the two faces of an
edge never share it, and there is no call that adds a second pcurve to an existing edge;
the only way to join such faces is sewing.  Instead this module writes the shell in
OCCT's own BRep text format (``CASCADE Topology V1``, the format of
``Part.Shape.exportBrep``) and reads it with ``Part.Shape.importBrepFromString``, which
runs ``BRepTools::Read`` — the same ``BRep_Builder`` calls as the OCP adapter:

* one vertex per description vertex;
* one edge per description edge: its exact Bézier curve on [0, 1] (``edge_poles``,
  ``edge_weights``), start vertex FORWARD, end vertex REVERSED, and one degree-1 B-spline
  pcurve on [0, 1] per face using it (``pcurve_uv``, or the rational quadratic of
  ``pcurve_conic``, in the edge's own direction), so the
  edge is SameParameter/SameRange by construction; degenerate edges (``edge_degenerate``)
  get no 3D curve, the degenerated flag and the same vertex at both ends;
* one face per description face: its B-spline surface (poles, weights, knots), one wire
  of the loop edges (reversed where ``loop_forward`` is False).

Every number is written with ``repr`` (shortest round-trip form) and read back by OCCT
unchanged, so poles, weights and knots are bit-for-bit those of the description.  Edges
and vertices are truly shared (no sewing, no tolerance growth).  Building is linear in
the number of faces: string formatting in Python, parsing in C++ (about 1.5 s for
15,000 quartic faces; the degree-10 rational faces of offsets cost about 10 times more
each, mostly in formatting their numbers).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import Part

from lnsurf_cad.errors import ConstructionError, InputError

__all__ = [
    "brep_lines",
    "brep_text",
    "default_tolerance",
    "polyhedral_volume",
    "shape_from_description",
    "shell_from_description",
    "solid_from_shell",
]

_REL_TOL = 1e-7
_CONFUSION = 1e-7  # Precision::Confusion()


def default_tolerance(desc) -> float:
    """Modelling tolerance: 1e-7 × bounding-box diagonal, at least Precision::Confusion
    (the same rule as the OCP adapter)."""
    diag = desc.bbox_diagonal() if len(desc.vertices) else 0.0
    return max(_REL_TOL * diag, _CONFUSION)


# --------------------------------------------------------------------------- checks


def _check(desc) -> None:
    """Consistency of the arrays (so that a bad description fails here, not in OCCT)."""
    V = len(desc.vertices)
    ev = np.asarray(desc.edge_vertices)
    ep = np.asarray(desc.edge_poles)
    E = len(ev)
    if np.asarray(desc.vertices).shape != (V, 3) or ev.shape != (E, 2):
        raise InputError("shell description: vertices must be (V, 3), edge_vertices (E, 2)")
    if ep.ndim != 3 or ep.shape[0] != E or ep.shape[2] != 3 or ep.shape[1] < 2:
        raise InputError(f"shell description: edge_poles has shape {ep.shape}, need (E, k+1, 3)")
    if E and (ev.min() < 0 or ev.max() >= V):
        raise InputError("shell description: edge vertex index out of range")
    if not (np.isfinite(desc.vertices).all() and np.isfinite(ep).all()):
        raise ConstructionError("shell description: vertices or edge curves are not finite")
    if desc.edge_weights is not None:
        w = np.asarray(desc.edge_weights)
        if w.shape != ep.shape[:2] or not (np.isfinite(w).all() and (w > 0).all()):
            raise ConstructionError("shell description: edge weights must be finite and > 0")
    if desc.edge_degenerate is not None:
        dg = np.asarray(desc.edge_degenerate, dtype=bool)
        if dg.shape != (E,):
            raise InputError("shell description: edge_degenerate must be (E,)")
        if (ev[dg, 0] != ev[dg, 1]).any():
            raise InputError("shell description: a degenerate edge joins two vertices")
    for b in desc.blocks:
        L = b.layout
        F = b.n_faces
        nu = int(np.sum(L.mults_u)) - L.degree_u - 1
        nv = int(np.sum(L.mults_v)) - L.degree_v - 1
        if b.poles.shape != (F, nu, nv, 3):
            raise InputError(
                f"shell description: poles have shape {b.poles.shape}, layout needs "
                f"({F}, {nu}, {nv}, 3)"
            )
        if not np.isfinite(b.poles).all():
            raise ConstructionError("shell description: face poles are not finite")
        if b.weights is not None:
            w = np.asarray(b.weights)
            if w.shape != (F, nu, nv) or not (np.isfinite(w).all() and (w > 0).all()):
                raise ConstructionError("shell description: face weights must be finite and > 0")
        n = b.loop_edges.shape[1] if b.loop_edges.ndim == 2 else -1
        if (
            b.loop_edges.shape != (F, n)
            or b.loop_forward.shape != (F, n)
            or b.pcurve_uv.shape != (F, n, 2, 2)
        ):
            raise InputError("shell description: loop arrays have inconsistent shapes")
        if F and (b.loop_edges.min() < 0 or b.loop_edges.max() >= E):
            raise InputError("shell description: loop edge index out of range")
        if not np.isfinite(b.pcurve_uv).all():
            raise ConstructionError("shell description: pcurves are not finite")


# --------------------------------------------------------------------------- BRep text


_CHUNK = 1024  # rows formatted at a time: bounds the memory of the number strings


def _rows(a) -> Iterator[str]:
    """Each row of the 2-D array ``a`` as space-separated numbers, in the shortest
    round-trip decimal form (``repr``: OCCT reads back exactly the same doubles)."""
    a = np.asarray(a, dtype=float)
    m = a.shape[1]
    if a.size == 0:
        return
    for s in range(0, len(a), _CHUNK):
        words = list(map(repr, a[s : s + _CHUNK].ravel().tolist()))
        for i in range(0, len(words), m):
            yield " ".join(words[i : i + m])


def _knot_text(knots, mults) -> str:
    return " ".join(f"{float(k)!r} {int(m)}" for k, m in zip(knots, mults, strict=True))


def brep_lines(desc, tol: float | None = None) -> Iterator[str]:
    """The shell of ``desc`` in OCCT's BRep text format (``CASCADE Topology V1``), as
    lines (without newlines); see :func:`brep_text`.  A description in several connected
    pieces (an offset open along creases) gives a compound of one shell per piece;
    planar faces get a plane and one wire per loop."""
    _check(desc)
    tol = default_tolerance(desc) if tol is None else float(tol)
    t = repr(float(tol))
    V = len(desc.vertices)
    E = len(desc.edge_vertices)
    Fb = sum(b.n_faces for b in desc.blocks)
    planar = tuple(desc.planar_faces)
    F = Fb + len(planar)
    n_wires = Fb + sum(len(pf.loops) for pf in planar)
    label, n_pieces = desc.face_components()
    N = V + E + n_wires + F + n_pieces + (1 if n_pieces > 1 else 0)
    degenerate = (
        np.zeros(E, dtype=bool)
        if desc.edge_degenerate is None
        else np.asarray(desc.edge_degenerate, dtype=bool)
    )
    real = np.nonzero(~degenerate)[0]
    curve_of_edge = np.zeros(E, dtype=np.int64)
    curve_of_edge[real] = np.arange(1, len(real) + 1)
    k = desc.edge_degree
    rational = desc.edge_weights is not None

    # pcurve k + 1 is loop slot k of the faces in block order, then the planar faces'
    # loop edges; surface g + 1 is face g
    use_edge, use_pcurve, use_surface = [], [], []
    n_pcurves = face0 = 0
    for b in desc.blocks:
        nf, n_loop = b.loop_edges.shape
        use_edge.append(b.loop_edges.reshape(-1))
        use_pcurve.append(n_pcurves + 1 + np.arange(nf * n_loop))
        use_surface.append(np.repeat(face0 + 1 + np.arange(nf), n_loop))
        n_pcurves += nf * n_loop
        face0 += nf
    for pf in planar:
        e = np.concatenate([lp[0] for lp in pf.loops])
        use_edge.append(e)
        use_pcurve.append(n_pcurves + 1 + np.arange(len(e)))
        use_surface.append(np.full(len(e), face0 + 1))
        n_pcurves += len(e)
        face0 += 1
    ue = np.concatenate(use_edge) if use_edge else np.zeros(0, np.int64)
    order = np.argsort(ue, kind="stable")
    pcs = np.concatenate(use_pcurve)[order].tolist() if use_edge else []
    sfs = np.concatenate(use_surface)[order].tolist() if use_edge else []
    counts = np.bincount(ue, minlength=E)
    starts = (np.cumsum(counts) - counts).tolist()
    counts = counts.tolist()

    yield ""
    yield "CASCADE Topology V1, (c) Matra-Datavision"
    yield "Locations 0"
    # pcurves: degree-1 B-splines on [0, 1] from uv at the edge's start to its end; on a
    # plane the edge's own curve in plane coordinates (same degree, weights, parameter)
    yield f"Curve2ds {n_pcurves}"
    for b in desc.blocks:
        if getattr(b, "pcurve_conic", None) is not None:
            # rational quadratic (circle arcs in the face's domain): poles u v w, 3 of them
            h = np.asarray(b.pcurve_conic, dtype=float).reshape(-1, 3, 3)
            pts = np.concatenate([h[..., :2] / h[..., 2:], h[..., 2:]], axis=-1)
            for row in _rows(pts.reshape(-1, 9)):
                yield "7 1 0 2 3 2 " + row + " 0 3 1 3"
            continue
        for row in _rows(b.pcurve_uv.reshape(-1, 4)):
            yield "7 0 0 1 2 2 " + row + " 0 2 1 2"
    for pf in planar:
        e = np.concatenate([lp[0] for lp in pf.loops])
        uv = pf.to_uv(np.asarray(desc.edge_poles, float)[e])  # (L, k+1, 2)
        if rational:
            uv = np.concatenate([uv, np.asarray(desc.edge_weights, float)[e][..., None]],
                                axis=-1)
        for row in _rows(uv.reshape(len(e), -1)):
            yield f"7 {int(rational)} 0 {k} {k + 1} 2 " + row + f" 0 {k + 1} 1 {k + 1}"
    # 3D curves: one Bézier curve (a B-spline on [0, 1]) per non-degenerate edge
    yield f"Curves {len(real)}"
    poles = np.asarray(desc.edge_poles, dtype=float)[real]
    if rational:
        w = np.asarray(desc.edge_weights, dtype=float)[real]
        poles = np.concatenate([poles, w[..., None]], axis=-1)
    head = f"7 {int(rational)} 0 {k} {k + 1} 2 "
    tail = f" 0 {k + 1} 1 {k + 1}"
    for row in _rows(poles.reshape(len(real), poles[0].size if len(real) else 0)):
        yield head + row + tail
    yield "Polygon3D 0"
    yield "PolygonOnTriangulations 0"
    # surfaces: poles u-major (v varies fastest), each followed by its weight if rational;
    # planes: location, normal, X and Y directions
    yield f"Surfaces {F}"
    for b in desc.blocks:
        L = b.layout
        nf, nu, nv = b.poles.shape[:3]
        rat = b.weights is not None
        p = np.asarray(b.poles, dtype=float)
        if rat:
            p = np.concatenate([p, np.asarray(b.weights, dtype=float)[..., None]], axis=-1)
        shead = (
            f"9 {int(rat)} {int(rat)} 0 0 {L.degree_u} {L.degree_v} {nu} {nv} "
            f"{len(L.knots_u)} {len(L.knots_v)} "
        )
        stail = " " + _knot_text(L.knots_u, L.mults_u) + " " + _knot_text(L.knots_v, L.mults_v)
        for row in _rows(p.reshape(nf, p[0].size if nf else 0)):
            yield shead + row + stail
    for pf in planar:
        u, v = np.asarray(pf.axes, float)
        vals = np.concatenate([np.asarray(pf.origin, float), np.cross(u, v), u, v])
        yield "1 " + " ".join(map(repr, vals.tolist()))
    yield "Triangulations 0"
    yield ""
    # shapes, children first; the shape at position i (1-based) is referenced as N - i + 1
    yield f"TShapes {N}"
    for x, y, z in np.asarray(desc.vertices, dtype=float).tolist():
        yield f"Ve\n{t}\n{x!r} {y!r} {z!r}\n0 0\n\n0101101\n*"
    for e, (a, b) in enumerate(np.asarray(desc.edge_vertices).tolist()):
        lines = [f"Ed\n {t} 1 1 {int(degenerate[e])}"]  # SameParameter, SameRange
        if not degenerate[e]:
            lines.append(f"1  {curve_of_edge[e]} 0 0 1")
        s = starts[e]
        for j in range(s, s + counts[e]):
            lines.append(f"2  {pcs[j]} {sfs[j]} 0 0 1")
        flags = "0101100" if degenerate[e] else "0101000"
        lines.append(f"0\n\n{flags}\n+{N - a} 0 -{N - b} 0 *")  # start FORWARD, end REVERSED
        yield "\n".join(lines)
    pos = V + E  # shapes written so far
    face_pos = []
    g = 0

    def edge_refs(le, lf):
        return " ".join(f"{'+' if fw else '-'}{N - V - e} 0" for e, fw in zip(le, lf, strict=True))

    for blk in desc.blocks:
        for le, lf in zip(blk.loop_edges.tolist(), blk.loop_forward.tolist(), strict=True):
            yield f"Wi\n\n0101100\n{edge_refs(le, lf)} *"
            pos += 1
            yield f"Fa\n0  {t} {g + 1} 0\n\n0101000\n+{N - pos + 1} 0 *"
            pos += 1
            face_pos.append(pos)
            g += 1
    for pf in planar:
        wires = []
        for le, lf in pf.loops:
            yield f"Wi\n\n0101100\n{edge_refs(np.asarray(le).tolist(), np.asarray(lf).tolist())} *"
            pos += 1
            wires.append(f"+{N - pos + 1} 0")
        yield f"Fa\n0  {t} {g + 1} 0\n\n0101000\n{' '.join(wires)} *"
        pos += 1
        face_pos.append(pos)
        g += 1
    shell_pos = []
    for i in range(n_pieces):
        members = np.nonzero(label == i)[0]
        faces = " ".join(f"+{N - face_pos[m] + 1} 0" for m in members.tolist())
        closed = 1 if (n_pieces == 1 and desc.is_closed) else 0
        yield f"Sh\n\n1101{closed}00\n{faces} *"
        pos += 1
        shell_pos.append(pos)
    if n_pieces > 1:
        refs = " ".join(f"+{N - sp + 1} 0" for sp in shell_pos)
        yield f"Co\n\n1100000\n{refs} *"
        pos += 1
    yield "\n+1 0\n"


def brep_text(desc, tol: float | None = None) -> str:
    """The shell of ``desc`` in OCCT's BRep text format (``CASCADE Topology V1``)."""
    return "\n".join(brep_lines(desc, tol))


# --------------------------------------------------------------------------- shapes


def shell_from_description(desc, tol: float | None = None):
    """Build a ``Part.Shell`` whose topology and geometry are exactly those of ``desc``.

    Args:
        desc: :class:`lnsurf_cad.faces.ShellDescription`.
        tol: tolerance of vertices, edges and faces (default :func:`default_tolerance`).

    Returns:
        ``Part.Shell`` with one face per description face, in block order, sharing
        edges and vertices as described.

    Raises:
        InputError / ConstructionError: inconsistent or non-finite description, or OCCT
            could not read the shell.
    """
    text = brep_text(desc, tol)
    shape = Part.Shape()
    try:
        shape.importBrepFromString(text, False)
    except TypeError:  # older signature without the progress flag
        shape.importBrepFromString(text)
    if shape.isNull() or shape.ShapeType not in ("Shell", "Compound"):
        raise ConstructionError(f"{desc.name}: FreeCAD could not build the shell")
    shell = shape.Shells[0] if shape.ShapeType == "Shell" else shape
    if len(shell.Faces) != desc.n_faces:
        raise ConstructionError(
            f"{desc.name}: shell has {len(shell.Faces)} faces, description {desc.n_faces}"
        )
    return shell


def polyhedral_volume(desc) -> float:
    """Signed volume of the polyhedron through the loop vertices of the faces (positive
    when x_u × x_v points outwards); cheap, used to orient solids."""
    V = np.asarray(desc.vertices, dtype=float)
    ev = np.asarray(desc.edge_vertices)
    vol = 0.0
    for b in desc.blocks:
        start = np.where(b.loop_forward, ev[b.loop_edges, 0], ev[b.loop_edges, 1])  # (F, L)
        p = V[start]  # (F, L, 3)
        for m in range(1, start.shape[1] - 1):
            vol += float(np.einsum("ij,ij->", p[:, 0], np.cross(p[:, m], p[:, m + 1])))
    return vol / 6.0


def solid_from_shell(shell, desc=None):
    """A valid ``Part.Solid`` bounded by a closed shell, oriented to positive volume.

    Raises:
        ConstructionError: the shell is not closed or no valid solid results.
    """
    if not shell.isClosed():
        raise ConstructionError("cannot make a solid: the shell is not closed")
    outward = None
    if desc is not None:
        vol = polyhedral_volume(desc)
        diag = desc.bbox_diagonal()
        if abs(vol) > 1e-6 * diag**3:
            outward = vol > 0
    solid = Part.Solid(shell)
    if outward is None:
        outward = solid.Volume > 0  # OCCT integration (slow): flat polyhedron
    if not outward:
        solid = Part.Solid(shell.reversed())
    if not solid.isValid():
        raise ConstructionError("the solid bounded by the shell is not valid")
    return solid


def hollow_solid(shell, label, pieces: int):
    """The solid bounded by the closed pieces of ``shell`` (faces in description order,
    ``label`` their piece): piece 0 is the outer shell, the others bound voids
    (``ShellDescription.solid``).  The faces point out of the material already
    (:mod:`lnsurf_cad.ln.thicken`).

    Raises:
        ConstructionError: no valid solid results.
    """
    faces = shell.Faces
    shells = [Part.Shell([f for f, lab in zip(faces, label, strict=True) if lab == i])
              for i in range(pieces)]
    if not all(sh.isClosed() for sh in shells):
        raise ConstructionError("cannot make a hollow solid: a shell is not closed")
    solid = Part.makeSolid(Part.makeCompound(shells))
    if not solid.isValid() or solid.Volume <= 0:
        raise ConstructionError("the hollow solid bounded by the shells is not valid")
    return solid


def shape_from_description(desc, solid: bool = True, tol: float | None = None,
                           check: bool = True):
    """Shell of ``desc``, or the solid it bounds when closed and ``solid`` is True.

    Args:
        check: verify the shell with ``isValid()`` (BRepCheck_Analyzer; about as long as
            building it) and raise ConstructionError if FreeCAD finds it invalid.
    """
    shell = shell_from_description(desc, tol)
    label, pieces = desc.face_components()
    if solid and desc.is_closed and pieces > 1 and getattr(desc, "solid", False):
        return hollow_solid(shell, label, pieces)  # checks the solid
    if solid and desc.is_closed:
        return solid_from_shell(shell, desc)  # checks the solid
    if check and not shell.isValid():
        raise ConstructionError(f"{desc.name}: FreeCAD finds the shell invalid")
    return shell
