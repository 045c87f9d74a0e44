"""The frame loop: advance the fixed-step clock, run the systems in one explicit order, time them.

The order is :data:`game.systems.ORDER` (documented there), one
``run(world, frame)`` per module in game/systems/. Queued events are delivered
(``world.events.deliver()``) once per frame, right before
:data:`game.systems.DELIVERY_POINT`. The render system is imported lazily and
run only when ``world.resources.renderer`` is set; if it cannot be imported,
that world's frames run undrawn (``world.resources.render_failed``).

An exception inside a system never takes the loop down: it is caught, logged
as one warning (repeats of the same failure are counted, not re-logged) and
the frame goes on with the next system.
"""
from __future__ import annotations

import atexit
import gc
import importlib
import logging
import time
from dataclasses import dataclass, field

from .components import FragmentOf
from .settings import PhysicsSettings
from .stats import FrameStats
from .systems import DELIVERY_POINT, ORDER

log = logging.getLogger("game.loop")

_TIMING_BUCKET = {"wake": "physics_ms", "physics": "physics_ms", "render": "render_ms"}


@dataclass
class Frame:
    delta: float          # wall-clock seconds fed to the clock (before clamping)
    steps: int            # fixed physics steps to run this frame
    alpha: float          # interpolation fraction in [0, 1) after the steps
    index: int            # frame number, from 0
    time: float           # simulated seconds at the end of this frame's steps
    step: float = PhysicsSettings.step
    stats: FrameStats = field(default_factory=FrameStats)


_modules: dict[str, object] = {}


def _system(world, name: str):
    """The system module, imported on first use (render only when asked for; None where it cannot be)."""
    mod = _modules.get(name)
    if mod is None:
        if name == "render" and world.resources.render_failed:
            return None
        try:
            mod = importlib.import_module(f"game.systems.{name}")
        except Exception as exc:
            if name == "render":
                world.resources.render_failed = True
                log.warning("render system unavailable, frames run without drawing: %s", exc)
                return None
            raise
        _modules[name] = mod
    return mod


class Game:
    """Runs frames on one world. ``game.frame(delta)`` -> :class:`FrameStats`."""

    def __init__(self, world, order=ORDER):
        self.world = world
        self.order = tuple(order)
        self.index = 0
        self._logged: set = set()
        self.error_count = 0

    def frame(self, delta: float) -> FrameStats:
        world = self.world
        res = world.resources
        clock = res.clock
        t_start = time.perf_counter()
        steps = clock.advance(delta)
        fs = FrameStats(index=self.index, time=clock.time, delta=delta, steps=steps)
        frame = Frame(delta=delta, steps=steps, alpha=clock.alpha, index=self.index, time=clock.time,
                      step=clock.step, stats=fs)
        res.frame = frame
        renderer = res.renderer
        for name in self.order:
            if name == DELIVERY_POINT:
                world.events.deliver()
            if name == "render" and renderer is None:
                continue
            t0 = time.perf_counter()
            try:
                mod = _system(world, name)
                if mod is not None:
                    mod.run(world, frame)
            except Exception as exc:  # a failing system never stops the loop
                fs.errors += 1
                self.error_count += 1
                key = (name, type(exc).__name__, str(exc)[:200])
                if key not in self._logged:
                    self._logged.add(key)
                    log.warning("system %r failed in frame %d: %s: %s", name, self.index, type(exc).__name__, exc,
                                exc_info=log.isEnabledFor(logging.DEBUG))
            ms = (time.perf_counter() - t0) * 1000.0
            fs.system_ms[name] = ms
            bucket = _TIMING_BUCKET.get(name, "systems_ms")
            setattr(fs, bucket, getattr(fs, bucket) + ms)
        physics = res.physics
        if physics is not None and physics.client is not None:
            fs.bodies = physics.dynamic_count()
            fs.frozen_bodies = physics.frozen_count
        fs.fragments = len(world.store(FragmentOf))
        fs.frame_ms = (time.perf_counter() - t_start) * 1000.0
        res.stats.append(fs)
        self.index += 1
        return fs

    def run(self, frames: int, delta: float = 1.0 / 60.0) -> list[FrameStats]:
        """Run ``frames`` frames of a fixed wall-clock ``delta`` (headless scenarios, tests)."""
        return [self.frame(delta) for _ in range(int(frames))]

    def run_for(self, seconds: float, delta: float = 1.0 / 60.0) -> list[FrameStats]:
        """Run frames until the clock has advanced ``seconds`` of simulated time."""
        clock = self.world.resources.clock
        end = clock.time + seconds - 1e-9
        out = []
        while clock.time < end:
            out.append(self.frame(delta))
        return out


def freeze_heap() -> bool:
    """Once per process, after loading: collect, then move every live object into the
    permanent generation (``gc.freeze``). Returns whether it did (False once frozen).

    Why: Python's full (generation 2) collection walks every tracked object; with
    numpy, scipy, trimesh and a loaded scene that is ~75,000 objects and 13-20 ms,
    a frame hitch whenever it falls inside a frame. Frozen objects are skipped, so
    later full collections only walk what the game made since (fragments). Only
    once: objects frozen on a second call could never be reclaimed from a cycle.
    """
    if gc.get_freeze_count():
        return False
    gc.collect()
    gc.freeze()
    # At exit the frozen cycles must still be collected: extension types (manifold3d's nanobind)
    # report every instance alive at shutdown as a leak, many lines on stderr.
    atexit.register(_thaw_heap)
    return True


def _thaw_heap() -> None:
    gc.unfreeze()
    gc.collect()
