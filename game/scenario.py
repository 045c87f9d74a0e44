"""Scenario files: TOML scenes with scripted impacts, parsed and validated.

The format is documented in README.md ("Scenario files"). Parsing is strict:
an unknown key names the closest valid key, a wrong type or an impossible
value names the key and what would be accepted. Every error is a
:class:`game.errors.ScenarioError` whose message starts with the file name.
"""
from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from fracture import MAX_SEEDS, METHODS

from . import data
from .errors import ScenarioError
from .render.settings import DEFAULTS as RENDER_DEFAULTS

SHAPES = ("cube", "cylinder", "sphere", "mesh")
SUPPORT_MODES = ("graph", "none")


@dataclass
class DestructibleSpec:
    seeds: int = 50
    method: str = "surface"
    threshold: float = 5.0
    rebreak: bool = False
    max_depth: int = 1
    min_volume: float = 1e-3
    radius: float | None = None
    support: str = "graph"          # graph | none (game/support.py)
    damage_radius: float = 0.5      # m
    bond_strength: float = 100.0    # N s per m^2 of shared face
    damage_impulse: float = 200.0   # N s: harder hits reach beyond damage_radius (game/support.py)
    baked: Path | None = None       # a GLB of baked fragments of this object's mesh (shatter bake / fracture)


@dataclass
class ObjectSpec:
    shape: str = "cube"
    mesh: Path | None = None
    position: tuple = (0.0, 0.5, 0.0)
    rotation: tuple = (0.0, 0.0, 0.0)   # Euler XYZ in degrees
    scale: tuple = (1.0, 1.0, 1.0)
    density: float = 500.0
    static: bool = False
    name: str = ""
    color: tuple = RENDER_DEFAULTS.body_color
    destructible: DestructibleSpec | None = None


@dataclass
class ProjectileSpec:
    time: float = 1.0
    position: tuple = (0.0, 1.0, 4.0)
    velocity: tuple = (0.0, 0.0, -20.0)
    radius: float = 0.1
    mass: float = 2.0


@dataclass
class BreakSpec:
    """A scripted break request (no projectile): ``object`` names an object."""

    time: float = 1.0
    object: str = ""
    radius: float | None = None     # support graph: only bonds within this of ``point`` break (None: all)
    point: tuple | None = None      # world point of a radius break (None: the object's centre of mass)


@dataclass
class CameraSpec:
    eye: tuple = (3.0, 2.0, 3.0)
    target: tuple = (0.0, 1.0, 0.0)
    fov: float = 50.0


@dataclass
class Scenario:
    name: str
    duration: float = 4.0
    seed: int = 0
    gravity: bool = True
    camera: CameraSpec = field(default_factory=CameraSpec)
    objects: list[ObjectSpec] = field(default_factory=list)
    projectiles: list[ProjectileSpec] = field(default_factory=list)
    breaks: list[BreakSpec] = field(default_factory=list)
    path: Path | None = None


def without_breaking(sc: Scenario) -> Scenario:
    """``sc`` with nothing that can break: every object's destructible settings and the scripted breaks
    dropped (the same scene and shots, to set a break's frame cost against: ``shatter play --no-break``)."""
    import dataclasses

    return dataclasses.replace(sc, objects=[dataclasses.replace(o, destructible=None) for o in sc.objects],
                               breaks=[])


class _Checker:
    def __init__(self, source: str):
        self.source = source

    def fail(self, where: str, msg: str):
        raise ScenarioError(f"{self.source}: {where}: {msg}")

    def keys(self, table: dict, allowed: tuple, where: str):
        for key in table:
            if key not in allowed:
                close = difflib.get_close_matches(key, allowed, n=1, cutoff=0.5)
                hint = f"; did you mean '{close[0]}'?" if close else f"; valid keys: {', '.join(allowed)}"
                self.fail(where or "top level", f"unknown key '{key}'{hint}")

    def number(self, table, key, where, default, *, minimum=None, exclusive=False, integer=False, maximum=None):
        if key not in table:
            return default
        v = table[key]
        ok = isinstance(v, int) if integer else isinstance(v, (int, float))
        if isinstance(v, bool) or not ok:
            kind = "an integer" if integer else "a number"
            self.fail(f"{where}{key}", f"expected {kind}, got {type(v).__name__} {v!r}")
        if not math.isfinite(v):
            self.fail(f"{where}{key}", f"must be finite, got {v!r}")
        if minimum is not None and (v <= minimum if exclusive else v < minimum):
            rel = ">" if exclusive else ">="
            self.fail(f"{where}{key}", f"must be {rel} {minimum}, got {v!r}")
        if maximum is not None and v > maximum:
            self.fail(f"{where}{key}", f"must be <= {maximum}, got {v!r}")
        return int(v) if integer else float(v)

    def vec(self, table, key, where, default, n=3, positive=False):
        if key not in table:
            return default
        v = table[key]
        if (
            not isinstance(v, list)
            or len(v) != n
            or any(isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) for x in v)
        ):
            self.fail(f"{where}{key}", f"expected a list of {n} finite numbers, got {v!r}")
        if positive and any(x <= 0 for x in v):
            self.fail(f"{where}{key}", f"every component must be > 0, got {v!r}")
        return tuple(float(x) for x in v)

    def string(self, table, key, where, default, choices=None):
        if key not in table:
            return default
        v = table[key]
        if not isinstance(v, str):
            self.fail(f"{where}{key}", f"expected a string, got {type(v).__name__} {v!r}")
        if choices is not None and v not in choices:
            self.fail(f"{where}{key}", f"must be one of {', '.join(choices)}, got {v!r}")
        return v

    def boolean(self, table, key, where, default):
        if key not in table:
            return default
        v = table[key]
        if not isinstance(v, bool):
            self.fail(f"{where}{key}", f"expected true or false, got {v!r}")
        return v

    def table(self, parent, key, where):
        v = parent.get(key, {})
        if not isinstance(v, dict):
            self.fail(f"{where}{key}", f"expected a table [{key}], got {type(v).__name__}")
        return v

    def array_of_tables(self, parent, key):
        v = parent.get(key, [])
        if not isinstance(v, list) or any(not isinstance(x, dict) for x in v):
            self.fail(key, f"expected an array of tables [[{key}]]")
        return v


