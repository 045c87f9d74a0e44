"""Budgeted breaking: a break's main-thread work spread over frames, then one swap.

A :class:`BreakJob` goes through three stages (``world.resources.breaking.jobs``):

1. **plan**: :func:`game.break_plan.plan_break` - in the fracture worker
   process where one runs, else on the main thread; either way it is taken
   at a frame fixed when the job starts - ``worker_frames`` later, or with the
   worker later still where the cost model expects a long fracture - waiting
   for the worker only if it is not done by then, so a scenario gives the same result every
   run (with the worker or without it; the two differ, since a fracture on
   the main thread spends that frame's budget and one in the worker does not).
   With ``worker_late = "defer"`` (play, the Table 1 benchmark) no frame
   waits and no frame is fixed: a plan is taken in the first frame it is done
   in, before its frame or after it, so a slow worker delays the break instead
   of stalling a frame and a fast one does not delay it;
2. **park**: the new bodies and their hidden GPU meshes are made a slice per
   frame, nearest the impact first (:func:`game.scene.park_bodies`); parked
   bodies collide with nothing and sleep, so the scene does not change. A unit
   too big for a frame's budget (a support-graph island of ~90 members: ~17 ms
   of work at load 3) is parked a step per frame (:class:`StagedUnit`): its
   merged record, its collision shape (from its members' collider texts,
   written with the plan in the worker), then its body and mesh, as long as
   the fragments still move within ``LATENCY_FRAMES`` of the hit. The
   bodies are the job's *units*: one per fragment with ``support = "none"``;
   with the support graph (game/support.py) the hit's damage decides them
   (:func:`decide_units`): each group of still-bonded fragments is one island
   body, a lone fragment a free one. An anticipated job parks the units its
   projectile's predicted impulse and hit point give; at the hit
   :func:`confirm_units` decides them again and only the units that changed
   are parked anew. An island hit again is a job with no fracture: its plan
   is its members (:func:`game.support.island_plan`);
3. **swap**: once every fragment is parked and the break has happened, the
   intact object is removed and every fragment enters the simulation at its
   place in the object's *current* pose, with the object's velocity at that
   point (:func:`game.scene.unpark_bodies`), in one step: the object is never
   half broken, no fragment overlaps it while both exist, nothing pops in late.

The frame's budget (``break_budget_ms``) is shared by every job, in the order
they started; it is spent in *estimated* ms (:mod:`game.fracture_cost`), so
which work falls in which frame does not depend on the machine's speed. Each
frame does at least one unit of work, so every break completes.

Anticipation (``anticipate``): a projectile's path is known before it hits.
Each new projectile's ballistic path is ray-tested ``anticipate_s`` ahead;
if it meets a destructible object it can break, a job starts at once,
untriggered, with the ray's hit as impact point. When the contact then breaks
the object, its fragments are usually parked already and the swap happens in
the frame of the impact. A job whose break does not come by its deadline is
discarded with its parked bodies.
"""
from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass, field

import numpy as np

from .break_plan import BreakPlan, ColliderOptions, plan_break
from .components import (Destructible, FragmentOf, Island, Name, Projectile, RenderMesh, RigidBody, Shape, Transform,
                         Velocity)
from .fracture_cost import estimate_bonds_ms, estimate_fracture_ms, estimate_park_ms, estimate_swap_ms, seeds_within_budget
from .impact import crater_transfer, struck_fragment
from .physics import Physics
from .quat import quat_to_matrix
from .scene import (NewBody, ParkedBodies, discard_parked, extend_parked, park_bodies, shape_mesh, sim_time,
                    unpark_bodies)
from .stats import BreakRecord
from .support import (Partition, anchored_boxes, bond_damage, bond_distance, damage_reach, island_plan, merge_members,
                      partition)

log = logging.getLogger("game.break_jobs")

#: An anticipated break that has not happened this long after the projectile's predicted arrival is dropped.
ANTICIPATION_SLACK_S = 0.5
#: Ray segments along a projectile's predicted (ballistic) path.
PATH_SEGMENTS = 6
#: A worker fracture is taken no sooner than its estimated cost (game/fracture_cost.py) times this, in
#: frames of a 60 Hz game: the worker shares the cores with the game (and llvmpipe's threads), so its
#: wall time runs over the estimate; taking it later costs latency, taking it too early a stalled frame.
WORKER_SLOWDOWN = 2.5
NOMINAL_FRAME_MS = 1000.0 / 60.0
#: An anticipated hit whose impulse is within this fraction of the predicted one ...
PREDICTION_IMPULSE_TOLERANCE = 0.25
#: ... and whose contact is within this of the predicted hit point (m) keeps the parked bodies as predicted.
PREDICTION_POINT_TOLERANCE_M = 0.15
#: A big unit's steps (:func:`_park_staged`) are spread one per frame only while that still has the
#: fragments moving within this many frames of the hit (the latency target); else they run back to back.
LATENCY_FRAMES = 2


@dataclass
class StagedUnit:
    """A big unit being parked a step per frame (plain data): the members and static flag it is for, then
    what each step made: its NewBody, its collider's Wavefront file, its pybullet collision shape."""

    key: tuple                      # (frozenset of fragment indices, static)
    body: NewBody | None = None
    path: str | None = None
    shape: int | None = None


