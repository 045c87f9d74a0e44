"""A break's plan: fracture, validated fragments and their colliders, as arrays only.

:func:`plan_break` is everything a break computes before bodies exist. It is a
pure function of arrays and plain values, so it runs the same in the game's
own thread or in the fracture worker process (game/fracture_worker.py), and a
:class:`BreakPlan` pickles cheaply (no trimesh objects): the worker sends back
only what the main thread needs to create bodies and GPU meshes.
"""
from __future__ import annotations

import logging
import time
import warnings
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import trimesh

import fracture

from .colliders import collider_pieces_batch, colliders_disjoint, obj_chunks
from .impact import hull_extents

log = logging.getLogger("game.break_plan")

#: Fragments below this fraction of the parent volume, or with a flat hull, are dropped as dust.
DUST_RELATIVE = 1e-7
#: Fragments below this fraction of the parent volume get the (SVD) flat-hull test.
_FLAT_CHECK_RELATIVE = 1e-3
#: A fracture whose fragment volumes do not sum to the parent's within this fraction is degenerate.
VOLUME_SUM_TOLERANCE = 0.25


class FragmentGeometry(NamedTuple):
    """The kept fragments of a fracture and their geometry (each list/array row is one fragment)."""

    fragments: list                 # fracture.Fragment
    vertices: list[np.ndarray]      # (V, 3) body frame of the parent
    faces: list[np.ndarray]         # (F, 3)
    volumes: np.ndarray             # (N,)
    centers: np.ndarray             # (N, 3) centres of mass, parent body frame
    inertia: np.ndarray             # (N, 3, 3) unit-density inertia about each centre


def validated_fragments(frags, parent_mesh) -> FragmentGeometry:
    """Validate a fracture result; returns the kept fragments and their geometry or raises ValueError.

    The checks run on all fragments at once (one concatenation, no per-fragment numpy calls
    but the flat-hull SVD, which only tiny fragments get)."""
    if frags is None or len(frags) == 0:
        raise ValueError("the fracture produced no fragments")
    parent_volume = float(abs(parent_mesh.volume))
    arrays = [f.arrays() for f in frags]
    verts = [np.asarray(v, dtype=np.float64) for v, _ in arrays]
    faces = [np.asarray(fc, dtype=np.int64) for _, fc in arrays]
    vols = np.array([float(f.volume) for f in frags])
    coms = np.array([np.asarray(f.center_mass, dtype=np.float64).reshape(3) for f in frags])
    finite = np.isfinite(np.concatenate(verts)).all() and np.isfinite(vols).all() and np.isfinite(coms).all()
    if not finite or min(len(fc) for fc in faces) < 4:
        raise ValueError("a fragment has non-finite geometry or fewer than 4 faces")
    if (vols <= 0).any():
        raise ValueError(f"a fragment has non-positive volume {vols[vols <= 0][0]}")
    keep_mask = vols >= DUST_RELATIVE * parent_volume       # below: dust, too small to simulate
    for i in np.nonzero(keep_mask)[0]:
        h = np.asarray(frags[i].hull_vertices, dtype=np.float64)    # collider points: lazy, dust never pays
        # flat hull (rank < 3): only possible for a tiny volume, so the SVD runs only there
        if len(h) < 4 or (vols[i] < _FLAT_CHECK_RELATIVE * parent_volume
                          and np.linalg.matrix_rank(h - h.mean(0), 1e-9) < 3):
            keep_mask[i] = False
    idx = np.nonzero(keep_mask)[0]
    if len(idx) == 0:
        raise ValueError("every fragment was degenerate")
    keep = [frags[i] for i in idx]
    verts = [verts[i] for i in idx]
    faces = [faces[i] for i in idx]
    vols, coms = vols[idx], coms[idx]
    if parent_volume > 0 and abs(vols.sum() - parent_volume) > VOLUME_SUM_TOLERANCE * parent_volume:
        raise ValueError(f"fragment volumes sum to {vols.sum():.6g}, the object has {parent_volume:.6g}")
    _, _, inertia = fracture.mass_properties_batch(verts, faces, refs=coms)
    return FragmentGeometry(keep, verts, faces, vols, coms, inertia)


