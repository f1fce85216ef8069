"""The *Thicken* feature: the exact thick solid between an LN surface and its offset.

A thin command (``commands.ThickenCommand``) creates it; this proxy calls the library
(:meth:`lnsurf_cad.ln.surface.LNSurface.thicken`) and builds the solid with
:mod:`.part_builder` from the same kernel-neutral description the OCP adapter uses.
"""

from __future__ import annotations

from lnsurf_cad.errors import LNSurfError

from . import part_builder
from .features import (
    _MEASURED,
    DEFAULT_OFFSET,
    OnLNSurface,
    _add,
    _add_measured,
    _fail,
    _set_read_only,
    _succeeded,
    follow_label,
    make_on_surface,
    set_measured,
)


class LNThicken(OnLNSurface):
    """Proxy of the thick solid feature (``Part::FeaturePython``)."""

    TYPE = "LNSurf::Thicken"
    MEASURED = ("Faces", "Volume", "Status")

    def _add_properties(self, obj) -> None:
        _add(obj, "App::PropertyLink", "Base", "Thicken", "LN surface feature to thicken")
        if _add(obj, "App::PropertyDistance", "Thickness", "Thicken",
                "thickness (positive along the surface normals, negative against them)"):
            obj.Thickness = DEFAULT_OFFSET
        _add(obj, "App::PropertyInteger", "Faces", "Measured",
             "B-rep faces: base, exact offset, one side wall per boundary edge", _MEASURED)
        _add(obj, "App::PropertyFloat", "Volume", "Measured",
             "volume by Steiner's formula from the exact curvatures (mm³)", _MEASURED)
        _add_measured(obj, "VolumeError", "|FreeCAD's volume of the solid − Volume| / Volume")
        _add(obj, "App::PropertyString", "Status", "Measured", "notes, or the error",
             _MEASURED)
        _set_read_only(obj, self.MEASURED)

    def execute(self, obj):
        base = self.base_of(obj)
        thickness = float(obj.Thickness.Value)
        follow_label(obj, "Thicken", thickness)
        error = None
        try:
            from lnsurf_cad.ln.thicken import steiner_volume

            surface = base.Proxy.ln_surface(base)
            desc = surface.thicken(thickness, name=obj.Label)
            shape = part_builder.shape_from_description(desc)
            volume = steiner_volume(surface, thickness)
        except LNSurfError as exc:
            error = str(exc)
        if error is not None:  # outside the except block (see features._raise_reported)
            _fail(obj, error)
        obj.Shape = shape
        obj.Faces = desc.n_faces
        obj.Volume = volume
        set_measured(obj, "VolumeError", abs(shape.Volume - volume) / volume)
        obj.Status = (f"ok; exact thick solid of {thickness:g} mm ({shape.ShapeType}, "
                      f"volume {volume:.6g} mm³)")
        _succeeded(obj)


def is_ln_thicken(obj) -> bool:
    return isinstance(getattr(obj, "Proxy", None), LNThicken)


def makeLNThicken(base, thickness: float = DEFAULT_OFFSET, doc=None, name: str = "LNThicken",
                  recompute: bool = True):
    """Create the exact thick solid feature of the LN surface feature ``base``."""
    return make_on_surface(LNThicken, base, "Thickness", thickness, name, doc, recompute,
                           "LNSurf_Thicken.svg", (0.55, 0.75, 0.45))
