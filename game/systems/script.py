"""Script system: run the world's scheduled entries whose time has come.

An entry is ``(time, action)``: ``action`` is a callable ``f(world)`` (spawn a
projectile, ...) or an event object, which is posted to ``world.events`` (a
:class:`game.events.BreakRequest`, ...). Entries run in time order, in the
first frame whose simulated time (``frame.time``, the end of this frame's
steps) reaches them; entries with equal times keep their insertion order.
A failing action is logged once and dropped; the rest still run. The entries
are ``world.resources.script`` (:class:`game.resources.ScriptState`; ``.add(time, action)``).
"""
from __future__ import annotations

import logging

log = logging.getLogger("game.systems.script")


def run(world, frame) -> None:
    sched = world.resources.script.schedule
    if not sched:
        return
    now = frame.time + 1e-9
    sched.sort(key=lambda e: e[0])  # stable: equal times keep insertion order
    n = 0
    while n < len(sched) and sched[n][0] <= now:
        n += 1
    due = sched[:n]
    del sched[:n]
    for t, action in due:
        try:
            if callable(action):
                action(world)
            else:
                world.events.post(action)
        except Exception as exc:
            log.warning("scheduled action at t=%.3f failed: %s: %s", t, type(exc).__name__, exc)
