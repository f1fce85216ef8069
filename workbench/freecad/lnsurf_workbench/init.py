"""App start-up of the LN Surfaces workbench (FreeCAD imports ``freecad.<name>.init``
with or without the GUI): registers the STEP importer with one object per body
(:mod:`.step_import`) for File > Open / Import."""

import FreeCAD
from freecad.lnsurf_workbench import STEP_IMPORT_FILTER

FreeCAD.addImportType(STEP_IMPORT_FILTER, "freecad.lnsurf_workbench.step_import")
