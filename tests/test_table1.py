"""The Table 1 benchmark: the scene's geometry, the report's tables, and one small row per mode end to end."""
import json

import numpy as np
import pytest

import fracture
from game.bench import report, table1
from game.errors import UsageError


def test_surface_z_meets_the_side_the_projectile_hits():
    cube = fracture.cube()                         # 1 m, centred on the origin
    assert table1.surface_z(cube.vertices, cube.faces, 0.0, 0.1) == pytest.approx(0.5)
    assert table1.surface_z(cube.vertices, cube.faces, 0.3, -0.4) == pytest.approx(0.5)
    with pytest.raises(ValueError, match="misses"):
        table1.surface_z(cube.vertices, cube.faces, 0.0, 0.7)


@pytest.mark.parametrize("shape, position, hit_y",
                         [("cube", (0.0, 0.5, 0.0), 0.6), ("cylinder", (0.0, 1.0, 0.0), 1.2)])
def test_placement_keeps_the_convex_scenes(shape, position, hit_y):
    pos, surface, y = table1.placement(fracture.shape_by_name(shape), table1.SHAPES[shape])
    assert pos == pytest.approx(position, abs=1e-6) and y == pytest.approx(hit_y)
    assert surface == pytest.approx(0.5, abs=0.01)        # the 80-triangle cylinder's facet is a little inside


def test_the_bunny_stands_on_the_ground_a_metre_tall_flank_first():
    mesh = table1.shape_mesh("bunny")
    assert mesh.extents[1] == pytest.approx(table1.BUNNY_HEIGHT)
    assert mesh.extents[0] > mesh.extents[2]                  # nose to tail along X: the flank faces +Z
    pos, surface, hit_y = table1.placement(mesh, table1.SHAPES["bunny"])
    world = np.asarray(mesh.vertices) - np.asarray(mesh.center_mass) + pos
    assert world[:, 1].min() == pytest.approx(0.0, abs=1e-9) and hit_y == pytest.approx(0.5)
    assert 0.0 < surface <= world[:, 2].max() + 1e-9
    assert abs(world[:, 0].min() + world[:, 0].max()) < 1e-9  # centred over the origin


def _row(mode, seeds=10, **kw):
    row = {"shape": "cube", "method": "surface", "seeds": seeds, "mode": mode, "fragments": 8,
           "hitch_ratio": 1.1, "fps_ratio_after": 0.9, "settled_ratio": 1.0, "physics_ms_settled": 0.5,
           "break_latency_ms": 12.5, "main_thread_break_ms": 6.0}
    row.update(kw)
    return row


def test_the_modes_side_by_side_and_the_summary():
    rows = [_row("budgeted"), _row("immediate", hitch_ratio=3.25, fragments=9), _row("budgeted", seeds=50)]
    lines = report.modes_table(rows)
    assert lines[0].startswith("| shape | method | seeds | support | fragments (budgeted) | fragments (immediate) "
                               "| hitch (budgeted)")
    assert lines[2] == ("| cube | surface | 10 | none | 8 | 9 | 1.10 | 3.25 | 0.90 | 0.90 | 1.00 | 1.00 | 12.5 | 12.5 "
                        "| 6.0 | 6.0 |")
    assert lines[3].startswith("| cube | surface | 50 | none | 8 | - | 1.10 | - |")
    graph = [_row("budgeted", support="graph", fragments=3), _row("budgeted")]
    lines = report.modes_table(graph)                     # the supports of one case are rows of their own
    assert lines[2].startswith("| cube | surface | 10 | graph | 3 |") and lines[3].startswith("| cube | surface | 10 | none | 8 |")
    summary = report.summary_lines(rows)
    assert summary[0].startswith("- **budgeted**: hitch <= 1.5: 2/2 (stretch <= 1.2: 2/2), settled <= 1.2: 2/2")
    assert summary[0].endswith("all 5 targets: 2/2 rows")
    assert "hitch <= 1.5: 0/1" in summary[1] and summary[1].endswith("all 5 targets: 0/1 rows")


def test_the_support_table_sets_each_graph_row_against_the_same_break_without_it():
    rows = [_row("budgeted", support="graph", fragments=100, bodies_created=12, hitch_ratio=2.0, frame_ms_hitch=10.0),
            _row("budgeted", support="none", fragments=100, bodies_created=100, hitch_ratio=5.0, frame_ms_hitch=25.0),
            _row("budgeted", support="graph", seeds=50, fragments=50, bodies_created=5, hitch_ratio=3.0)]
    lines = report.support_table(rows)
    cols = [c.strip() for c in lines[0].strip("|").split("|")]
    assert cols[cols.index("bodies / fragments"):cols.index("hitch vs none") + 2] == [
        "bodies / fragments", "islands", "bonds broken", "hitch", "hitch vs none", "slowest frame vs none"]
    cells = lambda line: [c.strip() for c in line.strip("|").split("|")]
    graph, none, alone = (dict(zip(cols, cells(line))) for line in lines[2:])
    assert (graph["bodies / fragments"], graph["hitch vs none"], graph["slowest frame vs none"]) == ("0.12", "0.40", "0.40")
    assert none["hitch vs none"] == "-" and alone["hitch vs none"] == "-"   # no graph / no counterpart in the run


