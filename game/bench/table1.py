"""`shatter bench`: the thesis's Table 1, reproduced with numbers and extended.

Per row (shape x method x seed count x break mode) a fresh headless scene:
ground, the object resting on it, a projectile that reaches it at t = 1.0 s,
run to t = 4.0 s with fixed 1/60 s frames. Every frame is timed on the CPU
including ``ctx.finish()`` (so llvmpipe's rasterisation is inside the number,
as a swap would put it). The frame-rate cost of the break (hitch, FPS after,
settled frame, latency, the split of the frame: game/bench/metrics.py) is
computed from the loop's per-frame stats and the break records. Before the
rows, one *control* per shape (:func:`run_control`): the same shot at the same
object, which cannot break; each row's ratios are also given over its
control's, what the break costs beyond the shot. Writes results.json,
controls.json, report.md, frametime.png (game/bench/report.py) and
before/after screenshots into the output folder.
"""
from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import numpy as np

from game.bench import metrics
from game.bench.report import THESIS_TABLE1, write_report  # noqa: F401  (THESIS_TABLE1: part of this module's API)
from game.render.settings import DEFAULTS as RENDER_DEFAULTS
from game.settings import BREAK_MODES

FRAME_DELTA = 1.0 / 60.0
IMPACT_TIME = 1.0
END_TIME = 4.0
PROJECTILE_SPEED = 20.0
PROJECTILE_RADIUS = 0.1    # m
PROJECTILE_LEAD = 2.0      # metres between projectile and object surface at launch
BUNNY_HEIGHT = 1.0         # m: pybullet's bunny (1.44 m tall in its file) scaled to the 1 m cube's size
CLIP_BEFORE = 0.5          # s of a --video clip before the impact ...
CLIP_AFTER = 2.5           # ... and after it

#: the existing keys first, in their order; then the break mode and game.bench.metrics.ROW_KEYS
KEYS = ("shape", "method", "seeds", "fragments", "batches", "triangles", "vertices", "shadow_casters",
        "frame_ms_before", "impact_frame_ms", "frame_ms_p99_after", "frame_ms_max_after", "fps_before",
        "fps_after", "fracture_ms", "spawn_ms", "upload_ms", "release_max_speed", "below_ground",
        "mode", *metrics.ROW_KEYS, "support", "bodies_created", "islands", "bonds_broken",
        "near_momentum_share", "projectile_speed_after", "max_fragment_speed", "energy_ratio", "source",
        "worker_late", "paced", *("hitch_vs_control", "fps_after_vs_control", "settled_vs_control"))
#: a control row's keys (:func:`run_control`: the same shot at the same object, which does not break)
CONTROL_KEYS = ("shape", "frame_ms_before", "frame_ms_after", "frame_ms_hitch", "hitch_at_ms", "hitch_ratio",
                "fps_ratio_after", "settled_ratio", "physics_ms_settled", "physics_ms_before", "physics_ms_after",
                "render_ms_before", "render_ms_after", "gpu_ms_before", "gpu_ms_after", "physics_ms_hitch",
                "render_ms_hitch")
#: a ratio a break row and its control both have -> the row's key for the row's over the control's
AGAINST_CONTROL = {"hitch_ratio": "hitch_vs_control", "fps_ratio_after": "fps_after_vs_control",
                   "settled_ratio": "settled_vs_control"}
#: where a row's fragments come from: fractured at the impact, or baked beforehand (a GLB, game/populate.py)
SOURCES = ("runtime", "baked")
BAKE_SEED = 1
#: impact_momentum(): the projectile of the momentum rows (issue 19): 2 kg at 20 m/s, side-on, gravity off
MOMENTUM_SHOT = (2.0, 20.0)
#: ... the fragments whose centre is this close to the contact are "near" it (m)
NEAR_CONTACT_M = 0.3

