"""Building worlds: make_world, the one spawn path (objects, projectiles, batches), reset, release."""
import numpy as np
import pytest
import trimesh

import fracture
from game.components import (BreakGrace, Destructible, Name, Projectile, RenderMesh, RigidBody, Shape, Transform,
                             Velocity)
from game.scene import (NewBody, find_entity, make_world, release, reset, shape_mesh, spawn_body, spawn_bodies,
                        spawn_projectile)
from conftest import FakeRenderer


@pytest.fixture
def world():
    w = make_world(renderer=FakeRenderer())
    yield w
    release(w)


def test_make_world_fills_the_resources(world):
    res = world.resources
    assert res.physics.body_count() == 1                       # the ground plane
    assert res.clock.time == 0.0 and res.clock.step == res.physics.step_size
    assert not res.breaks and not res.body_entity and not res.script.schedule
    a, b = make_world(seed=7), make_world(seed=7)
    try:
        assert a.resources.rng.integers(1 << 30) == b.resources.rng.integers(1 << 30)   # seeded
    finally:
        release(a)
        release(b)


def test_spawn_body_places_the_centre_of_mass_with_mass_from_density(world):
    mesh = trimesh.creation.box(extents=(1.0, 0.5, 2.0))
    mesh.apply_translation((3.0, 0.0, 0.0))                    # the mesh's own origin is not its centre
    e = spawn_body(world, mesh, (0.0, 2.0, 0.0), density=400.0, name="box", color=(0.1, 0.2, 0.3))
    rb, tr, sh = world.get(e, RigidBody), world.get(e, Transform), world.get(e, Shape)
    assert rb.mass == pytest.approx(400.0 * 1.0) and rb.density == 400.0
    assert np.allclose(tr.position, (0.0, 2.0, 0.0))
    assert np.allclose(sh.vertices.mean(axis=0), 0.0, atol=1e-12)   # body frame: centre of mass at the origin
    assert shape_mesh(sh).volume == pytest.approx(1.0)
    assert sh.color == (0.1, 0.2, 0.3) and sh.kind == "mesh"
    assert world.resources.body_entity[rb.body_id] == e and find_entity(world, "box") == e
    assert world.has(e, RenderMesh) and world.get(e, BreakGrace).until > world.resources.clock.time
    pos, _, _, _ = world.resources.physics.read_states([rb.body_id])
    assert np.allclose(pos[0], (0.0, 2.0, 0.0))


def test_static_and_destructible_bodies(world):
    s = spawn_body(world, fracture.cube(1.0), (0.0, 0.5, 0.0), static=True)
    assert world.get(s, RigidBody).mass == 0.0 and not world.has(s, Destructible)
    d = spawn_body(world, fracture.cube(1.0), (3.0, 0.5, 0.0), density=250.0, destructible=True)
    assert world.get(d, Destructible).density == 250.0
    spec = Destructible(seeds=7, density=1.0)
    e = spawn_body(world, fracture.cube(1.0), (6.0, 0.5, 0.0), density=300.0, destructible=spec)
    assert world.get(e, Destructible) is spec and spec.density == 300.0


def test_a_mesh_without_volume_is_refused(world):
    flat = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [[0, 1, 2], [1, 3, 2]], process=False)
    n = world.resources.physics.body_count()
    with pytest.raises(ValueError, match="no positive volume"):
        spawn_body(world, flat, (0, 1, 0), name="flat")
    assert world.resources.physics.body_count() == n and world.entity_count == 0


def test_spawn_projectile_is_a_moving_sphere(world):
    e = spawn_projectile(world, (0.0, 1.0, 4.0), (0.0, 0.0, -10.0), radius=0.2, mass=3.0)
    rb, pr = world.get(e, RigidBody), world.get(e, Projectile)
    assert rb.mass == 3.0 and (pr.radius, pr.mass) == (0.2, 3.0)
    assert rb.density == pytest.approx(3.0 / (4.0 / 3.0 * np.pi * 0.2 ** 3))
    assert world.get(e, Shape).kind == "sphere" and world.get(e, Name).value == "projectile"
    _, _, lin, _ = world.resources.physics.read_states([rb.body_id])
    assert np.allclose(lin[0], (0.0, 0.0, -10.0)) and np.allclose(world.get(e, Velocity).linear, lin[0])


def test_preloaded_projectiles_are_packed_by_radius_once(world):
    from game.scene import preload_projectiles

    preload_projectiles(world, [0.1, 0.2, 0.1])
    assert world.resources.renderer.preloaded == [("sphere", 0.1), ("sphere", 0.2)]
    assert world.entity_count == 0 and world.resources.renderer.n == 0      # nothing spawned
    bare = make_world()
    try:
        preload_projectiles(bare, [0.1])                                    # no renderer: the sphere only
    finally:
        release(bare)


def test_spawn_bodies_batch_shares_one_upload_and_conserves_momentum(world):
    cube = fracture.cube(0.5)
    vol, _, inertia = fracture.mass_properties_batch([cube.vertices], [cube.faces])
    bodies = [NewBody(np.asarray(cube.vertices), np.asarray(cube.faces), np.asarray(cube.vertices), 2.0,
                      inertia[0] * 2.0 / vol[0], np.array([i * 1.0, 2.0, 0.0]), np.array([1.0, 0.0, i * 1.0]),
                      name=f"b{i}") for i in range(3)]
    ents = spawn_bodies(world, bodies, friction=0.5, restitution=0.0, kind="fragment", color=(1.0, 0.0, 0.0))
    assert world.resources.renderer.batches == [3]
    assert [world.get(e, Name).value for e in ents] == ["b0", "b1", "b2"]
    p = sum(world.get(e, RigidBody).mass * world.get(e, Velocity).linear for e in ents)
    assert np.allclose(p, 2.0 * np.array([3.0, 0.0, 3.0]))
    ids = [world.get(e, RigidBody).body_id for e in ents]
    _, _, lin, _ = world.resources.physics.read_states(ids)
    assert np.allclose(lin, [b.velocity for b in bodies])


def test_despawn_and_reset_return_every_count_to_its_start(world):
    ph, r = world.resources.physics, world.resources.renderer
    start = (ph.body_count(), len(r.live), world.entity_count)
    e = spawn_body(world, fracture.cube(0.5), (0, 1, 0), destructible=True)
    spawn_projectile(world, (0, 3, 0), (0, 0, 0))
    world.resources.script.add(5.0, lambda w: None)
    world.resources.breaking.budget_warned.add(e)
    world.despawn(e)
    world.flush()
    assert (ph.body_count(), len(r.live), world.entity_count) == (start[0] + 1, start[1] + 1, 1)
    reset(world)
    assert (ph.body_count(), len(r.live), world.entity_count) == start
    res = world.resources
    assert not res.script.schedule and not res.breaking.budget_warned and not res.body_entity
    assert not res.ghosts.groups and not res.detection.baseline


def test_release_disconnects(world):
    spawn_body(world, fracture.cube(0.5), (0, 1, 0))
    release(world)
    assert world.entity_count == 0 and world.resources.physics.client is None
    release(world)                                               # twice is once
