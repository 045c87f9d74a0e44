"""`shatter play`: no-display error, defaults, controls, overlay (EGL), and a played window under Xvfb."""
import argparse
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest


ROOT = Path(__file__).resolve().parents[1]
PY = str(ROOT / ".venv" / "bin" / "python") if (ROOT / ".venv" / "bin" / "python").exists() else sys.executable
SUMMARY = re.compile(r"^play: .*\bbreaks=(\d+) fragments=(\d+)\b.*$", re.M)


def _env_without_display():
    return {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}


def test_play_without_display_is_one_error_line():
    out = subprocess.run([PY, "-m", "game", "play"], cwd=ROOT, env=_env_without_display(),
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stdout + out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), out.stderr
    assert "no display" in lines[0] and "shatter run" in lines[0]


def test_bad_options_are_error_lines():
    from game.commands import play
    from game.errors import UsageError

    for bad in (["--fire-at", "x:1,2"], ["--fire-at", "3:1"], ["--screenshot-at", "5"], ["--size", "big"],
                ["--seeds", "0"], ["--frames", "0"]):
        p = argparse.ArgumentParser()
        play.add_arguments(p)
        args = p.parse_args(bad)
        with pytest.raises(UsageError):
            play.config(args)


def test_no_break_and_frame_log_reach_the_config():
    from game.commands import play

    p = argparse.ArgumentParser()
    play.add_arguments(p)
    cfg = play.config(p.parse_args(["--no-break", "--frame-log", "out/f.csv"]))
    assert cfg.no_break and cfg.frame_log == "out/f.csv"
    cfg = play.config(play.default_args())
    assert not cfg.no_break and cfg.frame_log is None


def _rows(ms, shots=(), breaks=()):
    """Frame-log rows (game.play.app.FRAME_LOG_COLUMNS) with the given wall ms, shot and break frames."""
    return [(i, m, 0.0, 0.0, float("nan"), 1, 0, int(i in shots), int(i in breaks)) for i, m in enumerate(ms)]


def test_break_cost_sets_the_frames_after_the_last_break_against_those_before_the_first_shot():
    from game.play.app import AFTER_FRAMES, BEFORE_FRAMES, break_cost, summary_line

    ms = [10.0] * 100 + [50.0] * 20 + [30.0] * 150 + [10.0] * 30          # shot at 100, breaks at 102 and 110
    cost = break_cost(_rows(ms, shots={100}, breaks={102, 110}))
    assert cost["ms_before"] == 10.0
    after = ms[111:111 + AFTER_FRAMES]                                   # the frames after the last break
    assert cost["ms_after"] == float(np.median(after)) == 30.0 and cost["after_over_before"] == 3.0
    # nothing broke (--no-break): the window follows the last shot
    assert break_cost(_rows(ms, shots={100, 105}))["ms_after"] == float(np.median(ms[106:106 + AFTER_FRAMES]))
    # no shot, a shot too early for the second before it, or too late for the 2 s after it: no figure
    none = dict.fromkeys(("ms_before", "ms_after", "after_over_before"))
    assert break_cost(_rows(ms)) == none and break_cost([]) == none
    assert break_cost(_rows(ms, shots={BEFORE_FRAMES - 1})) == none
    assert break_cost(_rows(ms, shots={100}, breaks={len(ms) - AFTER_FRAMES})) == none
    s = {"frames": 300, "seconds": 5.0, "fps": 60.0, "breaks": 2, "fragments": 20, "live_fragments": 20,
         "projectiles": 1, "seeds": 10, "method": "volume", "broken": ["cylinder"], **cost}
    assert summary_line(s).endswith(" ms_before=10.0 ms_after=30.0 after_over_before=3.00")
    assert SUMMARY.search(summary_line(s))
    assert "ms_before" not in summary_line({**s, **none})


def test_default_args_and_scene_frame_the_cylinder():
    from game import scenario
    from game.commands import play
    from game.render.camera import Camera

    args = play.default_args()
    assert args.scenario is None and args.size == "1280x720" and args.frames is None and args.seeds is None
    cfg = play.config(args)
    assert cfg.scenario == play.DEFAULT_SCENARIO and cfg.size == (1280, 720) and cfg.overlay
    sc = scenario.load(cfg.scenario)
    objs = {o.name: o for o in sc.objects}
    cyl = objs["cylinder"]
    assert cyl.shape == "cylinder" and cyl.position == (0.0, 1.0, 0.0) and cyl.scale == (1.0, 1.0, 1.0)
    assert any(o.shape == "cube" and o.scale == (1.0, 1.0, 1.0) for o in sc.objects)
    assert any(o.shape == "mesh" and o.mesh.name == "bunny.obj" for o in sc.objects)
    assert all(o.destructible is not None for o in sc.objects)
    cam = Camera(eye=sc.camera.eye, target=sc.camera.target, fov_deg=sc.camera.fov, aspect=1280 / 720)
    x, y, _ = cam.project((0.0, 1.0, 0.0), 1280, 720)
    assert abs(x - 640) < 1 and abs(y - 360) < 1
    # the centre ray passes within the cylinder (radius 0.5 about the y axis, 0 <= y <= 2)
    o, d = cam.ray(640, 360, 1280, 720)
    ts = np.linspace(0, 20, 4001)
    pts = o + ts[:, None] * d
    inside = (np.hypot(pts[:, 0], pts[:, 2]) < 0.5) & (pts[:, 1] > 0) & (pts[:, 1] < 2)
    assert inside.any()