@dataclass(frozen=True)
class ColliderOptions:
    """What :func:`plan_break` needs of the destruction settings (plain values: it crosses processes)."""

    pieces: int
    shrink_m: float
    shrink_min_scale: float
    convex_tolerance: float
    ghost_siblings: bool
    bonds: bool = False        # also find the fragments' bonds (the support graph, game/support.py)

    @classmethod
    def from_settings(cls, settings, bonds: bool = False) -> ColliderOptions:
        """From a :class:`game.settings.DestructionSettings`; ``bonds`` for a destructible with ``support = "graph"``."""
        return cls(int(settings.collider_pieces), float(settings.hull_shrink_m),
                   float(settings.hull_shrink_min_scale), float(settings.collider_convex_tolerance),
                   bool(settings.ghost_siblings), bool(bonds))


@dataclass
class BreakPlan:
    """A fracture ready to become bodies; every geometry array in the parent's body frame.

    Attributes
    ----------
    vertices : list of (V_i, 3) float
        Each fragment's vertices relative to its own centre of mass.
    faces : list of (F_i, 3) int
    interior : list of (F_i,) bool or None
    uv : list of (V_i, 2) float or None
    volumes : (N,) float
    centers : (N, 3) float
        Centres of mass in the parent's body frame.
    inertia : (N, 3, 3) float
        Inertia about each centre for density 1.
    hulls : list of (H_i, 3) float
        Collider points relative to each centre.
    pieces : list
        Per fragment an (H, 3) convex piece or a list of them (a compound), relative to its centre.
    ghosts : bool
        Whether siblings may start overlapping (the ghost filter is needed).
    seeds : int
        Seeds the fracture was given.
    fracture_ms, total_ms : float
        Wall time of ``fracture_mesh`` and of the whole plan where it ran.
    warnings : list of (int, str)
        Logging level and message of each repair the library warned about.
    bond_pairs : (B, 2) int or None
        Bonded fragment pairs (:func:`fracture.bonds`); None when bonds were not asked for.
    bond_area : (B,) float or None
        Shared face area per bond (m^2).
    bond_centroid : (B, 3) float or None
        Where each bond is, parent body frame.
    bond_lo, bond_hi : (B, 3) float or None
        Box of each bond's shared faces, parent body frame.
    bond_health : (B,) float or None
        What each bond can still take (N s); None: ``bond_strength * bond_area`` (a fresh fracture).
    anchored : (N,) bool or None
        Anchored fragments, when already known (an island's); None: found at the break.
    island : bool
        The plan splits an island (game/support.py): no fracture ran.
    source : (N,) int or None
        Each fragment's index in the fracture that made it (None: its index here).
    baked : bool
        The fragments are a baked fracture's (no fracture runs at the break).
    face_partner : list of (F_i,) int or None
        With the bonds: per face, the fragment whose faces cover it (-1: none); while the two are one
        island the face is hidden and is not drawn (:func:`fracture.bonds_from_arrays`).
    extents : (N,) float or None
        Each fragment's farthest collider point from its centre (:func:`game.impact.hull_extents`),
        made with the plan: the swap's search for the struck piece reads it.
    collider_obj : list of str or None
        With the bonds: per fragment the Wavefront text of its pieces in the parent's body frame
        (:func:`game.colliders.obj_chunks`), made with the plan (in the worker): an island's collider is
        its members' texts joined.
    """

    vertices: list
    faces: list
    interior: list
    uv: list
    volumes: np.ndarray
    centers: np.ndarray
    inertia: np.ndarray
    hulls: list
    pieces: list
    ghosts: bool
    seeds: int
    fracture_ms: float = 0.0
    total_ms: float = 0.0
    warnings: list = None
    bond_pairs: np.ndarray | None = None
    bond_area: np.ndarray | None = None
    bond_centroid: np.ndarray | None = None
    bond_lo: np.ndarray | None = None
    bond_hi: np.ndarray | None = None
    bond_health: np.ndarray | None = None
    anchored: np.ndarray | None = None
    island: bool = False
    source: np.ndarray | None = None
    baked: bool = False         # the fragments came from a GLB (game/populate.py: baked_plan)
    face_partner: list | None = None
    collider_obj: list | None = None
    extents: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.volumes)


