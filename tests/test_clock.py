"""FixedClock and the loop's Frame: exact step counts, interpolation fraction, stall cap."""
from fractions import Fraction

import pytest

from game.clock import FixedClock
from game.loop import Game
from game.scene import make_world, release


def test_sixtieth_of_a_second_is_exactly_four_steps():
    c = FixedClock(step=1 / 240)
    for _ in range(120):
        assert c.advance(1 / 60) == 4
        assert c.alpha == pytest.approx(0.0, abs=1e-6)
    assert c.steps_total == 480
    assert c.time == pytest.approx(2.0)


@pytest.mark.parametrize("delta", [1 / 100, 1 / 144, 1 / 30, 0.007, 1 / 50])
def test_steps_and_alpha_match_exact_arithmetic(delta):
    c = FixedClock(step=1 / 240, max_steps=1000, max_delta=1.0)
    step = Fraction(1, 240)
    acc = Fraction(0)
    d = Fraction(delta).limit_denominator(10**9)
    for _ in range(500):
        n = c.advance(delta)
        acc += d
        expect = int(acc // step)
        acc -= expect * step
        assert n == expect
        assert c.alpha == pytest.approx(float(acc / step), abs=1e-6)
        assert 0.0 <= c.alpha < 1.0


def test_a_one_second_stall_is_capped():
    c = FixedClock(step=1 / 240, max_delta=0.25, max_steps=8)
    c.advance(1 / 60)
    n = c.advance(1.0)
    assert n == 8
    assert c.dropped > 0.9
    # and the next normal frame is normal again (no spiral of death)
    assert c.advance(1 / 60) == 4


def test_negative_delta_is_refused():
    with pytest.raises(ValueError):
        FixedClock().advance(-0.1)


def test_frames_carry_the_clock_state():
    w = make_world()
    try:
        g = Game(w)
        fs = [g.frame(d) for d in (1 / 60, 1 / 100, 1 / 100, 1.0)]
        assert [f.steps for f in fs] == [4, 2, 2, 8]
        assert [f.index for f in fs] == [0, 1, 2, 3]
        assert w.resources.frame.alpha == pytest.approx(w.resources.clock.alpha)
        assert w.resources.stats.last is fs[-1]
        assert w.resources.physics.steps == 16
    finally:
        release(w)
