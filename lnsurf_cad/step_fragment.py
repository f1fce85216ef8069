"""Faces written by another STEP writer, carried into the native writer's file.

The conversion keeps the faces it cannot represent (planes, cylinders, mixed free-form
faces) as they are; only a full CAD kernel writes their geometry (analytic surfaces,
B-spline pcurves, seams).  The OCCT adapter writes them once with OCCT's writer, and
:meth:`StepFaces.from_step_text` takes from that file the ADVANCED_FACE entities of its
shells with everything they reference (surfaces, edges, vertices, pcurves, their 2D
contexts) — nothing of its products, units or placements.  The native writer renumbers
them into its own file as a second shell of the body, so one STEP file holds the exact
LN data (17 digits) and the kept faces, without sending 10⁵ LN faces through OCCT.
Plain text processing; no OCP here.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from .errors import InputError

__all__ = ["StepFaces"]

_REF = re.compile(r"#(\d+)")
_HEAD = re.compile(r"\s*#(\d+)\s*=\s*(.*)\Z", re.S)
_UNCERTAINTY = re.compile(
    r"UNCERTAINTY_MEASURE_WITH_UNIT\s*\(\s*LENGTH_MEASURE\s*\(\s*([-+0-9.eEdD]+)\s*\)")


def _statements(data: str) -> list[str]:
    """The ';'-terminated statements of a DATA section (quotes respected)."""
    out, start, quoted = [], 0, False
    for i, ch in enumerate(data):
        if ch == "'":
            quoted = not quoted  # '' (an escaped quote) toggles twice
        elif ch == ";" and not quoted:
            out.append(data[start:i])
            start = i + 1
    return [s for s in out if s.strip()]


def _map_refs(text: str, fn) -> str:
    """Apply fn to every #id outside string literals."""
    parts = text.split("'")
    for k in range(0, len(parts), 2):  # even parts are outside quotes
        parts[k] = _REF.sub(lambda m: f"#{fn(int(m.group(1)))}", parts[k])
    return "'".join(parts)


def _refs(text: str) -> list[int]:
    parts = text.split("'")
    return [int(m) for k in range(0, len(parts), 2) for m in _REF.findall(parts[k])]


@dataclass(frozen=True)
class StepFaces:
    """ADVANCED_FACE entities and their closure, with the ids of another file.

    Attributes:
        entities: (id, body) pairs, body being the text after ``=`` (no ``;``), in
            increasing id order.
        faces: ids of the ADVANCED_FACEs (the shells' faces, in their order).
        uncertainty: the largest length uncertainty of the file's representation
            contexts (None if it has none).  The faces' edges and vertices were written
            within it (OCCT writes its largest shape tolerance), so the body that carries
            them needs at least this uncertainty, or a reader that takes its precision from
            the file finds gaps in their wires.
    """

    entities: tuple[tuple[int, str], ...]
    faces: tuple[int, ...]
    uncertainty: float | None = None

    @staticmethod
    def from_step_text(text: str) -> StepFaces:
        """The faces of every OPEN_SHELL / CLOSED_SHELL of a STEP file, with the entities
        they reference (transitively)."""
        try:
            data = text[text.index("DATA;") + 5 : text.rindex("ENDSEC;")]
        except ValueError:
            raise InputError("not a STEP file: no DATA section") from None
        table: dict[int, str] = {}
        for st in _statements(data):
            m = _HEAD.match(st)
            if m:
                table[int(m.group(1))] = m.group(2).strip()
        faces: list[int] = []
        for body in table.values():
            if re.match(r"(OPEN|CLOSED)_SHELL\s*\(", body):
                faces += [r for r in _refs(body) if table.get(r, "").startswith("ADVANCED_FACE")]
        if not faces:
            raise InputError("the STEP text has no shell faces")
        keep, todo = set(), list(faces)
        while todo:
            i = todo.pop()
            if i in keep:
                continue
            if i not in table:
                raise InputError(f"STEP text: entity #{i} is referenced but not defined")
            keep.add(i)
            todo += _refs(table[i])
        ents = tuple((i, table[i]) for i in sorted(keep))
        unc = [float(m.group(1)) for body in table.values()
               if (m := _UNCERTAINTY.match(body))]
        return StepFaces(ents, tuple(dict.fromkeys(faces)), max(unc) if unc else None)

    def render(self, first_id: int) -> tuple[str, list[int]]:
        """The entities renumbered consecutively from ``first_id`` (one per line), and the
        new ids of the faces."""
        new = {old: first_id + k for k, (old, _) in enumerate(self.entities)}
        lines = [f"#{new[old]}={_map_refs(body, new.__getitem__)};\n"
                 for old, body in self.entities]
        return "".join(lines), [new[f] for f in self.faces]
