"""Errors the library raises for input it cannot use.

Every error carries a one-line message that names the problem and where it is
(vertex, face, edge, file line), so the command line can print it without a traceback.
"""

from __future__ import annotations


class LNSurfError(Exception):
    """Base class of all errors raised on purpose by lnsurf_cad.

    Args:
        message: one line naming the problem and where (at most about MESSAGE_LIMIT
            characters: places are grouped by reason, see :func:`group_reasons`).
        details: the full explanation (every place and figure), or "".
    """

    def __init__(self, message: str = "", *args, details: str = ""):
        super().__init__(message, *args)
        self.details = details


class InputError(LNSurfError):
    """The input mesh or file cannot be used (message names the place)."""


class ConstructionError(LNSurfError):
    """The method cannot build valid geometry for these data (e.g. folded elements)."""

    def __init__(self, message: str, elements=None, details: str = ""):
        super().__init__(message, details=details)
        self.elements = [] if elements is None else list(elements)


#: a refusal is one line of at most about this many characters; longer detail goes to
#: ``details`` (printed by the command line with ``--debug``)
MESSAGE_LIMIT = 300


def name_places(indices, noun: str = "face", named: int = 5) -> str:
    """``face 3`` / ``faces 0, 1, 2, 3, 4 and 9 more``: a short list of places."""
    idx = [int(i) for i in indices]
    if len(idx) == 1:
        return f"{noun} {idx[0]}"
    shown = ", ".join(str(i) for i in idx[:named])
    more = f" and {len(idx) - named} more" if len(idx) > named else ""
    return f"{noun}s {shown}{more}"


def reason_key(reason: str) -> str:
    """The kind of a reason: its text before the first parenthesis, colon or semicolon
    (the figures and explanations after it differ from place to place)."""
    head = reason
    for sep in (" (", ": ", "; "):
        head = head.split(sep, 1)[0]
    return head.strip() or reason


def group_reasons(items, noun: str = "face", named: int = 5) -> str:
    """``faces 0, 1, 2: parabolic everywhere; face 7: no samples``: places grouped by the
    kind of their reason, largest group first, each kind said once (a place alone keeps
    its whole reason)."""
    groups: dict[str, list[tuple[int, str]]] = {}
    for index, reason in items:
        groups.setdefault(reason_key(reason), []).append((int(index), reason))
    order = sorted(groups.items(), key=lambda kv: -len(kv[1]))
    return "; ".join(
        f"{noun} {g[0][0]}: {g[0][1]}" if len(g) == 1
        else f"{name_places([i for i, _ in g], noun, named)}: {key}" for key, g in order)
