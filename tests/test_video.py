"""Videos of breaks (game/video.py, `shatter run --video`): frames, size, pixels, memory, GIF, bad input.

imageio and imageio-ffmpeg are dependencies: imported at the top, so a missing
package fails the collection loudly (on CI and off it), never skips.
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import imageio_ffmpeg  # noqa: F401  (the ffmpeg binary's wheel must be installed)
import numpy as np
import pytest
from PIL import Image

from game import scenario
from game.runner import run_scenario
from game.video import GIF_WIDTH, VideoError, VideoRecorder, output_size, video_spec

ROOT = Path(__file__).resolve().parent.parent
CUBE = ROOT / "scenarios" / "cube.toml"
SIZE = (320, 180)
#: mean |difference| per channel (0-255) between a decoded H.264 frame and the PNG of the same frame: libx264
#: at crf 18 with yuv420p (chroma at half resolution) measures about 1; edges of the checkerboard cost most
MEAN_TOLERANCE = 4.0
#: ... and no more than FAR_PIXELS pixels (of 57,600) differ by more than FAR_LEVELS in a channel (measured: none;
#: the frame before or after differs in several hundred, where the projectile was and is)
FAR_LEVELS, FAR_PIXELS = 48, 10
#: resident-memory growth from 2 s to 10 s of recording: 480 frames of 320x180 RGB kept in a list would be
#: 83 MB; the pipe to ffmpeg keeps none (what remains is allocator noise and the per-frame ms list)
RSS_GROWTH_BOUND_MB = 20.0


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def test_mp4_has_one_frame_per_60th_of_a_second_at_the_requested_size(gl_ctx, tmp_path):
    sc = scenario.load(CUBE)
    path = tmp_path / "cube.mp4"
    m = run_scenario(sc, tmp_path, shots=[0.5], size=(640, 360), duration=1.0, worker=False,
                     video=video_spec(path, "320x180"))
    assert m["summary"]["video"] == str(path)
    frames = iio.imread(path, index=None)
    assert frames.shape == (60, 180, 320, 3)          # 1 s x 60, H x W as asked (ffmpeg scaled 640x360)
    assert "h264" in iio.immeta(path).get("codec", "")


def test_a_frame_equals_the_screenshot_of_the_same_simulated_time(gl_ctx, tmp_path):
    sc = scenario.load(CUBE)
    shot_t = 1.0                          # the projectile in flight (launched 0.9 s, 20 m/s): frames differ
    path = tmp_path / "cube.mp4"
    run_scenario(sc, tmp_path, shots=[shot_t], size=SIZE, duration=1.5, worker=False, video=video_spec(path))
    shot = np.asarray(Image.open(tmp_path / f"shot_{shot_t:.2f}s.png").convert("RGB"), np.float64)
    # frame i is rendered at simulated time (i + 1) / 60; the shot is taken after the first frame at >= shot_t
    index = int(round(shot_t * 60)) - 1
    frames = iio.imread(path, index=None).astype(np.float64)

    def far(j):
        """Pixels of frame j more than FAR_LEVELS off the shot in some channel (what the encoder never does)."""
        return int((np.abs(frames[j] - shot).max(axis=2) > FAR_LEVELS).sum())

    assert np.abs(frames[index] - shot).mean() < MEAN_TOLERANCE
    assert far(index) <= FAR_PIXELS
    # and it is that frame, not a neighbour: the projectile has moved a third of a metre in a frame
    assert min(far(index - 1), far(index + 1)) > 20 * max(FAR_PIXELS, 1)


def test_resident_memory_stays_flat_during_a_10s_recording(gl_ctx, tmp_path, monkeypatch):
    sc = scenario.load(CUBE)
    rss = {}
    add = VideoRecorder.add

    def sampling_add(self, fbo):
        add(self, fbo)
        if self.frames in (120, 600):              # 2 s and 10 s of simulated time
            rss[self.frames] = _rss_mb()

    monkeypatch.setattr(VideoRecorder, "add", sampling_add)
    path = tmp_path / "long.mp4"
    run_scenario(sc, tmp_path, size=SIZE, duration=10.0, worker=False, video=video_spec(path))
    assert set(rss) == {120, 600}
    growth = rss[600] - rss[120]
    print(f"RSS at 2 s {rss[120]:.1f} MB, at 10 s {rss[600]:.1f} MB: growth {growth:.2f} MB")
    assert growth < RSS_GROWTH_BOUND_MB, f"RSS grew {growth:.1f} MB from 2 s to 10 s of recording"
    assert sum(1 for _ in iio.imiter(path)) == 600


def test_gif_is_scaled_down_and_keeps_every_third_frame(gl_ctx, tmp_path):
    sc = scenario.load(CUBE)
    path = tmp_path / "cube.gif"
    run_scenario(sc, tmp_path, size=SIZE, duration=1.0, worker=False, video=video_spec(path, "160x90"))
    frames = iio.imread(path, index=None)
    assert frames.shape[:3] == (20, 90, 160)       # 20 fps: 1 s -> 20 frames
    assert frames[..., :3].std() > 5               # a picture, not a blank
    # without a size a GIF is GIF_WIDTH wide (aspect kept); an MP4 keeps the framebuffer's size, sides even
    assert output_size(video_spec(tmp_path / "a.gif"), (1280, 720)) == (GIF_WIDTH, 270)
    assert output_size(video_spec(tmp_path / "a.gif"), SIZE) == SIZE
    assert output_size(video_spec(tmp_path / "a.mp4"), (321, 181)) == (320, 180)


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "game", "run", str(CUBE), *args], capture_output=True, text=True,
                          timeout=120, cwd=cwd)


@pytest.mark.parametrize("video, extra, expected", [
    ("{tmp}/clip.avi", [], "unknown extension '.avi'"),
    ("{tmp}/clip", [], "unknown extension '(none)'"),
    ("{tmp}/afile/clip.mp4", [], "cannot write there"),        # a parent that is a file
    ("{tmp}", [], "unknown extension"),
    ("{tmp}/clip.mp4", ["--video-size", "0x180"], "--video-size must be positive"),
    ("{tmp}/clip.mp4", ["--video-size=-320x180"], "--video-size must be positive"),
    ("{tmp}/clip.mp4", ["--video-size", "big"], "--video-size must look like"),
    ("{tmp}/clip.mp4", ["--no-render"], "--video needs rendering"),
    (None, ["--video-overlay"], "need --video"),
])
def test_bad_video_input_is_one_error_line_before_any_simulation(tmp_path, video, extra, expected):
    (tmp_path / "afile").write_text("not a folder")
    out = tmp_path / "out"
    args = ["--out", str(out), *extra] + (["--video", video.format(tmp=tmp_path)] if video else [])
    r = _cli(*args)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and expected in lines[0], r.stderr
    assert not out.exists()                        # nothing ran: no output folder, no metrics


def test_an_encoder_failure_leaves_metrics_and_exits_nonzero_with_one_line(gl_ctx, tmp_path):
    # a real failure inside ffmpeg: the file is a link to /dev/full, so its first write fails (ENOSPC)
    link = tmp_path / "full.mp4"
    link.symlink_to("/dev/full")
    out = tmp_path / "out"
    r = _cli("--out", str(out), "--duration", "1", "--size", "320x180", "--video", str(link), "--no-worker")
    assert r.returncode == 1, (r.returncode, r.stderr)
    lines = [ln for ln in r.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: video failed"), r.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["summary"]["frames"] == 60 and m["summary"]["video"] is None


def test_recorder_reports_a_dead_encoder_as_a_video_error(tmp_path):
    rec = VideoRecorder(video_spec(tmp_path / "x.mp4"), (64, 64))
    rec.add_bytes(bytes(64 * 64 * 3))
    rec._proc.kill()                               # the encoder dies mid-recording
    rec._proc.wait()
    with pytest.raises(VideoError, match="encoder failed"):
        for _ in range(200):                       # the pipe breaks at the first write after ffmpeg is gone
            rec.add_bytes(bytes(64 * 64 * 3))
    rec.abort()


def test_headless_demo_also_records_demo_mp4(monkeypatch, tmp_path):
    import argparse

    from game.commands import demo
    from game.commands import run as run_cmd

    seen = {}
    monkeypatch.setattr(run_cmd, "run", lambda ns: seen.setdefault("ns", ns) and 0)
    demo.run(argparse.Namespace(headless=True, out=str(tmp_path / "demo"), no_video=False))
    ns = seen["ns"]
    assert ns.video == f"{tmp_path / 'demo'}/demo.mp4" and ns.video_overlay
    assert run_cmd.video_request(ns).kind == "mp4"


def test_bench_video_writes_a_clip_per_row_linked_from_the_report(gl_ctx, tmp_path):
    from game.bench import table1

    assert table1.main(["cube"], [10], ["surface"], size=(160, 90), out=tmp_path, modes=["budgeted"],
                       video=True) == 0
    clip = tmp_path / "cube_surface_10.mp4"
    frames = iio.imread(clip, index=None)
    # 0.5 s before the impact to 2.5 s after, 60 frames a second
    assert frames.shape == (int(round((table1.CLIP_BEFORE + table1.CLIP_AFTER) * 60)), 90, 160, 3)
    rows = json.loads((tmp_path / "results.json").read_text())
    assert rows[0]["video"] == clip.name
    assert f"| [{clip.name}]({clip.name}) |" in (tmp_path / "report.md").read_text()


def test_bench_video_is_only_for_table1():
    from game.cli import main

    assert main(["bench", "--fracture-only", "--video"]) == 2


PLAY_F9 = """
import sys
from game.commands import play
from game.play.app import PlayApp
args = play.default_args()
args.size, args.frames, args.no_help, args.screenshot = "320x180", 30, True, sys.argv[1]
app = PlayApp(play.config(args))
try:
    app.controls.on_key(app.controls.glfw.KEY_F9, 0, app.controls.glfw.PRESS, 0)   # F9, as a player presses it
    app.run()
    print("recorded", app.recorder.frames, app.stop_recording())
finally:
    app.close()
"""


@pytest.mark.window
def test_play_f9_records_what_the_window_shows_with_a_red_dot(xvfb_display, tmp_path):
    shot = tmp_path / "last.png"
    env = dict(os.environ, DISPLAY=xvfb_display, LIBGL_ALWAYS_SOFTWARE="1", PYTHONPATH=str(ROOT))
    env.pop("WAYLAND_DISPLAY", None)
    r = subprocess.run([sys.executable, "-c", PLAY_F9, str(shot)], cwd=tmp_path, env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    words = r.stdout.split()
    assert words[:2] == ["recorded", "30"], r.stdout
    clip = tmp_path / words[2]
    assert clip.parent == tmp_path / "out" and clip.suffix == ".mp4"
    frames = iio.imread(clip, index=None)
    assert frames.shape == (30, 180, 320, 3)          # --frames: one video frame per fixed step
    img = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    corner = img[4:40, 230:320]                        # the REC panel, top right
    red = (corner[..., 0] > 180) & (corner[..., 1] < 80) & (corner[..., 2] < 80)
    assert red.sum() >= 10, "no red dot in the top right corner while recording"
