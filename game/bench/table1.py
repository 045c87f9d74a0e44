"""`shatter bench`: the thesis's Table 1, reproduced with numbers and extended.

Per row (shape x method x seed count) a fresh headless scene: ground, the
object resting on it, a projectile that reaches it at t = 1.0 s, run to
t = 4.0 s with fixed 1/60 s frames. Every frame is timed on the CPU including
``ctx.finish()`` (so llvmpipe's rasterisation is inside the number, as a
swap would put it). Writes results.json, report.md, frametime.png and
before/after screenshots into the output folder.
"""
from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import numpy as np

from game.render.settings import DEFAULTS as RENDER_DEFAULTS

FRAME_DELTA = 1.0 / 60.0
IMPACT_TIME = 1.0
END_TIME = 4.0
PROJECTILE_SPEED = 20.0
PROJECTILE_LEAD = 2.0      # metres between projectile and object surface at launch

#: Table 1 of the thesis (Unity 6, cylinder, "high-performance PC"): seeds -> (batches, tris, verts, shadow casters).
THESIS_TABLE1 = {10: (53, 6300, 7000, 24), 50: (112, 5200, 7200, 49), 100: (189, 5200, 7400, 84)}

KEYS = ("shape", "method", "seeds", "fragments", "batches", "triangles", "vertices", "shadow_casters",
        "frame_ms_before", "impact_frame_ms", "frame_ms_p99_after", "frame_ms_max_after", "fps_before",
        "fps_after", "fracture_ms", "spawn_ms", "upload_ms", "release_max_speed", "below_ground")

SHAPES = {
    # name: (rest height of the centre, half extent along the projectile's path, impact height)
    "cylinder": (1.0, 0.5, 1.2),
    "cube": (0.5, 0.5, 0.6),
}


def machine_description() -> str:
    import os

    return f"{platform.system()} {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"


def run_row(ctx, shape: str, method: str, seeds: int, size, out: Path, shots: bool, pbar=None) -> tuple[dict, list]:
    """One Table 1 row; returns (the results.json row, per-frame ms list)."""
    import fracture

    from game.components import Destructible, FragmentOf, Transform
    from game.loop import Game, freeze_heap
    from game.render.camera import Camera
    from game.render.renderer import Renderer
    from game.scene import make_world, release, spawn_body, spawn_projectile

    rest_y, half, hit_y = SHAPES[shape]
    renderer = Renderer(ctx, size)
    camera = Camera(eye=(3.2, 2.2, 3.6), target=(0.0, rest_y * 0.8, 0.0), aspect=size[0] / size[1])
    world = make_world(renderer=renderer, gravity=True, seed=seeds)
    world.resources.camera = camera
    try:
        spawn_body(world, fracture.shape_by_name(shape), (0.0, rest_y, 0.0), density=500.0, name=shape, kind=shape,
                   destructible=Destructible(seeds=seeds, method=method, threshold=5.0, density=500.0))
        launch = IMPACT_TIME - PROJECTILE_LEAD / PROJECTILE_SPEED
        z0 = half + 0.1 + PROJECTILE_LEAD
        world.resources.script.add(
            launch, lambda w: spawn_projectile(w, (0.0, hit_y, z0), (0.0, 0.0, -PROJECTILE_SPEED), 0.1, 2.0))
        game = Game(world)
        freeze_heap()
        clock = world.resources.clock
        ms, times, stats = [], [], []
        n = int(round(END_TIME / FRAME_DELTA))
        for i in range(n):
            t0 = time.perf_counter()
            fs = game.frame(FRAME_DELTA)
            ctx.finish()
            ms.append((time.perf_counter() - t0) * 1000.0)
            times.append(clock.time)
            stats.append(fs)
            if shots and abs(clock.time - (IMPACT_TIME - 0.05)) < FRAME_DELTA / 2:
                renderer.screenshot(str(out / f"{shape}_{method}_{seeds}_before.png"))
            if pbar is not None:
                pbar.update(1)
        if shots:
            renderer.screenshot(str(out / f"{shape}_{method}_{seeds}_after.png"))
        breaks = world.resources.breaks
        ms_a, times_a = np.asarray(ms), np.asarray(times)
        before = ms_a[times_a < IMPACT_TIME - 1e-9][-60:]
        if breaks:
            b = breaks[0]
            impact_idx = int(np.searchsorted(times_a, b.time - 1e-9))
        else:
            b, impact_idx = None, int(np.searchsorted(times_a, IMPACT_TIME))
        after = ms_a[impact_idx + 1: impact_idx + 61]
        # The renderer skips the shadow pass while nothing moves, so the draw-call
        # count varies by a pass from frame to frame: report the fullest frame of
        # the last second (every pass drawn), the cost a moving scene pays.
        last = max(stats[-60:], key=lambda s: (s.batches, s.triangles))
        below = sum(1 for _, tr, _f in world.query(Transform, FragmentOf) if tr.position[1] < 0.0)
        row = {
            "shape": shape,
            "method": method,
            "seeds": seeds,
            "fragments": b.fragments if b else 0,
            "batches": last.batches,
            "triangles": last.triangles,
            "vertices": last.vertices,
            "shadow_casters": last.shadow_casters,
            "frame_ms_before": float(np.median(before)),
            "impact_frame_ms": float(ms_a[impact_idx]),
            "frame_ms_p99_after": float(np.percentile(after, 99)),
            "frame_ms_max_after": float(after.max()),
            "fps_before": float(1000.0 / np.median(before)),
            "fps_after": float(1000.0 / np.median(after)),
            "fracture_ms": b.fracture_ms if b else None,
            "spawn_ms": b.spawn_ms if b else None,
            "upload_ms": b.upload_ms if b else None,
            "release_max_speed": None,
            "below_ground": int(below),
        }
    finally:
        release(world)
        renderer.release()
    row["release_max_speed"] = float(release_max_speed(shape, seeds, method))
    return row, ms


