"""What the player can do in `shatter play` (fire, reset, pick seeds and method, pause, ...) and the state it changes.

:class:`Controls` (game/play/controls.py) calls these methods by the names in
its table; the app reads the state (``paused``, ``show_stats``, ...) each frame.
Messages for the player go through ``say`` (the HUD's toast).
"""
from __future__ import annotations

from typing import Callable

import fracture

from .settings import DEFAULTS, PlayConfig


class PlayActions:
    """The player's actions on one world.

    ``world``: the game world; ``scenario``: what :meth:`reset` spawns again;
    ``camera``: shots start from it; ``window_size()``: window pixels (shots aim
    through the cursor); ``say(text)``: tell the player."""

    def __init__(self, world, scenario, camera, window_size: Callable[[], tuple[int, int]],
                 cfg: PlayConfig, say: Callable[[str], None]):
        self.world = world
        self.scenario = scenario
        self.camera = camera
        self._window_size = window_size
        self.cfg = cfg
        self._say = say
        self.seeds = cfg.seeds            # None: each object's own
        self.method = cfg.method          # None: each object's own
        self.show_stats = cfg.overlay
        self.show_help = cfg.overlay and cfg.help
        self.paused = False
        self.quit_requested = False
        self.shot_requested = False
        self.record_requested = False
        self.projectiles = 0
        self.resets = 0

    # -- the scene ---------------------------------------------------------------------
    def spawn_scene(self) -> None:
        """Populate the world from the scenario, with the seed / method overrides applied."""
        from game.populate import populate

        # Settling contacts after a spawn do not break anything: the destruction
        # system counts impacts above each contact's resting baseline only.
        populate(self.world, self.scenario)
        self.apply_overrides()
        from game.break_jobs import prepare_worker
        from game.scene import preload_projectiles

        prepare_worker(self.world)           # the worker has every breakable mesh before the first shot
        preload_projectiles(self.world, [DEFAULTS.projectile_radius] + [p.radius for p in self.scenario.projectiles])

    def destructibles(self) -> list:
        from game.components import Destructible

        return list(self.world.store(Destructible).values())

    def apply_overrides(self) -> None:
        for d in self.destructibles():
            if self.seeds is not None:
                d.seeds = int(self.seeds)
            if self.method is not None:
                d.method = self.method

    def _next(self, override, field: str):
        """The override, else the objects' common value of ``field``, "per-object" where they differ, "-" without any."""
        if override is not None:
            return override
        vals = {getattr(d, field) for d in self.destructibles()}
        return next(iter(vals)) if len(vals) == 1 else ("per-object" if vals else "-")

    def current_method(self) -> str:
        """The method of the next breaks (:meth:`_next`)."""
        return self._next(self.method, "method")

    def current_seeds(self):
        """Seeds of the next breaks (:meth:`_next`)."""
        return self._next(self.seeds, "seeds")

    # -- actions (called by Controls) ------------------------------------------------------
    def window_size(self) -> tuple[int, int]:
        return self._window_size()

    def fire(self, x: float, y: float) -> int:
        """Shoot a projectile from the camera through window position (x, y)."""
        from game.scene import spawn_projectile

        w, h = self._window_size()
        origin, direction = self.camera.ray(float(x), float(y), max(w, 1), max(h, 1))
        eid = spawn_projectile(self.world, origin + direction * 0.05, direction * self.cfg.speed,
                               radius=DEFAULTS.projectile_radius, mass=self.cfg.projectile_mass,
                               color=DEFAULTS.projectile_color)
        self.projectiles += 1
        return eid

    def set_seeds(self, n: int) -> None:
        self.seeds = int(n)
        self.apply_overrides()
        self._say(f"next breaks: {n} seeds")

    def toggle_method(self) -> None:
        cycle = fracture.METHODS
        cur = self.current_method()
        self.method = cycle[(cycle.index(cur) + 1) % len(cycle)] if cur in cycle else "surface"
        self.apply_overrides()
        self._say(f"method: {self.method}")

    def reset(self) -> None:
        from game.scene import reset

        reset(self.world)
        self.spawn_scene()
        self.resets += 1
        self._say("scene reset")

    def toggle_pause(self) -> None:
        self.paused = not self.paused
        self._say("paused" if self.paused else "running")

    def toggle_help(self) -> None:
        self.show_help = not self.show_help

    def toggle_stats(self) -> None:
        self.show_stats = not self.show_stats

    def request_screenshot(self) -> None:
        self.shot_requested = True

    def take_screenshot_request(self) -> bool:
        """Whether a screenshot was asked for since the last call."""
        asked, self.shot_requested = self.shot_requested, False
        return asked

    def toggle_recording(self) -> None:
        """F9: the app starts or stops a video recording at its next frame."""
        self.record_requested = True

    def take_record_request(self) -> bool:
        """Whether F9 was pressed since the last call."""
        asked, self.record_requested = self.record_requested, False
        return asked

    def quit(self) -> None:
        self.quit_requested = True
