"""Wake system: thaw the frozen bodies that a moving body is about to touch, before the frame's steps.

A frozen body (game/systems/sleep.py, :meth:`game.physics.Physics.freeze`) is
static until thawed, and Bullet never thaws it. So before the physics system
steps, every dynamic body that is not at rest (game/rest.py: a projectile, a
falling piece, a rocking one) has its box grown by how far it can move this
frame: speed x the frame's steps, plus spin x its half-diagonal, plus
:data:`game.physics.WAKE_MARGIN`. A fast one (speed plus spin x half-diagonal
at least ``wake_speed``) thaws every frozen body that box reaches: awake, at
rest, with its mass back, so the contact to come is solved against its real
mass. A slow one (a piece rocking or creeping at the edge of a pile) thaws
only the frozen bodies above it, which may rest on it; it meets those beside
and below it as it would a heavy body at rest. (Thawing every neighbour of
every slow piece kept a settled pile cycling between frozen and thawed.) One
frame thaws one layer: a body a thawed one then pushes is thawed the next
frame. The cost is one box read per moving body, and nothing while no body is
frozen.
"""
from __future__ import annotations

import numpy as np

from ..physics import WAKE_MARGIN
from ..rest import limits, unfrozen_rows


def run(world, frame) -> None:
    res = world.resources
    ph = res.physics
    if ph is None or frame.steps <= 0 or not ph.frozen_count:
        return
    rows = [(eid, rb.body_id, vel) for eid, rb, vel in unfrozen_rows(world)]
    if not rows:
        return
    lin = np.array([v.linear for _, _, v in rows], dtype=np.float64)
    ang = np.array([v.angular for _, _, v in rows], dtype=np.float64)
    speed, spin = np.linalg.norm(lin, axis=1), np.linalg.norm(ang, axis=1)
    v_lim, w_lim = limits(world, [eid for eid, _, _ in rows], frame.time)
    movers = np.flatnonzero((speed >= v_lim) | (spin >= w_lim))
    if not len(movers):
        return
    lo, hi = ph.aabbs([rows[i][1] for i in movers])
    dt = frame.steps * ph.step_size
    edge_speed = speed[movers] + spin[movers] * 0.5 * np.linalg.norm(hi - lo, axis=1)
    reach = edge_speed * dt + WAKE_MARGIN
    fast = edge_speed >= res.settings.sleep.wake_speed
    thaw = ph.frozen_touching(lo - reach[:, None], hi + reach[:, None], above=fast)
    if thaw:
        ph.thaw(thaw)