@dataclass
class BreakJob:
    """One break on its way (plain data; :mod:`game.break_jobs` advances it)."""

    entity: int
    name: str
    seeds: int
    method: str
    seed: int                              # the fracture's seed, drawn from the world's rng when it started
    impact_world: np.ndarray | None        # (3,) where it is (or will be) hit
    impact_body: np.ndarray | None         # (3,) the same in the object's body frame when the job started
    started_time: float
    started_frame: int
    due_frame: int                         # when the plan is taken (a fixed frame: repeatable runs)
    triggered: bool                        # the break has happened (anticipated jobs wait for it)
    reason: str = "contact"
    requested_time: float | None = None
    impact_time: float | None = None
    deadline: float | None = None          # anticipated: drop the job if not triggered by then
    future: object = None                  # worker Future of the plan
    plan: BreakPlan | None = None
    order: np.ndarray | None = None        # fragment indices, nearest the impact first
    parked: ParkedBodies | None = None
    stage_ms: dict = field(default_factory=dict)
    stage_frames: dict = field(default_factory=dict)
    worker_ms: float = 0.0
    late_since: float | None = None        # wall clock (perf_counter) when a deferred worker plan was first due
    hit_by: int | None = None              # the projectile that broke it (its impulse goes local at the swap)
    hit_impulse: np.ndarray = field(default_factory=lambda: np.zeros(3))   # what the object got from it so far
    graph: bool = False                    # support graph (game/support.py): bodies are decided at the trigger
    impulse: float = 0.0                   # the triggering impulse (N s): the bonds' damage
    script_radius: float | None = None     # a scripted break: bonds this close to its point break (None: all)
    units: list | None = None              # fragment index arrays, one per body, in parking order
    unit_static: list | None = None        # per unit: a static island
    partition: Partition | None = None
    anchored: np.ndarray | None = None     # (N,) bool, static objects
    damage_point: np.ndarray | None = None  # (3,) body frame: where the triggering hit was
    predicted_impulse: float = 0.0         # anticipation: the projectile's momentum on arrival (N s)
    speculative: bool = False              # units decided from the prediction, confirmed at the hit
    staged: StagedUnit | None = None       # the next unit, too big for one frame, part made
    predicted_time: float | None = None    # anticipation: when the projectile should arrive (sim s)

    @property
    def fully_parked(self) -> bool:
        return self.units is not None and self.parked is not None and len(self.parked.ids) == len(self.units)


def _note(job: BreakJob, stage: str, frame_index: int, ms: float) -> None:
    job.stage_ms[stage] = job.stage_ms.get(stage, 0.0) + ms
    span = job.stage_frames.setdefault(stage, [frame_index, frame_index])
    span[1] = frame_index


def _job_for(state, entity: int) -> BreakJob | None:
    for job in state.jobs:
        if job.entity == entity:
            return job
    return None


def start_job(world, entity: int, impact_world, frame_index: int, *, triggered: bool, reason: str,
              deadline: float | None = None) -> BreakJob | None:
    """A new job for ``entity`` (None if it cannot break: no shape or body, or over the fracture budget).

    The fracture is sent to the worker right away where one runs."""
    res = world.resources
    tr, shape, rb = world.get(entity, Transform), world.get(entity, Shape), world.get(entity, RigidBody)
    if tr is None or shape is None or rb is None:
        return None
    d = world.get(entity, Destructible) or Destructible(density=rb.density)
    name_c = world.get(entity, Name)
    name = name_c.value if name_c and name_c.value else f"entity {entity}"
    t0 = time.perf_counter()
    island = world.get(entity, Island)
    graph = island is not None or d.support == "graph"
    if island is not None:
        seeds, mesh = island.seeds, None
    elif d.baked_plan is not None:
        seeds, mesh = d.baked_plan.seeds, None
    else:
        mesh = shape_mesh(shape)
        # in the worker a fracture costs the frame nothing, only latency (the due frame below accounts for
        # it): the budget still trims seeds there, but never refuses the break
        seeds = budget_seeds(world, entity, name, mesh, d.seeds, d.method, refuse=res.worker is None,
                             interior=cost_mask(d, shape))
        if seeds is None:
            return None
    impact_world = None if impact_world is None else np.asarray(impact_world, dtype=np.float64)
    impact_body = None
    if impact_world is not None:
        impact_body = body_frame_point(tr, impact_world)
    now = sim_time(world)
    due = frame_index + int(res.settings.destruction.worker_frames)
    if island is not None or d.baked_plan is not None:
        due = frame_index                                  # nothing to fracture: the plan is the island's or baked
    elif res.worker is not None:
        est = (estimate_fracture_ms(len(mesh.faces), seeds, d.method, mesh, cost_mask(d, shape))
               + (estimate_bonds_ms(seeds) if graph else 0.0))
        due = max(due, frame_index + int(np.ceil(WORKER_SLOWDOWN * est / NOMINAL_FRAME_MS)))
    job = BreakJob(entity, name, int(seeds), d.method, int(res.rng.integers(0, 2**63 - 1)), impact_world,
                   impact_body, now, frame_index, due, triggered, reason, requested_time=now if triggered else None,
                   deadline=deadline, graph=graph)
    if island is not None:
        job.plan = island_plan(island, bool(res.settings.destruction.ghost_siblings))
    elif d.baked_plan is not None:
        job.plan = dataclasses.replace(d.baked_plan)      # a copy: the job may set its fields
        _finish_plan(job)
    elif res.worker is not None:
        job.future = res.worker.submit(shape.vertices, shape.faces, job.seeds, job.method, job.seed,
                                       job.impact_body if job.method == "volume" else None, d.radius,
                                       ColliderOptions.from_settings(res.settings.destruction, bonds=graph),
                                       interior=shape.interior, repaired=d.repaired)
        _note(job, "submit", frame_index, (time.perf_counter() - t0) * 1e3)
    res.breaking.jobs.append(job)
    return job


