"""Building worlds: :func:`make_world`, :func:`spawn_bodies` (and its two shorthands
:func:`spawn_body`, :func:`spawn_projectile`), :func:`reset`, :func:`release`.

``make_world`` fills ``world.resources`` (:class:`game.resources.Resources`:
the Bullet world, the fixed-step clock, the renderer, settings, the fracture
seed generator) and wires the owners of external resources into
``World.on_remove``: removing an entity's :class:`RigidBody` removes its
pybullet body (and its collision shape), removing its :class:`RenderMesh`
removes its GPU mesh, so a despawn leaves nothing behind.

Every body enters the world through :func:`spawn_bodies`: objects placed in a
scene, projectiles and the fragments of a break (game/systems/breaking.py).
"""
from __future__ import annotations

import dataclasses
import functools
import logging
import time
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
import trimesh

import fracture

from .clock import FixedClock
from .components import BreakGrace, Destructible, Name, Projectile, RenderMesh, RigidBody, Shape, Transform, Velocity
from .physics import Physics
from .quat import unit_quat
from .render.settings import DEFAULTS as RENDER_DEFAULTS
from .settings import Settings
from .world import World

log = logging.getLogger("game.scene")

DEFAULT_COLOR = RENDER_DEFAULTS.body_color


def make_world(renderer=None, settings: Mapping[str, Any] | Settings | None = None, seed: int = 0,
               **overrides) -> World:
    """A world with a Bullet world (ground plane at y = 0), a fixed-step clock and ``renderer``
    (None: physics only).

    ``settings``: a :class:`game.settings.Settings`, or flat setting names overriding the defaults
    (``{"rest_despawn_s": 5}``); ``overrides`` are more of them (``make_world(gravity=False)``).
    ``seed`` seeds the fracture seed generator (deterministic runs).
    """
    s = settings if isinstance(settings, Settings) else Settings().with_overrides(settings)
    if overrides:
        s = s.with_overrides(overrides)
    ps = s.physics
    world = World()
    res = world.resources
    res.settings = s
    res.physics = Physics(step=ps.step, gravity=ps.gravity, solver_iterations=ps.solver_iterations,
                          rolling_friction=ps.rolling_friction)
    res.clock = FixedClock(step=ps.step, max_steps=ps.max_steps, max_delta=ps.max_delta)
    res.renderer = renderer
    res.rng = np.random.default_rng(seed)
    world.on_remove[RigidBody].append(_remove_body)
    world.on_remove[RenderMesh].append(_remove_mesh)
    return world


def _remove_body(world: World, eid: int, rb: RigidBody) -> None:
    if rb.body_id >= 0:
        be = world.resources.body_entity
        if be.get(rb.body_id) == eid:
            del be[rb.body_id]
        ph = world.resources.physics
        if ph is not None and ph.client is not None:
            ph.remove(rb.body_id)


def _remove_mesh(world: World, eid: int, rm: RenderMesh) -> None:
    r = world.resources.renderer
    if r is not None and rm.handle >= 0:
        r.remove_mesh(rm.handle)


def release(world: World) -> None:
    """Remove every entity and disconnect pybullet."""
    from .break_jobs import drop_all

    drop_all(world)
    world.clear()
    ph = world.resources.physics
    if ph is not None:
        ph.release()


def reset(world: World) -> None:
    """Remove every entity (bodies and GPU meshes with them) and queued events, reset every system's
    state (:meth:`game.resources.Resources.reset`), then :meth:`Physics.reset` (pybullet's
    resetSimulation: collision shapes freed too).

    The ground plane belongs to :class:`Physics`, not to an entity; it is re-created by the reset.
    Breaks on their way are dropped first (their parked bodies and meshes belong to no entity).
    """
    from .break_jobs import drop_all

    drop_all(world)
    world.clear()
    world.resources.reset()
    ph = world.resources.physics
    if ph is not None and ph.client is not None:
        ph.reset()  # frees the collision shapes pybullet keeps after removeBody (no growth over many resets)


def shape_mesh(shape: Shape) -> trimesh.Trimesh:
    """The entity's geometry as a trimesh (body frame), built from ``shape.vertices``/``faces`` on
    first use and kept in ``shape.mesh``."""
    if shape.mesh is None:
        shape.mesh = trimesh.Trimesh(shape.vertices, shape.faces, process=False, validate=False)
    return shape.mesh


def find_entity(world: World, name: str) -> int | None:
    """The first live entity named ``name`` (None if there is none)."""
    for eid, n in world.query(Name):
        if n.value == name:
            return eid
    return None


def sim_time(world: World) -> float:
    """The world's simulated time in s (0 without a clock)."""
    clock = world.resources.clock
    return clock.time if clock is not None else 0.0