def test_rows_are_set_against_the_control_of_their_shape():
    controls = {"cube": {"shape": "cube", "hitch_ratio": 2.0, "fps_ratio_after": 0.8, "settled_ratio": 1.0}}
    row = _row("budgeted", hitch_ratio=3.0, fps_ratio_after=0.4, settled_ratio=1.5)
    assert table1.against_control(row, controls) == {"hitch_vs_control": 1.5, "fps_after_vs_control": 0.5,
                                                     "settled_vs_control": 1.5}
    assert table1.against_control(_row("budgeted", shape="wall"), controls) == dict.fromkeys(
        ("hitch_vs_control", "fps_after_vs_control", "settled_vs_control"))      # no control for the wall
    row.update(table1.against_control(row, controls), awake_bodies_settled=0, latency_from="impact_time",
               release_all_ms=12.5, work_lead_ms=0.0)
    cells = [c.strip() for c in report.break_table([row])[2].strip("|").split("|")]
    assert cells[-1] == "1.50 / 0.50 / 1.50"
    summary = report.summary_lines([row])
    assert summary[1] == ("- **budgeted, over the no-break shot** (not the targets' reading): hitch <= 1.5x the "
                          "shot's: 1/1, FPS after >= 0.8x the shot's: 0/1, settled <= 1.2x the shot's: 0/1")
    ctl = {**{k: 1.0 for k in table1.CONTROL_KEYS[1:]}, "shape": "cube", "hitch_ratio": 2.0, "hitch_at_ms": 16.7}
    lines = report.control_table([ctl])
    assert lines[0].startswith("| shape | ms before | ms after | slowest frame | at ms | hitch |")
    assert lines[2].startswith("| cube | 1.00 | 1.00 | 1.00 | 16.7 | 2.00 | 1.00 | 1.00 |")


@pytest.mark.gl
def test_one_row_per_mode_writes_every_output(tmp_path):
    assert table1.main(["cube"], [10], ["surface"], size=(160, 90), out=tmp_path) == 0
    rows = json.loads((tmp_path / "results.json").read_text())
    assert [(r["mode"], r["support"], r["source"]) for r in rows] == [
        ("budgeted", "none", "runtime"), ("budgeted", "graph", "runtime"), ("immediate", "none", "runtime"),
        ("immediate", "graph", "runtime"), ("budgeted", "graph", "baked")]
    assert rows[-1]["fracture_ms"] < 1.0                                 # baked: no fracture at the break
    for row in rows:
        assert tuple(row) == table1.KEYS                  # exactly these keys, in this order
        assert (row["shape"], row["method"], row["seeds"]) == ("cube", "surface", 10)
        assert row["fragments"] > 1 and row["batches"] > 0 and row["shadow_casters"] > row["bodies_created"] - 1
        if row["source"] == "baked":
            assert row["fragments"] > 1 and (tmp_path / "cube_surface_10_graph_baked.glb").is_file()
        if row["support"] == "none":
            assert row["bodies_created"] == row["fragments"] and row["islands"] == 0
        else:                                             # bonded fragments stay together: fewer bodies
            assert 1 <= row["bodies_created"] <= row["fragments"]
        assert row["frame_ms_before"] > 0 and row["impact_frame_ms"] > 0 and row["fps_before"] > 0
        assert (row["fracture_ms"] > 0 or row["source"] == "baked") and row["spawn_ms"] > 0 and row["upload_ms"] > 0
        assert 0 <= row["release_max_speed"] < 0.05 and row["below_ground"] == 0
        # the momentum rows: the share may pass 1 where ejecta centred beyond the near radius fly back
        assert 0 < row["energy_ratio"] <= 1.0 and row["near_momentum_share"] > 0
        assert row["max_fragment_speed"] > 0 and row["projectile_speed_after"] is not None
        for key in ("hitch_ratio", "fps_ratio_after", "settled_ratio", "physics_ms_settled",
                    "main_thread_break_ms", "frame_ms_after"):
            assert row[key] > 0, key
        assert row["hitch_ratio"] == pytest.approx(row["frame_ms_hitch"] / row["frame_ms_before"])
        assert 0 <= row["break_latency_ms"] <= row["release_all_ms"]
    # the control: the same shot at the cube, which does not break; every row's ratios over its ratios
    controls = json.loads((tmp_path / "controls.json").read_text())
    assert [tuple(c) for c in controls] == [table1.CONTROL_KEYS] and controls[0]["shape"] == "cube"
    c = controls[0]
    assert c["frame_ms_before"] > 0 and c["hitch_ratio"] >= 1.0 and c["settled_ratio"] > 0
    assert c["hitch_ratio"] == pytest.approx(c["frame_ms_hitch"] / c["frame_ms_before"])
    for row in rows:
        assert row["hitch_vs_control"] == pytest.approx(row["hitch_ratio"] / c["hitch_ratio"])
        assert row["settled_vs_control"] == pytest.approx(row["settled_ratio"] / c["settled_ratio"])
        assert row["fps_after_vs_control"] == pytest.approx(row["fps_ratio_after"] / c["fps_ratio_after"])
    report_md = (tmp_path / "report.md").read_text()
    assert "## The same shot, nothing broken (the control)" in report_md
    assert "Table 1" in report_md and "| 100 | 189 |" in report_md     # the thesis's figures beside ours
    assert "## Budgeted against immediate (the thesis)" in report_md and "- **immediate**:" in report_md
    for name in ("frametime.png", "cube_surface_10_before.png", "cube_surface_10_after.png",
                 "cube_surface_10_immediate_after.png"):
        assert (tmp_path / name).stat().st_size > 0