def fracture_quietly(mesh, seeds, method, seed, kw) -> tuple[list, list]:
    """``fracture.fracture_mesh`` with its FractureWarnings returned as ``(level, message)`` pairs.

    In the game they are not the caller's mistakes: an impact point is a contact
    point, which lies on the inset collider or inside the projectile's
    penetration, so a few centimetres outside the mesh is normal (the library
    moves it onto the surface: debug level). Anything else it repairs is a
    warning naming the object, logged by the caller instead of a Python warning
    printed in the middle of the frame's output.
    """
    notes = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", fracture.FractureWarning)
        frags = fracture.fracture_mesh(mesh, seeds, method=method, seed=seed, **kw)
    for w in caught:
        if not issubclass(w.category, fracture.FractureWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
            continue
        level = logging.DEBUG if issubclass(w.category, fracture.ImpactSnapWarning) else logging.WARNING
        notes.append((level, str(w.message)))
    return frags, notes


def plan_break(mesh: trimesh.Trimesh, seeds: int, method: str, seed, impact, radius,
               options: ColliderOptions, interior=None, repaired: bool = False) -> BreakPlan:
    """Fracture ``mesh`` (body frame) and build every fragment's arrays and colliders.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The intact object, centre of mass at the origin.
    seeds : int
    method : str
        One of ``fracture.METHODS``.
    seed : int or numpy.random.Generator
        The fracture's random seed (an int gives the same plan in any process; the worker gets one).
    impact : (3,) float or None
        Impact point in the body frame (volume method).
    radius : float or None
        Volume method: only this region around ``impact`` breaks small.
    options : ColliderOptions
    interior : (F,) bool or None
        The object's interior faces (``Shape.interior``: a fragment's cuts, an open mesh's caps):
        they stay interior in the fragments (``fracture.fracture_mesh(interior=...)``).
    repaired : bool
        The mesh is the library's solid of a file that was not closed as given
        (``Destructible.repaired``): the surface method falls back to the volume method where its
        fans do not tile it (``fracture.fracture_mesh(repaired=True)``).

    Raises
    ------
    fracture.FractureError, ValueError
        The fracture failed or its result is unusable (the object then stays intact).
    """
    t0 = time.perf_counter()
    kw = {"impact": None if impact is None else np.asarray(impact, np.float64), "radius": radius} \
        if method == "volume" else {}
    if interior is not None:
        kw["interior"] = np.asarray(interior, bool)
    if repaired:
        kw["repaired"] = True
    frags, notes = fracture_quietly(mesh, seeds, method, seed, kw)
    plan = plan_from_fragments(frags, mesh, method, seeds, options)
    plan.fracture_ms = (time.perf_counter() - t0) * 1e3 - plan.total_ms
    plan.total_ms = (time.perf_counter() - t0) * 1e3
    plan.warnings = notes
    return plan


def plan_from_fragments(frags, mesh: trimesh.Trimesh, method: str, seeds: int, options: ColliderOptions) -> BreakPlan:
    """The :class:`BreakPlan` of given fragments of ``mesh`` (body frame): validation, colliders, bonds.

    :func:`plan_break` after its fracture; also a baked fracture's plan, made once when its object is
    spawned (game/populate.py), so that its break runs no fracture and no collider work at all.

    Raises
    ------
    ValueError
        The fragments are unusable (see :func:`validated_fragments`).
    """
    t1 = time.perf_counter()
    frags, verts, faces, vols, coms, inertia = validated_fragments(frags, mesh)
    hulls = [np.asarray(f.hull_vertices, dtype=np.float64) - coms[i] for i, f in enumerate(frags)]
    pieces, paths = collider_pieces_batch(frags, verts, faces, vols, coms, hulls, options.pieces,
                                          options.shrink_m, options.shrink_min_scale, options.convex_tolerance,
                                          with_paths=True)
    ghosts = options.ghost_siblings and not colliders_disjoint(frags, method, paths)
    bonds, partner = (fracture.bonds_from_arrays(verts, faces, [f.interior for f in frags], partners=True)
                      if options.bonds else (None, None))
    return BreakPlan(
        vertices=[v - c for v, c in zip(verts, coms)], faces=faces,
        interior=[None if f.interior is None else np.asarray(f.interior, bool) for f in frags],
        uv=[f.uv for f in frags], volumes=vols, centers=coms, inertia=inertia, hulls=hulls, pieces=pieces,
        ghosts=bool(ghosts), seeds=int(seeds), fracture_ms=0.0,
        total_ms=(time.perf_counter() - t1) * 1e3, warnings=[],
        bond_pairs=None if bonds is None else bonds.pairs, bond_area=None if bonds is None else bonds.area,
        bond_centroid=None if bonds is None else bonds.centroid, bond_lo=None if bonds is None else bonds.lo,
        bond_hi=None if bonds is None else bonds.hi, face_partner=partner,
        collider_obj=obj_chunks(pieces, coms) if options.bonds else None, extents=hull_extents(hulls))