def test_command_defaults_are_the_play_defaults():
    from game.commands import play
    from game.play.settings import DEFAULTS, PlayConfig

    cfg = play.config(play.default_args())
    ref = PlayConfig(scenario=play.DEFAULT_SCENARIO)
    for name in ("size", "seeds", "method", "cleanup_seconds", "max_fragments", "speed", "projectile_mass",
                 "frames", "overlay", "help", "vsync"):
        assert getattr(cfg, name) == getattr(ref, name), name
    assert cfg.size == DEFAULTS.window_size and cfg.speed == DEFAULTS.projectile_speed
    assert ref.font_px_for(720) == DEFAULTS.font_px and ref.font_px_for(1440) == 2 * DEFAULTS.font_px


class _Actions:
    def __init__(self):
        self.calls = []

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        return lambda *a: self.calls.append((name, *a))

    def window_size(self):
        return (1280, 720)


def test_controls_map_keys_and_mouse():
    glfw = pytest.importorskip("glfw")
    from game.play.controls import Controls
    from game.render.camera import Camera

    cam = Camera(eye=(0, 2, 6), target=(0, 1, 0))
    acts = _Actions()
    c = Controls(cam, acts)
    for key in (glfw.KEY_1, glfw.KEY_2, glfw.KEY_3, glfw.KEY_M, glfw.KEY_R, glfw.KEY_P, glfw.KEY_H, glfw.KEY_F1,
                glfw.KEY_F12, glfw.KEY_ESCAPE):
        c.on_key(key, 0, glfw.PRESS, 0)
    names = [n for n, *_ in acts.calls]
    assert acts.calls[:3] == [("set_seeds", 10), ("set_seeds", 50), ("set_seeds", 100)]
    assert names[3:] == ["toggle_method", "reset", "toggle_pause", "toggle_help", "toggle_stats",
                         "request_screenshot", "quit"]
    acts.calls.clear()
    c.on_cursor(100, 200)                               # click: fire where pressed
    c.on_mouse_button(glfw.MOUSE_BUTTON_LEFT, glfw.PRESS, 0)
    c.on_mouse_button(glfw.MOUSE_BUTTON_LEFT, glfw.RELEASE, 0)
    assert acts.calls == [("fire", 100.0, 200.0)]
    eye0 = cam.eye.copy()                               # drag: orbit, no shot
    c.on_mouse_button(glfw.MOUSE_BUTTON_LEFT, glfw.PRESS, 0)
    c.on_cursor(160, 200)
    c.on_mouse_button(glfw.MOUSE_BUTTON_LEFT, glfw.RELEASE, 0)
    assert len(acts.calls) == 1 and not np.allclose(cam.eye, eye0)
    assert math.isclose(cam.distance, np.linalg.norm(eye0 - cam.target), rel_tol=1e-6)
    d0 = cam.distance
    c.on_scroll(0, 1)
    assert cam.distance < d0
    t0 = cam.target.copy()
    c.on_key(glfw.KEY_W, 0, glfw.PRESS, 0)
    c.update(0.1)
    c.on_key(glfw.KEY_W, 0, glfw.RELEASE, 0)
    c.update(0.1)
    moved = cam.target - t0
    assert moved[2] < 0 and abs(moved[1]) < 1e-9       # forward is -z for this camera, on the ground plane


@pytest.mark.gl
def test_overlay_draws_text_in_two_calls_and_releases(gl_ctx):
    from game.play.overlay import FontAtlas, Overlay

    font = FontAtlas(px=15)
    assert font.image.max() == 255 and font.advance > 0 and font.visible[ord("A")] and not font.visible[ord(" ")]
    fbo = gl_ctx.simple_framebuffer((320, 120))
    fbo.use()
    fbo.clear(0.6, 0.7, 0.8, 1.0)
    ov = Overlay(gl_ctx, (320, 120))
    ov.begin()
    ov.panel(4, 4, 200, 60)
    ov.text(10, 10, "FPS 60.0  batches 3", (1, 1, 1, 1))
    ov.bars(np.arange(10, 100, 3, dtype=np.float32), 110, 2, np.linspace(5, 40, 30), np.tile([[1, 0, 0, 1]], (30, 1)))
    assert ov.draw(fbo) == 2
    img = np.frombuffer(fbo.read(components=3), np.uint8).reshape(120, 320, 3)[::-1].astype(int)
    panel = img[30:60, 150:200]                         # panel, no text
    assert panel.mean() < 80                            # dark over the light background
    text = img[10:10 + font.line_height, 10:120]
    assert text.max() > 200 and (text > 200).mean() > 0.05
    assert (img[72:108, 10:100, 0] > 150).any() and img[72:108, 10:100, 2].min() < 100   # red bars
    assert img[5:115, 260:315].reshape(-1, 3).std(axis=0).max() < 1   # untouched
    ov.release()
    assert sum(ov.gpu.counts().values()) == 0
    fbo.release()


