"""The volume method's general path: one manifold3d boolean per Voronoi cell.

Each cell (``Manifold.hull_points`` of its vertices) is intersected with the
solid (:func:`_clip_cells`), except:

* on big meshes, cells that surely miss the surface (a voxel occupancy table
  of the surface triangles' boxes) and whose seed is inside are wholly inside
  the solid: their hull is the fragment, no boolean;
* on big meshes (more than ``CHUNK_MIN_TRIANGLES``) a cell is intersected with
  the smallest piece ``solid ∩ box`` of a lazily built, cached tree of
  overlapping boxes that contains the cell's conservative material box
  (:class:`~fracture.volume.solid._Chunk`), not with the whole solid: a
  boolean's cost grows with the triangle count of its operands;
* big-mesh cells left with the whole solid are coloured (no two Delaunay
  neighbours alike, :func:`_colour_classes`) and each colour class is one
  composed operand (:func:`_compose`).

``decompose()`` splits a cell's result into islands (:func:`_islands`), one
fragment each; a cavity's inward shell stays with the island around it.
Faces whose ``run_original_id`` is the solid's are exterior (input normals,
interpolated input UVs, ``face_id`` gives ``source_faces``); all others come
from cell planes and are flagged ``interior``, with planar UVs of their cut
plane (:func:`_piece_geometry`). Mass properties of all pieces are computed
in one batch (:func:`_finish`).
"""
from __future__ import annotations

import manifold3d as m3
import numpy as np

from .. import tolerances as tol
from ..finish import make_fragment
from ..fragment import Fragment
from ..voronoi import ParityGrid, VoronoiCells
from .solid import _Solid, _unpack
from .vec import _corner_planar_uv, _dots

__all__ = ["_fracture_cells", "_far_fragments", "_island_fragments", "_order_key"]


def _piece_geometry(g, solid: _Solid, plane_n: np.ndarray | None, plane_d: np.ndarray | None):
    """MeshGL64 of one piece -> (vertices, faces, interior, uv, source_faces) or None."""
    v, f, ext, fid, vp, tri, rep = _unpack(g, solid.run_id)
    if len(f) < 4:
        return None
    if solid.prep.cap is not None:  # caps closing an open input are interior material (issue 18)
        ext = ext & ~solid.prep.cap[np.maximum(fid, 0)]
    interior = ~ext
    src = solid.prep.face_index[fid[ext]] if ext.any() else np.zeros(0, np.int64)
    src = np.unique(src[src >= 0])
    uv = None
    if solid.has_uv:
        # interior faces: planar UVs of their cut plane
        uv = np.zeros((len(v), 2))
        if interior.any():
            ti = f[interior]
            if plane_n is not None and len(plane_n):
                c = v[ti].mean(axis=1)
                k = np.argmin(np.abs(_dots(c, plane_n) - plane_d), axis=1)
                nrm = plane_n[k]
            else:
                t = v[ti]
                nrm = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
            _corner_planar_uv(uv, v, ti, nrm)
        if ext.any():
            corners = tri[ext].reshape(-1)
            uv[rep[corners]] = vp[corners, 3:5]
    return v, f, interior, uv, src


def _finish(geoms: list, solid: _Solid) -> list:
    """Fragments of many piece geometries, mass properties computed in one batch.

    Parameters
    ----------
    geoms : list of (vertices, faces, interior, uv, source_faces) or None

    Returns
    -------
    list of Fragment or None (None for missing or dust pieces), aligned with ``geoms``.
    """
    ok = [k for k, gm in enumerate(geoms) if gm is not None]
    out = [None] * len(geoms)
    if not ok:
        return out
    tris = []
    lab = []
    refs = np.empty((len(ok), 3))
    for j, k in enumerate(ok):
        v, f = geoms[k][0], geoms[k][1]
        refs[j] = v[0]
        tris.append(v[f] - v[0])
        lab.append(np.full(len(f), j))
    t = np.concatenate(tris)
    lab = np.concatenate(lab)
    det = np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2]))
    vol6 = np.bincount(lab, weights=det, minlength=len(ok))
    mom = np.stack([np.bincount(lab, weights=det * t[:, :, a].sum(axis=1), minlength=len(ok)) for a in range(3)], axis=1)
    dust = tol.MIN_FRAGMENT_VOLUME_RELATIVE * solid.prep.volume
    for j, k in enumerate(ok):
        volume = vol6[j] / 6.0
        if not volume > dust:
            continue
        v, f, interior, uv, src = geoms[k]
        com = refs[j] + mom[j] / (4.0 * vol6[j])
        out[k] = make_fragment(v, f, interior, uv=uv, source_faces=src, volume=volume, center_mass=com)
    return out


