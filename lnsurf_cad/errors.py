"""Errors the library raises for input it cannot use.

Every error carries a one-line message that names the problem and where it is
(vertex, face, edge, file line), so the command line can print it without a traceback.
"""

from __future__ import annotations


class LNSurfError(Exception):
    """Base class of all errors raised on purpose by lnsurf_cad."""


class InputError(LNSurfError):
    """The input mesh or file cannot be used (message names the place)."""


class ConstructionError(LNSurfError):
    """The method cannot build valid geometry for these data (e.g. folded elements)."""

    def __init__(self, message: str, elements=None):
        super().__init__(message)
        self.elements = [] if elements is None else list(elements)
