"""game.data: shaders and scenarios are found through the package, from any working directory."""
import os

from game import data


def test_shipped_files_are_found(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)                  # not the repository root
    assert (data.shader_dir() / "mesh.vert").is_file()
    names = data.shipped_scenarios()
    assert {"cube", "cylinder", "playground", "stack"} <= set(names)
    for name in names:
        assert data.shipped_scenario(name) == data.scenario_dir() / f"{name}.toml"


def test_scenario_names_resolve_in_every_spelling():
    want = data.scenario_dir() / "cube.toml"
    for spelling in ("cube", "cube.toml", "scenarios/cube.toml", os.path.join("scenarios", "cube")):
        assert data.shipped_scenario(spelling) == want
    assert data.shipped_scenario("nope") is None
    assert data.shipped_scenario("elsewhere/cube.toml") is None   # a path to another folder is not a name