#: m: a fragment whose centre lies deeper than this below the ground plane fell through it. Not 0: the
#: thinnest slivers of the surface method (a few mm thick) rest on the ground with their centre at about
#: zero, Bullet's resting contact sinking them by its margin and slop (measured: -1.6 and -2.6 mm)
BELOW_GROUND_M = 0.01
#: shape -> height of the impact as a fraction of the object's height (the bunny: its middle)
SHAPES = {"cylinder": 0.6, "cube": 0.6, "bunny": 0.5, "wall": 0.5}
#: static shapes: anchored where they stand (the support graph keeps what is not cut off)
STATIC_SHAPES = ("wall",)
WALL_SIZE = (3.0, 1.6, 0.25)     # m: a wall standing on the ground, its face to the projectile
#: the support modes (game/support.py): every fragment free (the thesis), or bonded islands
SUPPORTS = ("none", "graph")


def mode_settings(mode: str, worker_late: str = "defer") -> dict:
    """A row's world settings: the break mode, and for the thesis's (immediate) one no fracture budget, as the
    thesis had none (its fracture runs in the impact frame however long it takes); the budgeted mode
    defers a late worker plan as play does (``worker_late = "defer"``: its frames never wait on the worker,
    so when the plan comes, and what the shot has done by then, depends on the machine's load), or waits for it
    in its due frame (``"wait"``, as ``shatter run``: the row's physics repeat exactly from run to run, for
    A/B comparisons; the wait is in that frame's time)."""
    return {"break_mode": mode,
            **({"fracture_budget_ms": None} if mode == "immediate" else {"worker_late": worker_late})}


def machine_description() -> str:
    import os

    return f"{platform.system()} {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"


def bunny_mesh():
    """pybullet_data's bunny.obj, turned to show its flank to the projectile, scaled to ``BUNNY_HEIGHT``.

    The file is Y-up with the head towards +Z; a quarter turn about Y puts the
    head at +X, so a projectile flying along -Z hits the middle of the body, and
    the non-convex shape (ears, legs) is in the view of the bench camera.
    """
    import pybullet_data
    import trimesh

    from game.assets import load_mesh

    mesh = load_mesh(Path(pybullet_data.getDataPath()) / "bunny.obj")
    mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (0.0, 1.0, 0.0)))
    mesh.apply_scale(BUNNY_HEIGHT / float(mesh.extents[1]))
    return mesh


def shape_mesh(name: str):
    """The mesh of a Table 1 shape: ``bunny`` (:func:`bunny_mesh`) or a :func:`fracture.shape_by_name` shape."""
    import fracture

    if name == "wall":
        import trimesh

        return trimesh.creation.box(WALL_SIZE)
    return bunny_mesh() if name == "bunny" else fracture.shape_by_name(name)


