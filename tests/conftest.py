"""Shared fixtures. One GL context for the whole session (EGL, headless)."""
import os

import pytest

ON_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")


def require(condition: bool, why: str):
    """Skip locally when something optional is missing; on CI it is an error, never a skip."""
    if condition:
        return
    if ON_CI:
        pytest.fail(f"required on CI: {why}")
    pytest.skip(why)


@pytest.fixture(scope="session")
def gl_ctx():
    """A headless EGL moderngl context shared by every GL test."""
    try:
        import moderngl

        ctx = moderngl.create_standalone_context(backend="egl")
    except Exception as exc:  # missing libEGL / Mesa
        require(False, f"EGL context unavailable: {exc}")
    yield ctx
    ctx.release()


@pytest.fixture(scope="session")
def xvfb_display():
    """A private Xvfb server for window tests; yields its DISPLAY string (":N")."""
    import shutil
    import subprocess

    xvfb = shutil.which("Xvfb")
    require(xvfb is not None, "Xvfb is not installed (apt-get install xvfb xauth)")
    proc = subprocess.Popen([xvfb, "-displayfd", "1", "-screen", "0", "1280x720x24", "-nolisten", "tcp"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        display = proc.stdout.readline().strip()      # Xvfb picks a free display number and prints it
        assert display.isdigit(), "Xvfb did not start"
        yield f":{display}"
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()


class FakeRenderer:
    """Stands in for game.render.Renderer where a test needs no pixels: records
    every batch upload (its size) and which handles are live."""

    def __init__(self):
        self.live = set()
        self.hidden = set()
        self.n = 0
        self.batches = []
        self.preloaded = []

    def preload_mesh(self, vertices, faces, interior=None, uv=None, *, key):
        self.preloaded.append(key)

    def add_mesh(self, vertices, faces, interior=None, uv=None, color=None, **_):
        self.n += 1
        self.live.add(self.n)
        return self.n

    def add_meshes(self, items, visible=True):
        self.batches.append(len(items))
        hs = [self.add_mesh(**it) for it in items]
        if not visible:
            self.hidden.update(hs)
        return hs

    def set_visible(self, handles, flag):
        (self.hidden.difference_update if flag else self.hidden.update)(handles)

    def has_mesh(self, h):
        return h in self.live

    def remove_mesh(self, h):
        self.live.remove(h)
        self.hidden.discard(h)
