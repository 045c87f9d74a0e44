"""Bad input gets a clear answer; failures inside the game loop stay contained.

The corpus is tests/data/bad/ (small files) plus meshes built here. Each case
states the exact outcome: the library raises ``FractureError`` with a message
naming the problem, the CLI prints one line ``error: ...`` on stderr and exits
with status 2, repairable meshes are repaired with a ``FractureWarning`` and
the result is valid. See README.md, "Reliability".
"""
import logging
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import trimesh

import fracture
from fracture import FractureError, FractureWarning, shapes
from fracture import tolerances as tol
from game import scenario
from game.cli import main
from game.errors import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
BAD = ROOT / "tests" / "data" / "bad"
METHODS = ("surface", "volume")


def _raw(name):
    """A data file as trimesh reads it, vertices as written (no validation)."""
    return trimesh.load(BAD / name, force="mesh", process=False)


def _mesh(v, f):
    return trimesh.Trimesh(np.asarray(v, float), np.asarray(f, int), process=False, validate=False)


TET_F = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]


def assert_valid(pieces, volume=None, rel=1e-6):
    assert pieces, "no fragments"
    for p in pieces:
        m = p.mesh
        assert m.is_watertight and m.is_winding_consistent
        assert np.isfinite(np.asarray(m.vertices)).all()
        assert p.volume > 0 and m.volume > 0
    if volume is not None:
        assert sum(p.volume for p in pieces) == pytest.approx(volume, rel=rel)


def _one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("error: "), lines
    assert "Traceback" not in err
    return lines[0]


# ---------------------------------------------------------------- library: meshes
REFUSED = {
    "not a mesh": ("cube.obj", "must be a trimesh.Trimesh, got str"),
    "scene": (trimesh.Scene(), "must be a trimesh.Trimesh, got Scene"),
    "no faces": (_mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], np.zeros((0, 3))), "no triangles"),
    "nan": (_mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [np.nan, 0, 1]], TET_F), "1 vertices with NaN or infinite"),
    "inf": (_mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, np.inf, 1]], TET_F), "1 vertices with NaN or infinite"),
    "collinear": (_mesh([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]], TET_F), "every triangle of the mesh is degenerate"),
    "coplanar": (_mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], TET_F), "zero volume"),
    "one point": (_mesh(np.zeros((4, 3)), TET_F), "zero extent"),
    "bad index": (_mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], [[0, 1, 7], [0, 2, 1], [1, 2, 3], [0, 3, 2]]),
                  "face indices out of range"),
    "single triangle": (_mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]]), "at least 4"),
}


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("case", sorted(REFUSED))
def test_library_refuses_bad_meshes(case, method):
    mesh, expected = REFUSED[case]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FractureWarning)
        with pytest.raises(FractureError, match=expected) as info:
            fracture.fracture_mesh(mesh, 8, method, seed=0)
    assert isinstance(info.value, ValueError)  # documented: FractureError subclasses ValueError
    assert "\n" not in str(info.value)


def test_data_files_match_the_library_cases():
    """The .obj corpus says the same as the meshes built above."""
    for name, expected in [("collinear.obj", "degenerate"), ("coplanar.obj", "zero volume")]:
        with pytest.raises(FractureError, match=expected):
            fracture.fracture_mesh(_raw(name), 8, seed=0)


REPAIRED = {  # file, warning it must give, volume after repair
    "open_cube.obj": ("open or non-manifold", 1.0),
    "inverted_cube.obj": ("inverted winding", 1.0),
    "duplicate_faces.obj": ("3 duplicate triangles", 1.0),
}


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name", sorted(REPAIRED))
def test_repairable_meshes_are_repaired_with_a_warning(name, method):
    what, volume = REPAIRED[name]
    with pytest.warns(FractureWarning, match=what):
        pieces = fracture.fracture_mesh(_raw(name), 8, method, seed=0)
    assert_valid(pieces, volume)


@pytest.mark.parametrize("method", METHODS)
def test_degenerate_triangles_are_dropped(method):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FractureWarning)  # the surface method reports the drop, volume does not
        pieces = fracture.fracture_mesh(_raw("degenerate.obj"), 8, method, seed=0)
    assert_valid(pieces, 1.0)
    src = np.concatenate([p.source_faces for p in pieces]) if method == "surface" else None
    if src is not None:  # none of the zero-area triangles is in a fragment
        assert len(np.unique(src)) == 12


