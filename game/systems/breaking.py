"""Breaking system: carry out the frame's breaks - fracture, validated fragments, spawn.

Runs right after break detection (game/systems/break_detection.py), which
leaves this frame's breaks in ``world.resources.breaking.pending``. Two modes
(setting ``break_mode``):

``budgeted`` (default)
    Each break is a job of game/break_jobs.py: plan (in the fracture worker
    where one runs), fragments parked a slice per frame within
    ``break_budget_ms``, then one swap; projectiles' paths are looked ahead so
    that a shot object is usually parked before the shot arrives.
``immediate`` (the thesis)
    :func:`break_entity` below, every fragment a body in this frame.

Breaking (:func:`break_entity`, thesis 5.4)
    1. fracture: ``fracture.fracture_mesh`` on the body-frame mesh (method,
       seeds within the fracture budget (game/fracture_cost.py), a seed drawn
       from ``world.resources.rng``; impact point in the body frame and radius
       for the volume method);
    2. validated fragments (:func:`game.break_plan.validated_fragments`): finite geometry,
       positive volumes that add up to the object's, dust dropped;
    3. spawn: the intact body is removed and one entity per fragment is spawned
       (:func:`game.scene.spawn_bodies`) at the parent's transform: fragment COM
       in world = ``p + R c``; velocity ``v + w x (R c)``, angular ``w`` (linear
       momentum is conserved); mass = density x fragment volume, inertia of the
       fragment mesh; colliders from game/colliders.py, starting as ghosts
       (game/systems/ghosts.py) where they may overlap. Fragments get
       :class:`FragmentOf` and, when ``rebreak`` is set, the child generation
       ``depth + 1 < max_depth`` and the volume >= ``min_volume``, a
       :class:`Destructible` of depth ``depth + 1``.

    ``game.bench.table1.release_max_speed`` measures how still the fragments stay at release.

Support graph (``Destructible.support = "graph"``, game/support.py)
    The fracture also yields its bonds; the hit's damage breaks some, and
    each group of fragments still bonded becomes one island body instead of
    one body per fragment (:func:`game.break_jobs.decide_units`, the same in
    both modes). An island hit again splits along its remaining bonds with no
    new fracture.

Failure
    Any exception from the fracture, an empty or degenerate result leaves the
    object intact (it also loses nothing), logs one warning and the frame goes on.

Records
    Each break appends a :class:`game.stats.BreakRecord` (fracture, spawn and
    GPU upload ms) to ``world.resources.breaks`` and ``frame.stats.breaks``.
"""
from __future__ import annotations

import dataclasses
import logging
import time

import numpy as np

from .. import break_jobs
from ..break_plan import ColliderOptions, plan_break
from ..components import Destructible, Island, Name, RigidBody, Shape, Transform, Velocity
from ..events import Contact
from ..physics import Physics
from ..scene import shape_mesh, spawn_bodies
from ..stats import BreakRecord
from ..support import island_plan
from .break_detection import impulse_between

log = logging.getLogger("game.systems.breaking")


def run(world, frame) -> None:
    res = world.resources
    state = res.breaking
    pending, state.pending = state.pending, []
    if res.settings.destruction.break_mode == "immediate":
        for p in pending:
            break_entity(world, p.entity, impact=p.impact, reason=p.reason, frame=frame, impulse=p.impulse,
                         radius=p.radius, hit_by=p.hit_by)
        return
    t0 = time.perf_counter()
    index = frame.index if frame is not None else 0
    if res.settings.destruction.anticipate:
        break_jobs.anticipate(world, index)
    for p in pending:
        break_jobs.trigger(world, p.entity, p.impact, p.impact_time, p.reason, index, p.hit_by, p.impulse, p.radius)
    if state.jobs:
        break_jobs.collect_hits(world, world.events.read(Contact))
    if state.jobs:
        break_jobs.advance(world, frame, index)
    if frame is not None and getattr(frame, "stats", None) is not None:
        frame.stats.break_ms += (time.perf_counter() - t0) * 1000.0


