"""`shatter bake` end to end: a real Dask LocalCluster (2 worker processes), a serial bake, an
existing cluster (`dask scheduler` + two `dask worker` processes), resuming, and bad options.

One folder of assets (bunny, duck, teddy, two random_urdfs, one broken mesh) at 10 seeds, volume
method, 2 variants: 12 jobs, about 0.1 s each; what costs time is starting the clusters.
"""
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pygltflib
import pytest

from conftest import require
from game.bake import MANIFEST, comparable_rows, read_record, variant_seed
from game.cli import main

pybullet_data = pytest.importorskip("pybullet_data")
DATA = Path(pybullet_data.getDataPath())
ROOT = Path(__file__).resolve().parents[1]
BAD = ROOT / "tests" / "data" / "bad" / "nan.obj"
OPTS = ["--method", "volume", "--seeds", "10", "--variants", "2", "--seed", "7"]
N_JOBS = 6 * 2


def _dask():
    try:
        import distributed  # noqa: F401
    except ImportError:
        require(False, "dask[distributed] is not installed (make setup installs the bake extra)")


@pytest.fixture(scope="module")
def library(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("library")
    for name in ("bunny.obj", "duck.obj", "teddy2_VHACD_CHs.obj"):
        shutil.copy(DATA / name, d / name)
    for k in ("000", "001"):  # the OBJ and its .mtl: only the OBJ's bytes travel
        shutil.copytree(DATA / "random_urdfs" / k, d / "random_urdfs" / k)
    shutil.copy(BAD, d / "nan.obj")
    return d


def _bake(argv, capsys=None):
    rc = main(["bake", *map(str, argv)])
    out = capsys.readouterr() if capsys else None
    return rc, out


def _manifest(out: Path) -> dict:
    return json.loads((out / MANIFEST).read_text())


def _glbs(out: Path) -> dict:
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*.glb"))}


@pytest.fixture(scope="module")
def serial(library, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("serial")
    rc, _ = _bake([library, "-o", out, "--workers", "0", *OPTS])
    assert rc == 1  # the broken mesh
    return out


@pytest.fixture(scope="module")
def local(library, tmp_path_factory) -> Path:
    _dask()
    out = tmp_path_factory.mktemp("local")
    rc, _ = _bake([library, "-o", out, "--workers", "2", *OPTS])
    assert rc == 1
    return out


def test_manifest_row_per_job_and_the_broken_mesh_fails_with_its_message(local, library, capsys, tmp_path):
    doc = _manifest(local)
    rows = doc["jobs"]
    assert doc["total"] == len(rows) == N_JOBS
    assert [r["status"] for r in rows].count("ok") == N_JOBS - 2
    failed = [r for r in rows if r["status"] == "failed"]
    assert {r["input"] for r in failed} == {str(library / "nan.obj")}
    # the same one line `shatter fracture` prints for it
    assert main(["fracture", str(library / "nan.obj"), "--seeds", "10", "-o", str(tmp_path / "x.glb")]) == 2
    fracture_err = capsys.readouterr().err.strip()
    assert fracture_err.startswith("error: ")
    assert all(r["error"] == fracture_err[len("error: "):] for r in failed)
    for r in rows:
        assert set(r) >= {"input", "sha256", "method", "seeds", "variant", "variant_seed", "fragments", "triangles",
                          "volume_error", "output", "ms", "status", "error"}
        if r["status"] == "ok":
            assert r["fragments"] >= 2 and r["triangles"] > 0 and r["volume_error"] < 1e-3 and r["ms"] > 0
            assert r["variant_seed"] == variant_seed(7, r["sha256"], r["variant"])
            assert (local / r["output"]).is_file() and r["error"] is None
    # the two variants of an asset are different fractures
    bunny = [r for r in rows if r["input"].endswith("bunny.obj")]
    assert len({r["variant_seed"] for r in bunny}) == 2
    assert (local / bunny[0]["output"]).read_bytes() != (local / bunny[1]["output"]).read_bytes()


def test_local_cluster_equals_serial_byte_for_byte(local, serial):
    a, b = _glbs(local), _glbs(serial)
    assert len(a) == N_JOBS - 2 and a.keys() == b.keys()
    assert all(a[k] == b[k] for k in a)
    assert comparable_rows(_manifest(local)) == comparable_rows(_manifest(serial))


def test_glb_is_shatter_fracture_s_plus_the_bake_record(serial, library, tmp_path):
    row = next(r for r in _manifest(serial)["jobs"] if r["input"].endswith("000.obj") and r["variant"] == 1)
    ref = tmp_path / "ref.glb"
    assert main(["fracture", str(library / "random_urdfs/000/000.obj"), "--method", "volume", "--seeds", "10",
                 "--seed", str(row["variant_seed"]), "-o", str(ref)]) == 0
    baked = pygltflib.GLTF2.load_binary(str(serial / row["output"]))
    assert baked.asset.extras["shatter_bake"]["sha256"] == row["sha256"]
    baked.asset.extras = {}
    assert b"".join(baked.save_to_bytes()) == ref.read_bytes()


def test_second_run_skips_everything(local, library, capsys):
    before = {p: p.stat().st_mtime_ns for p in local.rglob("*.glb")}
    rows0 = _manifest(local)["jobs"]
    rc, out = _bake([library, "-o", local, "--workers", "2", *OPTS], capsys)
    assert rc == 1  # the broken mesh is tried again (a failure may be transient) and fails again
    rows = _manifest(local)["jobs"]
    assert [r["status"] for r in rows] == ["failed" if r["status"] == "failed" else "skipped" for r in rows0]
    assert [r["ms"] for r in rows if r["status"] == "skipped"] == [r["ms"] for r in rows0 if r["status"] == "ok"]
    assert {p: p.stat().st_mtime_ns for p in local.rglob("*.glb")} == before    # nothing rewritten
    assert f"{N_JOBS - 2} skipped, 2 failed" in out.out
    assert "failed: " in out.out and "nan.obj" in out.out


def test_finished_bake_reruns_without_a_cluster(tmp_path, capsys):
    lib = tmp_path / "lib"
    lib.mkdir()
    shutil.copy(DATA / "bunny.obj", lib / "bunny.obj")
    out = tmp_path / "o"
    assert _bake([lib, "-o", out, "--workers", "0", *OPTS])[0] == 0
    t = time.perf_counter()
    rc, res = _bake([lib, "-o", out, "--workers", "2", *OPTS], capsys)  # would start a cluster if it had work
    assert rc == 0 and "nothing left to bake" in res.out and "2 skipped, 0 failed" in res.out
    assert time.perf_counter() - t < 2.0


def test_changed_input_or_parameters_are_baked_again(serial, library, tmp_path):
    out = tmp_path / "o"
    shutil.copytree(serial, out)
    lib = tmp_path / "lib"
    shutil.copytree(library, lib)
    (lib / "duck.obj").write_bytes((lib / "duck.obj").read_bytes() + b"\n# edited\n")
    cut = next(out.glob("bunny/*-v1.glb"))
    cut.write_bytes(cut.read_bytes()[:-100])                                  # a GLB cut short
    assert _bake([lib, "-o", out, "--workers", "0", *OPTS])[0] == 1
    status = {(r["input"].split("/")[-1], r["variant"]): r["status"] for r in _manifest(out)["jobs"]}
    assert status[("duck.obj", 0)] == status[("duck.obj", 1)] == "ok"        # new content: new hash
    assert status[("bunny.obj", 0)] == "skipped"
    assert status[("bunny.obj", 1)] == "ok" and cut.read_bytes() == (serial / cut.relative_to(out)).read_bytes()
    # another --seed gives other variant seeds: nothing is skipped
    assert _bake([lib, "-o", out, "--workers", "0", *OPTS, "--seed", "8"])[0] == 1
    assert not any(r["status"] == "skipped" for r in _manifest(out)["jobs"])


def test_killed_bake_resumes_to_the_same_manifest(library, serial, tmp_path):
    """The client is killed (SIGKILL, nothing can clean up) after a few jobs; rerun, it ends as an uninterrupted bake."""
    _dask()
    out = tmp_path / "o"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "game", "bake", str(library), "-o", str(out), "--workers", "0", *OPTS],
                            cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    done = 0
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            done = len(_manifest(out)["jobs"])
        except (OSError, ValueError):  # not written yet (never half-written: os.replace)
            done = 0
        if done >= 3:
            proc.send_signal(signal.SIGKILL)
            break
        time.sleep(0.02)
    proc.wait(timeout=30)
    first = _manifest(out)["jobs"]
    assert proc.returncode == -signal.SIGKILL and 3 <= len(first) < N_JOBS, (proc.returncode, len(first))
    # the rerun, on the local cluster this time
    assert _bake([library, "-o", out, "--workers", "2", *OPTS])[0] == 1
    rows = _manifest(out)["jobs"]
    assert comparable_rows({"jobs": rows}) == comparable_rows(_manifest(serial))
    skipped = {r["output"] for r in rows if r["status"] == "skipped"}
    assert {r["output"] for r in first if r["status"] == "ok"} <= skipped
    assert _glbs(out) == _glbs(serial)
    assert not list(out.rglob("*.part"))  # no temporary file left behind


def test_killed_worker_fails_its_job_only(library, serial, tmp_path, monkeypatch, capsys):
    """A job that kills its worker process fails alone; the cluster's other jobs finish (a restarted worker too)."""
    _dask()
    import dask

    from game.bake import CRASH_HOOK

    monkeypatch.setenv(CRASH_HOOK, "duck.obj")  # the workers inherit it: duck's job kills its worker
    lib = tmp_path / "lib"
    lib.mkdir()
    for name in ("bunny.obj", "duck.obj", "teddy2_VHACD_CHs.obj"):
        shutil.copy(library / name, lib / name)
    out = tmp_path / "o"
    opts = [o if o != "2" else "1" for o in OPTS]  # one variant: one kill, one worker restart
    assert opts[opts.index("--variants") + 1] == "1"
    # Dask re-runs a task whose worker died; once is enough to show it (the scheduler runs in this process)
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        rc, res = _bake([lib, "-o", out, "--workers", "2", *opts], capsys)
    assert rc == 1
    rows = _manifest(out)["jobs"]
    assert [r["input"].split("/")[-1] for r in rows] == ["bunny.obj", "duck.obj", "teddy2_VHACD_CHs.obj"]
    assert rows[1]["status"] == "failed" and "died" in rows[1]["error"]
    assert [r["status"] for r in rows[::2]] == ["ok", "ok"]
    assert all((out / r["output"]).read_bytes() == (serial / r["output"]).read_bytes() for r in rows[::2])
    assert "duck.obj" in res.out


@pytest.fixture
def cluster(tmp_path):
    """`dask scheduler` and two `dask worker` processes on 127.0.0.1 (a free port the scheduler picks)."""
    _dask()
    dask_cli = Path(sys.executable).parent / "dask"
    require(dask_cli.exists(), f"{dask_cli} not found (dask[distributed] installs it)")
    info = tmp_path / "scheduler.json"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    procs = [subprocess.Popen([str(dask_cli), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(info)], env=env, cwd=tmp_path,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while not info.exists() or not info.read_text().strip():
            assert time.monotonic() < deadline and procs[0].poll() is None, "dask scheduler did not start"
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for name in ("w1", "w2"):
            procs.append(subprocess.Popen([str(dask_cli), "worker", address, "--nthreads", "1", "--name", name,
                                           "--no-nanny", "--no-dashboard", "--host", "127.0.0.1"], env=env, cwd=tmp_path,
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        import distributed

        with distributed.Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        # the workers have no nanny (so no child process to orphan): killed at once, no graceful drain to wait for
        for p in procs[1:]:
            p.kill()
        procs[0].terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def test_existing_cluster_gives_the_same_output(cluster, library, serial, tmp_path, capsys, monkeypatch):
    import game.bake

    # every mesh but the 106-byte broken one goes through Client.scatter, the path of large files
    monkeypatch.setattr(game.bake, "SCATTER_BYTES", 1000)
    out = tmp_path / "o"
    rc, res = _bake([library, "-o", out, "--scheduler", cluster, *OPTS], capsys)
    assert rc == 1, res.err
    assert cluster in res.out
    assert _glbs(out) == _glbs(serial)
    assert comparable_rows(_manifest(out)) == comparable_rows(_manifest(serial))


def test_records_and_variant_seeds(serial):
    for r in _manifest(serial)["jobs"]:
        if r["status"] != "ok":
            continue
        rec = read_record(str(serial / r["output"]))
        assert {k: rec[k] for k in ("sha256", "method", "seeds", "variant", "variant_seed")} == \
               {k: r[k] for k in ("sha256", "method", "seeds", "variant", "variant_seed")}
    # derived from --seed, the content hash and the variant index only
    h = "ab" * 32
    assert variant_seed(0, h, 0) == variant_seed(0, h, 0)
    assert len({variant_seed(s, h, k) for s in (0, 1) for k in range(4)}) == 8
    assert 0 <= variant_seed(2**40, h, 3) < 2**31


@pytest.mark.parametrize("case", ["seeds_text", "seeds_zero", "seeds_huge", "variants", "workers", "negative_seed",
                                  "scheduler_form", "scheduler_and_workers", "missing", "glob", "empty_dir",
                                  "out_is_file", "method", "no_out", "collision", "manifest"])
def test_bad_options_exit_2_one_line(case, library, tmp_path, capsys):
    out = tmp_path / "o"
    (tmp_path / "empty").mkdir()
    (tmp_path / "file").write_text("x")
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    shutil.copy(BAD.parent / "cube.obj", tmp_path / "a" / "cube.obj")
    shutil.copy(BAD.parent / "cube.obj", tmp_path / "b" / "cube.obj")
    if case == "manifest":
        out.mkdir()
        (out / MANIFEST).write_text("{not json")
    lib = str(library)
    argv = {
        "seeds_text": [lib, "-o", out, "--seeds", "10,many"],
        "seeds_zero": [lib, "-o", out, "--seeds", "0"],
        "seeds_huge": [lib, "-o", out, "--seeds", "100000000"],
        "variants": [lib, "-o", out, "--variants", "0"],
        "workers": [lib, "-o", out, "--workers", "-1"],
        "negative_seed": [lib, "-o", out, "--seed", "-3"],
        "scheduler_form": [lib, "-o", out, "--scheduler", "my cluster"],
        "scheduler_and_workers": [lib, "-o", out, "--scheduler", "tcp://127.0.0.1:8786", "--workers", "2"],
        "missing": [tmp_path / "nope.obj", "-o", out],
        "glob": [str(tmp_path / "*.stl"), "-o", out],
        "empty_dir": [tmp_path / "empty", "-o", out],
        "out_is_file": [lib, "-o", tmp_path / "file"],
        "method": [lib, "-o", out, "--method", "magic"],
        "no_out": [lib],
        "collision": [tmp_path / "a" / "cube.obj", tmp_path / "b" / "cube.obj", "-o", out, "--workers", "0"],
        "manifest": [lib, "-o", out, "--workers", "0"],
    }[case]
    try:
        rc = main(["bake", *map(str, argv)])
    except SystemExit as exc:  # argparse errors exit directly
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and "Traceback" not in err[0], err
    assert not list(out.rglob("*.glb")) if out.exists() else True


def test_without_dask_one_line_names_the_extra(library, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # makes `import distributed` raise ImportError
    assert main(["bake", str(library), "-o", str(tmp_path / "o"), "--workers", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install shatter[bake]" in err[0]


def test_importable_without_dask():
    """Only the bake code path imports dask: the CLI, the library and the bake module load without it."""
    code = ("import sys; sys.modules['dask'] = sys.modules['distributed'] = None\n"
            "import game.cli, game.bake, game.commands.bake, game.baked\n"
            "game.cli.build_parser()\n")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120,
                       env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert r.returncode == 0, r.stderr


# ---------------------------------------------------------------- open meshes (issue 18)


def _bake_one(mesh_path: Path, method: str, out: Path) -> tuple[dict, list]:
    """Bake one file serially at 10 seeds; its manifest row and its fragments read back."""
    from game.baked import load_baked

    rc, _ = _bake([mesh_path, "-o", out, "--workers", "0", "--method", method, "--seeds", "10", "--seed", "3"])
    assert rc == 0
    (row,) = _manifest(out)["jobs"]
    assert row["status"] == "ok" and row["volume_error"] < 1e-3, row
    return row, load_baked(out / row["output"])


@pytest.mark.parametrize("method", ["volume", "surface"])
def test_an_open_cube_bakes_with_its_hole_patch_as_interior(method, tmp_path):
    """trimesh's hole fill is interior in the baked fragments, as on the game's object; the 5 m^2 of
    the file's own faces stay exterior, and the GLB is a baked plan of the game's object."""
    import numpy as np
    import trimesh

    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    top = box.face_normals[:, 1] > 0.9
    path = tmp_path / "open_cube.obj"
    trimesh.Trimesh(box.vertices, box.faces[~top], process=False).export(path)
    row, pieces = _bake_one(path, method, tmp_path / "out")
    assert any("fill_holes" in w for w in row["warnings"]), row["warnings"]
    on_top = ext_area = 0.0
    for p in pieces:
        m = p.mesh
        up = (np.abs(m.triangles_center[:, 1] - 0.5) < 1e-6) & (m.face_normals[:, 1] > 0.99)
        assert p.interior[up].all(), "a face of the hole patch is exterior"
        on_top += m.area_faces[up].sum()
        ext_area += m.area_faces[~p.interior].sum()
    assert on_top == pytest.approx(1.0, rel=1e-5)
    assert ext_area == pytest.approx(5.0, rel=1e-5)
    # the game's object of that file takes these fragments (same solid, same volume and box)
    from game.components import Destructible
    from game.populate import baked_plan_from_file, object_shape
    from game.scenario import ObjectSpec
    from game.world import World

    spec = ObjectSpec(shape="mesh", mesh=str(path))
    mesh, interior = object_shape(spec)
    assert interior is not None and interior.sum() == 2
    world = World()
    plan = baked_plan_from_file(world, tmp_path / "out" / row["output"], mesh, (1.0, 1.0, 1.0),
                                Destructible(seeds=10, method=method))
    assert len(plan) == len(pieces)


@pytest.mark.parametrize("method", ["volume", "surface"])
def test_the_teapot_bakes_with_its_caps_interior_and_its_surface_exterior(method, tmp_path):
    """The shared teapot (open): baked fragments are the game's solid's, closed, tiling it, with its
    caps interior and >= 99 % of the file's surface on the solid's boundary exterior."""
    from test_solid_repair import SHARED, _load, check_invariants

    mesh = _load("teapot.stl")
    row, pieces = _bake_one(SHARED / "teapot.stl", method, tmp_path / "out")
    assert any("generalized winding number" in w for w in row["warnings"]), row["warnings"]
    if method == "surface":  # the thesis fans do not tile the teapot's solid: one warning, the volume method
        assert sum("falling back to the volume method" in w for w in row["warnings"]) == 1, row["warnings"]
    got = check_invariants(mesh, pieces)
    assert got["closed"] == got["fragments"] == len(pieces)


@pytest.mark.parametrize("method", ["volume", "surface"])
def test_a_mesh_with_no_volume_fails_its_job_with_shatter_fracture_s_line(method, tmp_path, capsys):
    """A plane encloses no volume: the job fails with the one line ``shatter fracture`` prints, not an error
    of the solid the bake would build."""
    import trimesh

    path = tmp_path / "plane.obj"
    trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [1, 0, 1], [0, 0, 1]], [[0, 1, 2], [0, 2, 3]], process=False).export(path)
    rc, _ = _bake([path, "-o", tmp_path / "out", "--workers", "0", "--method", method, "--seeds", "10"], capsys)
    assert rc == 1
    (row,) = _manifest(tmp_path / "out")["jobs"]
    assert row["status"] == "failed"
    assert main(["fracture", str(path), "--method", method, "--seeds", "10", "-o", str(tmp_path / "x.glb")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and row["error"] == err[len("error: "):]
