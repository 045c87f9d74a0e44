"""The Table 1 benchmark driver: one small row end to end, output files and their keys."""
import json

import pytest

from game.bench import table1
from game.errors import UsageError


@pytest.mark.gl
def test_one_row_writes_every_output(tmp_path):
    assert table1.main(["cube"], [10], ["surface"], size=(160, 90), out=tmp_path) == 0
    rows = json.loads((tmp_path / "results.json").read_text())
    assert len(rows) == 1
    row = rows[0]
    assert tuple(row) == table1.KEYS                      # exactly these keys, in this order
    assert (row["shape"], row["method"], row["seeds"]) == ("cube", "surface", 10)
    assert row["fragments"] > 1 and row["batches"] > 0 and row["shadow_casters"] > row["fragments"] - 1
    assert row["frame_ms_before"] > 0 and row["impact_frame_ms"] > 0 and row["fps_before"] > 0
    assert row["fracture_ms"] > 0 and row["spawn_ms"] > 0 and row["upload_ms"] > 0
    assert 0 <= row["release_max_speed"] < 0.05 and row["below_ground"] == 0
    report = (tmp_path / "report.md").read_text()
    assert "Table 1" in report and "| 100 | 189 |" in report     # the thesis's figures beside ours
    for name in ("frametime.png", "cube_surface_10_before.png", "cube_surface_10_after.png"):
        assert (tmp_path / name).stat().st_size > 0


def test_unknown_shape_is_a_usage_error(tmp_path):
    with pytest.raises(UsageError, match="unknown shape 'teapot'"):
        table1.main(["teapot"], [10], ["surface"], size=(160, 90), out=tmp_path)
