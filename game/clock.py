"""Fixed-step clock: accumulator, clamped frame delta, capped steps, interpolation fraction."""
from __future__ import annotations

from dataclasses import dataclass

from .settings import PhysicsSettings


@dataclass
class FixedClock:
    """Turns variable frame deltas into a whole number of fixed physics steps.

    Parameters
    ----------
    step : float
        Physics step in seconds (pybullet's ``fixedTimeStep`` is set to the same value).
    max_delta : float
        A frame delta larger than this (a stall, a breakpoint) is clamped to it.
    max_steps : int
        At most this many steps per frame; time beyond it is dropped, so a slow
        frame cannot make the next one slower (no spiral of death).
    """

    step: float = PhysicsSettings.step
    max_delta: float = PhysicsSettings.max_delta
    max_steps: int = PhysicsSettings.max_steps
    accumulator: float = 0.0
    time: float = 0.0          # simulated seconds advanced so far
    steps_total: int = 0
    dropped: float = 0.0       # simulated time discarded by clamping and capping

    def advance(self, delta: float) -> int:
        """Add one frame's wall-clock ``delta`` (s); return the physics steps to run now."""
        if delta < 0:
            raise ValueError(f"frame delta must be >= 0, got {delta}")
        if delta > self.max_delta:
            self.dropped += delta - self.max_delta
            delta = self.max_delta
        self.accumulator += delta
        # A tiny epsilon keeps 1/60 s from counting as 3.9999 steps of 1/240 s.
        n = int((self.accumulator + 1e-9 * self.step) // self.step)
        if n > self.max_steps:
            self.dropped += (n - self.max_steps) * self.step
            self.accumulator -= (n - self.max_steps) * self.step
            n = self.max_steps
        self.accumulator -= n * self.step
        if self.accumulator < 0.0:
            self.accumulator = 0.0
        self.time += n * self.step
        self.steps_total += n
        return n

    @property
    def alpha(self) -> float:
        """Interpolation fraction in [0, 1): how far render time is past the last physics step."""
        return min(self.accumulator / self.step, 1.0 - 1e-12)
