"""GUI start-up of the LN Surfaces workbench (imported by FreeCAD when the GUI is up)."""

import FreeCADGui
from freecad.lnsurf_workbench import icon


class LNSurfWorkbench(FreeCADGui.Workbench):
    """LN Surfaces: exact CAD surfaces from meshes with normals, exact offsets, STEP."""

    MenuText = "LN Surfaces"
    ToolTip = "Exact G1 spline surfaces from meshes with normals, exact offsets, STEP"
    Icon = icon("LNSurf_Workbench.svg")

    def Initialize(self):
        from freecad.lnsurf_workbench import commands

        self.appendToolbar("LN Surfaces", commands.COMMANDS)
        self.appendMenu("LN Surfaces", commands.COMMANDS)

    def Activated(self):
        pass

    def Deactivated(self):
        pass

    def GetClassName(self):
        return "Gui::PythonWorkbench"


FreeCADGui.addWorkbench(LNSurfWorkbench())
