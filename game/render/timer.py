"""GPU frame time from a ring of GL timer queries, each read a few frames after it was issued (no stall)."""
from __future__ import annotations

RING = 3


class FrameTimer:
    """Times frames on the GPU where the driver supports timer queries (``gpu_ms`` None otherwise).

    Per frame: :meth:`select` (returns the GPU ms of the frame ``RING`` frames
    ago), then :meth:`start` / :meth:`stop` around the GL work. While
    ``paused`` (the renderer's warm-up) nothing is timed."""

    def __init__(self, gpu, enabled: bool = True):
        self._queries: list = []
        if enabled:
            try:
                self._queries = [gpu.query(time=True) for _ in range(RING)]
            except Exception:                   # no timer queries in this context
                self._queries = []
        self._used = [False] * len(self._queries)
        self._current = None
        self.last_ms: float | None = None
        self.paused = False

    def select(self, frame: int) -> float | None:
        """Pick the query for frame number ``frame``; returns the newest GPU ms read (None: none yet or unsupported)."""
        self._current = None
        if not self._queries or self.paused:
            return None
        k = frame % len(self._queries)
        q = self._current = self._queries[k]
        if self._used[k]:
            self.last_ms = q.elapsed / 1e6
        self._used[k] = True
        return self.last_ms

    def start(self) -> None:
        if self._current is not None:
            self._current.__enter__()

    def stop(self) -> None:
        if self._current is not None:
            self._current.__exit__(None, None, None)

    def clear(self) -> None:
        """Forget the queries (their owner released them)."""
        self._queries, self._used, self._current = [], [], None
