"""Sleep system: freeze settled bodies, each on its own, and count the awake ones.

Bullet sleeps an island only after every member has stayed below 0.8 m/s for
a hard-coded 2 s, and an island is every body whose box overlaps another's:
one fragment still rocking at the edge of a pile keeps the whole pile awake
(and in the solver) for seconds. Forcing Bullet's sleep on the calm ones does
not help: the island wakes them again at the next step. So, like Jolt (0.5 s)
and PhysX (a 0.4 s wake counter) but per body, a dynamic body at rest (speed
below the limit of game/rest.py, and spin below its limit or too slow to move
any point of the body faster than the speed limit) for ``sleep_after_s`` simulated
seconds is *frozen* (:meth:`game.physics.Physics.freeze`: static
where it lies, in no island, read no more by the physics system) and its
velocity set to zero. game/systems/wake.py thaws what a moving body is about
to touch; removing a body thaws what rested on it (:meth:`Physics.remove`).
What can break (a destructible body: an intact object, an island of the
support graph) and the bodies touching a dynamic one are not frozen (see
:func:`_not_by_destructibles`): once all of them have been at rest that long
they are put to Bullet's sleep together, which Bullet undoes for the whole
island when an awake body touches it. Settings:
:class:`game.settings.SleepSettings`; ``sleep = false`` leaves Bullet's own
behaviour alone.

Whatever the policy, ``frame.stats.awake_bodies`` counts the dynamic bodies
that moved this frame: a frozen or sleeping body's velocity reads exactly zero.
"""
from __future__ import annotations

import numpy as np

from ..components import Destructible, RigidBody, Shape, Transform
from ..rest import limits, unfrozen_rows


def run(world, frame) -> None:
    res = world.resources
    st = res.settings.sleep
    state = res.sleep
    now = frame.time
    rows = unfrozen_rows(world) if res.physics is not None else []
    if not rows:
        if frame.stats is not None:
            frame.stats.awake_bodies = 0
        state.reset()
        return
    lin = np.array([v.linear for _, _, v in rows], dtype=np.float64)
    ang = np.array([v.angular for _, _, v in rows], dtype=np.float64)
    speed2, spin2 = (lin * lin).sum(axis=1), (ang * ang).sum(axis=1)
    moving = (speed2 > 0.0) | (spin2 > 0.0)
    if frame.stats is not None:
        frame.stats.awake_bodies = int(moving.sum())
    if not st.sleep or frame.steps <= 0:
        return
    v_lim, w_lim = limits(world, [eid for eid, _, _ in rows], now)
    # At rest: slower than the speed limit, and turning slower than the spin limit or so slowly that no
    # point of it moves faster than the speed limit (a 1 cm sliver of the surface method, a few grams,
    # spun at 10 rad/s on the ground for seconds, and what lay on it was thawed again and again)
    r = _radii(world, state, [eid for eid, _, _ in rows])
    calm = moving & (speed2 < v_lim ** 2) & ((spin2 < w_lim ** 2) | (spin2 * r * r < v_lim ** 2))
    since = state.calm_since
    ready = []
    for (eid, rb, vel), is_calm in zip(rows, calm.tolist()):
        if not is_calm:
            since.pop(eid, None)                 # moving too fast, or not at all (Bullet's sleep)
        elif now - since.setdefault(eid, now) >= st.sleep_after_s:
            ready.append((eid, rb, vel))
    ready, kept = _not_by_destructibles(world, ready)
    # What is left to Bullet (destructibles and their neighbours) is put to Bullet's sleep, all calm ones at
    # once and at most every half sleep_after_s: Bullet keeps an island asleep only when all of it is, and
    # with the pile around them frozen that island is small
    if kept and now - state.last_try >= 0.5 * st.sleep_after_s:
        res.physics.sleep([rb.body_id for _, rb, _ in kept])
        state.last_try = now
    if ready:
        res.physics.freeze([rb.body_id for _, rb, _ in ready])
        for eid, _, vel in ready:
            since.pop(eid, None)
            vel.linear, vel.angular = np.zeros(3), np.zeros(3)
            tr = world.get(eid, Transform)
            if tr is not None:                   # drawn where it stopped, no interpolation
                tr.prev_position, tr.prev_orientation = tr.position, tr.orientation
    # forget entities that are gone
    if len(since) > 2 * len(rows):
        alive = {eid for eid, _, _ in rows}
        for eid in [e for e in since if e not in alive]:
            del since[eid]
    if len(state.radius) > 2 * len(rows) + 64:
        alive = {eid for eid, _, _ in rows}
        state.radius = {e: r for e, r in state.radius.items() if e in alive}


def _radii(world, state, eids) -> np.ndarray:
    """(K,) each entity's farthest vertex from its centre of mass (its Shape's body frame), kept per
    entity (entity ids are never reused); inf where it has no Shape (the spin limit alone applies)."""
    cache = state.radius
    missing = [e for e in eids if e not in cache]
    if missing:
        shapes = world.store(Shape)
        for e in missing:
            sh = shapes.get(e)
            v = None if sh is None else np.asarray(sh.vertices, dtype=np.float64)
            cache[e] = float(np.sqrt((v * v).sum(axis=1).max())) if v is not None and len(v) else float("inf")
    return np.array([cache[e] for e in eids], dtype=np.float64)


def _not_by_destructibles(world, ready: list) -> tuple[list, list]:
    """``ready`` split into those to freeze and those kept from it: destructible bodies and the bodies in
    contact with a dynamic destructible (:meth:`game.physics.Physics.touching`).

    Why: a destructible body breaks on contact impulses above their resting level, and a frozen
    neighbour is a static support that changes them. Freezing them split the 744 kg island of a
    support-graph cylinder three times while its pile lay at rest (2.0, 2.7, 4.5 s after the hit). So
    what can break, and what touches it, is left to Bullet's sleep. Contacts, not bounding boxes: the
    box of a standing remnant (1 m x 2 m) held some 50 pieces of the pile around its foot that do not
    touch it out of freezing, and one of them still rocking kept them all awake (Bullet sleeps an
    island only as a whole): in play, 61 bodies left to Bullet 2.5 s after the cylinder's break."""
    if not ready:
        return ready, []
    kept = [r for r in ready if world.has(r[0], Destructible)]
    ready = [r for r in ready if not world.has(r[0], Destructible)]
    dyn = [rb.body_id for _, _, rb in world.query(Destructible, RigidBody) if rb.mass > 0 and rb.body_id >= 0]
    if not ready or not dyn:
        return ready, kept
    near = world.resources.physics.touching(dyn, [rb.body_id for _, rb, _ in ready])
    return ([r for r in ready if r[1].body_id not in near],
            kept + [r for r in ready if r[1].body_id in near])
