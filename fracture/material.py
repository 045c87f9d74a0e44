"""Carry the input's interior material over to the fragments (``fracture_mesh(..., interior=mask)``).

The fracture methods only know that the faces they create (cuts, caps) are interior; every
fragment face that is part of the input surface comes out exterior. When the input is itself a
fragment (a re-break) or an object whose repair added caps, some of its faces are interior
already. :func:`carry_interior` marks every exterior fragment face lying on such an input face.

Exterior fragment faces lie on input faces (pieces of them, to rounding), so the match is by
plane: input faces are grouped by (unoriented) plane, within ``MATERIAL_PLANE_RELATIVE`` of the
diagonal in offset and ``MATERIAL_NORMAL_SINE`` in normal; a fragment face on a plane whose
input faces are all interior becomes interior, on an all-exterior plane (or none) it is left as it
is, and on a mixed plane the input triangle containing its centroid (a 2D barycentric test in the
plane's projection) decides. Fragment faces too small for a trustworthy normal
(``MATERIAL_MIN_AREA_RELATIVE``) stay as the method made them.

:func:`material_planes` groups the input once (:func:`fracture.fracture_mesh` also reads from it
whether some plane is mixed: the volume method's convex paths merge coplanar faces into one
polygon, so there it cuts by booleans, which keep the input's triangles); :func:`carry_interior`
then marks the fragments.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from . import tolerances as tol
from .finish import cross3

__all__ = ["MaterialPlanes", "material_planes", "carry_interior"]

# In the scaled plane keys of :func:`_planes` the match tolerance is a distance of 1. Keys are
# deduplicated into cells of side _CELL (4D diagonal 1: a cell's keys are within the tolerance
# of each other); cells whose first keys lie within _LINK are one plane (two keys within the
# tolerance have cells' first keys within 1 + 2 * 1: grouping errs towards merging, so planes a
# few tolerances apart are one, which sends more faces to the triangle test); a fragment face goes to the group of the nearest
# cell within _REACH (its own input face's cell is at most a cell diagonal away).
_CELL = 0.5
_LINK = 3.0
_REACH = 1.0


def _planes(tri: np.ndarray, diag: float, area_min: float):
    """Scaled plane coordinates of triangles (a KD-tree distance of 1 is the match tolerance).

    Parameters
    ----------
    tri : (T, 3, 3) float
    diag : float
        Length scale of the offset tolerance.
    area_min : float
        Triangles with less area get no plane.

    Returns
    -------
    keys : (K, 4) float
        ``[n / MATERIAL_NORMAL_SINE, (n . c) / (MATERIAL_PLANE_RELATIVE * diag)]`` of the K
        triangles with a plane (n the unit normal, c the centroid).
    ok : (T,) bool
        Which triangles have one (the rows of ``keys``, in order).
    normals : (K, 3) float
        Their unit normals.
    """
    cr = cross3(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    twice = np.sqrt(np.einsum("ij,ij->i", cr, cr))
    ok = 0.5 * twice > area_min
    n = cr[ok] / twice[ok, None]
    d = np.einsum("ij,ij->i", n, tri[ok].mean(axis=1))
    keys = np.column_stack([n / tol.MATERIAL_NORMAL_SINE, d / (tol.MATERIAL_PLANE_RELATIVE * diag)])
    return keys, ok, n


def _cells(q: np.ndarray):
    """Equal rows of an integer array (a faster ``np.unique(q, axis=0)``).

    Parameters
    ----------
    q : (P, D) int64

    Returns
    -------
    first : (C,) int64
        Index of one row of each distinct row (the first in sorted order).
    cell : (P,) int64
        The distinct row of every row (0 .. C-1).
    """
    order = np.lexsort(q.T[::-1])
    qs = q[order]
    new = np.ones(len(q), bool)
    new[1:] = (qs[1:] != qs[:-1]).any(axis=1)
    cell = np.empty(len(q), np.int64)
    cell[order] = np.cumsum(new) - 1
    return order[new], cell


def _bary_min(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Smallest barycentric coordinate of 2D points ``p`` in triangles ``(a, b, c)`` (all (P, 2)).

    Positive inside, zero on an edge, negative outside; ``(P,)``. The triangles are not degenerate
    in projection (their area is at least ``MATERIAL_MIN_AREA_RELATIVE * diag**2 / sqrt(3)``).
    """
    def cross(u, v):
        return u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]

    total = cross(b - a, c - a)
    wa = cross(b - p, c - p) / total
    wb = cross(c - p, a - p) / total
    return np.minimum(np.minimum(wa, wb), 1.0 - wa - wb)


