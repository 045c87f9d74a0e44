"""The vertex pool: ranges, first-fit reuse, tail release, compaction, growth, snapshot/restore; CPU mirror = GPU buffer."""
import numpy as np
import pytest

from game.render.gpu import GpuResources
from game.render.packing import FLOATS_PER_VERTEX
from game.render.pool import COMPACT_MIN_VERTICES, VertexPool

pytestmark = pytest.mark.gl


@pytest.fixture
def gpu(gl_ctx):
    g = GpuResources(gl_ctx)
    yield g
    g.release_all()


def block(counts, base=0.0):
    """Rows whose every float says which mesh (base + k + 1) they belong to."""
    counts = np.asarray(counts)
    return np.repeat(base + np.arange(1, len(counts) + 1, dtype=np.float32), counts)[:, None] * np.ones(
        FLOATS_PER_VERTEX, np.float32), counts


def gpu_rows(pool):
    return np.frombuffer(pool.buffer.read(), np.float32).reshape(-1, FLOATS_PER_VERTEX)


def assert_mirror(pool):
    """What the pool says each handle holds is on the GPU, and garbage below ``used`` is zero there;
    each handle's weld indices stay inside its range and name bit-identical vertices (garbage: itself)."""
    rows = gpu_rows(pool)
    live = np.zeros(pool.used, bool)
    for h in pool.handles():
        s, c = pool.range(h)
        assert np.array_equal(rows[s:s + c], pool.vertices(h))
        live[s:s + c] = True
        w = pool.weld(h).astype(np.int64)
        assert ((w >= s) & (w < s + c)).all() and (w <= np.arange(s, s + c)).all()
        assert np.array_equal(rows[w].view(np.uint32), rows[s:s + c].view(np.uint32))
    assert not rows[:pool.used][~live].any()
    garbage = np.flatnonzero(~live)
    assert np.array_equal(pool._weld[garbage], garbage)


def test_add_is_one_contiguous_range(gpu):
    pool = VertexPool(gpu, 256)
    data, counts = block([3, 6, 0, 9])
    start = pool.add([10, 11, 12, 13], data, counts)
    assert start == 0 and pool.used == 18 and len(pool) == 4
    assert [pool.range(h) for h in (10, 11, 12, 13)] == [(0, 3), (3, 6), (9, 0), (9, 9)]
    assert np.all(pool.vertices(11) == 2.0)
    assert 12 in pool and 99 not in pool
    assert_mirror(pool)


def test_removed_ranges_are_reused_first_fit_and_merged(gpu):
    pool = VertexPool(gpu, 256)
    pool.add([1, 2, 3, 4], *block([6, 3, 6, 3]))
    assert pool.remove(2) is False
    assert pool.info()["garbage"] == 3 and pool.info()["free_ranges"] == 1
    pool.remove(3)                                   # merges with 2's range: one free range of 9
    assert pool.info() == {"capacity": 256, "used": 18, "garbage": 9, "live": 9, "free_ranges": 1,
                           "compactions": 0, "grows": 0}
    pool.add([5], *block([6], base=4))               # first fit: the front of the hole
    assert pool.range(5) == (6, 6) and pool.garbage == 3
    assert_mirror(pool)
    pool.remove(4)                                   # the tail and the hole before it: ``used`` drops
    assert pool.used == 12 and pool.garbage == 0 and pool.info()["free_ranges"] == 0
    assert_mirror(pool)
    with pytest.raises(KeyError):
        pool.remove(4)


def test_compaction_packs_live_ranges_in_order(gpu):
    pool = VertexPool(gpu, 8192)
    n = 100
    counts = np.full(n, 36)
    pool.add(list(range(n)), *block(counts))
    assert pool.used > COMPACT_MIN_VERTICES
    removed = 0
    for h in list(range(0, n, 2)) + [1, 3, 5]:
        removed += 1
        if pool.remove(h):                              # garbage passed half of ``used``
            break
    assert pool.compactions == 1 and removed == 51
    live = pool.handles()
    assert pool.garbage == 0 and pool.used == 36 * len(live)
    assert [pool.range(h)[0] for h in sorted(live)] == list(range(0, pool.used, 36))   # same order, packed
    assert all(np.all(pool.vertices(h) == h + 1) for h in live)
    assert_mirror(pool)


def test_growth_keeps_the_data_and_one_buffer(gpu):
    replaced = []
    pool = VertexPool(gpu, 64, on_replace=replaced.append)
    first = pool.buffer
    pool.add([0], *block([40]))
    pool.add([1, 2], *block([40, 100], base=1))
    assert pool.capacity == 256 and pool.grows == 1
    assert replaced == [pool.buffer] and pool.buffer is not first
    assert gpu.counts()["buffer"] == 2                  # the old vertex and index buffers were released
    assert pool.index_buffer.size == pool.capacity * 4
    assert_mirror(pool)


def test_snapshot_restore_undoes_adds(gpu):
    pool = VertexPool(gpu, 64)
    pool.add([1, 2, 3], *block([9, 9, 9]))
    pool.remove(2)                                      # a hole the throw-away adds reuse
    before = (pool.info(), {h: pool.range(h) for h in pool.handles()})
    snap = pool.snapshot()
    pool.add([7], *block([6], base=6))                  # into the hole
    pool.add([8, 9], *block([30, 30], base=7))          # at the end, growing the buffer
    pool.restore(snap)
    info, ranges = before
    info = dict(info, capacity=pool.capacity, grows=pool.grows)   # capacity stays grown
    assert (pool.info(), {h: pool.range(h) for h in pool.handles()}) == (info, ranges)
    assert not gpu_rows(pool)[27:].any() and not gpu_rows(pool)[9:18].any()   # throw-away vertices cleared
    assert_mirror(pool)
    pool.add([4], *block([9], base=3))                  # allocation continues as if nothing happened
    assert pool.range(4) == (9, 9)


def test_forget_drops_ranges(gpu):
    pool = VertexPool(gpu, 64)
    pool.add([1], *block([3]))
    pool.forget()
    assert len(pool) == 0 and pool.handles() == []


def test_write_order_puts_the_ranges_weld_indices_in_the_given_order(gpu):
    """The index buffer holds the chosen ranges one after another; drawn through it, each corner reads a
    vertex equal to its own (here every mesh's rows are equal: all weld to the range's first row)."""
    pool = VertexPool(gpu, 256)
    pool.add([1, 2, 3], *block([6, 3, 9]))
    version = pool.version
    n = pool.write_order([3, 1])
    assert n == 15
    idx = np.frombuffer(pool.index_buffer.read(size=n * 4), np.uint32)
    assert np.array_equal(idx, [9] * 9 + [0] * 6)
    assert np.array_equal(pool.order_indices([2]), [6, 6, 6])
    pool.remove(1)
    assert pool.version > version                       # an order written before is out of date
    assert pool.write_order([]) == 0
