"""Ghost filter system: siblings of one break ignore each other until they no longer overlap.

Where a break's colliders may reach outside their fragments (a hull of a
non-convex piece, fragments with their own apex that overlap;
:func:`game.colliders.colliders_disjoint` says when not), breaking gives the
fragments one shared *ghost* collision-filter bit (:meth:`Physics.ghost_filter`,
set before the first step): siblings ignore each other while they still
collide with everything else. Here, every ``ghost_check_s`` the siblings are
re-tested (bounding boxes first, then the colliders, at most
``ghost_pairs_per_frame`` pair tests per frame) and a fragment that overlaps no
sibling gets its normal filter back. A fragment that still interpenetrates a
sibling stays a ghost until they have moved apart - it is never pushed out.
Pairs of frozen siblings are not re-tested (neither moves until it thaws).

The groups are ``world.resources.ghosts`` (:class:`game.resources.GhostState`).
"""
from __future__ import annotations

import numpy as np

from ..components import RigidBody


def run(world, frame) -> None:
    groups = world.resources.ghosts.groups
    if not groups:
        return
    clock = world.resources.clock
    now = clock.time if clock is not None else frame.time
    settings = world.resources.settings.destruction
    interval = float(settings.ghost_check_s)
    budget = int(settings.ghost_pairs_per_frame)
    ph = world.resources.physics
    for bit in list(groups):
        grp = groups[bit]
        alive = {e for e in grp.members if world.alive(e) and world.has(e, RigidBody)}
        grp.members = alive
        if not alive:
            del groups[bit]
            continue
        if now + 1e-12 < grp.next_check or budget <= 0:
            continue
        grp.next_check = now + interval
        ents = sorted(alive)
        ids = [world.get(e, RigidBody).body_id for e in ents]
        if len(ents) == 1:
            ph.restore_filter(ids[0])
            del groups[bit]
            continue
        # Two frozen siblings are static and never paired by the broadphase (game/physics.py), so
        # whether they still overlap changes nothing until one thaws: a settled pile's overlapping
        # pairs are not re-tested every ghost_check_s (in play, 80 collider tests a frame, 3-4 ms)
        frozen = np.array([ph.is_frozen(b) for b in ids])
        if frozen.all():
            continue
        ov = ph.box_overlaps(ids)
        both = frozen[:, None] & frozen[None, :]
        np.fill_diagonal(both, False)
        untested = (ov & both).any(axis=1)      # ... and such a member is not freed: it may still overlap
        ov &= ~both
        iu, ju = np.nonzero(np.triu(ov, 1))
        m = len(iu)
        overlapping = np.zeros(len(ents), bool)
        checked = np.zeros(len(ents), np.int64)
        need = ov.sum(axis=1) - 1   # candidate pairs per member
        if m:
            start = grp.offset % m
            order = np.roll(np.arange(m), -start)[:budget]
            grp.offset = start + len(order)
            budget -= len(order)
            for k in order:
                i, j = iu[k], ju[k]
                checked[i] += 1
                checked[j] += 1
                if overlapping[i] and overlapping[j]:
                    continue
                if ph.penetrating(ids[i], ids[j]):
                    overlapping[i] = overlapping[j] = True
        free = (~overlapping) & (checked >= need) & ~untested
        for k in np.nonzero(free)[0]:
            ph.restore_filter(ids[k])
            alive.discard(ents[k])
        if not alive:
            del groups[bit]