@pytest.mark.parametrize("method", METHODS)
def test_two_coincident_copies_are_one_solid(method):
    c = shapes.cube()
    m = _mesh(np.vstack([c.vertices, c.vertices]), np.vstack([c.faces, c.faces + 8]))
    with pytest.warns(FractureWarning):
        assert_valid(fracture.fracture_mesh(m, 8, method, seed=0), 1.0)


def test_duplicate_repair_keeps_results_deterministic():
    """The first (failed) attempt must not consume the caller's random state."""
    m = _raw("duplicate_faces.obj")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FractureWarning)
        a = fracture.fracture_mesh(m, 8, seed=np.random.default_rng(4))
        b = fracture.fracture_mesh(_raw("cube.obj"), 8, seed=np.random.default_rng(4))
    assert len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.mesh.vertices, y.mesh.vertices)


def _volumeless():
    """Open meshes that enclose no volume (issue 18: still refused): a plane, loose triangles, flat panels."""
    plane = _mesh([[0, 0, 0], [1, 0, 0], [1, 0, 1], [0, 0, 1]], [[0, 1, 2], [0, 2, 3]])
    loose = _mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [3, 0, 0], [4, 0, 1], [3, 1, 0], [0, 3, 3], [1, 3, 3], [0, 4, 2]],
                  [[0, 1, 2], [3, 4, 5], [6, 7, 8]])
    # flat panels: two coplanar unit squares with a gap, and a parallel pair facing each other 1 m apart
    # (between them the winding number is about 0.33: no inside)
    sq = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 1], [0, 0, 1]], float)
    quads = [sq, sq + [1.5, 0, 0], sq + [0, 3, 0], (sq + [0, 4, 0])[::-1]]
    panels = _mesh(np.vstack(quads), np.vstack([np.array([[0, 1, 2], [0, 2, 3]]) + 4 * k for k in range(4)]))
    return {"plane": plane, "three loose triangles": loose, "flat panels": panels}


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name", ["plane", "three loose triangles", "flat panels"])
def test_open_meshes_without_volume_are_refused(name, method):
    # open meshes with a volume become a solid (fracture.solid_repair); these have none
    mesh = _volumeless()[name]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FractureWarning)
        # today's one-line errors: no closed mesh can be made, or what closing gives has no volume
        with pytest.raises(FractureError, match="closed \\(watertight\\) mesh is needed|encloses zero volume") as exc:
            fracture.fracture_mesh(mesh, 8, method, seed=0)
    assert "\n" not in str(exc.value)


def test_an_open_mesh_with_a_volume_is_broken():
    # a sphere cut open by a plane (a hole trimesh's fill_holes cannot close): its cap is interior material
    mesh = trimesh.creation.icosphere(2)
    mesh = _mesh(mesh.vertices, mesh.faces[mesh.triangles_center[:, 1] > -0.2])
    with pytest.warns(FractureWarning, match="generalized winding number"):
        pieces = fracture.fracture_mesh(mesh, 8, "volume", seed=0)
    for p in pieces:
        m = p.mesh
        assert m.is_watertight and m.is_winding_consistent and p.volume > 0
    cap = np.concatenate([p.mesh.triangles_center[p.interior] for p in pieces])
    assert (np.abs(cap[:, 1] + 0.2) < 0.1).any()  # the cap at y ~ -0.2 is among the interior faces


def test_million_triangles_fracture_in_time():
    """Documented in README "Reliability": about 6 s for 1.3 M triangles, 50 seeds, surface method, on an
    idle 2-core machine; the bound leaves room for a loaded machine (18 s seen next to a running soak)."""
    mesh = trimesh.creation.icosphere(subdivisions=8)
    assert len(mesh.faces) >= 1_000_000
    t0 = time.perf_counter()
    pieces = fracture.fracture_mesh(mesh, 50, "surface", seed=0)
    dt = time.perf_counter() - t0
    assert dt < 30.0, f"{len(mesh.faces)} triangles took {dt:.1f} s"
    assert len(pieces) >= 40
    assert_valid(pieces, mesh.volume, rel=1e-9)
    assert sum(len(p.source_faces) for p in pieces) == len(mesh.faces)


def test_triangle_cap_is_refused_before_any_work(monkeypatch):
    monkeypatch.setattr(tol, "MAX_TRIANGLES", 100)
    with pytest.raises(FractureError, match=r"320 triangles; at most 100 \(tolerances.MAX_TRIANGLES\)"):
        fracture.fracture_mesh(trimesh.creation.icosphere(2), 8)