# -- spawning ---------------------------------------------------------------------------
@dataclass
class NewBody:
    """One body for :func:`spawn_bodies`; geometry in the body frame (centre of mass at the origin)."""

    vertices: np.ndarray                # (V, 3) float64
    faces: np.ndarray                   # (F, 3) int64
    collider: Any                       # (H, 3) convex hull points, a list of them (compound), or a sphere radius
    mass: float                         # kg, 0: static
    inertia: np.ndarray | None          # (3, 3) about the centre of mass, kg m^2 (None: pybullet's estimate)
    position: np.ndarray                # (3,) world position of the centre of mass
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    density: float = 500.0              # kg/m^3
    name: str = ""
    interior: np.ndarray | None = None  # (F,) bool
    uv: np.ndarray | None = None        # (V, 2)
    hull: np.ndarray | None = None      # Shape.hull_vertices
    mesh: trimesh.Trimesh | None = None  # Shape.mesh (None: built on first use)
    components: tuple = ()              # more components: Destructible, FragmentOf, Projectile
    drawn: np.ndarray | None = None     # (F,) bool: the faces uploaded to the GPU (None: all); an island
                                        # leaves out the faces one member covers on another (never seen)
    collider_shape: int | None = None   # a pybullet collision shape made ahead from ``collider``
                                        # (Physics.compound_file / compound_shape), or None: made with the body
    mesh_key: Any = None                # names geometry uploaded unchanged again and again (a projectile's
                                        # sphere): the renderer reuses its packed vertices (Renderer.add_mesh)


def _is_sphere(body: NewBody) -> bool:
    return isinstance(body.collider, (int, float))


def spawn_bodies(world: World, bodies: Sequence[NewBody], *, orientation=(0.0, 0.0, 0.0, 1.0),
                 angular_velocity=(0.0, 0.0, 0.0), friction: float, restitution: float, kind: str,
                 color=DEFAULT_COLOR, group: int | None = None, mask: int | None = None,
                 timings: dict | None = None) -> list[int]:
    """The one way bodies enter the world; returns their entities, in order.

    The bodies share ``orientation`` (x, y, z, w, unit), ``angular_velocity``,
    material, ``kind``, ``color`` and collision filter (``group``/``mask``, set
    before any step), as the fragments of one break do. Per body: the pybullet
    body (hulls of the batch in one :meth:`Physics.add_hulls` call), then one
    GPU upload for the batch, then the entity with Transform, Velocity, Shape,
    RigidBody, Name, :class:`BreakGrace` (``break_grace_s`` from now), the
    body's own ``components`` and RenderMesh. ``timings``, where given, gets
    ``upload_s``: the seconds of the GPU upload.

    :func:`park_bodies` and :func:`unpark_bodies` are the same path in two
    halves: bodies and meshes first, held out of the world, entities later.
    """
    ids = _create_bodies(world, bodies, orientation, angular_velocity, friction, restitution, group, mask)
    handles = _upload(world, bodies, color, True, timings)
    return _attach(world, bodies, ids, handles, orientation, angular_velocity, friction, restitution, kind, color)


def _create_bodies(world, bodies, orientation, angular_velocity, friction, restitution, group, mask) -> list[int]:
    ph: Physics = world.resources.physics
    n = len(bodies)
    ids: list[int] = []
    k = 0
    while k < n:   # consecutive hull bodies in one call; spheres one by one
        if _is_sphere(bodies[k]):
            b = bodies[k]
            ids.append(ph.add_sphere(float(b.collider), b.mass, b.position, b.velocity, friction, restitution,
                                     angular_velocity))
            k += 1
            continue
        j = k
        while j < n and not _is_sphere(bodies[j]):
            j += 1
        run = bodies[k:j]
        inertias = None if run[0].inertia is None else [b.inertia for b in run]
        made = [b.collider_shape for b in run]
        ids += ph.add_hulls([b.collider for b in run], [b.mass for b in run], inertias, [b.position for b in run],
                            orientation, [b.velocity for b in run], angular_velocity, friction, restitution,
                            group=group, mask=mask, shapes=None if all(m is None for m in made) else made)
        k = j
    return ids


