"""The support graph: bonded fragments move as one body until damage breaks their bonds.

NVIDIA Blast and Unreal's Chaos keep a fracture's chunks bonded in a graph and
let damage break bonds; each connected group of still-bonded chunks is one
rigid body. They need the fracture prepared in an editor. Here the fracture is
computed at the impact (game/break_plan.py), its bonds come with it
(:func:`fracture.bonds`: fragments that share cut faces, with the shared area),
and this module decides, from the impact, which bonds break and which
fragments stay together. Pure functions of arrays; game/break_jobs.py turns
the result into bodies.

The damage model
    An impact of impulse ``J`` (N s) at point ``p`` gives bond ``b`` (centroid
    ``c_b``) the damage ``J * (1 - |c_b - p| / R)^2`` within the reach ``R``, and none beyond it;
    ``|c_b - p|`` is the distance to the bond's nearest
    point (of its bounding box): a crack starts where the hit is, even on a bond that reaches deep
    inside (the surface method's fan faces run from the surface to the apex). The reach is the
    destructible's ``damage_radius`` ``R0`` for a hit up to its ``damage_impulse`` ``J0``, and
    ``R0 (J / J0)^(1/3)`` for a harder one (:func:`damage_reach`): the hit's damage spread through a
    volume that grows with it, so a hard enough hit shatters the whole object, where a reach fixed at
    ``R0`` left everything beyond it bonded however hard the hit (a 60 m/s shot through the middle of
    the playground's cylinder kept a 43-fragment island standing). A bond can take
    ``bond_strength * area_b`` (N s) in all: damage is subtracted from that
    health and the bond breaks when nothing is left, so repeated hits add up.
    A harder hit breaks bonds farther out: the region broken by
    ``J`` has radius ``R (1 - sqrt(strength area / J))``. A scripted break
    with no radius breaks every bond.

Groups
    The connected components of the surviving bonds
    (``scipy.sparse.csgraph.connected_components``). A group of one is a free
    fragment, as without the graph; a larger one is an island: one body with a
    compound of its members' convex pieces, their summed mass and inertia.

Support (static objects)
    A fragment of a static object is anchored where its bounding box touches
    the ground or another static body's. An island with an anchored member
    stays static; one cut off from every anchor is dynamic and falls. A lone
    fragment is always free: rubble knocked loose, even at the ground.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

#: A fragment's box within this distance (m) of the ground or a static body's box is anchored there.
ANCHOR_GAP_M = 0.01


@dataclass
class Partition:
    """Which fragments of a break move together.

    Attributes
    ----------
    groups : list of (K_g,) int arrays
        Fragment indices per body, nearest the impact first.
    static : list of bool
        Per group: held by an anchor (a static island).
    alive : (B,) bool
        Bonds that survive.
    health : (B,) float
        What each bond can still take (0 where broken).
    """

    groups: list
    static: list
    alive: np.ndarray
    health: np.ndarray

    @property
    def bonds_broken(self) -> int:
        return int((~self.alive).sum())

    @property
    def islands(self) -> int:
        """Groups of more than one fragment."""
        return sum(1 for g in self.groups if len(g) > 1)


def bond_distance(lo: np.ndarray, hi: np.ndarray, point) -> np.ndarray:
    """(B,) distance from ``point`` (3,) to each bond's box ``lo``/``hi`` (B, 3) (0 inside it)."""
    p = np.asarray(point, dtype=np.float64).reshape(1, 3)
    gap = np.maximum(np.maximum(np.asarray(lo, np.float64) - p, p - np.asarray(hi, np.float64)), 0.0)
    return np.linalg.norm(gap, axis=1)


def damage_reach(impulse: float, radius: float, reference: float | None) -> float:
    """How far (m) a hit of ``impulse`` (N s) damages bonds: ``radius`` up to ``reference`` (N s; None: always),
    ``radius * (impulse / reference) ** (1/3)`` beyond it (see the module docstring)."""
    r = float(radius)
    if reference is None or not float(impulse) > float(reference):
        return r
    return r * (float(impulse) / float(reference)) ** (1.0 / 3.0)


def bond_damage(lo: np.ndarray, hi: np.ndarray, impact, impulse: float, radius: float) -> np.ndarray:
    """Damage (N s) per bond from one impact (see the module docstring); ``radius``: the reach
    (:func:`damage_reach`).

    Parameters
    ----------
    lo, hi : (B, 3) float
        The bonds' boxes.
    impact : (3,) float or None
        None: no point known, every bond gets ``impulse``.
    impulse : float
        N s.
    radius : float
        m, > 0.

    Returns
    -------
    (B,) float
    """
    if impact is None:
        return np.full(len(np.asarray(lo).reshape(-1, 3)), float(impulse))
    d = bond_distance(lo, hi, impact)
    w = np.clip(1.0 - d / float(radius), 0.0, 1.0)
    return float(impulse) * w * w


