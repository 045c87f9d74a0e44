"""World settings: frozen dataclasses, one group per system that reads them; every default is written here once.

A world's :class:`Settings` is ``world.resources.settings``. Scenarios, tests
and the command line override settings by their flat name
(``make_world(settings={"rest_despawn_s": 5})``, :meth:`Settings.with_overrides`);
a name that is no setting is a :class:`game.errors.UsageError` naming it and
the closest valid name.
"""
from __future__ import annotations

import dataclasses
import difflib
from dataclasses import dataclass, field
from typing import Any, Mapping

from .errors import UsageError


@dataclass(frozen=True)
class PhysicsSettings:
    """The Bullet world and its fixed-step clock (game.physics, game.clock)."""

    step: float = 1.0 / 240.0          # s: pybullet's fixedTimeStep and the clock step
    gravity: bool = True               # Y-up gravity on or off
    solver_iterations: int = 20        # pybullet numSolverIterations
    max_steps: int = 8                 # physics steps per frame at most (time beyond is dropped)
    max_delta: float = 0.25            # s: a longer frame delta (a stall) is clamped to this
    # m: rolling resistance of spheres (projectiles): Bullet's rolling and spinning friction, a torque of this
    # times the normal force (times the other body's friction). A spent ball on the ground then stops like one
    # on grass (from 3 m/s in about 1.5 s at 0.02) instead of rolling, or spinning in place, for tens of
    # seconds, through a settled pile, keeping its shadow moving and the pile's neighbours awake
    rolling_friction: float = 0.02


BREAK_MODES = ("budgeted", "immediate")
WORKER_LATE = ("wait", "defer")


