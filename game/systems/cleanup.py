"""Cleanup system: despawn what is no longer needed, then ``world.flush()``.

Rules (``world.resources["settings"]``):

* a fragment whose speed stays below ``rest_speed`` (and angular speed below
  ``rest_angular``) for longer than ``rest_despawn_s`` simulated seconds
  (None: never);
* any body whose centre fell below ``kill_y`` or is farther than
  ``kill_distance`` from the origin;
* projectiles older than ``projectile_lifetime_s`` (None: never).

``world.flush()`` here is the one point of the frame where entities vanish
(removal callbacks free pybullet bodies and GPU meshes).
"""
from __future__ import annotations

import numpy as np

from ..components import FragmentOf, Projectile, RigidBody, Transform, Velocity


def run(world, frame) -> None:
    st = world.resources.get("settings", {})
    dt = frame.steps * frame.step
    rest_speed = st.get("rest_speed", 0.05)
    rest_ang = st.get("rest_angular", 0.5)
    rest_after = st.get("rest_despawn_s", 10.0)
    if dt > 0:
        for eid, frag, vel in world.query(FragmentOf, Velocity):
            if np.dot(vel.linear, vel.linear) < rest_speed ** 2 and np.dot(vel.angular, vel.angular) < rest_ang ** 2:
                frag.rest_time += dt
                if rest_after is not None and frag.rest_time > rest_after:
                    world.despawn(eid)
            else:
                frag.rest_time = 0.0
    kill_y = st.get("kill_y", -10.0)
    kill_d2 = st.get("kill_distance", 500.0) ** 2
    for eid, tr, _rb in world.query(Transform, RigidBody):
        p = tr.position
        if p[1] < kill_y or float(np.dot(p, p)) > kill_d2:
            world.despawn(eid)
    life = st.get("projectile_lifetime_s", 20.0)
    if life is not None:
        for eid, pr in world.query(Projectile):
            if frame.time - pr.born_time > life:
                world.despawn(eid)
    world.flush()
