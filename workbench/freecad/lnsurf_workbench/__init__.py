"""LN Surfaces workbench for FreeCAD (namespace package ``freecad.lnsurf_workbench``).

FreeCAD imports this package at start-up (App and GUI) when the ``workbench`` folder of
the lnsurf-cad repository is linked into a ``Mod`` folder.  It makes the ``lnsurf_cad``
package of the same repository importable — the repository root is the parent of
``workbench/``, found through symlinks — so no separate ``pip install`` is needed.  An
``lnsurf_cad`` installed in FreeCAD's Python is used only when the workbench does not sit
in a checkout.
"""

from __future__ import annotations

import os
import sys

__version__ = "0.1.0"

PACKAGE_DIR = os.path.dirname(os.path.realpath(__file__))
WORKBENCH_DIR = os.path.dirname(os.path.dirname(PACKAGE_DIR))
REPO_ROOT = os.path.dirname(WORKBENCH_DIR)
ICON_DIR = os.path.join(PACKAGE_DIR, "resources", "icons")


def _add_repo_to_path() -> None:
    if os.path.isfile(os.path.join(REPO_ROOT, "lnsurf_cad", "__init__.py")):
        if REPO_ROOT not in sys.path:
            sys.path.insert(0, REPO_ROOT)


def icon(name: str) -> str:
    """Absolute path of an icon of the workbench (``resources/icons/<name>``)."""
    return os.path.join(ICON_DIR, name)


_add_repo_to_path()

#: File > Open / Import filter of :mod:`.step_import` (one object per STEP body).
STEP_IMPORT_FILTER = "STEP with named bodies, LN Surfaces (*.step *.stp *.stpZ *.STEP *.STP)"

