"""Cleanup system: despawn what is no longer needed, then ``world.flush()``.

Rules (``world.resources.settings.cleanup``, :class:`game.settings.CleanupSettings`):

* a fragment whose speed stays below ``rest_speed`` (and angular speed below
  ``rest_angular``) for longer than ``rest_despawn_s`` simulated seconds
  (None: never); not an island of bonded fragments (game/support.py): that is
  what stands of the object (a wall with a hole), not debris;
* any body whose centre fell below ``kill_y`` or is farther than
  ``kill_distance`` from the origin;
* projectiles older than ``projectile_lifetime_s`` (None: never).

``world.flush()`` here is the one point of the frame where entities vanish
(removal callbacks free pybullet bodies and GPU meshes).
"""
from __future__ import annotations

import numpy as np

from ..components import FragmentOf, Island, Projectile, RigidBody, Transform, Velocity


def run(world, frame) -> None:
    st = world.resources.settings.cleanup
    dt = frame.steps * frame.step
    rest_speed = st.rest_speed
    rest_ang = st.rest_angular
    rest_after = st.rest_despawn_s
    if dt > 0:
        islands = world.store(Island)
        for eid, frag, vel in world.query(FragmentOf, Velocity):
            if eid in islands:
                continue
            if np.dot(vel.linear, vel.linear) < rest_speed ** 2 and np.dot(vel.angular, vel.angular) < rest_ang ** 2:
                frag.rest_time += dt
                if rest_after is not None and frag.rest_time > rest_after:
                    world.despawn(eid)
            else:
                frag.rest_time = 0.0
    kill_y = st.kill_y
    kill_d2 = st.kill_distance ** 2
    for eid, tr, _rb in world.query(Transform, RigidBody):
        p = tr.position
        if p[1] < kill_y or float(np.dot(p, p)) > kill_d2:
            world.despawn(eid)
    life = st.projectile_lifetime_s
    if life is not None:
        for eid, pr in world.query(Projectile):
            if frame.time - pr.born_time > life:
                world.despawn(eid)
    world.flush()
