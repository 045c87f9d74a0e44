"""Scenario runs: every shipped scenario runs headless and writes its metrics; `shatter run` end to end."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from game import scenario
from game.runner import run_scenario

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted((ROOT / "scenarios").glob("*.toml"))


@pytest.mark.gl
@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_every_shipped_scenario_runs_headless(path, tmp_path):
    sc = scenario.load(path)
    duration = min(sc.duration, 1.5)       # long enough for the first impacts
    m = run_scenario(sc, tmp_path, shots=[duration], size=(320, 180), duration=duration)
    data = json.loads((tmp_path / "metrics.json").read_text())
    assert set(["frames", "events", "bodies_final"]) <= set(data)
    assert len(data["frames"]) == int(np.ceil(duration * 60 - 1e-9))
    assert all(ms > 0 for ms in data["frames"])
    for e in data["events"]:
        assert set(["time", "object", "fragments", "fracture_ms", "spawn_ms", "upload_ms"]) <= set(e)
        assert e["fragments"] > 1 and 0 < e["time"] <= duration
    assert data["bodies_final"] and all(len(b["position"]) == 3 for b in data["bodies_final"])
    assert (tmp_path / f"shot_{duration:.2f}s.png").is_file()
    assert m["summary"]["system_errors"] == 0


@pytest.mark.gl
def test_cylinder_scenario_breaks_on_the_projectile_not_before(tmp_path):
    sc = scenario.load(ROOT / "scenarios" / "cylinder.toml")
    m = run_scenario(sc, tmp_path, render=False, duration=2.0)
    assert len(m["events"]) == 1
    e = m["events"][0]
    assert e["object"] == "cylinder" and e["time"] > sc.projectiles[0].time
    assert e["fragments"] > 10


def test_cli_run_prints_a_summary_and_writes_metrics(tmp_path):
    out = subprocess.run([sys.executable, "-m", "game", "run", str(ROOT / "scenarios" / "cube.toml"),
                          "--out", str(tmp_path), "--duration", "1.5", "--size", "320x180", "--shots", "0.5,1.5"],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    assert lines[0].startswith("cube-impact: 90 frames, 1 breaks"), out.stdout
    assert (tmp_path / "metrics.json").is_file()
    assert (tmp_path / "shot_0.50s.png").is_file() and (tmp_path / "shot_1.50s.png").is_file()


@pytest.mark.parametrize("args, expected", [
    (["--shots", "a,b"], "--shots expects"),
    (["--duration", "0"], "--duration must be > 0"),
    (["--no-render", "--shots", "1"], "--shots needs rendering"),
    (["--size", "12x"], "--size must look like"),
])
def test_cli_run_bad_options(args, expected):
    out = subprocess.run([sys.executable, "-m", "game", "run", str(ROOT / "scenarios" / "cube.toml"), *args],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and expected in lines[0], out.stderr
