"""pybullet wrapper: resting, rolling, removal, state reads, contacts (physics-only, no GL)."""
import os

import numpy as np
import pytest
import trimesh

from fracture import cube, sphere
from game.components import RigidBody, Transform, Velocity
from game.loop import Game
from fracture import mass_properties_batch
from game.physics import ALL_MASK, DEFAULT_GROUP, Physics
from game.scene import make_world, release, reset, spawn_body, spawn_projectile


@pytest.fixture
def world():
    w = make_world()
    yield w
    release(w)


def test_dropped_cube_comes_to_rest_on_the_ground(world):
    e = spawn_body(world, cube(0.5), (0.0, 2.0, 0.0), density=500)
    Game(world).run_for(2.0)
    tr = world.get(e, Transform)
    assert abs(tr.position[1] - 0.25) < 1e-3
    assert np.linalg.norm(world.get(e, Velocity).linear) < 0.05


def test_sphere_rolls_off_a_slope(world):
    angle = np.radians(20)
    q = np.array([0.0, 0.0, np.sin(angle / 2), np.cos(angle / 2)])  # about +Z: slope descends toward -X
    slope = trimesh.creation.box(extents=(4.0, 0.2, 2.0))
    spawn_body(world, slope, (0.0, 1.0, 0.0), orientation=q, static=True)
    e = spawn_projectile(world, (1.0, 1.0 + np.tan(angle) * 1.0 + 0.25, 0.0), (0, 0, 0), radius=0.1, mass=1.0)
    Game(world).run_for(2.5)
    end = world.get(e, Transform).position
    assert end[0] < -2.0, "rolled down the slope toward -X and off its end"
    assert end[1] < 0.2, "and fell to the ground"
    assert end[1] > 0.0


@pytest.mark.parametrize("rolling_friction, stops", [(None, True), (0.0, False)])
def test_a_spent_ball_stops_rolling_and_spinning(rolling_friction, stops):
    """Rolling resistance (the rolling_friction setting) stops a ball on the ground, rolling or spinning in
    place (its contact patch turning about the vertical); without it, it rolls and spins on."""
    settings = {} if rolling_friction is None else {"rolling_friction": rolling_friction}
    w = make_world(settings=settings)
    try:
        roll = spawn_projectile(w, (0.0, 0.1, 0.0), (3.0, 0.0, 0.0), radius=0.1, mass=2.0)
        spin = spawn_projectile(w, (0.0, 0.1, 5.0), (0.0, 0.0, 0.0), radius=0.1, mass=2.0)
        w.resources.physics.client.resetBaseVelocity(w.get(spin, RigidBody).body_id, [0, 0, 0], [0, 10.0, 0])
        Game(w).run_for(3.0)
        v, s = w.get(roll, Velocity), w.get(spin, Velocity)
        if stops:
            assert np.linalg.norm(v.linear) < 0.05 and np.linalg.norm(v.angular) < 0.5
            assert np.linalg.norm(s.angular) < 0.5
            assert w.get(roll, Transform).position[0] > 1.0, "it rolled before it stopped"
        else:
            assert np.linalg.norm(v.linear) > 0.8
            assert np.linalg.norm(s.angular) > 2.0
    finally:
        release(w)


def test_bodies_are_removed_cleanly(world):
    ph = world.resources.physics
    start = ph.body_count()
    es = [spawn_body(world, cube(0.3), (i, 1.0, 0.0)) for i in range(5)]
    for i in range(3):
        spawn_projectile(world, (i, 3.0, 0.0), (0, 0, 1))
    Game(world).run(5)
    assert ph.body_count() == start + 8
    for e in es[:2]:
        world.despawn(e)
    world.flush()
    assert ph.body_count() == start + 6
    reset(world)
    assert ph.body_count() == start
    assert world.entity_count == 0


def test_orientation_round_trips_through_principal_axes(world):
    # an asymmetric solid: its inertia tensor is not diagonal in the mesh frame
    mesh = trimesh.convex.convex_hull(np.array([[0, 0, 0], [1.0, 0.1, 0], [0.2, 0.7, 0.1], [0.1, 0.2, 0.5], [0.6, 0.5, 0.4]]))
    q = np.array([0.2, 0.3, -0.1, 0.9]) / np.linalg.norm([0.2, 0.3, -0.1, 0.9])
    e = spawn_body(world, mesh, (0.0, 3.0, 0.0), orientation=q)
    ph = world.resources.physics
    rb_id = world.get(e, RigidBody).body_id
    pos, orn, lin, ang = ph.read_states([rb_id])
    assert np.allclose(pos[0], (0, 3, 0), atol=1e-9)
    assert abs(abs(np.dot(orn[0], q)) - 1.0) < 1e-9


