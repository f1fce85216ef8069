"""LINNOR: cubic and bicubic C¹ interpolation with linearly varying boundary normal.

J. Peters, *Local cubic and bicubic C¹ surface interpolation with linearly varying
boundary normal*, CAGD 7 (1990).  Every mesh edge becomes a cubic, every triangle a
cubic triangular patch, every quad a bicubic patch (the lowest degrees, and quads
natively); the surface normal along every patch boundary is the linear blend of the
end normals, weighted by the curvature weights ω = shape(i, j) (Sec. 5).

Typical use::

    from lnsurf_cad.linnor import interpolate_linnor, measure_linnor
    surface = interpolate_linnor(mesh)              # LinnorSurface (numpy Bézier nets)
    figures = measure_linnor(surface)               # interpolation, normals, G¹ angle
    description = surface.to_shell_description()    # faces/edges for the CAD adapters

Core code: numpy/scipy only (no OCP).
"""

from .build import interpolate_linnor
from .checks import (
    LinnorExactness,
    description_edge_gap,
    edge_g1,
    enclosed_volume,
    measure_linnor,
)
from .solve import CONSISTENCY_TOL
from .surface import LinnorSurface
from .topology import Grid

__all__ = [
    "CONSISTENCY_TOL",
    "Grid",
    "LinnorExactness",
    "LinnorSurface",
    "description_edge_gap",
    "edge_g1",
    "enclosed_volume",
    "interpolate_linnor",
    "measure_linnor",
]
