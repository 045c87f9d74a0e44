"""Wake system: a moving body thaws the frozen bodies it is about to touch (a fast one all of them,
a slow one those resting on it)."""
import numpy as np

from fracture import cube
from game.components import RigidBody, Transform, Velocity
from game.loop import Game
from game.scene import make_world, release, spawn_body, spawn_projectile


def test_a_projectile_thaws_the_frozen_body_it_hits_and_moves_it():
    w = make_world(renderer=None, gravity=True, settings={"rest_despawn_s": None})
    try:
        e = spawn_body(w, cube(0.3), (0.0, 0.15, 0.0), density=200.0)
        g = Game(w)
        g.run_for(1.5)
        ph, body = w.resources.physics, w.get(e, RigidBody).body_id
        assert ph.is_frozen(body)
        x0 = w.get(e, Transform).position.copy()
        spawn_projectile(w, (0.0, 0.15, 2.0), (0.0, 0.0, -15.0), 0.08, 2.0)
        g.run_for(0.5)
        moved = np.linalg.norm(w.get(e, Transform).position - x0)
        assert not ph.is_frozen(body) or moved > 0.0
        assert moved > 0.1                               # pushed by the hit, as an awake body would be
    finally:
        release(w)


def test_a_slow_body_thaws_what_rests_on_it_and_not_what_stands_beside_it():
    w = make_world(renderer=None, gravity=True, settings={"rest_despawn_s": None})
    try:
        under = spawn_body(w, cube(0.3), (0.0, 0.15, 0.0))
        top = spawn_body(w, cube(0.3), (0.0, 0.45, 0.0))
        beside = spawn_body(w, cube(0.3), (-0.3, 0.15, 0.0))
        g = Game(w)
        g.run_for(2.0)
        ph = w.resources.physics
        ids = {e: w.get(e, RigidBody).body_id for e in (under, top, beside)}
        assert all(ph.is_frozen(b) for b in ids.values())
        x_top, x_under = w.get(top, Transform).position[0], w.get(under, Transform).position[0]
        for _ in range(60):          # push the bottom one away from its neighbour, slowly (the ground brakes it)
            ph.set_velocity(ids[under], (0.4, 0.0, 0.0), (0.0, 0.0, 0.0))
            g.frame(1 / 60)
        moved_under = w.get(under, Transform).position[0] - x_under
        moved_top = w.get(top, Transform).position[0] - x_top
        assert moved_under > 0.05 and moved_top > 0.5 * moved_under   # thawed, and carried along by friction
        assert ph.is_frozen(ids[beside])                           # never reached by a fast body: still frozen
        assert not np.any(w.get(beside, Velocity).linear)
    finally:
        release(w)