def test_mass_properties_batch_matches_trimesh():
    meshes = [cube(0.7), trimesh.creation.cylinder(0.3, 1.2, sections=24), sphere(0.4)]
    for m in meshes:
        m.apply_translation([0.3, -0.2, 0.5])
    V, C, I = mass_properties_batch([m.vertices for m in meshes], [m.faces for m in meshes])
    for k, m in enumerate(meshes):
        assert V[k] == pytest.approx(m.volume, rel=1e-9)
        assert np.allclose(C[k], m.center_mass, atol=1e-9)
        assert np.allclose(I[k], m.moment_inertia / m.density, atol=1e-9)


def test_contacts_report_impulses(world):
    spawn_body(world, cube(0.5), (0.0, 0.3, 0.0))
    ph = world.resources.physics
    for _ in range(30):
        ph.step()
    cs = ph.contacts()
    assert cs and all(len(c) == 5 for c in cs)
    total = sum(c[4] for c in cs)
    weight = 500 * 0.125 * 9.81 / 240
    assert total == pytest.approx(weight, rel=0.2)
    assert all(abs(c[3][1]) > 0.99 for c in cs)  # normals along Y


def test_physics_setup():
    ph = Physics()
    try:
        assert ph.body_count() == 1  # the ground plane
        assert ph.gravity == (0.0, -9.81, 0.0)
        info = ph.client.getPhysicsEngineParameters()
        assert info["fixedTimeStep"] == pytest.approx(1 / 240)
    finally:
        ph.release()


def test_physics_reset_recreates_the_world():
    ph = Physics()
    try:
        for i in range(20):
            ph.add_hull(cube(0.3).vertices, 1.0, None, (0.0, 1.0 + i, 0.0))
        ph.reset()
        assert ph.body_count() == 1 and ph.dynamic_count() == 0
        info = ph.client.getPhysicsEngineParameters()
        assert info["fixedTimeStep"] == pytest.approx(1 / 240)
        b = ph.add_hull(cube(0.5).vertices - 0.0, 1.0, None, (0.0, 1.0, 0.0))
        for _ in range(480):
            ph.step()
        pos, _, _, _ = ph.read_states([b])
        assert abs(pos[0][1] - 0.25) < 1e-2  # gravity and ground are back
    finally:
        ph.release()


def test_add_hulls_matches_add_hull():
    meshes = [cube(0.4), trimesh.convex.convex_hull(np.array([[0, 0, 0], [1.0, 0.1, 0], [0.2, 0.7, 0.1], [0.1, 0.2, 0.5]]))]
    V, C, I = mass_properties_batch([m.vertices for m in meshes], [m.faces for m in meshes])
    ph = Physics(gravity=False)
    try:
        pieces = [m.vertices - C[k] for k, m in enumerate(meshes)]
        q = np.array([0.1, 0.2, 0.3, 0.927]); q /= np.linalg.norm(q)
        ids = ph.add_hulls(pieces, V * 500, I * 500, [(0, 2, 0), (3, 2, 0)], q, [(1, 0, 0), (0, 1, 0)], (0, 0, 0.5))
        ref = [ph.add_hull(pieces[k], V[k] * 500, I[k] * 500, (k * 3.0, 6, 0), q, [(1, 0, 0), (0, 1, 0)][k], (0, 0, 0.5))
               for k in range(2)]
        p1, o1, l1, a1 = ph.read_states(ids)
        p2, o2, l2, a2 = ph.read_states(ref)
        assert np.allclose(abs(np.einsum("ij,ij->i", o1, o2)), 1.0, atol=1e-9)
        assert np.allclose(l1, l2) and np.allclose(a1, a2)
        for a, b in zip(ids, ref):
            assert ph.client.getDynamicsInfo(a, -1)[2] == pytest.approx(ph.client.getDynamicsInfo(b, -1)[2])
    finally:
        ph.release()


def _island(n=12, seed=3):
    """Pieces of ``n`` Voronoi cells of a cylinder: per cell (H, 3) relative to its centre, the centres,
    the island's mass, centre and a non-diagonal inertia."""
    import fracture

    frags = fracture.fracture_mesh(fracture.cylinder(), 30, "volume", seed=seed)[:n]
    cents = np.array([np.asarray(f.hull_vertices).mean(0) for f in frags])
    pieces = [np.asarray(f.hull_vertices) - c for f, c in zip(frags, cents)]
    com = cents.mean(0)
    inertia = np.array([[3.0, 0.4, 0.2], [0.4, 2.0, 0.1], [0.2, 0.1, 1.0]])
    return pieces, cents, 5.0, com, inertia