def partition(n: int, pairs: np.ndarray, health: np.ndarray, damage: np.ndarray | None, centers: np.ndarray,
              impact=None, anchored: np.ndarray | None = None) -> Partition:
    """Break the bonds that ``damage`` exhausts and group what stays bonded.

    Parameters
    ----------
    n : int
        Fragments.
    pairs : (B, 2) int
        Bonded fragment pairs.
    health : (B,) float
        What each bond can take before this hit (N s).
    damage : (B,) float or None
        This hit's damage per bond; None breaks every bond.
    centers : (N, 3) float
        Fragment centres (to order groups by distance to ``impact``).
    impact : (3,) float or None
    anchored : (N,) bool or None
        Anchored fragments (a static object); None: nothing is anchored.

    Returns
    -------
    Partition
    """
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    health = np.asarray(health, dtype=np.float64).reshape(-1)
    if damage is None:
        left = np.zeros_like(health)
    else:
        left = health - np.asarray(damage, dtype=np.float64).reshape(-1)
    alive = left > 0.0
    left = np.where(alive, left, 0.0)
    keep = pairs[alive]
    graph = coo_matrix((np.ones(len(keep)), (keep[:, 0], keep[:, 1])), shape=(n, n))
    count, labels = connected_components(graph, directed=False)
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(count + 1))
    groups = [order[bounds[g]:bounds[g + 1]] for g in range(count)]
    c = np.asarray(centers, dtype=np.float64).reshape(n, 3)
    if impact is not None:
        dist = [float(np.min(np.linalg.norm(c[g] - np.asarray(impact, np.float64), axis=1))) for g in groups]
        groups = [groups[k] for k in np.argsort(dist, kind="stable")]
    anch = np.zeros(n, bool) if anchored is None else np.asarray(anchored, bool).reshape(n)
    static = [bool(len(g) > 1 and anch[g].any()) for g in groups]
    return Partition(groups, static, alive, left)


def anchored_boxes(lo: np.ndarray, hi: np.ndarray, static_lo: np.ndarray, static_hi: np.ndarray,
                   ground_y: float | None, gap: float = ANCHOR_GAP_M) -> np.ndarray:
    """Which fragments touch the ground or a static body, by bounding boxes.

    Parameters
    ----------
    lo, hi : (N, 3) float
        Fragment boxes, world.
    static_lo, static_hi : (S, 3) float
        Static bodies' boxes, world (S may be 0).
    ground_y : float or None
        Height of the ground plane; None: no ground.
    gap : float
        Boxes this close count as touching.

    Returns
    -------
    (N,) bool
    """
    lo = np.asarray(lo, np.float64).reshape(-1, 3)
    hi = np.asarray(hi, np.float64).reshape(-1, 3)
    out = np.zeros(len(lo), bool)
    if ground_y is not None:
        out |= lo[:, 1] <= float(ground_y) + gap
    slo = np.asarray(static_lo, np.float64).reshape(-1, 3)
    shi = np.asarray(static_hi, np.float64).reshape(-1, 3)
    if len(slo):
        touch = np.all((lo[:, None, :] <= shi[None, :, :] + gap) & (slo[None, :, :] <= hi[:, None, :] + gap), axis=2)
        out |= touch.any(axis=1)
    return out


def group_mass(volumes: np.ndarray, centers: np.ndarray, inertia: np.ndarray, idx) -> tuple[float, np.ndarray,
                                                                                               np.ndarray]:
    """Volume, centre and unit-density inertia (about that centre) of fragments ``idx`` together.

    Parameters
    ----------
    volumes : (N,) float
    centers : (N, 3) float
    inertia : (N, 3, 3) float
        Each fragment's unit-density inertia about its own centre.
    idx : (K,) int

    Returns
    -------
    volume : float
    center : (3,) float
        Volume-weighted centre.
    inertia : (3, 3) float
        Sum of the members' tensors moved to ``center`` (parallel axes).
    """
    idx = np.asarray(idx, dtype=np.int64)
    v = np.asarray(volumes, np.float64)[idx]
    c = np.asarray(centers, np.float64)[idx]
    vol = float(v.sum())
    com = (v[:, None] * c).sum(0) / vol
    r = c - com
    rr = np.einsum("ki,ki->k", r, r)
    shift = v[:, None, None] * (rr[:, None, None] * np.eye(3)[None] - np.einsum("ki,kj->kij", r, r))
    return vol, com, np.asarray(inertia, np.float64)[idx].sum(0) + shift.sum(0)


def _shift_pieces(piece, r: np.ndarray) -> list:
    """A fragment's collider (one (H, 3) piece or a list of them) moved by ``r``, as a list of pieces."""
    if isinstance(piece, (list, tuple)):
        return [np.asarray(h, np.float64) + r for h in piece]
    return [np.asarray(piece, np.float64) + r]