@dataclass(frozen=True)
class DestructionSettings:
    """Break detection, breaking, fragment colliders and the ghost filter (game/systems/, game/colliders.py)."""

    # break detection
    break_grace_s: float = 0.1             # contacts in the first 0.1 s of a body's life (settling) never break it
    subtract_weight: bool = True           # contact impulse counts only above the body's own weight support
    contact_baseline_decay: float = 0.97   # per step: how fast a resting pair's impulse baseline forgets
    # breaking
    fracture_budget_ms: float | None = 50.0  # estimated fracture cost above this: fewer seeds, or refused (None: no
                                             # budget); in the worker process never refused (it costs no frame)
    # "budgeted": a break's main-thread work is spread over frames within break_budget_ms, the fragments
    # waiting as parked bodies until they replace the object in one step; "immediate": the thesis's
    # behaviour, every fragment a body in the frame of the impact
    break_mode: str = "budgeted"
    break_budget_ms: float = 4.0           # main-thread break work per frame, all breaks together (budgeted mode)
    worker_frames: int = 2                 # a fracture sent to the worker is taken this many frames later (waiting
                                           # if it is not done: the same frame every run, so results are repeatable)
    worker_timeout_s: float = 2.0          # a worker fracture not back this long after it is due: the object stays intact
    worker_late: str = "wait"              # "wait": a worker fracture is taken at its due frame, waiting for it
                                           # there if not done (repeatable runs: scenarios, tests); "defer": in the
                                           # first frame it is done in, before or after that frame (no frame waits:
                                           # play, the Table 1 benchmark)
    impact_transfer: bool = True           # a projectile's impulse goes to the pieces it hits (game/impact.py) ...
    impact_min_mass_ratio: float = 3.0     # ... the struck one and its nearest neighbours until they weigh this
                                           #     many times the projectile
    impact_restitution: float = 0.1        # ... in a collision with this restitution
    impact_radius_m: float = 0.2           # free fragments whose surface is this near the contact: the crater's ...
    impact_ejecta_share: float = 0.5       # ... thrown out with this share of the energy the collision dissipates
    impact_ejecta_spread: float = 0.5      # ... along the shot's reverse plus this much of the way out from its line
    anticipate: bool = True                # start the break of what a flying projectile is about to hit
    anticipate_s: float = 0.5              # ... looking this far ahead along its path
    # colliders
    hull_shrink_m: float = 0.003           # every fragment collider piece is inset by this much (m) ...
    hull_shrink_min_scale: float = 0.25    # ... but never scaled below this factor
    collider_pieces: int = 32              # non-convex fragments: compound of at most this many convex pieces
    # ... or one hull where it has at most this fraction more volume than the fragment. 0: never. Fewer,
    # looser pieces (0.02, or 6 pieces) overlap siblings, which then stay ghosts and sink 12-20 cm into
    # each other in a resting pile (tests/test_destruction.py::test_fragments_collide_with_each_other...)
    collider_convex_tolerance: float = 0.0
    # ghost filter
    ghost_siblings: bool = True            # siblings of one break ignore each other while their hulls overlap
    ghost_check_s: float = 0.05            # each ghost is re-tested once in this long, a share each frame (s)
    ghost_pairs_per_frame: int = 32        # collider tests a frame for that, all groups (~15-100 us each)

    def __post_init__(self):
        if self.break_mode not in BREAK_MODES:
            raise UsageError(f"break_mode must be one of {', '.join(BREAK_MODES)}, got {self.break_mode!r}")
        if self.worker_late not in WORKER_LATE:
            raise UsageError(f"worker_late must be one of {', '.join(WORKER_LATE)}, got {self.worker_late!r}")
        if not self.break_budget_ms > 0:
            raise UsageError(f"break_budget_ms must be > 0, got {self.break_budget_ms!r}")
        # game/impact.py adds no energy only within these ranges
        for name in ("impact_restitution", "impact_ejecta_share"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise UsageError(f"{name} must be in [0, 1], got {getattr(self, name)!r}")
        for name in ("impact_min_mass_ratio", "impact_radius_m", "impact_ejecta_spread"):
            if not getattr(self, name) >= 0.0:
                raise UsageError(f"{name} must be >= 0, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class CleanupSettings:
    """What the cleanup system despawns (game/systems/cleanup.py)."""

    rest_speed: float = 0.05                     # m/s: below this (and rest_angular) a fragment counts as at rest
    rest_angular: float = 0.5                    # rad/s
    rest_despawn_s: float | None = 10.0          # fragments at rest longer than this are despawned (None: never)
    kill_y: float = -10.0                        # bodies whose centre falls below this are despawned
    kill_distance: float = 500.0                 # ... or farther than this from the origin
    projectile_lifetime_s: float | None = 20.0   # projectiles are despawned after this (None: never)


@dataclass(frozen=True)
class SleepSettings:
    """When settled bodies are frozen (game/systems/sleep.py) and what thaws them (game/systems/wake.py).

    Bullet puts an island to sleep only after 2 s with every member below 0.8 m/s
    (a hard-coded timer), and only the whole island, so one rocking piece keeps a
    pile awake for seconds; like Jolt (0.5 s) and PhysX (0.4 s wake counter), but
    per body, the game freezes settled bodies sooner itself.
    """

    sleep: bool = True                     # the game's sleep policy on or off (Bullet's own stays either way)
    sleep_after_s: float = 0.3             # at rest this long: frozen (static until something is about to touch it)
    sleep_speed: float = 0.12              # m/s: "at rest" below this (faster bodies thaw what they reach) ...
    sleep_angular: float = 0.6             # ... and this (rad/s)
    wake_speed: float = 0.5                # m/s: a moving body this fast thaws every frozen body it reaches
                                           # (slower: only those above it, which may rest on it)
    # Debris settles: a fragment's "at rest" limits grow linearly with its age (s since its break), from
    # sleep_speed/sleep_angular at settle_start_s to settle_speed/settle_angular at settle_end_s, so the
    # last pieces still tipping or rocking on a pile stop rather than keep it in the solver for seconds
    settle_start_s: float = 0.5
    settle_end_s: float = 1.5
    settle_speed: float = 0.5              # m/s
    settle_angular: float = 3.5            # rad/s


#: Settings attribute -> its group class; flat setting names are unique across groups.
GROUPS = {"physics": PhysicsSettings, "destruction": DestructionSettings, "cleanup": CleanupSettings,
          "sleep": SleepSettings}


def _group_of() -> dict[str, str]:
    out: dict[str, str] = {}
    for group, cls in GROUPS.items():
        for f in dataclasses.fields(cls):
            if f.name in out:
                raise TypeError(f"setting {f.name!r} is in both {out[f.name]} and {group}")
            out[f.name] = group
    return out


#: flat setting name -> the group that holds it
GROUP_OF = _group_of()


@dataclass(frozen=True)
class Settings:
    physics: PhysicsSettings = field(default_factory=PhysicsSettings)
    destruction: DestructionSettings = field(default_factory=DestructionSettings)
    cleanup: CleanupSettings = field(default_factory=CleanupSettings)
    sleep: SleepSettings = field(default_factory=SleepSettings)

    def with_overrides(self, overrides: Mapping[str, Any] | None = None, **more) -> Settings:
        """A copy with settings replaced by flat name: ``s.with_overrides(rest_despawn_s=5)``."""
        values = {**(overrides or {}), **more}
        per_group: dict[str, dict] = {}
        for name, value in values.items():
            group = GROUP_OF.get(name)
            if group is None:
                close = difflib.get_close_matches(name, list(GROUP_OF), n=1, cutoff=0.5)
                hint = f"; did you mean '{close[0]}'?" if close else f"; valid settings: {', '.join(GROUP_OF)}"
                raise UsageError(f"unknown setting '{name}'{hint}")
            per_group.setdefault(group, {})[name] = value
        return dataclasses.replace(self, **{g: dataclasses.replace(getattr(self, g), **kv)
                                            for g, kv in per_group.items()})

    def as_dict(self) -> dict[str, Any]:
        """Every setting by flat name."""
        return {name: getattr(getattr(self, group), name) for name, group in GROUP_OF.items()}
