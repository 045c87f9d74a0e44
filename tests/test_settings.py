"""Settings: frozen groups, overrides by flat name, one default per setting, unknown names named."""
import dataclasses
import re
from pathlib import Path

import pytest

from game.clock import FixedClock
from game.errors import UsageError
from game.scene import make_world, release
from game.settings import GROUP_OF, GROUPS, CleanupSettings, DestructionSettings, PhysicsSettings, Settings

GAME = Path(__file__).resolve().parents[1] / "game"


def test_overrides_by_name_land_in_their_group_and_nothing_else_changes():
    s = Settings().with_overrides({"rest_despawn_s": 5.0}, ghost_siblings=False)
    assert s.cleanup.rest_despawn_s == 5.0 and s.destruction.ghost_siblings is False
    changed = {k for k, v in s.as_dict().items() if v != Settings().as_dict()[k]}
    assert changed == {"rest_despawn_s", "ghost_siblings"}
    assert Settings().cleanup.rest_despawn_s == CleanupSettings.rest_despawn_s   # the original is untouched


def test_settings_are_frozen():
    s = Settings()
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.cleanup.rest_speed = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.physics = PhysicsSettings()


def test_unknown_setting_names_the_key_and_the_closest_valid_one():
    with pytest.raises(UsageError, match=r"unknown setting 'rest_despawn'; did you mean 'rest_despawn_s'\?"):
        Settings().with_overrides(rest_despawn=5)
    with pytest.raises(UsageError, match="unknown setting 'ghost_sibling'.*'ghost_siblings'"):
        make_world(settings={"ghost_sibling": False})
    with pytest.raises(UsageError, match="unknown setting 'zzz'; valid settings: step, "):
        make_world(zzz=1)


def test_every_name_is_in_exactly_one_group_and_round_trips():
    names = [f.name for cls in GROUPS.values() for f in dataclasses.fields(cls)]
    assert len(names) == len(set(names)) == len(GROUP_OF)
    assert Settings().with_overrides(Settings().as_dict()) == Settings()
    assert set(GROUPS) == {f.name for f in dataclasses.fields(Settings)}


def test_defaults_are_written_once():
    """No module reads a setting by string key with a default of its own; the engine's own defaults
    (clock, physics) are the settings' defaults."""
    lookup = re.compile(r"""\.get\(\s*["'](%s)["']""" % "|".join(GROUP_OF))
    for path in GAME.rglob("*.py"):
        hits = lookup.findall(path.read_text())
        assert not hits, f"{path.relative_to(GAME)} looks up settings {hits} by name"
    clock = FixedClock()
    p = PhysicsSettings()
    assert (clock.step, clock.max_steps, clock.max_delta) == (p.step, p.max_steps, p.max_delta)
    assert DestructionSettings().collider_pieces == Settings().destruction.collider_pieces


def test_make_world_applies_physics_settings():
    w = make_world(gravity=False, step=1 / 120, max_steps=3, settings={"kill_y": -2.0})
    try:
        res = w.resources
        assert res.settings.physics.gravity is False and res.settings.cleanup.kill_y == -2.0
        assert res.physics.gravity == (0.0, 0.0, 0.0)
        assert res.physics.step_size == res.clock.step == pytest.approx(1 / 120)
        assert res.clock.advance(1.0) == 3
    finally:
        release(w)


def test_make_world_takes_a_settings_object():
    s = Settings().with_overrides(rest_speed=0.2)
    w = make_world(settings=s)
    try:
        assert w.resources.settings is s
    finally:
        release(w)
