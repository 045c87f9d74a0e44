"""`shatter run SCENARIO.toml`: run a scripted impact scenario headless and write its metrics."""
from __future__ import annotations

import sys

from game.errors import UsageError
from game.video import VideoError

HELP = "run a TOML impact scenario headless; writes metrics.json and screenshots"
DESCRIPTION = (
    "Run a scenario file headless (EGL) and deterministically: fixed 1/60 s frames, seeded fracture. "
    "Writes OUT/metrics.json (per-frame ms, break events, final bodies) and OUT/shot_<t>s.png for --shots; "
    "--video records every frame into an MP4 (H.264) or a GIF as it runs."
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
    p.add_argument("--video", default=None, metavar="OUT.mp4|OUT.gif",
                   help="record every frame (60 per simulated second) into an H.264 MP4, or a GIF "
                        "(20 fps, 480 px wide unless --video-size)")
    p.add_argument("--video-size", default=None, metavar="WxH",
                   help="the video's size (default the framebuffer's, --size; ffmpeg scales)")
    p.add_argument("--video-overlay", action="store_true",
                   help="draw the stats overlay (FPS, frame ms, last break's stages, frame-time graph) on the video")


def parse_times(text: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise UsageError(f"--shots expects comma-separated seconds like 0.5,2,4, got {text!r}") from None
    if any(v < 0 for v in vals):
        raise UsageError(f"--shots times must be >= 0, got {text!r}")
    return vals


def video_request(args):
    """The checked :class:`game.video.VideoSpec` of ``--video``/``--video-size``/``--video-overlay``, or None;
    a UsageError (before anything runs) for a bad path, extension or size, or options without ``--video``."""
    from game.video import video_spec

    path = getattr(args, "video", None)
    size, overlay = getattr(args, "video_size", None), getattr(args, "video_overlay", False)
    if path is None:
        if size is not None or overlay:
            raise UsageError("--video-size and --video-overlay need --video OUT.mp4")
        return None
    if args.no_render:
        raise UsageError("--video needs rendering; drop --no-render")
    return video_spec(path, size, overlay)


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
    video = video_request(args)
    out = args.out or f"out/{sc.name}"
    try:
        m = run_scenario(sc, out, shots=shots, render=not args.no_render, size=parse_size(args.size),
                         duration=args.duration, progress=args.progress, worker=not getattr(args, "no_worker", False),
                         video=video)
    except VideoError as exc:        # metrics.json is written; the video is not
        print(f"error: video failed: {exc} (wrote {out}/metrics.json)", file=sys.stderr)
        return 1
    s = m["summary"]
    print(f"{sc.name}: {s['frames']} frames, {s['breaks']} breaks, {s['fragments']} fragments, "
          f"{s['bodies_final']} bodies at the end; frame ms median {s['frame_ms_median']:.2f} "
          f"p99 {s['frame_ms_p99']:.2f} max {s['frame_ms_max']:.2f}; wrote {out}/metrics.json"
          + (f" and {video.path}" if video else ""))
    for e in m["events"]:
        print(f"  t={e['time']:.3f}s {e['object']}: {e['fragments']} fragments "
              f"(fracture {e['fracture_ms']:.2f} ms, spawn {e['spawn_ms']:.2f} ms, upload {e['upload_ms']:.2f} ms)")
    return 0
