"""The benchmarks' metrics on hand-made frame and break series with known answers (no engine, no clock)."""
import numpy as np
import pytest

from game.bench import metrics
from game.stats import BreakRecord, FrameStats

DT = 1.0 / 60.0
US = 1e-3      # ms: latency, lead and hitch times are rounded to the microsecond


def ms_approx(v):
    return pytest.approx(v, abs=US)


def run(ms, physics=None, awake=None, bodies=1, **per_frame):
    """FrameStats for frames ending at 1/60, 2/60, ... s with these frame ms (and other per-frame fields)."""
    n = len(ms)
    frames = []
    for i in range(n):
        fs = FrameStats(index=i, time=(i + 1) * DT, frame_ms=float(ms[i]), bodies=bodies,
                        physics_ms=0.0 if physics is None else float(physics[i]),
                        awake_bodies=0 if awake is None else int(awake[i]))
        for name, values in per_frame.items():
            if name == "system_ms":
                fs.system_ms = dict(values[i])
            else:
                setattr(fs, name, values[i])
        frames.append(fs)
    return frames


def series(before=10.0, impact=30.0, after=12.0, settled=11.0, n=240, impact_frame=59):
    """Frame ms: ``before`` until the impact frame (index 59 ends at t = 1.0), one ``impact`` frame,
    ``after`` until 2 s after the impact, ``settled`` from then on."""
    ms = np.full(n, before)
    ms[impact_frame] = impact
    ms[impact_frame + 1: impact_frame + 120] = after      # offsets 1/60 .. < 2 s
    ms[impact_frame + 120:] = settled                     # offsets >= 2 s
    return ms


def record(time=1.0, **kw):
    return BreakRecord(time=time, object="cube", fragments=8, fracture_ms=1.0, spawn_ms=2.0, upload_ms=0.5, **kw)


def test_windows_are_half_open_around_the_origin():
    times = (np.arange(240) + 1) * DT
    # frames ending at 0 < t < 1.0: the frame ending exactly at 1 s holds the impact step, so it is "after"
    assert np.flatnonzero(metrics.window(times, 1.0, -1.0, 0.0)).tolist() == list(range(0, 59))
    after = np.flatnonzero(metrics.window(times, 1.0, 0.0, 2.0))
    assert (after[0], after[-1], after.size) == (59, 178, 120)


def test_hitch_fps_and_settled_ratios_of_a_known_series():
    frames = run(series())
    m = metrics.hitch_metrics(frames, [], impact=1.0)
    assert m["frame_ms_before"] == 10.0
    assert m["hitch_ratio"] == pytest.approx(3.0)
    assert m["frame_ms_hitch"] == 30.0 and m["hitch_at_ms"] == ms_approx(0.0)
    assert m["frame_ms_after"] == 12.0                       # 119 frames of 12, one of 30
    assert m["fps_ratio_after"] == pytest.approx(10.0 / 12.0)
    assert m["settled_ratio"] == pytest.approx(1.1)
    assert m["work_lead_ms"] == 0.0


def test_the_hitch_window_ends_three_seconds_after_the_impact():
    ms = series(n=260)
    ms[59 + 180] = 100.0      # 3 s after the impact: outside
    ms[59 + 179] = 50.0       # just inside
    m = metrics.hitch_metrics(run(ms), [], impact=1.0)
    assert m["frame_ms_hitch"] == 50.0 and m["hitch_at_ms"] == ms_approx(179 * 1000 / 60)


def test_physics_awake_and_the_split_before_and_after():
    n = 240
    physics = np.where(np.arange(n) < 59, 0.3, 4.0)
    physics[59 + 120:] = 0.8
    awake = np.where(np.arange(n) < 59, 1, 12)
    awake[59 + 120:] = 2
    render = [3.0 if i < 59 else 5.0 for i in range(n)]
    gpu = [None if i < 5 else (9.0 if i < 59 else 11.0) for i in range(n)]
    frames = run(series(), physics=physics, awake=awake, render_ms=render, gpu_ms=gpu)
    m = metrics.hitch_metrics(frames, [], impact=1.0)
    assert m["physics_ms_settled"] == pytest.approx(0.8) and m["awake_bodies_settled"] == 2.0
    assert (m["physics_ms_before"], m["physics_ms_after"]) == (pytest.approx(0.3), pytest.approx(4.0))
    assert (m["render_ms_before"], m["render_ms_after"]) == (3.0, 5.0)
    assert (m["gpu_ms_before"], m["gpu_ms_after"]) == (9.0, 11.0)      # frames without a GPU time are skipped
    assert (m["physics_ms_hitch"], m["render_ms_hitch"]) == (pytest.approx(4.0), 5.0)


