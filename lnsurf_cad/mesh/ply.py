"""PLY: reader (own parser: ascii, binary little and big endian) and writer.

Why not a library: trimesh fan-triangulates polygons and moves them after the triangles
(faces get reordered); meshio keeps quads but groups cells by type, which also reorders
faces; neither gives file lines.
"""

from __future__ import annotations

import re
import struct

import numpy as np

from .merge import _finish
from .messages import _err
from .model import Mesh, _polygon_size_problem
from .writing import _atomic_write, _comment_lines, _output_polygons

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip

_STRUCT = {"i1": "b", "u1": "B", "i2": "h", "u2": "H", "i4": "i", "u4": "I", "f4": "f", "f8": "d"}

_PLY_NORMAL_NAMES = (("nx", "ny", "nz"), ("normal_x", "normal_y", "normal_z"))


def _read_ply(path: str, data: bytes, strict: bool = True) -> Mesh:
    if not data.startswith(b"ply"):
        raise _err(path, "not a PLY file (it does not start with 'ply')")
    m = re.search(rb"end_header[ \t]*\r?\n", data)
    if m is None:
        raise _err(path, "PLY header has no 'end_header' line")
    hlines = data[: m.end()].decode("latin-1").splitlines()
    fmt = None
    elements: list = []  # [name, count, props, line]
    for ln, line in enumerate(hlines, 1):
        p = line.split()
        if not p or p[0] in ("ply", "comment", "obj_info", "end_header"):
            continue
        if p[0] == "format" and len(p) >= 2:
            fmt = p[1]
            if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
                raise _err(path, f"line {ln}: unknown PLY format '{fmt}'")
        elif p[0] == "element" and len(p) == 3:
            try:
                elements.append([p[1], int(p[2]), [], ln])
            except ValueError:
                raise _err(path, f"line {ln}: bad element count {p[2]!r}") from None
        elif p[0] == "property" and elements:
            if len(p) == 5 and p[1] == "list" and p[2] in _PLY_TYPES and p[3] in _PLY_TYPES:
                elements[-1][2].append((p[4], _PLY_TYPES[p[2]], _PLY_TYPES[p[3]]))
            elif len(p) == 3 and p[1] in _PLY_TYPES:
                elements[-1][2].append((p[2], _PLY_TYPES[p[1]], None))
            else:
                raise _err(path, f"line {ln}: cannot read PLY property {line.strip()[:60]!r}")
        else:
            raise _err(path, f"line {ln}: unexpected PLY header line {line.strip()[:60]!r}")
    if fmt is None:
        raise _err(path, "PLY header has no 'format' line")
    names = [e[0] for e in elements]
    if "vertex" not in names:
        raise _err(path, "PLY file has no 'vertex' element")
    if fmt == "ascii":
        values, lines_of = _ply_ascii_body(path, data[m.end() :], elements, len(hlines))
    else:
        bo = "<" if fmt == "binary_little_endian" else ">"
        values, lines_of = _ply_binary_body(path, data, m.end(), elements, bo)

    vprops = values["vertex"]
    for c in "xyz":
        if c not in vprops:
            raise _err(path, f"PLY vertex element has no '{c}' property")
    vertices = np.stack([np.asarray(vprops[c], dtype=np.float64) for c in "xyz"], axis=1)
    V = len(vertices)
    normals = None
    for trio in _PLY_NORMAL_NAMES:
        present = [c in vprops for c in trio]
        if all(present):
            normals = np.stack([np.asarray(vprops[c], dtype=np.float64) for c in trio], axis=1)
            break
        if any(present):
            raise _err(path, f"PLY vertex normals incomplete: need all of {', '.join(trio)}")
    vertex_lines = lines_of.get("vertex")

    polys = np.zeros((0, 4), dtype=np.int64)
    sizes = np.zeros(0, dtype=np.int64)
    poly_lines = None
    if "face" in values:
        fprops = values["face"]
        key = next((k for k in ("vertex_indices", "vertex_index") if k in fprops), None)
        if key is None:
            key = next((k for k, v in fprops.items() if isinstance(v, list)), None)
        if key is None:
            raise _err(path, "PLY face element has no vertex index list")
        lists = fprops[key]
        poly_lines = lines_of.get("face")
        sizes = np.array([len(x) for x in lists], dtype=np.int64)
        bad = np.nonzero((sizes < 3) | (sizes > 4))[0]
        if len(bad):
            k = int(bad[0])
            where = f"face {k} (line {poly_lines[k]})" if poly_lines is not None else f"face {k}"
            raise _err(path, f"{where}: {_polygon_size_problem(int(sizes[k]))}")
        polys = np.zeros((len(lists), 4), dtype=np.int64)
        uniform = getattr(lists, "array", None)
        if uniform is not None:
            polys[:, : uniform.shape[1]] = uniform
        else:
            for k in (3, 4):
                sel = np.nonzero(sizes == k)[0]
                if len(sel):
                    polys[sel, :k] = np.array([lists[i] for i in sel], dtype=np.int64)
        bad = (np.arange(4)[None, :] < sizes[:, None]) & ((polys < 0) | (polys >= V))
        if bad.any():
            k = int(np.argmax(bad.any(axis=1)))
            c = int(np.argmax(bad[k]))
            where = f"face {k} (line {poly_lines[k]})" if poly_lines is not None else f"face {k}"
            raise _err(
                path,
                f"{where}: vertex index {int(polys[k, c])} out of range (file has {V} vertices)",
            )
    has_normal = None if normals is None else np.ones(V, dtype=bool)
    return _finish(
        path,
        vertices,
        vertex_lines,
        polys,
        sizes,
        poly_lines,
        normals,
        has_normal,
        vertex_lines if normals is not None else None,
        strict,
    )


