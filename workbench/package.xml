<?xml version="1.0" encoding="UTF-8" standalone="no" ?>
<package format="1" xmlns="https://wiki.freecad.org/Package_Metadata">
  <name>LN Surfaces</name>
  <description>Exact CAD surfaces from meshes with vertex normals: G1 LN spline surfaces (Jüttler–Sampoli) as trimmed B-spline faces, their exact rational offsets, and STEP export for milling.</description>
  <version>0.1.0</version>
  <date>2026-12-14</date>
  <maintainer email="">lnsurf-cad developers</maintainer>
  <license>LGPL-2.1-or-later</license>
  <icon>freecad/lnsurf_workbench/resources/icons/LNSurf_Workbench.svg</icon>
  <freecadmin>0.20</freecadmin>
  <depend>numpy</depend>
  <depend>scipy</depend>
  <tag>surfaces</tag>
  <tag>mesh</tag>
  <tag>offset</tag>
  <tag>CAM</tag>
  <content>
    <workbench>
      <name>LN Surfaces</name>
      <classname>LNSurfWorkbench</classname>
      <subdirectory>./</subdirectory>
      <icon>freecad/lnsurf_workbench/resources/icons/LNSurf_Workbench.svg</icon>
      <freecadmin>0.20</freecadmin>
    </workbench>
  </content>
</package>
