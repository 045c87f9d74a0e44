"""HUD text composition (pure) and its layout on the overlay (EGL)."""
from types import SimpleNamespace

import numpy as np
import pytest

from game.play.hud import (ACCENT, GOOD, WARN, WARNING_CHARS, Hud, clip_warning, frame_figures, graph_scale,
                           stats_lines)
from game.render import RenderStats

BREAK = SimpleNamespace(object="cylinder", fragments=47, method="surface", seeds=50, fracture_ms=2.04,
                        spawn_ms=11.8, upload_ms=1.1, stage_frames={}, stage_ms={}, worker_ms=0.0)
BUDGETED = SimpleNamespace(object="cylinder", fragments=47, method="volume", seeds=50, fracture_ms=0.3,
                           spawn_ms=6.0, upload_ms=1.0, stage_frames={"submit": [3, 3], "park": [5, 8], "swap": [9, 9]},
                           stage_ms={"submit": 0.31, "park": 5.2, "swap": 0.8}, worker_ms=12.4)


def lines(**kw):
    base = dict(fps=60.0, median_ms=16.6, worst_ms=20.0, render=RenderStats(batches=5, triangles=1234, vertices=3702,
                shadow_casters=9), overlay_calls=2, live_fragments=12, fragments_made=40, bodies=20, last_break=None,
                seeds=50, method="surface", cleanup_seconds=8.0, paused=False)
    base.update(kw)
    return stats_lines(**base)


def text(line):
    return "".join(s for s, _ in line)


def test_stats_lines():
    ls = lines()
    assert [text(ln) for ln in ls] == [
        "FPS  60.0   frame  16.6 ms med   20.0 worst",
        "batches 5 (+2 overlay)  shadow casters 9",
        "triangles 1,234  vertices 3,702",
        "fragments 12 live / 40 made  bodies 20",
        "last break none yet - click to fire",
        "",
        "next 50 seeds  surface  cleanup 8 s",
    ]
    assert text(lines(awake=3, frozen=15)[3]) == "fragments 12 live / 40 made  bodies 20 (3 awake, 15 frozen)"
    assert ls[0][1][1] == GOOD
    assert lines(fps=30.0)[0][1][1] == ACCENT and lines(fps=10.0)[0][1][1] == WARN
    ls = lines(last_break=BREAK, seeds="per-object", cleanup_seconds=None, paused=True)
    assert text(ls[4]) == "last break cylinder 47 pieces surface 50"
    assert text(ls[5]) == "  fracture 2.0  spawn 11.8  upload 1.1 ms"
    assert text(ls[6]) == "next seeds per object  surface  cleanup off  PAUSED"
    ls = lines(last_break=BUDGETED)     # a budgeted break: its stages and the frames each took
    assert text(ls[5]) == "  submit 0.3/1f  park 5.2/4f  swap 0.8/1f  worker 12 ms"
    assert text(lines(overlay_calls=0)[1]) == "batches 5 (+2 overlay)  shadow casters 9"


def test_frame_figures_and_graph_scale():
    assert frame_figures([]) == (0.0, 0.0, 0.0)
    fps, med, worst = frame_figures([10.0, 20.0, 30.0])
    assert fps == pytest.approx(50.0) and med == 20.0 and worst == 30.0
    assert graph_scale([]) == 50 and graph_scale([16.0] * 10) == 50
    assert graph_scale([60.0] * 10) == 100 and graph_scale([900.0] * 10) == 1000


def test_long_warnings_are_cut():
    assert clip_warning("short") == "warning: short"
    cut = clip_warning("x" * 500)
    assert len(cut) == WARNING_CHARS and cut.endswith("...")


@pytest.mark.gl
def test_hud_draws_its_panels_and_releases(gl_ctx):
    from game.play.overlay import Overlay

    fbo = gl_ctx.simple_framebuffer((640, 360))
    fbo.use()
    fbo.clear(0.6, 0.7, 0.8, 1.0)
    hud = Hud(Overlay(gl_ctx, (640, 360)))
    try:
        for i in range(50):
            hud.record(i / 60.0, 16.0 + (i % 5), i == 40)
        assert len(hud.recent(0.5)) == 31
        hud.say("scene reset")
        hud.draw(fbo, (640, 360), lines(last_break=BREAK), show_help=True)
        assert hud.overlay.draw_calls == 2
        img = np.frombuffer(fbo.read(components=3), np.uint8).reshape(360, 640, 3)[::-1].astype(int)
        assert img[20:60, 20:200].mean() < 120                      # stats panel, top left
        assert img[300:350, 20:200].mean() < 120                    # help panel, bottom left
        assert img[335:350, 560:630].mean() < 150                   # toast, bottom right
        assert img[60:300, 500:630].std(axis=(0, 1)).max() < 1      # open background untouched
    finally:
        hud.overlay.release()
        fbo.release()
    assert sum(hud.overlay.gpu.counts().values()) == 0


@pytest.mark.gl
def test_overlay_text_from_its_line_cache_draws_the_same_pixels(gl_ctx):
    from game.play import overlay as ov

    fbo = gl_ctx.simple_framebuffer((320, 120))
    o = ov.Overlay(gl_ctx, (320, 120))

    def frame(*texts):
        fbo.use()
        fbo.clear(0.0, 0.0, 0.0, 1.0)
        o.begin()
        for k, s in enumerate(texts):
            o.text(10, 10 + 30 * k, s)
        o.draw(fbo)
        return np.frombuffer(fbo.read(components=3), np.uint8).copy()

    try:
        first = frame("fps 60.0", "label")
        assert len(o._lines) == 2
        again = frame("fps 60.0", "label")                 # both lines from the cache
        assert np.array_equal(first, again) and first.max() > 100
        changed = frame("fps 59.0", "label")
        assert not np.array_equal(first, changed) and len(o._lines) == 3
        for i in range(ov.LINE_CACHE_SIZE + 5):             # lines that change every frame: the cache stays bounded
            o.text(0, 0, f"frame {i}")
        assert len(o._lines) <= ov.LINE_CACHE_SIZE
    finally:
        o.release()
        fbo.release()
