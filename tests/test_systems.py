"""Each system's ``run(world, frame)`` on a tiny world, called directly (no loop)."""
import logging

import numpy as np
import pytest

import fracture
from game.components import (BreakGrace, Destructible, FragmentOf, Island, Projectile, RenderMesh, RigidBody, Transform,
                             Velocity)
from game.events import BreakRequest, Contact
from game.loop import Frame
from game.scene import make_world, release, spawn_body, spawn_projectile
from game.systems import break_detection, breaking, cleanup, ghosts, physics, render, script


@pytest.fixture
def world():
    w = make_world()
    yield w
    release(w)


def advance(world, steps=4):
    """The frame the loop would make for ``steps`` physics steps (clock advanced)."""
    clock = world.resources.clock
    n = clock.advance(steps * clock.step)
    return Frame(delta=n * clock.step, steps=n, alpha=clock.alpha, index=0, time=clock.time, step=clock.step)


def test_script_runs_due_entries_in_time_order_and_keeps_the_rest(world, caplog):
    seen = []
    sc = world.resources.script
    sc.add(0.02, lambda w: seen.append("b"))
    sc.add(0.01, lambda w: seen.append("a"))
    sc.add(0.01, lambda w: 1 / 0)
    sc.add(0.01, BreakRequest(5))
    sc.add(1.0, lambda w: seen.append("late"))
    with caplog.at_level(logging.WARNING, "game.systems.script"):
        script.run(world, advance(world, 6))            # t = 0.025
    assert seen == ["a", "b"] and len(sc.schedule) == 1
    assert len([r for r in caplog.records if "ZeroDivisionError" in r.getMessage()]) == 1
    world.events.deliver()
    assert world.events.read(BreakRequest) == [BreakRequest(5)]


def test_physics_steps_moves_bodies_and_posts_contacts_of_destructibles_only(world):
    plain = spawn_body(world, fracture.cube(0.5), (0.0, 0.25, 0.0))
    target = spawn_body(world, fracture.cube(0.5), (2.0, 0.25, 0.0), destructible=True)
    ball = spawn_projectile(world, (4.0, 3.0, 0.0), (0.0, 0.0, 0.0))
    frame = advance(world)
    physics.run(world, frame)
    assert world.resources.physics.steps == 4
    tr = world.get(ball, Transform)
    assert tr.position[1] < 3.0 and tr.prev_position[1] > tr.position[1]   # falling; previous step kept
    world.events.deliver()
    contacts = world.events.read(Contact)
    assert contacts and all(target in (c.entity_a, c.entity_b) for c in contacts)
    assert {c.step for c in contacts} <= {1, 2, 3, 4} and plain not in {c.entity_a for c in contacts}


def test_break_detection_queues_requests_and_impacts_but_not_settling_or_light_contacts(world):
    a = spawn_body(world, fracture.cube(1.0), (0, 0.5, 0), destructible=Destructible(threshold=1.0))
    b = spawn_body(world, fracture.cube(1.0), (3, 0.5, 0), destructible=Destructible(threshold=1.0))
    c = spawn_body(world, fracture.cube(1.0), (6, 0.5, 0), destructible=Destructible(threshold=1000.0))
    frame = advance(world)                                   # t = 1/60: a, b and c still in their grace
    world.events.post(BreakRequest(a, reason="key"))
    hit = np.array([3.0, 0.5, 0.5])
    for e in (b, c):
        world.events.post(Contact(e, None, hit, np.array([0.0, 0.0, 1.0]), 50.0, 1))
    world.events.deliver()
    break_detection.run(world, frame)
    assert [(p.entity, p.reason) for p in world.resources.breaking.pending] == [(a, "key")]
    world.resources.breaking.pending.clear()
    for e in (b, c):
        world.get(e, BreakGrace).until = 0.0                  # settled
        world.events.post(Contact(e, None, hit, np.array([0.0, 0.0, 1.0]), 250.0, 2))
    world.events.deliver()
    break_detection.run(world, frame)
    pending = world.resources.breaking.pending
    assert [(p.entity, p.reason) for p in pending] == [(b, "contact")]   # c's threshold is above the impulse
    # only the part above the pair's resting baseline (the 50 N s of step 1) counts, less the weight support
    ph = world.resources.physics
    weight = world.get(b, RigidBody).mass * 9.81 * ph.step_size
    assert np.allclose(pending[0].impact, hit) and pending[0].impulse == pytest.approx(250.0 - 50.0 - weight)