def _piece_fragment(g, solid: _Solid, plane_n=None, plane_d=None) -> Fragment | None:
    """One piece's Fragment (None for an empty or dust piece)."""
    return _finish([_piece_geometry(g, solid, plane_n, plane_d)], solid)[0]


def _island_fragments(man: m3.Manifold, solid: _Solid) -> list:
    """One Fragment per island of ``man`` (:func:`_islands`), empty and dust islands dropped."""
    return [fr for fr in (_piece_fragment(part, solid, None, None) for part in _islands(man)) if fr is not None]


class _Joined:
    """Several MeshGL64 shells as one mesh (an island and the cavities inside it)."""

    def __init__(self, meshes: list):
        nprop = max(np.asarray(g.vert_properties).shape[1] for g in meshes)
        vp, tri, mf, mt, ri, ro, fid = [], [], [], [], [0], [], []
        nv = nt = 0
        for g in meshes:
            p = np.asarray(g.vert_properties, dtype=np.float64)
            if p.shape[1] < nprop:
                p = np.hstack([p, np.zeros((len(p), nprop - p.shape[1]))])
            t = np.asarray(g.tri_verts, dtype=np.int64).reshape(-1, 3)
            vp.append(p)
            tri.append(t + nv)
            mf.append(np.asarray(g.merge_from_vert, dtype=np.int64) + nv)
            mt.append(np.asarray(g.merge_to_vert, dtype=np.int64) + nv)
            r = np.asarray(g.run_index, dtype=np.int64)
            ri.extend((r[1:] + 3 * nt).tolist())
            ro.extend(np.asarray(g.run_original_id, dtype=np.int64).tolist())
            f = np.asarray(g.face_id, dtype=np.int64)
            fid.append(f if len(f) == len(t) else np.full(len(t), -1, np.int64))
            nv += len(p)
            nt += len(t)
        self.vert_properties = np.vstack(vp)
        self.tri_verts = np.vstack(tri)
        self.merge_from_vert = np.concatenate(mf)
        self.merge_to_vert = np.concatenate(mt)
        self.run_index = np.asarray(ri, np.int64)
        self.run_original_id = np.asarray(ro, np.int64)
        self.face_id = np.concatenate(fid)


def _compose(parts: list) -> m3.Manifold:
    """One Manifold of disjoint Manifolds ``parts``, with no boolean.

    manifold3d 4 dropped ``Manifold.compose``; a union (``batch_boolean``)
    would run a real boolean wherever bounding boxes overlap, so the parts'
    meshes are concatenated (they do not intersect by construction) and
    rebuilt, which is what ``compose`` did.
    """
    if len(parts) == 1:
        return parts[0]
    meshes = [p.to_mesh64() for p in parts]
    props = [np.asarray(m.vert_properties, dtype=np.float64)[:, :3] for m in meshes]
    tris = [np.asarray(m.tri_verts, dtype=np.uint64).reshape(-1, 3) for m in meshes]
    offset = np.cumsum([0] + [len(p) for p in props[:-1]]).astype(np.uint64)
    tri = np.concatenate([t + o for t, o in zip(tris, offset)])
    return m3.Manifold(m3.Mesh64(np.ascontiguousarray(np.concatenate(props)), np.ascontiguousarray(tri)))


