"""Sleep system: settled bodies are frozen one by one; what can break, and what touches it, is not."""
import numpy as np

from fracture import cube
from game.components import Destructible, RigidBody
from game.loop import Game
from game.scene import make_world, release, spawn_body


def _row(w, n=5, size=0.3):
    """n cubes side by side on the ground, touching (entities)."""
    return [spawn_body(w, cube(size), (size * k, size / 2, 0.0)) for k in range(n)]


def _run_with_spinner(settings, seconds=2.0):
    """A row of 5 resting cubes and one more at its end that is kept turning slowly about the vertical
    (0.8 rad/s: never at rest, too slow to thaw its neighbours). Returns (awake count, frozen count)."""
    w = make_world(renderer=None, gravity=True, settings={"rest_despawn_s": None, **settings})
    try:
        _row(w)
        spinner = spawn_body(w, cube(0.3), (-0.3, 0.15, 0.0))
        ph, g = w.resources.physics, Game(w)
        body = w.get(spinner, RigidBody).body_id
        awake = None
        for _ in range(int(seconds * 60)):
            ph.set_velocity(body, (0.0, 0.0, 0.0), (0.0, 0.8, 0.0))
            awake = g.frame(1 / 60).awake_bodies
        return awake, ph.frozen_count
    finally:
        release(w)


def test_one_moving_body_does_not_keep_its_resting_neighbours_in_the_solver():
    awake, frozen = _run_with_spinner({})
    assert frozen == 5 and awake == 1              # the row froze beside the spinner; only the spinner moves
    awake, frozen = _run_with_spinner({"sleep": False})
    assert frozen == 0 and awake == 6              # Bullet alone: one island, kept awake by the spinner


def test_destructible_bodies_and_their_neighbours_are_left_to_bullet():
    w = make_world(renderer=None, gravity=True, settings={"rest_despawn_s": None})
    try:
        target = spawn_body(w, cube(0.3), (0.0, 0.15, 0.0), destructible=Destructible(seeds=10))
        beside = spawn_body(w, cube(0.3), (0.3, 0.15, 0.0))
        far = spawn_body(w, cube(0.3), (3.0, 0.15, 0.0))
        Game(w).run_for(2.0)
        ph = w.resources.physics
        frozen = {e: ph.is_frozen(w.get(e, RigidBody).body_id) for e in (target, beside, far)}
        assert frozen == {target: False, beside: False, far: True}
    finally:
        release(w)


def test_a_body_in_a_destructibles_box_that_does_not_touch_it_is_frozen():
    """Touching means a contact, not overlapping bounding boxes: a cube turned 45 degrees has a box 41 %
    wider than itself, and a pile's pieces around a standing remnant lie in its box without touching it."""
    w = make_world(renderer=None, gravity=True, settings={"rest_despawn_s": None})
    try:
        half = np.radians(45.0) / 2
        q = (0.0, np.sin(half), 0.0, np.cos(half))
        target = spawn_body(w, cube(1.0), (0.0, 0.5, 0.0), orientation=q, destructible=Destructible(seeds=10))
        corner = spawn_body(w, cube(0.2), (0.6, 0.1, 0.6))          # in its box, ~0.25 m from its faces
        touching = spawn_body(w, cube(0.2), (0.807, 0.1, 0.0))      # against its corner edge
        Game(w).run_for(2.0)
        ph = w.resources.physics
        ids = {e: w.get(e, RigidBody).body_id for e in (target, corner, touching)}
        lo, hi = ph.aabbs([ids[target], ids[corner]])
        assert (lo[1] <= hi[0]).all() and (lo[0] <= hi[1]).all(), "the corner cube lies in the target's box"
        assert {e: ph.is_frozen(b) for e, b in ids.items()} == {target: False, corner: True, touching: False}
    finally:
        release(w)


def test_a_sliver_spinning_faster_than_the_spin_limit_but_moving_no_point_fast_is_at_rest():
    """At rest is about how fast its points move: a 2 cm cube turning at 3 rad/s (5 times the spin limit)
    moves its corners at 5 cm/s, under the 0.12 m/s speed limit, and freezes; a 0.5 m cube turning as
    fast moves its corners at 1.3 m/s and does not."""
    w = make_world(renderer=None, gravity=False, settings={"rest_despawn_s": None})
    try:
        small = spawn_body(w, cube(0.02), (0.0, 2.0, 0.0))
        big = spawn_body(w, cube(0.5), (3.0, 2.0, 0.0))
        ph = w.resources.physics
        for e in (small, big):
            ph.set_velocity(w.get(e, RigidBody).body_id, (0.0, 0.0, 0.0), (0.0, 3.0, 0.0))
        Game(w).run_for(1.0)
        assert ph.is_frozen(w.get(small, RigidBody).body_id)
        assert not ph.is_frozen(w.get(big, RigidBody).body_id)
    finally:
        release(w)


def test_a_frozen_body_reads_at_rest_and_is_drawn_where_it_stopped():
    from game.components import Transform, Velocity

    w = make_world(renderer=None, gravity=True, settings={"rest_despawn_s": None})
    try:
        e = spawn_body(w, cube(0.3), (0.0, 0.6, 0.0))
        Game(w).run_for(2.0)
        assert w.resources.physics.is_frozen(w.get(e, RigidBody).body_id)
        tr, vel = w.get(e, Transform), w.get(e, Velocity)
        assert not np.any(vel.linear) and not np.any(vel.angular)
        assert np.array_equal(tr.prev_position, tr.position) and abs(tr.position[1] - 0.15) < 5e-3
    finally:
        release(w)