def test_breaking_conserves_volume_mass_and_momentum(world):
    mesh = fracture.cylinder()
    e = spawn_body(world, mesh, (0, 2, 0), velocity=(1.0, 0.0, 0.5), destructible=Destructible(seeds=20))
    m0 = world.get(e, RigidBody).mass
    world.events.post(BreakRequest(e))
    world.events.deliver()
    frame = advance(world, 0)
    break_detection.run(world, frame)
    for k in range(1, 20):                   # budgeted: a few frames of planning and parking, then the swap
        breaking.run(world, frame)
        if not world.resources.breaking.jobs:
            break
        frame = advance(world, 0)
        frame.index = k
    assert not world.resources.breaking.pending and not world.has(e, RigidBody)
    frags = [f for f, _ in world.query(FragmentOf)]
    masses = np.array([world.get(f, RigidBody).mass for f in frags])
    assert masses.sum() == pytest.approx(m0, rel=1e-6)
    p = sum(world.get(f, RigidBody).mass * world.get(f, Transform).position for f in frags) / masses.sum()
    assert np.allclose(p, (0, 2, 0), atol=1e-6)              # centre of mass unchanged
    mom = sum(world.get(f, RigidBody).mass * world.get(f, Velocity).linear for f in frags)
    assert np.allclose(mom, m0 * np.array([1.0, 0.0, 0.5]), rtol=1e-6)
    rec = world.resources.breaks[-1]
    assert rec.fragments == len(frags) and rec.upload_ms == 0.0 and frame.stats.breaks == [rec]


def test_ghosts_release_siblings_that_no_longer_overlap(world):
    from game.physics import Physics

    ph = world.resources.physics
    cube = fracture.cube(0.5)
    ents = [spawn_body(world, cube, (x, 2.0, 0.0)) for x in (0.0, 0.2, 3.0)]   # 0 and 1 overlap, 2 is apart
    bit = world.resources.ghosts.free_bit()
    group, mask = Physics.ghost_filter(bit)
    for e in ents:
        ph.set_filter(world.get(e, RigidBody).body_id, group, mask)
    world.resources.ghosts.add(bit, set(ents), 0.0)
    ghosts.run(world, advance(world, 1))
    assert world.resources.ghosts.groups[bit].members == set(ents[:2])        # the far one is released
    world.despawn(ents[1])
    world.flush()
    world.resources.clock.time += 1.0
    ghosts.run(world, advance(world, 1))
    assert not world.resources.ghosts.groups                                  # the last member released too


def test_ghosts_do_not_retest_frozen_pairs_and_keep_them_ghosts(world, monkeypatch):
    """Two frozen overlapping siblings are static (never paired by the broadphase): not tested again, and
    neither is released (it may still overlap the other); once one thaws, the pair is tested again."""
    from game.physics import Physics

    ph = world.resources.physics
    cube = fracture.cube(0.5)
    ents = [spawn_body(world, cube, (x, 2.0, 0.0)) for x in (0.0, 0.2)]   # overlapping
    ids = [world.get(e, RigidBody).body_id for e in ents]
    bit = world.resources.ghosts.free_bit()
    group, mask = Physics.ghost_filter(bit)
    for b in ids:
        ph.set_filter(b, group, mask)
    world.resources.ghosts.add(bit, set(ents), 0.0)
    tests = []
    real = ph.penetrating
    monkeypatch.setattr(ph, "penetrating", lambda a, b: tests.append((a, b)) or real(a, b))
    ph.freeze(ids)
    for _ in range(3):
        world.resources.clock.time += 1.0
        ghosts.run(world, advance(world, 1))
    assert tests == [] and world.resources.ghosts.groups[bit].members == set(ents)
    ph.thaw(ids[:1])
    world.resources.clock.time += 1.0
    ghosts.run(world, advance(world, 1))
    assert len(tests) == 1 and world.resources.ghosts.groups[bit].members == set(ents)   # still overlapping


