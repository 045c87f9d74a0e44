"""Building worlds: :func:`make_world`, :func:`spawn_body`, :func:`spawn_projectile`, :func:`reset`.

``make_world`` wires the owners of external resources into ``World.on_remove``:
removing an entity's :class:`RigidBody` removes its pybullet body (and its
collision shape), removing its :class:`RenderMesh` removes its GPU mesh, so a
despawn leaves nothing behind.

Resources set by ``make_world``:

``physics``   :class:`game.physics.Physics`
``clock``     :class:`game.clock.FixedClock` (same step as pybullet)
``renderer``  the renderer or None (physics-only)
``settings``  dict, see ``DEFAULT_SETTINGS``
``schedule``  list of ``(time, action)``; action is a callable ``f(world)`` or an event to post
``breaks``    list of :class:`game.stats.BreakRecord`
``rng``       numpy Generator (fracture seeds; deterministic from ``seed``)
``stats``     :class:`game.stats.StatsLog`
``body_entity`` dict pybullet body id -> entity
"""
from __future__ import annotations

import numpy as np
import trimesh
from fracture import mass_properties_batch

from .clock import FixedClock
from .components import Destructible, Name, Projectile, RenderMesh, RigidBody, Shape, Transform, Velocity
from .physics import Physics
from .stats import StatsLog
from .world import World

DEFAULT_SETTINGS = {
    # cleanup
    "rest_speed": 0.05,            # m/s: below this (and rest_angular) a fragment counts as at rest
    "rest_angular": 0.5,           # rad/s
    "rest_despawn_s": 10.0,        # fragments at rest longer than this are despawned (None: never)
    "kill_y": -10.0,               # bodies whose centre falls below this are despawned
    "kill_distance": 500.0,        # ... or farther than this from the origin
    "projectile_lifetime_s": 20.0, # projectiles are despawned after this (None: never)
    # destruction
    "hull_shrink_m": 0.003,        # every fragment collider piece is inset by this much (m) ...
    "hull_shrink_min_scale": 0.25, # ... but never scaled below this factor
    "collider_pieces": 32,         # non-convex fragments: compound of at most this many convex pieces
    # ... or one hull where it has at most this fraction more volume than the fragment. 0: never. Fewer,
    # looser pieces (0.02, or 6 pieces) overlap siblings, which then stay ghosts and sink 12-20 cm into
    # each other in a resting pile (tests/test_destruction.py::test_fragments_collide_with_each_other...)
    "collider_convex_tolerance": 0.0,
    "ghost_siblings": True,        # siblings of one break ignore each other while their hulls overlap
    "ghost_check_s": 0.05,         # how often overlapping siblings are re-tested (simulated s)
    "ghost_pairs_per_frame": 4000, # getClosestPoints budget per frame for that test
    "break_grace_s": 0.1,          # contacts in the first 0.1 s of a body's life (settling) never break it
    "subtract_weight": True,       # contact impulse counts only above the body's own weight support
    "contact_baseline_decay": 0.97, # per step: how fast a resting pair's impulse baseline forgets (see destruction)
    "fracture_budget_ms": 50.0,    # estimated fracture cost above this: fewer seeds, or refused (None: no budget)
}


def make_world(renderer=None, gravity: bool = True, step: float = 1.0 / 240.0, settings: dict | None = None,
               seed: int = 0, solver_iterations: int = 20, max_steps: int = 8, max_delta: float = 0.25) -> World:
    world = World()
    physics = Physics(step=step, gravity=gravity, solver_iterations=solver_iterations)
    res = world.resources
    res["physics"] = physics
    res["clock"] = FixedClock(step=step, max_steps=max_steps, max_delta=max_delta)
    res["renderer"] = renderer
    res["settings"] = {**DEFAULT_SETTINGS, **(settings or {})}
    res["schedule"] = []
    res["breaks"] = []
    res["rng"] = np.random.default_rng(seed)
    res["stats"] = StatsLog()
    res["body_entity"] = {}
    res["ghosts"] = {}

    def _remove_body(w, eid, rb):
        if rb.body_id >= 0:
            be = w.resources["body_entity"]
            if be.get(rb.body_id) == eid:
                del be[rb.body_id]
            ph = w.resources.get("physics")
            if ph is not None and ph.client is not None:
                ph.remove(rb.body_id)

    def _remove_mesh(w, eid, rm):
        r = w.resources.get("renderer")
        if r is not None and rm.handle >= 0:
            r.remove_mesh(rm.handle)

    world.on_remove[RigidBody].append(_remove_body)
    world.on_remove[RenderMesh].append(_remove_mesh)
    return world


