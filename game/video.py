"""Videos of breaks: stream rendered frames into an H.264 MP4 or a GIF while the game runs.

:class:`VideoRecorder` reads each frame from the renderer's offscreen
framebuffer and pipes it straight to the ffmpeg that the ``imageio-ffmpeg``
wheel ships (never a system ffmpeg), so no frame list is held in memory and
the memory of a recording does not grow with its duration. ffmpeg also does
the vertical flip (OpenGL's rows are bottom first) and any scaling, in its own
process, off the game's main thread.

* ``.mp4``: H.264 (libx264, yuv420p, ``+faststart`` so it plays while it
  downloads), one video frame per simulated 1/60 s frame.
* ``.gif``: every third frame (20 fps: GIF delays are whole centiseconds, and
  players clamp shorter ones), scaled to ``GIF_WIDTH`` unless a size is asked
  for, with a palette made from the clip (ffmpeg ``palettegen``/``paletteuse``).

:func:`video_spec` checks a path and size before anything runs
(:class:`game.errors.UsageError`); a failure of the encoder while recording is
a :class:`VideoError`.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from .errors import UsageError

FPS = 60
GIF_FPS = 20
GIF_WIDTH = 480          # px: a few MB for a few seconds of a break
KINDS = {".mp4": "mp4", ".gif": "gif"}
MP4_CRF = 18             # near visually lossless; the pixel test's tolerance assumes this
MP4_PRESET = "veryfast"  # libx264's speed/size trade: the encoder shares the CPU with the game


class VideoError(RuntimeError):
    """The encoder failed while recording (ffmpeg exited, the disk filled up ...)."""


@dataclass(frozen=True)
class VideoSpec:
    """What to record: ``path`` (.mp4 or .gif), ``size`` (W, H) or None (the framebuffer's; GIF: scaled
    to ``GIF_WIDTH``), ``overlay`` (draw the stats overlay onto the frames)."""

    path: Path
    size: tuple[int, int] | None = None
    overlay: bool = False

    @property
    def kind(self) -> str:
        return KINDS[self.path.suffix.lower()]


def parse_video_size(text: str | None) -> tuple[int, int] | None:
    """``"320x180"`` -> (320, 180); None -> None; a UsageError for anything else or a size that is not positive."""
    if text is None:
        return None
    try:
        w, h = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise UsageError(f"--video-size must look like 1280x720, got {text!r}") from None
    if w <= 0 or h <= 0:
        raise UsageError(f"--video-size must be positive, got {text!r}")
    if w > 8192 or h > 8192:
        raise UsageError(f"--video-size must be at most 8192x8192, got {text!r}")
    return w, h


def video_spec(path, size: str | tuple | None = None, overlay: bool = False) -> VideoSpec:
    """Check a video request before anything runs: a known extension, a folder that exists (or can be made)
    and is writable, a positive size. Raises :class:`UsageError` naming what is wrong."""
    p = Path(path)
    if p.suffix.lower() not in KINDS:
        raise UsageError(f"--video {str(path)!r}: unknown extension {p.suffix or '(none)'!r}; "
                         f"expected one of {', '.join(KINDS)}")
    if p.is_dir():
        raise UsageError(f"--video {str(path)!r} is a folder; give a file name such as {p / 'break.mp4'}")
    sz = parse_video_size(size) if isinstance(size, (str, type(None))) else tuple(int(v) for v in size)
    if sz is not None and (sz[0] <= 0 or sz[1] <= 0):
        raise UsageError(f"--video-size must be positive, got {sz[0]}x{sz[1]}")
    # the nearest folder that exists decides: it must be writable (we create the rest)
    parent = p.parent if str(p.parent) else Path(".")
    probe = parent
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise UsageError(f"--video {str(path)!r}: cannot write there ({probe} is not a writable folder)")
    return VideoSpec(p, sz, bool(overlay))


def output_size(spec: VideoSpec, frame_size) -> tuple[int, int]:
    """The encoded frame size: the asked one, else the framebuffer's (GIF: ``GIF_WIDTH`` wide, aspect kept);
    MP4 rounded down to even sides (yuv420p halves the chroma planes)."""
    fw, fh = int(frame_size[0]), int(frame_size[1])
    if spec.size is not None:
        w, h = spec.size
    elif spec.kind == "gif" and fw > GIF_WIDTH:
        w, h = GIF_WIDTH, max(1, round(fh * GIF_WIDTH / fw))
    else:
        w, h = fw, fh
    if spec.kind == "mp4":
        w, h = max(2, w - w % 2), max(2, h - h % 2)
    return w, h


class VideoRecorder:
    """An open encoder fed with the frames of one framebuffer of ``frame_size`` (W, H).

    ``add(fbo)`` reads the framebuffer's colour and sends it to ffmpeg;
    ``close()`` finishes the file. Any failure of the encoder is a :class:`VideoError`.
    """

    def __init__(self, spec: VideoSpec, frame_size, fps: int = FPS):
        import subprocess
        import tempfile

        import imageio_ffmpeg

        self.spec = spec
        self.frame_size = (int(frame_size[0]), int(frame_size[1]))
        self.size = output_size(spec, self.frame_size)
        self.frames = 0              # frames handed to the recorder
        self.encoded = 0             # frames sent to ffmpeg (the GIF keeps every third)
        w, h = self.size
        flip_scale = f"vflip,scale={w}:{h}:flags={'lanczos' if spec.kind == 'gif' else 'bicubic'}"
        if spec.kind == "mp4":
            self._every = 1
            out = ["-vf", flip_scale, "-c:v", "libx264", "-pix_fmt", "yuv420p", "-preset", MP4_PRESET,
                   "-crf", str(MP4_CRF), "-movflags", "+faststart"]
        else:
            self._every = max(1, round(fps / GIF_FPS))
            graph = f"{flip_scale},split[a][b];[a]palettegen=stats_mode=diff[p];[b][p]paletteuse=dither=bayer"
            out = ["-filter_complex", graph, "-loop", "0"]
        rate = fps / self._every
        # the ffmpeg that imageio-ffmpeg's wheel ships; run directly (as imageio_ffmpeg.write_frames does) so
        # that its error output goes to a file we can quote in one line instead of to the user's terminal
        cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-v", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
               "-s", f"{self.frame_size[0]}x{self.frame_size[1]}", "-r", f"{rate:g}", "-i", "-", "-an", *out,
               str(spec.path)]
        spec.path.parent.mkdir(parents=True, exist_ok=True)
        self._log = tempfile.TemporaryFile()
        try:
            self._proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=self._log)
        except OSError as exc:
            self._log.close()
            raise VideoError(f"could not start the encoder for {spec.path}: {_one_line(exc)}") from None

    def add(self, fbo, copies: int = 1) -> None:
        """Append the current colour of ``fbo`` (a moderngl Framebuffer of ``frame_size``) as the next
        ``copies`` frames (a window that drew slower than 60 Hz repeats a frame to keep real speed)."""
        kept = sum(1 for i in range(self.frames, self.frames + copies) if i % self._every == 0)
        self.frames += copies
        if not kept:
            return
        w, h = self.frame_size
        data = fbo.read(viewport=(0, 0, w, h), components=3, alignment=1)  # bottom row first: ffmpeg flips
        for _ in range(kept):
            self.add_bytes(data)

    def add_bytes(self, data: bytes) -> None:
        """Send one raw RGB24 frame, bottom row first."""
        if self._proc is None:
            raise VideoError(f"the encoder for {self.spec.path} is closed")
        try:
            self._proc.stdin.write(data)
        except OSError:                # ffmpeg exited: its own words say why
            self._finish()
            raise VideoError(f"the encoder failed writing {self.spec.path}: {self._reason()}") from None
        self.encoded += 1

    def postfix(self) -> str:
        """The progress bar's note: frames encoded and the file's size so far."""
        try:
            mb = self.spec.path.stat().st_size / 1e6
        except OSError:
            mb = 0.0
        return f"video {self.encoded} frames {mb:.1f} MB"

    def _finish(self) -> int:
        """Close ffmpeg's input and wait for it; its exit status."""
        proc, self._proc = self._proc, None
        if proc is None:
            return 0
        try:
            proc.stdin.close()
        except OSError:
            pass
        try:
            return proc.wait(timeout=120)
        except Exception:
            proc.kill()
            proc.wait()
            return -9

    def _reason(self) -> str:
        """The first line ffmpeg wrote to its error output (the cause; later lines are its consequences)."""
        try:
            self._log.seek(0)
            lines = [ln.strip() for ln in self._log.read().decode("utf-8", "replace").splitlines() if ln.strip()]
        except (OSError, ValueError):
            lines = []
        return _one_line(lines[0] if lines else "ffmpeg exited without a message")

    def close(self) -> None:
        """Finish the file (ffmpeg flushes and exits); raises :class:`VideoError` where it fails."""
        if self._proc is None:
            return
        status = self._finish()
        reason = self._reason() if status != 0 else ""
        self._log.close()
        if status != 0:
            raise VideoError(f"the encoder failed finishing {self.spec.path} (ffmpeg status {status}): {reason}")

    def abort(self) -> None:
        """Stop without raising (a run that failed for another reason)."""
        try:
            self.close()
        except VideoError:
            pass