def trigger(world, entity: int, impact_world, impact_time: float | None, reason: str, frame_index: int,
            hit_by: int | None = None, impulse: float = 0.0, radius: float | None = None) -> None:
    """The break of ``entity`` happens now: its job (anticipated, or a new one) may swap once parked.

    ``hit_by``: the projectile whose contact broke it; from now to the swap, the impulses it gives the
    object are summed (:func:`collect_hits`) and handed to the fragments near the contact instead.
    ``impulse`` (N s) damages the support graph's bonds around ``impact_world``; a break that is not a
    contact breaks every bond, or with ``radius`` those that near ``impact_world`` (the object's centre
    if None)."""
    state = world.resources.breaking
    job = _job_for(state, entity)
    now = sim_time(world)
    if job is None:
        job = start_job(world, entity, impact_world, frame_index, triggered=True, reason=reason)
        if job is None:
            return
    elif not job.triggered:
        job.triggered, job.reason, job.deadline = True, reason, None
    if job.units is None or job.speculative:   # the bodies are not decided yet (or only predicted): this hit decides them
        job.impulse = max(job.impulse, float(impulse))
        job.script_radius = radius if reason != "contact" else None
        job.reason = reason
        if impact_world is not None:
            job.damage_point = body_frame_point(world.get(entity, Transform), impact_world)
    if job.requested_time is None:
        job.requested_time = now
    if job.impact_time is None:
        job.impact_time = impact_time
    if job.hit_by is None and hit_by is not None:
        job.hit_by = hit_by
        if impact_world is not None:
            job.impact_world = np.asarray(impact_world, dtype=np.float64)   # the contact, not the ray's guess


def collect_hits(world, contacts) -> None:
    """Add this frame's impulses from each triggered job's projectile to the job (see :func:`trigger`)."""
    from .systems.break_detection import impulse_between

    for job in world.resources.breaking.jobs:
        if job.triggered and job.hit_by is not None:
            job.hit_impulse = job.hit_impulse + impulse_between(contacts, job.entity, job.hit_by)


def anticipate(world, frame_index: int) -> None:
    """Start the break of whatever each new projectile's path meets (see the module docstring)."""
    res = world.resources
    settings = res.settings.destruction
    state = res.breaking
    ph: Physics = res.physics
    horizon = float(settings.anticipate_s)
    g = np.asarray(ph.gravity, dtype=np.float64)
    be = res.body_entity
    rows = list(world.query(Projectile, RigidBody, Transform, Velocity))
    if len(state.looked_at) > 2 * len(rows) + 64:              # forget projectiles that are gone
        state.looked_at &= {row[0] for row in rows}
    for eid, proj, rb, tr, vel in rows:
        if eid in state.looked_at:
            continue
        state.looked_at.add(eid)
        p0, v0 = np.asarray(tr.position, np.float64), np.asarray(vel.linear, np.float64)
        ts = np.linspace(0.0, horizon, PATH_SEGMENTS + 1)
        path = p0 + ts[:, None] * v0 + 0.5 * ts[:, None] ** 2 * g
        for k in range(PATH_SEGMENTS):
            hit = ph.ray_test(path[k], path[k + 1])
            if hit is None or hit[0] == rb.body_id:
                continue
            target = be.get(hit[0])
            d = None if target is None else world.get(target, Destructible)
            if d is not None and _job_for(state, target) is None \
                    and proj.mass * float(np.linalg.norm(v0 + ts[k] * g)) > d.threshold:
                job = start_job(world, target, hit[1], frame_index, triggered=False, reason="contact",
                                deadline=sim_time(world) + ts[k + 1] + ANTICIPATION_SLACK_S)
                if job is not None:
                    job.predicted_impulse = proj.mass * float(np.linalg.norm(v0 + ts[k] * g))
                    seg = float(np.linalg.norm(path[k + 1] - path[k]))
                    frac = float(np.linalg.norm(hit[1] - path[k])) / seg if seg > 0 else 0.0
                    job.predicted_time = sim_time(world) + ts[k] + frac * (ts[k + 1] - ts[k])
            break


def cost_mask(d: Destructible | None, shape: Shape):
    """The interior mask the cost model counts for a break of ``shape``: an object's own (an open file's
    caps; its mixed-plane test was cached at spawn, game/populate.py), None for a fragment (its test
    would run in the frame of the break, and its cuts never share a plane with its outside)."""
    return shape.interior if d is not None and d.depth == 0 else None


def budget_seeds(world, eid: int, name: str, mesh, seeds: int, method: str, refuse: bool = True,
                 interior=None) -> int | None:
    """The seed count to fracture with under the ``fracture_budget_ms`` setting (``interior``: the
    mask the fracture gets, :func:`cost_mask`).

    Within budget: ``seeds``. Over it: the largest seed count the cost model
    fits in the budget (one warning). If even one seed does not fit: None, the
    object stays intact (one warning per object; later attempts are refused
    silently) - or, with ``refuse`` False (a fracture in the worker, which
    costs the frame nothing), ``seeds``: fewer would not make it fit.
    """
    budget = world.resources.settings.destruction.fracture_budget_ms
    tris = len(mesh.faces)
    fit = seeds_within_budget(tris, seeds, method, budget, mesh, interior)
    if fit == seeds:
        return seeds
    est = estimate_fracture_ms(tris, seeds, method, mesh, interior)
    if fit < 1 and not refuse:
        return seeds
    if fit < 1:
        warned = world.resources.breaking.budget_warned
        if eid not in warned:
            warned.add(eid)
            log.warning("fracture of %s refused: %d triangles x %d seeds (%s) is estimated at %.1f ms, over the "
                        "%.1f ms fracture budget even with one seed; it stays intact", name, tris, seeds, method, est,
                        budget)
        return None
    log.warning("fracture of %s reduced from %d to %d seeds: %d triangles x %d seeds (%s) is estimated at %.1f ms, "
                "over the %.1f ms fracture budget", name, seeds, fit, tris, seeds, method, est, budget)
    return fit