def test_awake_bodies_never_counted_are_none_not_zero():
    frames = run(series(), bodies=3)
    assert metrics.awake_series(frames) is None
    assert metrics.hitch_metrics(frames, [], impact=1.0)["awake_bodies_settled"] is None


def test_break_ms_falls_back_to_the_breaking_system_time():
    n = 240
    sys_ms = [{"breaking": 0.1 if i != 59 else 20.0} for i in range(n)]
    frames = run(series(), system_ms=sys_ms)
    assert metrics.main_thread_break_ms(frames) == pytest.approx(0.1 * 239 + 20.0)
    m = metrics.hitch_metrics(frames, [], impact=1.0)
    assert m["break_ms_before"] == pytest.approx(0.1) and m["break_ms_hitch"] == 20.0
    # once any frame reports break_ms, that is the series (the breaking system's time also holds idle work)
    frames = run(series(), system_ms=sys_ms, break_ms=[2.0 if i in (52, 53) else 0.0 for i in range(n)])
    assert metrics.main_thread_break_ms(frames) == pytest.approx(4.0)


def test_anticipated_work_moves_the_baseline_and_counts_in_the_hitch():
    ms = series(impact=12.0)
    ms[52] = 25.0                                   # the anticipated fracture, 7 frames before the impact
    ms[0:5] = 40.0                                  # slow first frames: outside every window here
    rec = record(time=1.0, impact_time=1.0, stage_frames={"fracture": [52, 52], "swap": [59, 59]})
    frames = run(ms)
    m = metrics.hitch_metrics(frames, [rec], impact=1.0)
    assert m["work_lead_ms"] == ms_approx(7 * 1000 / 60)
    assert m["frame_ms_hitch"] == 25.0 and m["hitch_ratio"] == pytest.approx(2.5)
    assert m["hitch_at_ms"] == ms_approx(-7 * 1000 / 60)
    # started_time says the same without stage frames
    m2 = metrics.hitch_metrics(frames, [record(time=1.0, started_time=53 * DT)], impact=1.0)
    assert m2["frame_ms_hitch"] == 25.0 and m2["work_lead_ms"] == ms_approx(m["work_lead_ms"])
    # the second before the work start is frames 0..51: the slow first frames are in it, the median is not moved
    assert m["frame_ms_before"] == 10.0


def test_impact_of_prefers_the_first_records_impact_step():
    assert metrics.impact_of([], 1.0) == 1.0
    assert metrics.impact_of([record(time=1.0)], 1.0) == 1.0
    recs = [record(time=1.5, impact_time=1.4), record(time=1.05, impact_time=0.9958)]
    assert metrics.impact_of(recs, 1.0) == pytest.approx(0.9958)


@pytest.mark.parametrize("kw, fallback, expected, source", [
    ({"impact_time": 1.0, "requested_time": 1.004}, 0.5, 25.0, "impact_time"),   # the impact step wins
    ({"requested_time": 1.0}, 0.5, 25.0, "requested_time"),                       # else the request
    ({}, 1.0 - 1 / 60, 25.0 + 1000 / 60, "scripted"),                             # else the scripted impact
    ({}, None, 0.0, "time"),                                                      # else the record's own time
])
def test_break_latency_reference(kw, fallback, expected, source):
    m = metrics.latency_metrics([record(time=1.025, **kw)], impact=fallback)
    assert m["break_latency_ms"] == ms_approx(expected) and m["latency_from"] == source
    assert m["release_all_ms"] == ms_approx(expected)


