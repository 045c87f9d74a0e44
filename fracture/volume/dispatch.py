"""The volume method's entry points: seeds, cells, and which path cuts them.

:func:`fracture_volume_detailed` prepares (or finds) the solid
(:func:`~fracture.volume.solid.solid_for`), places the seeds
(:mod:`fracture.volume.seeds`), builds the Voronoi cells
(:func:`fracture.voronoi.voronoi_cells`) and cuts them with the first path
that takes them:

1. the convex few-plane path (:mod:`fracture.volume.convex_few`) on a convex
   solid with at most ``CONVEX_MAX_FACES`` faces, where its estimated cost is
   the lower (:meth:`~fracture.volume.solid._Solid.few_plane_cheaper`);
2. the convex many-plane path (:mod:`fracture.volume.convex_many`) on any
   other convex solid;
3. the clipping path (:mod:`fracture.volume.clipped`) on any other closed solid
   without caps where its estimated cost is the lower
   (:meth:`~fracture.volume.solid._Solid.clipping_cheaper`), and where a convex
   path declines; the cells it cannot build exactly go to the boolean path;
4. the boolean path (:mod:`fracture.volume.boolean`) everywhere else.

The convex and clipping paths are skipped for impact-localised fracture
(``radius``: its far part is a boolean difference) and with
``convex_path=False``. One seed (without ``radius``) gives the whole solid,
one fragment per body.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from .. import tolerances as tol
from ..errors import FractureError
from ..fragment import Fragment
from ..voronoi import VoronoiCells, dedupe_seeds, voronoi_cells
from .boolean import _far_fragments, _fracture_cells, _island_fragments, _order_key
from .clipped import _fracture_clipped
from .convex_few import _few_seeds, _fracture_convex
from .convex_many import _fracture_convex_many
from .seeds import _impact_guards, sample_in_solid, snap_impact
from .solid import solid_for

__all__ = ["fracture_volume", "fracture_volume_detailed", "VolumeFracture", "FAR"]

FAR = -1  #: ``VolumeFracture.cell`` value of the far part's fragments

#: ``VolumeFracture.stats`` of the convex paths: no cell taken whole, no boolean
_NO_BOOLEANS = {"free_cells": 0, "booleans": 0, "boolean_triangles": 0}


@dataclass(eq=False)
class VolumeFracture:
    """Everything the volume method computed (for tests, tools and debugging).

    Attributes
    ----------
    fragments : list of Fragment
    cell : (N,) int64
        Seed / cell index of each fragment; ``FAR`` (-1) for far-part pieces.
    seeds : (S, 3) float64
    cells : VoronoiCells or None
        None when one seed (and no radius) made the whole solid one cell.
    impact : (3,) float64 or None
        The impact point actually used (projected onto the surface if it was outside).
    radius : float or None
    stats : dict
        Work counters of the clipping step (``free_cells``: cells taken whole
        without a boolean, ``booleans``, ``boolean_triangles``: the summed
        triangle count of the solid pieces the booleans ran on) and, when a
        convex path cut the cells, ``convex`` or ``convex_many`` (True); when
        the clipping path did, ``clipped`` (True) and ``clipped_redo`` (the
        cells it left to the booleans, counted in ``booleans``).
        Empty for the one-cell results.
    """

    fragments: list
    cell: np.ndarray
    seeds: np.ndarray
    cells: VoronoiCells | None
    impact: np.ndarray | None = None
    radius: float | None = None
    stats: dict = field(default_factory=dict)


def fracture_volume_detailed(
    mesh: trimesh.Trimesh,
    n: int,
    rng: np.random.Generator,
    *,
    points=None,
    impact=None,
    radius: float | None = None,
    convex_path: bool = True,
) -> VolumeFracture:
    """Fracture a closed mesh into 3D Voronoi cells (``method="volume"``), with the bookkeeping.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Closed solid (open meshes are repaired where trimesh can).
    n : int
        Seed count (ignored when ``points`` is given).
    rng : numpy.random.Generator or None
        Seed placement randomness (determinism: same generator state, same result); unused,
        may be None, when ``points`` are given.
    points : (S, 3) float, optional
        Explicit seeds; seeds outside the solid give no fragment.
    impact : (3,) float, optional
        Seeds are concentrated around this point (projected onto the surface,
        with an ImpactSnapWarning, if it lies outside the solid). Taken as
        checked (a finite point; :func:`fracture.fracture_mesh` checks it).
    radius : float, optional
        With ``impact``: only the solid within (about) ``radius`` of the
        impact breaks, into ``n`` cells; the rest stays one fragment per
        connected island (see :mod:`fracture.volume`). Taken as checked (a
        positive finite length).
    convex_path : bool
        False forces the manifold3d booleans even where a convex path or the
        clipping path applies (for tests and comparisons).

    Returns
    -------
    VolumeFracture
        Its ``fragments`` are closed, outward-wound and their volumes sum to
        the input's; ``interior`` marks the cut faces (on Voronoi bisector planes).

    Raises
    ------
    UnrepairableMeshError
        The mesh stays open after repair (:func:`fracture.fracture_mesh`
        then tries the surface method).
    FractureError
        Other unusable input or parameters.
    """
    solid = solid_for(mesh)
    c = None
    if radius is not None:
        radius = float(radius)
    if impact is not None:
        c = snap_impact(solid, np.asarray(impact, dtype=np.float64).reshape(3))

    if points is not None:
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise FractureError(f"the volume method needs (S, 3) seed points, got shape {pts.shape}")
        seeds = dedupe_seeds(pts, solid.prep.diagonal)
    else:
        seeds = sample_in_solid(solid, n, rng, impact=c, radius=radius)
        if len(seeds) == 0:
            seeds = np.zeros((0, 3))

    if len(seeds) <= 1 and radius is None:
        frags = _island_fragments(solid.manifold, solid)
        frags.sort(key=_order_key)
        return VolumeFracture(frags, np.zeros(len(frags), np.int64), seeds, None, c, radius)
    if len(seeds) == 0:  # radius set, but no seed could be placed: nothing breaks
        frags = _island_fragments(solid.manifold, solid)
        return VolumeFracture(frags, np.full(len(frags), FAR, np.int64), seeds, None, c, radius)

    extra = _impact_guards(seeds, c, radius) if radius is not None else None
    # box-bounded cells (smaller hulls) pay off only where booleans are expensive
    big = solid.prep.faces.shape[0] > tol.CHUNK_MIN_TRIANGLES
    cs = solid.convex if radius is None and convex_path else None
    many = radius is None and convex_path and solid.convex_many
    if cs is not None and not solid.few_plane_cheaper(len(seeds)) and solid.convex_local:
        cs, many = None, True  # the cost model prefers clipping the triangles
    # the convex few-seed path needs no triangulation: qhull runs only if something reads it
    lazy = cs is not None and _few_seeds(len(seeds), cs)
    # the clipping path lists the cells' faces (cell_faces), which mirror sites can make
    # degenerate (cospherical seed / mirror quadruples); it does not need small cells
    clipping = (radius is None and convex_path and cs is None and not many and solid.prep.cap is None
                and solid.clipping_cheaper(len(seeds)))
    cells = voronoi_cells(seeds, solid.lo, solid.hi, extra=extra, mirror=big and not clipping, lazy=lazy)
    if cs is not None:
        got = _fracture_convex(solid, cs, cells)
        if got is not None:
            return VolumeFracture(got[0], np.asarray(got[1], np.int64), seeds, cells, c, radius,
                                  {**_NO_BOOLEANS, "convex": True})
    elif many:
        got = _fracture_convex_many(solid, cells)
        if got is not None:
            return VolumeFracture(got[0], np.asarray(got[1], np.int64), seeds, cells, c, radius,
                                  {**_NO_BOOLEANS, "convex_many": True})
    def seed_inside():
        # (explicit points may lie outside; a point test only where booleans run)
        return np.ones(len(seeds), bool) if points is None else solid.grid.contains(seeds)

    if radius is None and convex_path and solid.prep.cap is None and (clipping or cs is not None or many):
        # (after a convex path declined, whatever the cost model says: it was to cut no boolean)
        got = _clipped_then_booleans(solid, cells, seed_inside)
        if got is not None:
            return VolumeFracture(got[0], np.asarray(got[1], np.int64), seeds, cells, c, radius, got[2])
    frags, cell_of, hulls, stats = _fracture_cells(solid, cells, seed_inside())
    if radius is not None:
        far = _far_fragments(solid, hulls)
        frags += far
        cell_of += [FAR] * len(far)
    return VolumeFracture(frags, np.asarray(cell_of, np.int64), seeds, cells, c, radius, stats)


def _clipped_then_booleans(solid, cells: VoronoiCells, seed_inside):
    """The non-convex clipping path (:func:`~fracture.volume.clipped._fracture_clipped`), the cells
    it leaves cut by booleans (:func:`~fracture.volume.boolean._fracture_cells`).

    ``seed_inside`` is called (no arguments; (S,) bool, which seeds lie in the solid) only when
    some cell is left to the booleans.

    Returns (fragments sorted by cell then centre of mass, cell per fragment, stats) or None
    (the clipping declined or the volumes do not sum to the solid's: all cells by booleans).
    """
    got = _fracture_clipped(solid, cells)
    if got is None:
        return None
    frags, cell_of, redo = got
    stats = {"free_cells": 0, "booleans": 0, "boolean_triangles": 0, "clipped": True, "clipped_redo": int(len(redo))}
    if len(redo):
        f2, c2, _, st2 = _fracture_cells(solid, cells, seed_inside(), which=redo)
        frags, cell_of = frags + f2, cell_of + c2
        for key in ("free_cells", "booleans", "boolean_triangles"):
            stats[key] += st2[key]
    vol = solid.prep.volume
    if abs(sum(fr.volume for fr in frags) - vol) > 10 * tol.VOLUME_RELATIVE * vol:
        return None
    # by cell, then centre of mass rounded as _order_key does (one lexsort, stable like sorted)
    if not frags:
        return [], [], stats
    key = np.round(np.array([fr.center_mass for fr in frags]), 12)
    order = np.lexsort((key[:, 2], key[:, 1], key[:, 0], np.asarray(cell_of))).tolist()
    return [frags[k] for k in order], [cell_of[k] for k in order], stats


def fracture_volume(mesh: trimesh.Trimesh, n: int, rng: np.random.Generator, *, stats: dict | None = None,
                    **options) -> list[Fragment]:
    """:func:`fracture_volume_detailed` (same arguments, ``options`` its keywords) ``.fragments``.

    ``stats``, when given, is updated with :attr:`VolumeFracture.stats`.
    """
    res = fracture_volume_detailed(mesh, n, rng, **options)
    if stats is not None:
        stats.update(res.stats)
    return res.fragments
