"""The playable window: wiring of a GLFW window, the batched renderer, the game loop, controls and the HUD.

One frame (``PlayApp.step``):

1. scripted clicks (``--fire-at``) due this frame, held camera keys;
2. ``Game.frame(delta)`` - script, physics, destruction, cleanup, render (into the window);
   ``delta`` is the wall-clock time since the previous frame (glfw.get_time), or a
   fixed 1/60 s with ``--frames`` so test runs are reproducible; 0 while paused;
3. the HUD (stats panel + frame-time graph, help panel, a red dot while recording): two draw calls;
4. screenshots due this frame (they include the HUD), the video frame while F9 records (what the
   window shows, into out/play_<time>.mp4 at 60 frames per wall-clock second), then swap and poll events.

With ``--frames`` or ``--frame-log``, every frame's times and counts are kept (:data:`FRAME_LOG_COLUMNS`;
``--frame-log`` writes them as CSV); the summary line then gives what the breaks cost (:func:`break_cost`: the median frame of the 2 s
after the last break over the second before the first shot), and ``--no-break`` plays the same
scene and shots with nothing breakable, to set that against.

What the player can do lives in game/play/actions.py, what the HUD shows in
game/play/hud.py, the key table in game/play/controls.py.
"""
from __future__ import annotations

import logging
import sys
import time

import numpy as np

from .actions import PlayActions
from .hud import Hud, frame_figures, stats_lines
from .settings import DEFAULTS, PlayConfig

__all__ = ["PlayApp", "PlayConfig", "summary_line"]