def test_release_all_takes_the_last_fragments_over_every_record():
    frames = run(np.full(240, 10.0))
    first = record(time=1.0, impact_time=1.0, stage_frames={"swap": [59, 62]})   # frame 62 ends at 63/60 s
    second = record(time=1.1, impact_time=1.05)
    m = metrics.latency_metrics([second, first], frames, impact=1.0)
    assert m["break_latency_ms"] == ms_approx(0.0)                # the first record (earliest time)
    assert m["release_all_ms"] == ms_approx(50.0)                 # second: 1.1 - 1.05 s beats 63/60 - 1
    m = metrics.latency_metrics([first], frames, impact=1.0)
    assert m["release_all_ms"] == ms_approx((63 / 60 - 1.0) * 1000)
    assert metrics.latency_metrics([], frames, impact=1.0) == {"break_latency_ms": None, "release_all_ms": None,
                                                               "latency_from": None}


def test_row_metrics_has_every_row_key():
    m = metrics.row_metrics(run(series()), [record(time=1.0)], impact=1.0)
    assert set(metrics.ROW_KEYS) <= set(m)
    assert m["break_latency_ms"] == 0.0


def test_empty_windows_give_none():
    frames = run(np.full(30, 10.0))              # ends at 0.5 s: nothing after an impact at 1.0
    m = metrics.hitch_metrics(frames, [], impact=1.0)
    assert m["hitch_ratio"] is None and m["settled_ratio"] is None and m["fps_ratio_after"] is None
    assert m["frame_ms_hitch"] is None and m["physics_ms_hitch"] is None


def test_targets_and_verdicts():
    row = {"hitch_ratio": 1.5, "settled_ratio": 1.21, "fps_ratio_after": 0.8, "physics_ms_settled": None,
           "break_latency_ms": 12.5}
    assert metrics.target_results(row) == {"hitch_ratio": True, "settled_ratio": False, "fps_ratio_after": True,
                                           "physics_ms_settled": None, "break_latency_ms": True}
    assert metrics.passes(1.3, *metrics.STRETCH["hitch_ratio"]) is False
    assert metrics.passes(float("nan"), "<=", 1.0) is None


def test_settle_index():
    assert metrics.settle_index([10, 8, 5, 3, 1, 0, 0, 1, 0], tolerance=1) == 4
    assert metrics.settle_index([10, 8, 5, 3, 1, 0, 0, 1, 0], tolerance=0) == 8
    assert metrics.settle_index([5, 5, 5], tolerance=0) == 0
    assert metrics.settle_index([], tolerance=0) == 0


def _pile(n=350, settle_frame=180, start=10):
    """A pile: frames from ``start`` (warm-up left out), every body awake until ``settle_frame``."""
    t = (np.arange(start, start + n) + 1) * DT
    awake = np.where(np.arange(n) < settle_frame - start, 100, 0)
    physics = np.where(awake > 0, 2.0, 0.1)
    return t, physics, physics * 5, awake


def test_phases_from_the_awake_count():
    t, physics, frame, awake = _pile()
    m = metrics.phase_metrics(t, physics, frame, awake)
    assert m["settled_reached"] is True and m["settled_from_s"] == pytest.approx(181 * DT)
    assert (m["physics_ms_falling"], m["physics_ms_settled"]) == (2.0, pytest.approx(0.1))
    assert m["settled_physics_ratio"] == pytest.approx(0.05)
    assert (m["awake_bodies_falling"], m["awake_bodies_settled"]) == (100.0, 0.0)
    assert m["frame_ms_settled"] == pytest.approx(0.5)


def test_an_early_settle_still_starts_after_the_fall():
    t, physics, frame, awake = _pile(settle_frame=40)
    m = metrics.phase_metrics(t, physics, frame, awake, fall_s=1.5)
    assert m["settled_from_s"] == pytest.approx(1.5)


def test_no_settled_phase_or_no_awake_count_is_the_last_second():
    t, physics, frame, awake = _pile(settle_frame=340)       # settles 0.33 s before the end
    m = metrics.phase_metrics(t, physics, frame, awake)
    assert m["settled_reached"] is False
    assert m["settled_from_s"] == pytest.approx(t[-1] - 1.0 + DT)
    m = metrics.phase_metrics(t, physics, frame, None)
    assert m["settled_reached"] is None and m["awake_bodies_settled"] is None
    assert m["settled_from_s"] == pytest.approx(t[-1] - 1.0 + DT)
