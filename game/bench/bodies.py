"""`shatter bench --scene bodies`: the engine with N dynamic convex bodies, headless.

For each body count: boxes (3/4) and random convex hulls (1/4) dropped from a
grid onto the ground, a camera framing them, ``FRAMES`` frames of 1/60 s
through the real loop (game.loop.Game: script, physics, destruction, cleanup,
render) into a 1280x720 EGL framebuffer. After each frame the bench waits for
the GPU (``ctx.finish()``: llvmpipe rasterises on worker threads), and that
wait counts in the frame time. The first ``WARMUP`` frames (shader JIT) are not
counted.

Writes ``DIR/results.json``: a list, one object per body count, with exactly
the keys bodies, batches, frame_ms_median, frame_ms_p99, physics_ms,
systems_ms, render_ms, gpu_ms (medians; gpu_ms null without a timer query).
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from game.render.settings import DEFAULTS as RENDER_DEFAULTS

FRAMES = 240
WARMUP = 10
DELTA = 1.0 / 60.0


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
                             renderer.stats.gpu_ms, renderer.stats.batches, fs.bodies))
        if screenshot:
            renderer.screenshot(screenshot)
    finally:
        release(world)
        renderer.release()
    a = np.array([r[:4] for r in rows], dtype=np.float64)
    gpu = [r[4] for r in rows if r[4] is not None]
    return {
        "bodies": n,
        "batches": int(max(r[5] for r in rows)),
        "frame_ms_median": round(float(np.median(a[:, 0])), 3),
        "frame_ms_p99": round(float(np.percentile(a[:, 0], 99)), 3),
        "physics_ms": round(float(np.median(a[:, 1])), 3),
        "systems_ms": round(float(np.median(a[:, 2])), 3),
        "render_ms": round(float(np.median(a[:, 3])), 3),
        "gpu_ms": round(float(np.median(gpu)), 3) if gpu else None,
    }


def main(counts=(100, 1000), size=RENDER_DEFAULTS.size, out="out/bench-bodies", frames: int = FRAMES) -> int:
    from game.backends import HeadlessBackend

    outdir = Path(out)
    outdir.mkdir(parents=True, exist_ok=True)
    backend = HeadlessBackend(size=tuple(size))
    results = []
    try:
        print(f"bodies bench: {backend.ctx.info['GL_RENDERER']}, {size[0]}x{size[1]}, {frames} frames of 1/60 s")
        print(f"{'bodies':>7} {'batches':>7} {'median':>8} {'p99':>8} {'physics':>8} {'systems':>8} {'render':>8} {'gpu':>8}")
        for n in counts:
            r = run_one(int(n), tuple(size), backend.ctx, backend.fbo, frames,
                        screenshot=str(outdir / f"bodies_{n}.png"))
            results.append(r)
            gpu = "n/a" if r["gpu_ms"] is None else f"{r['gpu_ms']:8.2f}"
            print(f"{r['bodies']:7d} {r['batches']:7d} {r['frame_ms_median']:8.2f} {r['frame_ms_p99']:8.2f} "
                  f"{r['physics_ms']:8.2f} {r['systems_ms']:8.2f} {r['render_ms']:8.2f} {gpu:>8}", flush=True)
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
