"""Input for `shatter play`: GLFW events -> camera moves and game actions.

Mouse: left drag orbits (a press released within ``CLICK_PX`` pixels is a
click: fire through the cursor), right drag orbits too, middle drag pans,
scroll zooms. Keys: WASD/QE move the camera (held, scaled by the distance to
the target), 1/2/3 seeds, M method, R reset, P pause, H help, F1 stats,
F12 screenshot, Esc quit.

The actions are callbacks on an ``actions`` object (the app), so the mapping
is testable without a window.
"""
from __future__ import annotations

import math

import numpy as np

CLICK_PX = 4.0              # a press that moved less than this is a click, not a drag
ORBIT_DEG_PER_PX = 0.3
ZOOM_PER_NOTCH = 0.88
MOVE_SPEED = 0.8            # target distances per second
SEED_KEYS = {"1": 10, "2": 50, "3": 100}


class Controls:
    def __init__(self, camera, actions):
        import glfw

        self.glfw = glfw
        self.camera = camera
        self.actions = actions
        self.held: set[int] = set()
        self._button = None
        self._press = (0.0, 0.0)
        self._last = (0.0, 0.0)
        self._dragged = False
        self.cursor = (0.0, 0.0)
        g = glfw
        self._move_keys = {
            g.KEY_W: np.array([0.0, 0.0, 1.0]), g.KEY_S: np.array([0.0, 0.0, -1.0]),
            g.KEY_D: np.array([1.0, 0.0, 0.0]), g.KEY_A: np.array([-1.0, 0.0, 0.0]),
            g.KEY_E: np.array([0.0, 1.0, 0.0]), g.KEY_Q: np.array([0.0, -1.0, 0.0]),
        }
        self._press_keys = {
            g.KEY_1: lambda: actions.set_seeds(SEED_KEYS["1"]),
            g.KEY_2: lambda: actions.set_seeds(SEED_KEYS["2"]),
            g.KEY_3: lambda: actions.set_seeds(SEED_KEYS["3"]),
            g.KEY_M: actions.toggle_method,
            g.KEY_R: actions.reset,
            g.KEY_P: actions.toggle_pause,
            g.KEY_H: actions.toggle_help,
            g.KEY_F1: actions.toggle_stats,
            g.KEY_F12: actions.request_screenshot,
            g.KEY_ESCAPE: actions.quit,
        }

    def attach(self, backend) -> None:
        backend.on_key.append(self.on_key)
        backend.on_mouse_button.append(self.on_mouse_button)
        backend.on_cursor.append(self.on_cursor)
        backend.on_scroll.append(self.on_scroll)

    # -- GLFW callbacks ------------------------------------------------------------
    def on_key(self, key, scancode, action, mods) -> None:
        g = self.glfw
        if key in self._move_keys:
            if action == g.PRESS:
                self.held.add(key)
            elif action == g.RELEASE:
                self.held.discard(key)
            return
        if action == g.PRESS and key in self._press_keys:
            self._press_keys[key]()

    def on_mouse_button(self, button, action, mods) -> None:
        g = self.glfw
        if action == g.PRESS and self._button is None:
            self._button = button
            self._press = self._last = self.cursor
            self._dragged = False
        elif action == g.RELEASE and button == self._button:
            if button == g.MOUSE_BUTTON_LEFT and not self._dragged:
                self.actions.fire(*self._press)
            self._button = None

    def on_cursor(self, x, y) -> None:
        self.cursor = (float(x), float(y))
        if self._button is None:
            return
        if not self._dragged and math.dist(self.cursor, self._press) >= CLICK_PX:
            self._dragged = True
            self._last = self._press
        if not self._dragged:
            return
        dx, dy = x - self._last[0], y - self._last[1]
        self._last = self.cursor
        if self._button == self.glfw.MOUSE_BUTTON_MIDDLE:
            h = max(self.actions.window_size()[1], 1)
            self.camera.pan(dx / h, dy / h)
        else:
            self.camera.orbit(-dx * ORBIT_DEG_PER_PX, dy * ORBIT_DEG_PER_PX)

    def on_scroll(self, dx, dy) -> None:
        if dy:
            self.camera.zoom(ZOOM_PER_NOTCH ** float(dy))

    # -- per frame -----------------------------------------------------------------
    def update(self, dt: float) -> None:
        """Move the camera for the WASD/QE keys held (``dt`` wall-clock seconds)."""
        if not self.held or dt <= 0:
            return
        move = sum((self._move_keys[k] for k in self.held), np.zeros(3))
        if not move.any():
            return
        cam = self.camera
        f = cam.forward.copy()
        f[1] = 0.0
        if np.linalg.norm(f) < 1e-6:
            f = np.array([0.0, 0.0, -1.0])
        f /= np.linalg.norm(f)
        right = np.cross(f, [0.0, 1.0, 0.0])
        step = MOVE_SPEED * max(cam.distance, 1.0) * min(dt, 0.1)
        d = (move[0] * right + move[1] * np.array([0.0, 1.0, 0.0]) + move[2] * f) * step
        cam.eye = cam.eye + d
        cam.target = cam.target + d
        if cam.target[1] < 0.0:          # never look from under the ground
            lift = -cam.target[1]
            cam.target[1] += lift
            cam.eye[1] += lift
