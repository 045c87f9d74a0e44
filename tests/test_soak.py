"""Long runs do not leak: cycles of break-and-reset in a headless scene with the real renderer.

Each cycle spawns a destructible cylinder, posts a BreakRequest, runs a few
frames (physics, destruction, cleanup, render into a 320x180 offscreen
target) and calls ``game.scene.reset``. Every ``check_every`` cycles the
pybullet body count, the renderer's GPU object counts and the entity count
must be back at their start, and the current resident memory is recorded.

The short form (60 cycles) runs in the normal suite; the long form (500
cycles, resident memory from cycle 50 to 500 must grow by less than 10 %) is
marked ``soak`` and run by hand::

    .venv/bin/python -m pytest -m soak tests/test_soak.py -s

It prints its numbers and writes them to ``out/soak/soak.json``.
"""
import gc
import json
import os
import time
from pathlib import Path

import pytest

from conftest import require

ROOT = Path(__file__).resolve().parents[1]
PAGE = os.sysconf("SC_PAGE_SIZE")


def current_rss_mb() -> float:
    """Current (not peak) resident set size of this process in MiB."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * PAGE / 2**20


def soak(ctx, cycles: int, check_every: int, frames: int = 3, volume_every: int = 10) -> dict:
    from fracture import cylinder
    from game.components import Destructible
    from game.events import BreakRequest
    from game.loop import Game
    from game.render.camera import Camera
    from game.render.renderer import Renderer
    from game.scene import make_world, release, reset, spawn_body

    renderer = Renderer(ctx, (320, 180))
    world = make_world(renderer=renderer)
    world.resources.camera = Camera(eye=(3.0, 2.0, 3.0), target=(0.0, 1.0, 0.0), aspect=320 / 180)
    ph = world.resources.physics
    game = Game(world)
    try:
        game.run(2)  # render system imported, programs built
        start = {"bodies": ph.body_count(), "gpu": dict(renderer.resource_counts()),
                 "entities": world.entity_count, "meshes": renderer.mesh_count}
        checks = []
        fragments = 0
        t0 = time.perf_counter()
        for i in range(1, cycles + 1):
            method = "volume" if volume_every and i % volume_every == 0 else "surface"
            e = spawn_body(world, cylinder(), (0.0, 1.0, 0.0), name="cyl",
                           destructible=Destructible(seeds=20, method=method))
            world.events.post(BreakRequest(e, impact=(0.0, 1.2, 0.3)))
            game.run(frames)
            for _ in range(30):          # budgeted breaking: planning and parking take a few frames
                if not world.alive(e):
                    break
                game.run(1)
            assert not world.alive(e), f"cycle {i}: the cylinder did not break ({method})"
            fragments += world.resources.breaks[-1].fragments
            peak_bodies = ph.body_count()
            reset(world)
            if i % check_every == 0:
                gc.collect()
                now = {"bodies": ph.body_count(), "gpu": dict(renderer.resource_counts()),
                       "entities": world.entity_count, "meshes": renderer.mesh_count}
                checks.append({"cycle": i, "rss_mb": round(current_rss_mb(), 2), "peak_bodies": peak_bodies,
                               "seconds": round(time.perf_counter() - t0, 2), **now})
                assert now == start, f"cycle {i}: {now} != start {start}"
        assert game.error_count == 0
        assert len(world.resources.breaks) == cycles
        return {"start": start, "checks": checks, "fragments": fragments, "cycles": cycles}
    finally:
        release(world)
        renderer.release()


def _report(result: dict, name: str) -> None:
    out = ROOT / "out" / "soak"
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{name}.json").write_text(json.dumps(result, indent=1))
    for c in result["checks"]:
        print(f"cycle {c['cycle']:4d}: rss {c['rss_mb']:8.2f} MiB, bodies {c['bodies']}, entities {c['entities']}, "
              f"gpu {c['gpu']}, {c['seconds']:.1f} s")


def _egl(gl_ctx):
    require(gl_ctx is not None, "EGL context")
    return gl_ctx


def test_soak_short(gl_ctx):
    """60 cycles, counts checked every 20; resident memory must not run away (< 25 % from 20 to 60)."""
    r = soak(_egl(gl_ctx), cycles=60, check_every=20)
    _report(r, "soak_short")
    rss = {c["cycle"]: c["rss_mb"] for c in r["checks"]}
    assert rss[60] < 1.25 * rss[20], rss


@pytest.mark.soak
def test_soak_long(gl_ctx):
    """500 cycles, counts checked every 50; resident memory grows < 10 % from cycle 50 to 500."""
    r = soak(_egl(gl_ctx), cycles=500, check_every=50)
    _report(r, "soak")
    rss = {c["cycle"]: c["rss_mb"] for c in r["checks"]}
    growth = rss[500] / rss[50] - 1.0
    print(f"rss cycle 50: {rss[50]:.1f} MiB, cycle 500: {rss[500]:.1f} MiB, growth {100 * growth:.2f} %")
    assert growth < 0.10, f"resident memory grew {100 * growth:.1f} % from cycle 50 to 500: {rss}"