# ---------------------------------------------------------------- library: parameters
CUBE = shapes.cube()


@pytest.mark.parametrize(
    "kwargs, expected",
    [
        (dict(n_seeds=0), "n_seeds must be at least 1, got 0"),
        (dict(n_seeds=-5), "n_seeds must be at least 1, got -5"),
        (dict(n_seeds=2.5), "n_seeds must be an integer, got float 2.5"),
        (dict(n_seeds=3.0), "n_seeds must be an integer"),
        (dict(n_seeds="5"), "n_seeds must be an integer, got str"),
        (dict(n_seeds=True), "n_seeds must be an integer"),
        (dict(n_seeds=None), "n_seeds must be an integer"),
        (dict(n_seeds=tol.MAX_SEEDS + 1), f"n_seeds must be at most {tol.MAX_SEEDS}"),
        (dict(method="magic"), "unknown method 'magic'; expected one of surface, volume"),
        (dict(method=None), "unknown method None"),
        (dict(method="Surface"), "unknown method 'Surface'"),
        (dict(seed=-1), "seed must be a non-negative integer, got -1"),
        (dict(seed=1.5), "seed must be an int, None or a numpy Generator, got float"),
        (dict(seed="x"), "seed must be an int"),
        (dict(points=[[0.0, np.nan]]), r"points contain NaN or infinite coordinates \(1 of 1 points\)"),
        (dict(points=[[0.1, 0.1, 0.1], [np.inf, 0, 0]]), "NaN or infinite"),
        (dict(points=np.zeros((0, 3))), "S >= 1"),
        (dict(points=np.zeros((3, 4))), r"shape \(S, 2\) or \(S, 3\)"),
        (dict(points=[["a", "b"]]), "array of numbers"),
        (dict(points=np.zeros((tol.MAX_SEEDS + 1, 2))), f"at most {tol.MAX_SEEDS} seed points"),
        (dict(impact=[0.0, np.nan, 0.0]), "impact must be a finite"),
        (dict(impact=[1.0, 2.0]), "impact must be a finite"),
        (dict(impact="here"), "impact must be a finite"),
        (dict(radius=0.5), "radius needs an impact point"),
        (dict(impact=[0, 0, 0], radius=-1.0), "radius must be a positive finite length"),
        (dict(impact=[0, 0, 0], radius=float("nan")), "radius must be a positive finite length"),
    ],
    ids=lambda x: x if isinstance(x, str) else None,
)
@pytest.mark.parametrize("method", METHODS)
def test_bad_parameters(kwargs, expected, method):
    kw = {"method": method, **kwargs}
    n = kw.pop("n_seeds", 8)
    with pytest.raises(FractureError, match=expected):
        fracture.fracture_mesh(CUBE, n, **kw)


def test_seed_cap_itself_is_accepted_by_the_check():
    from fracture.api import _check_count

    assert _check_count(tol.MAX_SEEDS) == tol.MAX_SEEDS
    assert _check_count(np.int64(7)) == 7


def test_volume_method_needs_3d_points():
    with pytest.raises(FractureError, match=r"needs \(S, 3\) seed points"):
        fracture.fracture_mesh(CUBE, method="volume", points=[[0.1, 0.2], [0.3, -0.2]])


def test_impact_outside_is_projected_with_a_warning():
    """Volume method: an impact point outside the solid moves to the nearest surface point."""
    with pytest.warns(FractureWarning, match="outside the solid; using the nearest surface point"):
        pieces = fracture.fracture_mesh(CUBE, 12, "volume", seed=0, impact=[5.0, 0.1, 0.0], radius=0.4)
    assert_valid(pieces, 1.0, rel=1e-4)
    assert len(pieces) >= 2


def test_impact_is_ignored_by_the_surface_method():
    with warnings.catch_warnings():
        warnings.simplefilter("error", FractureWarning)
        a = fracture.fracture_mesh(CUBE, 12, "surface", seed=0, impact=[5.0, 0.1, 0.0])
    b = fracture.fracture_mesh(CUBE, 12, "surface", seed=0)
    assert [len(p.mesh.faces) for p in a] == [len(p.mesh.faces) for p in b]


def test_seed_points_outside_the_mesh_are_not_an_error():
    pieces = fracture.fracture_mesh(CUBE, method="volume", points=[[0.2, 0.0, 0.0], [-0.2, 0.0, 0.0], [9, 9, 9]])
    assert_valid(pieces, 1.0, rel=1e-4)