def _order(plan: BreakPlan, impact_body) -> np.ndarray:
    if impact_body is None:
        return np.arange(len(plan))
    return np.argsort(np.linalg.norm(plan.centers - impact_body, axis=1), kind="stable")


def _take_plan(world, job: BreakJob, frame_index: int) -> bool:
    """Get the job's plan (from the worker when due, else computed here); False if the job failed."""
    res = world.resources
    t0 = time.perf_counter()
    try:
        if job.future is not None:
            ds = res.settings.destruction
            # deferred: taken only once done, or given up after worker_timeout_s of waiting frames
            plan = job.future.result(timeout=0.0 if ds.worker_late == "defer" else float(ds.worker_timeout_s))
            _note(job, "wait", frame_index, (time.perf_counter() - t0) * 1e3)
            job.worker_ms = plan.total_ms
        else:
            shape, d = world.get(job.entity, Shape), world.get(job.entity, Destructible)
            plan = plan_break(shape_mesh(shape), job.seeds, job.method, job.seed,
                              job.impact_body if job.method == "volume" else None,
                              None if d is None else d.radius,
                              ColliderOptions.from_settings(res.settings.destruction, bonds=job.graph),
                              interior=shape.interior, repaired=d is not None and d.repaired)
            _note(job, "fracture", frame_index, (time.perf_counter() - t0) * 1e3)
    except Exception as exc:     # the worker's exception, a timeout (TimeoutError), a broken worker
        if job.triggered:
            log.warning("fracture of %s failed (%s: %s); it stays intact", job.name, type(exc).__name__,
                        exc or "no result in time")
        return False
    for level, msg in plan.warnings or ():
        log.log(level, "fracture of %s: %s", job.name, msg)
    job.plan = plan
    _finish_plan(job)
    return True


def _finish_plan(job: BreakJob) -> None:
    """The plan is in: the parking order, and without the support graph the units (one per fragment)."""
    job.order = _order(job.plan, job.impact_body)
    if not job.graph:                  # every fragment its own body: decided now, parked before the hit
        job.units = [np.array([i]) for i in job.order]
        job.unit_static = [False] * len(job.units)


def fragment_anchors(world, entity: int, plan: BreakPlan) -> np.ndarray:
    """(N,) bool: the plan's fragments that touch the ground or another static body, at the object's pose."""
    tr = world.get(entity, Transform)
    R = quat_to_matrix(tr.orientation)
    counts = np.array([len(v) for v in plan.vertices])
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    local = np.concatenate(plan.vertices) + np.repeat(plan.centers, counts, axis=0)
    w = local @ R.T + tr.position       # every fragment's vertices at once; one box per fragment by reduceat
    lo, hi = np.minimum.reduceat(w, starts, axis=0), np.maximum.reduceat(w, starts, axis=0)
    ph: Physics = world.resources.physics
    others = [rb.body_id for e, rb in world.query(RigidBody) if e != entity and rb.mass <= 0 and rb.body_id >= 0]
    slo, shi = ph.aabbs(others) if others else (np.zeros((0, 3)), np.zeros((0, 3)))
    return anchored_boxes(lo, hi, slo, shi, 0.0 if ph.ground else None)


def decide_units(world, job: BreakJob, speculative: bool = False) -> bool:
    """Support graph: the hit's damage breaks bonds, what stays bonded is one body (game/support.py).

    Sets ``job.units``; False when nothing splits off (an island's bonds only lost health).
    ``speculative``: before the hit, from the projectile's predicted impulse and the ray's hit point
    (anticipation), so the bodies can be parked ahead; :func:`confirm_units` redoes it at the hit."""
    plan = job.plan
    d = world.get(job.entity, Destructible) or Destructible()
    rb = world.get(job.entity, RigidBody)
    pairs = np.zeros((0, 2), np.int64) if plan.bond_pairs is None else plan.bond_pairs
    area = np.zeros(0) if plan.bond_area is None else plan.bond_area
    health = plan.bond_health if plan.bond_health is not None else float(d.bond_strength) * area
    if speculative:
        point, impulse, reason = job.impact_body, job.predicted_impulse, "contact"
    else:
        point = job.damage_point if job.damage_point is not None else job.impact_body
        impulse, reason = job.impulse, job.reason
    if not len(pairs):
        damage = None
    elif reason == "contact":
        damage = bond_damage(plan.bond_lo, plan.bond_hi, point, impulse,
                             damage_reach(impulse, d.damage_radius, d.damage_impulse))
    elif job.script_radius is not None:
        at = np.zeros(3) if point is None else point
        damage = np.where(bond_distance(plan.bond_lo, plan.bond_hi, at) <= job.script_radius, np.inf, 0.0)
    else:
        damage = None                                      # a scripted break: every bond
    anchored = job.anchored if job.anchored is not None else plan.anchored
    if anchored is None and rb is not None and rb.mass <= 0:
        anchored = fragment_anchors(world, job.entity, plan)
    part = partition(len(plan), pairs, health, damage, plan.centers, point, anchored)
    if len(part.groups) == 1 and (plan.island or speculative):
        if not speculative:
            island = world.get(job.entity, Island)
            if island is not None:
                island.health = part.health               # damaged, not broken: the next hit adds to it
        return False
    job.partition, job.anchored = part, anchored
    job.units, job.unit_static = part.groups, part.static
    job.speculative = speculative
    return True


