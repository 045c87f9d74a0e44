"""Break detection system: which entities break this frame, from contacts and break requests.

Runs at the loop's event delivery point, so it reads every :class:`Contact`
and :class:`BreakRequest` posted earlier this frame (script, physics). What it
decides goes to ``world.resources.breaking.pending``, carried out by the
breaking system (game/systems/breaking.py) right after it, in the same frame.

Breaking rule
    For each destructible entity and each physics step, the normal impulses of
    that step's contact points on it are summed; when the sum, less the
    body's own weight support ``m |g| dt`` on its contacts with the ground or a
    static body (so an object landing or resting there does not break itself;
    setting ``subtract_weight``), exceeds
    ``Destructible.threshold`` (N s) the entity breaks. A BreakRequest breaks
    it unconditionally. Each entity breaks at most once per frame. Contacts
    while an entity's :class:`BreakGrace` lasts (``break_grace_s`` after its
    spawn: settling, fragments just released) do not count.
"""
from __future__ import annotations

from collections import defaultdict

import numpy as np

from ..components import BreakGrace, Destructible, RigidBody
from ..events import BreakRequest, Contact
from ..resources import PendingBreak


def run(world, frame) -> None:
    todo: dict[int, tuple] = {}
    for req in world.events.read(BreakRequest):
        if world.alive(req.entity) and req.entity not in todo:
            todo[req.entity] = (None if req.impact is None else np.asarray(req.impact, dtype=np.float64),
                                float(req.impulse), req.reason, None, None, req.radius)
    contacts = world.events.read(Contact)
    clock = world.resources.clock
    now = clock.time if clock is not None else frame.time
    if contacts:
        step = world.resources.physics.step_size
        for e, (excess, point, at_step) in impact_excess(world, contacts, now).items():
            if excess > world.store(Destructible)[e].threshold and e not in todo and world.alive(e):
                todo[e] = (point, excess, "contact", at_step * step, _projectile_of(world, contacts, e))
    # insertion order: requests first, then contacts by entity id
    world.resources.breaking.pending.extend(PendingBreak(e, *todo[e]) for e in todo)


def _projectile_of(world, contacts, entity: int) -> int | None:
    """The projectile among the bodies touching ``entity`` in ``contacts`` (the largest impulse), or None."""
    from ..components import Projectile

    best, best_imp = None, 0.0
    for c in contacts:
        other = c.entity_b if c.entity_a == entity else c.entity_a if c.entity_b == entity else None
        if other is not None and c.impulse > best_imp and world.get(other, Projectile) is not None:
            best, best_imp = other, c.impulse
    return best


def impulse_between(contacts, entity: int, other: int) -> np.ndarray:
    """(3,) the impulse ``entity`` received from ``other`` over ``contacts`` (normals point from B to A)."""
    total = np.zeros(3)
    for c in contacts:
        if c.entity_a == entity and c.entity_b == other:
            total += c.impulse * np.asarray(c.normal, dtype=np.float64)
        elif c.entity_b == entity and c.entity_a == other:
            total -= c.impulse * np.asarray(c.normal, dtype=np.float64)
    return total


def _supports(world, other: int) -> bool:
    """Whether ``other`` (an entity, or -1: a body of no entity, the ground) can carry a body's weight:
    the ground, or a static body."""
    if other == -1:
        return True
    rb = world.get(other, RigidBody)
    return rb is not None and rb.mass <= 0


def impact_excess(world, contacts, now: float) -> dict[int, tuple[float, np.ndarray]]:
    """Per destructible entity: the largest per-step *impact* impulse this frame, where it acted and the
    physics step (``Physics.steps`` count) it acted in: ``{entity: (impulse, point, step)}``.

    A resting load is not an impact: for every contact pair (entity, other body)
    a baseline follows the pair's recent impulse (a peak that decays by
    ``contact_baseline_decay`` per step), and only the part of a step's impulse
    above the pair's baseline counts. A new contact (a projectile, a landing)
    counts in full; a stack resting on a cube, or the ground under it, does not,
    however heavy. The body's own weight support ``m |g| dt`` is subtracted as
    well from a new contact with the ground or a static body (setting
    ``subtract_weight``; not from a projectile's, so how heavy an object is
    and how long the physics step is do not decide whether a shot breaks it), so the first touch of the ground after
    a spawn settles instead of breaking.
    """
    dstore = world.store(Destructible)
    graces = world.store(BreakGrace)
    settings = world.resources.settings.destruction
    # Why a decaying peak and not the previous step alone: pybullet's resting
    # impulses alternate between neighbouring steps; the peak rides over that.
    decay = float(settings.contact_baseline_decay)
    base = world.resources.detection.baseline
    per_pair: dict = defaultdict(float)          # (step, e, other) -> impulse
    where: dict = defaultdict(lambda: np.zeros(3))
    for c in contacts:
        for e, other in ((c.entity_a, c.entity_b), (c.entity_b, c.entity_a)):
            if e is not None and e in dstore:
                key = (c.step, e, -1 if other is None else other)
                per_pair[key] += c.impulse
                where[key] = where[key] + c.impulse * c.position
    ph = world.resources.physics
    g = float(np.linalg.norm(ph.gravity))
    subtract = settings.subtract_weight
    best: dict[int, tuple[float, np.ndarray, int]] = {}
    steps = sorted({k[0] for k in per_pair})
    for step in steps:
        rows = [(k, v) for k, v in per_pair.items() if k[0] == step]
        excess: dict = defaultdict(float)
        point: dict = defaultdict(lambda: np.zeros(3))
        weight: dict = defaultdict(float)
        seen = set()
        for (s_, e, other), imp in rows:
            pair = (e, other)
            seen.add(pair)
            previous = base.get(pair, 0.0)
            gain = imp - previous
            if subtract and gain > 0 and _supports(world, other):
                rb = world.get(e, RigidBody)
                gain -= 0.0 if rb is None else rb.mass * g * ph.step_size
            if gain > 0:
                excess[e] += gain
                point[e] = point[e] + where[(s_, e, other)]
                weight[e] += imp
            base[pair] = max(imp, previous * decay)
        for pair in [p for p in base if p not in seen]:
            base[pair] *= decay
            if base[pair] < 1e-6:
                del base[pair]
        for e, x in excess.items():
            grace = graces.get(e)
            if grace is not None and grace.until > now:
                continue
            if x > 0 and (e not in best or x > best[e][0]):
                best[e] = (x, point[e] / weight[e], step)
    for pair in [p for p in base if not world.alive(p[0])]:
        del base[pair]
    return best
