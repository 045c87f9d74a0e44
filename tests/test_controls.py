"""The controls table: one table for the help panel, the --help text and the key bindings."""
import inspect

import pytest

from game.play.actions import PlayActions
from game.play.controls import CONTROLS, SEEDS, controls_text, help_rows, hold_bindings, press_bindings

# what the help panel showed when it had its own copy of the table (the pictures must not change)
HELP_PANEL = (
    ("left click", "fire a projectile through the cursor"),
    ("drag", "orbit the camera (middle drag: pan)"),
    ("scroll", "zoom"),
    ("W A S D", "move the camera;  Q / E: down / up"),
    ("1 / 2 / 3", "10 / 50 / 100 seeds for the next breaks"),
    ("M", "fracture method: surface / volume"),
    ("R", "reset the scene"),
    ("P", "pause"),
    ("F12", "save a screenshot (out/)"),
    ("F9", "start / stop recording a video (out/)"),
    ("F1 / H", "stats overlay / this help"),
    ("Esc", "quit"),
)


def test_help_rows_come_from_the_table():
    assert help_rows() == HELP_PANEL
    assert controls_text().startswith("left click: fire a projectile through the cursor; drag: ")
    assert controls_text().endswith("Esc: quit.")


def test_bindings():
    press = press_bindings()
    assert press["1"] == ("set_seeds", (SEEDS[0],)) and press["3"] == ("set_seeds", (SEEDS[2],))
    assert press["ESCAPE"] == ("quit", ()) and press["F1"] == ("toggle_stats", ()) and press["H"] == ("toggle_help", ())
    assert sorted(hold_bindings()) == ["A", "D", "E", "Q", "S", "W"]
    assert not set(press) & set(hold_bindings())


def test_every_action_exists_with_its_arguments():
    for name, args in press_bindings().values():
        fn = getattr(PlayActions, name)
        inspect.signature(fn).bind(None, *args)            # self + the table's arguments


def test_every_key_is_a_glfw_key():
    glfw = pytest.importorskip("glfw")
    for key in list(press_bindings()) + list(hold_bindings()):
        assert isinstance(getattr(glfw, f"KEY_{key}"), int)


def test_a_key_bound_twice_is_an_error():
    from game.play.controls import Control

    with pytest.raises(ValueError, match="twice"):
        press_bindings(CONTROLS + (Control("again", press=(("M", "reset", ()),)),))
