"""One owner for GPU objects: everything the renderer creates goes through it.

Modelled on arcade's ``ContextStats``: each object is created through
:class:`GpuResources`, counted by kind while alive, and released by
:meth:`GpuResources.release` (one object) or :meth:`GpuResources.release_all`.
``counts()`` lets tests prove that adding and removing meshes, or creating and
releasing a renderer, leaks nothing.
"""
from __future__ import annotations

import weakref
from collections import Counter
from typing import Any

class QueryPool:
    """Released GL query objects, per context and kind, for later :class:`GpuResources` to reuse.

    Why: moderngl (5.13) Query objects have no release(); their GL names live as
    long as the context. Pooling them keeps creating and releasing renderers from
    growing the number of GL query objects. Bounded: contexts are held weakly
    (a released context drops its pool) and at most ``limit`` queries are kept
    per context and kind (more are simply dropped, as without a pool).
    """

    def __init__(self, limit: int = 64) -> None:
        self.limit = int(limit)
        self._free: "weakref.WeakKeyDictionary[Any, dict[tuple, list]]" = weakref.WeakKeyDictionary()

    def take(self, ctx, key: tuple):
        """A pooled query for ``ctx`` made with ``key`` (sorted keyword items), or None."""
        free = self._free.get(ctx, {}).get(key)
        return free.pop() if free else None

    def give(self, ctx, key: tuple, query) -> None:
        free = self._free.setdefault(ctx, {}).setdefault(key, [])
        if len(free) < self.limit:
            free.append(query)

    def count(self, ctx) -> int:
        """Queries pooled for ``ctx``, all kinds."""
        return sum(len(v) for v in self._free.get(ctx, {}).values())


#: the process's one query pool (GL names belong to contexts, not to any one owner)
QUERIES = QueryPool()


def pooled_queries(ctx) -> int:
    """How many released queries wait for reuse in ``ctx``."""
    return QUERIES.count(ctx)


def _free_object(kind: str, obj, ctx, key=None) -> None:
    if kind == "query":
        QUERIES.give(ctx, key, obj)
    else:
        obj.release()


KINDS = ("buffer", "vertex_array", "texture", "renderbuffer", "framebuffer", "program", "query", "sampler")


class GpuResources:
    def __init__(self, ctx) -> None:
        self.ctx = ctx
        self._live: dict[int, tuple[str, Any]] = {}
        self._query_keys: dict[int, tuple] = {}
        self.created: Counter = Counter()
        self.released: Counter = Counter()

    # -- bookkeeping ----------------------------------------------------------
    def track(self, kind: str, obj):
        """Adopt an object created elsewhere (e.g. by :func:`game.render.shaders.load_program`)."""
        if kind not in KINDS:
            raise ValueError(f"unknown GPU object kind {kind!r}; expected one of {', '.join(KINDS)}")
        self._live[id(obj)] = (kind, obj)
        self.created[kind] += 1
        return obj

    def release(self, obj) -> None:
        """Release one object we own (no-op for ``None`` or an object already released)."""
        if obj is None:
            return
        entry = self._live.pop(id(obj), None)
        if entry is None:
            return
        kind, o = entry
        _free_object(kind, o, self.ctx, self._query_keys.pop(id(o), None))
        self.released[kind] += 1

    def release_all(self) -> None:
        """Release everything still alive; vertex arrays and framebuffers first (they reference the rest)."""
        order = {k: i for i, k in enumerate(("query", "vertex_array", "framebuffer", "program", "sampler",
                                              "texture", "renderbuffer", "buffer"))}
        for key, (kind, obj) in sorted(self._live.items(), key=lambda kv: order[kv[1][0]]):
            _free_object(kind, obj, self.ctx, self._query_keys.pop(key, None))
            self.released[kind] += 1
        self._live.clear()

    def counts(self) -> dict[str, int]:
        """Live objects by kind (every kind listed, zeros included)."""
        c = Counter(kind for kind, _ in self._live.values())
        return {k: c.get(k, 0) for k in KINDS}

    @property
    def live(self) -> int:
        return len(self._live)

    # -- factories ------------------------------------------------------------
    def buffer(self, data=None, *, reserve: int = 0, dynamic: bool = False):
        return self.track("buffer", self.ctx.buffer(data, reserve=reserve, dynamic=dynamic))

    def vertex_array(self, program, content, index_buffer=None):
        return self.track("vertex_array", self.ctx.vertex_array(program, content, index_buffer))

    def texture(self, size, components, data=None, *, dtype="f1"):
        return self.track("texture", self.ctx.texture(size, components, data, dtype=dtype))

    def depth_texture(self, size, data=None):
        return self.track("texture", self.ctx.depth_texture(size, data))

    def renderbuffer(self, size, components=4, *, samples=0, dtype="f1"):
        return self.track("renderbuffer", self.ctx.renderbuffer(size, components, samples=samples, dtype=dtype))

    def depth_renderbuffer(self, size, *, samples=0):
        return self.track("renderbuffer", self.ctx.depth_renderbuffer(size, samples=samples))

    def framebuffer(self, color_attachments=(), depth_attachment=None):
        return self.track("framebuffer", self.ctx.framebuffer(color_attachments, depth_attachment))

    def target(self, size):
        """An offscreen colour (RGBA8) + depth framebuffer of ``size``; :meth:`release_target` frees all three."""
        return self.framebuffer([self.renderbuffer(size, 4)], self.depth_renderbuffer(size))

    def release_target(self, fbo) -> None:
        """Release a framebuffer and its attachments."""
        attachments = list(fbo.color_attachments) + [fbo.depth_attachment]
        self.release(fbo)
        for a in attachments:
            self.release(a)

    def program(self, name: str, defines: dict | None = None):
        """Compile and link ``shaders/NAME.vert`` + ``NAME.frag`` (see :mod:`game.render.shaders`)."""
        from .shaders import load_program

        return self.track("program", load_program(self.ctx, name, defines))

    def query(self, **kw):
        key = tuple(sorted(kw.items()))
        q = QUERIES.take(self.ctx, key)
        if q is None:
            q = self.ctx.query(**kw)
        self._query_keys[id(q)] = key
        return self.track("query", q)
