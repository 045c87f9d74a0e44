"""Body slots: reuse, growth of the body texture, upload, shadow casters, snapshot/restore, bounding radii."""
import numpy as np
import pytest

from game.render.bodies import BODY_TEX_WIDTH, BODY_TEXELS, BodyTable, bounding_radii
from game.render.gpu import GpuResources
from game.render.settings import BODIES_PER_ROW


@pytest.fixture
def gpu(gl_ctx):
    g = GpuResources(gl_ctx)
    yield g
    g.release_all()


def texture_rows(table):
    data = np.frombuffer(table.texture.read(), np.float32)
    return data.reshape(-1, BODY_TEX_WIDTH // BODY_TEXELS, BODY_TEXELS, 4).reshape(-1, BODY_TEXELS, 4)


def new_bodies(table, n, color=(0.5, 0.4, 0.3), casts=1.0, radius=1.0):
    slots = table.alloc(n)
    table.init(np.array(slots, np.intp), [color] * n, [casts] * n, np.full(n, radius))
    return slots


@pytest.mark.gl
def test_new_bodies_are_visible_at_the_origin_and_freed_slots_come_back_last_first(gpu):
    t = BodyTable(gpu, 8)
    s = new_bodies(t, 3)
    assert s == [0, 1, 2] and t.high_water == 3
    rows = t.rows(s)
    assert np.all(rows[:, 0] == [0, 0, 0, 1]) and np.all(rows[:, 1] == [0, 0, 0, 1])
    assert np.allclose(rows[:, 2], [0.5, 0.4, 0.3, 1.0])
    t.free(0)
    t.free(2)
    assert t.free_slots == (0, 2) and not t.rows([0, 2]).any() and not t.radii([0, 2]).any()
    assert t.alloc(3) == [2, 0, 3]


@pytest.mark.gl
def test_texture_doubles_and_keeps_the_rows(gpu):
    t = BodyTable(gpu, 1)
    assert t.texture.size == (BODY_TEX_WIDTH, 1)
    s = new_bodies(t, BODIES_PER_ROW + 1)
    t.set_poses(np.array(s, np.intp), np.arange(len(s) * 3, dtype=float).reshape(-1, 3), [[0, 0, 0, 1.0]] * len(s))
    assert t.texture.size == (BODY_TEX_WIDTH, 2) and gpu.counts()["texture"] == 1
    t.upload()
    assert not t.dirty
    assert np.array_equal(texture_rows(t)[:len(s)], t.rows(s))


@pytest.mark.gl
def test_set_poses_reports_change_and_casters_skip_hidden_and_non_casting(gpu):
    t = BodyTable(gpu, 8)
    s = np.array(new_bodies(t, 3), np.intp)
    t.init(s[2:], [(1, 1, 1)], [0.0], [2.0])                       # body 2 casts no shadow
    pos = [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0]]
    t.upload()
    assert t.set_poses(s, pos, [[0, 0, 0, 1.0]] * 3) and t.dirty
    t.upload()
    assert not t.set_poses(s, pos, [[0, 0, 0, 1.0]] * 3) and not t.dirty
    t.free(0)
    p, r = t.casters()
    assert np.array_equal(p, [[4.0, 5.0, 6.0]]) and np.array_equal(r, [1.0]) and p.dtype == np.float64


@pytest.mark.gl
def test_snapshot_restore_hides_the_slots_made_in_between(gpu):
    t = BodyTable(gpu, 8)
    new_bodies(t, 4)
    t.free(1)
    snap = t.snapshot()
    made = new_bodies(t, 3)
    assert made == [1, 4, 5]
    t.restore(snap)
    assert t.snapshot() == snap and not t.rows(made).any() and t.dirty
    assert t.alloc(2) == [1, 4]


def test_bounding_radii():
    cube = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    r = bounding_radii([cube, np.zeros((0, 3)), cube * 2.0, [[3.0, 4.0, 0.0]]])
    assert np.allclose(r, [np.sqrt(3.0), 0.0, 2.0 * np.sqrt(3.0), 5.0])
    assert bounding_radii([np.zeros((0, 3))]).tolist() == [0.0]
