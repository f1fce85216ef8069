"""Atomic output files: write to a temporary file beside the target, rename at the end.

A failed or interrupted write leaves neither a partial file nor a damaged older file.
Used by every writer of the package (STEP through OCP or FreeCAD, meshes, reports).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator

from .errors import InputError

#: outputs completed (renamed onto their target) since :func:`clear_completed`: the
#: command line says after an interruption which files are whole
_completed: list[str] = []


def clear_completed() -> None:
    """Forget the completed outputs (at the start of a command)."""
    _completed.clear()


def completed_outputs() -> list[str]:
    """Paths written completely since :func:`clear_completed`, in order."""
    return list(_completed)


def mark_completed(path: str | os.PathLike) -> None:
    """Record that ``path`` now holds a complete new output (writers that rename
    themselves call this after their ``os.replace``)."""
    _completed.append(os.fspath(path))


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike, suffix: str = "") -> Iterator[str]:
    """Yield a temporary path in the target's directory; rename it onto ``path`` on success.

    Args:
        path: final file path.
        suffix: ending of the temporary name (some writers choose the format by it,
            e.g. ``.step``).

    Raises:
        InputError: the target directory does not exist or is not writable.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise InputError(f"{path}: output folder {folder} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=".lnsurf-", suffix=suffix or os.path.splitext(path)[1],
                               dir=folder)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual mode
    try:
        yield tmp
        if not os.path.exists(tmp) or os.path.getsize(tmp) == 0:
            raise InputError(f"{path}: the writer produced no data")
        os.replace(tmp, path)
        mark_completed(path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