@pytest.mark.gl
def test_rows_that_wait_for_a_late_worker_plan_repeat_their_physics(gl_ctx, tmp_path):
    """worker_late = "wait" (shatter bench --worker-late wait): the plan is taken in its due frame however
    late the worker is, so a row whose worker hands every plan over 0.4 s late has the same break as one
    whose worker is on time: latency, bodies, islands, bonds and what is still awake 2-3 s after."""
    import threading
    from concurrent.futures import Future

    from game.fracture_worker import FractureWorker

    class LateWorker:                       # the real worker, each plan handed over 0.4 s after it is done
        def __init__(self, inner):
            self.inner = inner

        def prepare(self, *a, **k):
            return self.inner.prepare(*a, **k)

        def submit(self, *a, **k):
            out = Future()
            done = self.inner.submit(*a, **k)
            done.add_done_callback(lambda f: threading.Timer(0.4, out.set_result, (f.result(),)).start())
            return out

    worker = FractureWorker()
    try:
        rows = [table1.run_row(gl_ctx, "cube", "volume", 10, (160, 90), tmp_path, False, worker=w,
                               support="graph", worker_late="wait")[0] for w in (worker, LateWorker(worker))]
    finally:
        worker.close()
    keys = ("fragments", "bodies_created", "islands", "bonds_broken", "break_latency_ms", "release_all_ms",
            "awake_bodies_settled", "below_ground")
    assert [rows[0][k] for k in keys] == [rows[1][k] for k in keys]
    assert rows[0]["worker_late"] == "wait" and rows[0]["fragments"] > 1
    assert rows[1]["frame_ms_hitch"] >= 300.0            # the frame that waited for the late plan


def test_unknown_shape_or_mode_is_a_usage_error(tmp_path):
    with pytest.raises(UsageError, match="unknown shape 'teapot'"):
        table1.main(["teapot"], [10], ["surface"], size=(160, 90), out=tmp_path)
    with pytest.raises(UsageError, match="unknown break mode 'lazy'"):
        table1.main(["cube"], [10], ["surface"], size=(160, 90), out=tmp_path, modes=["lazy"])
    with pytest.raises(UsageError, match="unknown worker_late 'later'; expected one of wait, defer"):
        table1.main(["cube"], [10], ["surface"], size=(160, 90), out=tmp_path, worker_late="later")


@pytest.mark.gl
def test_a_paced_run_sleeps_out_each_frames_sixtieth_of_a_second(gl_ctx, tmp_path, monkeypatch):
    """--pace: every frame sleeps what is left of its 1/60 s after its timed work (a game locked to a 60 Hz
    display); unpaced, no frame sleeps. The control row is the cheapest run of the Table 1 scene."""
    naps = []
    monkeypatch.setattr(table1.time, "sleep", lambda s: naps.append(s))
    c = table1.run_control(gl_ctx, "cube", (160, 90), tmp_path, pace=False)
    assert naps == [] and c["hitch_ratio"] >= 1.0
    table1.run_control(gl_ctx, "cube", (160, 90), tmp_path, pace=True)
    n = int(round(table1.END_TIME / table1.FRAME_DELTA))
    assert len(naps) == n and all(0.0 <= s <= table1.FRAME_DELTA for s in naps)   # one per frame, what is left


@pytest.mark.parametrize("args", [["--fracture-only", "--pace"], ["--scene", "bodies", "--no-control"]])
def test_table1_only_flags_are_refused_elsewhere(args, capsys):
    from game.cli import main

    assert main(["bench", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0] == f"error: {args[-1]} is for the Table 1 rows; drop --fracture-only / --scene bodies"