def break_entity(world, eid: int, impact=None, reason: str = "script", frame=None, impulse: float = 0.0,
                 radius: float | None = None, hit_by: int | None = None) -> list[int] | None:
    """Fracture entity ``eid`` now; returns the new bodies' entities, or None if it did not break.

    ``impact`` is a world-space point (used by the volume method). The entity
    needs Transform, Velocity, Shape and RigidBody; without a Destructible the
    defaults of :class:`Destructible` are used. With the support graph
    (``support = "graph"``, game/support.py) a ``"contact"`` break's
    ``impulse`` damages the bonds around ``impact``; any other break breaks
    every bond, or with ``radius`` those within it of ``impact``. An island
    (:class:`game.components.Island`) splits without a fracture; None if
    nothing split off. ``hit_by``: the projectile whose contact broke it; its
    impulse of this frame goes to the pieces at the contact (game/impact.py), as in
    the budgeted mode.
    """
    if not world.alive(eid):
        return None
    tr = world.get(eid, Transform)
    vel = world.get(eid, Velocity)
    shape = world.get(eid, Shape)
    rb = world.get(eid, RigidBody)
    if tr is None or shape is None or rb is None:
        return None
    d = world.get(eid, Destructible) or Destructible(density=rb.density)
    name_c = world.get(eid, Name)
    name = name_c.value if name_c and name_c.value else f"entity {eid}"
    res = world.resources
    settings = res.settings.destruction
    now = res.clock.time if res.clock is not None else 0.0

    # -- plan: fracture, validated fragments, colliders ----------------------------------
    t0 = time.perf_counter()
    island = world.get(eid, Island)
    graph = island is not None or d.support == "graph"
    impact_body = break_jobs.body_frame_point(tr, impact)
    if island is not None:
        plan = island_plan(island, bool(settings.ghost_siblings))
    elif d.baked_plan is not None:
        plan = dataclasses.replace(d.baked_plan)              # baked: no fracture (game/populate.py)
    else:
        mesh = shape_mesh(shape)
        seeds = break_jobs.budget_seeds(world, eid, name, mesh, d.seeds, d.method,
                                        interior=break_jobs.cost_mask(d, shape))
        if seeds is None:
            return None
        try:
            plan = plan_break(mesh, seeds, d.method, res.rng, impact_body if d.method == "volume" else None, d.radius,
                              ColliderOptions.from_settings(settings, bonds=graph), interior=shape.interior,
                              repaired=d.repaired)
        except Exception as exc:
            log.warning("fracture of %s failed (%s: %s); it stays intact", name, type(exc).__name__, exc)
            return None
        for level, msg in plan.warnings or ():
            log.log(level, "fracture of %s: %s", name, msg)
    part = anchored = None
    units, statics = [np.array([i]) for i in range(len(plan))], [False] * len(plan)
    job = break_jobs.BreakJob(eid, name, plan.seeds, d.method, 0, None if impact is None else np.asarray(impact, float),
                              impact_body, now, 0, 0, True, reason, graph=graph, impulse=float(impulse),
                              script_radius=radius, hit_by=hit_by)
    job.plan, job.damage_point = plan, impact_body
    if hit_by is not None:             # this frame's impulse from the projectile (the local transfer, game/impact.py)
        job.hit_impulse = impulse_between(world.events.read(Contact), eid, hit_by)
    if graph:
        if not break_jobs.decide_units(world, job):
            return None
        units, statics, part, anchored = job.units, job.unit_static, job.partition, job.anchored
    t1 = time.perf_counter()

    # -- spawn --------------------------------------------------------------------------
    state = res.breaking
    state.break_count += 1
    bodies = break_jobs.bodies_of_units(world, eid, name, plan, units, statics, part, anchored, state.break_count)
    w0 = vel.angular if vel is not None else np.zeros(3)
    break_jobs.local_impact(world, job, bodies, units, np.zeros(3) if vel is None else np.asarray(vel.linear, np.float64))
    bit = res.ghosts.bit_for(eid)
    break_jobs.remove_intact(world, eid)
    group, mask = Physics.ghost_filter(bit) if plan.ghosts else (None, None)
    timings: dict = {}
    out = spawn_bodies(world, bodies, orientation=tr.orientation, angular_velocity=w0, friction=rb.friction,
                       restitution=rb.restitution, kind="fragment", color=shape.color, group=group, mask=mask,
                       timings=timings)
    if plan.ghosts:
        res.ghosts.add(bit, set(out), now)
    t2 = time.perf_counter()
    n = len(out)

    upload = timings["upload_s"] if res.renderer is not None else 0.0
    rec = BreakRecord(time=now, object=name, fragments=len(plan), fracture_ms=(t1 - t0) * 1000.0,
                      spawn_ms=((t2 - t1) - upload) * 1000.0, upload_ms=upload * 1000.0,
                      entity=eid, method=d.method, seeds=d.seeds, bodies_created=n,
                      islands=0 if part is None else part.islands,
                      bonds_broken=0 if part is None else part.bonds_broken, island=plan.island, baked=plan.baked)
    res.breaks.append(rec)
    if frame is None:
        frame = res.frame
    if frame is not None and getattr(frame, "stats", None) is not None:
        frame.stats.breaks.append(rec)
    return out
