"""Scenario parsing: shipped files load; every kind of bad input names what is wrong."""
from pathlib import Path

import pytest

from game import scenario
from game.errors import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
MINIMAL = '[[objects]]\nshape = "cube"\n'


@pytest.mark.parametrize("path", sorted((ROOT / "scenarios").glob("*.toml")), ids=lambda p: p.name)
def test_shipped_scenarios_load(path):
    sc = scenario.load(path)
    assert sc.objects and sc.duration > 0
    assert any(o.destructible for o in sc.objects)


def test_at_least_three_scenarios_ship():
    assert len(list((ROOT / "scenarios").glob("*.toml"))) >= 3


def test_defaults_and_values():
    sc = scenario.parse('name = "t"\nduration = 2.5\nseed = 7\n' + MINIMAL + "[objects.destructible]\nseeds = 12\nmethod = \"volume\"\nradius = 0.3\n")
    assert sc.name == "t" and sc.duration == 2.5 and sc.seed == 7
    d = sc.objects[0].destructible
    assert (d.seeds, d.method, d.radius) == (12, "volume", 0.3)


@pytest.mark.parametrize(
    "text, expected",
    [
        ('name = "a"\nduration = = 1\n', "line 2"),                       # syntax error gives the line
        ('nmae = "a"\n' + MINIMAL, "unknown key 'nmae'; did you mean 'name'"),
        (MINIMAL + 'densty = 3.0\n', "did you mean 'density'"),
        (MINIMAL + "[objects.destructible]\nseed = 3\n", "did you mean 'seeds'"),
        ('duration = "long"\n' + MINIMAL, "duration: expected a number"),
        ("duration = 0\n" + MINIMAL, "duration: must be > 0"),
        (MINIMAL + "density = -5.0\n", "density: must be > 0"),
        ('[[projectiles]]\nmass = -1.0\n' + MINIMAL, "mass: must be > 0"),
        (MINIMAL + "position = [1, 2]\n", "position: expected a list of 3"),
        (MINIMAL + "[objects.destructible]\nseeds = 0\n", "seeds: must be >= 1"),
        (MINIMAL + "[objects.destructible]\nseeds = 2.5\n", "seeds: expected an integer"),
        (MINIMAL + '[objects.destructible]\nmethod = "magic"\n', "method: must be one of surface, volume"),
        ('[[objects]]\nshape = "mesh"\nmesh = "does/not/exist.obj"\n', "file not found"),
        ('[[objects]]\nshape = "mesh"\n', "needs a mesh"),
        ("seed = 1\n", "at least one [[objects]]"),
        (MINIMAL + '[[breaks]]\ntime = 1.0\nobject = "nobody"\n', "no object named 'nobody'"),
    ],
)
def test_bad_scenarios_name_the_problem(text, expected):
    with pytest.raises(ScenarioError) as info:
        scenario.parse(text, source="bad.toml")
    msg = str(info.value)
    assert msg.startswith("bad.toml: ")
    assert expected in msg
    assert "\n" not in msg


def test_mesh_paths_resolve_relative_to_the_file(tmp_path):
    import trimesh

    trimesh.creation.box().export(tmp_path / "box.stl")
    f = tmp_path / "s.toml"
    f.write_text('[[objects]]\nshape = "mesh"\nmesh = "box.stl"\n')
    sc = scenario.load(f)
    assert sc.objects[0].mesh == tmp_path / "box.stl"


def test_pybullet_data_mesh_prefix():
    sc = scenario.parse('[[objects]]\nshape = "mesh"\nmesh = "pybullet_data:bunny.obj"\n')
    assert sc.objects[0].mesh.is_file()


def test_missing_file():
    with pytest.raises(ScenarioError, match="scenario file not found"):
        scenario.load("no/such/scenario.toml")


def test_without_breaking_keeps_the_scene_and_drops_what_breaks():
    sc = scenario.load(ROOT / "scenarios" / "playground.toml")
    sc.breaks.append(scenario.BreakSpec(time=1.0, object="cylinder"))
    bare = scenario.without_breaking(sc)
    assert [o.name for o in bare.objects] == [o.name for o in sc.objects]
    assert [(o.shape, o.position, o.scale, o.density) for o in bare.objects] == [
        (o.shape, o.position, o.scale, o.density) for o in sc.objects]
    assert all(o.destructible is None for o in bare.objects) and bare.breaks == []
    assert all(o.destructible is not None for o in sc.objects) and len(sc.breaks) == 1   # the original is kept
