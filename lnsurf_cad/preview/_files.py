"""Atomic writes of the preview and report files (temporary file + rename)."""

from __future__ import annotations

import os

from ..atomic import atomic_output


def write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically, with the usual permissions (umask), not the
    temporary file's private 0600."""
    with atomic_output(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