def surface_z(vertices, faces, x: float, y: float) -> float:
    """Largest z where the line through (x, y) parallel to Z meets the mesh (the side a -Z projectile hits).

    Raises ValueError where the line misses the mesh.
    """
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    # barycentric coordinates of (x, y) in each triangle projected onto the XY plane
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    ok = np.abs(det) > 1e-12
    det = np.where(ok, det, 1.0)
    u = ((x - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (y - a[:, 1])) / det
    v = ((b[:, 0] - a[:, 0]) * (y - a[:, 1]) - (x - a[:, 0]) * (b[:, 1] - a[:, 1])) / det
    hit = ok & (u >= -1e-9) & (v >= -1e-9) & (u + v <= 1 + 1e-9)
    if not hit.any():
        raise ValueError(f"the line x = {x}, y = {y} misses the mesh")
    z = a[:, 2] + u * (b[:, 2] - a[:, 2]) + v * (c[:, 2] - a[:, 2])
    return float(z[hit].max())


def placement(mesh, hit_fraction: float) -> tuple[np.ndarray, float, float]:
    """Where a Table 1 object goes: (centre-of-mass position, surface z and height of the impact).

    The object rests on the ground (its lowest point at y = 0) centred over the
    origin; the projectile flies along -Z at ``hit_fraction`` of its height
    through x = 0 and meets it at the returned surface z.
    """
    lo, hi = np.asarray(mesh.bounds[0], np.float64), np.asarray(mesh.bounds[1], np.float64)
    com = np.asarray(mesh.center_mass, dtype=np.float64)
    shift = np.array([(lo[0] + hi[0]) / 2, lo[1], (lo[2] + hi[2]) / 2])
    hit_y = hit_fraction * (hi[1] - lo[1])
    return com - shift, surface_z(np.asarray(mesh.vertices) - shift, mesh.faces, 0.0, hit_y), hit_y


def _scene(ctx, size, position, seed: int, settings: dict, worker=None):
    """A Table 1 row's renderer and world (gravity on, the bench camera looking at ``position``)."""
    from game.render.camera import Camera
    from game.render.renderer import Renderer
    from game.scene import make_world

    renderer = Renderer(ctx, size)
    world = make_world(renderer=renderer, gravity=True, seed=seed, settings=settings)
    world.resources.camera = Camera(eye=(3.2, 2.2, 3.6), target=(0.0, position[1] * 0.8, 0.0),
                                    aspect=size[0] / size[1])
    world.resources.worker = worker
    return renderer, world


def _place(world, shape: str, mesh, position, destructible) -> int:
    """The row's object resting on the ground (``destructible`` None: it cannot break)."""
    from game.scene import spawn_body

    return spawn_body(world, mesh, tuple(position), density=500.0, name=shape,
                      kind=shape if shape != "wall" else "cube", static=shape in STATIC_SHAPES,
                      destructible=destructible)


def _shoot_and_run(ctx, world, renderer, surface: float, hit_y: float, shot_path: Path | None, pbar=None,
                   recorder=None, overlay=None, pace: bool = False) -> tuple[list[float], list]:
    """Script the projectile to reach the object at ``IMPACT_TIME`` and run the row's frames.

    Returns (frame ms, CPU time including ``ctx.finish()``, one per frame; the loop's FrameStats).
    ``shot_path``: where the before / after screenshots go (``<shot_path>_before.png``; None: none).
    ``recorder`` / ``overlay``: the row's clip (:func:`run_row`), outside each frame's timing.
    ``pace``: each frame sleeps out the rest of its 1/60 s (outside its timing), as a game locked to a
    60 Hz display does; else frames run back to back."""
    from game.loop import Game, freeze_heap
    from game.scene import preload_projectiles, spawn_projectile

    preload_projectiles(world, [PROJECTILE_RADIUS])    # the projectile's mesh made at load, as a game would
    launch = IMPACT_TIME - PROJECTILE_LEAD / PROJECTILE_SPEED
    z0 = surface + 0.1 + PROJECTILE_LEAD
    world.resources.script.add(
        launch, lambda w: spawn_projectile(w, (0.0, hit_y, z0), (0.0, 0.0, -PROJECTILE_SPEED), PROJECTILE_RADIUS, 2.0))
    game = Game(world)
    freeze_heap()
    clock = world.resources.clock
    ms, stats = [], []
    for _ in range(int(round(END_TIME / FRAME_DELTA))):
        t0 = time.perf_counter()
        fs = game.frame(FRAME_DELTA)
        ctx.finish()
        ms.append((time.perf_counter() - t0) * 1000.0)
        stats.append(fs)
        if shot_path is not None and abs(clock.time - (IMPACT_TIME - 0.05)) < FRAME_DELTA / 2:
            renderer.screenshot(f"{shot_path}_before.png")
        if recorder is not None:   # after the timing and the shots: neither sees the clip's work
            if IMPACT_TIME - CLIP_BEFORE - 1e-9 <= clock.time < IMPACT_TIME + CLIP_AFTER - 1e-9:  # 3 s x 60
                overlay.draw(renderer.fbo, renderer, world, fs, clock.time, ms[-1])
                recorder.add(renderer.fbo)
            else:
                overlay.note(fs, clock.time, ms[-1])
        if pbar is not None:
            pbar.update(1)
        if pace:     # what is left of the frame's 1/60 s (shots and clip included); a slow frame owes none
            time.sleep(max(0.0, t0 + FRAME_DELTA - time.perf_counter()))
    if shot_path is not None:
        renderer.screenshot(f"{shot_path}_after.png")
    return ms, stats


def run_control(ctx, shape: str, size, out: Path, shots: bool = False, pbar=None, seed: int = 0,
                pace: bool = False) -> dict:
    """The control of a shape's rows: the same scene and shot, but the object cannot break.

    Nothing is fractured, parked or spawned: the frames after the impact carry only the shot itself (the
    ball's flight, contact and bounce, the object rocking, the shadows they move). Its ratios are therefore
    the floor of the break rows' on this machine and renderer: a break cannot cost less than the shot that
    makes it. Returns a row of :data:`CONTROL_KEYS`, its impact the scripted one (``IMPACT_TIME``)."""
    from game.scene import release

    mesh = shape_mesh(shape)
    position, surface, hit_y = placement(mesh, SHAPES[shape])
    renderer, world = _scene(ctx, size, position, seed, {})
    try:
        _place(world, shape, mesh, position, None)
        ms, stats = _shoot_and_run(ctx, world, renderer, surface, hit_y,
                                   out / f"{shape}_control" if shots else None, pbar, pace=pace)
    finally:
        release(world)
        renderer.release()
    m = metrics.row_metrics(stats, [], IMPACT_TIME, np.asarray(ms))
    return {"shape": shape, **{k: m[k] for k in CONTROL_KEYS[1:]}}


def against_control(row: dict, controls: dict) -> dict:
    """``row``'s :data:`AGAINST_CONTROL` keys: each ratio over its control's (``controls``: shape -> control
    row), i.e. what the break costs beyond the shot itself; None without a control."""
    c = controls.get(row["shape"])
    return {out: None if c is None else metrics.ratio(row.get(k), c.get(k)) for k, out in AGAINST_CONTROL.items()}


def run_row(ctx, shape: str, method: str, seeds: int, size, out: Path, shots: bool, pbar=None,
            mode: str = "budgeted", worker=None, video: bool = False, support: str = "none",
            source: str = "runtime", worker_late: str = "defer", pace: bool = False) -> tuple[dict, dict]:
    """One Table 1 row; returns (the results.json row, the plot's curve: see game/bench/report.py).

    ``worker``: a :class:`game.fracture_worker.FractureWorker` the row's world fractures in (the game's
    default; shared by the rows of one bench so its start-up is paid once), None: on the main thread.
    ``video``: also write ``out/<row>.mp4``, ``CLIP_BEFORE`` s before the impact to ``CLIP_AFTER`` s after,
    with the stats overlay (outside the timed part of each frame; the row's ``video`` names the file).
    ``pace``: frames paced to 60 Hz (:func:`_shoot_and_run`): the fracture worker, which runs on the wall
    clock, then gets the time per frame a 60 Hz game gives it."""
    from game.break_jobs import prepare_worker
    from game.components import Destructible, FragmentOf, Transform
    from game.scene import release

    mesh = shape_mesh(shape)
    position, surface, hit_y = placement(mesh, SHAPES[shape])
    renderer, world = _scene(ctx, size, position, seeds, mode_settings(mode, worker_late), worker)
    shot = f"{shape}_{method}_{seeds}" + ("" if mode == BREAK_MODES[0] else f"_{mode}") \
        + ("" if support == SUPPORTS[0] else f"_{support}") + ("" if source == SOURCES[0] else f"_{source}")
    recorder = overlay = None
    try:
        if video:
            from game.video import StatsOverlay, VideoRecorder, video_spec

            recorder = VideoRecorder(video_spec(out / f"{shot}.mp4", overlay=True), size)
            overlay = StatsOverlay(ctx, size)
        d = Destructible(seeds=seeds, method=method, threshold=5.0, density=500.0, support=support)
        if source == "baked":           # baked beforehand into a GLB (as shatter bake writes it), loaded at spawn
            import fracture

            from game.export import write_glb
            from game.populate import baked_plan_from_file

            glb = out / f"{shot}.glb"
            write_glb(fracture.fracture_mesh(mesh, seeds, method=method, seed=BAKE_SEED), glb)
            d.baked, d.baked_plan = str(glb), baked_plan_from_file(world, glb, mesh, (1.0, 1.0, 1.0), d)
        _place(world, shape, mesh, position, d)
        prepare_worker(world)          # the mesh is sent and prepared at load, as a game would
        ms, stats = _shoot_and_run(ctx, world, renderer, surface, hit_y, out / shot if shots else None, pbar,
                                   recorder, overlay, pace=pace)
        if recorder is not None:
            recorder.close()
            recorder = None
        breaks = list(world.resources.breaks)
        ms_a, times_a = np.asarray(ms), metrics.frame_times(stats)
        m = metrics.row_metrics(stats, breaks, metrics.impact_of(breaks, IMPACT_TIME), ms_a)
        b = min(breaks, key=lambda r: r.time) if breaks else None
        # the frame the fragments appeared in (the scripted impact's where nothing broke)
        impact_idx = int(np.searchsorted(times_a, (b.time if b else IMPACT_TIME) - metrics.EPS))
        after = ms_a[impact_idx + 1: impact_idx + 61]
        # The renderer skips the shadow pass while nothing moves, so the draw-call
        # count varies by a pass from frame to frame: report the fullest frame of
        # the last second (every pass drawn), the cost a moving scene pays.
        last = max(stats[-60:], key=lambda s: (s.batches, s.triangles))
        below = sum(1 for _, tr, _f in world.query(Transform, FragmentOf) if tr.position[1] < -BELOW_GROUND_M)
        row = {
            "shape": shape,
            "method": method,
            "seeds": seeds,
            "fragments": b.fragments if b else 0,
            "batches": last.batches,
            "triangles": last.triangles,
            "vertices": last.vertices,
            "shadow_casters": last.shadow_casters,
            "frame_ms_before": m["frame_ms_before"],
            "impact_frame_ms": float(ms_a[min(impact_idx, len(ms_a) - 1)]),
            "frame_ms_p99_after": float(np.percentile(after, 99)),
            "frame_ms_max_after": float(after.max()),
            "fps_before": 1000.0 / m["frame_ms_before"] if m["frame_ms_before"] else None,
            "fps_after": float(1000.0 / np.median(after)),
            "fracture_ms": b.fracture_ms if b else None,
            "spawn_ms": b.spawn_ms if b else None,
            "upload_ms": b.upload_ms if b else None,
            "release_max_speed": None,
            "below_ground": int(below),
            "mode": mode,
            **{k: m[k] for k in metrics.ROW_KEYS},
            "support": support,
            "bodies_created": (b.bodies_created if b.bodies_created >= 0 else b.fragments) if b else 0,
            "islands": b.islands if b else 0,
            "bonds_broken": b.bonds_broken if b else 0,
            "source": source,
            "worker_late": worker_late if mode == "budgeted" else None,
            "paced": bool(pace),
            **dict.fromkeys(AGAINST_CONTROL.values()),     # set by main() against its control row
        }
        curve = {
            "label": f"{shape} {method} {seeds} {mode}" + ("" if support == SUPPORTS[0] else f" {support}")
            + ("" if source == SOURCES[0] else f" {source}"),
            "shape": shape, "method": method, "seeds": seeds, "mode": mode, "support": support, "source": source,
            "ms": ms,
            "stages": [(name, int(span[0]), int(span[1])) for r in breaks
                       for name, span in (r.stage_frames or {}).items()],
            "breaks": [stats[min(int(np.searchsorted(times_a, r.time - metrics.EPS)), len(stats) - 1)].index
                       for r in breaks],
        }
    finally:
        if recorder is not None:
            recorder.abort()
        if overlay is not None:
            overlay.release()
        release(world)
        renderer.release()
    if video:
        row["video"] = f"{shot}.mp4"
    # physics outcomes, not frame times: fractured on the main thread here, so with no budget to refuse them
    no_budget = {"break_mode": mode, "fracture_budget_ms": None}
    row["release_max_speed"] = float(release_max_speed(shape, seeds, method, settings=no_budget))
    row.update(impact_momentum(shape, seeds, method, settings=no_budget, support=support))
    return row, curve


def release_max_speed(shape, seeds: int, method: str = "surface", seed: int = 0, seconds: float = 1.0,
                      settings: dict | None = None) -> float:
    """Largest fragment speed (m/s) ``seconds`` after breaking ``shape`` at rest, gravity off, no impulse.

    ``shape`` is a name for :func:`shape_mesh` or a trimesh. This
    measures how much the fragments push each other apart by themselves
    (thesis 6.3: overlapping colliders "explode"); ideally 0.
    """
    from game.components import Destructible, FragmentOf, Velocity
    from game.events import BreakRequest
    from game.loop import Game
    from game.scene import make_world, release, spawn_body

    mesh = shape_mesh(shape) if isinstance(shape, str) else shape
    world = make_world(renderer=None, gravity=False, seed=seed,
                       settings={"rest_despawn_s": None, **(settings or {})})
    try:
        eid = spawn_body(world, mesh, (0.0, 5.0, 0.0), destructible=Destructible(seeds=int(seeds), method=method),
                         name=str(shape) if isinstance(shape, str) else "mesh")
        world.events.post(BreakRequest(eid, reason="release_max_speed"))
        game = Game(world)
        game.frame(0.0)  # the break starts here; the budgeted mode may take a few more frames
        for _ in range(120):
            if not world.alive(eid):
                break
            game.frame(0.0)   # zero delta: no physics step until the fragments exist
        if world.alive(eid):
            raise RuntimeError(f"{shape!r} did not break with {seeds} seeds ({method})")
        game.run_for(seconds)
        speeds = [np.linalg.norm(v.linear) for e, v, _ in world.query(Velocity, FragmentOf)]
        return float(max(speeds)) if speeds else 0.0
    finally:
        release(world)


def impact_momentum(shape, seeds: int, method: str = "surface", seed: int = 0, seconds: float = 1.0,
                    settings: dict | None = None, support: str = "none") -> dict:
    """Where a shot's momentum goes (issue 19): ``MOMENTUM_SHOT`` side-on at the Table 1 impact height,
    gravity off, the object at rest (a static shape stays static).

    Returns
    -------
    dict
        ``near_momentum_share``: of the momentum the projectile lost (along the shot: what the object got,
        a static part of it included), the share that the pieces whose centre lies within
        ``NEAR_CONTACT_M`` of the contact carry, in the frame of the swap (an island counts by its
        members, each at its own centre, each with the island's velocity);
        ``projectile_speed_after`` (m/s) then; ``max_fragment_speed`` (m/s) then; ``energy_ratio``: the
        largest kinetic energy of all bodies over ``seconds`` after the swap over the kinetic energy before
        the hit (<= 1: breaking adds no energy). None where the shot broke nothing.
    """
    from game.components import Destructible, FragmentOf, Island, Projectile, RigidBody, Transform, Velocity
    from game.loop import Game
    from game.quat import quat_to_matrix
    from game.scene import make_world, release, spawn_body, spawn_projectile

    mesh = shape_mesh(shape) if isinstance(shape, str) else shape
    position, surface, hit_y = placement(mesh, SHAPES.get(shape, 0.5) if isinstance(shape, str) else 0.5)
    mass, speed = MOMENTUM_SHOT
    world = make_world(renderer=None, gravity=False, seed=seed, settings={"rest_despawn_s": None, **(settings or {})})
    none = {"near_momentum_share": None, "projectile_speed_after": None, "max_fragment_speed": None,
            "energy_ratio": None}
    try:
        eid = spawn_body(world, mesh, tuple(position), static=shape in STATIC_SHAPES,
                         destructible=Destructible(seeds=int(seeds), method=method, support=support))
        contact = np.array([0.0, hit_y, surface])
        world.resources.script.add(0.3, lambda w: spawn_projectile(w, (0.0, hit_y, surface + 1.0), (0, 0, -speed),
                                                                  0.1, mass))
        game = Game(world)

        def energy():
            return sum(0.5 * rb.mass * float(v.linear @ v.linear) for _, rb, v in world.query(RigidBody, Velocity))

        ke_before = 0.5 * mass * speed ** 2
        for _ in range(120):
            game.frame(1 / 60)
            if not world.alive(eid):
                break
        if world.alive(eid):
            return none
        masses, centres, vz, speeds = [], [], [], []
        for e, _f, rb, tr, vel in world.query(FragmentOf, RigidBody, Transform, Velocity):
            if rb.mass <= 0:
                continue
            isl = world.get(e, Island)
            if isl is None:
                masses.append([rb.mass])
                centres.append(np.asarray(tr.position)[None])
            else:
                masses.append(rb.mass * isl.volumes / isl.volumes.sum())
                centres.append(tr.position + isl.centers @ quat_to_matrix(tr.orientation).T)
            vz.append(np.full(len(masses[-1]), -float(vel.linear[2])))
            speeds.append(float(np.linalg.norm(vel.linear)))
        proj = [(float(np.linalg.norm(v.linear)), -float(v.linear[2])) for _, _p, v in world.query(Projectile, Velocity)]
        if not masses:                                   # every piece held static by its anchors
            masses, centres, vz, speeds = [np.zeros(0)], [np.zeros((0, 3))], [np.zeros(0)], [0.0]
        m, c, v = np.concatenate(masses), np.concatenate(centres), np.concatenate(vz)
        near = np.linalg.norm(c - contact, axis=1) < NEAR_CONTACT_M
        total = mass * (speed - proj[0][1]) if proj else float((m * v).sum())   # what the projectile lost
        peak = energy()
        for _ in range(int(round(seconds * 60))):
            game.frame(1 / 60)
            peak = max(peak, energy())
        return {"near_momentum_share": float((m * v)[near].sum() / total) if total > 0 else None,
                "projectile_speed_after": proj[0][0] if proj else None, "max_fragment_speed": max(speeds),
                "energy_ratio": peak / ke_before}
    finally:
        release(world)


def main(shapes, seeds, methods, size=RENDER_DEFAULTS.size, out="out/bench", shots: bool = True,
         modes=BREAK_MODES, video: bool = False, supports=SUPPORTS, baked: bool = True,
         worker_late: str = "defer", control: bool = True, pace: bool = False) -> int:
    """Run every shape x method x seeds x mode x support row; write results.json, report.md, frametime.png,
    screenshots (``video``: and one clip per row, linked from report.md).

    The modes and supports of one case run back to back, so that the machine's drift
    between them is as small as it can be. ``baked``: each case also gets one row whose fragments were
    baked beforehand (budgeted, with the last of ``supports``), beside its runtime rows. ``worker_late``:
    the budgeted rows' policy for taking a worker plan (:func:`mode_settings`). ``control``: first one
    :func:`run_control` row per shape (the same shot, nothing broken: written to controls.json and the
    report), and every row's ratios set against its shape's (:data:`AGAINST_CONTROL`). ``pace``: every
    row's frames paced to 60 Hz (:func:`_shoot_and_run`).
    """
    from tqdm import tqdm

    from game.backends import HeadlessBackend
    from game.errors import UsageError

    bad = [s for s in shapes if s not in SHAPES]
    if bad:
        raise UsageError(f"unknown shape {bad[0]!r} for the Table 1 bench; expected one of {', '.join(SHAPES)}")
    bad = [m for m in modes if m not in BREAK_MODES]
    if bad:
        raise UsageError(f"unknown break mode {bad[0]!r}; expected one of {', '.join(BREAK_MODES)}")
    bad = [s for s in supports if s not in SUPPORTS]
    if bad:
        raise UsageError(f"unknown support {bad[0]!r}; expected one of {', '.join(SUPPORTS)}")
    from game.settings import WORKER_LATE

    if worker_late not in WORKER_LATE:
        raise UsageError(f"unknown worker_late {worker_late!r}; expected one of {', '.join(WORKER_LATE)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    combos = []
    for m in methods:
        for s in shapes:
            for n in seeds:
                combos += [(m, s, n, mode, sup, "runtime") for mode in modes for sup in supports]
                if baked:
                    combos.append((m, s, n, "budgeted", supports[-1], "baked"))
    frames_per_row = int(round(END_TIME / FRAME_DELTA))
    rows, curves, controls = [], [], {}
    from game.fracture_worker import FractureWorker

    backend = HeadlessBackend(size=size)
    worker = FractureWorker()
    try:
        total = (len(combos) + (len(shapes) if control else 0)) * frames_per_row
        with tqdm(total=total, desc="table1", unit="frame") as pbar:
            for shape in shapes if control else ():
                pbar.set_postfix_str(f"{shape}/control")
                controls[shape] = run_control(backend.ctx, shape, size, out, shots, pbar, pace=pace)
            for method, shape, n, mode, sup, src in combos:
                pbar.set_postfix_str(f"{shape}/{method}/{n}/{mode}/{sup}/{src}")
                row, curve = run_row(backend.ctx, shape, method, n, size, out, shots, pbar, mode=mode,
                                     worker=worker if mode == "budgeted" else None, video=video, support=sup,
                                     source=src, worker_late=worker_late, pace=pace)
                row.update(against_control(row, controls))
                rows.append({k: row[k] for k in (*KEYS, "video") if k in row})
                curves.append(curve)
    finally:
        worker.close()
        backend.close()
    (out / "results.json").write_text(json.dumps(rows, indent=1))
    if control:
        (out / "controls.json").write_text(json.dumps(list(controls.values()), indent=1))
    write_report(rows, curves, out, size, machine_description(), IMPACT_TIME, FRAME_DELTA,
                 controls=list(controls.values()))
    print_rows(rows)
    print(f"wrote {out}/results.json, report.md, frametime.png")
    return 0


def print_rows(rows: list[dict]) -> None:
    """The console summary: one line per row, the scene totals and the break's frame-rate cost."""
    f = lambda v, w, d=2: f"{'-':>{w}}" if v is None else f"{v:{w}.{d}f}"
    print(f"{'shape':8} {'method':7} {'seeds':>5} {'mode':9} {'frags':>5} {'batch':>5} {'tris':>6} {'before':>7} "
          f"{'impact':>7} {'p99':>7} {'frac':>6} {'spawn':>6} {'upl':>5} {'hitch':>6} {'fps':>5} {'settl':>5} "
          f"{'phys2':>5} {'lat':>5} {'brkms':>6} {'release':>8} {'below':>5} {'sup':5} {'bodies':>6} {'share':>5} "
          f"{'vmax':>5}")
    for r in rows:
        print(f"{r['shape']:8} {r['method']:7} {r['seeds']:5d} {r['mode']:9} {r['fragments']:5d} {r['batches']:5d} "
              f"{r['triangles']:6d} {f(r['frame_ms_before'], 7)} {f(r['impact_frame_ms'], 7)} "
              f"{f(r['frame_ms_p99_after'], 7)} {f(r['fracture_ms'], 6)} {f(r['spawn_ms'], 6)} "
              f"{f(r['upload_ms'], 5, 1)} {f(r['hitch_ratio'], 6)} {f(r['fps_ratio_after'], 5)} "
              f"{f(r['settled_ratio'], 5)} {f(r['physics_ms_settled'], 5)} {f(r['break_latency_ms'], 5, 1)} "
              f"{f(r['main_thread_break_ms'], 6, 1)} {f(r['release_max_speed'], 8, 4)} {r['below_ground']:5d} "
              f"{r['support']:5} {r['bodies_created']:6d} {f(r['near_momentum_share'], 5)} "
              f"{f(r['max_fragment_speed'], 5)}")
