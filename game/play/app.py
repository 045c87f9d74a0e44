"""The playable window: a GLFW window, the batched renderer, the game loop, controls and the overlay.

One frame (``PlayApp.step``):

1. scripted clicks (``--fire-at``) due this frame, held camera keys;
2. ``Game.frame(delta)`` - script, physics, destruction, cleanup, render (into the window);
   ``delta`` is the wall-clock time since the previous frame (glfw.get_time), or a
   fixed 1/60 s with ``--frames`` so test runs are reproducible; 0 while paused;
3. the overlay (stats panel + frame-time graph, help panel): two draw calls;
4. screenshots due this frame (they include the overlay), then swap and poll events.
"""
from __future__ import annotations

import logging
import statistics
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

log = logging.getLogger("game.play")

FIXED_DELTA = 1.0 / 60.0
METHOD_CYCLE = ("surface", "volume")
PROJECTILE_RADIUS = 0.12   # m
PROJECTILE_MASS = 4.0      # kg (default of --projectile-mass)

# overlay colours (straight RGBA)
PANEL = (0.035, 0.045, 0.065, 0.78)
TEXT = (0.90, 0.93, 0.96, 1.0)
DIM = (0.60, 0.66, 0.74, 1.0)
ACCENT = (1.00, 0.74, 0.30, 1.0)
GOOD = (0.45, 0.85, 0.50, 1.0)
WARN = (1.00, 0.45, 0.35, 1.0)


@dataclass
class PlayConfig:
    scenario: Path
    size: tuple = (1280, 720)
    seeds: int | None = None
    method: str | None = None
    cleanup_seconds: float | None = 8.0
    max_fragments: int = 2000
    speed: float = 25.0
    projectile_mass: float = PROJECTILE_MASS
    frames: int | None = None
    screenshot: str | None = None
    screenshots_at: dict = field(default_factory=dict)    # frame -> [paths]
    fire_at: dict = field(default_factory=dict)           # frame -> [(x, y)]
    overlay: bool = True
    help: bool = True
    vsync: bool = True
    font_px: int | None = None      # None: from the window height