def _mixed(cent, fgroup, tri, tgroup, axis, interior):
    """Decide faces on mixed planes by the input triangle of their plane containing their centroid.

    Parameters
    ----------
    cent : (M, 3) float
        Centroids of the fragment faces to decide.
    fgroup : (M,) int
        Their plane group.
    tri : (T, 3, 3) float
        The input triangles of the mixed groups.
    tgroup : (T,) int
        Their plane group.
    axis : (G,) int
        Per group, the coordinate dropped to project it to 2D (its normal's largest).
    interior : (T,) bool
        The input triangles' mask.

    Returns
    -------
    (M,) int8
        1: interior, 0: exterior, -1: in no triangle of its plane (left as it is).
    """
    out = np.full(len(cent), -1, np.int8)
    order = np.argsort(tgroup, kind="stable")
    tri, tgroup, interior = tri[order], tgroup[order], interior[order]
    groups, start, count = np.unique(tgroup, return_index=True, return_counts=True)
    slot = np.searchsorted(groups, fgroup)           # every fgroup is a mixed group, so it is found
    per_face = count[slot]
    keep2d = np.array([[1, 2], [0, 2], [0, 1]])      # the coordinates kept when dropping axis 0, 1, 2
    # pairs (face, triangle of its plane) in chunks of bounded size: no loop over triangles
    ends = np.cumsum(per_face)
    lo = 0
    while lo < len(cent):
        hi = int(np.searchsorted(ends, (ends[lo - 1] if lo else 0) + tol.MATERIAL_PAIR_CHUNK, side="right"))
        hi = max(hi, lo + 1)
        reps = per_face[lo:hi]
        face = np.repeat(np.arange(lo, hi), reps)
        first = np.cumsum(reps) - reps
        t = start[slot[face]] + (np.arange(len(face)) - np.repeat(first, reps))
        kept = keep2d[axis[fgroup[face]]]            # (P, 2)
        rows = np.arange(len(face))[:, None]
        p = cent[face][rows, kept]
        a, b, c = (tri[t, k][rows, kept] for k in range(3))
        score = _bary_min(p, a, b, c)
        # the most-inside triangle per face (a centroid near a shared edge is inside both to rounding)
        best = np.lexsort((-score, face))
        lead = np.ones(len(best), bool)
        lead[1:] = face[best][1:] != face[best][:-1]
        best = best[lead]
        inside = score[best] >= -tol.MATERIAL_BARY_TOLERANCE
        out[face[best][inside]] = interior[t[best][inside]]
        lo = hi
    return out


@dataclass(eq=False)
class MaterialPlanes:
    """The input's faces grouped by plane, with the material of each group.

    Attributes
    ----------
    triangles : (K, 3, 3) float
        The input triangles that have a plane (area above ``MATERIAL_MIN_AREA_RELATIVE * diag**2``).
    interior : (K,) bool
        Their mask.
    group : (K,) int
        Their plane group (0 .. G-1); coplanar faces of either orientation share one.
    status : (G,) int8
        Per group: 1 every face interior, 0 none, -1 mixed.
    axis : (G,) int
        Per group, the coordinate its 2D projection drops (its normal's largest component).
    tree : scipy.spatial.cKDTree
        Over the scaled plane keys of the plane cells (see :func:`_planes`), both orientations.
    cell_group : (C,) int
        The group of each tree point.
    diagonal : float
        The input's bounding-box diagonal (the tolerances' length scale).
    """

    triangles: np.ndarray
    interior: np.ndarray
    group: np.ndarray
    status: np.ndarray
    axis: np.ndarray
    tree: cKDTree
    cell_group: np.ndarray
    diagonal: float

    @property
    def mixed(self) -> bool:
        """Whether some plane holds both interior and exterior input faces."""
        return bool((self.status == -1).any())