def confirm_units(world, job: BreakJob) -> bool:
    """The hit came: keep the predicted units where the hit is the predicted one, else decide them again
    from it and keep the parked bodies whose unit did not change.

    "The predicted one": an impulse within :data:`PREDICTION_IMPULSE_TOLERANCE` of the prediction and a
    contact within :data:`PREDICTION_POINT_TOLERANCE_M` of the ray's hit. The damage model is no finer than
    that, and deciding again moves a few fragments at the edge of the damage from one unit to another,
    which rebuilds the biggest island (measured: on every one of six anticipated hits on the 100-seed
    cylinder and wall), in the frame of the impact.

    Returns False when nothing splits off after all (the job is then dropped by the caller)."""
    pred, point = job.predicted_impulse, job.damage_point
    if pred > 0 and abs(job.impulse - pred) <= PREDICTION_IMPULSE_TOLERANCE * pred and point is not None \
            and job.impact_body is not None \
            and float(np.linalg.norm(point - job.impact_body)) <= PREDICTION_POINT_TOLERANCE_M:
        job.speculative = False
        return True
    old_units, old_static, parked = job.units, job.unit_static, job.parked
    discard_staged(world, job)                     # its record holds the predicted island's bonds
    job.units = job.unit_static = job.partition = None
    job.speculative = False
    if not decide_units(world, job):
        return False
    if parked is None:
        return True
    new_key = {(frozenset(int(i) for i in u), s): k for k, (u, s) in enumerate(zip(job.units, job.unit_static))}
    keep, drop = [], []
    for k in range(len(parked.ids)):
        key = (frozenset(int(i) for i in old_units[k]), old_static[k])
        (keep if key in new_key else drop).append((k, new_key.get(key)))
    if drop:
        discard_parked(world, ParkedBodies([parked.bodies[k] for k, _ in drop], [parked.ids[k] for k, _ in drop],
                                           None if parked.handles is None else [parked.handles[k] for k, _ in drop],
                                           parked.friction, parked.restitution, parked.kind, parked.color))
    # the kept bodies first, in the new order's terms; the rest of the new units are parked after them
    kept_new = [nk for _, nk in keep]
    taken = set(kept_new)
    rest = [k for k in range(len(job.units)) if k not in taken]
    order = kept_new + rest
    units, statics = job.units, job.unit_static
    job.units, job.unit_static = [units[k] for k in order], [statics[k] for k in order]
    parked.bodies = [parked.bodies[k] for k, _ in keep]
    parked.ids = [parked.ids[k] for k, _ in keep]
    if parked.handles is not None:
        parked.handles = [parked.handles[k] for k, _ in keep]
    for body, unit, static in zip(parked.bodies, job.units, job.unit_static):
        if len(unit) > 1:                                  # the same members; the bonds' health is the hit's
            island = merge_members(job.plan, unit, job.partition, job.anchored, static)[4]
            island.method = job.method
            body.components = tuple(island if isinstance(c, Island) else c for c in body.components)
    return True


def body_frame_point(tr: Transform, point) -> np.ndarray | None:
    """A world point (3,) in the body frame of ``tr`` (None stays None)."""
    if point is None:
        return None
    return quat_to_matrix(tr.orientation).T @ (np.asarray(point, dtype=np.float64) - tr.position)


def unit_bodies(world, job: BreakJob, take) -> list[NewBody]:
    """NewBody records of the job's units ``take`` (indices into ``job.units``)."""
    return bodies_of_units(world, job.entity, job.name, job.plan, [job.units[k] for k in take],
                           [job.unit_static[k] for k in take], job.partition, job.anchored)


def bodies_of_units(world, entity: int, name: str, plan: BreakPlan, units, statics, part: Partition | None,
                    anchored, break_id: int = 0) -> list[NewBody]:
    """NewBody records of ``units`` (fragment index arrays) of ``plan``, at the object's current pose and velocity.

    A unit of one fragment is a free fragment: :class:`FragmentOf` and, where it may break again
    (``rebreak``, depth and ``min_volume``), a child :class:`Destructible`. A larger unit is an
    island (game/support.py): one body with its members' pieces as a compound, their summed mass and
    inertia, an :class:`Island` to split again and a :class:`Destructible` so that hits reach it;
    mass 0 where ``statics`` says it is held by an anchor."""
    tr, rb, vel = world.get(entity, Transform), world.get(entity, RigidBody), world.get(entity, Velocity)
    d = world.get(entity, Destructible) or Destructible(density=rb.density)
    density = d.density if d.density > 0 else rb.density
    R = quat_to_matrix(tr.orientation)
    v0 = np.zeros(3) if vel is None else np.asarray(vel.linear, np.float64)
    w0 = np.zeros(3) if vel is None else np.asarray(vel.angular, np.float64)
    now = sim_time(world)
    depth = d.depth if plan.island else d.depth + 1        # an island's members are already fragments
    out = []
    for unit, static in zip(units, statics):
        if len(unit) == 1:
            i = int(unit[0])
            c, vol, inertia = plan.centers[i], float(plan.volumes[i]), plan.inertia[i]
            geo = dict(vertices=plan.vertices[i], faces=plan.faces[i], interior=plan.interior[i], uv=plan.uv[i],
                       hull=plan.hulls[i], pieces=plan.pieces[i])
            extra = [FragmentOf(entity, break_id, now, index=i if plan.source is None else int(plan.source[i]))]
            if d.rebreak and depth < d.max_depth and vol >= d.min_volume:
                extra.append(dataclasses.replace(d, density=density, depth=depth, baked=None, baked_plan=None, repaired=False))
            label = f"{name}/{i}"
        else:
            c, vol, inertia, geo, island = merge_members(plan, unit, part, anchored, static)
            island.method = d.method
            extra = [FragmentOf(entity, break_id, now), island,
                     dataclasses.replace(d, density=density, depth=depth, baked=None, baked_plan=None, repaired=False)]
            label = f"{name}/island{int(unit[0])}"
        r = R @ c
        out.append(NewBody(geo["vertices"], geo["faces"], collider=geo["pieces"],
                           mass=0.0 if static else float(density * vol), inertia=inertia * density,
                           position=tr.position + r, velocity=np.zeros(3) if static else v0 + _cross(w0, r),
                           density=density, name=label, interior=geo["interior"], uv=geo["uv"], hull=geo["hull"],
                           components=tuple(extra), drawn=geo.get("drawn")))
    return out


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for two (3,) vectors (np.cross takes 50-130 us a call on (3,) arrays here, this 3-8)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def unit_center(plan: BreakPlan, unit) -> np.ndarray:
    """(3,) centre of mass of a unit of ``plan``'s fragments, the parent's body frame."""
    if len(unit) == 1:
        return plan.centers[int(unit[0])]
    w = plan.volumes[unit]
    return (w[:, None] * plan.centers[unit]).sum(0) / w.sum()


