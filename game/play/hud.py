"""The heads-up display of `shatter play`: what the overlay shows and where.

* the stats panel (top left): FPS, frame ms, the renderer's numbers, fragments,
  the last break's costs, the next breaks' settings, and a frame-time graph
  that marks the frames with a break (:func:`stats_lines` composes its text);
* a toast (bottom right): the last action's message, for ``TOAST_SECONDS``;
* the last engine warning (top right), for ``WARNING_SECONDS``;
* the help panel (bottom left): the controls table (:func:`game.play.controls.help_rows`).

:class:`Hud` lays these out on a :class:`game.play.overlay.Overlay` (two draw calls).
"""
from __future__ import annotations

import logging
import statistics
import time
from collections import deque

import numpy as np

from .controls import help_rows

# colours (straight RGBA)
PANEL = (0.035, 0.045, 0.065, 0.78)
TEXT = (0.90, 0.93, 0.96, 1.0)
DIM = (0.60, 0.66, 0.74, 1.0)
ACCENT = (1.00, 0.74, 0.30, 1.0)
GOOD = (0.45, 0.85, 0.50, 1.0)
WARN = (1.00, 0.45, 0.35, 1.0)

TOAST_SECONDS = 2.5
WARNING_SECONDS = 5.0
WARNING_CHARS = 110            # longer warnings are cut
HISTORY_FRAMES = 600           # frames the graph and the FPS figures remember
GRAPH_SCALES_MS = (50, 100, 200, 500)   # the graph's full height: the first above most frames, else 1000

#: one line of the panel: (text, colour) runs
Line = list


class WarningTap(logging.Handler):
    """Keeps the last warning of the engine's loggers so the HUD can show it."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.last: tuple[float, str] | None = None

    def emit(self, record):
        try:
            self.last = (time.perf_counter(), record.getMessage())
        except Exception:
            pass


def frame_figures(recent_ms) -> tuple[float, float, float]:
    """(FPS, median ms, worst ms) of the frame times ``recent_ms``; zeros when there are none."""
    fps = len(recent_ms) / (sum(recent_ms) / 1000.0) if recent_ms and sum(recent_ms) > 0 else 0.0
    med = statistics.median(recent_ms) if recent_ms else 0.0
    worst = max(recent_ms) if recent_ms else 0.0
    return fps, med, worst


def stats_lines(*, fps: float, median_ms: float, worst_ms: float, render, overlay_calls: int, live_fragments: int,
                fragments_made: int, bodies: int, last_break, seeds, method: str, cleanup_seconds: float | None,
                paused: bool, show_next: bool = True, awake: int | None = None,
                frozen: int | None = None) -> list[Line]:
    """The stats panel's text lines. ``render``: the frame's :class:`game.render.RenderStats`;
    ``awake`` / ``frozen``: how many of the ``bodies`` moved this frame / are frozen (shown when given);
    ``last_break``: a :class:`game.stats.BreakRecord` or None; ``seeds``: a count or a word;
    ``show_next``: the line of the next breaks' settings (a recorded run has no player to pick them)."""
    rs = render
    lines = [
        [("FPS ", DIM), (f"{fps:5.1f}", GOOD if fps >= 55 else (ACCENT if fps >= 25 else WARN)),
         ("   frame ", DIM), (f"{median_ms:5.1f}", TEXT), (" ms med ", DIM), (f"{worst_ms:6.1f}", TEXT),
         (" worst", DIM)],
        [("batches ", DIM), (f"{rs.batches}", TEXT), (f" (+{overlay_calls or 2} overlay)", DIM),
         ("  shadow casters ", DIM), (f"{rs.shadow_casters}", TEXT)],
        [("triangles ", DIM), (f"{rs.triangles:,}", TEXT), ("  vertices ", DIM), (f"{rs.vertices:,}", TEXT)],
        [("fragments ", DIM), (f"{live_fragments}", TEXT), (" live / ", DIM), (f"{fragments_made}", TEXT),
         (" made", DIM), ("  bodies ", DIM), (f"{bodies}", TEXT)]
        + ([(" (", DIM), (f"{awake}", TEXT), (" awake, ", DIM), (f"{frozen}", TEXT), (" frozen)", DIM)]
           if awake is not None and frozen is not None else []),
    ]
    b = last_break
    if b is not None:
        lines.append([("last break ", DIM), (f"{b.object[:18]}", ACCENT), (f" {b.fragments} pieces", TEXT),
                      (f" {b.method} {b.seeds}", DIM)])
        if b.stage_frames:       # a budgeted break: each stage's main-thread ms and the frames it spanned
            row = []
            for stage, (first, last) in b.stage_frames.items():
                row += [(f"  {stage} ", DIM), (f"{b.stage_ms.get(stage, 0.0):.1f}", TEXT),
                        (f"/{last - first + 1}f", DIM)]
            if b.worker_ms:
                row += [("  worker ", DIM), (f"{b.worker_ms:.0f}", TEXT)]
            lines.append(row + [(" ms", DIM)])
        else:
            lines.append([("  fracture ", DIM), (f"{b.fracture_ms:.1f}", TEXT), ("  spawn ", DIM),
                          (f"{b.spawn_ms:.1f}", TEXT), ("  upload ", DIM), (f"{b.upload_ms:.1f}", TEXT),
                          (" ms", DIM)])
    else:
        lines.append([("last break ", DIM), ("none yet - click to fire" if show_next else "none yet", TEXT)])
        lines.append([])
    if not show_next:
        return lines
    lines.append([("next ", DIM), (f"{seeds} seeds" if isinstance(seeds, int) else "seeds per object", TEXT),
                  (f"  {method}", TEXT),
                  ("  cleanup ", DIM), ("off" if cleanup_seconds is None else f"{cleanup_seconds:g} s", TEXT)]
                 + ([("  PAUSED", WARN)] if paused else []))
    return lines


