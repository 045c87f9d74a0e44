"""Where frames go: an offscreen EGL framebuffer, or a GLFW window.

Both backends expose ``ctx`` (moderngl context), ``fbo`` (what the renderer
draws into), ``size`` (framebuffer pixels), ``present()``, ``should_close()``
and ``close()``.
"""
from __future__ import annotations

import os
import sys

import moderngl

from game.render.gpu import GpuResources
from game.render.settings import DEFAULTS as RENDER_DEFAULTS


class NoDisplayError(RuntimeError):
    """A window was asked for where there is no display (no X11/Wayland server, or GLFW cannot open one)."""


class HeadlessBackend:
    """Standalone EGL context with an offscreen colour + depth framebuffer."""

    def __init__(self, size=RENDER_DEFAULTS.size, ctx=None):
        self.size = (int(size[0]), int(size[1]))
        self._own_ctx = ctx is None
        self.ctx = moderngl.create_standalone_context(backend="egl") if ctx is None else ctx
        self.gpu = GpuResources(self.ctx)
        self.fbo = self._make_fbo()
        self.frames = 0
        self._closed = False

    def _make_fbo(self):
        color = self.gpu.renderbuffer(self.size, 4)
        depth = self.gpu.depth_renderbuffer(self.size)
        return self.gpu.framebuffer([color], depth)

    def resize(self, width: int, height: int) -> None:
        self.gpu.release_all()
        self.size = (int(width), int(height))
        self.fbo = self._make_fbo()

    def present(self) -> None:
        """Nothing to show; counts the frame."""
        self.frames += 1

    def poll(self) -> None:
        pass

    def should_close(self) -> bool:
        return self._closed

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self.gpu.release_all()
        if self._own_ctx:
            self.ctx.release()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _display_available() -> bool:
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


class WindowBackend:
    """A GLFW window with a GL 3.3+ core context; ``fbo`` is the default framebuffer.

    ``on_resize`` callbacks ``fn(width, height)`` run when the framebuffer size
    changes (hook ``renderer.resize`` and ``camera.set_viewport`` there); the
    event callbacks are forwarded to ``on_key``/``on_mouse_button``/``on_cursor``/``on_scroll`` lists.
    """

    def __init__(self, size=RENDER_DEFAULTS.size, title: str = "shatter", vsync: bool = True, visible: bool = True):
        import glfw

        self._glfw = glfw
        if not _display_available():
            raise NoDisplayError("no display: DISPLAY / WAYLAND_DISPLAY is not set, so no window can open")
        errors: list[str] = []
        glfw.set_error_callback(lambda code, msg: errors.append(f"{code}: {msg.decode() if isinstance(msg, bytes) else msg}"))
        if not glfw.init():
            raise NoDisplayError("no display: GLFW could not initialise" + (f" ({errors[-1]})" if errors else ""))
        glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 3)
        glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
        glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
        glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
        glfw.window_hint(glfw.VISIBLE, bool(visible))
        glfw.window_hint(glfw.DEPTH_BITS, 24)
        self.window = glfw.create_window(int(size[0]), int(size[1]), title, None, None)
        if not self.window:
            glfw.terminate()
            raise NoDisplayError("no display: GLFW could not create an OpenGL 3.3 core window"
                                 + (f" ({errors[-1]})" if errors else ""))
        glfw.make_context_current(self.window)
        glfw.swap_interval(1 if vsync else 0)
        self.ctx = moderngl.create_context()
        self.fbo = self.ctx.screen
        self.size = tuple(glfw.get_framebuffer_size(self.window))
        self.fbo.viewport = (0, 0, *self.size)
        self.on_resize: list = []
        self.on_key: list = []
        self.on_mouse_button: list = []
        self.on_cursor: list = []
        self.on_scroll: list = []
        glfw.set_framebuffer_size_callback(self.window, self._resized)
        glfw.set_key_callback(self.window, lambda w, *a: [fn(*a) for fn in self.on_key])
        glfw.set_mouse_button_callback(self.window, lambda w, *a: [fn(*a) for fn in self.on_mouse_button])
        glfw.set_cursor_pos_callback(self.window, lambda w, *a: [fn(*a) for fn in self.on_cursor])
        glfw.set_scroll_callback(self.window, lambda w, *a: [fn(*a) for fn in self.on_scroll])
        self.frames = 0
        self._closed = False

    def _resized(self, window, width, height):
        if width <= 0 or height <= 0:      # minimised
            return
        self.size = (int(width), int(height))
        self.fbo.viewport = (0, 0, *self.size)
        for fn in self.on_resize:
            fn(*self.size)

    @property
    def window_size(self) -> tuple[int, int]:
        """Window size in screen coordinates (cursor positions use these; may differ from ``size`` on HiDPI)."""
        return tuple(self._glfw.get_window_size(self.window))

    def cursor(self) -> tuple[float, float]:
        return self._glfw.get_cursor_pos(self.window)

    def poll(self) -> None:
        self._glfw.poll_events()

    def present(self) -> None:
        """Swap buffers and poll events."""
        self._glfw.swap_buffers(self.window)
        self._glfw.poll_events()
        self.frames += 1

    def should_close(self) -> bool:
        return self._closed or bool(self._glfw.window_should_close(self.window))

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self.ctx.release()
        self._glfw.destroy_window(self.window)
        self._glfw.terminate()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
