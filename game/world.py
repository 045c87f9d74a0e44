"""The ECS world: entity ids, component stores, resources, the event queue.

There is no module-global world: every system receives the world it works on.
Despawns are queued and applied by :meth:`World.flush` at a defined point of
the frame, so no system sees an entity vanish while it iterates.
"""
from __future__ import annotations

from collections import defaultdict
from typing import Any, Callable, Iterator

from .events import EventQueue
from .resources import Resources


class World:
    def __init__(self) -> None:
        self._next_id = 1
        self._stores: dict[type, dict[int, Any]] = defaultdict(dict)
        self._alive: set[int] = set()
        self._despawn_queue: list[int] = []
        #: Callbacks ``fn(world, entity, component)`` run when a component of that
        #: type leaves the world (owners of physics bodies and GPU meshes free them here).
        self.on_remove: dict[type, list[Callable]] = defaultdict(list)
        self.events = EventQueue()
        #: Shared singletons (physics, clock, renderer, settings, ...) and the systems' state between frames.
        self.resources = Resources()

    # -- entities -----------------------------------------------------------
    def spawn(self, *components) -> int:
        eid = self._next_id
        self._next_id += 1
        self._alive.add(eid)
        for c in components:
            self._stores[type(c)][eid] = c
        return eid

    def alive(self, eid: int) -> bool:
        return eid in self._alive

    @property
    def entity_count(self) -> int:
        return len(self._alive)

    def despawn(self, eid: int) -> None:
        """Queue ``eid`` for removal at the next :meth:`flush`."""
        if eid in self._alive and eid not in self._despawn_queue:
            self._despawn_queue.append(eid)

    def flush(self) -> int:
        """Apply queued despawns; returns how many entities were removed."""
        queue, self._despawn_queue = self._despawn_queue, []
        for eid in queue:
            self._remove_now(eid)
        return len(queue)

    def _remove_now(self, eid: int) -> None:
        if eid not in self._alive:
            return
        for kind, store in self._stores.items():
            comp = store.pop(eid, None)
            if comp is not None:
                for fn in self.on_remove.get(kind, ()):
                    fn(self, eid, comp)
        self._alive.discard(eid)

    def clear(self) -> None:
        """Remove every entity now (runs the removal callbacks)."""
        for eid in sorted(self._alive):
            self._remove_now(eid)
        self._despawn_queue.clear()
        self.events.clear()

    # -- components ---------------------------------------------------------
    def add(self, eid: int, component) -> None:
        if eid not in self._alive:
            raise KeyError(f"entity {eid} does not exist")
        self._stores[type(component)][eid] = component

    def get(self, eid: int, kind: type, default=None):
        return self._stores[kind].get(eid, default)

    def has(self, eid: int, kind: type) -> bool:
        return eid in self._stores[kind]

    def remove_component(self, eid: int, kind: type) -> None:
        comp = self._stores[kind].pop(eid, None)
        if comp is not None:
            for fn in self.on_remove.get(kind, ()):
                fn(self, eid, comp)

    def store(self, kind: type) -> dict[int, Any]:
        """The live ``{entity: component}`` mapping for one type (do not mutate while iterating)."""
        return self._stores[kind]

    def query(self, *kinds: type) -> Iterator[tuple]:
        """Yield ``(eid, comp1, comp2, ...)`` for entities having all ``kinds`` (snapshot, ordered by id)."""
        if not kinds:
            return iter(())
        stores = [self._stores[k] for k in kinds]
        if len(stores) == 1:
            only = stores[0]
            rows = [(eid, only[eid]) for eid in sorted(only)]
        else:
            # the key intersection in C (dict views), then one lookup per store: 55 us for 3 kinds x 100
            # entities where a per-entity test (a list and all()) took 87; every system queries every frame
            smallest = min(stores, key=len)
            keys = smallest.keys()
            for st in stores:
                if st is not smallest:
                    keys = keys & st.keys()
            rows = [(eid, *[st[eid] for st in stores]) for eid in sorted(keys)]
        return iter(rows)
