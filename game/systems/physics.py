"""Physics system: run the frame's fixed steps, read all states in one pass, post contacts.

For ``frame.steps`` steps: step pybullet; collect the contacts that touch a
destructible body (posted as :class:`game.events.Contact`, one per contact
point, with the step's normal impulse). The previous-step pose needed for
render interpolation is read after step ``n-1`` and the current one after
step ``n`` (equivalent to "copy prev, read" after every step, without reading
every body every step). Transforms and velocities are written back to the
components.
"""
from __future__ import annotations

import numpy as np

from ..components import Destructible, RigidBody, Transform, Velocity
from ..events import Contact


def run(world, frame) -> None:
    ph = world.resources["physics"]
    steps = int(frame.steps)
    if steps <= 0:
        return
    rows = [r for r in world.query(RigidBody, Transform, Velocity) if r[1].body_id >= 0 and r[1].mass > 0]
    ids = [r[1].body_id for r in rows]
    be = world.resources.get("body_entity", {})
    watch = {rb.body_id for _, _, rb in world.query(Destructible, RigidBody)}
    prev = None
    base_step = ph.steps
    for s in range(steps):
        ph.step()
        if watch:
            for a, b, pos, normal, imp in ph.contacts(0.0, watch):
                world.events.post(Contact(be.get(a), be.get(b), pos, normal, imp, base_step + s + 1))
        if s == steps - 2 and ids:
            prev = ph.read_states(ids)
    if not ids:
        return
    pos, orn, lin, ang = ph.read_states(ids)
    if prev is None:
        for (eid, rb, tr, vel), p, q, l, a in zip(rows, pos, orn, lin, ang):
            tr.prev_position = tr.position
            tr.prev_orientation = tr.orientation
            tr.position, tr.orientation, vel.linear, vel.angular = p, q, l, a
    else:
        ppos, porn = prev[0], prev[1]
        for (eid, rb, tr, vel), pp, pq, p, q, l, a in zip(rows, ppos, porn, pos, orn, lin, ang):
            tr.prev_position, tr.prev_orientation = pp, pq
            tr.position, tr.orientation, vel.linear, vel.angular = p, q, l, a
