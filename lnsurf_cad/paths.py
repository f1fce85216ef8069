"""Output paths of the command line: the right extension, and never one of the inputs.

Every command writes atomically (:mod:`.atomic`), but a rename onto the input file would
still replace it: ``interpolate part.obj -o part.obj`` used to leave a STEP file named
``part.obj``.  :func:`check_output` refuses that (also through links and hard links) and
an extension that does not say what the file will hold.
"""

from __future__ import annotations

import os

from .errors import InputError

STEP_SUFFIXES = (".step", ".stp", ".stpz")
PNG_SUFFIXES = (".png",)
HTML_SUFFIXES = (".html", ".htm")
JSON_SUFFIXES = (".json",)


def check_output(out: str | os.PathLike, inputs, suffixes: tuple[str, ...], what: str,
                 option: str = "-o") -> None:
    """Refuse an output that is one of ``inputs`` or lacks one of ``suffixes``.

    Args:
        out: the output path; inputs: paths read by the command (missing ones ignored).
        suffixes: accepted endings (lower case, compared case-insensitively).
        what: what the file holds, for the message ("STEP", "PNG image", ...).
        option: the option that named it, for the message.

    Raises:
        InputError: one line naming the path and the problem.
    """
    path = os.fspath(out)
    for src in inputs:
        if src is None:
            continue
        src = os.fspath(src)
        same = (os.path.realpath(src) == os.path.realpath(path)
                or (os.path.exists(src) and os.path.exists(path)
                    and os.path.samefile(src, path)))
        if same:
            raise InputError(f"{option} {path}: that is the input file {src}; choose another "
                             "output name (inputs are never overwritten)")
    if not path.lower().endswith(suffixes):
        raise InputError(f"{option} {path}: {what} output must end in "
                         f"{' or '.join(suffixes)}")
