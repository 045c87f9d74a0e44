"""Breaking system: carry out the frame's breaks - fracture, validated fragments, spawn.

Runs right after break detection (game/systems/break_detection.py), which
leaves this frame's breaks in ``world.resources.breaking.pending``.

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
import warnings
from typing import NamedTuple

import numpy as np

import fracture

from ..colliders import collider_pieces_batch, colliders_disjoint
from ..components import Destructible, FragmentOf, Name, RenderMesh, RigidBody, Shape, Transform, Velocity
from ..fracture_cost import estimate_fracture_ms, seeds_within_budget
from ..physics import Physics
from ..quat import quat_to_matrix
from ..scene import NewBody, shape_mesh, spawn_bodies
from ..stats import BreakRecord

log = logging.getLogger("game.systems.breaking")

#: Fragments below this fraction of the parent volume, or with a flat hull, are dropped as dust.
DUST_RELATIVE = 1e-7
#: Fragments below this fraction of the parent volume get the (SVD) flat-hull test.
_FLAT_CHECK_RELATIVE = 1e-3
#: A fracture whose fragment volumes do not sum to the parent's within this fraction is degenerate.
VOLUME_SUM_TOLERANCE = 0.25


def run(world, frame) -> None:
    state = world.resources.breaking
    pending, state.pending = state.pending, []
    for p in pending:
        break_entity(world, p.entity, impact=p.impact, reason=p.reason, frame=frame)


class FragmentGeometry(NamedTuple):
    """The kept fragments of a fracture and their geometry (each list/array row is one fragment)."""

    fragments: list                 # fracture.Fragment
    vertices: list[np.ndarray]      # (V, 3) body frame of the parent
    faces: list[np.ndarray]         # (F, 3)
    volumes: np.ndarray             # (N,)
    centers: np.ndarray             # (N, 3) centres of mass, parent body frame
    inertia: np.ndarray             # (N, 3, 3) unit-density inertia about each centre


def validated_fragments(frags, parent_mesh) -> FragmentGeometry:
    """Validate a fracture result; returns the kept fragments and their geometry or raises ValueError.

    The checks run on all fragments at once (one concatenation, no per-fragment numpy calls
    but the flat-hull SVD, which only tiny fragments get)."""
    if frags is None or len(frags) == 0:
        raise ValueError("the fracture produced no fragments")
    parent_volume = float(abs(parent_mesh.volume))
    arrays = [f.arrays() for f in frags]
    verts = [np.asarray(v, dtype=np.float64) for v, _ in arrays]
    faces = [np.asarray(fc, dtype=np.int64) for _, fc in arrays]
    vols = np.array([float(f.volume) for f in frags])
    coms = np.array([np.asarray(f.center_mass, dtype=np.float64).reshape(3) for f in frags])
    finite = np.isfinite(np.concatenate(verts)).all() and np.isfinite(vols).all() and np.isfinite(coms).all()
    if not finite or min(len(fc) for fc in faces) < 4:
        raise ValueError("a fragment has non-finite geometry or fewer than 4 faces")
    if (vols <= 0).any():
        raise ValueError(f"a fragment has non-positive volume {vols[vols <= 0][0]}")
    keep_mask = vols >= DUST_RELATIVE * parent_volume       # below: dust, too small to simulate
    for i in np.nonzero(keep_mask)[0]:
        h = np.asarray(frags[i].hull_vertices, dtype=np.float64)    # collider points: lazy, dust never pays
        # flat hull (rank < 3): only possible for a tiny volume, so the SVD runs only there
        if len(h) < 4 or (vols[i] < _FLAT_CHECK_RELATIVE * parent_volume
                          and np.linalg.matrix_rank(h - h.mean(0), 1e-9) < 3):
            keep_mask[i] = False
    idx = np.nonzero(keep_mask)[0]
    if len(idx) == 0:
        raise ValueError("every fragment was degenerate")
    keep = [frags[i] for i in idx]
    verts = [verts[i] for i in idx]
    faces = [faces[i] for i in idx]
    vols, coms = vols[idx], coms[idx]
    if parent_volume > 0 and abs(vols.sum() - parent_volume) > VOLUME_SUM_TOLERANCE * parent_volume:
        raise ValueError(f"fragment volumes sum to {vols.sum():.6g}, the object has {parent_volume:.6g}")
    _, _, inertia = fracture.mass_properties_batch(verts, faces, refs=coms)
    return FragmentGeometry(keep, verts, faces, vols, coms, inertia)


def _fracture_logged(mesh, seeds, method, rng, kw, name):
    """``fracture.fracture_mesh`` with its FractureWarnings turned into this module's log records.

    In the game they are not the caller's mistakes: an impact point is a contact
    point, which lies on the inset collider or inside the projectile's
    penetration, so a few centimetres outside the mesh is normal (the library
    moves it onto the surface; logged at debug level). Anything else it repairs
    is logged as a warning naming the object, instead of a Python warning
    printed in the middle of the frame's output.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", fracture.FractureWarning)
        frags = fracture.fracture_mesh(mesh, seeds, method=method, seed=rng, **kw)
    for w in caught:
        if not issubclass(w.category, fracture.FractureWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
            continue
        level = logging.DEBUG if issubclass(w.category, fracture.ImpactSnapWarning) else logging.WARNING
        log.log(level, "fracture of %s: %s", name, w.message)
    return frags


def _budget_seeds(world, eid: int, name: str, mesh, seeds: int, method: str) -> int | None:
    """The seed count to fracture with under the ``fracture_budget_ms`` setting.

    Within budget: ``seeds``. Over it: the largest seed count the cost model
    fits in the budget (one warning). If even one seed does not fit: None, the
    object stays intact (one warning per object; later attempts are refused
    silently).
    """
    budget = world.resources.settings.destruction.fracture_budget_ms
    tris = len(mesh.faces)
    fit = seeds_within_budget(tris, seeds, method, budget, mesh)
    if fit == seeds:
        return seeds
    est = estimate_fracture_ms(tris, seeds, method, mesh)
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
    seeds = _budget_seeds(world, eid, name, mesh, d.seeds, d.method)
    if seeds is None:
        return None
    try:
        kw = {}
        if d.method == "volume":
            kw = {"impact": _body_frame(tr, impact), "radius": d.radius}
        frags = _fracture_logged(mesh, seeds, d.method, res.rng, kw, name)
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
