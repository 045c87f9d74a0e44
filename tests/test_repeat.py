"""Runs repeat: the same mesh, seeds and seed give identical fragments across processes;
the same scenario file gives the same breaks, fragment counts and final body positions."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from game import scenario
from game.runner import run_scenario

ROOT = Path(__file__).resolve().parents[1]

#: Prints one sha256 per (mesh, method) over every fragment array, in fragment order.
HASH_SCRIPT = r"""
import hashlib, json, sys, warnings
import numpy as np, trimesh
import fracture
warnings.simplefilter("ignore")
meshes = {"cylinder": fracture.cylinder(), "torus": trimesh.creation.torus(1.0, 0.35, 24, 12)}
try:
    import pybullet_data, os
    meshes["bunny"] = trimesh.load(os.path.join(pybullet_data.getDataPath(), "bunny.obj"), force="mesh", process=False)
except ImportError:
    pass
out = {}
for name, mesh in meshes.items():
    for method in ("surface", "volume"):
        h = hashlib.sha256()
        try:
            pieces = fracture.fracture_mesh(mesh, 20, method, seed=7)
        except Exception as exc:  # reported, compared like a hash
            out[f"{name}/{method}"] = f"error {type(exc).__name__}: {exc}"
            continue
        for p in pieces:
            for a in (p.mesh.vertices, p.mesh.faces, p.interior, p.center_mass, p.hull_vertices):
                a = np.ascontiguousarray(a)
                h.update(str(a.dtype).encode() + str(a.shape).encode() + a.tobytes())
            h.update(np.float64(p.volume).tobytes())
        out[f"{name}/{method}"] = f"{len(pieces)} {h.hexdigest()}"
print(json.dumps(out, sort_keys=True))
"""


def _hashes(hash_seed: str) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONHASHSEED=hash_seed)
    r = subprocess.run([sys.executable, "-c", HASH_SCRIPT], capture_output=True, text=True, env=env, cwd=ROOT,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_fragments_identical_across_processes():
    """Two fresh interpreters (different hash seeds): byte-identical fragment arrays, both methods."""
    a = _hashes("1")
    b = _hashes("2")
    assert a == b
    errors = {k: v for k, v in a.items() if v.startswith("error")}
    assert not [k for k in errors if k.endswith("/surface")], errors
    # name a failing volume case rather than hide it
    assert not errors, f"volume method failed (same way in both processes): {errors}"
    assert all(int(v.split()[0]) > 1 for v in a.values())


def _strip(metrics: dict) -> dict:
    timing = {"fracture_ms", "spawn_ms", "upload_ms", "worker_ms"}
    return {
        "events": [{k: v for k, v in e.items() if k not in timing} for e in metrics["events"]],
        "bodies": [(b["entity"], b["name"], b["kind"]) for b in metrics["bodies_final"]],
        "summary": {k: metrics["summary"][k] for k in ("frames", "breaks", "fragments", "bodies_final")},
    }


def _assert_same_run(m1: dict, m2: dict):
    assert _strip(m1) == _strip(m2)
    p1 = np.array([b["position"] + b["orientation"] for b in m1["bodies_final"]])
    p2 = np.array([b["position"] + b["orientation"] for b in m2["bodies_final"]])
    assert p1.shape == p2.shape
    np.testing.assert_allclose(p1, p2, rtol=0, atol=1e-9)


def test_shipped_scenario_repeats(tmp_path):
    sc_path = ROOT / "scenarios" / "cylinder.toml"
    m1 = run_scenario(scenario.load(sc_path), tmp_path / "a", render=False)
    m2 = run_scenario(scenario.load(sc_path), tmp_path / "b", render=False)
    assert m1["summary"]["breaks"] >= 1 and m1["summary"]["fragments"] > 1
    _assert_same_run(m1, m2)
    # what was written is what was returned
    on_disk = json.loads((tmp_path / "a" / "metrics.json").read_text())
    _assert_same_run(on_disk, m1)


VOLUME_SCENARIO = """
name = "volume-repeat"
duration = 1.5
seed = 5
[[objects]]
name = "block"
shape = "cube"
position = [0.0, 0.5, 0.0]
[objects.destructible]
seeds = 12
method = "volume"
rebreak = true
max_depth = 2
min_volume = 0.01
threshold = 5.0
[[projectiles]]
time = 0.2
position = [0.0, 0.6, 3.0]
velocity = [0.0, 0.0, -25.0]
[[breaks]]
time = 0.1
object = "block"
"""


def test_volume_scenario_with_rebreaks_repeats(tmp_path):
    f = tmp_path / "v.toml"
    f.write_text(VOLUME_SCENARIO)
    m1 = run_scenario(scenario.load(f), None, render=False)
    m2 = run_scenario(scenario.load(f), None, render=False)
    assert m1["summary"]["breaks"] >= 1
    _assert_same_run(m1, m2)


def test_different_seed_changes_the_result(tmp_path):
    """Control: the comparison above can fail."""
    text = (ROOT / "scenarios" / "cube.toml").read_text().replace("seeds = 50", "seeds = 5")  # < 12 triangles
    a = run_scenario(scenario.parse(text, "a.toml"), None, render=False, duration=1.5)
    b = run_scenario(scenario.parse(text.replace("seed = 2", "seed = 3"), "b.toml"), None, render=False, duration=1.5)
    assert a["summary"]["breaks"] == b["summary"]["breaks"] == 1
    pa = np.array([x["position"] for x in a["bodies_final"]])
    pb = np.array([x["position"] for x in b["bodies_final"]])
    assert pa.shape != pb.shape or not np.allclose(pa, pb, atol=1e-9)
