"""Physics system: run the frame's fixed steps, read all states in one pass, post contacts.

For ``frame.steps`` steps: step pybullet; collect the contacts that touch a
destructible body (posted as :class:`game.events.Contact`, one per contact
point, with the step's normal impulse). The previous-step pose needed for
render interpolation is the pose one step before the last, back-stepped
from the velocities read after step ``n`` (one pybullet read per body per frame; none for frozen bodies).
While every dynamic body is frozen (or parked), or asleep in Bullet with nothing changed since the last
step (:attr:`game.physics.Physics.changed`), no step is run: it would change nothing.
Transforms and velocities are written back to the
components.
"""
from __future__ import annotations

import numpy as np

from ..components import Destructible, RigidBody, Transform
from ..events import Contact
from ..rest import unfrozen_rows
from ..quat import quat_mul


def _back_step(pos, orn, lin, ang, dt):
    """The pose one step of ``dt`` earlier, from the velocities (K,3)/(K,4): exact for uniform motion.

    Why not read pybullet again after step n-1: one read of every body costs
    ~4 us per body (no batch query exists), and a read after every step is what
    dominated the physics system at 1000 bodies. At 1/240 s the gravity term
    this ignores is 0.5 g dt^2 = 0.09 mm, far below a pixel.
    """
    ppos = pos - lin * dt
    half = -0.5 * dt * ang                           # rotate back by w dt: q_prev = exp(-w dt / 2) * q
    angle = np.linalg.norm(half, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        axis = np.where(angle > 1e-12, half / np.maximum(angle, 1e-300), 0.0)
    dq = np.concatenate([axis * np.sin(angle), np.cos(angle)], axis=1)
    porn = quat_mul(dq, orn)
    porn /= np.linalg.norm(porn, axis=1, keepdims=True)
    return ppos, porn


def run(world, frame) -> None:
    ph = world.resources.physics
    steps = int(frame.steps)
    if steps <= 0:
        return
    # frozen bodies (game/systems/sleep.py) are static: their pose and zero velocity need no read
    trs = world.store(Transform)
    rows = [(eid, rb, trs[eid], vel) for eid, rb, vel in unfrozen_rows(world) if eid in trs]
    if not rows or (ph.resting and not ph.changed):
        # nothing dynamic but frozen (or parked) bodies, or every other one asleep in Bullet after the last
        # step and nothing changed since (no body added, removed, woken or moved: see Physics.changed): a
        # step would change nothing, so none is run (a settled scene of 100 frozen bodies still cost
        # 0.35 ms of Bullet's steps a frame; a settled support-graph pile, its islands asleep, 0.7-1.5 ms)
        ph.skip(steps)
        return
    be = world.resources.body_entity
    watch = {rb.body_id for _, _, rb in world.query(Destructible, RigidBody)}
    base_step = ph.steps
    for s in range(steps):
        ph.step()
        if watch:
            for a, b, pos, normal, imp in ph.contacts(0.0, watch):
                world.events.post(Contact(be.get(a), be.get(b), pos, normal, imp, base_step + s + 1))
    pos, orn, lin, ang = ph.read_states([r[1].body_id for r in rows])
    ph.resting = not lin.any() and not ang.any()      # Bullet zeroes the velocities of what it put to sleep
    if steps >= 2:
        ppos, porn = _back_step(pos, orn, lin, ang, ph.step_size)
        for (eid, rb, tr, vel), pp, pq, p, q, l, a in zip(rows, ppos, porn, pos, orn, lin, ang):
            tr.prev_position, tr.prev_orientation = pp, pq
            tr.position, tr.orientation, vel.linear, vel.angular = p, q, l, a
    else:
        for (eid, rb, tr, vel), p, q, l, a in zip(rows, pos, orn, lin, ang):
            tr.prev_position, tr.prev_orientation = tr.position, tr.orientation
            tr.position, tr.orientation, vel.linear, vel.angular = p, q, l, a