class _Lists(list):
    """List of per-record index lists; ``array`` holds them as one 2-D array when all
    records have the same length (fast path), else None."""

    array: np.ndarray | None = None


def _ply_ascii_body(path, body: bytes, elements, n_header_lines):
    lines = body.decode("latin-1").splitlines()
    numbers = [n_header_lines + 1 + i for i in range(len(lines))]
    if any(not s.strip() for s in lines):
        keep = [i for i, s in enumerate(lines) if s.strip()]
        lines = [lines[i] for i in keep]
        numbers = [numbers[i] for i in keep]
    values: dict = {}
    lines_of: dict = {}
    pos = 0
    for name, count, props, hl in elements:
        if pos + count > len(lines):
            raise _err(
                path,
                f"PLY file ends early: element '{name}' (line {hl}) needs {count} lines, "
                f"{len(lines) - pos} left",
            )
        block = lines[pos : pos + count]
        lines_of[name] = np.array(numbers[pos : pos + count], dtype=np.int64)
        out: dict = {}
        if all(p[2] is None for p in props):
            toks = " ".join(block).split()
            arr = None
            if len(toks) == count * len(props):
                try:
                    arr = np.array(toks, dtype=np.float64).reshape(count, len(props))
                except ValueError:
                    arr = None
            if arr is None:
                _ply_ascii_find_bad(path, block, numbers[pos:], len(props), name)
            for j, p in enumerate(props):
                out[p[0]] = arr[:, j]
        else:
            cols: list = [_Lists() if p[2] is not None else [] for p in props]
            for i, s in enumerate(block):
                t = s.split()
                q = 0
                try:
                    for j, p in enumerate(props):
                        if p[2] is None:
                            cols[j].append(float(t[q]))
                            q += 1
                        else:
                            n = int(t[q])
                            if n < 0 or q + 1 + n > len(t):
                                raise ValueError
                            cols[j].append([int(x) for x in t[q + 1 : q + 1 + n]])
                            q += 1 + n
                except (ValueError, IndexError):
                    raise _err(
                        path,
                        f"{name} {i} (line {numbers[pos + i]}): cannot read {s.strip()[:60]!r}",
                    ) from None
            for j, p in enumerate(props):
                out[p[0]] = cols[j] if p[2] is not None else np.array(cols[j])
        values[name] = out
        pos += count
    return values, lines_of


def _ply_ascii_find_bad(path, block, numbers, n, name):
    for i, s in enumerate(block):
        t = s.split()
        try:
            [float(x) for x in t]
            ok = len(t) == n
        except ValueError:
            ok = False
        if not ok:
            raise _err(
                path,
                f"{name} {i} (line {numbers[i]}): expected {n} numbers, got {s.strip()[:60]!r}",
            )
    raise _err(path, f"PLY element '{name}' cannot be read")  # pragma: no cover


