"""Run a scenario headless, deterministically: ``run_scenario(scenario, out)`` -> metrics dict.

Frames advance by a fixed 1/60 s of wall-clock delta, so simulated time, break
events and body positions depend only on the scenario and its seed; the
measured milliseconds are the only thing that differs between runs.
"""
from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from .components import FragmentOf, Name, Projectile, RigidBody, Shape, Transform
from .break_jobs import prepare_worker
from .loop import Game, freeze_heap
from .errors import ScenarioError, UsageError
from .populate import schedule_scenario, spawn_object
from .render.settings import DEFAULTS as RENDER_DEFAULTS
from .scenario import Scenario
from .scene import make_world, preload_projectiles, release

log = logging.getLogger("game.runner")
FRAME_DELTA = 1.0 / 60.0


class HeadlessView:
    """An EGL context, a renderer drawing into its own offscreen framebuffer, and a camera."""

    def __init__(self, size=RENDER_DEFAULTS.size, camera=None):
        from .backends import HeadlessBackend
        from .render.camera import Camera
        from .render.renderer import Renderer

        self.backend = HeadlessBackend(size=size)
        self.renderer = Renderer(self.backend.ctx, size, fbo=self.backend.fbo)
        self.camera = camera or Camera(aspect=size[0] / size[1])

    def release(self):
        self.renderer.release()
        self.backend.close()


def bodies_snapshot(world) -> list[dict]:
    """Every live rigid body: entity, name, kind, position, orientation (for determinism checks)."""
    out = []
    for eid, tr, rb in world.query(Transform, RigidBody):
        name = world.get(eid, Name)
        shape = world.get(eid, Shape)
        out.append({
            "entity": eid,
            "name": name.value if name else "",
            "kind": "projectile" if world.has(eid, Projectile) else (
                "fragment" if world.has(eid, FragmentOf) else (shape.kind if shape else "body")),
            "position": [float(x) for x in tr.position],
            "orientation": [float(x) for x in tr.orientation],
        })
    return out


def check_meshes(sc: Scenario) -> None:
    """Load every ``shape = "mesh"`` object's file and check that it is a solid the engine can
    spawn; raises :class:`ScenarioError` naming the scenario, the object and the problem."""
    import warnings

    from .populate import object_mesh

    source = str(sc.path) if sc.path is not None else sc.name
    for i, spec in enumerate(sc.objects):
        if spec.shape != "mesh":
            continue
        try:
            with warnings.catch_warnings():  # repairs are reported again when the object spawns
                warnings.simplefilter("ignore")
                object_mesh(spec)
        except (UsageError, ValueError) as exc:  # FractureError is a ValueError
            raise ScenarioError(f"{source}: objects[{i}] ({spec.name!r}): {exc}") from None


def _populate_checked(world, sc: Scenario) -> None:
    """:func:`game.populate.populate`, but an object that cannot be spawned (an unreadable
    or zero-volume mesh) is a :class:`ScenarioError` naming the file and the object."""
    source = str(sc.path) if sc.path is not None else sc.name
    for i, spec in enumerate(sc.objects):
        try:
            spawn_object(world, spec)
        except (UsageError, ValueError) as exc:  # FractureError is a ValueError
            raise ScenarioError(f"{source}: objects[{i}] ({spec.name!r}): {exc}") from None
    schedule_scenario(world, sc)


