"""Checking a mesh for the LN construction: :func:`validate_mesh`.

Errors name the vertex, face or edge and its file line (:class:`_Where`); what can be
fixed safely (face orientation, normal length) is fixed and noted.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .messages import _count, _err, _fmt_vec
from .model import Mesh
from .normals import NOTE_ESTIMATED, estimate_normals
from .tolerances import AREA_TOL, PARALLEL_TOL, ZERO_NORMAL
from .topology import _interior_pairs, _relative_orientation, mesh_edges
from .vectors import _cross, _norm, _unit


class _Where:
    """Formats 'vertex 3 (line 4)' / 'face 7 (line 20)' with whatever line info exists."""

    def __init__(self, mesh: Mesh):
        self.fl = mesh.face_lines
        self.vl = mesh.vertex_lines
        self.nl = mesh.normal_lines

    @staticmethod
    def _line(lines, i) -> int:
        if lines is None or i < 0 or i >= len(lines):
            return 0
        return int(lines[i])

    def v(self, i: int) -> str:
        ln = self._line(self.vl, i)
        return f"vertex {i} (line {ln})" if ln > 0 else f"vertex {i}"

    def vn(self, i: int) -> str:
        ln, nl = self._line(self.vl, i), self._line(self.nl, i)
        extra = [f"line {ln}"] if ln > 0 else []
        if nl > 0 and nl != ln:
            extra.append(f"normal line {nl}")
        return f"vertex {i} ({', '.join(extra)})" if extra else f"vertex {i}"

    def f(self, i: int) -> str:
        ln = self._line(self.fl, i)
        return f"face {i} (line {ln})" if ln > 0 else f"face {i}"

    def e(self, a: int, b: int) -> str:
        la, lb = self._line(self.vl, a), self._line(self.vl, b)
        if la > 0 and lb > 0:
            return f"edge ({a}, {b}) (vertex lines {la}, {lb})"
        return f"edge ({a}, {b})"


def validate_mesh(mesh: Mesh) -> Mesh:
    """Check a mesh for the LN construction and return a cleaned copy.

    Raises InputError (one line, naming vertex/face/edge and file line) for: empty mesh,
    non-finite coordinates or normals, zero normals, face indices out of range, repeated
    vertices in a face, zero-area faces, duplicated faces, non-manifold edges (3+ faces),
    non-orientable components, edges whose vertex normals are parallel while the edge is
    not perpendicular to them (no LN boundary curve, Jüttler–Sampoli Lemma 5), and vertex
    normals more than 90° from every adjacent face normal.

    Fixes, with a note: normals normalised; faces re-oriented consistently within each
    connected component (breadth-first from the component's first face), then each
    component turned to agree with the vertex normals (majority of faces), or — for
    estimated normals — closed components turned outward and normals re-estimated.
    Vertices used by no face are kept (indices stay stable) and noted.
    """
    src = mesh.source
    w = _Where(mesh)
    V, F = mesh.n_vertices, mesh.n_faces
    if V == 0:
        raise _err(src, "mesh is empty: no vertices")
    if F == 0:
        raise _err(src, "mesh is empty: no faces")
    verts, faces = mesh.vertices, mesh.faces
    notes = list(mesh.notes)

    bad = ~np.isfinite(verts).all(axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise _err(src, f"{w.v(i)}: coordinate is not finite {_fmt_vec(verts[i])}")
    bad = (faces < 0) | (faces >= V)
    if bad.any():
        f = int(np.argmax(bad.any(axis=1)))
        k = int(np.argmax(bad[f]))
        raise _err(
            src, f"{w.f(f)}: vertex index {int(faces[f, k])} out of range (mesh has {V} vertices)"
        )
    used = np.bincount(faces.ravel(), minlength=V) > 0

    # normals: finite, non-zero, unit
    if mesh.normals_estimated:
        normals = mesh.normals
    else:
        raw = mesh.normals
        fin = np.isfinite(raw).all(axis=1)
        bad = used & ~fin
        if bad.any():
            i = int(np.argmax(bad))
            raise _err(src, f"{w.vn(i)}: normal is not finite {_fmt_vec(raw[i])}")
        with np.errstate(invalid="ignore", over="ignore"):
            length = _norm(np.where(fin[:, None], raw, 0.0))
        bad = used & (length < ZERO_NORMAL)
        if bad.any():
            i = int(np.argmax(bad))
            raise _err(src, f"{w.vn(i)}: zero-length normal {_fmt_vec(raw[i])}")
        normals = _unit(np.where(fin[:, None], raw, 0.0), ZERO_NORMAL)
        # normals that are unit up to rounding are kept bit-exact (exact input stays exact)
        exact = fin & (np.abs(length - 1.0) <= 4 * np.finfo(float).eps)
        normals[exact] = raw[exact]
        k = int(np.count_nonzero(used & (np.abs(length - 1.0) > 1e-6)))
        if k:
            _add_note(notes, f"{_count(k, 'normal')} not of unit length, normalised")

    # degenerate and duplicated faces
    f0, f1, f2 = faces[:, 0], faces[:, 1], faces[:, 2]
    rep = (f0 == f1) | (f1 == f2) | (f2 == f0)
    if rep.any():
        f = int(np.argmax(rep))
        r = int(faces[f, 1] if faces[f, 1] in (faces[f, 0], faces[f, 2]) else faces[f, 0])
        raise _err(src, f"{w.f(f)}: vertex {r} appears twice (degenerate triangle)")
    uv = verts[used]
    diag = float(np.linalg.norm(uv.max(axis=0) - uv.min(axis=0)))
    p0 = verts[f0]
    cross = _cross(verts[f1] - p0, verts[f2] - p0)
    area = 0.5 * _norm(cross)
    bad = area <= AREA_TOL * diag * diag
    if bad.any():
        f = int(np.argmax(bad))
        a, b, c = (int(x) for x in faces[f])
        raise _err(
            src,
            f"{w.f(f)}: zero area (degenerate triangle with vertices {a}, {b}, {c}; "
            f"area {area[f]:.3g}, model size {diag:.6g})",
        )
    srt = np.sort(faces, axis=1)
    order = np.lexsort((srt[:, 2], srt[:, 1], srt[:, 0]))
    s = srt[order]
    dup = np.nonzero((s[1:] == s[:-1]).all(axis=1))[0]
    if len(dup):
        i, j = sorted((int(order[dup[0]]), int(order[dup[0] + 1])))
        raise _err(src, f"{w.f(j)} has the same three vertices as {w.f(i)} (duplicate face)")

    # topology
    edges, face_edges, forward, counts = mesh_edges(faces)
    bad = np.nonzero(counts >= 3)[0]
    if len(bad):
        e = int(bad[0])
        on = np.nonzero((face_edges == e).any(axis=1))[0]
        listed = ", ".join(w.f(int(x)) for x in on[:4]) + (", ..." if len(on) > 4 else "")
        a, b = (int(x) for x in edges[e])
        raise _err(
            src, f"{w.e(a, b)} is shared by {int(counts[e])} faces: {listed} (non-manifold edge)"
        )

    # orientation: consistent per component, then agreeing with the normals
    e2, g1, g2, same = _interior_pairs(face_edges, forward, counts)
    flip, root, bad_pair = _relative_orientation(F, g1, g2, same)
    if bad_pair >= 0:
        a, b = (int(x) for x in edges[e2[bad_pair]])
        raise _err(
            src,
            f"mesh is not orientable (Möbius-like): {w.f(int(g1[bad_pair]))} and "
            f"{w.f(int(g2[bad_pair]))} cannot be oriented consistently across {w.e(a, b)}",
        )
    sign = np.where(flip, -1.0, 1.0)
    if mesh.normals_estimated:
        # closed components outward (positive enclosed volume); open ones keep the
        # orientation of their first face
        vol = sign * np.einsum("ij,ij->i", p0, _cross(verts[f1], verts[f2]))
        open_face = (counts[face_edges] != 2).any(axis=1)
        n_open = np.bincount(root, weights=open_face, minlength=F)
        vol_c = np.bincount(root, weights=vol, minlength=F)
        comp_flip = (n_open == 0) & (vol_c < 0)
    else:
        score = sign * np.einsum("ij,ij->i", cross, normals[f0] + normals[f1] + normals[f2])
        pos = np.bincount(root, weights=score > 0, minlength=F)
        neg = np.bincount(root, weights=score < 0, minlength=F)
        comp_flip = neg > pos
    final = flip ^ comp_flip[root]
    quads = mesh.quads
    if final.any():
        faces = faces.copy()
        faces[final] = faces[final][:, [0, 2, 1]]
        cross[final] *= -1.0
        _add_note(notes, f"{_count(int(final.sum()), 'face')} re-oriented consistently")
        if quads is not None and mesh.face_quads is not None:
            fq = mesh.face_quads
            qflip = np.zeros(len(quads), dtype=bool)
            qflip[fq[final & (fq >= 0)]] = True
            if qflip.any():
                quads = quads.copy()
                quads[qflip] = quads[qflip][:, ::-1]

    if mesh.normals_estimated:
        normals = estimate_normals(verts, faces)
        bad = used & (_norm(normals) == 0)
        if bad.any():
            i = int(np.argmax(bad))
            raise _err(src, f"{w.v(i)}: estimated normal is zero (its faces cancel out)")
        _add_note(notes, NOTE_ESTIMATED)

    # every vertex normal within 90 degrees of at least one adjacent face normal
    fn = _unit(cross)
    dots = np.einsum("fkj,fj->fk", normals[faces], fn)
    ok = np.bincount(faces.ravel(), weights=(dots >= 0).ravel(), minlength=V)
    bad = used & (ok == 0)
    if bad.any():
        i = int(np.argmax(bad))
        nf = int(np.count_nonzero(faces == i))
        raise _err(
            src,
            f"{w.vn(i)}: normal {_fmt_vec(normals[i])} points against all {nf} adjacent "
            f"faces (more than 90° from every face normal)",
        )

    # Jüttler–Sampoli Lemma 5: parallel normals need an edge perpendicular to them
    na, nb = normals[edges[:, 0]], normals[edges[:, 1]]
    d = verts[edges[:, 1]] - verts[edges[:, 0]]
    sin = _norm(_cross(na, nb))
    bad = (sin < PARALLEL_TOL) & (np.abs(np.einsum("ij,ij->i", d, na)) > PARALLEL_TOL * _norm(d))
    if bad.any():
        e = int(np.argmax(bad))
        a, b = (int(x) for x in edges[e])
        raise _err(
            src,
            f"{w.e(a, b)}: the vertex normals are parallel but the edge is not perpendicular "
            f"to them, so no LN boundary curve exists (Jüttler–Sampoli Lemma 5)",
        )

    k = int(V - np.count_nonzero(used))
    if k:
        _add_note(notes, f"{_count(k, 'unused vertex')} ignored")
    return replace(mesh, faces=faces, normals=normals, quads=quads, notes=tuple(notes),
                   cleaned=True)


def _add_note(notes: list[str], note: str) -> None:
    if note not in notes:
        notes.append(note)
