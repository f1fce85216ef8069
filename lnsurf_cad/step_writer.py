"""Kernel-neutral STEP (AP214) writer for :class:`~lnsurf_cad.faces.ShellDescription`.

Writes the plain shell description directly as ISO 10303-21 text, without OCCT: one
PRODUCT (named ``desc.name``) per description, a MANIFOLD_SURFACE_SHAPE_REPRESENTATION
holding a SHELL_BASED_SURFACE_MODEL with one OPEN_SHELL or CLOSED_SHELL of
ADVANCED_FACEs on B-spline surfaces (rational surfaces as the usual complex entity).
Topology is written as described: one VERTEX_POINT per vertex, one EDGE_CURVE per
non-degenerate edge, shared by the faces that use it, as a SURFACE_CURVE carrying its
pcurves on those faces (the straight uv segments of the description, same parameter as
the 3D curve).  Degenerate edges (collapsed sides) are left out of the loops (readers such
as OCCT add degenerated edges themselves, from the gap the pcurves leave in the uv loop).
Without the pcurves OCCT's reader projects the edges onto the faces itself, and that fails
at collapsed corners: about 0.4 % of the offset faces came back invalid.

Numbers are written with 17 significant digits, correctly rounded, so every double reads
back exactly.  All text is built with numpy as fixed-width byte matrices (one row per
entity, unused positions filled with a pad byte that is squeezed out at the end), so a
60,000-face shell takes seconds, not minutes.  Only numpy is needed: this module also runs
inside FreeCAD's Python, where OCP is not available.
"""

from __future__ import annotations

import contextlib
import gzip
import os
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np

from .atomic import atomic_output
from .errors import InputError
from .faces import FaceBlock, ShellDescription
from .step_fragment import StepFaces

__all__ = ["write_step_native"]

_SCHEMAS = {
    "AP214": (
        "AUTOMOTIVE_DESIGN { 1 0 10303 214 1 1 1 1 }",
        "APPLICATION_CONTEXT('core data for automotive mechanical design processes')",
        "APPLICATION_PROTOCOL_DEFINITION('international standard','automotive_design',"
        "2000,#1)",
    ),
    "AP242": (
        "AP242_MANAGED_MODEL_BASED_3D_ENGINEERING_MIM_LF { 1 0 10303 442 1 1 4 }",
        "APPLICATION_CONTEXT('managed model based 3d engineering')",
        "APPLICATION_PROTOCOL_DEFINITION('international standard',"
        "'ap242_managed_model_based_3d_engineering',2011,#1)",
    ),
}

_PAD = 0  # filler byte of the text matrices, removed before writing
_CHUNK_BYTES = 1 << 23  # size of the text matrices built at once

# ---------------------------------------------------------------------------------------
# Number formatting (vectorised)
# ---------------------------------------------------------------------------------------

# x87 extended precision (64-bit mantissa) or better makes x * 10**k accurate enough to
# round to 17 digits correctly; otherwise (e.g. Windows, where longdouble is double) the
# digits come from Python's correctly rounded '%.16e'.
_LONGDOUBLE_OK = np.finfo(np.longdouble).nmant >= 63
_POW10_OFFSET = 400
_POW10 = (
    np.power(np.longdouble(10), np.arange(-_POW10_OFFSET, _POW10_OFFSET).astype(np.longdouble))
    if _LONGDOUBLE_OK
    else None
)
_E16 = 10**16


def _scaled(a: np.ndarray, e: np.ndarray) -> np.ndarray:
    """round(a * 10**(16 - e)) as int64 (17-digit mantissa for a in [10**e, 10**(e+1)))."""
    return np.rint(a.astype(np.longdouble) * _POW10[16 - e + _POW10_OFFSET]).astype(np.int64)