# ---------------------------------------------------------------- CLI: shatter fracture
def _run_cli(argv, capsys):
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse errors exit directly
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


CLI_MESH_ERRORS = {  # file in tests/data/bad (or a missing one), expected message part
    "no_such_file.obj": "no such file",
    "empty.obj": "file is empty",
    "garbage.stl": "cannot read as a .stl mesh",
    "text.stl": "file contains no triangles",
    "notes.txt": "unsupported mesh format '.txt'",
    "no_faces.obj": "file contains no triangles",
    "nan.obj": "NaN or infinite",
    "inf.obj": "NaN or infinite",
    "collinear.obj": "every triangle of the mesh is degenerate",
    "coplanar.obj": "zero volume",
}


@pytest.mark.parametrize("name", sorted(CLI_MESH_ERRORS))
def test_cli_bad_mesh_files(name, capsys, tmp_path):
    rc, out, err = _run_cli(["fracture", str(BAD / name), "--seeds", "5", "-o", str(tmp_path / "o.glb")], capsys)
    assert rc == 2
    line = _one_error_line(err)
    assert CLI_MESH_ERRORS[name] in line
    if name != "collinear.obj" and name != "coplanar.obj":
        assert name in line  # file problems name the file
    assert not (tmp_path / "o.glb").exists()


def test_cli_folder_as_mesh(capsys, tmp_path):
    d = tmp_path / "dir.obj"
    d.mkdir()
    rc, _, err = _run_cli(["fracture", str(d), "-o", str(tmp_path / "o.glb")], capsys)
    assert rc == 2 and "not a file" in _one_error_line(err)


@pytest.mark.parametrize("name", sorted(REPAIRED) + ["degenerate.obj"])
def test_cli_repairs_with_a_warning(name, capsys, tmp_path):
    out = tmp_path / "o.glb"
    rc, stdout, err = _run_cli(["fracture", str(BAD / name), "--seeds", "6", "-o", str(out)], capsys)
    assert rc == 0, err
    lines = err.strip().splitlines()
    assert all(x.startswith("warning: ") for x in lines), lines
    if name in REPAIRED:
        assert any(REPAIRED[name][0] in x for x in lines)
    scene = trimesh.load(out)
    assert len(scene.geometry) >= 2 and "fragments" in stdout


@pytest.mark.parametrize(
    "args, expected",
    [
        (["--seeds", "0"], "--seeds must be at least 1, got 0"),
        (["--seeds", "-3"], "--seeds must be at least 1, got -3"),
        (["--seeds", "2.5"], "invalid int value: '2.5'"),
        (["--seeds", "many"], "invalid int value"),
        (["--seeds", str(tol.MAX_SEEDS + 1)], f"--seeds must be at most {tol.MAX_SEEDS}"),
        (["--method", "magic"], "invalid choice: 'magic'"),
        (["--seed", "-1"], "seed must be a non-negative integer"),
        (["--seed", "x"], "invalid int value"),
    ],
)
def test_cli_bad_parameters(args, expected, capsys, tmp_path):
    rc, _, err = _run_cli(["fracture", str(BAD / "cube.obj"), *args, "-o", str(tmp_path / "o.glb")], capsys)
    assert rc == 2
    assert expected in _one_error_line(err)


@pytest.mark.parametrize(
    "args, expected",
    [
        (["--seeds", "0"], "--seeds: expected positive integers such as 10,50,100, got '0'"),
        (["--seeds", "10,x"], "--seeds: expected a comma-separated list of integers"),
        (["--scene", "bodies", "--bodies", ""], "--bodies: expected positive integers"),
        (["--size", "big"], "big"),
    ],
)
def test_cli_bench_bad_parameters(args, expected, capsys):
    """Bad bench options are one line naming the option, before any GL or timing work."""
    rc, _, err = _run_cli(["bench", *args], capsys)
    assert rc == 2
    assert expected in _one_error_line(err)


def test_cli_unwritable_output_is_one_line(capsys, tmp_path, monkeypatch):
    def denied(*a, **k):
        raise PermissionError(13, "Permission denied", str(tmp_path / "o.glb"))

    import game.export

    monkeypatch.setattr(game.export, "write_glb", denied)
    rc, _, err = _run_cli(["fracture", str(BAD / "cube.obj"), "--seeds", "4", "-o", str(tmp_path / "o.glb")], capsys)
    assert rc == 2 and "Permission denied" in _one_error_line(err)
    (tmp_path / "d.glb").mkdir()                      # and for real: the output path is a folder
    monkeypatch.undo()
    rc, _, err = _run_cli(["fracture", str(BAD / "cube.obj"), "--seeds", "4", "-o", str(tmp_path / "d.glb")], capsys)
    assert rc == 2 and "Is a directory" in _one_error_line(err)


