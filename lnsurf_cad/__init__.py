"""lnsurf_cad: exact CAD surfaces from points with normals (LN splines, LINNOR)."""

__version__ = "0.1.0"
