"""The player's actions on a physics-only world (no window, no GL)."""
import numpy as np
import pytest

import fracture
from game import scenario
from game.components import Destructible, Projectile, Velocity
from game.data import scenario_dir
from game.play.actions import PlayActions
from game.play.settings import DEFAULTS, PlayConfig
from game.render.camera import Camera
from game.scene import make_world, release, spawn_body


@pytest.fixture
def play():
    path = scenario_dir() / "cylinder.toml"
    sc = scenario.load(path)
    world = make_world(renderer=None, seed=sc.seed)
    cam = Camera(eye=sc.camera.eye, target=sc.camera.target, fov_deg=sc.camera.fov, aspect=640 / 360)
    said = []
    acts = PlayActions(world, sc, cam, lambda: (640, 360), PlayConfig(scenario=path), said.append)
    acts.spawn_scene()
    yield acts, world, said
    release(world)


def test_fire_shoots_through_the_cursor(play):
    acts, world, _ = play
    eid = acts.fire(320, 180)                         # the window centre: towards the camera target
    assert acts.projectiles == 1 and world.has(eid, Projectile)
    v = world.get(eid, Velocity).linear
    assert np.linalg.norm(v) == pytest.approx(DEFAULTS.projectile_speed)
    to_target = acts.camera.target - acts.camera.eye
    assert np.dot(v / np.linalg.norm(v), to_target / np.linalg.norm(to_target)) > 0.999
    assert world.get(eid, Projectile).radius == DEFAULTS.projectile_radius


def test_seeds_and_method_override_every_destructible(play):
    acts, world, said = play
    assert acts.current_seeds() == 50 and acts.current_method() == "surface"
    acts.set_seeds(100)
    acts.toggle_method()
    assert all(d.seeds == 100 and d.method == "volume" for d in world.store(Destructible).values())
    acts.toggle_method()
    assert acts.current_method() == "surface"
    assert said == ["next breaks: 100 seeds", "method: volume", "method: surface"]


def test_objects_with_their_own_methods_say_per_object_until_m_sets_one(play):
    acts, world, said = play
    ds = list(world.store(Destructible).values())
    ds[0].method = "volume"
    spawn_body(world, fracture.cube(0.5), (3.0, 0.5, 0.0), destructible=Destructible(method="surface"))
    assert acts.current_method() == "per-object"
    acts.toggle_method()                              # M: every object the same method
    assert acts.current_method() == "surface" and {d.method for d in world.store(Destructible).values()} == {"surface"}


def test_reset_spawns_the_scene_again_with_the_overrides(play):
    acts, world, said = play
    acts.set_seeds(10)
    acts.fire(320, 180)
    before = world.entity_count
    acts.reset()
    assert acts.resets == 1 and world.entity_count == before - 1      # the projectile is gone
    assert [d.seeds for d in world.store(Destructible).values()] == [10]
    assert said[-1] == "scene reset"


def test_toggles_and_requests(play):
    acts, _, said = play
    assert acts.show_stats and acts.show_help and not acts.paused
    acts.toggle_pause()
    acts.toggle_help()
    acts.toggle_stats()
    assert acts.paused and not acts.show_help and not acts.show_stats and said[-1] == "paused"
    assert not acts.take_screenshot_request()
    acts.request_screenshot()
    assert acts.take_screenshot_request() and not acts.take_screenshot_request()
    acts.quit()
    assert acts.quit_requested and acts.window_size() == (640, 360)