def release(world: World) -> None:
    """Remove every entity and disconnect pybullet."""
    world.clear()
    ph = world.resources.get("physics")
    if ph is not None:
        ph.release()


def reset(world: World) -> None:
    """Remove every entity (bodies and GPU meshes with them), queued events, schedule and ghost groups,
    then :meth:`Physics.reset` (pybullet's resetSimulation: collision shapes freed too).

    The ground plane belongs to :class:`Physics`, not to an entity; it is re-created by the reset.
    """
    world.clear()
    world.resources["schedule"].clear()
    world.resources["ghosts"].clear()
    world.resources["body_entity"].clear()
    world.resources.get("grace", {}).clear()
    world.resources.get("fracture_budget_warned", set()).clear()
    ph = world.resources.get("physics")
    if ph is not None and ph.client is not None:
        ph.reset()  # frees the collision shapes pybullet keeps after removeBody (no growth over many resets)


def shape_mesh(shape: Shape) -> trimesh.Trimesh:
    """The entity's geometry as a trimesh (body frame), built from ``shape.vertices``/``faces`` on
    first use and kept in ``shape.mesh``."""
    if shape.mesh is None:
        shape.mesh = trimesh.Trimesh(shape.vertices, shape.faces, process=False, validate=False)
    return shape.mesh


def _as_quat(orientation) -> np.ndarray:
    if orientation is None:
        return np.array([0.0, 0.0, 0.0, 1.0])
    q = np.asarray(orientation, dtype=np.float64).reshape(4)
    return q / np.linalg.norm(q)


def _hull(vertices: np.ndarray) -> np.ndarray:
    from fracture.finish import capped_hull_vertices

    return capped_hull_vertices(vertices)


def _precompute(mesh, method: str, name: str) -> None:
    """Fracture preparation at load time (``fracture.precompute``), so the break frame does not pay it.
    A mesh that cannot be prepared is only logged here: its break will fail and leave it intact."""
    import logging

    import fracture

    try:
        fracture.precompute(mesh, method)
        if method == "volume":
            mesh.is_convex  # noqa: B018 - trimesh caches it; the break's cost model reads it (~1 ms)
    except Exception as exc:  # noqa: BLE001 - reported at break time again
        logging.getLogger("game.scene").debug("precompute of %s failed: %s", name, exc)


def spawn_body(world: World, mesh: trimesh.Trimesh, position, orientation=None, density: float = 500.0,
               destructible=None, name: str = "", kind: str = "mesh", color=(0.75, 0.72, 0.68),
               velocity=(0, 0, 0), angular_velocity=(0, 0, 0), static: bool = False, friction: float = 0.6,
               restitution: float = 0.05, interior=None, uv=None) -> int:
    """Spawn a rigid body from a closed mesh; returns the entity.

    The mesh is recentred to its centre of mass (``position`` is where that
    centre goes, in world space), the collider is its convex hull, mass =
    ``density`` x volume, inertia from the mesh. ``destructible``: None (not
    breakable), True (a default :class:`Destructible` with this density) or a
    :class:`Destructible`.
    """
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    vol, com, inertia = mass_properties_batch([v], [f])
    vol, com, inertia = float(vol[0]), com[0], inertia[0]
    if not np.isfinite(vol) or vol <= 0:
        raise ValueError(f"mesh {name or kind!r} has no positive volume ({vol}); is it closed and outward-wound?")
    local = trimesh.Trimesh(v - com, f, process=False)
    hull = _hull(local.vertices)
    mass = 0.0 if static else density * vol
    q = _as_quat(orientation)
    pos = np.asarray(position, dtype=np.float64).reshape(3)
    ph: Physics = world.resources["physics"]
    body = ph.add_hull(hull, mass, inertia * density, pos, q, velocity, angular_velocity, friction, restitution)
    comps = [
        Transform(pos.copy(), q.copy(), pos.copy(), q.copy()),
        Velocity(np.asarray(velocity, dtype=np.float64).copy(), np.asarray(angular_velocity, dtype=np.float64).copy()),
        Shape(np.asarray(local.vertices), np.asarray(local.faces), None if interior is None else np.asarray(interior, bool),
              uv, hull, kind, tuple(color), mesh=local),
        RigidBody(body, mass, density, friction, restitution),
        Name(name),
    ]
    if destructible is True:
        comps.append(Destructible(density=density))
    elif isinstance(destructible, Destructible):
        destructible.density = density
        comps.append(destructible)
    if destructible is True or isinstance(destructible, Destructible):
        _precompute(local, comps[-1].method, name or kind)
    renderer = world.resources.get("renderer")
    if renderer is not None:
        h = renderer.add_mesh(vertices=local.vertices, faces=local.faces, interior=comps[2].interior, uv=uv,
                              color=np.asarray(color, dtype=np.float64))
        comps.append(RenderMesh(h, len(f), len(v)))
    eid = world.spawn(*comps)
    world.resources["body_entity"][body] = eid
    clock = world.resources.get("clock")
    world.resources.setdefault("grace", {})[eid] = (clock.time if clock else 0.0) + \
        float(world.resources["settings"].get("break_grace_s", 0.1))
    return eid


