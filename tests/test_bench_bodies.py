"""`shatter bench --scene bodies`: its results.json object from hand-made per-frame rows."""
import pytest

from game.bench import bodies

DT = 1.0 / 60.0


def frames(n=360, settle_frame=200, warmup=bodies.WARMUP, awake_count=True):
    """Per-frame rows as run_one records them: every body awake and 2 ms of physics until ``settle_frame``."""
    rows = []
    for i in range(warmup, warmup + n):
        moving = i < settle_frame
        awake = (100 if moving else 0) if awake_count else 0
        rows.append((20.0 if moving else 10.0, 2.0 if moving else 0.1, 0.5, 3.0, None if i < 20 else 8.0,
                     4, (i + 1) * DT, awake))
    return rows


def test_keys_and_the_settled_phase():
    r = bodies.summarise(100, frames())
    assert tuple(r) == bodies.KEYS
    assert (r["bodies"], r["batches"], r["gpu_ms"]) == (100, 4, 8.0)
    # the overall keys cover the first COMPARABLE_FRAMES counted frames only (as they always did)
    assert r["physics_ms"] == 2.0 and r["frame_ms_median"] == 20.0
    assert (r["physics_ms_falling"], r["physics_ms_settled"], r["settled_physics_ratio"]) == (2.0, 0.1, 0.05)
    assert (r["awake_bodies_falling"], r["awake_bodies_settled"]) == (100.0, 0.0)
    assert r["settled_from_s"] == pytest.approx(201 * DT, abs=1e-3) and r["settled_reached"] is True
    assert r["settled_target_met"] is True


def test_a_pile_that_never_settles_misses_the_target_on_its_last_second():
    r = bodies.summarise(100, frames(settle_frame=10_000))
    assert r["settled_reached"] is True                 # the count never fell: it "settled" at once, all awake
    assert r["settled_physics_ratio"] == 1.0 and r["settled_target_met"] is False
    r = bodies.summarise(100, frames(awake_count=False))
    assert r["settled_reached"] is None and r["awake_bodies_settled"] is None
    assert r["settled_from_s"] == pytest.approx((bodies.WARMUP + 360) * DT - 1.0 + DT, abs=1e-3)
