"""`shatter play` defaults, written once (:data:`DEFAULTS`), and one session's configuration (:class:`PlayConfig`).

The command line (game/commands/play.py) takes its option defaults and their
``--help`` texts from :data:`DEFAULTS`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path


@dataclass(frozen=True)
class PlaySettings:
    """Defaults of the playable window."""

    window_size: tuple[int, int] = (1280, 720)      # framebuffer pixels
    cleanup_seconds: float = 8.0                    # despawn fragments at rest this long (simulated s)
    max_fragments: int = 2000                       # despawn the oldest fragments beyond this many
    projectile_speed: float = 25.0                  # m/s
    projectile_mass: float = 4.0                    # kg
    projectile_radius: float = 0.12                 # m
    projectile_color: tuple[float, float, float] = (0.16, 0.17, 0.2)
    fixed_delta: float = 1.0 / 60.0                 # s a frame when frames are counted (--frames: reproducible)
    font_px: int = 15                               # overlay text height at 720 window lines (scaled with it)
    font_lines: int = 720


DEFAULTS = PlaySettings()


@dataclass
class PlayConfig:
    """One `shatter play` session: the scenario, the options, and the scripted input of test runs."""

    scenario: Path
    size: tuple = DEFAULTS.window_size
    seeds: int | None = None                        # None: each object's own
    method: str | None = None                       # None: each object's own
    cleanup_seconds: float | None = DEFAULTS.cleanup_seconds   # None: never
    max_fragments: int = DEFAULTS.max_fragments     # 0: no limit
    speed: float = DEFAULTS.projectile_speed
    projectile_mass: float = DEFAULTS.projectile_mass
    frames: int | None = None                       # quit after this many (fixed steps); None: run until closed
    screenshot: str | None = None
    screenshots_at: dict = field(default_factory=dict)    # frame -> [paths]
    fire_at: dict = field(default_factory=dict)           # frame -> [(x, y)]
    overlay: bool = True
    help: bool = True
    vsync: bool = True
    font_px: int | None = None      # None: from the window height
    no_break: bool = False          # nothing can break (game.scenario.without_breaking): the shots' own cost
    frame_log: str | None = None    # CSV of every frame's times and counts, written at exit

    def font_px_for(self, height: int) -> int:
        """Overlay text height for a window ``height`` pixels tall."""
        return self.font_px or max(10, round(DEFAULTS.font_px * height / DEFAULTS.font_lines))
