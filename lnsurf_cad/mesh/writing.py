"""Shared parts of the mesh writers: atomic file replacement, output polygons, comments."""

from __future__ import annotations

import os
import tempfile

import numpy as np

from ..atomic import mark_completed
from .model import Mesh


def _atomic_write(path, payload: bytes) -> None:
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", dir=directory)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(payload)
        try:
            mode = os.stat(path).st_mode & 0o777
        except OSError:
            mode = 0o644
        os.chmod(tmp, mode)
        os.replace(tmp, path)
        mark_completed(path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _output_polygons(mesh: Mesh, keep_quads: bool):
    """(P, 4) polygons and (P,) sizes in face order, quads written once where kept."""
    faces = mesh.faces
    fq = mesh.face_quads
    if not keep_quads or mesh.quads is None or fq is None:
        polys = np.zeros((len(faces), 4), dtype=np.int64)
        polys[:, :3] = faces
        return polys, np.full(len(faces), 3, dtype=np.int64)
    is_q = fq >= 0
    first = np.ones(len(faces), dtype=bool)
    first[1:] = ~(is_q[1:] & (fq[1:] == fq[:-1]))
    keep = np.nonzero(first)[0]
    polys = np.zeros((len(keep), 4), dtype=np.int64)
    polys[:, :3] = faces[keep]
    kq = fq[keep] >= 0
    polys[kq] = mesh.quads[fq[keep][kq]]
    sizes = np.where(kq, 4, 3).astype(np.int64)
    return polys, sizes


def _comment_lines(prefix: str, comment: str) -> list[str]:
    return [f"{prefix}{s}".rstrip() for s in comment.splitlines()] if comment else []