class PlayApp:
    def __init__(self, cfg: PlayConfig):
        from game import scenario as scenario_mod
        from game.backends import WindowBackend
        from game.loop import Game
        from game.render.camera import Camera
        from game.render.renderer import Renderer
        from game.scene import make_world

        from .controls import Controls
        from .overlay import Overlay

        self.cfg = cfg
        self.sc = scenario_mod.load(cfg.scenario)
        if cfg.no_break:
            self.sc = scenario_mod.without_breaking(self.sc)
        self.backend = WindowBackend(size=cfg.size, title=f"shatter play - {self.sc.name}", vsync=cfg.vsync)
        try:
            ctx = self.backend.ctx
            self.renderer = Renderer(ctx, self.backend.size, fbo=self.backend.fbo)
            overlay = Overlay(ctx, self.backend.size, font_px=cfg.font_px_for(self.backend.size[1]))
        except Exception:
            self.backend.close()
            raise
        self.hud = Hud(overlay)
        cam = self.sc.camera
        w, h = self.backend.size
        self.camera = Camera(eye=cam.eye, target=cam.target, fov_deg=cam.fov, aspect=w / max(h, 1))
        self.backend.on_resize.append(self._on_resize)
        settings = {"rest_despawn_s": cfg.cleanup_seconds, "worker_late": "defer"}   # a frame never waits on it
        self.world = make_world(renderer=self.renderer, gravity=self.sc.gravity, seed=self.sc.seed, settings=settings)
        self.world.resources.camera = self.camera
        from game.fracture_worker import FractureWorker

        self.world.resources.worker = FractureWorker()     # fracture off the frame, for as long as the window
        self.game = Game(self.world)
        self.actions = PlayActions(self.world, self.sc, self.camera, lambda: self.backend.window_size, cfg,
                                   self.hud.say)
        self.controls = Controls(self.camera, self.actions)
        self.recorder = None               # a game.video.VideoRecorder while F9 records
        self._rec_start = 0.0
        self.controls.attach(self.backend)
        self.frame_index = 0
        self.breaks = 0
        self.fragments_made = 0
        self.last_break = None
        self.broken: list[str] = []        # names of the objects broken, in order (repeats dropped)
        self._broke = False
        # one FRAME_LOG_COLUMNS row per frame, appended as the next starts; kept only where something reads
        # them (--frame-log, or a --frames run's summary), so an open-ended session does not grow them an hour
        self.frame_rows: list[tuple] = []
        self._keep_rows = cfg.frame_log is not None or cfg.frames is not None
        self._fs = None                    # the last frame's FrameStats ...
        self._shots = 0                    # ... and the projectiles fired in it
        logging.getLogger("game").addHandler(self.hud.tap)
        self.actions.spawn_scene()

    def _on_resize(self, width: int, height: int) -> None:
        if self.recorder is not None:      # a video has one frame size: end it where the window changes
            self.stop_recording("window resized")
        self.renderer.resize(width, height)
        self.camera.set_viewport(width, height)
        self.hud.overlay.resize(width, height)

    # -- frame -------------------------------------------------------------------------
    def _enforce_fragment_cap(self) -> None:
        from game.components import FragmentOf

        frags = self.world.store(FragmentOf)
        extra = len(frags) - int(self.cfg.max_fragments)
        if self.cfg.max_fragments > 0 and extra > 0:
            oldest = sorted(frags.items(), key=lambda kv: (kv[1].born_time, kv[0]))[:extra]
            for eid, _ in oldest:
                self.world.despawn(eid)        # removed at this frame's cleanup flush

    def step(self, delta: float) -> None:
        fired = self.actions.projectiles
        for x, y in self.cfg.fire_at.get(self.frame_index, ()):
            self.actions.fire(x, y)
        self._enforce_fragment_cap()
        fs = self.game.frame(0.0 if self.actions.paused else delta)
        self._fs, self._shots = fs, self.actions.projectiles - fired
        for b in fs.breaks:
            self.breaks += 1
            self.fragments_made += int(b.fragments)
            self.last_break = b
            if b.object not in self.broken:
                self.broken.append(b.object)
        self._broke = bool(fs.breaks)
        a = self.actions
        if a.take_record_request():
            if self.recorder is None:
                self.start_recording()
            else:
                self.stop_recording()
        if a.show_stats or a.show_help or self.hud.recording:
            lines = self._stats_lines(fs) if a.show_stats else None
            self.hud.draw(self.renderer.fbo, self.backend.size, lines, a.show_help)
        paths = list(self.cfg.screenshots_at.get(self.frame_index, ()))
        if a.take_screenshot_request():
            paths.append(f"out/play_{time.strftime('%Y%m%d-%H%M%S')}_{self.frame_index}.png")
        for p in paths:
            self.save_screenshot(p)
        if self.recorder is not None:
            self._record_frame()

    # -- recording (F9) ----------------------------------------------------------------
    def start_recording(self, path=None) -> str | None:
        """Start recording what the window shows into ``path`` (default ``out/play_<time>.mp4``)."""
        from game.errors import UsageError
        from game.video import VideoError, VideoRecorder, video_spec

        path = path or f"out/play_{time.strftime('%Y%m%d-%H%M%S')}.mp4"
        try:
            self.recorder = VideoRecorder(video_spec(path), self.backend.size)
        except (UsageError, VideoError) as exc:
            self.hud.say(f"cannot record: {exc}", (1.0, 0.45, 0.35, 1.0))
            return None
        self._rec_start = time.perf_counter()
        self.hud.recording = True
        self.hud.say(f"recording {path} (F9 stops)")
        return path

    def _record_frame(self) -> None:
        """This frame as as many video frames as 60 Hz of wall-clock time owes (one each with ``--frames``,
        whose steps are fixed); a frame drawn faster than 1/60 s adds none, a slow one repeats."""
        from game.video import FPS, VideoError

        rec = self.recorder
        if self.cfg.frames is not None:
            copies = 1
        else:
            due = int((time.perf_counter() - self._rec_start) * FPS) + 1
            copies = min(max(due - rec.frames, 0), FPS)    # a stall of more than 1 s is not replayed in full
        try:
            rec.add(self.renderer.fbo, copies)
        except VideoError as exc:
            self.recorder = None
            self.hud.recording = False
            rec.abort()
            self.hud.say(f"recording failed: {exc}", (1.0, 0.45, 0.35, 1.0))
            print(f"video: {exc}", file=sys.stderr)

    def stop_recording(self, why: str = "") -> str | None:
        """Finish the recording; returns its path (None where there was none or it failed)."""
        from game.video import VideoError

        rec, self.recorder = self.recorder, None
        self.hud.recording = False
        if rec is None:
            return None
        try:
            rec.close()
        except VideoError as exc:
            self.hud.say(f"recording failed: {exc}", (1.0, 0.45, 0.35, 1.0))
            print(f"video: {exc}", file=sys.stderr)
            return None
        self.hud.say(f"saved {rec.spec.path} ({rec.frames / 60:.1f} s)" + (f": {why}" if why else ""))
        print(f"video: {rec.spec.path}", file=sys.stderr)
        return str(rec.spec.path)

    def _stats_lines(self, fs):
        from game.components import FragmentOf

        fps, med, worst = frame_figures(self.hud.recent(1.0))
        return stats_lines(fps=fps, median_ms=med, worst_ms=worst, render=self.renderer.stats,
                           overlay_calls=self.hud.overlay.draw_calls,
                           live_fragments=len(self.world.store(FragmentOf)), fragments_made=self.fragments_made,
                           bodies=fs.bodies, awake=fs.awake_bodies, frozen=fs.frozen_bodies,
                           last_break=self.last_break, seeds=self.actions.current_seeds(),
                           method=self.actions.current_method(), cleanup_seconds=self.cfg.cleanup_seconds,
                           paused=self.actions.paused)

    def save_screenshot(self, path) -> str:
        out = self.renderer.screenshot(str(path))
        self.hud.say(f"saved {out}")
        print(f"screenshot: {out}", file=sys.stderr)
        return out

    def run(self) -> dict:
        import glfw

        from game.components import FragmentOf
        from game.loop import freeze_heap

        cfg = self.cfg
        freeze_heap()
        t0 = glfw.get_time()
        prev = t0
        last_broke = False
        try:
            while not self.actions.quit_requested and not self.backend.should_close():
                now = glfw.get_time()
                wall = now - prev
                prev = now
                if self.frame_index > 0:
                    self.hud.record(now, wall * 1000.0, last_broke)
                    self._log_frame(wall * 1000.0)
                self.controls.update(wall)
                delta = DEFAULTS.fixed_delta if cfg.frames is not None else wall
                self.step(delta)
                last_broke = self._broke
                last = cfg.frames is not None and self.frame_index + 1 >= cfg.frames
                if last and cfg.screenshot:
                    self.save_screenshot(cfg.screenshot)
                self.backend.present()
                self.frame_index += 1
                if last:
                    break
            if cfg.frames is None and cfg.screenshot and not self.backend.should_close():
                self.step(0.0)                         # draw once more: the last frame was swapped away
                self.save_screenshot(cfg.screenshot)
        finally:
            elapsed = glfw.get_time() - t0
            if self._fs is not None:        # the last frame, to its end
                self._log_frame((glfw.get_time() - prev) * 1000.0)
        if cfg.frame_log:
            write_frame_log(cfg.frame_log, self.frame_rows)
        a = self.actions
        return {
            "frames": self.frame_index, "seconds": elapsed,
            "fps": self.frame_index / elapsed if elapsed > 0 else 0.0,
            "breaks": self.breaks, "fragments": self.fragments_made,
            "live_fragments": len(self.world.store(FragmentOf)), "projectiles": a.projectiles,
            "seeds": a.current_seeds(), "method": a.current_method(),
            "broken": [n for n in self.broken if "/" not in n],
            **break_cost(self.frame_rows),
        }

    def _log_frame(self, wall_ms: float) -> None:
        """The row of the frame that just ended (``wall_ms``: from its start to the next one's)."""
        if not self._keep_rows:
            return
        fs = self._fs
        self.frame_rows.append((self.frame_index - 1, wall_ms, fs.physics_ms, fs.render_ms,
                                fs.gpu_ms if fs.gpu_ms is not None else float("nan"), fs.bodies, fs.awake_bodies,
                                self._shots, len(fs.breaks)))

    def close(self) -> None:
        from game.scene import release

        logging.getLogger("game").removeHandler(self.hud.tap)
        try:
            self.stop_recording("window closed")
            release(self.world)
            if self.world.resources.worker is not None:
                self.world.resources.worker.close()
        finally:
            try:
                self.hud.overlay.release()
                self.renderer.release()
            finally:
                self.backend.close()