def _unit_cost(plan: BreakPlan, unit) -> float:
    return sum(estimate_park_ms(plan.pieces[int(i)], len(plan.faces[int(i)])) for i in unit)


def _park_some(world, job: BreakJob, budget_left: float, first: bool, frame_index: int) -> float:
    """Park as many of the job's next fragments as the budget allows (at least one if ``first``);
    returns the estimated ms spent. A next unit that is an island estimated over the whole budget
    goes a step per frame instead (:func:`_park_staged`)."""
    plan = job.plan
    done = 0 if job.parked is None else len(job.parked.ids)
    if done < len(job.units) and len(job.units[done]) > 1:
        budget = float(world.resources.settings.destruction.break_budget_ms)
        if job.staged is not None or _unit_cost(plan, job.units[done]) > budget:
            return _park_staged(world, job, done, budget_left, first, frame_index)
    take, spent = [], 0.0
    for k in range(done, len(job.units)):
        cost = _unit_cost(plan, job.units[k])
        if take and spent + cost > budget_left:
            break
        if not take and not first and cost > budget_left:
            break
        if take and len(job.units[k]) > 1 and cost > float(world.resources.settings.destruction.break_budget_ms):
            break                                   # a big island starts its steps in a frame of its own
        take.append(k)
        spent += cost
    if not take:
        return 0.0
    _park_bodies(world, job, unit_bodies(world, job, take), frame_index, time.perf_counter())
    return spent


def _park_bodies(world, job: BreakJob, bodies, frame_index: int, t0: float) -> None:
    timings: dict = {}
    tr, rb, shape = world.get(job.entity, Transform), world.get(job.entity, RigidBody), world.get(job.entity, Shape)
    if job.parked is None:
        job.parked = park_bodies(world, bodies, orientation=tr.orientation, friction=rb.friction,
                                 restitution=rb.restitution, kind="fragment", color=shape.color, timings=timings)
    else:
        extend_parked(world, job.parked, bodies, orientation=tr.orientation, timings=timings)
    ms = (time.perf_counter() - t0) * 1e3
    upload = timings.get("upload_s", 0.0) * 1e3
    _note(job, "park", frame_index, ms - upload)
    if upload:
        _note(job, "upload", frame_index, upload)


def _steps_left(job: BreakJob, st: StagedUnit | None) -> int:
    """Frames the job still needs with one step per frame: this unit's steps, the units after it, the swap."""
    texts = job.plan.collider_obj is not None
    if st is None:
        steps = 3 if texts else 4
    else:
        steps = 1 + (st.body is None) + (st.shape is None) + (st.shape is None and st.path is None and not texts)
    rest = len(job.units) - (0 if job.parked is None else len(job.parked.ids)) - 1
    return steps + (1 if rest > 0 else 0) + 1


def _frames_left(world, job: BreakJob) -> float:
    """Frames from now until the fragments should move: ``LATENCY_FRAMES`` after the hit (the actual
    one, or the predicted arrival of an anticipated projectile); inf for a job with no hit to meet."""
    due = job.impact_time if job.triggered else job.predicted_time
    if due is None:
        return 0.0 if job.triggered else float("inf")
    return (due - sim_time(world)) * 1000.0 / NOMINAL_FRAME_MS + LATENCY_FRAMES


def _park_staged(world, job: BreakJob, k: int, budget_left: float, first: bool, frame_index: int) -> float:
    """Steps of parking unit ``k``, a big island: (1) its NewBody (members merged), (2) its collision
    shape from the plan's collider texts (``BreakPlan.collider_obj``; a plan without them, an island split
    again, takes two steps: its collider's file, then its shape), (3) its body and hidden mesh.

    One step a frame, as the frame's first break work, counting as the rest of the budget, while the
    steps left still end within ``LATENCY_FRAMES`` of the hit; where they would not (the hit is close,
    or came) this frame runs as many more as it takes, over the budget: a late break costs a frame, not
    latency. Both are decided on simulated time and frame counts, so runs repeat exactly."""
    if not first and _steps_left(job, job.staged) <= _frames_left(world, job):
        return 0.0
    while not _park_step(world, job, k, frame_index):
        if _steps_left(job, job.staged) <= _frames_left(world, job):
            break                                  # the rest fits a step per frame
    return budget_left