def _islands(man: m3.Manifold) -> list:
    """Connected pieces of ``man`` as meshes (MeshGL64 or :class:`_Joined`).

    ``decompose()`` also separates the boundary of a cavity (an inward-facing
    shell, negative volume) from the island around it; such shells are joined
    back to the smallest island that contains them, so each fragment is one
    solid with its voids (e.g. the far part around a buried impact).
    """
    if man.is_empty():
        return []
    parts = man.decompose()
    if len(parts) == 1:
        return [parts[0].to_mesh64()]
    vols = [p.volume() for p in parts]
    eps = tol.MIN_FRAGMENT_VOLUME_RELATIVE * sum(abs(v) for v in vols)
    pos = [k for k, v in enumerate(vols) if v > eps]
    neg = [k for k, v in enumerate(vols) if v < -eps]  # zero-volume slivers are dropped
    meshes = [p.to_mesh64() for p in parts]
    if not neg:
        return meshes
    if not pos:
        return []
    groups = {k: [meshes[k]] for k in pos}
    for c in neg:
        pt = np.asarray(meshes[c].vert_properties)[:1, :3]
        best = None
        for k in pos:
            if len(pos) > 1:
                g = meshes[k]
                inside = ParityGrid(np.asarray(g.vert_properties)[:, :3], np.asarray(g.tri_verts, dtype=np.int64)).contains(pt)[0]
                if not inside:
                    continue
            if best is None or vols[k] < vols[best]:
                best = k
        if best is not None:
            groups[best].append(meshes[c])
    return [groups[k][0] if len(groups[k]) == 1 else _Joined(groups[k]) for k in pos]


def _clip_cells(solid: _Solid, cells: VoronoiCells, which: np.ndarray, seed_inside: np.ndarray) -> tuple[list, dict]:
    """Intersect cells ``which`` with the solid.

    A cell whose box meets no surface triangle and whose seed is inside the
    solid lies wholly inside it: its hull is the fragment, no boolean. Every
    other cell is intersected with the smallest cached octree piece of the
    solid that contains it (:class:`_Chunk`), islands via ``decompose``.

    Returns
    -------
    pieces : list of (cell index, MeshGL64)
    hulls : dict cell index -> Manifold
    stats : dict
        ``free_cells`` (no boolean), ``booleans``, ``boolean_triangles``
        (summed size of the solid pieces the booleans ran on).
    """
    hulls = {}
    pieces = []
    stats = {"free_cells": 0, "booleans": 0, "boolean_triangles": 0}
    lo_all, hi_all = solid.lo, solid.hi
    big = solid.prep.faces.shape[0] > tol.CHUNK_MIN_TRIANGLES
    boxes_lo = np.array([np.maximum(cells.vertices[i].min(axis=0), lo_all) for i in which]).reshape(-1, 3)
    boxes_hi = np.array([np.minimum(cells.vertices[i].max(axis=0), hi_all) for i in which]).reshape(-1, 3)
    if big:  # worth tightening: a smaller box finds a smaller piece of the solid
        boxes_lo, boxes_hi = solid.material_boxes(cells, np.asarray(which), boxes_lo, boxes_hi)
    if big:
        free = solid.surface_free(boxes_lo, boxes_hi)
    else:
        # small meshes: a boolean is cheap, cheaper than an exact "cell misses the surface" test
        free = np.zeros(len(which), bool)
    free &= seed_inside[which]
    root = solid.root
    todo = []
    for k, i in enumerate(which):
        i = int(i)
        h = m3.Manifold.hull_points(cells.vertices[i])
        hulls[i] = h
        if free[k]:
            pieces.append((i, h.to_mesh64()))
            stats["free_cells"] += 1
        elif not (boxes_lo[k] > boxes_hi[k]).any():  # else: cell misses the solid
            todo.append(k)
    # cells in a stable order of their boxes, so which cell triggers a piece is deterministic
    order = sorted(todo, key=lambda k: tuple(boxes_lo[k]))
    nodes = {k: root.find(boxes_lo[k], boxes_hi[k]) for k in order} if big else {}
    at_root = []
    for k in todo:
        i = int(which[k])
        node = nodes[k] if big else root
        if big and node is root:
            at_root.append(i)
            continue
        stats["booleans"] += 1
        stats["boolean_triangles"] += node.ntri
        for part in _islands(node.piece ^ hulls[i]):
            pieces.append((i, part))
    # big solids, cells without a smaller piece: cells that are not Delaunay
    # neighbours (share no face) are composed into one operand, one boolean on
    # the whole solid for several cells (cheaper than one each);
    # each island goes to the member whose seed is nearest to all its vertices,
    # and an island whose vertices disagree (degenerate seeds: same-class cells
    # touching at an edge or a vertex) makes its members be redone one by one
    for cls in _colour_classes(cells, at_root):
        stats["booleans"] += 1
        stats["boolean_triangles"] += root.ntri
        if len(cls) == 1:
            pieces.extend((cls[0], part) for part in _islands(root.piece ^ hulls[cls[0]]))
            continue
        class_seeds = cells.seeds[cls]
        redo: set = set()
        got = []
        for part in _islands(root.piece ^ _compose([hulls[i] for i in cls])):
            part_verts = np.asarray(part.vert_properties)[:, :3]
            dist2 = ((part_verts * part_verts).sum(axis=1)[:, None] - 2.0 * _dots(part_verts, class_seeds)
                     + (class_seeds * class_seeds).sum(axis=1)[None, :])
            owner = np.unique(np.argmin(dist2, axis=1))
            if len(owner) == 1:
                got.append((cls[int(owner[0])], part))
            else:
                redo.update(cls[int(o)] for o in owner)
        pieces.extend((i, g) for i, g in got if i not in redo)
        for i in sorted(redo):
            stats["booleans"] += 1
            stats["boolean_triangles"] += root.ntri
            pieces.extend((i, part) for part in _islands(root.piece ^ hulls[i]))
    return pieces, hulls, stats


