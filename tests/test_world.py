"""ECS world semantics, removal callbacks, event delivery point, loop resilience."""
import logging
from dataclasses import dataclass

from game.components import Name, Transform
from game.loop import ORDER, Game
from game.scene import make_world, release
from game.world import World
from conftest import FakeRenderer


def test_spawn_despawn_flush():
    w = World()
    a = w.spawn(Name("a"), Transform())
    b = w.spawn(Name("b"))
    assert w.entity_count == 2 and w.alive(a)
    w.despawn(a)
    w.despawn(a)  # twice is once
    assert w.alive(a), "despawn is deferred to flush"
    assert [e for e, _ in w.query(Name)] == [a, b]
    assert w.flush() == 1
    assert not w.alive(a) and w.alive(b)
    assert [e for e, _ in w.query(Name)] == [b]
    assert w.get(a, Name) is None
    assert w.flush() == 0


def test_on_remove_runs_once_per_component():
    w = World()
    seen = []
    w.on_remove[Name].append(lambda world, e, c: seen.append((e, c.value)))
    a = w.spawn(Name("a"))
    b = w.spawn(Name("b"))
    w.remove_component(b, Name)
    w.despawn(a)
    w.flush()
    w.clear()
    assert seen == [(b, "b"), (a, "a")]


def test_query_needs_all_components():
    w = World()
    a = w.spawn(Name("a"), Transform())
    w.spawn(Name("b"))
    assert [r[0] for r in w.query(Name, Transform)] == [a]


@dataclass(frozen=True)
class Ping:
    tag: str


def test_events_are_delivered_only_at_the_delivery_point(monkeypatch):
    import game.systems.break_detection as break_detection
    import game.systems.cleanup as cleanup
    import game.systems.ghosts as ghosts
    import game.systems.physics as physics

    w = make_world()
    seen = {}

    def spy(mod, key):
        orig = mod.run
        monkeypatch.setattr(mod, "run", lambda world, f: (seen.setdefault(key, list(world.events.read(Ping))),
                                                          orig(world, f)))

    try:
        w.resources.script.add(0.0, lambda world: (world.events.post(Ping("x")),
                                                   seen.setdefault("script", list(world.events.read(Ping)))))
        spy(physics, "physics")
        spy(ghosts, "ghosts")
        spy(break_detection, "break_detection")
        spy(cleanup, "cleanup")
        Game(w).frame(1 / 60)
        assert seen["script"] == [] and seen["physics"] == [] and seen["ghosts"] == []
        assert seen["break_detection"] == [Ping("x")] and seen["cleanup"] == [Ping("x")]
    finally:
        release(w)


def test_order_runs_every_system_once_in_dependency_order():
    """Every module in game/systems/ is in ORDER exactly once with a ``run(world, frame)``; the order
    puts what a system reads before it."""
    import importlib
    import inspect
    import pkgutil

    import game.systems
    from game.systems import DELIVERY_POINT

    modules = {m.name for m in pkgutil.iter_modules(game.systems.__path__)}
    assert sorted(ORDER) == sorted(modules) and len(set(ORDER)) == len(ORDER)
    for name in ORDER:
        run = importlib.import_module(f"game.systems.{name}").run
        assert list(inspect.signature(run).parameters) == ["world", "frame"]
    at = ORDER.index
    assert at("script") < at("physics")                 # scripted projectiles fly in this frame's steps
    assert at("physics") < at("break_detection")         # this frame's contacts are judged this frame
    assert at("break_detection") < at("breaking")        # and broken in the same frame
    assert at("breaking") < at("cleanup")                # fragments are despawned only after they exist
    assert ORDER[-1] == "render"                         # draws what every other system left
    assert DELIVERY_POINT == "break_detection"


def test_a_failing_system_is_logged_once_and_the_loop_goes_on(monkeypatch, caplog):
    import game.systems.cleanup as cleanup

    def boom(world, frame):
        raise RuntimeError("cleanup exploded")

    monkeypatch.setattr(cleanup, "run", boom)
    w = make_world()
    try:
        g = Game(w)
        with caplog.at_level(logging.WARNING, logger="game.loop"):
            stats = g.run(10)
        warnings = [r for r in caplog.records if r.levelno == logging.WARNING and "cleanup" in r.getMessage()]
        assert len(warnings) == 1
        assert all(s.errors == 1 for s in stats)
        assert w.resources.clock.steps_total == 40
    finally:
        release(w)


def test_removing_entities_frees_bodies_and_gpu_meshes():
    from fracture import cube

    from game.scene import reset, spawn_body, spawn_projectile

    r = FakeRenderer()
    w = make_world(renderer=r)
    try:
        ph = w.resources.physics
        start = ph.body_count()
        e = spawn_body(w, cube(0.5), (0, 1, 0))
        spawn_projectile(w, (0, 3, 0), (0, 0, 0))
        assert ph.body_count() == start + 2 and len(r.live) == 2
        w.despawn(e)
        w.flush()
        assert ph.body_count() == start + 1 and len(r.live) == 1
        reset(w)
        assert ph.body_count() == start and not r.live and w.entity_count == 0
    finally:
        release(w)


def test_freeze_heap_once_per_process():
    """The first call freezes the live heap (later full collections skip it); later calls do nothing."""
    import gc
    import subprocess
    import sys

    from game.loop import freeze_heap

    # in a fresh interpreter, so this test process's heap is left as it is
    code = ("import gc; from game.loop import freeze_heap; "
            "a = freeze_heap(); n = gc.get_freeze_count(); b = freeze_heap(); "
            "print(a, b, n > 1000, gc.get_freeze_count() == n)")
    code = "import manifold3d; keep = [manifold3d.Manifold.cube((1, 1, 1))]; keep.append(keep); " + code
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert run.stdout.split() == ["True", "False", "True", "True"]
    # frozen cycles are still collected at exit: nanobind reports no leaked instances
    assert "leaked" not in run.stderr
    if gc.get_freeze_count():                 # frozen here already (a runner or bench test ran first)
        assert freeze_heap() is False