def _park_step(world, job: BreakJob, k: int, frame_index: int) -> bool:
    """One step of :func:`_park_staged`; True when the unit is parked."""
    key = (frozenset(int(i) for i in job.units[k]), bool(job.unit_static[k]))
    st = job.staged
    if st is not None and st.key != key:           # the units were decided again: start over
        discard_staged(world, job)
        st = None
    if st is None:
        st = job.staged = StagedUnit(key)
    t0 = time.perf_counter()
    ph = world.resources.physics
    plan = job.plan
    if st.body is None:
        st.body = unit_bodies(world, job, [k])[0]
    elif st.shape is None and plan.collider_obj is not None:   # the members' texts, made with the plan
        unit = job.units[k]
        st.shape = ph.compound_shape_from_text("".join(plan.collider_obj[int(i)] for i in unit), st.body.mass,
                                               st.body.inertia, unit_center(plan, unit))
    elif st.shape is None and st.path is None:
        st.path = ph.compound_file(st.body.collider, st.body.mass, st.body.inertia)
    elif st.shape is None:
        path, st.path = st.path, None
        st.shape = ph.compound_shape(path)
    else:
        body = dataclasses.replace(st.body, collider_shape=st.shape)
        job.staged = None
        _park_bodies(world, job, [body], frame_index, t0)
        return True
    _note(job, "park", frame_index, (time.perf_counter() - t0) * 1e3)
    return False


def discard_staged(world, job: BreakJob) -> None:
    """Forget a part-made unit: its collision shape or collider file goes."""
    st, job.staged = job.staged, None
    if st is None:
        return
    ph = world.resources.physics
    if ph is None or ph.client is None:
        return
    if st.shape is not None:
        ph.free_shape(st.shape)
    Physics.discard_compound(st.path)


def _swap(world, job: BreakJob, frame, frame_index: int) -> None:
    """The object is replaced by its parked fragments in one step (see the module docstring)."""
    res = world.resources
    t0 = time.perf_counter()
    eid = job.entity
    tr, vel = world.get(eid, Transform), world.get(eid, Velocity)
    parked = job.parked
    # the object's pose and velocity now: every fragment at its place in it
    R = quat_to_matrix(tr.orientation)
    v0 = np.zeros(3) if vel is None else np.asarray(vel.linear, np.float64)
    w0 = np.zeros(3) if vel is None else np.asarray(vel.angular, np.float64)
    # every body's offset and velocity at once (np.cross per pair took a third of a 100-body swap)
    rs = np.array([unit_center(job.plan, unit) for unit in job.units]).reshape(-1, 3) @ R.T
    vs = v0 + np.cross(w0, rs)
    for b, r, v in zip(parked.bodies, rs, vs):
        b.position = tr.position + r
        b.velocity = np.zeros(3) if b.mass <= 0 else v
    local_impact(world, job, parked.bodies, job.units, v0)
    state = res.breaking
    state.break_count += 1
    for b in parked.bodies:
        for c in b.components:
            if isinstance(c, FragmentOf):
                c.break_id, c.born_time = state.break_count, sim_time(world)
    bit = res.ghosts.bit_for(eid)
    group, mask = Physics.ghost_filter(bit) if job.plan.ghosts else (None, None)
    remove_intact(world, eid)
    out = unpark_bodies(world, parked, orientation=tr.orientation, angular_velocity=w0, group=group, mask=mask)
    if job.plan.ghosts:
        res.ghosts.add(bit, set(out), sim_time(world))
    _note(job, "swap", frame_index, (time.perf_counter() - t0) * 1e3)
    sm = job.stage_ms
    part = job.partition
    rec = BreakRecord(time=sim_time(world), object=job.name, fragments=len(job.plan),
                      fracture_ms=sm.get("fracture", 0.0) + sm.get("wait", 0.0) + sm.get("submit", 0.0),
                      spawn_ms=sm.get("park", 0.0) + sm.get("swap", 0.0) + sm.get("partition", 0.0),
                      upload_ms=sm.get("upload", 0.0), bodies_created=len(out),
                      islands=0 if part is None else part.islands,
                      bonds_broken=0 if part is None else part.bonds_broken, island=job.plan.island,
                      baked=job.plan.baked,
                      entity=eid, method=job.method, seeds=job.seeds, impact_time=job.impact_time,
                      requested_time=job.requested_time, started_time=job.started_time, worker_ms=job.worker_ms,
                      frames=frame_index - min(s[0] for s in job.stage_frames.values()) + 1,
                      stage_frames={k: list(v) for k, v in job.stage_frames.items()}, stage_ms=dict(sm),
                      anticipated=job.started_time < (job.requested_time or job.started_time))
    res.breaks.append(rec)
    if frame is not None and getattr(frame, "stats", None) is not None:
        frame.stats.breaks.append(rec)


def prepare_worker(world) -> None:
    """Send every destructible object's mesh to the fracture worker now (where one runs), so that
    its first break is not the one that ships and prepares it."""
    worker = world.resources.worker
    if worker is None:
        return
    for _eid, d, shape in world.query(Destructible, Shape):
        worker.prepare(shape.vertices, shape.faces, d.method)


