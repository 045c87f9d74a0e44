"""Backends: headless EGL framebuffer, and a GLFW window under Xvfb (started by the test)."""
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from conftest import require

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.gl
def test_headless_backend_renders_and_closes():
    from game.backends import HeadlessBackend
    from game.render import Camera, Renderer

    try:
        b = HeadlessBackend(size=(200, 100))
    except Exception as exc:
        require(False, f"EGL unavailable: {exc}")
    try:
        assert b.fbo.size == (200, 100) and b.size == (200, 100)
        r = Renderer(b.ctx, b.size, fbo=b.fbo, shadow_size=256)
        r.render(Camera(aspect=2.0))
        img = r.read_pixels()
        assert img.shape == (100, 200, 3) and img.std() > 0
        b.present()
        assert not b.should_close() and b.frames == 1
        r.release()
        assert sum(r.resource_counts().values()) == 0
    finally:
        b.close()
    assert b.should_close()
    b.close()   # idempotent


def test_window_without_display_is_a_clear_error():
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    code = textwrap.dedent("""
        from game.backends import NoDisplayError, WindowBackend
        try:
            WindowBackend(size=(64, 64))
        except NoDisplayError as exc:
            print("NODISPLAY", exc)
        else:
            print("OPENED")
    """)
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
    assert "NODISPLAY no display" in out.stdout, out.stdout + out.stderr


WINDOW_SCRIPT = textwrap.dedent("""
    import sys
    import numpy as np
    from fracture import cube
    from game.backends import WindowBackend
    from game.render import Camera, Renderer

    b = WindowBackend(size=(320, 240), title="smoke", vsync=False)
    r = Renderer(b.ctx, b.size, fbo=b.fbo, shadow_size=512)
    cam = Camera(eye=(3, 2.5, 4), target=(0, 0.4, 0), aspect=b.size[0] / b.size[1])
    b.on_resize.append(lambda w, h: (r.resize(w, h), cam.set_viewport(w, h)))
    m = cube(0.8)
    h = r.add_mesh(m.vertices, m.faces, None, None, (0.8, 0.3, 0.25))
    for i in range(5):
        r.set_transforms([h], [(0, 0.4 + 0.1 * i, 0)], [(0, 0, 0, 1)])
        stats = r.render(cam)
        if i == 4:
            r.screenshot(sys.argv[1])
        b.present()
    print("FRAMES", b.frames, "BATCHES", stats.batches, "SIZE", b.size, "GL", b.ctx.info["GL_RENDERER"])
    import glfw, time
    glfw.set_window_size(b.window, 400, 300)
    for _ in range(50):
        b.poll()
        if b.size == (400, 300):
            break
        time.sleep(0.02)
    r.render(cam)
    b.present()
    print("RESIZED", b.size, r.size, round(cam.aspect, 3), r.read_pixels().shape)
    r.release()
    b.close()
""")


@pytest.mark.window
def test_window_smoke_under_xvfb(tmp_path, xvfb_display):
    env = dict(os.environ, DISPLAY=xvfb_display, LIBGL_ALWAYS_SOFTWARE="1")
    env.pop("WAYLAND_DISPLAY", None)
    shot = tmp_path / "window.png"
    out = subprocess.run([sys.executable, "-c", WINDOW_SCRIPT, str(shot)], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "FRAMES 5 BATCHES 4" in out.stdout, out.stdout
    assert "RESIZED (400, 300) (400, 300) 1.333 (300, 400, 3)" in out.stdout, out.stdout
    from PIL import Image

    img = np.asarray(Image.open(shot)).astype(int)
    assert img.shape == (240, 320, 3)
    assert img.reshape(-1, 3).std(axis=0).max() > 0
    sky = np.round(np.array([0.62, 0.74, 0.86]) * 255)
    not_sky = np.abs(img - sky).max(axis=2) > 10
    assert not_sky.mean() > 0.2, "window screenshot is all sky"