def release_max_speed(shape, seeds: int, method: str = "surface", seed: int = 0, seconds: float = 1.0,
                      settings: dict | None = None) -> float:
    """Largest fragment speed (m/s) ``seconds`` after breaking ``shape`` at rest, gravity off, no impulse.

    ``shape`` is a name for :func:`fracture.shape_by_name` or a trimesh. This
    measures how much the fragments push each other apart by themselves
    (thesis 6.3: overlapping colliders "explode"); ideally 0.
    """
    import fracture

    from game.components import Destructible, FragmentOf, Velocity
    from game.events import BreakRequest
    from game.loop import Game
    from game.scene import make_world, release, spawn_body

    mesh = fracture.shape_by_name(shape) if isinstance(shape, str) else shape
    world = make_world(renderer=None, gravity=False, seed=seed,
                       settings={"rest_despawn_s": None, **(settings or {})})
    try:
        eid = spawn_body(world, mesh, (0.0, 5.0, 0.0), destructible=Destructible(seeds=int(seeds), method=method),
                         name=str(shape) if isinstance(shape, str) else "mesh")
        world.events.post(BreakRequest(eid, reason="release_max_speed"))
        game = Game(world)
        game.frame(0.0)  # the break happens here, before any step touches the fragments
        if world.alive(eid):
            raise RuntimeError(f"{shape!r} did not break with {seeds} seeds ({method})")
        game.run_for(seconds)
        speeds = [np.linalg.norm(v.linear) for e, v, _ in world.query(Velocity, FragmentOf)]
        return float(max(speeds)) if speeds else 0.0
    finally:
        release(world)