def local_impact(world, job: BreakJob, bodies, units, object_velocity) -> None:
    """Hand the projectile's impulse to the pieces it meets (game/impact.py).

    ``bodies`` (NewBody, at the object's pose) and ``units`` (their fragment indices into ``job.plan``)
    are in the same order. The struck fragment is found in the parent's body frame, where the plan's
    geometry is: the projectile's path is cast against the triangles near the contact."""
    settings = world.resources.settings.destruction
    p = job.hit_by
    if p is None or not settings.impact_transfer or not world.alive(p) or job.impact_world is None:
        return
    rb, vel = world.get(p, RigidBody), world.get(p, Velocity)
    if rb is None or vel is None or not np.any(job.hit_impulse) or not bodies:
        return
    plan = job.plan
    tr, parent = world.get(job.entity, Transform), world.get(job.entity, RigidBody)
    R = quat_to_matrix(tr.orientation)
    contact = np.asarray(job.impact_world, np.float64)
    n = np.asarray(job.hit_impulse, np.float64) / float(np.linalg.norm(job.hit_impulse))
    k, frag_d = struck_fragment(plan.vertices, plan.faces, plan.centers, plan.hulls,
                                R.T @ (contact - np.asarray(tr.position, np.float64)), R.T @ n,
                                float(settings.impact_radius_m), plan.extents)
    body_of = np.full(len(plan), -1)
    body_of[np.concatenate(units)] = np.repeat(np.arange(len(units)), [len(u) for u in units])
    dist = np.full(len(bodies), np.inf)
    np.minimum.at(dist, body_of[body_of >= 0], frag_d[body_of >= 0])
    struck = int(body_of[k]) if k >= 0 else int(np.argmin(dist))   # a grazing path: the nearest piece
    masses = np.array([b.mass for b in bodies], np.float64)
    offsets = np.array([b.position for b in bodies], np.float64) - contact
    free = np.array([len(u) == 1 for u in units])
    object_dv, body_dv, vp = crater_transfer(
        masses, dist, offsets, free, struck, job.hit_impulse, rb.mass, vel.linear, object_velocity,
        0.0 if parent is None else parent.mass, min_mass_ratio=settings.impact_min_mass_ratio,
        restitution=settings.impact_restitution, radius=settings.impact_radius_m,
        ejecta_share=settings.impact_ejecta_share, spread=settings.impact_ejecta_spread)
    for b, dv in zip(bodies, body_dv):
        if b.mass > 0:
            b.velocity = b.velocity + object_dv + dv
    vel.linear = vp
    world.resources.physics.set_velocity(rb.body_id, vp, vel.angular)


def remove_intact(world, eid: int) -> None:
    """The broken object goes: its body and GPU mesh now, the entity at the frame's flush."""
    world.remove_component(eid, Destructible)
    world.remove_component(eid, RigidBody)
    world.remove_component(eid, RenderMesh)
    world.despawn(eid)


def drop_job(world, job: BreakJob) -> None:
    """Forget a job: its parked bodies and meshes go, a pending worker plan is cancelled."""
    discard_staged(world, job)
    if job.parked is not None:
        discard_parked(world, job.parked)
    if job.future is not None:
        job.future.cancel()
    state = world.resources.breaking
    if job in state.jobs:
        state.jobs.remove(job)


def drop_all(world) -> None:
    """Drop every job (a reset, the end of the world)."""
    for job in list(world.resources.breaking.jobs):
        drop_job(world, job)


def advance(world, frame, frame_index: int) -> None:
    """Spend this frame's break budget on the jobs, oldest first (see the module docstring)."""
    res = world.resources
    settings = res.settings.destruction
    state = res.breaking
    budget = float(settings.break_budget_ms)
    spent = 0.0
    now = sim_time(world)
    for job in list(state.jobs):
        if not world.alive(job.entity) or world.get(job.entity, RigidBody) is None:
            drop_job(world, job)                          # despawned meanwhile: nothing to break
            continue
        if not job.triggered and job.deadline is not None and now > job.deadline:
            drop_job(world, job)                          # the anticipated hit did not come
            continue
        if job.plan is None:
            early = job.future is not None and settings.worker_late == "defer" and job.future.done()
            if frame_index < job.due_frame and not early:
                # not due yet: a fixed frame, so runs repeat exactly ("defer" promises no fixed frame, so a
                # plan the worker has done is taken at once: the due frame is the cost model's estimate
                # times WORKER_SLOWDOWN, 16 frames for the bunny's surface plan that was done in 6)
                continue
            if job.future is not None and settings.worker_late == "defer" and not job.future.done():
                late = time.perf_counter()
                job.late_since = late if job.late_since is None else job.late_since
                if late - job.late_since <= float(settings.worker_timeout_s):
                    continue    # not done: this frame does not wait for it, a later one takes it
            if job.future is None:                        # no worker: the fracture runs here, whole
                est = estimate_fracture_ms(len(world.get(job.entity, Shape).faces), job.seeds, job.method)
                if spent > 0 and spent + est > budget:
                    continue
                spent += est
            if not _take_plan(world, job, frame_index):
                drop_job(world, job)
                continue
        if job.units is None or (job.speculative and job.triggered):
            t0 = time.perf_counter()
            if job.triggered:
                split = confirm_units(world, job) if job.speculative else decide_units(world, job)
            elif job.predicted_impulse > 0:               # anticipated: park what the predicted hit breaks
                split = decide_units(world, job, speculative=True)
            else:
                continue                                  # support graph: the hit decides the bodies
            _note(job, "partition", frame_index, (time.perf_counter() - t0) * 1e3)
            if not split:
                if job.triggered:
                    drop_job(world, job)                  # nothing split off: an island only lost bond health
                    continue
                job.predicted_impulse = 0.0               # predicted to break nothing: wait for the hit
                continue
        if not job.fully_parked:
            if spent >= budget:
                continue
            spent += _park_some(world, job, budget - spent, spent == 0.0, frame_index)
        if job.fully_parked and job.triggered:
            est = estimate_swap_ms(len(job.units))
            if spent > 0 and spent + est > budget:
                continue                                  # the swap goes first next frame
            spent += est
            _swap(world, job, frame, frame_index)
            state.jobs.remove(job)