def _fracture_cells(solid: _Solid, cells: VoronoiCells, seed_inside: np.ndarray, which: np.ndarray | None = None):
    """Every cell ∩ solid by booleans (:func:`_clip_cells`), as fragments.

    Parameters
    ----------
    seed_inside : (S,) bool
        Which seeds lie inside the solid (only a cell whose seed is inside may be taken whole).
    which : (C,) int64, optional
        Only these cells (default: all).

    Returns
    -------
    fragments : list of Fragment
        Sorted by cell, then by centre of mass.
    cell_of : list of int
        The cell of each fragment.
    hulls : dict cell index -> Manifold
        Every cell's hull (the far part of a localised fracture is cut with them).
    stats : dict
        As :func:`_clip_cells`.
    """
    which = np.arange(len(cells.seeds)) if which is None else np.asarray(which, np.int64)
    pieces, hulls, stats = _clip_cells(solid, cells, which, seed_inside)
    geoms = [_piece_geometry(g, solid, *cells.planes(i)) for i, g in pieces]
    out = [(i, fr) for (i, _), fr in zip(pieces, _finish(geoms, solid)) if fr is not None]
    out.sort(key=lambda t: (t[0],) + _order_key(t[1]))
    return [fr for _, fr in out], [i for i, _ in out], hulls, stats


def _far_fragments(solid: _Solid, hulls: dict) -> list:
    """The far part ``solid - union(cells)`` of a localised fracture: one Fragment per island, in order."""
    union = m3.Manifold.batch_boolean([hulls[i] for i in sorted(hulls)], m3.OpType.Add)
    # the union of face-touching cells can leave zero-volume sliver shells: drop them
    shells = union.decompose()
    if len(shells) > 1:
        vols = [p.volume() for p in shells]
        keep = [p for p, v in zip(shells, vols) if v > tol.MIN_FRAGMENT_VOLUME_RELATIVE * sum(vols)]
        union = _compose(keep) if keep else union
    far = _island_fragments(solid.manifold - union, solid)
    far.sort(key=_order_key)
    return far


def _colour_classes(cells: VoronoiCells, members: list) -> list:
    """Greedy colouring of ``members``: no two Delaunay neighbours share a class."""
    pos = {m: k for k, m in enumerate(members)}
    colour = [-1] * len(members)
    classes: list = []
    for k, i in enumerate(members):
        used = {colour[pos[j]] for j in cells.neighbours(i).tolist() if j in pos}
        c = 0
        while c in used:
            c += 1
        colour[k] = c
        if c == len(classes):
            classes.append([])
        classes[c].append(i)
    return classes


def _order_key(frag: Fragment):
    return tuple(np.round(frag.center_mass, 12))