def _distances(ph, body, at, probes):
    import pybullet as pb

    ball = ph.client.createCollisionShape(pb.GEOM_SPHERE, radius=0.01)
    return np.array([min(c[8] for c in ph.client.getClosestPoints(bodyA=body, bodyB=-1, distance=5.0,
                                                                  collisionShapeB=ball,
                                                                  collisionShapePositionB=(q + at).tolist()))
                     for q in probes])


@pytest.mark.parametrize("mass", [5.0, 0.0])
def test_a_compound_made_ahead_is_the_collider_add_hulls_makes(mass):
    """Both ways of making an island's collider ahead of its body (its members' texts in the parent's frame,
    moved by the shape's collision frame; or a file of its points) give the collider add_hulls makes itself:
    the same distances from probe points, the same pose and mass; no file is left behind."""
    from game.colliders import obj_chunks

    pieces, cents, _, com, inertia = _island()
    island = [h + c - com for h, c in zip(pieces, cents)]
    probes = np.random.default_rng(0).uniform(-0.7, 0.7, (30, 3))
    ph = Physics(gravity=False)
    try:
        ref = ph.add_hulls([island], [mass], [inertia], [(0, 1, 0)])[0]
        text = "".join(obj_chunks(pieces, cents))
        s1 = ph.compound_shape_from_text(text, mass, inertia, com)
        s2 = ph.compound_shape(ph.compound_file(island, mass, inertia))
        a = ph.add_hulls([island], [mass], [inertia], [(0, 1, 4)], shapes=[s1])[0]
        b = ph.add_hulls([island], [mass], [inertia], [(0, 1, 8)], shapes=[s2])[0]
        d0 = _distances(ph, ref, np.array([0, 1, 0]), probes)
        assert np.abs(_distances(ph, a, np.array([0, 1, 4]), probes) - d0).max() < 1e-4
        assert np.abs(_distances(ph, b, np.array([0, 1, 8]), probes) - d0).max() < 1e-6
        for body in (a, b):
            assert ph.client.getBasePositionAndOrientation(body)[1] == pytest.approx(
                ph.client.getBasePositionAndOrientation(ref)[1], abs=1e-12)
            assert ph.client.getDynamicsInfo(body, -1)[0] == pytest.approx(mass)
        assert os.listdir(ph._tmpdir) == []          # each file went once its shape was made
        s3 = ph.compound_shape(ph.compound_file(island, mass, inertia))
        ph.free_shape(s3)                             # a shape no body took: freed, its file gone
        assert os.listdir(ph._tmpdir) == []
    finally:
        ph.release()


def test_pybullets_own_renderer_is_unloaded():
    """We draw with moderngl; pybullet's TinyRenderer would convert a visual shape for every new body
    (and parse a compound's file a second time for it)."""
    import pybullet as pb
    from pybullet_utils import bullet_client

    raw = bullet_client.BulletClient(connection_mode=pb.DIRECT)    # pybullet as it comes: it has one
    ph = Physics(gravity=False)
    try:
        shape = raw.createCollisionShape(pb.GEOM_MESH, vertices=cube(0.3).vertices.tolist())
        assert len(raw.getVisualShapeData(raw.createMultiBody(1.0, shape))) == 1
        body = ph.add_hull(cube(0.3).vertices, 1.0)
        with pytest.raises(pb.error):                                # ours has none to ask
            ph.client.getVisualShapeData(body)
    finally:
        raw.disconnect()
        ph.release()


def test_add_hulls_bodies_keep_their_mass_and_fall():
    """Fragment bodies use maximal coordinates (btRigidBody): mass and inertia survive changeDynamics."""
    ph = Physics()
    try:
        assert ph.maximal == 1
        m = cube(0.2)
        V, C, I = mass_properties_batch([m.vertices], [m.faces])
        ids = ph.add_hulls([m.vertices - C[0]] * 3, V.repeat(3) * 500, I.repeat(3, axis=0) * 500,
                           [(0, 2, 0), (1, 2, 0), (2, 2, 0)])
        for b in ids:
            info = ph.client.getDynamicsInfo(b, -1)
            assert info[0] == pytest.approx(V[0] * 500)
            assert np.allclose(info[2], np.diag(I[0]) * 500)
        for _ in range(240):
            ph.step()
        pos, _, _, _ = ph.read_states(ids)
        assert np.all(np.isfinite(pos)) and np.allclose(pos[:, 1], 0.1, atol=5e-3)   # landed on the ground
    finally:
        ph.release()