def test_ghosts_spread_their_tests_over_the_frames_and_free_a_member_within_one_interval(world, monkeypatch):
    """A new group is decided whole in its first frame; after that each member once per ghost_check_s, a
    share every frame (not the whole group every third frame); one collider test that finds a pair
    overlapping keeps both ghosts; a member that has moved apart is freed within one interval."""
    from game.physics import Physics

    ph = world.resources.physics
    cube = fracture.cube(0.5)
    ents = [spawn_body(world, cube, (0.4 * k, 2.0, 0.0)) for k in range(12)]   # a row, each overlapping the next
    ids = [world.get(e, RigidBody).body_id for e in ents]
    bit = world.resources.ghosts.free_bit()
    group, mask = Physics.ghost_filter(bit)
    for b in ids:
        ph.set_filter(b, group, mask)
    world.resources.ghosts.add(bit, set(ents), world.resources.clock.time)
    tests = []
    real = ph.penetrating
    monkeypatch.setattr(ph, "penetrating", lambda a, b: tests.append((a, b)) or real(a, b))
    ghosts.run(world, advance(world, 4))
    first = len(tests)
    assert world.resources.ghosts.groups[bit].members == set(ents)               # all overlap: all stay
    assert 6 <= first <= 11                                                      # ~ one test per two members
    per_frame = []
    for _ in range(9):                                                           # three intervals of 0.05 s
        tests.clear()
        ghosts.run(world, advance(world, 4))
        per_frame.append(len(tests))
    share = int(np.ceil(12 * (4 * world.resources.clock.step) / world.resources.settings.destruction.ghost_check_s))
    # the first interval is covered by the first frame's tests; after it, every frame tests a share
    assert per_frame[:2] == [0, 0] and all(0 < n <= share for n in per_frame[2:]) and sum(per_frame) < 3 * first
    # the last cube moves away: freed within one interval (its turn, or its neighbour's test)
    ph.client.resetBasePositionAndOrientation(ids[-1], (20.0, 2.0, 0.0), (0, 0, 0, 1))
    for k in range(4):
        ghosts.run(world, advance(world, 4))
        if ents[-1] not in world.resources.ghosts.groups[bit].members:
            break
    assert ents[-1] not in world.resources.ghosts.groups[bit].members and k <= 3
    assert world.resources.ghosts.groups[bit].members == set(ents[:-1])


def test_cleanup_despawns_resting_fallen_and_old(world):
    st = world.resources.settings.cleanup
    rest = spawn_body(world, fracture.cube(0.3), (0, 0.15, 0))
    world.add(rest, FragmentOf(parent=0, break_id=1, born_time=0.0, rest_time=st.rest_despawn_s))
    fallen = spawn_body(world, fracture.cube(0.3), (0, st.kill_y - 1.0, 0))
    old = spawn_projectile(world, (3, 1, 0), (0, 0, 0))
    world.get(old, Projectile).born_time = -st.projectile_lifetime_s - 1.0
    keep = spawn_body(world, fracture.cube(0.3), (6, 0.15, 0))
    island = spawn_body(world, fracture.cube(0.3), (-6, 0.15, 0))   # what stands of an object: never debris
    world.add(island, FragmentOf(parent=0, break_id=1, born_time=0.0, rest_time=st.rest_despawn_s))
    world.add(island, Island([], [], [], [], [], [], np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros(0, bool),
                             np.zeros((0, 2), int), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)),
                             np.zeros(0)))
    cleanup.run(world, advance(world))
    assert not world.alive(rest) and not world.alive(fallen) and not world.alive(old)
    assert world.alive(keep) and world.alive(island) and world.entity_count == 2


def test_render_draws_with_a_camera_and_records_its_numbers(world):
    class Stats:
        batches, triangles, vertices, shadow_casters, render_ms, gpu_ms = 3, 12, 24, 1, 0.5, None

    class Stub:
        def __init__(self):
            self.transforms = None

        def set_transforms(self, handles, positions, quats):
            self.transforms = (list(handles), positions, quats)

        def render(self, camera):
            return Stats()

        def remove_mesh(self, handle):
            pass

    stub = Stub()
    world.resources.renderer = stub
    e = world.spawn(Transform(position=np.array([1.0, 2.0, 3.0]), prev_position=np.array([1.0, 0.0, 3.0])),
                    RenderMesh(handle=7))
    frame = advance(world)
    frame.alpha = 0.5
    render.run(world, frame)
    assert stub.transforms is None                          # no camera: nothing drawn
    world.resources.camera = object()
    render.run(world, frame)
    handles, pos, _ = stub.transforms
    assert handles == [7] and np.allclose(pos, [[1.0, 1.0, 3.0]])
    assert world.resources.render_stats["batches"] == 3 and frame.stats.batches == 3
    assert world.alive(e)
