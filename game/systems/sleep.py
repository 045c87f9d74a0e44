"""Sleep system: put settled bodies to sleep sooner than Bullet does, and count the awake ones.

Bullet sleeps an island only after every member has stayed below 0.8 m/s for
a hard-coded 2 s, so a pile of fragments that keeps jittering stays awake -
and costs the solver - for seconds. Like Jolt (0.5 s) and PhysX (a 0.4 s wake
counter), a dynamic body whose speed stays below ``sleep_speed`` and
``sleep_angular`` for ``sleep_after_s`` simulated seconds is put to sleep
(:meth:`game.physics.Physics.sleep`; settings :class:`game.settings.SleepSettings`).
Bullet keeps it asleep until something touches it: a projectile wakes the
pile it hits, and removing a body wakes those resting on it
(:meth:`Physics.remove`). Bullet keeps an island asleep only when every member
is, so all calm bodies are put to sleep together, at most every half
``sleep_after_s``: an island with a member still moving wakes again and is
tried at the next round.

Whatever the policy, ``frame.stats.awake_bodies`` counts the dynamic bodies
that moved this frame: a sleeping body's velocity reads exactly zero.
"""
from __future__ import annotations

import numpy as np

from ..components import RigidBody, Velocity


def run(world, frame) -> None:
    res = world.resources
    st = res.settings.sleep
    state = res.sleep
    now = frame.time
    rows = [(eid, rb, vel) for eid, rb, vel in world.query(RigidBody, Velocity) if rb.mass > 0 and rb.body_id >= 0]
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
    calm = moving & (speed2 < st.sleep_speed ** 2) & (spin2 < st.sleep_angular ** 2)
    since = state.calm_since
    for (eid, _, _), is_calm in zip(rows, calm.tolist()):
        if is_calm:
            since.setdefault(eid, now)
        else:
            since.pop(eid, None)                 # moving fast, or asleep already
    # One try for every calm body at once, at most every half sleep_after_s: Bullet keeps an island
    # asleep only when all its members are, so bodies put to sleep one by one wake each other.
    if now - state.last_try < 0.5 * st.sleep_after_s:
        return
    ready = [rb.body_id for (eid, rb, _), is_calm in zip(rows, calm.tolist())
             if is_calm and now - since[eid] >= st.sleep_after_s]
    if ready:
        res.physics.sleep(ready)
        state.last_try = now
    # forget entities that are gone
    if len(since) > 2 * len(rows):
        alive = {eid for eid, _, _ in rows}
        for eid in [e for e in since if e not in alive]:
            del since[eid]