def _ply_binary_body(path, data: bytes, pos: int, elements, bo: str):
    values: dict = {}
    for name, count, props, hl in elements:
        out: dict = {}
        if count == 0:
            for p in props:
                out[p[0]] = np.zeros(0) if p[2] is None else _Lists()
            values[name] = out
            continue
        lens: list = []
        q = pos
        try:
            for p in props:  # list lengths of the first record
                if p[2] is None:
                    q += int(p[1][1])
                else:
                    n = int(np.frombuffer(data, bo + p[1], 1, q)[0])
                    lens.append(n)
                    q += int(p[1][1]) + n * int(p[2][1])
        except ValueError:
            raise _err(path, f"PLY file ends early in element '{name}' (line {hl})") from None
        fields = []
        li = iter(lens)
        for j, p in enumerate(props):
            if p[2] is None:
                fields.append((f"p{j}", bo + p[1]))
            else:
                n = next(li)
                fields.append((f"c{j}", bo + p[1]))
                fields.append((f"p{j}", bo + p[2], (n,)))
        dt = np.dtype(fields)
        arr = None
        if pos + count * dt.itemsize <= len(data):
            arr = np.frombuffer(data, dt, count, pos)
            li = iter(lens)
            for j, p in enumerate(props):
                if p[2] is not None and not (arr[f"c{j}"] == next(li)).all():
                    arr = None
                    break
        if arr is not None:
            for j, p in enumerate(props):
                if p[2] is None:
                    out[p[0]] = arr[f"p{j}"]
                else:
                    lst = _Lists(arr[f"p{j}"].tolist())
                    lst.array = arr[f"p{j}"].astype(np.int64)
                    out[p[0]] = lst
            pos += count * dt.itemsize
        else:  # records of different lengths: read them one by one
            cols: list = [_Lists() if p[2] is not None else [] for p in props]
            units = [
                (struct.Struct(bo + _STRUCT[p[1]]), None if p[2] is None else np.dtype(bo + p[2]))
                for p in props
            ]
            try:
                for _ in range(count):
                    for j, (st, it) in enumerate(units):
                        (val,) = st.unpack_from(data, pos)
                        pos += st.size
                        if it is None:
                            cols[j].append(val)
                        else:
                            if val < 0:
                                raise ValueError
                            cols[j].append(np.frombuffer(data, it, val, pos).tolist())
                            pos += val * it.itemsize
            except (struct.error, ValueError):
                raise _err(
                    path, f"PLY file ends early or is corrupt in element '{name}' (line {hl})"
                ) from None
            for j, p in enumerate(props):
                out[p[0]] = np.array(cols[j]) if p[2] is None else cols[j]
        values[name] = out
    return values, {}


def write_ply(
    path, mesh: Mesh, *, binary: bool = True, keep_quads: bool = True, comment: str = ""
) -> None:
    """Write a PLY file with double x y z nx ny nz per vertex and ``vertex_indices`` faces
    (binary little endian by default, or ascii).  Atomic."""
    polys, sizes = _output_polygons(mesh, keep_quads)
    head = ["ply", "format " + ("binary_little_endian 1.0" if binary else "ascii 1.0")]
    head += _comment_lines("comment ", comment)
    head += [f"element vertex {mesh.n_vertices}"]
    head += [f"property double {c}" for c in ("x", "y", "z", "nx", "ny", "nz")]
    head += [f"element face {len(polys)}", "property list uchar int vertex_indices"]
    head += ["end_header"]
    header = ("\n".join(head) + "\n").encode("ascii")
    vn = np.concatenate([mesh.vertices, mesh.normals], axis=1)
    if binary:
        vbytes = vn.astype("<f8").tobytes()
        rec = 1 + 4 * sizes
        offs = np.cumsum(rec) - rec
        buf = np.zeros(int(rec.sum()), dtype=np.uint8)
        buf[offs] = sizes
        ib = polys.astype("<i4").view(np.uint8).reshape(len(polys), 16)
        mask = np.arange(16)[None, :] < 4 * sizes[:, None]
        where = offs[:, None] + 1 + np.arange(16)[None, :]
        buf[where[mask]] = ib[mask]
        payload = header + vbytes + buf.tobytes()
    else:
        lines = [" ".join(repr(x) for x in row) for row in vn.tolist()]
        lines += [
            f"{n} " + " ".join(str(i) for i in row[:n])
            for row, n in zip(polys.tolist(), sizes.tolist(), strict=True)
        ]
        payload = header + ("\n".join(lines) + "\n").encode("ascii")
    _atomic_write(path, payload)