def test_removing_a_support_wakes_what_slept_on_it():
    """Bullet leaves a sleeping body where it is when the body under it goes; remove() wakes it."""
    ph = Physics()
    try:
        m = cube(0.5)
        under = ph.add_hull(m.vertices, 1.0, None, (0.0, 0.25, 0.0))
        top = ph.add_hull(m.vertices, 1.0, None, (0.0, 0.75, 0.0))
        far = ph.add_hull(m.vertices, 1.0, None, (3.0, 0.25, 0.0))
        for _ in range(240 * 4):                  # 4 s: both stacks fall asleep (2 s below threshold)
            ph.step()
        y_far = ph.client.getBasePositionAndOrientation(far)[0][1]
        ph.remove(under)
        for _ in range(240):
            ph.step()
        assert abs(ph.client.getBasePositionAndOrientation(top)[0][1] - 0.25) < 0.01   # it fell onto the ground
        assert ph.client.getBasePositionAndOrientation(far)[0][1] == y_far             # untouched, still asleep
    finally:
        ph.release()


def test_a_frozen_body_is_static_until_thawed_with_its_mass_and_inertia_back():
    ph = Physics()
    try:
        m = cube(0.4)
        b = ph.add_hull(m.vertices, 3.0, None, (0.0, 1.0, 0.0))          # in the air
        before = ph.client.getDynamicsInfo(b, -1)
        ph.freeze([b])
        assert ph.is_frozen(b) and ph.frozen_count == 1
        for _ in range(120):
            ph.step()
        assert ph.client.getBasePositionAndOrientation(b)[0][1] == pytest.approx(1.0, abs=1e-9)  # gravity: nothing
        assert ph.client.getDynamicsInfo(b, -1)[0] == 0.0
        ph.thaw([b])
        after = ph.client.getDynamicsInfo(b, -1)
        assert not ph.is_frozen(b) and after[0] == before[0] and np.allclose(after[2], before[2])
        for _ in range(240):
            ph.step()
        assert ph.client.getBasePositionAndOrientation(b)[0][1] == pytest.approx(0.2, abs=5e-3)  # fell and landed
    finally:
        ph.release()


def test_frozen_touching_counts_boxes_and_a_slow_box_only_what_lies_above_it():
    ph = Physics(gravity=False)
    try:
        m = cube(0.5)
        low = ph.add_hull(m.vertices, 1.0, None, (0.0, 0.25, 0.0))
        high = ph.add_hull(m.vertices, 1.0, None, (0.0, 0.75, 0.0))
        far = ph.add_hull(m.vertices, 1.0, None, (5.0, 0.25, 0.0))
        ph.freeze([low, high, far])
        lo, hi = np.array([[-0.3, 0.2, -0.3]]), np.array([[0.3, 0.6, 0.3]])    # a box around low's top
        assert sorted(ph.frozen_touching(lo, hi)) == sorted([low, high])
        assert ph.frozen_touching(lo, hi, above=[False]) == [high]
        assert ph.frozen_touching(lo, hi, above=[True]) != [] and far not in ph.frozen_touching(lo, hi)
        ph.remove(far)
        assert ph.frozen_count == 2 and far not in ph.frozen_touching(lo + 5.0, hi + 5.0)
    finally:
        ph.release()


def test_removing_a_support_thaws_what_was_frozen_on_it():
    ph = Physics()
    try:
        m = cube(0.5)
        under = ph.add_hull(m.vertices, 1.0, None, (0.0, 0.25, 0.0))
        top = ph.add_hull(m.vertices, 1.0, None, (0.0, 0.75, 0.0))
        for _ in range(240):
            ph.step()
        ph.freeze([under, top])
        ph.remove(under)
        assert not ph.is_frozen(top)
        for _ in range(240):
            ph.step()
        assert abs(ph.client.getBasePositionAndOrientation(top)[0][1] - 0.25) < 0.01   # it fell onto the ground
    finally:
        ph.release()


