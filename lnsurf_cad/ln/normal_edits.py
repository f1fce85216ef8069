"""Corner normals changed where elements fold after every repair (the last resort of
:func:`.build.interpolate_ln`), and the estimated normals set back around folds.  Each
function returns a new mesh; the vertices are never moved."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..mesh.normals import angle_weighted_sums, face_unit_normals
from ..mesh.vectors import _unit

FACET_KEEP_ANGLE = 1.0  # a corner normal this close (degrees) to the face's is kept


def face_estimates(mesh, V, faces, wedge, vertices: np.ndarray):
    """The mesh with the normals of every side (wedge) at ``vertices`` replaced by the
    angle-weighted normal of that side's faces; the number of corners changed and the
    largest change in degrees."""
    est = _unit(angle_weighted_sums(V, faces, wedge, int(wedge.max()) + 1))
    at = np.isin(faces, vertices)
    cn = mesh.face_corner_normals().copy()
    new = est[wedge]
    cos = np.einsum("fkd,fkd->fk", cn, new)
    change = at & (cos < np.cos(np.radians(FACET_KEEP_ANGLE)))
    cn[change] = new[change]
    turned = float(np.degrees(np.arccos(np.clip(cos[change], -1, 1))).max()) \
        if change.any() else 0.0
    return replace(mesh, corner_normals=cn, normal_estimate=None), int(change.sum()), turned


def flat_facets(mesh, V, faces, bad: np.ndarray):
    """The mesh with the corner normals of the elements ``bad`` set to their face normal
    (kept where within FACET_KEEP_ANGLE of it), and the largest change in degrees.

    A triangle whose given or estimated normals fold every G¹ patch over it (CAD normals
    turned inside a degenerate blend; a scan's crease whose bisection left slivers) keeps
    its vertices but takes its own plane's normal at its corners: the corners become new
    wedges, its edges creases (one curve shared with the neighbour, along m_A × m_B), and
    the element a planar one, exact.  The neighbours keep their normals."""
    fn = face_unit_normals(V, faces[bad])
    cn = mesh.face_corner_normals().copy()
    old = cn[bad]
    cos = np.einsum("kcd,kd->kc", old, fn)
    keep = cos >= np.cos(np.radians(FACET_KEEP_ANGLE))
    cn[bad] = np.where(keep[..., None], old, fn[:, None, :])
    turned = float(np.degrees(np.arccos(np.clip(cos[~keep], -1, 1))).max()) if (~keep).any() \
        else 0.0
    return replace(mesh, corner_normals=cn, normal_estimate=None), turned


def normals_back(mesh, bad: np.ndarray):
    """The mesh with the estimated normals (before :mod:`lnsurf_cad.mesh.normal_fit`) back
    at every corner of the vertices of the elements ``bad``, and how many corners changed.
    The normals fitted to the chords make LN elements regular far more often, but their
    roughness can fold a fallback element whose edges are all Hermite curves."""
    at = np.isin(mesh.faces, np.unique(mesh.faces[bad]))
    cn = mesh.face_corner_normals().copy()
    changed = at & (cn != mesh.normal_estimate).any(axis=2)
    cn[at] = mesh.normal_estimate[at]
    return replace(mesh, corner_normals=cn, normal_estimate=None), int(changed.sum())