def graph_scale(ms) -> int:
    """Full height of the frame-time graph in ms: the smallest of 50/100/200/500/1000 above most of ``ms``."""
    p90 = float(np.percentile(ms, 90)) if len(ms) else 0.0
    return next((s for s in GRAPH_SCALES_MS if p90 <= 0.8 * s), 1000)


def clip_warning(message: str) -> str:
    msg = "warning: " + message
    return msg if len(msg) <= WARNING_CHARS else msg[:WARNING_CHARS - 3] + "..."


class Hud:
    """The HUD's state (frame history, toast, last warning) and its layout on ``overlay``."""

    def __init__(self, overlay):
        self.overlay = overlay
        #: (wall-clock s, frame ms, whether a break happened in it) of recent frames (graph, FPS)
        self.history: deque = deque(maxlen=HISTORY_FRAMES)
        self._toast: tuple[float, str, tuple] | None = None
        self.tap = WarningTap()
        self.recording = False         # a video is being recorded: a red dot in the top right corner

    def say(self, text: str, color=ACCENT) -> None:
        """Show ``text`` as a toast."""
        self._toast = (time.perf_counter(), text, color)

    def record(self, now: float, frame_ms: float, broke: bool) -> None:
        self.history.append((now, frame_ms, broke))

    def recent(self, seconds: float = 1.0) -> list[float]:
        """Frame ms of the last ``seconds`` of the history."""
        if not self.history:
            return []
        end = self.history[-1][0]
        return [ms for t, ms, _ in self.history if t >= end - seconds]

    # -- layout --------------------------------------------------------------------------
    def draw(self, fbo, size, lines: list[Line] | None, show_help: bool) -> None:
        """Draw the stats panel (``lines``; None: hidden), toast, warning and help (``show_help``) into ``fbo``."""
        ov = self.overlay
        ov.begin()
        f = ov.font
        lh = f.line_height + 2
        pad = max(6, (2 * f.px) // 3)
        W, H = size
        if lines is not None:
            self._draw_stats(lines, lh, pad)
        if self._toast is not None:
            t, msg, col = self._toast
            if time.perf_counter() - t < TOAST_SECONDS:
                tw = f.text_width(msg)         # bottom right, clear of the help panel
                ov.panel(W - tw - 2 * pad - 8, H - lh - pad - 8, tw + 2 * pad, lh + pad, PANEL)
                ov.text(W - tw - pad - 8, H - lh - pad / 2 - 8, msg, col)
            else:
                self._toast = None
        top = 8
        if self.recording:
            self._draw_recording(W, lh, pad)
            top += lh + pad + 6            # the warning goes below the dot
        warn = self.tap.last
        if warn is not None and time.perf_counter() - warn[0] < WARNING_SECONDS and (lines is not None or show_help):
            msg = clip_warning(warn[1])
            tw = f.text_width(msg)
            ov.panel(W - tw - 2 * pad - 8, top, tw + 2 * pad, lh + pad, PANEL)
            ov.text(W - tw - pad - 8, top + pad / 2, msg, WARN)
        if show_help:
            self._draw_help(H, lh, pad)
        ov.draw(fbo)

    def _draw_recording(self, W, lh, pad) -> None:
        """A red dot and "REC" in a panel at the top right: the overlay's sign that F9 is recording."""
        ov = self.overlay
        label = "REC"
        r = max(3.0, 0.32 * lh)
        tw = ov.font.text_width(label)
        pw = tw + 2 * r + 3 * pad
        x0 = W - pw - 8
        ov.panel(x0, 8, pw, lh + pad, PANEL)
        cx, cy = x0 + pad + r, 8 + (lh + pad) / 2
        # the dot as one-pixel bars (the graph batch draws bars, not circles): half-height sqrt(r^2 - dx^2)
        xs = np.arange(np.floor(cx - r), np.ceil(cx + r), dtype=np.float32)
        half = np.sqrt(np.clip(r * r - (xs + 0.5 - cx) ** 2, 0.0, None)).astype(np.float32)
        ov.bars(xs, cy + half, 1.0, 2 * half, np.tile(np.array([[0.92, 0.12, 0.10, 1.0]], np.float32), (len(xs), 1)))
        ov.text(x0 + 2 * pad + 2 * r, 8 + pad / 2, label, WARN)

    def _draw_stats(self, lines: list[Line], lh: int, pad: int) -> None:
        ov = self.overlay
        f = ov.font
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
        scale = graph_scale([m for _, m, _ in list(self.history)[-int(gw // 2):]])
        ov.text(gx, gy, f"frame ms (0-{scale}), breaks marked", DIM)
        gy += lh
        self._draw_graph(gx, gy, gw, graph_h, scale)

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

    def _draw_help(self, H, lh, pad) -> None:
        ov = self.overlay
        f = ov.font
        rows = help_rows()
        key_w = max(len(k) for k, _ in rows) + 2
        width = max(key_w + len(d) for _, d in rows)
        pw = int(width * f.advance + 2 * pad)
        ph = int((len(rows) + 1) * lh + 2 * pad)
        x0, y0 = 8, H - ph - 8
        ov.panel(x0, y0, pw, ph, PANEL)
        ov.text(x0 + pad, y0 + pad, "CONTROLS", ACCENT)
        y = y0 + pad + lh
        for k, d in rows:
            ov.text(x0 + pad, y, k, ACCENT)
            ov.text(x0 + pad + key_w * f.advance, y, d, TEXT)
            y += lh
