"""Typed event queue: systems post events; they are delivered at one defined point of the frame."""
from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Contact:
    """One contact point reported by the physics step (pybullet getContactPoints)."""

    entity_a: int | None
    entity_b: int | None
    position: np.ndarray   # (3,) midway between the two bodies' witness points
    normal: np.ndarray     # (3,) from B to A
    impulse: float         # normal impulse in N s over the step
    step: int


@dataclass(frozen=True)
class BreakRequest:
    """Ask the destruction system to fracture ``entity`` (by a script, a key, or a contact)."""

    entity: int
    impact: np.ndarray | None = None   # (3,) world point
    impulse: float = 0.0
    reason: str = "script"
    radius: float | None = None        # support graph: break only the bonds within this of ``impact`` (None: all)


@dataclass
class EventQueue:
    """Events posted during the frame go to ``pending``; ``deliver`` makes them readable.

    A system reads ``queue.read(Type)`` for the events delivered at the last
    delivery point, so nothing it posts is seen by a system mid-iteration.
    """

    pending: dict = field(default_factory=lambda: defaultdict(list))
    delivered: dict = field(default_factory=lambda: defaultdict(list))

    def post(self, event) -> None:
        self.pending[type(event)].append(event)

    def deliver(self) -> None:
        """Swap pending into delivered (called once per frame by the loop, or per physics step)."""
        self.delivered = self.pending
        self.pending = defaultdict(list)

    def read(self, kind) -> list:
        return self.delivered.get(kind, [])

    def clear(self) -> None:
        self.pending = defaultdict(list)
        self.delivered = defaultdict(list)