class _WarningTap(logging.Handler):
    """Keeps the last warning of the engine's loggers so the overlay can show it."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.last: tuple[float, str] | None = None

    def emit(self, record):
        try:
            self.last = (time.perf_counter(), record.getMessage())
        except Exception:
            pass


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
        self.backend = WindowBackend(size=cfg.size, title=self._title(), vsync=cfg.vsync)
        try:
            ctx = self.backend.ctx
            self.renderer = Renderer(ctx, self.backend.size, fbo=self.backend.fbo)
            px = cfg.font_px or max(10, round(15 * self.backend.size[1] / 720))   # 15 px at 720 lines
            self.overlay = Overlay(ctx, self.backend.size, font_px=px)
        except Exception:
            self.backend.close()
            raise
        cam = self.sc.camera
        w, h = self.backend.size
        self.camera = Camera(eye=cam.eye, target=cam.target, fov_deg=cam.fov, aspect=w / max(h, 1))
        self.backend.on_resize.append(self._on_resize)
        settings = {"rest_despawn_s": cfg.cleanup_seconds}
        self.world = make_world(renderer=self.renderer, gravity=self.sc.gravity, seed=self.sc.seed, settings=settings)
        self.world.resources["camera"] = self.camera
        self.game = Game(self.world)
        self.controls = Controls(self.camera, self)
        self.controls.attach(self.backend)
        self.seeds = cfg.seeds
        self.method = cfg.method
        self.show_stats = cfg.overlay
        self.show_help = cfg.overlay and cfg.help
        self.paused = False
        self.quit_requested = False
        self._shot_requested = False
        self._toast: tuple[float, str, tuple] | None = None
        self.frame_index = 0
        self.breaks = 0
        self.fragments_made = 0
        self.projectiles = 0
        self.resets = 0
        self.last_break = None
        self.broken: list[str] = []        # names of the objects broken, in order (repeats dropped)
        #: wall-clock ms of recent frames and whether a break happened in them (graph, FPS)
        self.history: deque = deque(maxlen=600)
        self._tap = _WarningTap()
        logging.getLogger("game").addHandler(self._tap)
        self._spawn_scene()

    # -- scene -------------------------------------------------------------------------
    def _title(self) -> str:
        return f"shatter play - {self.sc.name}"

    def _spawn_scene(self) -> None:
        from game.populate import populate

        # Settling contacts after a spawn do not break anything: the destruction
        # system counts impacts above each contact's resting baseline only.
        populate(self.world, self.sc)
        self._apply_overrides()

    def destructibles(self) -> list:
        from game.components import Destructible

        return list(self.world.store(Destructible).values())

    def _apply_overrides(self) -> None:
        for d in self.destructibles():
            if self.seeds is not None:
                d.seeds = int(self.seeds)
            if self.method is not None:
                d.method = self.method

    # -- actions (called by Controls) ------------------------------------------------------
    def window_size(self) -> tuple[int, int]:
        return self.backend.window_size

    def fire(self, x: float, y: float) -> int:
        """Shoot a projectile from the camera through window position (x, y)."""
        from game.scene import spawn_projectile

        w, h = self.backend.window_size
        origin, direction = self.camera.ray(float(x), float(y), max(w, 1), max(h, 1))
        eid = spawn_projectile(self.world, origin + direction * 0.05, direction * self.cfg.speed,
                               radius=PROJECTILE_RADIUS, mass=self.cfg.projectile_mass, color=(0.16, 0.17, 0.2))
        self.projectiles += 1
        return eid

    def set_seeds(self, n: int) -> None:
        self.seeds = int(n)
        self._apply_overrides()
        self._say(f"next breaks: {n} seeds")

    def toggle_method(self) -> None:
        cur = self.method or self._current_method()
        self.method = METHOD_CYCLE[(METHOD_CYCLE.index(cur) + 1) % len(METHOD_CYCLE)] if cur in METHOD_CYCLE else "surface"
        self._apply_overrides()
        self._say(f"method: {self.method}")

    def reset(self) -> None:
        from game.scene import reset

        reset(self.world)
        self._spawn_scene()
        self.resets += 1
        self._say("scene reset")

    def toggle_pause(self) -> None:
        self.paused = not self.paused
        self._say("paused" if self.paused else "running")

    def toggle_help(self) -> None:
        self.show_help = not self.show_help

    def toggle_stats(self) -> None:
        self.show_stats = not self.show_stats

    def request_screenshot(self) -> None:
        self._shot_requested = True

    def quit(self) -> None:
        self.quit_requested = True

    def _say(self, text: str, color=ACCENT) -> None:
        self._toast = (time.perf_counter(), text, color)

    def _current_method(self) -> str:
        ds = self.destructibles()
        return ds[0].method if ds else "surface"

    def _current_seeds(self):
        if self.seeds is not None:
            return self.seeds
        vals = sorted({d.seeds for d in self.destructibles()})
        return vals[0] if len(vals) == 1 else ("per-object" if vals else "-")

    def _on_resize(self, width: int, height: int) -> None:
        self.renderer.resize(width, height)
        self.camera.set_viewport(width, height)
        self.overlay.resize(width, height)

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
        for x, y in self.cfg.fire_at.get(self.frame_index, ()):
            self.fire(x, y)
        self._enforce_fragment_cap()
        fs = self.game.frame(0.0 if self.paused else delta)
        for b in fs.breaks:
            self.breaks += 1
            self.fragments_made += int(b.fragments)
            self.last_break = b
            if b.object not in self.broken:
                self.broken.append(b.object)
        self._fs = fs
        self._broke = bool(fs.breaks)
        if self.show_stats or self.show_help:
            self._draw_overlay(fs)
        paths = list(self.cfg.screenshots_at.get(self.frame_index, ()))
        if self._shot_requested:
            self._shot_requested = False
            paths.append(f"out/play_{time.strftime('%Y%m%d-%H%M%S')}_{self.frame_index}.png")
        for p in paths:
            self.save_screenshot(p)

    def save_screenshot(self, path) -> str:
        out = self.renderer.screenshot(str(path))
        self._say(f"saved {out}")
        import sys

        print(f"screenshot: {out}", file=sys.stderr)
        return out

    def run(self) -> dict:
        import glfw

        from game.loop import freeze_heap

        cfg = self.cfg
        freeze_heap()
        t0 = glfw.get_time()
        prev = t0
        last_broke = False
        try:
            while not self.quit_requested and not self.backend.should_close():
                now = glfw.get_time()
                wall = now - prev
                prev = now
                if self.frame_index > 0:
                    self.history.append((now, wall * 1000.0, last_broke))
                self.controls.update(wall)
                delta = FIXED_DELTA if cfg.frames is not None else wall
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
        from game.components import FragmentOf

        return {
            "frames": self.frame_index, "seconds": elapsed,
            "fps": self.frame_index / elapsed if elapsed > 0 else 0.0,
            "breaks": self.breaks, "fragments": self.fragments_made,
            "live_fragments": len(self.world.store(FragmentOf)), "projectiles": self.projectiles,
            "seeds": self._current_seeds(), "method": self.method or self._current_method(),
            "broken": [n for n in self.broken if "/" not in n],
        }

    def close(self) -> None:
        from game.scene import release

        logging.getLogger("game").removeHandler(self._tap)
        try:
            release(self.world)
        finally:
            try:
                self.overlay.release()
                self.renderer.release()
            finally:
                self.backend.close()

    # -- overlay -------------------------------------------------------------------------
    def _recent(self, seconds: float = 1.0):
        if not self.history:
            return []
        end = self.history[-1][0]
        return [ms for t, ms, _ in self.history if t >= end - seconds]

    def _draw_overlay(self, fs) -> None:
        from game.components import FragmentOf

        ov = self.overlay
        ov.begin()
        f = ov.font
        lh = f.line_height + 2
        pad = max(6, (2 * f.px) // 3)
        W, H = self.backend.size
        if self.show_stats:
            rs = self.renderer.stats
            recent = self._recent(1.0)
            fps = len(recent) / (sum(recent) / 1000.0) if recent and sum(recent) > 0 else 0.0
            med = statistics.median(recent) if recent else 0.0
            worst = max(recent) if recent else 0.0
            live = len(self.world.store(FragmentOf))
            lines = [
                [("FPS ", DIM), (f"{fps:5.1f}", GOOD if fps >= 55 else (ACCENT if fps >= 25 else WARN)),
                 ("   frame ", DIM), (f"{med:5.1f}", TEXT), (" ms med ", DIM), (f"{worst:6.1f}", TEXT),
                 (" worst", DIM)],
                [("batches ", DIM), (f"{rs.batches}", TEXT), (f" (+{ov.draw_calls or 2} overlay)", DIM),
                 ("  shadow casters ", DIM), (f"{rs.shadow_casters}", TEXT)],
                [("triangles ", DIM), (f"{rs.triangles:,}", TEXT), ("  vertices ", DIM), (f"{rs.vertices:,}", TEXT)],
                [("fragments ", DIM), (f"{live}", TEXT), (" live / ", DIM), (f"{self.fragments_made}", TEXT),
                 (" made", DIM), ("  bodies ", DIM), (f"{fs.bodies}", TEXT)],
            ]
            b = self.last_break
            if b is not None:
                lines.append([("last break ", DIM), (f"{b.object[:18]}", ACCENT), (f" {b.fragments} pieces", TEXT),
                              (f" {b.method} {b.seeds}", DIM)])
                lines.append([("  fracture ", DIM), (f"{b.fracture_ms:.1f}", TEXT), ("  spawn ", DIM),
                              (f"{b.spawn_ms:.1f}", TEXT), ("  upload ", DIM), (f"{b.upload_ms:.1f}", TEXT),
                              (" ms", DIM)])
            else:
                lines.append([("last break ", DIM), ("none yet - click to fire", TEXT)])
                lines.append([])
            cleanup = self.cfg.cleanup_seconds
            seeds = self._current_seeds()
            lines.append([("next ", DIM), (f"{seeds} seeds" if isinstance(seeds, int) else "seeds per object", TEXT),
                          (f"  {self.method or self._current_method()}", TEXT),
                          ("  cleanup ", DIM), ("off" if cleanup is None else f"{cleanup:g} s", TEXT)]
                         + ([("  PAUSED", WARN)] if self.paused else []))
            width_chars = max(sum(len(s) for s, _ in ln) for ln in lines)
            graph_h = int(3 * lh)
            pw = int(width_chars * f.advance + 2 * pad)
            ph = int(len(lines) * lh + graph_h + lh + 2 * pad + 4)
            x0, y0 = 8, 8
            ov.panel(x0, y0, pw, ph, PANEL)
            y = y0 + pad
            for ln in lines:
                x = x0 + pad
                for s, col in ln:
                    x = ov.text(x, y, s, col)
                y += lh
    
            gx, gy, gw = x0 + pad, y + 4, pw - 2 * pad
            scale = self._graph_scale(int(gw // 2))
            ov.text(gx, gy, f"frame ms (0-{scale}), breaks marked", DIM)
            gy += lh
            self._draw_graph(gx, gy, gw, graph_h, scale)
        if self._toast is not None:
            t, msg, col = self._toast
            if time.perf_counter() - t < 2.5:
                tw = f.text_width(msg)         # bottom right, clear of the help panel
                ov.panel(W - tw - 2 * pad - 8, H - lh - pad - 8, tw + 2 * pad, lh + pad, PANEL)
                ov.text(W - tw - pad - 8, H - lh - pad / 2 - 8, msg, col)
            else:
                self._toast = None
        warn = self._tap.last
        if warn is not None and time.perf_counter() - warn[0] < 5.0 and (self.show_stats or self.show_help):
            msg = "warning: " + warn[1]
            msg = msg if len(msg) <= 110 else msg[:107] + "..."
            tw = f.text_width(msg)
            ov.panel(W - tw - 2 * pad - 8, 8, tw + 2 * pad, lh + pad, PANEL)
            ov.text(W - tw - pad - 8, 8 + pad / 2, msg, WARN)
        if self.show_help:
            self._draw_help(W, H, lh, pad)
        ov.draw(self.renderer.fbo)

    def _graph_scale(self, n: int) -> int:
        """Full height of the graph in ms: the smallest of 50/100/200/500/1000 above most recent frames."""
        hist = list(self.history)[-n:]
        p90 = float(np.percentile([m for _, m, _ in hist], 90)) if hist else 0.0
        return next((s for s in (50, 100, 200, 500) if p90 <= 0.8 * s), 1000)

    def _draw_graph(self, x, y, w, h, scale: float = 100.0) -> None:
        ov = self.overlay
        ov.rect(x, y, w, h, (0.0, 0.0, 0.0, 0.35))
        bar = 2
        n = int(w // bar)
        hist = list(self.history)[-n:]
        if hist:
            ms = np.array([m for _, m, _ in hist], np.float32)
            broke = np.array([b for _, _, b in hist], bool)
            xs = x + w - bar * np.arange(len(hist), 0, -1, dtype=np.float32)
            hts = np.clip(ms / scale, 0.0, 1.0) * h
            cols = np.empty((len(hist), 4), np.float32)
            cols[:] = (0.35, 0.80, 0.45, 0.95)
            cols[ms > 1000.0 / 55.0] = (0.95, 0.80, 0.30, 0.95)
            cols[ms > 1000.0 / 30.0] = (0.95, 0.40, 0.30, 0.95)
            ov.bars(xs, y + h, bar - 0.5, hts, cols)
            if broke.any():
                bx = xs[broke]
                ov.bars(bx - 1, y + 6, bar + 1.5, np.full(len(bx), 6.0, np.float32),
                        np.tile(np.array([[1.0, 0.55, 0.15, 1.0]], np.float32), (len(bx), 1)))
        for ms_line, col in ((1000.0 / 60.0, (0.8, 0.9, 1.0, 0.45)), (1000.0 / 30.0, (1.0, 0.6, 0.5, 0.45))):
            ly = y + h - ms_line / scale * h
            ov.rect(x, ly, w, 1, col)

    HELP = (
        ("left click", "fire a projectile through the cursor"),
        ("drag", "orbit the camera (middle drag: pan)"),
        ("scroll", "zoom"),
        ("W A S D", "move the camera;  Q / E: down / up"),
        ("1 / 2 / 3", "10 / 50 / 100 seeds for the next breaks"),
        ("M", "fracture method: surface / volume"),
        ("R", "reset the scene"),
        ("P", "pause"),
        ("F12", "save a screenshot (out/)"),
        ("F1 / H", "stats overlay / this help"),
        ("Esc", "quit"),
    )

    def _draw_help(self, W, H, lh, pad) -> None:
        ov = self.overlay
        f = ov.font
        key_w = max(len(k) for k, _ in self.HELP) + 2
        width = max(key_w + len(d) for _, d in self.HELP)
        pw = int(width * f.advance + 2 * pad)
        ph = int((len(self.HELP) + 1) * lh + 2 * pad)
        x0, y0 = 8, H - ph - 8
        ov.panel(x0, y0, pw, ph, PANEL)
        ov.text(x0 + pad, y0 + pad, "CONTROLS", ACCENT)
        y = y0 + pad + lh
        for k, d in self.HELP:
            ov.text(x0 + pad, y, k, ACCENT)
            ov.text(x0 + pad + key_w * f.advance, y, d, TEXT)
            y += lh


def summary_line(s: dict) -> str:
    return (f"play: frames={s['frames']} seconds={s['seconds']:.1f} fps={s['fps']:.1f} breaks={s['breaks']} "
            f"fragments={s['fragments']} live_fragments={s['live_fragments']} projectiles={s['projectiles']} "
            f"seeds={s['seeds']} method={s['method']} broken={','.join(s['broken'][:12]) or '-'}")