def write_report(rows: list[dict], curves: list[tuple[str, list]], out: Path, size) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(11, 5.5), dpi=110)
    colours = plt.get_cmap("tab20").colors
    for k, (label, ms) in enumerate(curves):
        # more rows than a palette has colours: the volume method's rows are dashed
        ax.plot(np.arange(len(ms)), ms, lw=1.0, label=label, color=colours[k % len(colours)],
                ls="--" if " volume " in f" {label} " else "-")
    impact_frame = int(round(IMPACT_TIME / FRAME_DELTA)) - 1
    ax.axvline(impact_frame, color="k", ls="--", lw=0.8, label=f"impact (t = {IMPACT_TIME:.1f} s)")
    ax.axhline(1000 / 60, color="r", ls=":", lw=0.8, label="16.7 ms (60 FPS)")
    ax.set_xlabel("frame (1/60 s of simulated time each)")
    ax.set_ylabel("frame time, ms (CPU + glFinish)")
    ax.set_title(f"shatter Table 1 scenes, headless {size[0]}x{size[1]}: {machine_description()}")
    ax.legend(fontsize=7, ncol=3)
    ax.set_ylim(bottom=0)
    fig.tight_layout()
    fig.savefig(out / "frametime.png")
    plt.close(fig)

    lines = [
        "# Table 1, reproduced and extended",
        "",
        f"Machine: {machine_description()}; renderer: headless EGL {size[0]}x{size[1]}. "
        f"Projectile reaches the object at t = {IMPACT_TIME} s; frames are fixed 1/60 s steps of simulated time, "
        "timed on the CPU including glFinish. 'before' = median of the second before the impact; "
        "'after' = the second after the impact frame.",
        "",
        "| shape | method | seeds | fragments | batches | tris | verts | shadow casters | ms before | impact ms | p99 after | max after | FPS before | FPS after | fracture ms | spawn ms | upload ms | release max speed m/s | below ground |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    f = lambda v, d=2: "-" if v is None else (f"{v:.{d}f}" if isinstance(v, float) else str(v))
    for r in rows:
        lines.append("| " + " | ".join([
            r["shape"], r["method"], str(r["seeds"]), str(r["fragments"]), str(r["batches"]), str(r["triangles"]),
            str(r["vertices"]), str(r["shadow_casters"]), f(r["frame_ms_before"]), f(r["impact_frame_ms"]),
            f(r["frame_ms_p99_after"]), f(r["frame_ms_max_after"]), f(r["fps_before"], 0), f(r["fps_after"], 0),
            f(r["fracture_ms"]), f(r["spawn_ms"]), f(r["upload_ms"]), f(r["release_max_speed"], 4),
            str(r["below_ground"])]) + " |")
    lines += [
        "",
        "## The thesis's Table 1 (Unity 6, cylinder, high-performance PC)",
        "",
        "| seeds | batches | tris | verts | shadow casters | frame-rate impact |",
        "|---|---|---|---|---|---|",
    ]
    for s, (b, t, v, c) in THESIS_TABLE1.items():
        lines.append(f"| {s} | {b} | {t} | {v} | {c} | \"No noticeable difference\" |")
    lines += ["", "## Against the targets", ""]
    for r in rows:
        ratio = r["impact_frame_ms"] / r["frame_ms_before"] if r["frame_ms_before"] else float("nan")
        lines.append(
            f"- {r['shape']}/{r['method']}/{r['seeds']}: impact frame {ratio:.2f}x the median before "
            f"(target <= 1.5x at 100 seeds); release max speed {f(r['release_max_speed'], 4)} m/s (target < 0.01)")
    by = {}
    for r in rows:
        by.setdefault((r["shape"], r["method"]), set()).add(r["batches"])
    for (s, m), b in by.items():
        lines.append(f"- batches across seed counts for {s}/{m}: {sorted(b)} "
                     f"({'constant' if len(b) == 1 else 'NOT constant'}; Unity rose 53 -> 112 -> 189)")
    lines += ["", "![frame time](frametime.png)", ""]
    (out / "report.md").write_text("\n".join(lines))


def main(shapes, seeds, methods, size=RENDER_DEFAULTS.size, out="out/bench", shots: bool = True) -> int:
    from tqdm import tqdm

    from game.backends import HeadlessBackend
    from game.errors import UsageError

    bad = [s for s in shapes if s not in SHAPES]
    if bad:
        raise UsageError(f"unknown shape {bad[0]!r} for the Table 1 bench; expected one of {', '.join(SHAPES)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    combos = [(m, s, n) for m in methods for s in shapes for n in seeds]
    frames_per_row = int(round(END_TIME / FRAME_DELTA))
    rows, curves = [], []
    backend = HeadlessBackend(size=size)
    try:
        with tqdm(total=len(combos) * frames_per_row, desc="table1", unit="frame") as pbar:
            for method, shape, n in combos:
                pbar.set_postfix_str(f"{shape}/{method}/{n}")
                row, ms = run_row(backend.ctx, shape, method, n, size, out, shots, pbar)
                rows.append({k: row[k] for k in KEYS})
                curves.append((f"{shape} {method} {n}", ms))
    finally:
        backend.close()
    (out / "results.json").write_text(json.dumps(rows, indent=1))
    write_report(rows, curves, out, size)
    print(f"{'shape':9} {'method':8} {'seeds':>5} {'frags':>5} {'batch':>5} {'tris':>6} {'verts':>6} {'cast':>4} "
          f"{'before':>7} {'impact':>7} {'p99':>7} {'max':>7} {'frac':>6} {'spawn':>6} {'upl':>6} {'release':>8} {'below':>5}")
    for r in rows:
        print(f"{r['shape']:9} {r['method']:8} {r['seeds']:5d} {r['fragments']:5d} {r['batches']:5d} "
              f"{r['triangles']:6d} {r['vertices']:6d} {r['shadow_casters']:4d} {r['frame_ms_before']:7.2f} "
              f"{r['impact_frame_ms']:7.2f} {r['frame_ms_p99_after']:7.2f} {r['frame_ms_max_after']:7.2f} "
              f"{(r['fracture_ms'] or 0):6.2f} {(r['spawn_ms'] or 0):6.2f} {(r['upload_ms'] or 0):6.2f} "
              f"{r['release_max_speed']:8.4f} {r['below_ground']:5d}")
    print(f"wrote {out}/results.json, report.md, frametime.png")
    return 0