def test_setting_a_frozen_bodys_velocity_thaws_it():
    ph = Physics(gravity=False)
    try:
        b = ph.add_hull(cube(0.5).vertices, 1.0, None, (0.0, 1.0, 0.0))
        ph.freeze([b])
        ph.set_velocity(b, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        for _ in range(240):
            ph.step()
        assert ph.client.getBasePositionAndOrientation(b)[0][0] == pytest.approx(1.0, abs=1e-3)
    finally:
        ph.release()


def test_frozen_bodies_leave_the_broadphase_to_each_other_and_keep_ghost_siblings_apart():
    """Frozen: in Bullet's static group (no pairs among frozen bodies, none with the ground), still met by
    awake bodies; a frozen ghost keeps ignoring its siblings; thawed, each body gets its own filter back."""
    ph = Physics()
    try:
        m = cube(0.5)
        a = ph.add_hull(m.vertices, 1.0, None, (0.0, 0.25, 0.0))
        b = ph.add_hull(m.vertices, 1.0, None, (0.5, 0.25, 0.0))        # touching a
        group, mask = Physics.ghost_filter(3)
        g = ph.add_hull(m.vertices, 1.0, None, (0.0, 0.75, 0.0))        # resting on a, a ghost of bit 3
        ph.set_filter(g, group, mask)
        ph.set_filter(a, group, mask)
        for _ in range(10):
            ph.step()
        ph.freeze([a, b])
        ph.step()
        pairs = {tuple(sorted((c[1], c[2]))) for c in ph.client.getContactPoints()}
        assert (0, b) not in pairs                                         # frozen b and the ground: no pair
        assert (min(a, g), max(a, g)) not in pairs                         # ghost siblings: still apart
        ph.set_filter(a, DEFAULT_GROUP, ALL_MASK)                          # a's ghost bit goes (frozen: static)
        ph.step()
        pairs = {tuple(sorted((c[1], c[2]))) for c in ph.client.getContactPoints()}
        assert (min(a, b), max(a, b)) not in pairs and (0, a) not in pairs  # two frozen bodies: no pair
        assert (min(a, g), max(a, g)) in pairs                             # an awake body meets a frozen one
        ph.set_filter(a, group, mask)
        ph.thaw([a, b])
        ph.step()
        pairs = {tuple(sorted((c[1], c[2]))) for c in ph.client.getContactPoints()}
        assert (min(a, b), max(a, b)) in pairs and (0, b) in pairs and (min(a, g), max(a, g)) not in pairs
    finally:
        ph.release()


def test_a_world_asleep_in_bullet_runs_no_step_until_something_changes(monkeypatch):
    """Destructible bodies are not frozen but put to Bullet's sleep; once everything sleeps and nothing
    changed since the last step, no step is run; a projectile fired at them changes that, and they move."""
    from game.components import Destructible, Transform

    w = make_world(renderer=None, settings={"rest_despawn_s": None})
    try:
        e = spawn_body(w, cube(0.3), (0.0, 0.15, 0.0), destructible=Destructible(seeds=10, threshold=1e9))
        other = spawn_body(w, cube(0.3), (0.3, 0.15, 0.0), destructible=Destructible(seeds=10, threshold=1e9))
        g = Game(w)
        g.run_for(2.0)
        ph = w.resources.physics
        assert not any(ph.is_frozen(w.get(x, RigidBody).body_id) for x in (e, other))
        calls = []
        real = ph.client.stepSimulation
        monkeypatch.setattr(ph.client, "stepSimulation", lambda: (calls.append(1), real())[1])
        steps = ph.steps
        g.run(10)
        assert calls == [] and ph.steps == steps + 10 * 4             # asleep: counted, not run
        start = w.get(e, Transform).position.copy()
        spawn_projectile(w, (0.0, 0.15, 2.0), (0.0, 0.0, -15.0), 0.08, 2.0)
        g.run(30)
        assert len(calls) == 30 * 4                                   # a new body: every step runs again
        assert np.linalg.norm(w.get(e, Transform).position - start) > 0.01   # and what it hit moved
    finally:
        release(w)


def test_a_world_of_frozen_bodies_runs_no_step_until_something_moves(monkeypatch):
    w = make_world(renderer=None, settings={"rest_despawn_s": None})
    try:
        e = spawn_body(w, cube(0.3), (0.0, 0.15, 0.0))
        g = Game(w)
        g.run_for(1.5)
        ph = w.resources.physics
        assert ph.is_frozen(w.get(e, RigidBody).body_id)
        calls = []
        real = ph.client.stepSimulation
        monkeypatch.setattr(ph.client, "stepSimulation", lambda: (calls.append(1), real())[1])
        steps = ph.steps
        g.run(10)
        assert calls == [] and ph.steps == steps + 10 * 4             # counted, not run
        spawn_projectile(w, (0.0, 0.15, 2.0), (0.0, 0.0, -15.0), 0.08, 2.0)
        g.run(30)
        assert len(calls) == 30 * 4                                   # a moving body: every step runs again
        assert not ph.is_frozen(w.get(e, RigidBody).body_id)           # and it thawed what it hit
    finally:
        release(w)