def merge_members(plan, idx, part: Partition, anchored: np.ndarray | None, static: bool):
    """The island of fragments ``idx`` of ``plan``: its body's geometry and its :class:`game.components.Island`.

    Parameters
    ----------
    plan : game.break_plan.BreakPlan
        Per fragment ``i``: ``vertices[i]`` relative to ``centers[i]`` (parent body frame).
    idx : (K,) int
        The island's members, K >= 2.
    part : Partition
        Surviving bonds and their health (the plan's bond order).
    anchored : (N,) bool or None
    static : bool
        The island is held by an anchor.

    Returns
    -------
    center : (3,) float
        The island's centre of mass, parent body frame.
    volume : float
    inertia : (3, 3) float
        Unit density, about ``center``.
    geometry : dict
        ``vertices`` (V, 3) relative to ``center``, ``faces`` (F, 3), ``interior`` (F,) bool, ``uv`` (V, 2)
        or None, ``hull`` (H, 3), ``pieces`` (list of (H_j, 3)), ``drawn`` (F,) bool or None: the faces
        no other member covers (None: all).
    island : game.components.Island
    """
    from .components import Island

    idx = np.asarray(idx, dtype=np.int64)
    vol, com, inertia = group_mass(plan.volumes, plan.centers, plan.inertia, idx)
    offs = plan.centers[idx] - com                                   # (K, 3) member centres in the island frame
    verts = [np.asarray(plan.vertices[i], np.float64) + offs[k] for k, i in enumerate(idx)]
    counts = np.array([len(v) for v in verts])
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    faces = np.concatenate([np.asarray(plan.faces[i], np.int64) + starts[k] for k, i in enumerate(idx)])
    interior = np.concatenate([np.zeros(len(plan.faces[i]), bool) if plan.interior[i] is None
                               else np.asarray(plan.interior[i], bool) for i in idx])
    uvs = [plan.uv[i] for i in idx]
    uv = np.concatenate(uvs) if all(u is not None for u in uvs) else None
    pieces = [h for k, i in enumerate(idx) for h in _shift_pieces(plan.pieces[i], offs[k])]
    hull = np.concatenate([np.asarray(plan.hulls[i], np.float64) + offs[k] for k, i in enumerate(idx)])
    # the members' surviving bonds, renumbered into the island
    local = np.full(len(plan), -1, dtype=np.int64)
    local[idx] = np.arange(len(idx))
    pairs = np.asarray(plan.bond_pairs, np.int64).reshape(-1, 2)
    inside = part.alive & (local[pairs[:, 0]] >= 0) & (local[pairs[:, 1]] >= 0)
    island = Island(
        vertices=[plan.vertices[i] for i in idx], faces=[plan.faces[i] for i in idx],
        interior=[plan.interior[i] for i in idx], uv=uvs, hulls=[plan.hulls[i] for i in idx],
        pieces=[plan.pieces[i] for i in idx], volumes=np.asarray(plan.volumes)[idx].copy(), centers=offs,
        inertia=np.asarray(plan.inertia)[idx].copy(),
        anchored=np.zeros(len(idx), bool) if anchored is None else np.asarray(anchored, bool)[idx].copy(),
        pairs=local[pairs[inside]], area=np.asarray(plan.bond_area)[inside].copy(),
        centroids=np.asarray(plan.bond_centroid)[inside] - com, lo=np.asarray(plan.bond_lo)[inside] - com,
        hi=np.asarray(plan.bond_hi)[inside] - com, health=part.health[inside].copy(),
        source=(np.arange(len(plan)) if plan.source is None else np.asarray(plan.source))[idx].copy(),
        static=bool(static), seeds=int(plan.seeds),
        partner=None if plan.face_partner is None else [_renumbered(plan.face_partner[i], local) for i in idx])
    # a face another member covers is inside the island: left out of what is drawn
    drawn = None if island.partner is None else np.concatenate([p < 0 for p in island.partner])
    geometry = dict(vertices=np.concatenate(verts), faces=faces, interior=interior, uv=uv, hull=hull, pieces=pieces,
                    drawn=drawn)
    return com, vol, inertia, geometry, island


def _renumbered(partner, local: np.ndarray) -> np.ndarray:
    """(F,) fragment indices (-1: none) as member indices of an island (``local``: -1 for non-members)."""
    p = np.asarray(partner, dtype=np.int64)
    return np.where(p >= 0, local[np.maximum(p, 0)], -1)


def island_plan(island, ghosts: bool):
    """A :class:`game.break_plan.BreakPlan` of an island's members (its body frame): splitting it needs no fracture."""
    from .break_plan import BreakPlan

    return BreakPlan(vertices=list(island.vertices), faces=list(island.faces), interior=list(island.interior),
                     uv=list(island.uv), volumes=np.asarray(island.volumes), centers=np.asarray(island.centers),
                     inertia=np.asarray(island.inertia), hulls=list(island.hulls), pieces=list(island.pieces),
                     ghosts=bool(ghosts), seeds=int(island.seeds), bond_pairs=island.pairs, bond_area=island.area,
                     bond_centroid=island.centroids, bond_lo=island.lo, bond_hi=island.hi, bond_health=island.health,
                     anchored=island.anchored if island.static else None, island=True,
                     source=island.source, face_partner=island.partner)
