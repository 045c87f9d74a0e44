"""`shatter bench --scene bodies`: the engine with N dynamic convex bodies, headless.

For each body count: boxes (3/4) and random convex hulls (1/4) dropped from a
grid onto the ground, a camera framing them, ``FRAMES`` frames of 1/60 s
(6 s) through the real loop (game.loop.Game: script, physics, destruction,
cleanup, render) into a 1280x720 EGL framebuffer. After each frame the bench
waits for the GPU (``ctx.finish()``: llvmpipe rasterises on worker threads),
and that wait counts in the frame time. The first ``WARMUP`` frames (shader
JIT) are not counted.

Two phases are reported apart (game.bench.metrics.phase_metrics): *falling*,
the counted frames of the first ``FALL_S`` seconds (the bodies drop from at
most 2.5 m: 0.7 s of fall, then the bounces), and *settled*, from the frame
after which the awake-body count (``FrameStats.awake_bodies``) never again
rises above its final value by more than 2 % of its peak, but not before
``FALL_S``. Where the count is not reported, or that leaves less than 0.5 s,
the settled phase is the last second (``settled_reached`` false or null).
The target: settled physics ms at most ``SETTLED_TARGET`` (10 %) of falling.

Writes ``DIR/results.json``: a list, one object per body count, with the keys
bodies, batches, frame_ms_median, frame_ms_p99, physics_ms, systems_ms,
render_ms, gpu_ms (medians over the first ``COMPARABLE_FRAMES`` counted
frames, the run these keys always described; gpu_ms null without a timer
query), then the phases' keys: physics_ms_falling, physics_ms_settled,
settled_physics_ratio, frame_ms_falling, frame_ms_settled,
awake_bodies_falling, awake_bodies_settled, settled_from_s, settled_reached
and settled_target_met (ratio <= ``SETTLED_TARGET``; null where not measured).
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from game.bench import metrics
from game.render.settings import DEFAULTS as RENDER_DEFAULTS

FRAMES = 360              # 6 s: the pile has come to rest (and, with sleeping, fallen asleep) well before the end
COMPARABLE_FRAMES = 240   # the first 4 s: what the overall keys were always measured over
WARMUP = 10
DELTA = 1.0 / 60.0
FALL_S = 1.5              # the falling phase: the first 1.5 s
SETTLED_TARGET = 0.10     # settled physics ms / falling physics ms, at most

#: results.json keys, in order
KEYS = ("bodies", "batches", "frame_ms_median", "frame_ms_p99", "physics_ms", "systems_ms", "render_ms", "gpu_ms",
        "physics_ms_falling", "physics_ms_settled", "settled_physics_ratio", "frame_ms_falling",
        "frame_ms_settled", "awake_bodies_falling", "awake_bodies_settled", "settled_from_s", "settled_reached",
        "settled_target_met")


def _shapes(n: int, rng):
    import trimesh

    from fracture import cube

    meshes = []
    for i in range(n):
        if i % 4 == 3:
            pts = rng.normal(size=(14, 3))
            pts = pts / np.linalg.norm(pts, axis=1, keepdims=True) * rng.uniform(0.15, 0.25)
            m = trimesh.convex.convex_hull(pts)
        else:
            m = cube(1.0)
            m.apply_scale(rng.uniform(0.22, 0.4, size=3))
        meshes.append(m)
    return meshes


def _camera_for(extent: float, size):
    from game.render import Camera

    d = max(extent, 4.0)
    return Camera(eye=(0.55 * d, 0.55 * d + 2.0, 0.95 * d), target=(0.0, 0.3, 0.0), aspect=size[0] / size[1],
                  far=max(300.0, 6.0 * d))


def run_one(n: int, size, ctx, fbo, frames: int = FRAMES, screenshot: str | None = None) -> dict:
    """Drop ``n`` bodies, run ``frames`` counted frames; returns the results.json object (:func:`summarise`)."""
    from game.loop import Game, freeze_heap
    from game.render import Renderer
    from game.scene import make_world, release, spawn_body

    rng = np.random.default_rng(n)
    renderer = Renderer(ctx, size, fbo=fbo)
    world = make_world(renderer=renderer, seed=n)
    side = int(math.ceil(math.sqrt(n)))
    spacing = 0.9
    palette = np.array([(0.78, 0.36, 0.28), (0.34, 0.52, 0.78), (0.86, 0.78, 0.58), (0.45, 0.68, 0.44),
                        (0.82, 0.80, 0.76)])
    for i, mesh in enumerate(_shapes(n, rng)):
        x = (i % side - (side - 1) / 2) * spacing
        z = (i // side - (side - 1) / 2) * spacing
        q = rng.normal(size=4)
        spawn_body(world, mesh, (x, rng.uniform(0.6, 2.5), z), q / np.linalg.norm(q), density=400.0,
                   color=tuple(palette[i % len(palette)]), name=f"body{i}")
    world.resources.camera = _camera_for(side * spacing, size)
    game = Game(world)
    freeze_heap()
    rows = []
    try:
        for f in range(frames + WARMUP):
            t0 = time.perf_counter()
            fs = game.frame(DELTA)
            ctx.finish()
            total = (time.perf_counter() - t0) * 1000.0
            if f >= WARMUP:
                rows.append((total, fs.physics_ms, fs.systems_ms, fs.render_ms,
                             renderer.stats.gpu_ms, renderer.stats.batches, fs.time, fs.awake_bodies))
        if screenshot:
            renderer.screenshot(screenshot)
    finally:
        release(world)
        renderer.release()
    return summarise(n, rows)


def summarise(n: int, rows: list[tuple]) -> dict:
    """The results.json object of one body count from its per-frame rows.

    ``rows``: (frame ms, physics ms, systems ms, render ms, GPU ms or None,
    batches, simulated time, awake bodies) per counted frame.
    """
    a = np.array([r[:4] for r in rows], dtype=np.float64)
    first = a[:COMPARABLE_FRAMES]
    gpu = [r[4] for r in rows[:COMPARABLE_FRAMES] if r[4] is not None]
    phases = metrics.phase_metrics([r[6] for r in rows], a[:, 1], a[:, 0], [r[7] for r in rows], fall_s=FALL_S)
    r3 = lambda v: None if v is None else round(float(v), 3)
    out = {
        "bodies": n,
        "batches": int(max(r[5] for r in rows)),
        "frame_ms_median": r3(np.median(first[:, 0])),
        "frame_ms_p99": r3(np.percentile(first[:, 0], 99)),
        "physics_ms": r3(np.median(first[:, 1])),
        "systems_ms": r3(np.median(first[:, 2])),
        "render_ms": r3(np.median(first[:, 3])),
        "gpu_ms": r3(np.median(gpu)) if gpu else None,
        **{k: (v if isinstance(v, bool) or v is None else r3(v)) for k, v in phases.items()},
    }
    out["settled_target_met"] = metrics.passes(out["settled_physics_ratio"], "<=", SETTLED_TARGET)
    return {k: out[k] for k in KEYS}


def _cell(v, width: int, digits: int = 2) -> str:
    return f"{'-':>{width}}" if v is None else f"{v:{width}.{digits}f}"


def _verdict(r: dict) -> str:
    """The target's verdict, and whether the settled phase was one."""
    met = {True: "pass", False: "FAIL", None: "-"}[r["settled_target_met"]]
    reached = {True: "", False: " (not settled: last 1 s)", None: " (awake bodies not counted: last 1 s)"}
    return f"settled/falling <= {SETTLED_TARGET:.0%}: {met}{reached[r['settled_reached']]}"


