"""`shatter demo` (what `make demo` runs): the playable window where a display exists, else a headless scenario."""
from __future__ import annotations

from game.commands.common import DEFAULT_SIZE
from game.data import scenario_dir

HELP = "the playable window when a display exists; headless: run the demo scenario and write its report"
DESCRIPTION = (
    "With a display: `shatter play` on the default scene. Without one: runs scenarios/stack.toml headless "
    "and writes out/demo/metrics.json, screenshots before, during and after the impacts, and out/demo/demo.mp4 "
    "(the whole run with the stats overlay)."
)
DEMO_SCENARIO = scenario_dir() / "stack.toml"


def add_arguments(p):
    p.add_argument("--headless", action="store_true", help="run the headless scenario even when a display exists")
    p.add_argument("--out", default="out/demo", help="output folder for the headless run (default out/demo)")
    p.add_argument("--no-video", action="store_true", help="headless: skip OUT/demo.mp4")


def run(args) -> int:
    from game.backends import _display_available

    if not args.headless and _display_available():
        from game.commands import play

        return play.run(play.default_args())
    import argparse

    from game.commands import run as run_cmd

    video = None if getattr(args, "no_video", False) else f"{args.out}/demo.mp4"
    print(f"no display: running the demo scenario headless (open the screenshots{' and demo.mp4' if video else ''} "
          f"in {args.out}/)")
    ns = argparse.Namespace(scenario=str(DEMO_SCENARIO), out=args.out, shots="0.5,1.0,1.7,2.6,5.0",
                            duration=None, size=DEFAULT_SIZE, no_render=False, progress=True,
                            video=video, video_size=None, video_overlay=video is not None)
    return run_cmd.run(ns)