_sphere_cache: dict[float, trimesh.Trimesh] = {}


def spawn_projectile(world: World, position, velocity, radius: float = 0.1, mass: float = 2.0,
                     color=(0.2, 0.2, 0.22), name: str = "projectile") -> int:
    """A sphere body shot with ``velocity`` (m/s)."""
    from fracture.shapes import sphere

    r = float(radius)
    mesh = _sphere_cache.get(r)
    if mesh is None:
        mesh = _sphere_cache[r] = sphere(r)
    pos = np.asarray(position, dtype=np.float64).reshape(3)
    vel = np.asarray(velocity, dtype=np.float64).reshape(3)
    ph: Physics = world.resources["physics"]
    body = ph.add_sphere(r, float(mass), pos, vel)
    clock = world.resources.get("clock")
    q = np.array([0.0, 0.0, 0.0, 1.0])
    comps = [
        Transform(pos.copy(), q.copy(), pos.copy(), q.copy()),
        Velocity(vel.copy(), np.zeros(3)),
        Shape(np.asarray(mesh.vertices), np.asarray(mesh.faces), None, None, None, "sphere", tuple(color), mesh=mesh),
        RigidBody(body, float(mass), float(mass) / (4.0 / 3.0 * np.pi * r ** 3), 0.6, 0.1),
        Projectile(r, float(mass), clock.time if clock else 0.0),
        Name(name),
    ]
    renderer = world.resources.get("renderer")
    if renderer is not None:
        h = renderer.add_mesh(vertices=mesh.vertices, faces=mesh.faces, interior=None, uv=None,
                              color=np.asarray(color, dtype=np.float64))
        comps.append(RenderMesh(h, len(mesh.faces), len(mesh.vertices)))
    eid = world.spawn(*comps)
    world.resources["body_entity"][body] = eid
    return eid


def find_entity(world: World, name: str) -> int | None:
    """The first live entity named ``name`` (None if there is none)."""
    for eid, n in world.query(Name):
        if n.value == name:
            return eid
    return None


def release_max_speed(shape, seeds: int, method: str = "surface", seed: int = 0, seconds: float = 1.0,
                      settings: dict | None = None) -> float:
    """Largest fragment speed (m/s) ``seconds`` after breaking ``shape`` at rest, gravity off, no impulse.

    ``shape`` is a name for :func:`fracture.shapes.by_name` or a trimesh. This
    measures how much the fragments push each other apart by themselves
    (thesis 6.3: overlapping colliders "explode"); ideally 0.
    """
    from fracture.shapes import by_name

    from .events import BreakRequest
    from .loop import Game

    mesh = by_name(shape) if isinstance(shape, str) else shape
    world = make_world(renderer=None, gravity=False, seed=seed,
                       settings={"rest_despawn_s": None, **(settings or {})})
    try:
        eid = spawn_body(world, mesh, (0.0, 5.0, 0.0), destructible=Destructible(seeds=int(seeds), method=method),
                         name=str(shape) if isinstance(shape, str) else "mesh")
        world.events.post(BreakRequest(eid, reason="release_max_speed"))
        game = Game(world)
        game.frame(0.0)  # the break happens here, before any step touches the fragments
        if world.alive(eid):
            raise RuntimeError(f"{shape!r} did not break with {seeds} seeds ({method})")
        game.run_for(seconds)
        from .components import FragmentOf

        speeds = [np.linalg.norm(v.linear) for e, v, _ in world.query(Velocity, FragmentOf)]
        return float(max(speeds)) if speeds else 0.0
    finally:
        release(world)
