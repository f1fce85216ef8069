"""Wavefront OBJ: reader (own parser) and writer.

Why not a library: ``trimesh.load(..., process=False, maintain_order=True)`` (trimesh 4)
silently fan-triangulates quads (not along the shorter diagonal, and the quads are lost)
and, when ``f v//vn`` pairs a vertex with a ``vn`` of another index, drops the file's
normal and returns one recomputed from the faces; it cannot tell file lines either.
OBJ is a simple line format, so a careful parser is shorter than the work-arounds.
"""

from __future__ import annotations

import numpy as np

from .merge import _finish
from .messages import _count, _err
from .model import Mesh, _polygon_size_problem
from .tolerances import NORMAL_TOL
from .vectors import _norm, _unit
from .writing import _atomic_write, _comment_lines, _output_polygons


def _decode_text(path: str, data: bytes, what: str) -> str:
    if b"\x00" in data[:65536]:
        raise _err(path, f"not a text {what} file (contains binary data)")
    try:
        return data.decode("utf-8-sig")  # also drops a byte-order mark
    except UnicodeDecodeError:
        return data.decode("latin-1")


_NOT_SLASH = str.maketrans("", "", "0123456789+-")


def _fromstring(text: str, dtype) -> np.ndarray | None:
    """Fast whitespace-separated number parsing; None when anything cannot be read."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            return np.fromstring(text, dtype=dtype, sep=" ")
        except Exception:  # malformed text: the caller falls back to careful parsing
            return None


def _obj_bodies(lines: list[str], idx: np.ndarray, skip: int) -> list[str]:
    """Text after the keyword (``skip`` characters) of the given lines, without comments."""
    out = [lines[i][skip:] for i in idx.tolist()]
    if any("#" in b for b in out):
        out = [b.split("#", 1)[0] for b in out]
    return out


def _obj_vectors(path: str, bodies: list[str], numbers: np.ndarray, kw: str) -> np.ndarray:
    """(n, 3) floats of 'v' or 'vn' lines (extra values such as w or colours ignored)."""
    n = len(bodies)
    if n == 0:
        return np.zeros((0, 3))
    counts = np.fromiter(map(len, map(str.split, bodies)), dtype=np.int64, count=n)
    if counts[0] >= 3 and (counts == counts[0]).all():
        arr = _fromstring(" ".join(bodies), np.float64)
        if arr is not None and arr.size == n * counts[0]:
            return np.ascontiguousarray(arr.reshape(n, counts[0])[:, :3])
    out = np.empty((n, 3))
    for k, b in enumerate(bodies):  # careful path: find and name the bad line
        p = b.split()
        try:
            if len(p) < 3:
                raise ValueError
            out[k] = (float(p[0]), float(p[1]), float(p[2]))
        except ValueError:
            raise _err(
                path, f"line {numbers[k]}: '{kw}' needs 3 numbers, got {b.strip()[:60]!r}"
            ) from None
    return out


def _obj_corners(path: str, bodies: list[str], numbers: np.ndarray):
    """Raw OBJ corner indices of the 'f' lines: sizes (P,), v (C,), vn (C,), has_vn (C,)."""
    P = len(bodies)
    sizes = np.fromiter(map(len, map(str.split, bodies)), dtype=np.int64, count=P)
    bad = np.nonzero((sizes < 3) | (sizes > 4))[0]
    if len(bad):
        k = int(bad[0])
        raise _err(path, f"face {k} (line {numbers[k]}): {_polygon_size_problem(int(sizes[k]))}")
    C = int(sizes.sum())
    if P:
        # fast path: every corner written the same way (v, v/vt, v//vn or v/vt/vn)
        first = bodies[0].split()[0]
        pattern = first.translate(_NOT_SLASH)
        joined = " ".join(bodies)
        if pattern == "":
            same, cols, text = "/" not in joined, 1, joined
        elif pattern == "/":
            same, cols, text = True, 2, joined.replace("/", " ")
        elif pattern == "//" and "//" in first:
            same, cols, text = True, 2, joined.replace("//", " ")
        elif pattern == "//":
            same, cols, text = True, 3, joined.replace("/", " ")
        else:
            same, cols, text = False, 0, ""
        if same and pattern:
            same = set(joined.translate(_NOT_SLASH).split()) == {pattern}
        if same:
            nums = _fromstring(text, np.int64)
            if nums is not None and nums.size == C * cols:
                nums = nums.reshape(C, cols)
                with_vn = pattern == "//"
                vn = nums[:, -1] if with_vn else np.zeros(C, dtype=np.int64)
                return sizes, nums[:, 0].copy(), vn, np.full(C, with_vn)
    v = np.zeros(C, dtype=np.int64)
    vn = np.zeros(C, dtype=np.int64)
    has = np.zeros(C, dtype=bool)
    c = 0
    for k, b in enumerate(bodies):  # careful path: any mix of corner forms, exact errors
        for tok in b.split():
            parts = tok.split("/")
            try:
                if len(parts) > 3:
                    raise ValueError
                v[c] = int(parts[0])
                if len(parts) == 3 and parts[2]:
                    vn[c] = int(parts[2])
                    has[c] = True
                if len(parts) >= 2 and parts[1]:
                    int(parts[1])  # texture index: checked, not used
            except ValueError:
                raise _err(
                    path, f"face {k} (line {numbers[k]}): cannot read corner {tok[:40]!r}"
                ) from None
            c += 1
    return sizes, v, vn, has


def _obj_resolve(path, raw, defined_before, total, face_of, numbers, what, mask=None):
    """OBJ indices (1-based, negative = relative) -> 0-based; errors name face and line."""
    out = np.where(raw > 0, raw - 1, defined_before + raw)
    sel = np.ones(len(raw), dtype=bool) if mask is None else mask
    bad = sel & ((raw == 0) | (out < 0) | (out >= total))
    if bad.any():
        c = int(np.argmax(bad))
        k = int(face_of[c])
        r = int(raw[c])
        if r == 0:
            why = "is invalid (OBJ indices start at 1)"
        elif r < 0:
            why = f"out of range (only {_count(int(defined_before[c]), what)} before it)"
        else:
            why = f"out of range (file has {_count(total, what)})"
        raise _err(path, f"face {k} (line {numbers[k]}): {what} index {r} {why}")
    return out


def _read_obj(path: str, data: bytes, strict: bool = True) -> Mesh:
    text = _decode_text(path, data, "OBJ")
    lines = text.splitlines()
    line_no = None
    if "\\\n" in text or "\\\r" in text or text.endswith("\\"):
        # line continuations: join the lines, number them by their first line
        joined: list[str] = []
        line_no = []
        pending = None
        for i, s in enumerate(lines):
            if pending is not None:
                s = pending[1] + " " + s
                start = pending[0]
            else:
                start = i + 1
            if s.endswith("\\"):
                pending = (start, s[:-1])
                continue
            pending = None
            joined.append(s)
            line_no.append(start)
        if pending is not None:
            joined.append(pending[1])
            line_no.append(pending[0])
        lines = joined
    if "\n " in text or "\n\t" in text or text[:1] in (" ", "\t"):
        lines = [s.lstrip() for s in lines]
    # classify lines by their first two characters (vectorised)
    heads = np.array([s[:2] for s in lines], dtype="<U2")
    is_v = (heads == "v ") | (heads == "v\t") | (heads == "v")
    is_vn = heads == "vn"
    is_f = (heads == "f ") | (heads == "f\t") | (heads == "f")
    del heads
    # vt, vp, g, o, s, usemtl, mtllib, l, p, comments ...: not needed, ignored
    vidx = np.nonzero(is_v)[0]
    nidx = np.nonzero(is_vn)[0]
    fidx = np.nonzero(is_f)[0]
    fnv = (np.cumsum(is_v) - is_v)[fidx]  # vertices defined before each face
    fnn = (np.cumsum(is_vn) - is_vn)[fidx]
    nums = np.arange(1, len(lines) + 1) if line_no is None else np.asarray(line_no)
    vlines, vnlines, flines = nums[vidx], nums[nidx], nums[fidx]
    vertices = _obj_vectors(path, _obj_bodies(lines, vidx, 1), vlines, "v")
    vn_arr = _obj_vectors(path, _obj_bodies(lines, nidx, 2), vnlines, "vn")
    sizes, raw_v, raw_n, has_n = _obj_corners(path, _obj_bodies(lines, fidx, 1), flines)
    del lines
    V, N = len(vertices), len(vn_arr)
    face_of = np.repeat(np.arange(len(sizes)), sizes)
    cv = _obj_resolve(path, raw_v, fnv[face_of], V, face_of, flines, "vertex")
    cn = _obj_resolve(
        path,
        raw_n,
        fnn[face_of],
        N,
        face_of,
        flines,
        "normal",
        mask=has_n,
    )
    cn[~has_n] = -1
    polys = np.zeros((len(sizes), 4), dtype=np.int64)
    cols = np.arange(len(cv)) - np.repeat(np.cumsum(sizes) - sizes, sizes)
    polys[face_of, cols] = cv

    normals = None
    has_normal = None
    normal_lines = None
    if has_n.any() and not strict:
        # per-corner normals: one vertex per distinct (v, unit vn) pair; vertices at one
        # position with different normals are a crease, joined by lnsurf_cad.mesh.clean
        vertices, vlines, polys, cv, cn = _split_by_corner_normals(
            vertices, vlines, polys, face_of, cols, cv, cn, has_n, vn_arr
        )
        V = len(vertices)
    if has_n.any():
        sel = np.nonzero(has_n)[0]
        sv, sn = cv[sel], cn[sel]
        uv, first = np.unique(sv, return_index=True)
        vnidx = np.full(V, -1, dtype=np.int64)
        vnidx[uv] = sn[first]
        with np.errstate(invalid="ignore"):
            un = _unit(vn_arr)
            diff = (sn != vnidx[sv]) & (_norm(un[sn] - un[vnidx[sv]]) > NORMAL_TOL)
        if strict and diff.any():
            c = int(np.argmax(diff))
            vtx = int(sv[c])
            c0 = int(sel[first[np.searchsorted(uv, vtx)]])
            k0, k1 = int(face_of[c0]), int(face_of[sel[c]])
            a, b = int(vnidx[vtx]), int(sn[c])
            raise _err(
                path,
                f"vertex {vtx} (line {vlines[vtx]}) has different normals in different faces: "
                f"normal {a + 1} (line {vnlines[a]}) in face {k0} (line {flines[k0]}) and "
                f"normal {b + 1} (line {vnlines[b]}) in face {k1} (line {flines[k1]})",
            )
        used = np.zeros(V, dtype=bool)
        used[cv] = True
        missing = used & (vnidx < 0)
        if missing.any():
            vtx = int(np.argmax(missing))
            raise _err(
                path,
                f"vertex {vtx} (line {vlines[vtx]}) has no normal although the file gives "
                f"'vn' normals for other vertices",
            )
        has_normal = vnidx >= 0
        normals = np.zeros((V, 3))
        normals[has_normal] = vn_arr[vnidx[has_normal]]
        normal_lines = np.zeros(V, dtype=np.int64)
        normal_lines[has_normal] = vnlines[vnidx[has_normal]]
    return _finish(path, vertices, vlines, polys, sizes, flines, normals, has_normal, normal_lines,
                   strict)


def _split_by_corner_normals(vertices, vlines, polys, face_of, cols, cv, cn, has_n, vn_arr):
    """Give every corner whose normal differs from the vertex's first one its own copy of
    the vertex (same position and file line), one copy per distinct unit normal."""
    with np.errstate(invalid="ignore"):
        un = np.nan_to_num(_unit(vn_arr))
    q = np.round(un / NORMAL_TOL).astype(np.int64)
    key = np.concatenate([cv[:, None], np.where(has_n[:, None], q[np.maximum(cn, 0)], 0)], axis=1)
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inv = inv.reshape(-1)
    owner = cv[first]  # vertex each (v, normal) pair belongs to
    # the pair used first keeps the vertex index; the other pairs become new vertices,
    # numbered in the order of their first use
    by_owner = np.lexsort((first, owner))
    primary = np.zeros(len(first), dtype=bool)
    primary[by_owner[np.r_[True, owner[by_owner][1:] != owner[by_owner][:-1]]]] = True
    if primary.all():
        return vertices, vlines, polys, cv, cn
    extra_pairs = np.nonzero(~primary)[0]
    extra_pairs = extra_pairs[np.argsort(first[extra_pairs], kind="stable")]
    new_index = owner.copy()
    new_index[extra_pairs] = len(vertices) + np.arange(len(extra_pairs))
    extra = owner[extra_pairs]
    vertices = np.concatenate([vertices, vertices[extra]])
    vlines = np.concatenate([vlines, vlines[extra]])
    cv = new_index[inv]
    polys = polys.copy()
    polys[face_of, cols] = cv
    return vertices, vlines, polys, cv, cn


def write_obj(path, mesh: Mesh, *, keep_quads: bool = True, comment: str = "") -> None:
    """Write ``v``, ``vn`` (one per vertex, same index) and ``f a//a b//b c//c`` lines,
    with exact (shortest round-trip) numbers; quads of the input are written as quads when
    ``keep_quads``.  Atomic: a temporary file is renamed over ``path``."""
    out = _comment_lines("# ", comment)
    out += [f"v {x!r} {y!r} {z!r}" for x, y, z in mesh.vertices.tolist()]
    out += [f"vn {x!r} {y!r} {z!r}" for x, y, z in mesh.normals.tolist()]
    polys, sizes = _output_polygons(mesh, keep_quads)
    p1 = (polys + 1).tolist()
    for row, n in zip(p1, sizes.tolist(), strict=True):
        out.append("f " + " ".join(f"{i}//{i}" for i in row[:n]))
    _atomic_write(path, ("\n".join(out) + "\n").encode("utf-8"))
