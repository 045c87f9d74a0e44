"""When a dynamic body counts as at rest: the limits shared by the sleep and wake systems.

A body is at rest while its speed stays below ``v_lim`` and its spin below
``w_lim`` (:class:`game.settings.SleepSettings`). For a fragment the limits
grow with its age, from ``sleep_speed``/``sleep_angular`` at ``settle_start_s``
after its break to ``settle_speed``/``settle_angular`` at ``settle_end_s``:
debris that is still tipping or rocking two seconds after the break is
stopped rather than left to keep its pile in the solver. Other bodies (intact
objects, projectiles, islands of the support graph that are no fragments) keep
the strict limits.
"""
from __future__ import annotations

import numpy as np

from .components import FragmentOf, RigidBody, Velocity


def limits(world, eids, now: float) -> tuple[np.ndarray, np.ndarray]:
    """``(v_lim, w_lim)``, (K,) each: the at-rest speed (m/s) and spin (rad/s) limits of entities ``eids``."""
    st = world.resources.settings.sleep
    frag = world.store(FragmentOf)
    age = np.array([now - frag[e].born_time if e in frag else -np.inf for e in eids], dtype=np.float64)
    span = max(st.settle_end_s - st.settle_start_s, 1e-9)
    k = np.clip((age - st.settle_start_s) / span, 0.0, 1.0)
    return (st.sleep_speed + k * (st.settle_speed - st.sleep_speed),
            st.sleep_angular + k * (st.settle_angular - st.sleep_angular))


def unfrozen_rows(world) -> list[tuple]:
    """``(entity, RigidBody, Velocity)`` of the dynamic bodies that are not frozen, by body id.

    The physics, wake, sleep and cleanup systems look at these only: a frozen body is static, at rest by
    construction, and a pile of a thousand of them is then not walked every frame."""
    ph = world.resources.physics
    be = world.resources.body_entity
    rbs, vels = world.store(RigidBody), world.store(Velocity)
    rows = []
    for b in ph.unfrozen_ids():
        eid = be.get(b)
        rb, vel = rbs.get(eid), vels.get(eid)
        if rb is not None and vel is not None and rb.mass > 0 and rb.body_id == b:
            rows.append((eid, rb, vel))
    return rows
