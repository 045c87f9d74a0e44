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
from ..rest import unfrozen_rows


def run(world, frame) -> None:
    st = world.resources.settings.cleanup
    dt = frame.steps * frame.step
    rest_speed = st.rest_speed
    rest_ang = st.rest_angular
    rest_after = st.rest_despawn_s
    if dt > 0:
        islands = world.store(Island)
        rows = [(eid, frag, vel) for eid, frag, vel in world.query(FragmentOf, Velocity) if eid not in islands]
        if rows:
            lin = np.array([v.linear for _, _, v in rows], dtype=np.float64)
            ang = np.array([v.angular for _, _, v in rows], dtype=np.float64)
            still = ((lin * lin).sum(axis=1) < rest_speed ** 2) & ((ang * ang).sum(axis=1) < rest_ang ** 2)
            for (eid, frag, _), s in zip(rows, still.tolist()):
                if s:
                    frag.rest_time += dt
                    if rest_after is not None and frag.rest_time > rest_after:
                        world.despawn(eid)
                else:
                    frag.rest_time = 0.0
    kill_y = st.kill_y
    kill_d2 = st.kill_distance ** 2
    if world.resources.physics is not None:  # frozen and static bodies do not move: only the others can fall
        trs = world.store(Transform)
        rows = [(eid, trs[eid]) for eid, _rb, _v in unfrozen_rows(world) if eid in trs]
    else:
        rows = [(eid, tr) for eid, tr, _rb in world.query(Transform, RigidBody)]
    if rows:
        pos = np.array([tr.position for _, tr in rows], dtype=np.float64)
        gone = (pos[:, 1] < kill_y) | ((pos * pos).sum(axis=1) > kill_d2)
        for k in np.flatnonzero(gone).tolist():
            world.despawn(rows[k][0])
    life = st.projectile_lifetime_s
    if life is not None:
        for eid, pr in world.query(Projectile):
            if frame.time - pr.born_time > life:
                world.despawn(eid)
    world.flush()
