"""`shatter bench`: the benchmarks (Table 1 by default)."""
from __future__ import annotations

import fracture

from game.commands.common import DEFAULT_SIZE, parse_size
from game.errors import UsageError
from game.settings import BREAK_MODES

HELP = "run benchmarks: Table 1 destruction rows (default), --fracture-only, or --scene bodies"
DESCRIPTION = (
    "Benchmarks, headless on EGL. Default: the thesis's Table 1 reproduced per shape x seed count x method x "
    "break mode (budgeted, or the thesis's immediate one). "
    "--fracture-only times the fracture library alone; --scene bodies times the engine with N dynamic bodies."
)


def _int_list(text: str, option: str) -> list[int]:
    try:
        vals = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise UsageError(f"{option}: expected a comma-separated list of integers such as 10,50,100, "
                         f"got {text!r}") from None
    if not vals or min(vals) < 1:
        raise UsageError(f"{option}: expected positive integers such as 10,50,100, got {text!r}")
    return vals


def add_arguments(p):
    p.add_argument("--out", default=None, help="output folder (default out/bench/, out/bench-fracture/ or out/bench-bodies/)")
    p.add_argument("--fracture-only", action="store_true", help="time the fracture library only (no GL, no physics)")
    p.add_argument("--scene", choices=["table1", "bodies"], default="table1", help="which engine benchmark scene")
    p.add_argument("--seeds", default="10,50,100", help="seed counts, comma separated (default 10,50,100)")
    p.add_argument("--shapes", default="cylinder,cube,bunny",
                   help="shapes, comma separated: cylinder, cube, bunny, wall (a static wall on the ground) "
                        "(default cylinder,cube,bunny)")
    p.add_argument("--method", default="both", choices=[*fracture.METHODS, "both"], help="fracture method rows (default both)")
    p.add_argument("--mode", default="both", choices=[*BREAK_MODES, "both"],
                   help="break mode rows: budgeted (the game's), immediate (the thesis's: every fragment a body in "
                        "the impact frame) or both (default)")
    p.add_argument("--support", default="both", choices=["none", "graph", "both"],
                   help="support rows: none (every fragment a free body, the thesis), graph (bonded fragments stay "
                        "one body until damage breaks the bonds) or both (default)")
    p.add_argument("--no-baked", action="store_true",
                   help="leave out the baked rows (per case one budgeted row whose fragments were baked into a GLB "
                        "beforehand, as shatter bake writes them, and loaded at spawn: no fracture at the break)")
    p.add_argument("--no-control", action="store_true",
                   help="leave out the control rows (per shape the same shot at the same object, which cannot "
                        "break: the floor of the break rows' ratios on this machine; each row's ratios are also "
                        "reported over its shape's)")
    p.add_argument("--pace", action="store_true",
                   help="Table 1: pace the frames to 60 Hz, as a game locked to a 60 Hz display runs (each frame "
                        "sleeps out the rest of its 1/60 s, outside its timing): the fracture worker, which runs "
                        "on the wall clock, gets the time per frame such a game gives it; default: frames back "
                        "to back, as fast as the machine goes")
    p.add_argument("--worker-late", default="defer", choices=["defer", "wait"],
                   help="Table 1, budgeted rows: a worker fracture is taken in the first frame it is done in, "
                        "before or after the frame the cost model gives it (defer, as shatter play; default: no "
                        "frame waits, but when the break comes depends on the machine's load, so the rows differ "
                        "from run to run) or at that frame, waiting for it if it is not done (wait, as shatter "
                        "run: the rows' physics repeat exactly, for A/B comparisons)")
    p.add_argument("--bodies", default="100,1000", help="body counts for --scene bodies (default 100,1000)")
    p.add_argument("--size", default=DEFAULT_SIZE, help=f"framebuffer WxH (default {DEFAULT_SIZE})")
    p.add_argument("--video", action="store_true",
                   help="Table 1: also write one MP4 per row (0.5 s before the impact to 2.5 s after, with the "
                        "stats overlay), linked from report.md; ffmpeg shares the CPU, so time without it")
    p.add_argument("--repeat", type=int, default=20, help="repetitions per timing for --fracture-only (default 20)")


def run(args) -> int:
    seeds = _int_list(args.seeds, "--seeds")
    if args.fracture_only or args.scene != "table1":
        for flag, on in (("--video", getattr(args, "video", False)), ("--pace", getattr(args, "pace", False)),
                         ("--no-control", getattr(args, "no_control", False))):
            if on:
                raise UsageError(f"{flag} is for the Table 1 rows; drop --fracture-only / --scene bodies")
    methods = list(fracture.METHODS) if args.method == "both" else [args.method]
    if args.fracture_only:
        from game.bench.fracture_bench import main as bench_main

        return bench_main(seeds=seeds, methods=methods, repeat=args.repeat, out=args.out or "out/bench-fracture")
    size = parse_size(args.size)
    if args.scene == "bodies":
        from game.bench.bodies import main as bench_main

        return bench_main(counts=_int_list(args.bodies, "--bodies"), size=size, out=args.out or "out/bench-bodies")
    from game.bench.table1 import main as bench_main

    shapes = [s.strip() for s in args.shapes.split(",") if s.strip()]
    modes = list(BREAK_MODES) if args.mode == "both" else [args.mode]
    from game.video import VideoError

    try:
        return bench_main(shapes=shapes, seeds=seeds, methods=methods, size=size, out=args.out or "out/bench",
                          modes=modes, video=getattr(args, "video", False),
                          supports=["none", "graph"] if args.support == "both" else [args.support],
                          baked=not args.no_baked, worker_late=args.worker_late, control=not args.no_control,
                          pace=args.pace)
    except VideoError as exc:        # one line, as `shatter run --video` reports it
        import sys

        print(f"error: video failed: {exc}", file=sys.stderr)
        return 1