def _upload(world, bodies, color, visible: bool, timings: dict | None):
    renderer = world.resources.renderer
    handles = None
    t0 = time.perf_counter()
    if renderer is not None and bodies:
        rgb = np.asarray(color, dtype=np.float64)
        items = [dict(vertices=b.vertices, faces=b.faces if b.drawn is None else b.faces[b.drawn],
                      interior=b.interior if b.drawn is None or b.interior is None else b.interior[b.drawn],
                      uv=b.uv, color=rgb) for b in bodies]
        if len(bodies) == 1 and visible:   # one body: add_mesh, the same upload as a batch of one
            handles = [renderer.add_mesh(**items[0], key=bodies[0].mesh_key)]
        else:
            handles = renderer.add_meshes(items, visible=visible)
    if timings is not None:
        timings["upload_s"] = timings.get("upload_s", 0.0) + (time.perf_counter() - t0 if handles else 0.0)
    return handles


def _attach(world, bodies, ids, handles, orientation, angular_velocity, friction, restitution, kind, color):
    res = world.resources
    q = np.asarray(orientation, dtype=np.float64).reshape(4)
    w = np.asarray(angular_velocity, dtype=np.float64).reshape(3)
    grace_until = sim_time(world) + float(res.settings.destruction.break_grace_s)
    color = tuple(color)
    be = res.body_entity
    out = []
    for i, b in enumerate(bodies):
        comps = [
            Transform(b.position.copy(), q.copy(), b.position.copy(), q.copy()),
            Velocity(b.velocity.copy(), w.copy()),
            Shape(b.vertices, b.faces, b.interior, b.uv, b.hull, kind, color, mesh=b.mesh),
            RigidBody(ids[i], float(b.mass), b.density, friction, restitution),
            Name(b.name),
            BreakGrace(grace_until),
            *b.components,
        ]
        if handles is not None:
            comps.append(RenderMesh(int(handles[i]), len(b.faces) if b.drawn is None else int(b.drawn.sum()),
                                    len(b.vertices)))
        eid = world.spawn(*comps)
        be[ids[i]] = eid
        out.append(eid)
    return out


@dataclass
class ParkedBodies:
    """Bodies and GPU meshes made ahead of their entities (:func:`park_bodies`); plain data."""

    bodies: list                 # NewBody, in order
    ids: list                    # pybullet body ids (parked: no collisions, asleep)
    handles: list | None         # renderer handles (hidden), None without a renderer
    friction: float
    restitution: float
    kind: str
    color: tuple


def park_bodies(world: World, bodies: Sequence[NewBody], *, orientation, friction: float, restitution: float,
                kind: str, color=DEFAULT_COLOR, timings: dict | None = None) -> ParkedBodies:
    """Create the pybullet bodies (parked: :meth:`Physics.park`) and hidden GPU meshes of ``bodies`` now,
    their entities later with :func:`unpark_bodies`. Several calls may fill one :class:`ParkedBodies`
    (:func:`extend_parked`)."""
    parked = ParkedBodies([], [], None if world.resources.renderer is None else [], float(friction),
                          float(restitution), kind, tuple(color))
    extend_parked(world, parked, bodies, orientation=orientation, timings=timings)
    return parked


def extend_parked(world: World, parked: ParkedBodies, bodies: Sequence[NewBody], *, orientation,
                  timings: dict | None = None) -> None:
    """Park more bodies into ``parked`` (a break's fragments, a slice per frame)."""
    bodies = list(bodies)
    if not bodies:
        return
    zero = [dataclasses.replace(b, velocity=np.zeros(3)) for b in bodies]   # they wait at rest
    ids = _create_bodies(world, zero, orientation, (0.0, 0.0, 0.0), parked.friction, parked.restitution, 0, 0)
    world.resources.physics.park(ids)
    handles = _upload(world, bodies, parked.color, False, timings)
    parked.bodies += bodies
    parked.ids += ids
    if handles is not None:
        parked.handles += handles


def unpark_bodies(world: World, parked: ParkedBodies, *, orientation, angular_velocity=(0.0, 0.0, 0.0),
                  group: int | None = None, mask: int | None = None) -> list[int]:
    """Let parked bodies into the world at ``parked.bodies[i].position`` / ``.velocity``; returns their entities."""
    from .physics import ALL_MASK, DEFAULT_GROUP

    ph: Physics = world.resources.physics
    ph.unpark(parked.ids, [b.position for b in parked.bodies], orientation, [b.velocity for b in parked.bodies],
              angular_velocity, DEFAULT_GROUP if group is None else group, ALL_MASK if mask is None else mask)
    if parked.handles:
        world.resources.renderer.set_visible(parked.handles, True)
    return _attach(world, parked.bodies, parked.ids, parked.handles, orientation, angular_velocity,
                   parked.friction, parked.restitution, parked.kind, parked.color)


