"""game/rest.py: the at-rest limits of the sleep and wake systems, strict for objects, growing with a fragment's age."""
import numpy as np
import pytest

from fracture import cube
from game.components import FragmentOf
from game.scene import make_world, release, spawn_body
from game.rest import limits


def test_a_fragments_limits_grow_with_its_age_and_other_bodies_keep_the_strict_ones():
    w = make_world(renderer=None, settings={"sleep_speed": 0.1, "sleep_angular": 0.5, "settle_speed": 0.3,
                                             "settle_angular": 2.5, "settle_start_s": 1.0, "settle_end_s": 2.0})
    try:
        obj = spawn_body(w, cube(0.3), (0.0, 1.0, 0.0))
        frag = spawn_body(w, cube(0.3), (1.0, 1.0, 0.0))
        w.add(frag, FragmentOf(parent=obj, break_id=1, born_time=10.0))
        for now, v_frag, w_frag in ((10.5, 0.1, 0.5), (11.0, 0.1, 0.5), (11.5, 0.2, 1.5), (12.0, 0.3, 2.5),
                                    (20.0, 0.3, 2.5)):
            v, a = limits(w, [obj, frag], now)
            assert v[0] == pytest.approx(0.1) and a[0] == pytest.approx(0.5)       # not a fragment: strict
            assert v[1] == pytest.approx(v_frag) and a[1] == pytest.approx(w_frag)
        assert limits(w, [], 0.0)[0].shape == (0,)
    finally:
        release(w)
