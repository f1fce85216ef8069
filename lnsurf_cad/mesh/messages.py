"""One-line error messages for mesh input: ``source: message``, counts and vectors."""

from __future__ import annotations

import numpy as np

from ..errors import InputError


def _one_line(text: str) -> str:
    return str(text).replace("\r", " ").replace("\n", " ")


def _err(source: str, message: str) -> InputError:
    return InputError(_one_line(f"{source}: {message}" if source else message))


def _count(n: int, word: str, plural: str | None = None) -> str:
    if plural is None:
        plural = word[:-2] + "ices" if word.endswith("vertex") else word + "s"
    return f"{n} {word if n == 1 else plural}"


def _fmt_vec(x) -> str:
    return "(" + ", ".join(f"{float(c):.6g}" for c in np.ravel(x)) + ")"
