"""Files shipped inside the package: GLSL shaders and the example scenarios.

The repository keeps them in the top-level ``shaders/`` and ``scenarios/``
folders; ``pyproject.toml`` installs those folders as the packages
``game.shaders`` and ``game.scenarios``, so an editable install and a wheel
read them the same way, through :mod:`importlib.resources`, from any
working directory.
"""
from __future__ import annotations

from importlib import resources
from pathlib import Path


def shader_dir() -> Path:
    """The folder holding the ``.vert`` / ``.frag`` / ``.glsl`` files."""
    return Path(str(resources.files("game.shaders")))


def scenario_dir() -> Path:
    """The folder holding the shipped ``.toml`` scenarios."""
    return Path(str(resources.files("game.scenarios")))


def shipped_scenarios() -> list[str]:
    """Names (file stems) of the shipped scenarios, sorted."""
    return sorted(p.stem for p in scenario_dir().glob("*.toml"))


def shipped_scenario(name: str) -> Path | None:
    """The shipped scenario file called ``name`` (``cube``, ``cube.toml`` or
    ``scenarios/cube.toml``), or None when there is none by that name."""
    stem = Path(name).name
    stem = stem[:-5] if stem.endswith(".toml") else stem
    path = scenario_dir() / f"{stem}.toml"
    parent = Path(name).parent
    if parent not in (Path("."), Path("scenarios")):
        return None
    return path if path.is_file() else None