def _play(display, *args, timeout=120):
    env = dict(os.environ, DISPLAY=display, LIBGL_ALWAYS_SOFTWARE="1")
    env.pop("WAYLAND_DISPLAY", None)
    out = subprocess.run([PY, "-m", "game", "play", *args], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=timeout)
    assert out.returncode == 0, out.stdout + out.stderr
    m = SUMMARY.search(out.stdout)
    assert m, out.stdout + out.stderr
    return m, out


def _img(path):
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB")).astype(float)


@pytest.mark.window
def test_play_shoots_the_cylinder_and_draws_the_overlay(xvfb_display, tmp_path):
    before, after, bare = tmp_path / "before.png", tmp_path / "after.png", tmp_path / "bare.png"
    # 640x360 keeps llvmpipe fast; a click at the window centre on frame 3, frame 2 saved before it
    m, out = _play(xvfb_display, "--size", "640x360", "--no-help", "--frames", "90", "--fire-at", "3:320,180",
                   "--screenshot-at", f"2:{before}", "--screenshot", str(after))
    breaks, fragments = int(m.group(1)), int(m.group(2))
    assert breaks >= 1 and fragments > 1, m.group(0)
    assert re.search(r"\bbroken=\S*\bcylinder\b", m.group(0)), m.group(0)
    a, b = _img(before), _img(after)
    assert a.shape == (360, 640, 3)
    # where the cylinder stood (the window centre, right of the stats panel): the picture changed
    region = (slice(120, 250), slice(295, 350))
    diff = np.abs(a[region] - b[region]).mean()
    assert diff > 10.0, f"centre region changed by only {diff:.1f}"
    # the same frame without the overlay: the stats panel's region differs, the rest of the picture does not
    _play(xvfb_display, "--size", "640x360", "--no-overlay", "--frames", "3", "--screenshot", str(bare))
    c = _img(bare)
    panel = (slice(12, 90), slice(12, 200))
    assert np.abs(a[panel] - c[panel]).mean() > 30.0
    assert a[panel].mean() < c[panel].mean() - 30.0          # the panel darkens the sky behind it
    assert (a[panel] > 200).any()                            # light text on it
    elsewhere = (slice(230, 360), slice(420, 640))
    assert np.abs(a[elsewhere] - c[elsewhere]).mean() < 2.0


@pytest.mark.window
def test_play_without_breaking_logs_every_frame_and_the_shots_cost(xvfb_display, tmp_path):
    """--no-break: the same shot at the cylinder breaks nothing; --frame-log has a row per frame with the
    shot in its frame; the summary gives the frames after it over those before it."""
    import csv

    log = tmp_path / "frames.csv"
    m, out = _play(xvfb_display, "--size", "640x360", "--no-help", "--frames", "200", "--no-break",
                   "--fire-at", "65:320,180", "--frame-log", str(log))
    assert (int(m.group(1)), int(m.group(2))) == (0, 0), m.group(0)
    assert re.search(r"\bbroken=- ", m.group(0)) and re.search(r"\bprojectiles=1\b", m.group(0)), m.group(0)
    with log.open() as f:
        rows = list(csv.DictReader(f))
    from game.play.app import FRAME_LOG_COLUMNS

    assert tuple(rows[0]) == FRAME_LOG_COLUMNS and [int(r["frame"]) for r in rows] == list(range(200))
    assert [int(r["frame"]) for r in rows if int(r["shots"])] == [65]
    assert all(int(r["breaks"]) == 0 for r in rows) and all(float(r["wall_ms"]) > 0 for r in rows)
    assert int(rows[-1]["bodies"]) >= int(rows[0]["bodies"]) + 1             # the projectile joined the scene
    ratio = re.search(r"\bms_before=([\d.]+) ms_after=([\d.]+) after_over_before=([\d.]+)", m.group(0))
    assert ratio, m.group(0)
    before, after = (float(v) for v in ratio.groups()[:2])
    ms = [float(r["wall_ms"]) for r in rows]
    assert before == pytest.approx(float(np.median(ms[5:65])), abs=0.06)
    assert after == pytest.approx(float(np.median(ms[66:186])), abs=0.06)