def discard_parked(world: World, parked: ParkedBodies) -> None:
    """Remove parked bodies and their meshes (a break that did not happen, a reset)."""
    ph: Physics = world.resources.physics
    if ph is not None and ph.client is not None:
        for b in parked.ids:
            ph.remove(b, wake=False)
    renderer = world.resources.renderer
    if renderer is not None and parked.handles:
        for h in parked.handles:
            if renderer.has_mesh(h):
                renderer.remove_mesh(h)
    parked.ids, parked.handles, parked.bodies = [], ([] if parked.handles is not None else None), []


def spawn_body(world: World, mesh: trimesh.Trimesh, position, orientation=None, density: float = 500.0,
               destructible=None, name: str = "", kind: str = "mesh", color=DEFAULT_COLOR,
               velocity=(0, 0, 0), angular_velocity=(0, 0, 0), static: bool = False, friction: float = 0.6,
               restitution: float = 0.05, interior=None, uv=None) -> int:
    """Spawn a rigid body from a closed mesh; returns the entity.

    The mesh is recentred to its centre of mass (``position`` is where that
    centre goes, in world space), the collider is its convex hull, mass =
    ``density`` x volume, inertia from the mesh. ``destructible``: None (not
    breakable), True (a default :class:`Destructible` with this density) or a
    :class:`Destructible`; a destructible mesh is prepared for fracturing now,
    so its break does not pay for it.
    """
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    vol, com, inertia = fracture.mass_properties_batch([v], [f])
    vol, com, inertia = float(vol[0]), com[0], inertia[0]
    if not np.isfinite(vol) or vol <= 0:
        raise ValueError(f"mesh {name or kind!r} has no positive volume ({vol}); is it closed and outward-wound?")
    local = trimesh.Trimesh(v - com, f, process=False)
    hull = fracture.capped_hull_vertices(local.vertices)
    d = Destructible(density=density) if destructible is True else destructible
    if isinstance(d, Destructible):
        d.density = density
        _precompute(local, d.method, name or kind)
    else:
        d = None
    body = NewBody(np.asarray(local.vertices), np.asarray(local.faces), collider=hull,
                   mass=0.0 if static else density * vol, inertia=inertia * density,
                   position=np.asarray(position, dtype=np.float64).reshape(3),
                   velocity=np.asarray(velocity, dtype=np.float64).reshape(3), density=density, name=name,
                   interior=None if interior is None else np.asarray(interior, bool), uv=uv, hull=hull, mesh=local,
                   components=() if d is None else (d,))
    return spawn_bodies(world, [body], orientation=unit_quat(orientation), angular_velocity=angular_velocity,
                        friction=friction, restitution=restitution, kind=kind, color=color)[0]


def _precompute(mesh, method: str, name: str) -> None:
    """Fracture preparation at load time (``fracture.precompute``), so the break frame does not pay it.
    A mesh that cannot be prepared is only logged here: its break will fail and leave it intact."""
    try:
        fracture.precompute(mesh, method)
        if method == "volume":
            mesh.is_convex  # noqa: B018 - trimesh caches it; the break's cost model reads it (~1 ms)
    except Exception as exc:  # noqa: BLE001 - reported at break time again
        log.debug("precompute of %s failed: %s", name, exc)


@functools.lru_cache(maxsize=16)
def _sphere(radius: float) -> trimesh.Trimesh:
    """Projectile meshes by radius (a game fires a few sizes; shared, never modified)."""
    return fracture.sphere(radius)


def preload_projectiles(world: World, radii) -> None:
    """Make the meshes of projectiles of these radii (m) now, at load: the sphere and its packed GPU
    vertices, which :func:`spawn_projectile` then reuses (without a renderer, only the sphere)."""
    renderer = world.resources.renderer
    for r in sorted({float(r) for r in radii}):
        mesh = _sphere(r)
        if renderer is not None:
            renderer.preload_mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces), key=("sphere", r))


def spawn_projectile(world: World, position, velocity, radius: float = 0.1, mass: float = 2.0,
                     color=(0.2, 0.2, 0.22), name: str = "projectile") -> int:
    """A sphere body shot with ``velocity`` (m/s)."""
    r, m = float(radius), float(mass)
    mesh = _sphere(r)                  # its GPU packing too is made once per radius (preload_projectiles)
    body = NewBody(np.asarray(mesh.vertices), np.asarray(mesh.faces), collider=r, mass=m, inertia=None,
                   position=np.asarray(position, dtype=np.float64).reshape(3),
                   velocity=np.asarray(velocity, dtype=np.float64).reshape(3), density=m / (4.0 / 3.0 * np.pi * r ** 3),
                   name=name, mesh=mesh, components=(Projectile(r, m, sim_time(world)),), mesh_key=("sphere", r))
    return spawn_bodies(world, [body], friction=0.6, restitution=0.1, kind="sphere", color=color)[0]