def resolve_mesh_path(rel: str, base_dir: Path | None) -> Path:
    """``pybullet_data:NAME`` names a mesh shipped with pybullet; other paths are relative to ``base_dir``."""
    if rel.startswith("pybullet_data:"):
        import pybullet_data  # a data-only package: it holds paths, no physics

        return Path(pybullet_data.getDataPath()) / rel.split(":", 1)[1]
    p = Path(rel)
    return p if p.is_absolute() else (base_dir or Path.cwd()) / p


def parse(text: str, source: str = "<scenario>", base_dir: Path | None = None) -> Scenario:
    """Parse and validate scenario TOML ``text``; ``base_dir`` resolves relative mesh paths."""
    chk = _Checker(source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        # tomllib's message carries "(at line N, column M)", or "(at end of document)"
        # for an unclosed array / table / string: then the last line is named.
        msg = " ".join(str(exc).split())
        if "line " not in msg:
            n_lines = max(1, len(text.splitlines()))
            if "end of document" in msg:
                msg = msg.replace("end of document", f"end of document, line {n_lines}")
            else:
                msg += f" (line {n_lines})"
        raise ScenarioError(f"{source}: TOML syntax error: {msg}") from None
    chk.keys(data, ("name", "duration", "seed", "gravity", "camera", "objects", "projectiles", "breaks"), "")
    default_name = Path(source).stem if source and not source.startswith("<") else "scenario"
    name = chk.string(data, "name", "", default_name)
    if not name or any(c in name for c in "/\\"):
        chk.fail("name", f"must be a non-empty name without slashes, got {name!r}")
    sc = Scenario(
        name=name,
        duration=chk.number(data, "duration", "", 4.0, minimum=0.0, exclusive=True, maximum=3600.0),
        seed=chk.number(data, "seed", "", 0, minimum=0, integer=True),
        gravity=chk.boolean(data, "gravity", "", True),
    )
    cam = chk.table(data, "camera", "")
    chk.keys(cam, ("eye", "target", "fov"), "camera")
    sc.camera = CameraSpec(
        eye=chk.vec(cam, "eye", "camera.", CameraSpec.eye),
        target=chk.vec(cam, "target", "camera.", CameraSpec.target),
        fov=chk.number(cam, "fov", "camera.", 50.0, minimum=1.0, maximum=170.0),
    )
    obj_keys = ("shape", "mesh", "position", "rotation", "scale", "density", "static", "name", "color", "destructible")
    names = set()
    for i, o in enumerate(chk.array_of_tables(data, "objects")):
        w = f"objects[{i}]."
        chk.keys(o, obj_keys, f"objects[{i}]")
        spec = ObjectSpec(
            shape=chk.string(o, "shape", w, "cube", SHAPES),
            position=chk.vec(o, "position", w, ObjectSpec.position),
            rotation=chk.vec(o, "rotation", w, ObjectSpec.rotation),
            scale=chk.vec(o, "scale", w, ObjectSpec.scale, positive=True),
            density=chk.number(o, "density", w, 500.0, minimum=0.0, exclusive=True),
            static=chk.boolean(o, "static", w, False),
            color=chk.vec(o, "color", w, ObjectSpec.color),
        )
        spec.name = chk.string(o, "name", w, f"{spec.shape}{i}")
        if spec.name in names:
            chk.fail(f"{w}name", f"duplicate object name {spec.name!r}")
        names.add(spec.name)
        if spec.shape == "mesh":
            rel = chk.string(o, "mesh", w, None)
            if rel is None:
                chk.fail(f"objects[{i}]", "shape = \"mesh\" needs a mesh = \"path/to/file.obj\" key")
            from .assets import MESH_EXTENSIONS

            p = resolve_mesh_path(rel, base_dir)
            if p.suffix.lower() not in MESH_EXTENSIONS:
                chk.fail(f"{w}mesh", f"unsupported mesh format {p.suffix or '(no extension)'!r}; "
                                     f"expected one of {', '.join(MESH_EXTENSIONS)}")
            if not p.is_file():
                chk.fail(f"{w}mesh", f"file not found: {p}")
            spec.mesh = p
        elif "mesh" in o:
            chk.fail(f"{w}mesh", f"only valid with shape = \"mesh\" (this object's shape is {spec.shape!r})")
        if "destructible" in o:
            d = chk.table(o, "destructible", w)
            dw = f"{w}destructible."
            chk.keys(d, ("seeds", "method", "threshold", "rebreak", "max_depth", "min_volume", "radius", "support",
                         "damage_radius", "bond_strength", "damage_impulse", "baked"), f"{w}destructible")
            spec.destructible = DestructibleSpec(
                seeds=chk.number(d, "seeds", dw, 50, minimum=1, integer=True, maximum=MAX_SEEDS),
                method=chk.string(d, "method", dw, "surface", METHODS),
                threshold=chk.number(d, "threshold", dw, 5.0, minimum=0.0),
                rebreak=chk.boolean(d, "rebreak", dw, False),
                max_depth=chk.number(d, "max_depth", dw, 1, minimum=1, integer=True, maximum=8),
                min_volume=chk.number(d, "min_volume", dw, 1e-3, minimum=0.0),
                radius=chk.number(d, "radius", dw, None, minimum=0.0, exclusive=True),
                support=chk.string(d, "support", dw, "graph", SUPPORT_MODES),
                damage_radius=chk.number(d, "damage_radius", dw, 0.5, minimum=0.0, exclusive=True),
                bond_strength=chk.number(d, "bond_strength", dw, 100.0, minimum=0.0),
                damage_impulse=chk.number(d, "damage_impulse", dw, 200.0, minimum=0.0, exclusive=True),
            )
            if "baked" in d:
                rel = chk.string(d, "baked", dw, "")
                p = Path(rel) if Path(rel).is_absolute() or base_dir is None else base_dir / rel
                if p.suffix.lower() != ".glb":
                    chk.fail(f"{dw}baked", f"expected a .glb of baked fragments (shatter bake), got {rel!r}")
                if not p.is_file():
                    chk.fail(f"{dw}baked", f"file not found: {p}")
                spec.destructible.baked = p
        sc.objects.append(spec)
    for i, pr in enumerate(chk.array_of_tables(data, "projectiles")):
        w = f"projectiles[{i}]."
        chk.keys(pr, ("time", "position", "velocity", "radius", "mass"), f"projectiles[{i}]")
        sc.projectiles.append(
            ProjectileSpec(
                time=chk.number(pr, "time", w, 1.0, minimum=0.0),
                position=chk.vec(pr, "position", w, ProjectileSpec.position),
                velocity=chk.vec(pr, "velocity", w, ProjectileSpec.velocity),
                radius=chk.number(pr, "radius", w, 0.1, minimum=0.0, exclusive=True),
                mass=chk.number(pr, "mass", w, 2.0, minimum=0.0, exclusive=True),
            )
        )
    for i, b in enumerate(chk.array_of_tables(data, "breaks")):
        w = f"breaks[{i}]."
        chk.keys(b, ("time", "object", "radius", "point"), f"breaks[{i}]")
        spec = BreakSpec(time=chk.number(b, "time", w, 1.0, minimum=0.0), object=chk.string(b, "object", w, ""),
                         radius=chk.number(b, "radius", w, None, minimum=0.0, exclusive=True),
                         point=chk.vec(b, "point", w, None) if "point" in b else None)
        if spec.point is not None and spec.radius is None:
            chk.fail(f"{w}point", "only used with radius (a break of the bonds within radius of point)")
        if spec.object not in names:
            chk.fail(f"{w}object", f"no object named {spec.object!r}; objects are: {', '.join(sorted(names)) or 'none'}")
        sc.breaks.append(spec)
    if not sc.objects:
        chk.fail("objects", "a scenario needs at least one [[objects]] entry")
    return sc


def load(path) -> Scenario:
    """Read and validate a scenario file.

    ``path`` that names no file but a shipped scenario (``cube``,
    ``scenarios/cube.toml``) reads the one installed with the package, so the
    examples run from any folder.
    """
    p = Path(path)
    if p.is_dir():
        raise ScenarioError(f"{p}: is a folder, not a scenario file")
    if not p.is_file():
        shipped = data.shipped_scenario(str(path))
        if shipped is None:
            raise ScenarioError(f"scenario file not found: {p} (shipped scenarios: {', '.join(data.shipped_scenarios())})")
        p = shipped
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{p}: cannot read: {exc}") from None
    sc = parse(text, source=str(p), base_dir=p.parent)
    sc.path = p
    return sc
