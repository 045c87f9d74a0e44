"""Input for `shatter play`: GLFW events -> camera moves and game actions.

:data:`CONTROLS` is the one table of what every key and mouse gesture does:
the help panel (:func:`help_rows`), the command's ``--help`` text
(:func:`controls_text`) and the key bindings of :class:`Controls` are all read
from it.

Mouse: left drag orbits (a press released within ``CLICK_PX`` pixels is a
click: fire through the cursor), right drag orbits too, middle drag pans,
scroll zooms. Held keys move the camera, scaled by the distance to the target.

The actions are methods of an ``actions`` object (game/play/actions.py), called
by the names in the table, so the mapping is testable without a window.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

CLICK_PX = 4.0              # a press that moved less than this is a click, not a drag
ORBIT_DEG_PER_PX = 0.3
ZOOM_PER_NOTCH = 0.88
MOVE_SPEED = 0.8            # target distances per second
SEEDS = (10, 50, 100)       # the seed counts keys 1, 2, 3 pick
KEY_LABELS = MappingProxyType({"ESCAPE": "Esc"})   # GLFW key names as the help shows them (others as they are)


@dataclass(frozen=True)
class Control:
    """One row of the help panel and the bindings behind it.

    ``press``: (GLFW key name without ``KEY_``, action method name, its arguments) run on key press;
    ``hold``: (GLFW key name, camera move (right, up, forward)) while held;
    ``label``: the key column; empty: the pressed keys' names joined by `` / ``."""

    text: str
    press: tuple[tuple[str, str, tuple], ...] = ()
    hold: tuple[tuple[str, tuple[float, float, float]], ...] = ()
    label: str = ""

    @property
    def keys(self) -> str:
        if self.label:
            return self.label
        return " / ".join(KEY_LABELS.get(k, k) for k, _, _ in self.press)


def _press(key: str, action: str, *args) -> tuple[str, str, tuple]:
    return (key, action, args)


CONTROLS: tuple[Control, ...] = (
    Control("fire a projectile through the cursor", label="left click"),
    Control("orbit the camera (middle drag: pan)", label="drag"),
    Control("zoom", label="scroll"),
    Control("move the camera;  Q / E: down / up", label="W A S D",
            hold=(("W", (0.0, 0.0, 1.0)), ("S", (0.0, 0.0, -1.0)), ("D", (1.0, 0.0, 0.0)),
                  ("A", (-1.0, 0.0, 0.0)), ("E", (0.0, 1.0, 0.0)), ("Q", (0.0, -1.0, 0.0)))),
    Control(f"{' / '.join(str(n) for n in SEEDS)} seeds for the next breaks",
            press=tuple(_press(str(i + 1), "set_seeds", n) for i, n in enumerate(SEEDS))),
    Control("fracture method: surface / volume", press=(_press("M", "toggle_method"),)),
    Control("reset the scene", press=(_press("R", "reset"),)),
    Control("pause", press=(_press("P", "toggle_pause"),)),
    Control("save a screenshot (out/)", press=(_press("F12", "request_screenshot"),)),
    Control("start / stop recording a video (out/)", press=(_press("F9", "toggle_recording"),)),
    Control("stats overlay / this help", press=(_press("F1", "toggle_stats"), _press("H", "toggle_help"))),
    Control("quit", press=(_press("ESCAPE", "quit"),)),
)


def help_rows(controls=CONTROLS) -> tuple[tuple[str, str], ...]:
    """(keys, what they do) per row, as the help panel lists them."""
    return tuple((c.keys, c.text) for c in controls)


def controls_text(controls=CONTROLS) -> str:
    """The table as one sentence (the command's ``--help``)."""
    return "; ".join(f"{k}: {d}" for k, d in help_rows(controls)) + "."


def press_bindings(controls=CONTROLS) -> dict[str, tuple[str, tuple]]:
    """GLFW key name -> (action name, arguments); a key bound twice is an error."""
    out: dict[str, tuple[str, tuple]] = {}
    for c in controls:
        for key, action, args in c.press:
            if key in out:
                raise ValueError(f"key {key} is bound twice")
            out[key] = (action, args)
    return out


def hold_bindings(controls=CONTROLS) -> dict[str, tuple[float, float, float]]:
    """GLFW key name -> camera move (right, up, forward) per held key."""
    return {key: move for c in controls for key, move in c.hold}


class Controls:
    """Routes a window's events: camera gestures here, key presses to ``actions`` by the table's names."""

    def __init__(self, camera, actions, controls=CONTROLS):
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
        self._move_keys = {getattr(glfw, f"KEY_{k}"): np.array(v) for k, v in hold_bindings(controls).items()}
        self._press_keys = {getattr(glfw, f"KEY_{k}"): (getattr(actions, name), args)
                            for k, (name, args) in press_bindings(controls).items()}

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
            fn, args = self._press_keys[key]
            fn(*args)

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
        """Move the camera for the held keys (``dt`` wall-clock seconds)."""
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
