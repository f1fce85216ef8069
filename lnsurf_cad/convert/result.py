"""Results of a conversion: the LN surface and what was measured, per face."""

from __future__ import annotations

from dataclasses import MISSING, dataclass, field, fields, make_dataclass

import numpy as np

from .curvature import CurvatureInfo


@dataclass(frozen=True)
class FaceReport:
    """What happened to one input face.

    Attributes:
        index: face number in the input shape (0-based, exploration order).
        name, kind: label and surface type.
        curvature: sampled Gaussian curvature (:class:`~.curvature.CurvatureInfo`).
        status: ``"converted"`` (its LN elements are in the result's surface) or
            ``"kept"`` (the fallback: the face stays as it is; ``reason`` says why).
        elements: LN macro elements used (for a kept face: those of the last attempt).
        max_deviation: max(ln_to_face, face_to_ln), model units, at the sample points.
        ln_to_face, face_to_ln: the two directions (to the face's surface).
        boundary: distance of the LN border curves from the face's border curves.
        max_normal_angle: radians, LN normal against the face normal at the foot point.
        min_det: smallest |det| of a sub-patch's unit vertex normals (0: parabolic; the
            exact offset needs it above 1e-9).
        seconds: kernel time for this face plus its share (by elements) of the shared
            LN construction and refinement time.
    """

    index: int
    name: str
    kind: str
    curvature: CurvatureInfo
    status: str = "pending"
    reason: str = ""
    elements: int = 0
    max_deviation: float = float("nan")
    ln_to_face: float = float("nan")
    face_to_ln: float = float("nan")
    boundary: float = float("nan")
    max_normal_angle: float = float("nan")
    min_det: float = float("nan")
    folded: int = 0
    repaired: int = 0
    samples_per_element: int = 0
    seconds: float = 0.0

    @property
    def converted(self) -> bool:
        return self.status == "converted"

    def summary(self) -> str:
        """One line for the command-line report."""
        head = f"face {self.index:<4} {self.kind:<10} {self.curvature.kind:<16}"
        if self.converted:
            return (f"{head} converted: {self.elements} elements, max deviation "
                    f"{self.max_deviation:.2e}, normal angle "
                    f"{np.degrees(self.max_normal_angle):.3f} deg, {self.seconds:.2f} s")
        extra = ""
        if self.elements:
            extra = (f" [LN attempt: {self.elements} elements, deviation "
                     f"{self.max_deviation:.2e}]")
        return f"{head} kept: {self.reason}{extra}"


@dataclass(frozen=True)
class ConversionResult:
    """The LN surface of the converted faces, and the figures measured.

    Attributes:
        tol: the tolerance asked for.
        faces: one :class:`FaceReport` per input face.
        surface: the :class:`~lnsurf_cad.ln.surface.LNSurface` of the converted faces
            (None if no face was converted).
        mesh: the triangle mesh (exact points and normals of the faces) it interpolates.
        element_face: (T,) input face number of every LN element.
        element_uv: (T, 3, 2) (u, v) of every element's corners on its face.
        deviation: per-element final measurement (:class:`~.measure.Deviation`).
        rounds: refinement rounds used.
        g1_edges / crease_edges: shared edges between converted faces that were merged
            (G¹ in the LN surface) / kept apart (creases, C⁰ within the tolerance).
        max_g1_input_angle: the largest normal angle of the input faces along the merged
            edges (radians).
        seconds, timings: wall time, and per stage.
    """

    tol: float
    faces: tuple[FaceReport, ...]
    source: object = None
    surface: object = None
    mesh: object = None
    element_face: np.ndarray | None = None
    element_uv: np.ndarray | None = None
    deviation: object = None
    rounds: int = 0
    g1_edges: int = 0
    crease_edges: int = 0
    max_g1_input_angle: float = 0.0
    seconds: float = 0.0
    timings: dict = field(default_factory=dict)
    notes: tuple = ()
    #: per round: (elements, max deviation, folded, repaired or folded elements, repair on)
    history: tuple = ()
    #: (LNSurface, element face, element uv) of the last attempt, before faces fell back
    attempt: tuple = (None, None, None)

    @property
    def converted(self) -> list[FaceReport]:
        return [r for r in self.faces if r.converted]

    @property
    def kept(self) -> list[FaceReport]:
        return [r for r in self.faces if not r.converted]

    @property
    def elements(self) -> int:
        return 0 if self.surface is None else self.surface.n_elements

    @property
    def max_deviation(self) -> float:
        c = [r.max_deviation for r in self.converted]
        return max(c) if c else float("nan")

    @property
    def max_normal_angle(self) -> float:
        c = [r.max_normal_angle for r in self.converted]
        return max(c) if c else float("nan")

    @property
    def within_tolerance(self) -> bool:
        return bool(self.converted) and self.max_deviation <= self.tol

    def face(self, index: int) -> FaceReport:
        for r in self.faces:
            if r.index == index:
                return r
        raise KeyError(index)

    def offset_family(self):
        """Exact offsets of the LN surface (:func:`lnsurf_cad.ln.offset.offset_family`),
        built once."""
        fam = self.__dict__.get("_family")
        if fam is None:
            from ..errors import ConstructionError
            from ..ln.offset import offset_family

            if self.surface is None:
                raise ConstructionError("no face was converted, so there is no LN offset")
            fam = offset_family(self.surface)
            self.__dict__["_family"] = fam
        return fam

    def offset(self, distance: float):
        """The exact rational offset at ``distance`` (along the faces' normals)."""
        return self.offset_family().at(distance)

    def to_shell_description(self, name: str = "base"):
        from ..errors import ConstructionError

        if self.surface is None:
            raise ConstructionError("no face was converted")
        return self.surface.to_shell_description(name)

    def to_occ(self, name: str = "base"):
        """The LN base surface as an OCCT ``TopoDS_Shell`` (imports OCP)."""
        from ..occ import build_shell

        return build_shell(self.to_shell_description(name))

    def summary(self) -> str:
        lines = [r.summary() for r in self.faces]
        if self.surface is not None:
            lines.append(
                f"LN surface: {self.elements} elements ({3 * self.elements} B-spline faces), "
                f"max deviation {self.max_deviation:.2e} (tolerance {self.tol:g}), normal "
                f"angle {np.degrees(self.max_normal_angle):.3f} deg, {self.rounds} rounds, "
                f"{self.g1_edges} G1 edge(s) merged, {self.crease_edges} crease(s)")
        return "\n".join(lines)


def _mutable_twin(cls):
    """A mutable dataclass with the fields of the frozen ``cls``, for building one step by
    step (the pipeline fills reports as it learns things); ``.freeze()`` makes the frozen
    value, with lists turned into tuples."""
    spec = []
    for f in fields(cls):
        if f.default is not MISSING:
            spec.append((f.name, f.type, field(default=f.default)))
        elif f.default_factory is not MISSING:
            spec.append((f.name, f.type, field(default_factory=f.default_factory)))
        else:
            spec.append((f.name, f.type))

    def freeze(self):
        vals = {}
        for f in fields(cls):
            v = getattr(self, f.name)
            if isinstance(v, list):
                v = tuple(x.freeze() if hasattr(x, "freeze") else x for x in v)
            vals[f.name] = v
        return cls(**vals)

    return make_dataclass(f"{cls.__name__}Draft", spec, namespace={"freeze": freeze})


#: Mutable twins used while converting (frozen with ``.freeze()`` when done).
FaceReportDraft = _mutable_twin(FaceReport)
ConversionResultDraft = _mutable_twin(ConversionResult)
