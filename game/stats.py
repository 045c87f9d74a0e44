"""Per-frame statistics and break records.

The loop fills a :class:`FrameStats` every frame (``frame.stats``), appends it
to ``world.resources.stats`` (a :class:`StatsLog`) and the breaking system
appends one :class:`BreakRecord` per break to both ``world.resources.breaks``
and the frame's ``breaks`` list. The render system fills ``render_ms``'s GPU
side: ``gpu_ms``, ``batches``, ``triangles``, ``vertices`` and ``shadow_casters``.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field


@dataclass
class BreakRecord:
    """One break, appended when its fragments replace the intact object.

    The ``*_ms`` work figures are main-thread wall time summed over every frame
    the break spanned (a fracture run in the worker process costs the main
    thread only its submission and the wait, if any, for its result).
    """

    time: float            # simulated seconds when the fragments replaced the object
    object: str            # name (or "entity <id>") of the broken object
    fragments: int         # fragments the new bodies are made of (an island's split: its members)
    fracture_ms: float     # fracture + validation + colliders on the main thread (or the wait for the worker)
    spawn_ms: float        # physics bodies + entities
    upload_ms: float       # renderer.add_meshes (0 without a renderer)
    entity: int = -1
    method: str = ""
    seeds: int = 0
    impact_time: float | None = None   # simulated s of the physics step whose contact broke it (None: scripted)
    requested_time: float | None = None  # simulated s when the break was decided (detection / request)
    started_time: float | None = None  # simulated s when its work began (earlier when anticipated)
    worker_ms: float = 0.0             # fracture time inside the worker process (0: fractured on the main thread)
    frames: int = 1                    # frames over which its main-thread work ran
    stage_frames: dict = field(default_factory=dict)  # stage -> [first, last] frame index of its work
    stage_ms: dict = field(default_factory=dict)      # stage -> main-thread ms over all its frames
    anticipated: bool = False          # fractured before the impact (a projectile on its way)
    bodies_created: int = -1           # bodies that replaced the object (-1: not counted, = fragments)
    islands: int = 0                   # ... of which islands of bonded fragments (game/support.py)
    bonds_broken: int = 0              # bonds the break broke (support graph)
    island: bool = False               # an island split again (no fracture ran)
    baked: bool = False                # a baked fracture's fragments (no fracture ran)


@dataclass
class FrameStats:
    index: int = 0
    time: float = 0.0            # simulated seconds at the end of the frame
    delta: float = 0.0           # wall-clock frame delta fed to the clock
    steps: int = 0
    frame_ms: float = 0.0        # all systems
    physics_ms: float = 0.0      # the physics system
    systems_ms: float = 0.0      # every system but physics and render
    render_ms: float = 0.0       # the render system (CPU side)
    gpu_ms: float = 0.0
    batches: int = 0
    triangles: int = 0
    vertices: int = 0
    shadow_casters: int = 0
    bodies: int = 0              # pybullet dynamic bodies after the frame
    awake_bodies: int = 0        # ... of which moving (a sleeping body's velocity is exactly zero)
    frozen_bodies: int = 0       # ... of which frozen (game/systems/sleep.py: static until something reaches them)
    break_ms: float = 0.0        # main-thread break work this frame (anticipation, fracture, bodies, upload, swap)
    fragments: int = 0           # live fragment entities after the frame
    errors: int = 0              # systems that failed this frame
    breaks: list = field(default_factory=list)
    system_ms: dict = field(default_factory=dict)


class StatsLog:
    """Ring buffer of the most recent frame stats (bounded, so a long session does not grow).

    One minute at 60 FPS by default; the scenario runner and the benchmarks keep
    their own full per-frame series.
    """

    def __init__(self, maxlen: int = 3600):
        self.frames: deque[FrameStats] = deque(maxlen=maxlen)

    @property
    def last(self) -> FrameStats | None:
        return self.frames[-1] if self.frames else None

    def append(self, fs: FrameStats) -> None:
        self.frames.append(fs)

    def clear(self) -> None:
        self.frames.clear()
