"""The vertex pool: one vertex buffer that every body's mesh lives in, with a numpy mirror.

* Meshes are appended into a capacity-doubling buffer (:meth:`VertexPool.add`
  writes a whole batch as one contiguous range with one buffer write).
* Removed ranges are zeroed (degenerate triangles, drawn as nothing) and kept
  in a sorted free list that later adds reuse (first fit); a free range at the
  end just lowers the used mark.
* When more than half of the used range is garbage (and it is over
  ``COMPACT_MIN_VERTICES``), the live ranges are packed to the front in their
  order with one write.
* :meth:`VertexPool.snapshot` / :meth:`VertexPool.restore` undo adds exactly
  (the renderer's warm-up draws throw-away meshes and then leaves no trace).
* Beside the vertices, a *weld* mirror: for each vertex the first vertex of its
  range with the same record (:func:`game.render.packing.weld_indices`; itself
  for garbage), kept in step through adds, removals, compaction and growth; and
  an index buffer that :meth:`VertexPool.write_order` fills with the weld
  indices of chosen ranges in a chosen order (the renderer draws every pass but
  the pre-pass through it: live, visible meshes only, nearest first, each
  distinct vertex shaded once).

Ranges are keyed by the caller's handles (the renderer's body slots).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .packing import FLOATS_PER_VERTEX, VERTEX_BYTES, weld_indices

COMPACT_MIN_VERTICES = 3 * 1024      # below this a garbage-heavy buffer is not worth a compaction
INDEX_BYTES = 4                      # uint32 indices


@dataclass(frozen=True)
class PoolSnapshot:
    """What :meth:`VertexPool.restore` returns to: the allocation state, not the vertex data."""

    used: int
    free: tuple[tuple[int, int], ...]
    garbage: int
    ranges: dict


class VertexPool:
    """Vertex storage for all bodies: a GL buffer of ``capacity`` vertices (:data:`VERTEX_BYTES` each).

    ``gpu``: the :class:`game.render.gpu.GpuResources` that owns the buffers;
    ``on_replace(buffer)``: called when growing replaced the vertex buffer and the
    index buffer (vertex arrays built on the old ones must be rebuilt: the new
    :attr:`index_buffer` is set by then), before the old ones are released.
    """

    def __init__(self, gpu, capacity: int, on_replace: Callable | None = None):
        self.gpu = gpu
        self.capacity = int(capacity)
        self._cpu = np.zeros((self.capacity, FLOATS_PER_VERTEX), np.float32)
        self.buffer = gpu.buffer(reserve=self.capacity * VERTEX_BYTES, dynamic=True)
        self._weld = np.arange(self.capacity, dtype=np.uint32)   # each vertex's first twin in its range
        self.index_buffer = gpu.buffer(reserve=self.capacity * INDEX_BYTES, dynamic=True)
        #: bumped whenever a range or its vertices change (an order written before is out of date)
        self.version = 0
        self._on_replace = on_replace
        self.used = 0                        # vertices [0, used) are drawn
        self._free: list[list[int]] = []     # sorted [start, count] garbage ranges below ``used``
        self.garbage = 0                     # vertices in the free ranges
        self._ranges: dict[int, tuple[int, int]] = {}   # handle -> (first vertex, count)
        self.compactions = 0
        self.grows = 0

    # -- reading ----------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self._ranges)

    def __contains__(self, handle) -> bool:
        return int(handle) in self._ranges

    def handles(self) -> list[int]:
        """Every live handle, in the order they were added."""
        return list(self._ranges)

    def range(self, handle: int) -> tuple[int, int]:
        """(first vertex, count) of a live handle; KeyError otherwise."""
        return self._ranges[int(handle)]

    def weld(self, handle: int) -> np.ndarray:
        """A copy of one handle's weld indices (absolute vertex numbers inside its range), (count,) uint32."""
        start, count = self.range(handle)
        return self._weld[start:start + count].copy()

    def vertices(self, handle: int) -> np.ndarray:
        """A copy of one handle's packed vertices, (count, 10) float32."""
        start, count = self.range(handle)
        return self._cpu[start:start + count].copy()

    def info(self) -> dict:
        return {"capacity": self.capacity, "used": self.used, "garbage": self.garbage,
                "live": self.used - self.garbage, "free_ranges": len(self._free),
                "compactions": self.compactions, "grows": self.grows}

    # -- adding -----------------------------------------------------------------------
    def add(self, handles, block: np.ndarray, counts, weld: np.ndarray | None = None) -> int:
        """Store ``block`` ((sum counts, 10) float32) as one range; handle k gets the k-th ``counts`` rows.

        ``weld``: ``weld_indices(block, counts)`` if the caller has it already (a cached mesh).
        Returns the first vertex of the range (0 for an empty block)."""
        total = len(block)
        start = self._alloc(total) if total else 0
        pos = start
        for h, c in zip(handles, np.asarray(counts).tolist()):
            self._ranges[h] = (pos, c)
            pos += c
        if total:
            self._cpu[start:start + total] = block
            self._weld[start:start + total] = start + (weld_indices(block, counts) if weld is None else weld)
            self.buffer.write(block.tobytes(), offset=start * VERTEX_BYTES)
        self.version += 1
        return start

    def _alloc(self, n: int) -> int:
        for i, (start, count) in enumerate(self._free):
            if count >= n:                       # first fit
                if count == n:
                    self._free.pop(i)
                else:
                    self._free[i] = [start + n, count - n]
                self.garbage -= n
                return start
        if self.used + n > self.capacity:
            self._grow(self.used + n)
        start = self.used
        self.used += n
        return start

    def _grow(self, needed: int) -> None:
        cap = self.capacity
        while cap < needed:
            cap *= 2
        cpu = np.zeros((cap, FLOATS_PER_VERTEX), np.float32)
        cpu[:self.used] = self._cpu[:self.used]
        self._cpu = cpu
        weld = np.arange(cap, dtype=np.uint32)
        weld[:self.used] = self._weld[:self.used]
        self._weld = weld
        old, old_index = self.buffer, self.index_buffer
        self.buffer = self.gpu.buffer(reserve=cap * VERTEX_BYTES, dynamic=True)
        self.index_buffer = self.gpu.buffer(reserve=cap * INDEX_BYTES, dynamic=True)   # orders are rewritten
        self.version += 1
        if self.used:
            self.gpu.ctx.copy_buffer(self.buffer, old, size=self.used * VERTEX_BYTES)
        if self._on_replace is not None:
            self._on_replace(self.buffer)
        self.gpu.release(old)
        self.gpu.release(old_index)
        self.capacity = cap
        self.grows += 1

    # -- removing ---------------------------------------------------------------------
    def remove(self, handle: int) -> bool:
        """Free a handle's range (KeyError if it has none); True when this compacted the pool
        (every live range may have moved)."""
        start, count = self._ranges.pop(int(handle))
        self.version += 1
        if count == 0:
            return False
        self._clear(start, count)
        free = self._free
        lo, hi = 0, len(free)                     # insert sorted, then merge with the neighbours
        while lo < hi:
            mid = (lo + hi) // 2
            if free[mid][0] < start:
                lo = mid + 1
            else:
                hi = mid
        free.insert(lo, [start, count])
        self.garbage += count
        if lo + 1 < len(free) and free[lo][0] + free[lo][1] == free[lo + 1][0]:
            free[lo][1] += free[lo + 1][1]
            free.pop(lo + 1)
        if lo > 0 and free[lo - 1][0] + free[lo - 1][1] == free[lo][0]:
            free[lo - 1][1] += free[lo][1]
            free.pop(lo)
        if free and free[-1][0] + free[-1][1] == self.used:
            s, c = free.pop()
            self.used = s
            self.garbage -= c
        if self.garbage > self.used // 2 and self.used > COMPACT_MIN_VERTICES:
            self._compact()
            return True
        return False

    def _clear(self, start: int, count: int) -> None:
        self._cpu[start:start + count] = 0.0
        self._weld[start:start + count] = np.arange(start, start + count, dtype=np.uint32)
        self.buffer.clear(size=count * VERTEX_BYTES, offset=start * VERTEX_BYTES)

    def _compact(self) -> None:
        """Pack live ranges to the front (stable order) with one buffer write."""
        live = sorted(self._ranges.items(), key=lambda kv: kv[1][0])
        if live:
            packed = np.concatenate([self._cpu[s:s + c] for _, (s, c) in live])
        else:
            packed = np.zeros((0, FLOATS_PER_VERTEX), np.float32)
        n = len(packed)
        pos = 0
        welds = []
        for h, (s, c) in live:
            self._ranges[h] = (pos, c)
            welds.append(self._weld[s:s + c].astype(np.int64) - s + pos)     # the range moves as a whole
            pos += c
        self._cpu[:n] = packed
        self._cpu[n:self.used] = 0.0
        if welds:
            self._weld[:n] = np.concatenate(welds)
        self._weld[n:self.used] = np.arange(n, self.used, dtype=np.uint32)
        self.version += 1
        if n:
            self.buffer.write(packed.tobytes(), offset=0)
        self.used = n
        self._free = []
        self.garbage = 0
        self.compactions += 1

    def forget(self) -> None:
        """Drop every range (after the buffer's owner released it)."""
        self._ranges.clear()
        self.version += 1

    # -- drawing order ----------------------------------------------------------------
    def order_indices(self, handles) -> np.ndarray:
        """The weld indices of ``handles``' ranges, one range after another in the given order, (N,) uint32."""
        rs = np.array([self._ranges[int(h)] for h in handles], dtype=np.int64).reshape(-1, 2)
        starts, counts = rs[:, 0], rs[:, 1]
        total = int(counts.sum())
        if total == 0:
            return np.zeros(0, np.uint32)
        rows = np.repeat(starts - (np.cumsum(counts) - counts), counts) + np.arange(total)
        return self._weld[rows]

    def write_order(self, handles) -> int:
        """Write :meth:`order_indices` of ``handles`` to the front of :attr:`index_buffer` (one write into
        fresh storage: no wait on a frame still reading the old order); returns how many indices that is."""
        idx = self.order_indices(handles)
        if len(idx):
            self.index_buffer.orphan()
            self.index_buffer.write(idx.tobytes())
        return len(idx)

    # -- undo -------------------------------------------------------------------------
    def snapshot(self) -> PoolSnapshot:
        return PoolSnapshot(self.used, tuple((s, c) for s, c in self._free), self.garbage, dict(self._ranges))

    def restore(self, snap: PoolSnapshot) -> None:
        """Drop every range added since ``snap`` (zeroed here and on the GPU) and return the
        allocation state to it. Only adds may lie between the two (a removal could have compacted).

        Capacity stays as it is: a buffer that grew in between keeps its size."""
        for h, (s, c) in self._ranges.items():
            if h not in snap.ranges and c:
                self._clear(s, c)
        self._ranges = dict(snap.ranges)
        self.version += 1
        self.used = snap.used
        self._free = [[s, c] for s, c in snap.free]
        self.garbage = snap.garbage
