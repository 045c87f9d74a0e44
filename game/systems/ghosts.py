"""Ghost filter system: siblings of one break ignore each other until they no longer overlap.

Where a break's colliders may reach outside their fragments (a hull of a
non-convex piece, fragments with their own apex that overlap;
:func:`game.colliders.colliders_disjoint` says when not), breaking gives the
fragments one shared *ghost* collision-filter bit (:meth:`Physics.ghost_filter`,
set before the first step): siblings ignore each other while they still
collide with everything else. A member is *decided* at one instant: its
siblings whose bounding boxes meet its own are tested (the colliders'
closest points), the one it overlapped last time first, until one
interpenetrates it; it stays a ghost then, and gets its normal filter back
when none does. A fragment that still interpenetrates a sibling stays a ghost
until they have moved apart - it is never pushed out.

When: every member of a new group in the frame after the break (most pieces
that never overlapped go at once); after that each member once every
``ghost_check_s``, a share of the group each frame in turn, so the tests are
spread evenly over the frames (deciding the whole group every ``ghost_check_s``
made every third frame of a 100-sliver pile 5-7 ms longer than the others:
~270 collider tests at once). At most ``ghost_pairs_per_frame`` tests a frame;
the turn resumes where the budget ran out. Pairs of frozen siblings are not
tested (neither moves until it thaws), and a member with a frozen sibling in
its box while frozen itself stays a ghost. Everything runs on simulated time
and counts, so runs repeat exactly.

The groups are ``world.resources.ghosts`` (:class:`game.resources.GhostState`).
"""
from __future__ import annotations

import math

import numpy as np

from ..components import RigidBody
from ..physics import boxes_touch


def _decide(ph, k: int, ids: list, frozen: np.ndarray, ov_k: np.ndarray, last_partner: int | None,
            tested: dict, budget: int) -> tuple[bool | None, int | None, int]:
    """Whether member ``k`` still overlaps a sibling: (True / False, or None where the budget ran out
    first or a frozen pair leaves it undecided; the sibling it overlaps; tests left in the budget).
    ``ov_k`` (N,) bool: whose boxes meet k's; ``tested``: this frame's pair results (each pair once a frame)."""
    cand = np.flatnonzero(ov_k)
    cand = cand[cand != k]
    if frozen[k] and frozen[cand].any():
        return None, None, budget              # it may still overlap that frozen sibling: not decided
    if last_partner is not None and last_partner in cand:
        cand = np.concatenate([[last_partner], cand[cand != last_partner]])
    for j in cand.tolist():
        key = (min(k, j), max(k, j))
        hit = tested.get(key)
        if hit is None:
            if budget <= 0:
                return None, None, budget
            budget -= 1
            hit = tested[key] = ph.penetrating(ids[k], ids[j])
        if hit:
            return True, j, budget
    return False, None, budget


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
    frame_s = max(int(getattr(frame, "steps", 1)), 1) * float(ph.step_size)
    for bit in list(groups):
        grp = groups[bit]
        alive = {e for e in grp.members if world.alive(e) and world.has(e, RigidBody)}
        grp.members = alive
        if not alive:
            del groups[bit]
            continue
        ents = sorted(alive)
        ids = [world.get(e, RigidBody).body_id for e in ents]
        if len(ents) == 1:
            ph.restore_filter(ids[0])
            del groups[bit]
            continue
        if budget <= 0:
            continue
        if now + 1e-12 >= grp.next_check:       # a new group (or members added): decide all of them now
            turn = list(range(len(ents)))
            grp.next_check = math.inf
        else:                                   # each member once per interval, a share every frame
            share = min(len(ents), max(1, math.ceil(len(ents) * frame_s / interval - 1e-9)))
            start = grp.offset % len(ents)
            turn = [(start + i) % len(ents) for i in range(share)]
        if len(grp.seen) > len(alive) or len(grp.partner) > len(alive):   # members gone: forget them
            grp.seen = {e: t for e, t in grp.seen.items() if e in alive}
            grp.partner = {e: f for e, f in grp.partner.items() if e in alive}
        # a member a sibling's test found overlapping in this interval is still a ghost: its turn needs no test
        pending = [k for k in turn if now - grp.seen.get(ents[k], -math.inf) >= interval - 1e-9]
        frozen = np.array([ph.is_frozen(b) for b in ids]) if pending else None
        if not pending or frozen.all():         # nothing to test (no box, no pybullet call)
            grp.offset = (grp.offset + len(turn)) % len(ents)
            continue
        lo, hi = ph.aabbs(ids)
        ov = dict(zip(pending, boxes_touch(lo[pending], hi[pending], lo, hi)))   # those members against every sibling
        index = {e: k for k, e in enumerate(ents)}
        tested: dict = {}
        done = 0
        for k in turn:
            e = ents[k]
            if k not in ov:
                done += 1                       # seen overlapping this interval: still a ghost
                continue
            overlaps, partner, budget = _decide(ph, k, ids, frozen, ov[k], index.get(grp.partner.get(e)), tested,
                                                budget)
            if overlaps is None and budget <= 0:
                break                           # the budget ran out: this member's turn comes next frame
            done += 1
            if overlaps is False:
                ph.restore_filter(ids[k])
                alive.discard(e)
                grp.partner.pop(e, None)
                grp.seen.pop(e, None)
            elif overlaps:
                f = ents[partner]
                grp.partner[e], grp.partner[f] = f, e
                grp.seen[e] = grp.seen[f] = now   # one test keeps both ghosts: the partner's turn is spared
        grp.offset = (grp.offset + done) % max(len(ents), 1)
        if not alive:
            del groups[bit]
