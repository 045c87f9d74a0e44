"""`shatter play [SCENARIO.toml]`: the playable window (GLFW) on a scenario, by default scenarios/playground.toml."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import fracture

from game.commands.common import parse_size
from game.data import scenario_dir
from game.errors import UsageError
from game.play.controls import controls_text
from game.play.settings import DEFAULTS, PlayConfig

HELP = "open the playable window: click to shoot, break things, watch the frame cost"
DESCRIPTION = (
    "Open a window on SCENARIO (default: scenarios/playground.toml, the thesis's cylinder, a 1 m cube, the "
    f"Stanford bunny and more). Controls: {controls_text()} --frames, --fire-at and --screenshot "
    "play it without a person (tests)."
)
DEFAULT_SCENARIO = scenario_dir() / "playground.toml"
NO_DISPLAY = ("no display found ($DISPLAY is not set); run a scenario headless with "
              "'shatter run scenarios/cylinder.toml'")


def add_arguments(p):
    d = DEFAULTS
    size = f"{d.window_size[0]}x{d.window_size[1]}"
    p.add_argument("scenario", nargs="?", default=None, metavar="SCENARIO.toml",
                   help="scenario file (default scenarios/playground.toml)")
    p.add_argument("--seeds", type=int, default=None, metavar="N",
                   help="seeds for every break (default: each object's own, from the scenario)")
    p.add_argument("--method", choices=list(fracture.METHODS), default=None,
                   help="fracture method for every break (default: each object's own)")
    p.add_argument("--size", default=size, help=f"window size WxH (default {size})")
    p.add_argument("--cleanup-seconds", type=float, default=d.cleanup_seconds, metavar="S",
                   help=f"despawn fragments at rest for S simulated seconds (default {d.cleanup_seconds:g}; 0 = never)")
    p.add_argument("--max-fragments", type=int, default=d.max_fragments, metavar="N",
                   help=f"despawn the oldest fragments beyond N live ones (default {d.max_fragments}; 0 = no limit)")
    p.add_argument("--speed", type=float, default=d.projectile_speed,
                   help=f"projectile speed in m/s (default {d.projectile_speed:g})")
    p.add_argument("--projectile-mass", type=float, default=d.projectile_mass, metavar="KG",
                   help=f"projectile mass in kg (default {d.projectile_mass:g}; radius {d.projectile_radius:g} m)")
    p.add_argument("--no-overlay", action="store_true", help="start with the stats overlay and help hidden")
    p.add_argument("--no-help", action="store_true", help="start with the help panel hidden")
    p.add_argument("--frames", type=int, default=None, metavar="N",
                   help="quit after N frames; frames then advance a fixed 1/60 s (reproducible)")
    p.add_argument("--screenshot", default=None, metavar="PATH", help="save the last frame as PNG at exit")
    p.add_argument("--screenshot-at", action="append", default=[], metavar="FRAME:PATH",
                   help="save frame FRAME (from 0) as PNG; repeatable")
    p.add_argument("--fire-at", action="append", default=[], metavar="FRAME:X,Y",
                   help="click at window position X,Y (pixels from the top-left) on frame FRAME; repeatable")
    p.add_argument("--no-vsync", action="store_true", help="do not wait for the display's refresh")
    p.add_argument("--no-break", action="store_true",
                   help="nothing breaks: the scenario's objects lose their destructible settings and its scripted "
                        "breaks are dropped (the same scene and shots: what they cost without a break)")
    p.add_argument("--frame-log", default=None, metavar="PATH",
                   help="write every frame's wall ms, physics / render CPU / GPU ms, bodies, awake bodies, shots "
                        "and breaks to PATH (CSV) at exit")


def default_args() -> argparse.Namespace:
    """The defaults of every option, as `shatter demo` passes them."""
    p = argparse.ArgumentParser(add_help=False)
    add_arguments(p)
    return p.parse_args([])


def _frame_key(text: str, opt: str, what: str) -> tuple[int, str]:
    frame, sep, rest = text.partition(":")
    try:
        n = int(frame)
    except ValueError:
        n = -1
    if not sep or n < 0 or not rest:
        raise UsageError(f"{opt} expects FRAME:{what} with FRAME >= 0, got {text!r}")
    return n, rest


def parse_fire(items) -> dict:
    out: dict = {}
    for text in items:
        n, rest = _frame_key(text, "--fire-at", "X,Y")
        try:
            x, y = (float(v) for v in rest.split(","))
        except ValueError:
            raise UsageError(f"--fire-at expects FRAME:X,Y (window pixels), got {text!r}") from None
        out.setdefault(n, []).append((x, y))
    return out


def parse_shots(items) -> dict:
    out: dict = {}
    for text in items:
        n, path = _frame_key(text, "--screenshot-at", "PATH")
        out.setdefault(n, []).append(path)
    return out


def config(args):
    """Validate ``args`` into a :class:`game.play.settings.PlayConfig` (raises UsageError)."""
    if args.seeds is not None and not 1 <= args.seeds <= fracture.MAX_SEEDS:
        raise UsageError(f"--seeds must be between 1 and {fracture.MAX_SEEDS}, got {args.seeds}")
    if args.frames is not None and args.frames < 1:
        raise UsageError(f"--frames must be at least 1, got {args.frames}")
    if not args.speed > 0:
        raise UsageError(f"--speed must be > 0 m/s, got {args.speed}")
    if not args.projectile_mass > 0:
        raise UsageError(f"--projectile-mass must be > 0 kg, got {args.projectile_mass}")
    if args.cleanup_seconds < 0:
        raise UsageError(f"--cleanup-seconds must be >= 0 (0 = never), got {args.cleanup_seconds}")
    if args.max_fragments < 0:
        raise UsageError(f"--max-fragments must be >= 0 (0 = no limit), got {args.max_fragments}")
    scenario = Path(args.scenario) if args.scenario else DEFAULT_SCENARIO
    return PlayConfig(
        scenario=scenario, size=parse_size(args.size), seeds=args.seeds, method=args.method,
        cleanup_seconds=args.cleanup_seconds or None, max_fragments=args.max_fragments, speed=args.speed,
        projectile_mass=args.projectile_mass,
        frames=args.frames, screenshot=args.screenshot, screenshots_at=parse_shots(args.screenshot_at),
        fire_at=parse_fire(args.fire_at), overlay=not args.no_overlay, help=not args.no_help,
        vsync=not args.no_vsync and args.frames is None, no_break=args.no_break, frame_log=args.frame_log,
    )


def run(args) -> int:
    from game.backends import NoDisplayError, _display_available

    cfg = config(args)                   # bad options first: they are wrong with or without a display
    if not _display_available():
        raise UsageError(NO_DISPLAY)
    from game import scenario

    scenario.load(cfg.scenario)          # a bad file is an error line before any window opens
    from game.play.app import PlayApp, summary_line

    try:
        app = PlayApp(cfg)
    except NoDisplayError as exc:
        raise UsageError(f"{exc}; run a scenario headless with 'shatter run scenarios/cylinder.toml'") from None
    try:
        summary = app.run()
    finally:
        app.close()
    print(summary_line(summary))
    sys.stdout.flush()
    return 0
