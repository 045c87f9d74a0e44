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
    2. validated fragments (:func:`validated_fragments`): finite geometry,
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

Failure
    Any exception from the fracture, an empty or degenerate result leaves the
    object intact (it also loses nothing), logs one warning and the frame goes on.

Records
    Each break appends a :class:`game.stats.BreakRecord` (fracture, spawn and
    GPU upload ms) to ``world.resources.breaks`` and ``frame.stats.breaks``.
"""
from __future__ import annotations

import logging
import time

import numpy as np

import fracture

from .. import break_jobs
from ..break_plan import fracture_quietly, validated_fragments
from ..colliders import collider_pieces_batch, colliders_disjoint
from ..components import Destructible, FragmentOf, Name, RenderMesh, RigidBody, Shape, Transform, Velocity
from ..events import Contact
from ..physics import Physics
from ..quat import quat_to_matrix
from ..scene import NewBody, shape_mesh, spawn_bodies
from ..stats import BreakRecord

log = logging.getLogger("game.systems.breaking")


def run(world, frame) -> None:
    res = world.resources
    state = res.breaking
    pending, state.pending = state.pending, []
    if res.settings.destruction.break_mode == "immediate":
        for p in pending:
            break_entity(world, p.entity, impact=p.impact, reason=p.reason, frame=frame)
        return
    t0 = time.perf_counter()
    index = frame.index if frame is not None else 0
    if res.settings.destruction.anticipate:
        break_jobs.anticipate(world, index)
    for p in pending:
        break_jobs.trigger(world, p.entity, p.impact, p.impact_time, p.reason, index, p.hit_by)
    if state.jobs:
        break_jobs.collect_hits(world, world.events.read(Contact))
    if state.jobs:
        break_jobs.advance(world, frame, index)
    if frame is not None and getattr(frame, "stats", None) is not None:
        frame.stats.break_ms += (time.perf_counter() - t0) * 1000.0


def _body_frame(tr: Transform, point):
    if point is None:
        return None
    R = quat_to_matrix(tr.orientation)
    return R.T @ (np.asarray(point, dtype=np.float64) - tr.position)


def break_entity(world, eid: int, impact=None, reason: str = "script", frame=None) -> list[int] | None:
    """Fracture entity ``eid`` now; returns the fragment entities, or None if it did not break.

    ``impact`` is a world-space point (used by the volume method). The entity
    needs Transform, Velocity, Shape and RigidBody; without a Destructible the
    defaults of :class:`Destructible` are used.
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

    # -- fracture, then validated fragments -------------------------------------------
    t0 = time.perf_counter()
    mesh = shape_mesh(shape)
    seeds = break_jobs.budget_seeds(world, eid, name, mesh, d.seeds, d.method)
    if seeds is None:
        return None
    try:
        kw = {}
        if d.method == "volume":
            kw = {"impact": _body_frame(tr, impact), "radius": d.radius}
        frags, notes = fracture_quietly(mesh, seeds, d.method, res.rng, kw)
        for level, msg in notes:
            log.log(level, "fracture of %s: %s", name, msg)
        geo = validated_fragments(frags, mesh)
    except Exception as exc:
        log.warning("fracture of %s failed (%s: %s); it stays intact", name, type(exc).__name__, exc)
        return None
    t1 = time.perf_counter()

    # -- spawn --------------------------------------------------------------------------
    frags, verts, faces, vols, coms, inertia = geo
    n = len(frags)
    R = quat_to_matrix(tr.orientation)
    r_world = coms @ R.T                      # COM offsets in world (parent COM is the body origin)
    pos = tr.position + r_world
    v0 = vel.linear if vel is not None else np.zeros(3)
    w0 = vel.angular if vel is not None else np.zeros(3)
    lin = v0 + np.cross(w0, r_world)
    density = d.density if d.density > 0 else rb.density
    masses = density * vols
    inertia = inertia * density

    # the intact object: its body and GPU mesh go now, the entity at the frame's flush
    world.remove_component(eid, Destructible)
    world.remove_component(eid, RigidBody)
    world.remove_component(eid, RenderMesh)
    world.despawn(eid)

    state = res.breaking
    state.break_count += 1
    break_id = state.break_count
    child_depth = d.depth + 1
    can_rebreak = d.rebreak and child_depth < d.max_depth

    hulls = [np.asarray(f.hull_vertices, dtype=np.float64) - coms[i] for i, f in enumerate(frags)]
    pieces, paths = collider_pieces_batch(frags, verts, faces, vols, coms, hulls, int(settings.collider_pieces),
                                          float(settings.hull_shrink_m), float(settings.hull_shrink_min_scale),
                                          float(settings.collider_convex_tolerance), with_paths=True)
    use_ghosts = bool(settings.ghost_siblings) and not colliders_disjoint(frags, d.method, paths)
    bit = res.ghosts.free_bit()
    group, mask = Physics.ghost_filter(bit) if use_ghosts else (None, None)

    bodies = []
    for i, f in enumerate(frags):
        extra = [FragmentOf(eid, break_id, now)]
        if can_rebreak and vols[i] >= d.min_volume:
            extra.append(Destructible(seeds=d.seeds, method=d.method, threshold=d.threshold, density=density,
                                      rebreak=True, max_depth=d.max_depth, min_volume=d.min_volume,
                                      radius=d.radius, depth=child_depth))
        bodies.append(NewBody(verts[i] - coms[i], faces[i], collider=pieces[i], mass=float(masses[i]),
                              inertia=inertia[i], position=pos[i], velocity=lin[i], density=density,
                              name=f"{name}/{i}", interior=None if f.interior is None else np.asarray(f.interior, bool),
                              uv=f.uv, hull=hulls[i], components=tuple(extra)))
    timings: dict = {}
    out = spawn_bodies(world, bodies, orientation=tr.orientation, angular_velocity=w0, friction=rb.friction,
                       restitution=rb.restitution, kind="fragment", color=shape.color, group=group, mask=mask,
                       timings=timings)
    if use_ghosts:
        res.ghosts.add(bit, set(out), now)
    t2 = time.perf_counter()

    upload = timings["upload_s"] if res.renderer is not None else 0.0
    rec = BreakRecord(time=now, object=name, fragments=n, fracture_ms=(t1 - t0) * 1000.0,
                      spawn_ms=((t2 - t1) - upload) * 1000.0, upload_ms=upload * 1000.0,
                      entity=eid, method=d.method, seeds=d.seeds)
    res.breaks.append(rec)
    if frame is None:
        frame = res.frame
    if frame is not None and getattr(frame, "stats", None) is not None:
        frame.stats.breaks.append(rec)
    return out
