"""`shatter run SCENARIO.toml`: run a scripted impact scenario headless and write its metrics."""
from __future__ import annotations

from game.errors import UsageError

HELP = "run a TOML impact scenario headless; writes metrics.json and screenshots"
DESCRIPTION = (
    "Run a scenario file headless (EGL) and deterministically: fixed 1/60 s frames, seeded fracture. "
    "Writes OUT/metrics.json (per-frame ms, break events, final bodies) and OUT/shot_<t>s.png for --shots."
)


def add_arguments(p):
    from game.data import shipped_scenarios

    p.add_argument("scenario", help="scenario file (TOML), or the name of a shipped one: "
                   + ", ".join(shipped_scenarios()))
    p.add_argument("--out", default=None, help="output folder (default out/<scenario name>/)")
    p.add_argument("--shots", default="", help="simulated times for screenshots, comma separated, e.g. 0.5,2,4")
    p.add_argument("--duration", type=float, default=None, help="override the scenario's duration (s)")
    from game.commands.common import DEFAULT_SIZE

    p.add_argument("--size", default=DEFAULT_SIZE, help=f"framebuffer WxH (default {DEFAULT_SIZE})")
    p.add_argument("--no-render", action="store_true", help="physics and fracture only (no GL, no screenshots)")
    p.add_argument("--progress", action="store_true", help="show a progress bar")
    p.add_argument("--no-worker", action="store_true",
                   help="fracture on the main thread instead of the warm worker process")


def parse_times(text: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise UsageError(f"--shots expects comma-separated seconds like 0.5,2,4, got {text!r}") from None
    if any(v < 0 for v in vals):
        raise UsageError(f"--shots times must be >= 0, got {text!r}")
    return vals


def run(args) -> int:
    from game import scenario
    from game.commands.common import parse_size
    from game.runner import run_scenario

    sc = scenario.load(args.scenario)
    if args.duration is not None and not args.duration > 0:
        raise UsageError(f"--duration must be > 0, got {args.duration}")
    shots = parse_times(args.shots)
    if shots and args.no_render:
        raise UsageError("--shots needs rendering; drop --no-render")
    out = args.out or f"out/{sc.name}"
    m = run_scenario(sc, out, shots=shots, render=not args.no_render, size=parse_size(args.size),
                     duration=args.duration, progress=args.progress, worker=not getattr(args, "no_worker", False))
    s = m["summary"]
    print(f"{sc.name}: {s['frames']} frames, {s['breaks']} breaks, {s['fragments']} fragments, "
          f"{s['bodies_final']} bodies at the end; frame ms median {s['frame_ms_median']:.2f} "
          f"p99 {s['frame_ms_p99']:.2f} max {s['frame_ms_max']:.2f}; wrote {out}/metrics.json")
    for e in m["events"]:
        print(f"  t={e['time']:.3f}s {e['object']}: {e['fragments']} fragments "
              f"(fracture {e['fracture_ms']:.2f} ms, spawn {e['spawn_ms']:.2f} ms, upload {e['upload_ms']:.2f} ms)")
    return 0
