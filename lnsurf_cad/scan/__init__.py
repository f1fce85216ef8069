"""Dense scans within a tolerance: ``convert_mesh`` (numpy/scipy; decimation by
``fast_simplification``).  See :mod:`.pipeline`."""

from .pipeline import Round, ScanConversion, convert_mesh, deviation
from .reference import SmoothReference

__all__ = ["Round", "ScanConversion", "SmoothReference", "convert_mesh", "deviation"]