#: the frame log's columns (``--frame-log``): frame index, wall ms from its start to the next frame's, the
#: loop's physics / render CPU ms, the GPU ms its timer read (a frame a few frames old; nan: none), bodies,
#: awake bodies, projectiles fired and breaks completed in the frame
FRAME_LOG_COLUMNS = ("frame", "wall_ms", "physics_ms", "render_ms", "gpu_ms", "bodies", "awake", "shots", "breaks")
#: :func:`break_cost`'s windows, in frames: before the first shot, and after the last break
BEFORE_FRAMES = 60
AFTER_FRAMES = 120


def break_cost(rows) -> dict:
    """What a session's breaks cost its frames, from its :data:`FRAME_LOG_COLUMNS` rows.

    ``ms_before``: the median wall ms of the ``BEFORE_FRAMES`` frames before the first shot;
    ``ms_after``: of the ``AFTER_FRAMES`` frames after the frame of the last break (the last shot's
    where nothing broke: ``--no-break``); ``after_over_before``: their ratio (issue 13's play check:
    <= 1.25). None where there was no shot, or not enough frames on either side."""
    none = {"ms_before": None, "ms_after": None, "after_over_before": None}
    if not rows:
        return none
    ms, shots, breaks = np.asarray([(r[1], r[7], r[8]) for r in rows], dtype=np.float64).T
    if not (shots > 0).any():
        return none
    first = int(np.argmax(shots > 0))
    last = int(np.flatnonzero(breaks > 0)[-1]) if (breaks > 0).any() else int(np.flatnonzero(shots > 0)[-1])
    if first < BEFORE_FRAMES or last + AFTER_FRAMES >= len(ms):
        return none
    before = float(np.median(ms[first - BEFORE_FRAMES:first]))
    after = float(np.median(ms[last + 1:last + 1 + AFTER_FRAMES]))
    return {"ms_before": before, "ms_after": after, "after_over_before": after / before if before > 0 else None}


def write_frame_log(path, rows) -> None:
    """``rows`` as CSV with :data:`FRAME_LOG_COLUMNS` (the folder is made)."""
    import csv
    from pathlib import Path

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        out = csv.writer(f)
        out.writerow(FRAME_LOG_COLUMNS)
        out.writerows([r[0], f"{r[1]:.3f}", f"{r[2]:.3f}", f"{r[3]:.3f}", f"{r[4]:.3f}", *r[5:]] for r in rows)


def summary_line(s: dict) -> str:
    line = (f"play: frames={s['frames']} seconds={s['seconds']:.1f} fps={s['fps']:.1f} breaks={s['breaks']} "
            f"fragments={s['fragments']} live_fragments={s['live_fragments']} projectiles={s['projectiles']} "
            f"seeds={s['seeds']} method={s['method']} broken={','.join(s['broken'][:12]) or '-'}")
    if s.get("after_over_before") is not None:
        line += (f" ms_before={s['ms_before']:.1f} ms_after={s['ms_after']:.1f}"
                 f" after_over_before={s['after_over_before']:.2f}")
    return line