def test_cli_internal_error_is_one_line_status_1(capsys, tmp_path, monkeypatch):
    def bug(*a, **k):
        raise KeyError("oops")

    monkeypatch.setattr(fracture, "fracture_mesh", bug)
    monkeypatch.delenv("SHATTER_DEBUG", raising=False)
    rc, _, err = _run_cli(["fracture", str(BAD / "cube.obj"), "-o", str(tmp_path / "o.glb")], capsys)
    assert rc == 1
    assert "internal error: KeyError" in _one_error_line(err)


def test_cli_subprocess_stderr_is_exactly_one_line(tmp_path):
    """Outside pytest's capture: no banner, no warning text, no traceback besides the one line."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("SHATTER_DEBUG", None)
    cases = [
        (["fracture", str(BAD / "garbage.stl"), "-o", str(tmp_path / "a.glb")], "cannot read"),
        (["run", str(BAD / "unknown_key.toml"), "--no-render", "--out", str(tmp_path / "r")], "did you mean 'density'"),
    ]
    for argv, expected in cases:
        r = subprocess.run([sys.executable, "-m", "game", *argv], capture_output=True, text=True, env=env,
                           cwd=ROOT, timeout=120)
        assert r.returncode == 2, r.stderr
        assert expected in _one_error_line(r.stderr)


# ---------------------------------------------------------------- scenario files
SCENARIO_ERRORS = {
    "syntax.toml": ["TOML syntax error", "line 3"],
    "unclosed.toml": ["TOML syntax error", "Unclosed array", "line 5"],
    "unknown_key.toml": ["objects[0]: unknown key 'densty'", "did you mean 'density'?"],
    "wrong_type.toml": ["duration: expected a number, got str 'four seconds'"],
    "negative_mass.toml": ["projectiles[0].mass: must be > 0"],
    "negative_density.toml": ["objects[0].density: must be > 0"],
    "missing_mesh.toml": ["objects[0].mesh: file not found", "no_such_mesh.obj"],
    "zero_duration.toml": ["duration: must be > 0"],
}
RUN_ERRORS = {  # load fine, refused when the run spawns the object (before any GL or pybullet work)
    "unreadable_mesh.toml": ["objects[0] ('mesh0')", "garbage.stl: cannot read as a .stl mesh"],
    "flat_mesh.toml": ["objects[0] ('sheet')", "zero volume"],
}


@pytest.mark.parametrize("name", sorted(SCENARIO_ERRORS))
def test_scenario_load_errors(name):
    with pytest.raises(ScenarioError) as info:
        scenario.load(BAD / name)
    msg = str(info.value)
    assert msg.startswith(str(BAD / name) + ": ")
    assert "\n" not in msg
    for part in SCENARIO_ERRORS[name]:
        assert part in msg, msg


@pytest.mark.parametrize("name", sorted(RUN_ERRORS))
def test_scenario_run_errors(name, tmp_path):
    from game.runner import run_scenario

    sc = scenario.load(BAD / name)
    with pytest.raises(ScenarioError) as info:
        run_scenario(sc, tmp_path, render=False)
    for part in RUN_ERRORS[name]:
        assert part in str(info.value)


@pytest.mark.parametrize("name", sorted(SCENARIO_ERRORS) + sorted(RUN_ERRORS))
def test_cli_run_bad_scenarios(name, capsys, tmp_path):
    rc, _, err = _run_cli(["run", str(BAD / name), "--no-render", "--out", str(tmp_path / "r")], capsys)
    assert rc == 2
    line = _one_error_line(err)
    for part in (SCENARIO_ERRORS.get(name) or RUN_ERRORS[name]):
        assert part in line
    assert not (tmp_path / "r" / "metrics.json").exists()


def test_scenario_more_edge_cases(tmp_path):
    with pytest.raises(ScenarioError, match="is a folder"):
        scenario.load(tmp_path)
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe\x00name")
    with pytest.raises(ScenarioError, match="cannot read"):
        scenario.load(tmp_path / "bin.toml")
    with pytest.raises(ScenarioError, match="unsupported mesh format '.txt'"):
        scenario.parse('[[objects]]\nshape = "mesh"\nmesh = "notes.txt"\n', "x.toml", base_dir=BAD)
    with pytest.raises(ScenarioError, match="objects: expected an array of tables"):
        scenario.parse("objects = 3\n", "x.toml")
    with pytest.raises(ScenarioError, match="seeds: must be <= "):
        scenario.parse(f'[[objects]]\n[objects.destructible]\nseeds = {tol.MAX_SEEDS + 1}\n', "x.toml")
    with pytest.raises(ScenarioError, match="duration: must be finite"):
        scenario.parse('duration = inf\n[[objects]]\n', "x.toml")


def test_cli_run_bad_options(capsys, tmp_path):
    good = str(ROOT / "scenarios" / "cube.toml")
    for args, expected in [(["--duration", "0", "--no-render"], "--duration must be > 0"),
                           (["--duration", "-1", "--no-render"], "--duration must be > 0"),
                           (["--shots", "a,b"], "--shots expects"),
                           (["--shots", "1", "--no-render"], "--shots needs rendering"),
                           (["--size", "big"], "--size must look like 1280x720")]:
        rc, _, err = _run_cli(["run", good, *args, "--out", str(tmp_path / "o")], capsys)
        assert rc == 2, (args, err)
        assert expected in _one_error_line(err)


# ---------------------------------------------------------------- failures stay contained in the loop
def _fragment_with_nan():
    good = fracture.fracture_mesh(shapes.cylinder(), 4, seed=0)
    f = good[0]
    v = np.asarray(f.mesh.vertices, float).copy()
    v[0] = np.nan
    f.mesh = trimesh.Trimesh(v, f.mesh.faces, process=False)
    return [f] + good[1:]


def _fragments_missing_volume():
    return fracture.fracture_mesh(shapes.cylinder(), 8, seed=0)[:1]  # one of 8 pieces: most of the mass lost


@pytest.mark.parametrize("result", ["raises", "empty", "none", "nan", "lost volume", "real bad seeds"])
def test_unusable_fracture_in_the_loop_leaves_the_object_intact(result, monkeypatch, caplog):
    from game.components import Destructible, RigidBody, Transform
    from game.events import BreakRequest
    from game.loop import Game
    from game.scene import make_world, release, spawn_body

    real = fracture.fracture_mesh
    fake = {
        "raises": lambda *a, **k: (_ for _ in ()).throw(FractureError("injected failure")),
        "empty": lambda *a, **k: [],
        "none": lambda *a, **k: None,
        "nan": lambda *a, **k: _fragment_with_nan(),
        "lost volume": lambda *a, **k: _fragments_missing_volume(),
        "real bad seeds": None,
    }[result]
    if fake is not None:
        monkeypatch.setattr(fracture, "fracture_mesh", fake)
    w = make_world()
    try:
        seeds = 0 if result == "real bad seeds" else 10  # the real library refuses 0 seeds
        e = spawn_body(w, shapes.cylinder(), (0.0, 1.0, 0.0), name="cyl", destructible=Destructible(seeds=seeds))
        ph = w.resources.physics
        bodies, ents = ph.body_count(), w.entity_count
        g = Game(w)
        g.run(5)
        w.events.post(BreakRequest(e))
        with caplog.at_level(logging.WARNING):
            g.run(30)
        assert w.alive(e) and w.has(e, RigidBody) and w.has(e, Destructible) and w.has(e, Transform)
        assert ph.body_count() == bodies and w.entity_count == ents
        assert not w.resources.breaks
        warns = [r for r in caplog.records if r.levelno >= logging.WARNING]
        assert len(warns) == 1, [r.getMessage() for r in warns]
        assert "cyl" in warns[0].getMessage() and "stays intact" in warns[0].getMessage()
        assert g.error_count == 0  # the failure was handled by the system, not by the loop's catch-all
        assert g.index == 35 and w.resources.clock.steps_total == 35 * 4
        assert np.isfinite(w.get(e, Transform).position).all()
        # the next break works normally
        monkeypatch.setattr(fracture, "fracture_mesh", real)
        w.get(e, Destructible).seeds = 10
        w.events.post(BreakRequest(e))
        g.run(20)                  # budgeted breaking: a few frames of planning and parking, then the swap
        assert not w.alive(e) and len(w.resources.breaks) == 1
    finally:
        release(w)