def main(counts=(100, 1000), size=RENDER_DEFAULTS.size, out="out/bench-bodies", frames: int = FRAMES) -> int:
    from game.backends import HeadlessBackend

    outdir = Path(out)
    outdir.mkdir(parents=True, exist_ok=True)
    backend = HeadlessBackend(size=tuple(size))
    results = []
    try:
        print(f"bodies bench: {backend.ctx.info['GL_RENDERER']}, {size[0]}x{size[1]}, {frames} frames of 1/60 s")
        print(f"{'bodies':>7} {'batches':>7} {'median':>8} {'p99':>8} {'physics':>8} {'systems':>8} {'render':>8} "
              f"{'gpu':>8} | {'phys fall':>9} {'phys settl':>10} {'ratio':>6} {'awake fall':>10} "
              f"{'awake settl':>11} {'settled from':>12}")
        for n in counts:
            r = run_one(int(n), tuple(size), backend.ctx, backend.fbo, frames,
                        screenshot=str(outdir / f"bodies_{n}.png"))
            results.append(r)
            gpu = "n/a" if r["gpu_ms"] is None else f"{r['gpu_ms']:8.2f}"
            print(f"{r['bodies']:7d} {r['batches']:7d} {r['frame_ms_median']:8.2f} {r['frame_ms_p99']:8.2f} "
                  f"{r['physics_ms']:8.2f} {r['systems_ms']:8.2f} {r['render_ms']:8.2f} {gpu:>8} | "
                  f"{_cell(r['physics_ms_falling'], 9)} {_cell(r['physics_ms_settled'], 10)} "
                  f"{_cell(r['settled_physics_ratio'], 6, 3)} {_cell(r['awake_bodies_falling'], 10, 0)} "
                  f"{_cell(r['awake_bodies_settled'], 11, 0)} {_cell(r['settled_from_s'], 10)} s "
                  f"{_verdict(r)}", flush=True)
    finally:
        backend.close()
    try:
        import os

        load = os.getloadavg()
        print(f"load average after the run: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cores "
              "(other processes on these cores slow physics and llvmpipe alike)")
    except (OSError, AttributeError):
        pass
    (outdir / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {outdir / 'results.json'}")
    return 0
