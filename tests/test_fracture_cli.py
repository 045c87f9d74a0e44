"""`shatter fracture` end to end (in process via game.cli.main, and one subprocess run)."""
import os
import subprocess
import sys

import pygltflib
import pytest
import trimesh

from game.cli import main

pybullet_data = pytest.importorskip("pybullet_data")
DATA = pybullet_data.getDataPath()
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("meshes")
    out = {}
    trimesh.creation.icosphere(subdivisions=2).export(d / "ico.stl")
    out["stl"] = d / "ico.stl"
    trimesh.creation.box().export(d / "box.ply")
    out["ply"] = d / "box.ply"
    (d / "empty.obj").write_text("# nothing\n")
    out["empty"] = d / "empty.obj"
    (d / "garbage.stl").write_bytes(b"\x00\x01garbage" * 3)
    out["garbage"] = d / "garbage.stl"
    (d / "nan.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv nan 0 1\nf 1 2 3\nf 1 3 4\nf 1 4 2\nf 2 4 3\n")
    out["nan"] = d / "nan.obj"
    (d / "flat.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 1 3 2\n")
    out["flat"] = d / "flat.obj"
    (d / "mesh.xyz").write_text("1 2 3\n")
    out["xyz"] = d / "mesh.xyz"
    out["dir"] = d
    return out


def _count_fragments(path):
    """(primitives, nodes) of a written GLB: one node per fragment, one or two primitives each."""
    doc = pygltflib.GLTF2.load(str(path))
    return sum(len(m.primitives) for m in doc.meshes), len(doc.nodes)


@pytest.mark.parametrize("src", ["bunny", "stl", "ply", "duck"])
def test_valid_run_writes_glb(files, src, capsys, tmp_path):
    path = {"bunny": os.path.join(DATA, "bunny.obj"), "duck": os.path.join(DATA, "duck.obj")}.get(src) or str(files[src])
    out = tmp_path / "out.glb"
    rc = main(["fracture", path, "--seeds", "12", "--seed", "3", "-o", str(out)])
    assert rc == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    n = int(line.split(": ", 1)[1].split(" fragments")[0])
    assert "triangles" in line and "vertices" in line and "ms" in line
    scene = trimesh.load(out)
    assert isinstance(scene, trimesh.Scene)            # other tools read it too
    n_prim, n_frag = _count_fragments(out)
    assert n_frag == n
    assert n <= n_prim <= 2 * n
    mats = {g.visual.material.name for g in scene.geometry.values()}
    assert {"outside", "inside"} <= mats or n == 1


def test_glb_input(tmp_path, capsys):
    src = tmp_path / "in.glb"
    trimesh.Scene([trimesh.creation.icosphere(subdivisions=2), trimesh.creation.box().apply_translation([3, 0, 0])]).export(src)
    out = tmp_path / "b.glb"
    assert main(["fracture", str(src), "--seeds", "6", "-o", str(out)]) == 0  # scene input is concatenated
    assert _count_fragments(out)[1] >= 2


@pytest.mark.parametrize(
    "case",
    ["missing", "empty", "garbage", "nan", "flat", "xyz", "seeds0", "seeds_huge", "badout", "nodir", "badmethod"],
)
def test_bad_input_exit_2(files, case, capsys, tmp_path):
    good = str(files["stl"])
    out = str(tmp_path / "o.glb")
    argv = {
        "missing": ["fracture", str(files["dir"] / "nope.obj"), "--seeds", "5", "-o", out],
        "empty": ["fracture", str(files["empty"]), "--seeds", "5", "-o", out],
        "garbage": ["fracture", str(files["garbage"]), "--seeds", "5", "-o", out],
        "nan": ["fracture", str(files["nan"]), "--seeds", "5", "-o", out],
        "flat": ["fracture", str(files["flat"]), "--seeds", "5", "-o", out],
        "xyz": ["fracture", str(files["xyz"]), "--seeds", "5", "-o", out],
        "seeds0": ["fracture", good, "--seeds", "0", "-o", out],
        "seeds_huge": ["fracture", good, "--seeds", "100000000", "-o", out],
        "badout": ["fracture", good, "--seeds", "5", "-o", str(tmp_path / "o.obj")],
        "nodir": ["fracture", good, "--seeds", "5", "-o", str(tmp_path / "no" / "o.glb")],
        "badmethod": ["fracture", good, "--method", "magic", "-o", out],
    }[case]
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse errors exit directly
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:"), err
    assert "Traceback" not in err[0]


def test_subprocess(tmp_path):
    out = tmp_path / "c.glb"
    env = dict(os.environ, PYTHONPATH=ROOT)
    r = subprocess.run([sys.executable, "-m", "game", "fracture", os.path.join(DATA, "bunny.obj"), "--seeds", "8", "-o", str(out)],
                       capture_output=True, text=True, env=env, cwd=ROOT, timeout=120)
    assert r.returncode == 0, r.stderr
    assert out.exists() and "fragments" in r.stdout
    r = subprocess.run([sys.executable, "-m", "game", "fracture", "/no/such.obj", "--seeds", "8", "-o", str(out)],
                       capture_output=True, text=True, env=env, cwd=ROOT, timeout=120)
    assert r.returncode == 2 and r.stderr.startswith("error:") and len(r.stderr.strip().splitlines()) == 1
