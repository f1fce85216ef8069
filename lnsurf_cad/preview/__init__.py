"""Previews and reports: zebra stripes, curvature maps, translucent offsets, HTML pages.

Surface people judge a G¹ surface by looking at it: reflection lines (zebra stripes) that
run on across the patch boundaries, a curvature map without spikes, offsets hovering at
constant distance.  This package draws exactly that, headless:

* :func:`scene_from_surface` (in-memory LN data: exact normals and curvatures from the
  Bézier derivatives), :func:`scene_from_linnor` (LINNOR surfaces, likewise) or
  :func:`scene_from_step` (a STEP file through OCCT);
* :func:`render_scene`: one PNG with a zebra panel and a curvature panel (own z-buffer
  rasteriser in numpy, matplotlib's Agg canvas for the composition — no display);
* :mod:`.report`: a self-contained HTML page with the previews and the measured figures.

numpy only at import time; matplotlib is imported when rendering, OCP only for STEP files.

Example::

    from lnsurf_cad.preview import scene_from_surface, render_scene
    render_scene(scene_from_surface(surface, mesh, offsets)).save("preview.png")
"""

from __future__ import annotations

from .linnor_source import scene_from_linnor
from .ln_source import element_g1_angles, scene_from_surface, stripe_discontinuity
from .scene import Curves, Layer, Scene, View, stripe_phase


def render_scene(*args, **kwargs):
    """See :func:`lnsurf_cad.preview.render.render_scene` (imports matplotlib)."""
    from .render import render_scene as _render

    return _render(*args, **kwargs)


def scene_from_step(path, title: str = ""):
    """See :func:`lnsurf_cad.preview.step_source.scene_from_step` (imports OCP)."""
    from .step_source import scene_from_step as _scene

    return _scene(path, title)


__all__ = [
    "Curves",
    "Layer",
    "Scene",
    "View",
    "element_g1_angles",
    "render_scene",
    "scene_from_linnor",
    "scene_from_step",
    "scene_from_surface",
    "stripe_discontinuity",
    "stripe_phase",
]