def material_planes(vertices: np.ndarray, faces: np.ndarray, interior: np.ndarray) -> MaterialPlanes | None:
    """Group an input mesh's faces by plane, for :func:`carry_interior`.

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int
    interior : (F,) bool
        True on input faces of interior material.

    Returns
    -------
    MaterialPlanes or None
        None when nothing is to be carried over (no interior face with a plane, an empty or
        zero-size mesh).
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    mask = np.asarray(interior, dtype=bool)
    if len(v) == 0 or len(f) == 0 or not mask.any():
        return None
    diag = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
    if not diag > 0:
        return None
    keys, ok, normals = _planes(v[f], diag, tol.MATERIAL_MIN_AREA_RELATIVE * diag * diag)
    tri, mask = v[f][ok], mask[ok]
    k = len(keys)
    if not mask.any():
        return None
    # Both orientations of every plane, deduplicated into cells of half the tolerance (a flat
    # side of many triangles is one cell, so linking cells stays linear), cells within the
    # tolerance linked; a face's group is the unordered pair of its two orientations' components.
    both = np.concatenate([keys, -keys])
    first, cell = _cells(np.floor(both / _CELL).astype(np.int64))
    tree = cKDTree(both[first])
    pairs = tree.query_pairs(_LINK, output_type="ndarray")
    n_cells = len(first)
    graph = coo_matrix((np.ones(len(pairs), np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n_cells, n_cells))
    _, comp = connected_components(graph, directed=False)
    a, b = comp[cell[:k]], comp[cell[k:]]
    _, group = np.unique(np.minimum(a, b) * n_cells + np.maximum(a, b), return_inverse=True)
    group = group.reshape(-1)
    n_groups = int(group.max()) + 1
    cell_group = np.empty(n_cells, np.int64)
    cell_group[cell[:k]] = group
    cell_group[cell[k:]] = group
    n_int = np.bincount(group, weights=mask, minlength=n_groups)
    n_all = np.bincount(group, minlength=n_groups)
    status = np.where(n_int == n_all, 1, np.where(n_int == 0, 0, -1)).astype(np.int8)
    _, lead = np.unique(group, return_index=True)
    axis = np.argmax(np.abs(normals[lead]), axis=1)
    return MaterialPlanes(tri, mask, group, status, axis, tree, cell_group, diag)


def carry_interior(planes: MaterialPlanes | None, fragments: list) -> list:
    """Mark the fragment faces lying on interior input faces as interior, in place.

    Parameters
    ----------
    planes : MaterialPlanes or None
        The input's plane groups (:func:`material_planes`); None leaves the fragments as they are.
    fragments : list of Fragment
        The fracture's result, in the input's frame. A fragment's ``interior`` (F_i,) is
        replaced by a new array where any face changes (never modified in place: it may be
        shared); faces already interior stay interior, and geometry, UVs and everything else
        are left as they are.

    Returns
    -------
    list of Fragment
        ``fragments``.

    Notes
    -----
    Faces added by a repair inside the fracture (an open input closed) lie on no input face and
    keep the material the method gave them (:mod:`fracture.solid_repair`'s caps are interior). Exterior fragment faces with less area
    than ``MATERIAL_MIN_AREA_RELATIVE * diag**2`` are not matched (their normal is rounding). A
    fragment face that spans input triangles of both materials on one plane (a method that
    merges coplanar faces: the volume method's convex paths) goes by its centroid;
    :func:`fracture.fracture_mesh` avoids those paths when the mask has such planes.
    """
    if planes is None or not fragments:
        return fragments
    # the exterior faces of all fragments, in one batch
    sel, tris = [], []
    for i, frag in enumerate(fragments):
        fv, ff = frag.arrays()
        fi = np.zeros(len(ff), bool) if frag.interior is None else np.asarray(frag.interior, bool)
        ext = np.nonzero(~fi)[0]
        sel.append((i, ext))
        tris.append(np.asarray(fv, np.float64)[np.asarray(ff, np.int64)[ext]])
    tri = np.concatenate(tris)
    if len(tri) == 0:
        return fragments
    diag = planes.diagonal
    keys, ok, _ = _planes(tri, diag, tol.MATERIAL_MIN_AREA_RELATIVE * diag * diag)
    dist, hit = planes.tree.query(keys, k=1, distance_upper_bound=_REACH)
    group = np.full(len(tri), -1)
    found = np.isfinite(dist)
    group[np.nonzero(ok)[0][found]] = planes.cell_group[hit[found]]
    on = group >= 0
    status = np.where(on, planes.status[np.maximum(group, 0)], 0)
    new = status == 1
    mixed = np.nonzero(status == -1)[0]
    if len(mixed):
        in_mixed = planes.status[planes.group] == -1
        res = _mixed(tri[mixed].mean(axis=1), group[mixed], planes.triangles[in_mixed], planes.group[in_mixed],
                     planes.axis, planes.interior[in_mixed])
        new[mixed] = res == 1
    at = 0
    for i, ext in sel:
        flip = new[at:at + len(ext)]
        at += len(ext)
        if flip.any():
            frag = fragments[i]
            fi = np.zeros(len(frag.arrays()[1]), bool) if frag.interior is None else np.array(frag.interior, bool)
            fi[ext[flip]] = True
            frag.interior = fi
    return fragments