def _mantissa_exponent(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """17-digit decimal mantissa m (10**16 <= m < 10**17, or 0) and exponent e of |x|."""
    a = np.abs(x)
    nz = a > 0
    e = np.zeros(a.shape, np.int64)
    if not _LONGDOUBLE_OK:
        text = [f"{v:.16e}" for v in a.tolist()]  # d.dddddddddddddddde+XX
        m = np.array([int(t[0] + t[2:18]) for t in text], np.int64)
        e = np.array([int(t[19:]) for t in text], np.int64)
        return np.where(nz, m, 0), np.where(nz, e, 0)
    e[nz] = np.floor(np.log10(a[nz])).astype(np.int64)
    m = _scaled(a, e)
    hi = m >= 10 * _E16
    if hi.any():
        e[hi] += 1
        m[hi] = _scaled(a[hi], e[hi])
    lo = nz & (m < _E16)
    if lo.any():
        e[lo] -= 1
        m[lo] = _scaled(a[lo], e[lo])
    return m, e


# ASCII digits of 0..9999 (4 bytes each, as one uint32 per number).
_DIG4 = np.frombuffer("".join(f"{i:04d}" for i in range(10000)).encode(), np.uint32)


def _digits(a: np.ndarray, ndig: int) -> np.ndarray:
    """ASCII digits (with leading zeros) of non-negative a < 10**ndig: (n,) -> (n, ndig).

    Four digits at a time through a table: few integer divisions, one gather each."""
    nq = -(-ndig // 4)
    out = np.empty((len(a), nq), np.uint32)
    q = a
    for j in range(nq - 1, -1, -1):
        q_next = q // 10000
        out[:, j] = _DIG4[q - 10000 * q_next]
        q = q_next
    return out.view(np.uint8).reshape(len(a), 4 * nq)[:, 4 * nq - ndig:]


def _exp_table() -> np.ndarray:
    """Exponent suffix (``E-12``, nothing for 0) of exponents -400..399, 5 bytes each."""
    tab = np.zeros((2 * _POW10_OFFSET, 5), np.uint8)
    for i in range(2 * _POW10_OFFSET):
        e = i - _POW10_OFFSET
        text = f"E{e}".encode() if e else b""
        tab[i, : len(text)] = np.frombuffer(text, np.uint8)
    return tab


_EXP = _exp_table()


#: significant digits of the REAL values being written (``write_step_native(digits=)``);
#: set under _WRITE_LOCK for the whole write, read by the rendering threads
_PRECISION = [17]
_WRITE_LOCK = threading.Lock()
COMPRESSED_SUFFIXES = (".stpz",)  # gzip-compressed STEP (FreeCAD and OCCT-based readers)


def _round_mantissa(m: np.ndarray, e: np.ndarray, digits: int):
    """17-digit mantissas rounded (half up) to ``digits`` significant digits, still as
    17-digit mantissas (the trailing zeros are dropped when the text is made)."""
    q = 10 ** (17 - digits)
    r = (m + q // 2) // q * q
    over = r >= 10 * _E16  # 9.99.. rounded up to 10.0
    r = np.where(over, _E16, r)
    return r, np.where(over & (m > 0), e + 1, e)


def rounding_error(values: np.ndarray, digits: int) -> float:
    """Largest |x − x rounded to ``digits`` significant digits| over ``values`` (the change
    the file makes to them), computed with the writer's own rounding."""
    x = np.asarray(values, dtype=np.float64).reshape(-1)
    if digits >= 17 or len(x) == 0:
        return 0.0
    m, e = _mantissa_exponent(x)
    r, e2 = _round_mantissa(m, e, digits)
    back = r.astype(np.float64) * np.power(10.0, (e2 - 16).astype(np.float64))
    return float(np.abs(np.abs(x) - back).max())


def description_rounding_error(descriptions, digits: int) -> float:
    """Largest change of a vertex, edge pole or face pole coordinate of the bodies when
    written with ``digits`` significant digits, over every such number (polynomial faces
    move by at most this much; rational faces also by their weights' rounding)."""
    if digits >= 17:
        return 0.0
    worst = 0.0
    for d in descriptions:
        for a in [d.vertices, d.edge_poles] + [b.poles for b in d.blocks]:
            flat = np.asarray(a, dtype=np.float64).reshape(-1)
            for lo in range(0, len(flat), 1 << 20):  # bounded working memory
                worst = max(worst, rounding_error(flat[lo:lo + (1 << 20)], digits))
    return worst


def _real_field(x: np.ndarray) -> np.ndarray:
    """STEP REAL text of each value, as a (..., 24) uint8 matrix padded with _PAD.

    Form ``-d.ddddddddddddddddE-ddd``: 17 significant digits, correctly rounded (so the
    double reads back exactly), trailing mantissa zeros dropped, no exponent when it is 0
    (``1.``, ``2.5E-1``, ``-1.2345678901234567E2``).
    """
    x = np.asarray(x, dtype=np.float64)
    shape = x.shape
    x = x.reshape(-1)
    n = len(x)
    m, e = _mantissa_exponent(x)
    if _PRECISION[0] < 17:
        m, e = _round_mantissa(m, e, _PRECISION[0])
    first = m // 10**16
    rest = m - first * 10**16
    out = np.empty((n, 24), np.uint8)
    out[:, 0] = np.where(np.signbit(x) & (m != 0), ord("-"), _PAD)
    out[:, 1] = first + 48
    out[:, 2] = ord(".")
    frac = out[:, 3:19]
    frac[...] = _digits(rest, 16)
    # Trailing zeros -> _PAD, following the (quickly shrinking) set of rows still in zeros.
    rows = np.flatnonzero(frac[:, 15] == 48)
    for j in range(15, -1, -1):
        if j < 15:
            rows = rows[frac[rows, j] == 48]
        if len(rows) == 0:
            break
        frac[rows, j] = _PAD
    out[:, 19:24] = _EXP[e + _POW10_OFFSET]
    return out.reshape(shape + (24,))


def _int_field(a: np.ndarray) -> np.ndarray:
    """Decimal text of non-negative integers, (..., W) uint8 padded with _PAD."""
    a = np.asarray(a, dtype=np.int64)
    shape = a.shape
    a = a.reshape(-1)
    width = len(str(int(a.max()))) if a.size else 1
    out = np.ascontiguousarray(_digits(a, width))
    if width > 1:
        lead = a[:, None] < 10 ** np.arange(width - 1, 0, -1, dtype=np.int64)
        out[:, : width - 1][lead] = _PAD
    return out.reshape(shape + (width,))


def _real_str(x: np.ndarray) -> list[str]:
    """STEP REAL strings of a small array (knots, uncertainty)."""
    rows = _real_field(np.asarray(x, dtype=np.float64).reshape(-1))
    return [r[r != _PAD].tobytes().decode("ascii") for r in rows]


def _const(text: bytes | str, n: int) -> np.ndarray:
    if isinstance(text, str):
        text = text.encode("ascii")
    return np.broadcast_to(np.frombuffer(text, np.uint8), (n, len(text)))


def _seq(fields: np.ndarray, prefixes: Sequence[bytes], seps: Sequence[bytes]) -> np.ndarray:
    """Rows of k fields, each with its own prefix and separator: (n, k, w) -> (n, k*...)."""
    n, k, _ = fields.shape
    wp = max(len(p) for p in prefixes)
    ws = max(len(s) for s in seps)
    pre = np.full((k, wp), _PAD, np.uint8)
    sep = np.full((k, ws), _PAD, np.uint8)
    for i in range(k):
        pre[i, : len(prefixes[i])] = np.frombuffer(prefixes[i], np.uint8)
        sep[i, : len(seps[i])] = np.frombuffer(seps[i], np.uint8)
    parts = [np.broadcast_to(pre, (n, k, wp)), fields, np.broadcast_to(sep, (n, k, ws))]
    return np.concatenate(parts, axis=2).reshape(n, -1)


def _grid_affixes(nu: int, nv: int, ref: bool) -> tuple[list[bytes], list[bytes]]:
    """Prefixes/separators writing nu x nv fields as ``((a,b,...),\\n(c,...))`` minus the
    outer parentheses."""
    mark = b"#" if ref else b""
    prefixes, seps = [], []
    for i in range(nu):
        for j in range(nv):
            prefixes.append((b"(" if j == 0 else b"") + mark)
            if j < nv - 1:
                seps.append(b",")
            else:
                seps.append(b")" + (b",\n" if i < nu - 1 else b""))
    return prefixes, seps


def _list_affixes(k: int, ref: bool) -> tuple[list[bytes], list[bytes]]:
    mark = b"#" if ref else b""
    return [mark] * k, [b","] * (k - 1) + [b""]


# ---------------------------------------------------------------------------------------
# Writing
# ---------------------------------------------------------------------------------------


def _render(pieces: list[np.ndarray]) -> bytes:
    text = np.concatenate([np.ascontiguousarray(p) for p in pieces], axis=1)
    return text[text != _PAD].tobytes()


class _Out:
    """The output file, with text chunks rendered by worker threads (numpy releases the
    GIL) and written in order while the next ones are being built."""

    def __init__(self, f, workers: int, progress=None, expected: float = 0.0) -> None:
        self.f = f
        self.pool = ThreadPoolExecutor(workers) if workers > 1 else None
        self.depth = 2 * workers
        self.pending: deque[Future] = deque()
        self.progress = progress  # callable(fraction) or None
        self.expected = max(float(expected), 1.0)  # estimated bytes of the whole file
        self.written = 0

    def _put(self, data: bytes) -> None:
        self.f.write(data)
        if self.progress is not None:
            self.written += len(data)
            self.progress(min(0.99, self.written / self.expected))

    def write(self, data: bytes) -> None:
        self.flush()
        self._put(data)

    def submit(self, build: Callable[[int, int], list[np.ndarray]], lo: int, hi: int) -> None:
        if self.pool is None:
            self._put(_render(build(lo, hi)))
            return
        while len(self.pending) >= self.depth:
            self._put(self.pending.popleft().result())
        self.pending.append(self.pool.submit(lambda: _render(build(lo, hi))))

    def flush(self) -> None:
        while self.pending:
            self._put(self.pending.popleft().result())

    def shutdown(self) -> None:
        """Stop the workers (dropping unwritten chunks after a failure)."""
        for fut in self.pending:
            fut.cancel()
        self.pending.clear()
        if self.pool is not None:
            self.pool.shutdown(wait=True)


def _expected_bytes(descriptions, digits: int) -> float:
    """A rough size of the file, for progress: about 1.6 × the bytes of its points."""
    points = 0
    for d in descriptions:
        points += len(d.vertices) + d.edge_poles.shape[0] * d.edge_poles.shape[1]
        points += sum(b.poles.shape[0] * b.poles.shape[1] * b.poles.shape[2]
                      for b in d.blocks)
    return 1.6 * points * (30 + 3 * (digits + 5))


def _emit(f: _Out, n: int, build: Callable[[int, int], list[np.ndarray]]) -> None:
    """Write rows 0..n of one entity kind; build(lo, hi) gives the pieces of rows lo:hi."""
    if n == 0:
        return
    width = sum(p.shape[1] for p in build(0, 1))
    chunk = max(1, _CHUNK_BYTES // max(width, 1))
    for lo in range(0, n, chunk):
        f.submit(build, lo, min(n, lo + chunk))


def _step_str(s: str) -> str:
    """A STEP string literal's contents: quotes doubled, non-ASCII as \\X2\\ ... \\X0\\."""
    out = []
    for ch in s:
        if ch == "'":
            out.append("''")
        elif ch == "\\":
            out.append("\\\\")
        elif 32 <= ord(ch) < 127:
            out.append(ch)
        else:
            utf16 = ch.encode("utf-16-be").hex().upper()
            out.append(f"\\X2\\{utf16}\\X0\\")
    return "".join(out)


def _check(desc: ShellDescription) -> None:
    if not isinstance(desc, ShellDescription):
        raise InputError(f"write_step_native: {type(desc).__name__} is not a ShellDescription")
    if not isinstance(desc.name, str) or not desc.name:
        raise InputError(f"body name must be a non-empty string, got {desc.name!r}")
    weights = [desc.edge_weights] + [blk.weights for blk in desc.blocks]
    weights = [np.asarray(w, np.float64) for w in weights if w is not None]
    coords = [desc.vertices, desc.edge_poles] + [blk.poles for blk in desc.blocks]
    for a in coords + weights:
        if not np.all(np.isfinite(a)):
            raise InputError(f"body {desc.name!r}: non-finite coordinates or weights")
    if any(np.any(w <= 0) for w in weights):
        raise InputError(f"body {desc.name!r}: weights must be positive")


class _Ids:
    """Consecutive entity ids handed out in ranges."""

    def __init__(self, start: int) -> None:
        self.next = start

    def take(self, n: int) -> int:
        first = self.next
        self.next += n
        return first


def _refs(a: np.ndarray) -> np.ndarray:
    return _int_field(a)


def _write_refs(f: _Out, refs: np.ndarray) -> None:
    """Comma-separated #ids, ten per line."""
    chunk = 10000
    n = len(refs)
    for lo in range(0, n, chunk):
        part = refs[lo : lo + chunk]
        last = lo + chunk >= n
        seps = [b",\n" if i % 10 == 9 else b"," for i in range(len(part))]
        seps[-1] = b"" if last else b",\n"
        text = _seq(_refs(part)[None], [b"#"] * len(part), seps)
        f.write(text[text != _PAD].tobytes())


def _block_labels(loops, label):
    """(loop data, piece label of its faces) per block."""
    start = 0
    for lp in loops:
        n = len(lp[0])
        yield lp, label[start : start + n]
        start += n


def _write_body(f: _Out, desc: ShellDescription, ids: _Ids, ctx_ids: dict[str, int],
                extra: StepFaces | None = None) -> None:
    name = _step_str(desc.name)
    V = len(desc.vertices)
    E = len(desc.edge_vertices)
    k = desc.edge_degree
    degenerate = (
        np.zeros(E, bool) if desc.edge_degenerate is None else np.asarray(desc.edge_degenerate)
    )
    kept_edges = np.flatnonzero(~degenerate)
    Ek = len(kept_edges)
    compact = np.full(E, -1, np.int64)
    compact[kept_edges] = np.arange(Ek)

    # Faces: loops without degenerate edges, compacted to the left (cyclic order kept).
    loops = []
    for blk in desc.blocks:
        le = np.asarray(blk.loop_edges, np.int64)
        keep = ~degenerate[le]
        order = np.argsort(~keep, axis=1, kind="stable")
        le = np.take_along_axis(le, order, axis=1)
        fw = np.take_along_axis(np.asarray(blk.loop_forward, bool), order, axis=1)
        pc = blk.pcurve_uv if blk.pcurve_conic is None else blk.pcurve_conic  # (.., 2|3, 2|3)
        uv = np.take_along_axis(np.asarray(pc, np.float64), order[:, :, None, None], axis=1)
        cnt = keep.sum(axis=1)
        if np.any(cnt == 0):
            raise InputError(f"body {desc.name!r}: a face has only degenerate edges")
        loops.append((compact[le], fw, cnt, uv))
    planar = [[(compact[np.asarray(ids)], np.asarray(fws, bool)) for ids, fws in pf.loops]
              for pf in desc.planar_faces]
    used = np.concatenate([le[np.arange(le.shape[1]) < c[:, None]] for le, _, c, _ in loops]
                          + [lp[0] for pl in planar for lp in pl])
    uses = np.bincount(used, minlength=Ek)
    closed = bool(np.all(uses == 2))
    if np.any(uses > 2):
        raise InputError(f"body {desc.name!r}: an edge is used by more than two faces")

    # --- ids ---------------------------------------------------------------------------
    p = ids.take(16)
    cp_v = ids.take(V)
    vp = ids.take(V)
    cp_e = ids.take(Ek * (k + 1))
    crv = ids.take(Ek)
    sc = ids.take(Ek)  # SURFACE_CURVE: the 3D curve with its pcurves on the faces
    ec = ids.take(Ek)
    blocks_ids = []
    for blk, (_le, _fw, cnt, _uv) in zip(desc.blocks, loops, strict=True):
        F, nu, nv = blk.poles.shape[:3]
        n_oe = int(cnt.sum())
        b = {"cp": ids.take(F * nu * nv), "srf": ids.take(F), "oe": ids.take(n_oe)}
        b.update(loop=ids.take(F), bound=ids.take(F), face=ids.take(F))
        # per oriented edge: 2 uv points (3 for a conic), the 2D curve, its
        # representation, the PCURVE
        n_pts = 3 if blk.pcurve_conic is not None else 2
        b.update(uvp=ids.take(n_pts * n_oe), line=ids.take(n_oe), rep=ids.take(n_oe),
                 pc=ids.take(n_oe))
        blocks_ids.append(b)
    n_pl_oe = sum(len(lp[0]) for pl in planar for lp in pl)
    pl_ids = None
    if planar:  # per face: plane, placement (4 ids), face; per loop: loop, bound; per
        # oriented edge: edge, its pcurve (poles, curve, representation, PCURVE)
        pl_ids = {"face": ids.take(len(planar)), "plane": ids.take(5 * len(planar)),
                  "loop": ids.take(2 * sum(len(pl) for pl in planar)),
                  "oe": ids.take(n_pl_oe), "pc": ids.take(n_pl_oe),
                  "pcx": ids.take(n_pl_oe * (k + 3))}
    face_ids = np.concatenate([b["face"] + np.arange(blk.n_faces)
                               for b, blk in zip(blocks_ids, desc.blocks, strict=True)]
                              + ([pl_ids["face"] + np.arange(len(planar))] if planar else []))
    label, n_pieces = desc.face_components()
    piece_shells = ids.take(n_pieces - 1) if n_pieces > 1 else None
    if extra is not None:  # faces from another writer: a second shell of this body
        x_shell = ids.take(1)
        x_first = ids.take(len(extra.entities))

    # --- product structure and context --------------------------------------------------
    size = desc.bbox_diagonal() if V else 1.0
    unc = max(1e-7, 1e-7 * size)
    if extra is not None and extra.uncertainty is not None:  # the carried faces' tolerance
        unc = max(unc, extra.uncertainty)
    unc = _real_str([unc])[0]
    if n_pieces > 1:  # one shell per connected piece; the first is #p+11, as for one
        order = np.argsort(label, kind="stable")
        face_ids = face_ids[order]
        starts = np.searchsorted(label[order], np.arange(n_pieces + 1))
        shell_refs = [p + 11] + [int(piece_shells + i) for i in range(n_pieces - 1)]
        edge_piece = np.zeros(Ek, np.int64)
        for (le, _, c, _), lab in _block_labels(loops, label):
            m = np.arange(le.shape[1]) < c[:, None]
            edge_piece[le[m]] = np.repeat(lab, c)
        n_blk = sum(len(lp[0]) for lp in loops)
        for j, pl in enumerate(planar):
            for lp in pl:
                edge_piece[lp[0]] = label[n_blk + j]
        open_piece = np.bincount(edge_piece[uses != 2], minlength=n_pieces) > 0
        piece_closed = (~open_piece).tolist()
    else:
        starts = np.array([0, len(face_ids)])
        shell_refs = [p + 11]
        piece_closed = [closed]
    # a solid (closed shell, faces outwards): MANIFOLD_SOLID_BREP in an advanced B-rep;
    # several closed shells (a hollow thick solid): BREP_WITH_VOIDS, piece 0 outside
    is_solid = bool(getattr(desc, "solid", False)) and extra is None
    solid = is_solid and n_pieces == 1 and closed
    hollow = is_solid and n_pieces > 1 and all(piece_closed)
    solid_item = ""
    # A void's shell is an ORIENTED_CLOSED_SHELL with orientation .F. of a closed shell
    # whose faces point away from the void (ISO 10303-42 brep_with_voids, as OCCT writes
    # it): our faces there point into the void (out of the material), so they are written
    # with same_sense .F. and their bounds reversed.
    void_face = np.zeros(len(label), dtype=bool)
    if solid:
        solid_item = f"#{p + 10}=MANIFOLD_SOLID_BREP('{name}',#{p + 11});"
    elif hollow:  # piece 0 is the outer shell (ShellDescription.solid)
        voids = shell_refs[1:]
        void_face = label != 0  # written reversed (below)
        oriented = ids.take(len(voids))
        solid_item = (f"#{p + 10}=BREP_WITH_VOIDS('{name}',#{shell_refs[0]},("
                      + ",".join(f"#{oriented + k}" for k in range(len(voids))) + "));\n"
                      + "\n".join(f"#{oriented + k}=ORIENTED_CLOSED_SHELL('',*,#{r},.F.);"
                                   for k, r in enumerate(voids)))
    rep_kind = ("ADVANCED_BREP_SHAPE_REPRESENTATION" if solid or hollow
                else "MANIFOLD_SURFACE_SHAPE_REPRESENTATION")
    head = [
        f"#{p}=PRODUCT('{name}','{name}','',(#{ctx_ids['product']}));",
        f"#{p + 1}=PRODUCT_DEFINITION_FORMATION('','',#{p});",
        f"#{p + 2}=PRODUCT_DEFINITION('design','',#{p + 1},#{ctx_ids['definition']});",
        f"#{p + 3}=PRODUCT_DEFINITION_SHAPE('','',#{p + 2});",
        f"#{p + 4}=SHAPE_DEFINITION_REPRESENTATION(#{p + 3},#{p + 5});",
        f"#{p + 5}={rep_kind}('{name}',(#{p + 10},#{p + 6}),#{p + 13});",
        f"#{p + 6}=AXIS2_PLACEMENT_3D('',#{p + 7},#{p + 8},#{p + 9});",
        f"#{p + 7}=CARTESIAN_POINT('',(0.,0.,0.));",
        f"#{p + 8}=DIRECTION('',(0.,0.,1.));",
        f"#{p + 9}=DIRECTION('',(1.,0.,0.));",
        (solid_item if solid or hollow else
         f"#{p + 10}=SHELL_BASED_SURFACE_MODEL('',("
         + ",".join(f"#{r}" for r in shell_refs)
         + ("" if extra is None else f",#{x_shell}") + "));"),
    ]
    f.write(("\n".join(head) + "\n").encode("ascii"))
    for i, ref in enumerate(shell_refs):
        kind = "CLOSED_SHELL" if piece_closed[i] else "OPEN_SHELL"
        f.write(f"#{ref}={kind}('',(".encode("ascii"))
        _write_refs(f, face_ids[starts[i] : starts[i + 1]])
        f.write(b"));\n")
    u = ctx_ids["units"]
    tail = [
        f"#{p + 12}=UNCERTAINTY_MEASURE_WITH_UNIT(LENGTH_MEASURE({unc}),#{u},"
        "'distance_accuracy_value','confusion accuracy');",
        f"#{p + 13}=( GEOMETRIC_REPRESENTATION_CONTEXT(3) "
        f"GLOBAL_UNCERTAINTY_ASSIGNED_CONTEXT((#{p + 12})) "
        f"GLOBAL_UNIT_ASSIGNED_CONTEXT((#{u},#{u + 1},#{u + 2})) "
        "REPRESENTATION_CONTEXT('Context #1','3D Context with UNIT and UNCERTAINTY') );",
        f"#{p + 14}=PRODUCT_RELATED_PRODUCT_CATEGORY('part',$,(#{p}));",
        f"#{p + 15}=( GEOMETRIC_REPRESENTATION_CONTEXT(2) PARAMETRIC_REPRESENTATION_CONTEXT() "
        "REPRESENTATION_CONTEXT('2D SPACE','') );",
        "",
    ]
    f.write("\n".join(tail).encode("ascii"))

    # --- vertices ---------------------------------------------------------------------
    verts = np.asarray(desc.vertices, np.float64)
    _emit_points(f, cp_v, verts)
    _emit(f, V, lambda lo, hi: [
        _const(b"#", hi - lo), _int_field(vp + np.arange(lo, hi)),
        _const(b"=VERTEX_POINT('',#", hi - lo), _int_field(cp_v + np.arange(lo, hi)),
        _const(b");\n", hi - lo)])

    # --- edges --------------------------------------------------------------------------
    epoles = np.asarray(desc.edge_poles, np.float64)[kept_edges]
    _emit_points(f, cp_e, epoles.reshape(-1, 3))
    kk = f"{k + 1},{k + 1}"
    if desc.edge_weights is None:
        pre = f"=B_SPLINE_CURVE_WITH_KNOTS('',{k},(".encode()
        post = f"),.UNSPECIFIED.,.F.,.F.,({kk}),(0.,1.),.PIECEWISE_BEZIER_KNOTS.);\n".encode()
        ew = None
    else:
        pre = f"=( BOUNDED_CURVE() B_SPLINE_CURVE({k},(".encode()
        post = (f"),.UNSPECIFIED.,.F.,.F.) B_SPLINE_CURVE_WITH_KNOTS(({kk}),(0.,1.),"
                ".PIECEWISE_BEZIER_KNOTS.) CURVE() GEOMETRIC_REPRESENTATION_ITEM() "
                "RATIONAL_B_SPLINE_CURVE((").encode()
        ew = np.asarray(desc.edge_weights, np.float64)[kept_edges]
    rp, rs = _list_affixes(k + 1, True)
    wp, ws = _list_affixes(k + 1, False)

    def curves(lo: int, hi: int) -> list[np.ndarray]:
        n = hi - lo
        pole_ids = cp_e + np.arange(lo * (k + 1), hi * (k + 1)).reshape(n, k + 1)
        pieces = [_const(b"#", n), _int_field(crv + np.arange(lo, hi)), _const(pre, n),
                  _seq(_refs(pole_ids), rp, rs), _const(post, n)]
        if ew is not None:
            pieces += [_seq(_real_field(ew[lo:hi]), wp, ws),
                       _const(b")) REPRESENTATION_ITEM('') );\n", n)]
        return pieces

    _emit(f, Ek, curves)
    # pcurves of each edge on its (one or two) faces, in the order of the oriented edges
    pc_edge = np.concatenate([le[np.arange(le.shape[1]) < c[:, None]]
                              for le, _, c, _ in loops] + [lp[0] for pl in planar for lp in pl])
    pc_ids = np.concatenate([b["pc"] + np.arange(int(c.sum()))
                             for b, (_, _, c, _) in zip(blocks_ids, loops, strict=True)]
                            + ([pl_ids["pc"] + np.arange(n_pl_oe)] if planar else []))
    order = np.argsort(pc_edge, kind="stable")
    first = np.searchsorted(pc_edge[order], np.arange(Ek))
    pc1 = pc_ids[order[first]]
    two = uses == 2
    pc2 = np.where(two, pc_ids[order[np.minimum(first + 1, len(order) - 1)]], 0)

    def surface_curves(lo: int, hi: int) -> list[np.ndarray]:
        n = hi - lo
        second = np.concatenate([_const(b",#", n), _int_field(pc2[lo:hi])], axis=1)
        second = np.where(two[lo:hi, None], second, _PAD)
        return [_const(b"#", n), _int_field(sc + np.arange(lo, hi)),
                _const(b"=SURFACE_CURVE('',#", n), _int_field(crv + np.arange(lo, hi)),
                _const(b",(#", n), _int_field(pc1[lo:hi]), second,
                _const(b"),.PCURVE_S1.);\n", n)]

    _emit(f, Ek, surface_curves)
    ev = np.asarray(desc.edge_vertices, np.int64)[kept_edges]
    _emit(f, Ek, lambda lo, hi: [
        _const(b"#", hi - lo), _int_field(ec + np.arange(lo, hi)),
        _const(b"=EDGE_CURVE('',#", hi - lo), _int_field(vp + ev[lo:hi, 0]),
        _const(b",#", hi - lo), _int_field(vp + ev[lo:hi, 1]),
        _const(b",#", hi - lo), _int_field(sc + np.arange(lo, hi)),
        _const(b",.T.);\n", hi - lo)])

    # --- faces --------------------------------------------------------------------------
    first = 0
    for blk, (le, fw, cnt, uv), b in zip(desc.blocks, loops, blocks_ids, strict=True):
        _write_block(f, blk, le, fw, cnt, b, ec, void_face[first:first + blk.n_faces])
        _write_pcurves(f, le, cnt, uv, b, p + 15)
        first += blk.n_faces
    if planar:
        _write_planar(f, desc, planar, kept_edges, pl_ids, ec, p + 15, void_face[first:])
    if extra is not None:
        text, faces = extra.render(x_first)
        refs = ",".join(f"#{i}" for i in faces)
        f.write(f"#{x_shell}=OPEN_SHELL('',({refs}));\n{text}".encode("ascii"))


def _write_planar(f: _Out, desc: ShellDescription, planar, kept_edges, ids: dict, ec: int,
                  ctx2d: int, reversed_faces: np.ndarray | None = None) -> None:
    """PLANE faces with their bounds and the exact pcurves of their edges (the 3D poles in
    plane coordinates).  They are few: plain text building."""
    k = desc.edge_degree
    out = []
    li = oi = 0
    for j, (pf, pl) in enumerate(zip(desc.planar_faces, planar, strict=True)):
        o = np.asarray(pf.origin, float)
        u, v = np.asarray(pf.axes, float)
        n = np.cross(u, v)
        pid = ids["plane"] + 5 * j
        out.append(f"#{pid + 1}=CARTESIAN_POINT('',({','.join(_real_str(o))}));")
        out.append(f"#{pid + 2}=DIRECTION('',({','.join(_real_str(n))}));")
        out.append(f"#{pid + 3}=DIRECTION('',({','.join(_real_str(u))}));")
        out.append(f"#{pid + 4}=AXIS2_PLACEMENT_3D('',#{pid + 1},#{pid + 2},#{pid + 3});")
        out.append(f"#{pid}=PLANE('',#{pid + 4});")
        bounds = []
        for m, (edges, fws) in enumerate(pl):
            oes = []
            for e, fw in zip(edges.tolist(), fws.tolist(), strict=True):
                oe = ids["oe"] + oi
                out.append(f"#{oe}=ORIENTED_EDGE('',*,*,#{ec + e},.{'T' if fw else 'F'}.);")
                oes.append(f"#{oe}")
                # the pcurve of this edge on the plane
                full = kept_edges[e]
                uvp = pf.to_uv(desc.edge_poles[full])
                base = ids["pcx"] + oi * (k + 3)
                for i, (a, b) in enumerate(uvp.tolist()):
                    out.append(f"#{base + i}=CARTESIAN_POINT('',({_real_str([a])[0]},"
                               f"{_real_str([b])[0]}));")
                refs = ",".join(f"#{base + i}" for i in range(k + 1))
                crv = base + k + 1
                if desc.edge_weights is None:
                    out.append(f"#{crv}=B_SPLINE_CURVE_WITH_KNOTS('',{k},({refs}),"
                               f".UNSPECIFIED.,.F.,.F.,({k + 1},{k + 1}),(0.,1.),"
                               ".PIECEWISE_BEZIER_KNOTS.);")
                else:
                    w = ",".join(_real_str(np.asarray(desc.edge_weights[full], float)))
                    out.append(f"#{crv}=( BOUNDED_CURVE() B_SPLINE_CURVE({k},({refs}),"
                               f".UNSPECIFIED.,.F.,.F.) B_SPLINE_CURVE_WITH_KNOTS(({k + 1},"
                               f"{k + 1}),(0.,1.),.PIECEWISE_BEZIER_KNOTS.) CURVE() "
                               f"GEOMETRIC_REPRESENTATION_ITEM() RATIONAL_B_SPLINE_CURVE(("
                               f"{w})) REPRESENTATION_ITEM('') );")
                out.append(f"#{crv + 1}=DEFINITIONAL_REPRESENTATION('',(#{crv}),#{ctx2d});")
                out.append(f"#{ids['pc'] + oi}=PCURVE('',#{pid},#{crv + 1});")
                oi += 1
            loop = ids["loop"] + 2 * li
            out.append(f"#{loop}=EDGE_LOOP('',({','.join(oes)}));")
            kind = "FACE_OUTER_BOUND" if m == 0 else "FACE_BOUND"
            sense = ".F." if reversed_faces is not None and reversed_faces[j] else ".T."
            out.append(f"#{loop + 1}={kind}('',#{loop},{sense});")
            bounds.append(f"#{loop + 1}")
            li += 1
        sense = ".F." if reversed_faces is not None and reversed_faces[j] else ".T."
        out.append(f"#{ids['face'] + j}=ADVANCED_FACE('',({','.join(bounds)}),#{pid},{sense});")
    f.write(("\n".join(out) + "\n").encode("ascii"))


def _write_pcurves(f: _Out, le: np.ndarray, cnt: np.ndarray, uv: np.ndarray,
                   b: dict[str, int], ctx2d: int) -> None:
    """PCURVEs of a block's oriented edges: the straight uv segments of ``pcurve_uv``, or
    the rational quadratics of ``pcurve_conic`` (uv (F, L, 3, 3) homogeneous), parameter
    0 → 1 like the edge's 3D curve."""
    L = le.shape[1]
    slot = np.arange(L)[None, :] < cnt[:, None]
    face_of = np.nonzero(slot)[0]
    seg = uv[slot]  # (n_oe, 2, 2) points, or (n_oe, 3, 3) homogeneous control points
    n_oe = len(seg)
    conic = seg.shape[-1] == 3
    k = 3 if conic else 2
    pts = (seg[..., :2] / seg[..., 2:]) if conic else seg
    _emit(f, k * n_oe, lambda lo, hi: [
        _const(b"#", hi - lo), _int_field(b["uvp"] + np.arange(lo, hi)),
        _const(b"=CARTESIAN_POINT('',", hi - lo),
        _seq(_real_field(pts.reshape(-1, 2)[lo:hi]), [b"(", b""], [b",", b")"]),
        _const(b");\n", hi - lo)])
    if conic:
        wts = seg[..., 2]
        _emit(f, n_oe, lambda lo, hi: [
            _const(b"#", hi - lo), _int_field(b["line"] + np.arange(lo, hi)),
            _const(b"=( BOUNDED_CURVE() B_SPLINE_CURVE(2,(#", hi - lo),
            _int_field(b["uvp"] + 3 * np.arange(lo, hi)), _const(b",#", hi - lo),
            _int_field(b["uvp"] + 3 * np.arange(lo, hi) + 1), _const(b",#", hi - lo),
            _int_field(b["uvp"] + 3 * np.arange(lo, hi) + 2),
            _const(b"),.UNSPECIFIED.,.F.,.F.) B_SPLINE_CURVE_WITH_KNOTS((3,3),(0.,1.),"
                   b".PIECEWISE_BEZIER_KNOTS.) CURVE() GEOMETRIC_REPRESENTATION_ITEM() "
                   b"RATIONAL_B_SPLINE_CURVE((", hi - lo),
            _seq(_real_field(wts[lo:hi]), [b"", b",", b","], [b"", b"", b""]),
            _const(b")) REPRESENTATION_ITEM('') );\n", hi - lo)])
    else:
        _emit(f, n_oe, lambda lo, hi: [
            _const(b"#", hi - lo), _int_field(b["line"] + np.arange(lo, hi)),
            _const(b"=B_SPLINE_CURVE_WITH_KNOTS('',1,(#", hi - lo),
            _int_field(b["uvp"] + 2 * np.arange(lo, hi)), _const(b",#", hi - lo),
            _int_field(b["uvp"] + 2 * np.arange(lo, hi) + 1),
            _const(b"),.UNSPECIFIED.,.F.,.F.,(2,2),(0.,1.),.PIECEWISE_BEZIER_KNOTS.);\n",
                   hi - lo)])
    _emit(f, n_oe, lambda lo, hi: [
        _const(b"#", hi - lo), _int_field(b["rep"] + np.arange(lo, hi)),
        _const(b"=DEFINITIONAL_REPRESENTATION('',(#", hi - lo),
        _int_field(b["line"] + np.arange(lo, hi)),
        _const(f"),#{ctx2d});\n".encode(), hi - lo)])
    _emit(f, n_oe, lambda lo, hi: [
        _const(b"#", hi - lo), _int_field(b["pc"] + np.arange(lo, hi)),
        _const(b"=PCURVE('',#", hi - lo), _int_field(b["srf"] + face_of[lo:hi]),
        _const(b",#", hi - lo), _int_field(b["rep"] + np.arange(lo, hi)),
        _const(b");\n", hi - lo)])


def _emit_points(f: _Out, first_id: int, pts: np.ndarray) -> None:
    _emit(f, len(pts), lambda lo, hi: [
        _const(b"#", hi - lo), _int_field(first_id + np.arange(lo, hi)),
        _const(b"=CARTESIAN_POINT('',", hi - lo),
        _seq(_real_field(pts[lo:hi]), [b"(", b"", b""], [b",", b",", b")"]),
        _const(b");\n", hi - lo)])


def _knot_text(knots: np.ndarray, mults: np.ndarray) -> tuple[str, str]:
    return (",".join(str(int(m)) for m in mults), ",".join(_real_str(knots)))


def _write_block(f: _Out, blk: FaceBlock, le: np.ndarray, fw: np.ndarray, cnt: np.ndarray,
                 b: dict[str, int], ec: int, reversed_faces: np.ndarray | None = None) -> None:
    lay = blk.layout
    F, nu, nv = blk.poles.shape[:3]
    if nu != int(np.sum(lay.mults_u)) - lay.degree_u - 1 or \
            nv != int(np.sum(lay.mults_v)) - lay.degree_v - 1:
        raise InputError("face block: pole grid does not match the knot vectors")
    poles = np.asarray(blk.poles, np.float64)
    _emit_points(f, b["cp"], poles.reshape(-1, 3))

    mu, ku = _knot_text(lay.knots_u, lay.mults_u)
    mv, kv = _knot_text(lay.knots_v, lay.mults_v)
    bezier = len(lay.knots_u) == 2 and len(lay.knots_v) == 2
    spec = ".PIECEWISE_BEZIER_KNOTS." if bezier else ".UNSPECIFIED."
    du, dv = lay.degree_u, lay.degree_v
    if blk.weights is None:
        pre = f"=B_SPLINE_SURFACE_WITH_KNOTS('',{du},{dv},(\n".encode()
        post = (f"),.UNSPECIFIED.,.F.,.F.,.F.,({mu}),({mv}),({ku}),({kv}),{spec});\n"
                .encode())
        w = None
    else:
        pre = f"=( BOUNDED_SURFACE() B_SPLINE_SURFACE({du},{dv},(\n".encode()
        post = (f"),.UNSPECIFIED.,.F.,.F.,.F.) B_SPLINE_SURFACE_WITH_KNOTS(({mu}),({mv}),"
                f"({ku}),({kv}),{spec}) GEOMETRIC_REPRESENTATION_ITEM() "
                "RATIONAL_B_SPLINE_SURFACE((\n").encode()
        w = np.asarray(blk.weights, np.float64).reshape(F, nu * nv)
    gp, gs = _grid_affixes(nu, nv, True)
    wp, ws = _grid_affixes(nu, nv, False)
    npole = nu * nv

    def surfaces(lo: int, hi: int) -> list[np.ndarray]:
        n = hi - lo
        pole_ids = b["cp"] + np.arange(lo * npole, hi * npole).reshape(n, npole)
        pieces = [_const(b"#", n), _int_field(b["srf"] + np.arange(lo, hi)), _const(pre, n),
                  _seq(_refs(pole_ids), gp, gs), _const(post, n)]
        if w is not None:
            pieces += [_seq(_real_field(w[lo:hi]), wp, ws),
                       _const(b")) REPRESENTATION_ITEM('') SURFACE() );\n", n)]
        return pieces

    _emit(f, F, surfaces)

    # Oriented edges, in face order, only the first cnt[f] (non-degenerate) loop slots.
    L = le.shape[1]
    slot = np.arange(L)[None, :] < cnt[:, None]
    oe_edge = le[slot]
    oe_fw = fw[slot]
    n_oe = len(oe_edge)
    sense = np.where(oe_fw, ord("T"), ord("F")).astype(np.uint8)[:, None]
    _emit(f, n_oe, lambda lo, hi: [
        _const(b"#", hi - lo), _int_field(b["oe"] + np.arange(lo, hi)),
        _const(b"=ORIENTED_EDGE('',*,*,#", hi - lo), _int_field(ec + oe_edge[lo:hi]),
        _const(b",.", hi - lo), sense[lo:hi], _const(b".);\n", hi - lo)])

    oe_ids = np.zeros((F, L), np.int64)
    oe_ids[slot] = b["oe"] + np.arange(n_oe)

    def edge_loops(lo: int, hi: int) -> list[np.ndarray]:
        n = hi - lo
        fields = _refs(oe_ids[lo:hi])
        body = _seq(fields, [b"#"] + [b",#"] * (L - 1), [b""] * L).reshape(n, L, -1)
        body = np.where(slot[lo:hi, :, None], body, _PAD).reshape(n, -1)
        return [_const(b"#", n), _int_field(b["loop"] + np.arange(lo, hi)),
                _const(b"=EDGE_LOOP('',(", n), body, _const(b"));\n", n)]

    _emit(f, F, edge_loops)
    rev = np.zeros(F, bool) if reversed_faces is None else np.asarray(reversed_faces, bool)

    def face_sense(lo: int, hi: int) -> np.ndarray:
        return np.where(rev[lo:hi, None], np.frombuffer(b",.F.);\n", np.uint8),
                        np.frombuffer(b",.T.);\n", np.uint8))

    _emit(f, F, lambda lo, hi: [
        _const(b"#", hi - lo), _int_field(b["bound"] + np.arange(lo, hi)),
        _const(b"=FACE_OUTER_BOUND('',#", hi - lo), _int_field(b["loop"] + np.arange(lo, hi)),
        face_sense(lo, hi)])
    names = _name_field(blk.names) if blk.names is not None else None
    _emit(f, F, lambda lo, hi: [
        _const(b"#", hi - lo), _int_field(b["face"] + np.arange(lo, hi)),
        _const(b"=ADVANCED_FACE('", hi - lo)]
        + ([names[lo:hi]] if names is not None else [])
        + [_const(b"',(#", hi - lo), _int_field(b["bound"] + np.arange(lo, hi)),
           _const(b"),#", hi - lo), _int_field(b["srf"] + np.arange(lo, hi)),
           face_sense(lo, hi)])


def _name_field(names) -> np.ndarray:
    """(F, W) uint8: the STEP-escaped face names, padded with _PAD."""
    raw = [_step_str(str(n)).encode("ascii", "replace") for n in names]
    width = max(1, max((len(r) for r in raw), default=1))
    out = np.full((len(raw), width), _PAD, dtype=np.uint8)
    for i, r in enumerate(raw):
        if r:
            out[i, :len(r)] = np.frombuffer(r, dtype=np.uint8)
    return out


def write_step_native(
    descriptions: Sequence[ShellDescription] | ShellDescription,
    path: str | os.PathLike,
    *,
    schema: str = "AP214",
    author: str = "lnsurf-cad",
    threads: int | None = None,
    extra_faces: Mapping[str, StepFaces] | None = None,
    digits: int = 17,
    progress: Callable[[float], None] | None = None,
) -> None:
    """Write shell descriptions as named bodies into one STEP file (millimetres), atomically.

    A name ending in ``.stpZ`` gives a gzip-compressed file (as FreeCAD writes and reads).

    Args:
        descriptions: the bodies; each becomes a PRODUCT named ``desc.name`` whose shape
            is one open or closed shell of B-spline faces (rational where the description
            has weights).
        path: target file; its folder must exist.  Written through a temporary file and
            renamed at the end, so a failure leaves nothing (and no damaged old file).
        schema: ``"AP214"`` (AUTOMOTIVE_DESIGN) or ``"AP242"``.
        author: the author in the header's FILE_NAME.
        threads: threads rendering the text (default: up to 2, the CPU count).
        extra_faces: per body name, faces written by another STEP writer
            (:class:`~lnsurf_cad.step_fragment.StepFaces`, millimetres and radians), added
            to that body as a second, open shell.
        digits: significant digits of every REAL (17: every double reads back exactly;
            fewer make the file smaller and move each number by half a unit of its last
            digit, see :func:`description_rounding_error`).
        progress: optional callable(fraction) called as the text is written (fraction of
            an estimate of the file's size, at most 0.99), and with 1.0 at the end.

    Raises:
        InputError: bad descriptions, schema, digits or output folder.
    """
    if isinstance(descriptions, ShellDescription):
        descriptions = [descriptions]
    descriptions = list(descriptions)
    if not descriptions:
        raise InputError("no bodies to write to STEP")
    key = schema.upper()
    if key not in _SCHEMAS:
        raise InputError(f"unknown STEP schema {schema!r} (use one of {sorted(_SCHEMAS)})")
    for desc in descriptions:
        _check(desc)
    if not (isinstance(digits, int) and 6 <= digits <= 17):
        raise InputError(f"--digits {digits!r}: use 6 to 17 significant digits")
    from . import __version__

    schema_id, app_context, protocol = _SCHEMAS[key]
    stamp = time.strftime("%Y-%m-%dT%H:%M:%S")
    fname = _step_str(os.path.basename(os.fspath(path)))
    header = "\n".join([
        "ISO-10303-21;",
        "HEADER;",
        "FILE_DESCRIPTION(('lnsurf-cad trimmed B-spline shells'),'2;1');",
        f"FILE_NAME('{fname}','{stamp}',('{_step_str(author)}'),(''),"
        f"'lnsurf_cad {__version__} native STEP writer','lnsurf_cad {__version__}','');",
        f"FILE_SCHEMA(('{schema_id}'));",
        "ENDSEC;",
        "DATA;",
        f"#1={app_context};",
        f"#2={protocol};",
        "#3=PRODUCT_CONTEXT('',#1,'mechanical');",
        "#4=PRODUCT_DEFINITION_CONTEXT('part definition',#1,'design');",
        "#5=( LENGTH_UNIT() NAMED_UNIT(*) SI_UNIT(.MILLI.,.METRE.) );",
        "#6=( NAMED_UNIT(*) PLANE_ANGLE_UNIT() SI_UNIT($,.RADIAN.) );",
        "#7=( NAMED_UNIT(*) SI_UNIT($,.STERADIAN.) SOLID_ANGLE_UNIT() );",
        "",
    ])
    ctx_ids = {"product": 3, "definition": 4, "units": 5}
    workers = min(2, os.cpu_count() or 1) if threads is None else max(1, threads)
    compressed = os.fspath(path).lower().endswith(COMPRESSED_SUFFIXES)
    with _WRITE_LOCK, _digits_set(digits), atomic_output(path, suffix=".step") as tmp, \
            _open_out(tmp, compressed) as raw:
        f = _Out(raw, workers, progress, _expected_bytes(descriptions, digits))
        try:
            f.write(header.encode("ascii"))
            ids = _Ids(8)
            extra_faces = dict(extra_faces or {})
            unknown = set(extra_faces) - {d.name for d in descriptions}
            if unknown:
                raise InputError(f"extra faces for unknown bodies: {sorted(unknown)}")
            for desc in descriptions:
                _write_body(f, desc, ids, ctx_ids, extra_faces.get(desc.name))
            f.write(b"ENDSEC;\nEND-ISO-10303-21;\n")
        finally:
            f.shutdown()
    if progress is not None:
        progress(1.0)


@contextlib.contextmanager
def _digits_set(digits: int):
    _PRECISION[0] = digits
    try:
        yield
    finally:
        _PRECISION[0] = 17


def _open_out(tmp: str, compressed: bool):
    if compressed:  # level 6: ~4x smaller STEP text at ~20 MB/s per core
        return gzip.open(tmp, "wb", compresslevel=6)
    return open(tmp, "wb", buffering=1 << 20)
