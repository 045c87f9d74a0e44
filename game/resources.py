"""The world's shared singletons (:class:`Resources`) and the state systems keep between frames.

``world.resources`` is one :class:`Resources`: typed fields, no string keys.
Every system that keeps state from one frame to the next owns one state
object here with a ``reset()``; :meth:`Resources.reset` (called by
``game.scene.reset``) resets them all.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .physics import GHOST_BITS
from .settings import Settings
from .stats import BreakRecord, StatsLog

if TYPE_CHECKING:
    from .clock import FixedClock
    from .loop import Frame
    from .physics import Physics


@dataclass
class SystemState:
    """Base of the per-system state objects: ``reset()`` puts every field back to its default."""

    def reset(self) -> None:
        for f in dataclasses.fields(self):
            setattr(self, f.name, f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default)


@dataclass
class ScriptState(SystemState):
    """game/systems/script.py: ``(time, action)`` entries not run yet (action: ``f(world)`` or an event)."""

    schedule: list[tuple[float, Any]] = field(default_factory=list)

    def add(self, time: float, action) -> None:
        """Schedule ``action`` (a callable ``f(world)`` or an event to post) at simulated ``time``."""
        self.schedule.append((float(time), action))


@dataclass
class DetectionState(SystemState):
    """game/systems/break_detection.py: per contact pair ``(entity, other body's entity or -1)`` the
    decaying peak impulse that counts as that pair's resting load."""

    baseline: dict[tuple[int, int], float] = field(default_factory=dict)


@dataclass
class PendingBreak:
    """A break decided by break detection, carried out by breaking in the same frame."""

    entity: int
    impact: np.ndarray | None      # (3,) world point
    impulse: float
    reason: str
    impact_time: float | None = None   # simulated s of the physics step of the contact (None: a request)
    hit_by: int | None = None          # the projectile entity whose contact broke it (None: none)
    radius: float | None = None        # a request's bond-breaking radius (support graph; None: every bond)


@dataclass
class BreakingState(SystemState):
    """game/systems/breaking.py."""

    pending: list[PendingBreak] = field(default_factory=list)  # filled by break detection, drained by breaking
    jobs: list = field(default_factory=list)                      # game.break_jobs.BreakJob, oldest first
    looked_at: set[int] = field(default_factory=set)              # projectiles whose path was ray-tested
    break_count: int = 0                                          # breaks so far (FragmentOf.break_id)
    budget_warned: set[int] = field(default_factory=set)          # entities whose refused fracture was logged


@dataclass
class SleepState(SystemState):
    """game/systems/sleep.py: entity -> simulated s since which it has been calm; the last round's time."""

    calm_since: dict[int, float] = field(default_factory=dict)
    last_try: float = float("-inf")
    radius: dict[int, float] = field(default_factory=dict)   # entity -> farthest vertex from its centre of mass (m)


@dataclass
class GhostGroup:
    """The fragments of one break that ignore each other (one collision-filter bit)."""

    members: set[int]
    next_check: float      # simulated s: when every member is tested at once (a new group; inf after that)
    born: float            # simulated s: when the group was made (the oldest is shared when bits run out)
    offset: int = 0        # whose turn it is next (members in entity order; each frame decides a share)
    partner: dict = field(default_factory=dict)   # member -> the sibling it overlapped when last decided
    seen: dict = field(default_factory=dict)      # member -> simulated s when a test last found it overlapping


@dataclass
class GhostState(SystemState):
    """game/systems/ghosts.py: ghost bit -> its group."""

    groups: dict[int, GhostGroup] = field(default_factory=dict)

    def free_bit(self) -> int:
        """A ghost bit for a new group; when every bit is in use, the oldest group's (the groups share it)."""
        for b in GHOST_BITS:
            if b not in self.groups:
                return b
        return min(self.groups, key=lambda b: self.groups[b].born)

    def bit_for(self, entity: int) -> int:
        """The ghost bit for the fragments of ``entity``'s break: the bit of the group ``entity`` is still a
        ghost in, or a free one (:meth:`free_bit`). Its pieces lie where it lay, so they overlap the
        siblings it overlaps: with a bit of their own they collided with those (an island of the surface
        method split into pieces up to 5 cm deep in its old siblings, and the pile never came to rest)."""
        for b, grp in self.groups.items():
            if entity in grp.members:
                return b
        return self.free_bit()

    def add(self, bit: int, members: set[int], now: float) -> None:
        """Register a break's fragments under ``bit``; the ghosts system tests them first in the next frame."""
        grp = self.groups.get(bit)
        if grp is None:
            grp = self.groups[bit] = GhostGroup(members=set(), next_check=now, born=now)
        grp.members |= members
        grp.next_check = now


@dataclass
class Resources:
    """Shared singletons of one world. ``make_world`` fills the engine fields."""

    physics: Physics | None = None
    clock: FixedClock | None = None
    renderer: Any = None                      # game.render.Renderer or None (physics only)
    camera: Any = None                        # game.render.Camera; the render system draws only with one
    settings: Settings = field(default_factory=Settings)
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))  # fracture seeds
    stats: StatsLog = field(default_factory=StatsLog)
    breaks: list[BreakRecord] = field(default_factory=list)    # every break of the world's life
    body_entity: dict[int, int] = field(default_factory=dict)  # pybullet body id -> entity
    frame: Frame | None = None                # the frame being run (or the last one)
    render_stats: dict | None = None          # the render system's numbers of the last frame
    frame_stats: Any = None                   # where set, the render system writes its numbers here too
    render_failed: bool = False               # the render system could not be imported: frames run undrawn
    worker: Any = None                        # game.fracture_worker.FractureWorker, or None: fracture in-thread
    # state systems keep between frames (reset by reset())
    script: ScriptState = field(default_factory=ScriptState)
    detection: DetectionState = field(default_factory=DetectionState)
    breaking: BreakingState = field(default_factory=BreakingState)
    sleep: SleepState = field(default_factory=SleepState)
    ghosts: GhostState = field(default_factory=GhostState)

    def reset(self) -> None:
        """Forget what systems keep between frames (an empty world starts over); records and engines stay."""
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, SystemState):
                value.reset()
        self.body_entity.clear()


__all__ = ["Resources", "SystemState", "ScriptState", "DetectionState", "PendingBreak", "BreakingState", "SleepState",
           "GhostGroup", "GhostState"]