def _one_line(exc) -> str:
    return " ".join(str(exc).split())[:300] or type(exc).__name__


class StatsOverlay:
    """The window's stats overlay (game/play/hud.py, game/play/overlay.py) drawn onto recorded frames.

    Frame times come from the run, stamped with simulated time, so the FPS
    figure and the graph show what the frames cost, not how fast the video plays.
    """

    def __init__(self, ctx, size):
        from .play.hud import Hud
        from .play.overlay import Overlay
        from .play.settings import PlayConfig

        self.size = (int(size[0]), int(size[1]))
        font_px = PlayConfig(scenario=Path()).font_px_for(self.size[1])  # the window's text size for this height
        self.hud = Hud(Overlay(ctx, self.size, font_px=font_px))
        self.last_break = None
        self.fragments_made = 0

    def note(self, fs, sim_time: float, frame_ms: float | None = None) -> None:
        """Remember frame ``fs`` (a :class:`game.loop.FrameStats`) for the graph and the last break without
        drawing (the frames before a clip starts); ``frame_ms``: the time to show, default ``fs.frame_ms``."""
        for b in fs.breaks:
            self.last_break = b
            self.fragments_made += int(b.fragments)
        self.hud.record(sim_time, fs.frame_ms if frame_ms is None else frame_ms, bool(fs.breaks))

    def draw(self, fbo, renderer, world, fs, sim_time: float, frame_ms: float | None = None) -> None:
        """:meth:`note` frame ``fs``, then draw the panel over ``fbo``."""
        from .components import FragmentOf
        from .play.hud import frame_figures, stats_lines

        self.note(fs, sim_time, frame_ms)
        fps, med, worst = frame_figures(self.hud.recent(1.0))
        lines = stats_lines(fps=fps, median_ms=med, worst_ms=worst, render=renderer.stats,
                            overlay_calls=self.hud.overlay.draw_calls, live_fragments=len(world.store(FragmentOf)),
                            fragments_made=self.fragments_made, bodies=fs.bodies, awake=fs.awake_bodies,
                            frozen=fs.frozen_bodies, last_break=self.last_break,
                            seeds=None, method="", cleanup_seconds=None, paused=False, show_next=False)
        self.hud.draw(fbo, self.size, lines, False)

    def release(self) -> None:
        self.hud.overlay.release()