def run_scenario(sc: Scenario, out: str | Path | None = None, shots=(), render: bool = True,
                 size=RENDER_DEFAULTS.size, duration: float | None = None, progress: bool = False,
                 worker: bool = True, video=None) -> dict:
    """Run ``sc`` for ``duration`` (default ``sc.duration``) simulated seconds.

    ``worker``: fracture in a warm worker process (game/fracture_worker.py), started
    here and stopped at the end. Either way the same scenario gives the same
    events and final positions every run (the two ways differ from each other:
    a fracture on the main thread uses up that frame's break budget).

    Writes ``out/metrics.json`` and ``out/shot_<t>.png`` for each time in ``shots``
    (needs ``render``). Returns the metrics dict: ``frames`` (per-frame ms),
    ``events`` (one per break), ``bodies_final`` and a ``summary``.

    ``video``: a :class:`game.video.VideoSpec` (needs ``render``): every frame is encoded as it is
    rendered (after the screenshots, so they never show the overlay). Where the encoder fails the
    run goes on without it, writes metrics.json, then raises :class:`game.video.VideoError`.
    """
    from .render.camera import Camera

    duration = float(sc.duration if duration is None else duration)
    if video is not None and not render:
        raise UsageError("a video needs rendering (render=False draws nothing to record)")
    check_meshes(sc)  # before any GL context or pybullet client exists
    view = None
    if render:
        cam = Camera(eye=sc.camera.eye, target=sc.camera.target, fov_deg=sc.camera.fov, aspect=size[0] / size[1])
        view = HeadlessView(size, cam)
    world = make_world(renderer=view.renderer if view else None, gravity=sc.gravity, seed=sc.seed)
    if view:
        world.resources.camera = view.camera
    out_dir = Path(out) if out is not None else None
    if out_dir:
        out_dir.mkdir(parents=True, exist_ok=True)
    pending_shots = sorted(float(t) for t in shots)
    shot_files = []
    recorder = overlay = video_error = None
    try:
        if video is not None and view is not None:
            from .video import StatsOverlay, VideoRecorder

            recorder = VideoRecorder(video, size)
            overlay = StatsOverlay(view.backend.ctx, size) if video.overlay else None
        if worker:
            from .fracture_worker import FractureWorker

            world.resources.worker = FractureWorker()
        _populate_checked(world, sc)
        prepare_worker(world)
        preload_projectiles(world, [p.radius for p in sc.projectiles])
        game = Game(world)
        freeze_heap()
        clock = world.resources.clock
        n_frames = int(np.ceil(duration / FRAME_DELTA - 1e-9))
        frames_iter = range(n_frames)
        if progress:
            from tqdm import tqdm

            frames_iter = tqdm(frames_iter, desc=sc.name, unit="frame", leave=False)
        frame_ms = []
        for _ in frames_iter:
            fs = game.frame(FRAME_DELTA)
            frame_ms.append(fs.frame_ms)
            while pending_shots and clock.time + 1e-9 >= pending_shots[0]:
                t = pending_shots.pop(0)
                if view and out_dir:
                    path = out_dir / f"shot_{t:.2f}s.png"
                    view.renderer.screenshot(str(path))
                    shot_files.append(str(path))
            if recorder is not None:
                try:
                    if overlay is not None:
                        overlay.draw(view.renderer.fbo, view.renderer, world, fs, clock.time)
                    recorder.add(view.renderer.fbo)
                except Exception as exc:  # the encoder's failure: finish the run, report it at the end
                    from .video import VideoError

                    video_error = exc if isinstance(exc, VideoError) else VideoError(f"video: {exc}")
                    recorder.abort()
                    recorder = None
                if progress and recorder is not None and recorder.frames % 15 == 0:
                    frames_iter.set_postfix_str(recorder.postfix(), refresh=False)
        if recorder is not None:
            try:
                recorder.close()
            except Exception as exc:
                video_error = exc
            recorder = None
        breaks = world.resources.breaks
        events = [
            {"time": round(b.time, 6), "object": b.object, "fragments": b.fragments, "fracture_ms": b.fracture_ms,
             "spawn_ms": b.spawn_ms, "upload_ms": b.upload_ms, "method": b.method, "seeds": b.seeds,
             "frames": b.frames, "anticipated": b.anticipated, "worker_ms": b.worker_ms,
             "bodies_created": b.bodies_created if b.bodies_created >= 0 else b.fragments, "islands": b.islands,
             "bonds_broken": b.bonds_broken, "island_split": b.island, "baked": b.baked}
            for b in breaks
        ]
        bodies = bodies_snapshot(world)
        ms = np.asarray(frame_ms) if frame_ms else np.zeros(1)
        metrics = {
            "scenario": sc.name,
            "seed": sc.seed,
            "duration": duration,
            "frames": [float(x) for x in frame_ms],
            "events": events,
            "bodies_final": bodies,
            "summary": {
                "frames": len(frame_ms),
                "breaks": len(events),
                "fragments": int(sum(e["fragments"] for e in events if not e["island_split"])),
                "bodies_created": int(sum(e["bodies_created"] for e in events)),
                "bodies_final": len(bodies),
                "frame_ms_median": float(np.median(ms)),
                "frame_ms_p99": float(np.percentile(ms, 99)),
                "frame_ms_max": float(ms.max()),
                "system_errors": int(game.error_count),
                "rendered": bool(view),
                "screenshots": shot_files,
                **({"video": str(video.path) if video_error is None else None} if video is not None else {}),
            },
        }
        if out_dir:
            (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=1))
        if video_error is not None:
            raise video_error
        return metrics
    finally:
        if recorder is not None:
            recorder.abort()
        if overlay is not None:
            overlay.release()
        release(world)
        if world.resources.worker is not None:
            world.resources.worker.close()
            world.resources.worker = None
        if view:
            view.release()
