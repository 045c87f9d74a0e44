"""What the benchmarks measure around a break, as pure functions of recorded data.

Inputs are the per-frame :class:`game.stats.FrameStats` the loop returns and
the :class:`game.stats.BreakRecord` s of ``world.resources.breaks`` (any
objects with those attributes will do). Nothing here runs the engine or reads
a clock, so the tests feed hand-made series with known answers.

Frames and windows
------------------
A frame is placed at ``FrameStats.time``, the simulated time at the end of its
physics steps; a frame covers the steps up to and including that time. A
window ``[lo, hi)`` relative to an origin holds the frames whose time minus the
origin is ``>= lo`` and ``< hi`` (so the frame holding the impact step is the
first frame of every "after" window, offset 0 to one frame).

- *impact*: the first break record's ``impact_time`` (the physics step whose
  contact broke it), else the scripted time the projectile reaches the object.
- *work start*: the impact, or earlier where a break's work began before it
  (``started_time``, or the first frame in ``stage_frames``: an anticipated
  break). The baseline must not contain the work it is the baseline for.
- *before*: the second before the work start (the second before the impact
  for every break that is not anticipated).
- *hitch window*: from the work start to 3 s after the impact.
- *after*: 0 to 2 s after the impact; *settled*: 2 to 3 s after it.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

EPS = 1e-6                 # s: frame times are sums of 1/240 s steps, compared with a tolerance
BEFORE_S = 1.0             # the baseline: this long before the work start
HITCH_S = 3.0              # the slowest frame is looked for up to this long after the impact
AFTER_S = (0.0, 2.0)       # "after" window, s from the impact
SETTLED_S = (2.0, 3.0)     # "settled" window, s from the impact

#: key -> (comparison, limit): the targets of issue 13 ("Breaks that cost no frame rate")
TARGETS = {
    "hitch_ratio": ("<=", 1.5),
    "settled_ratio": ("<=", 1.2),
    "fps_ratio_after": (">=", 0.8),
    "physics_ms_settled": ("<=", 1.0),
    "break_latency_ms": ("<=", 33.0),
}
#: the stretch goals beside them
STRETCH = {"hitch_ratio": ("<=", 1.2)}
#: stages of a record's ``stage_frames`` after which its last fragment body exists (if later than its time)
RELEASE_STAGES = ("release", "swap")

#: FrameStats fields whose medians are reported for the second before and the 2 s after ("the split")
SPLIT_FIELDS = ("physics_ms", "break_ms", "render_ms", "gpu_ms")

#: every key :func:`row_metrics` returns, in this order
ROW_KEYS = ("hitch_ratio", "fps_ratio_after", "settled_ratio", "physics_ms_settled", "awake_bodies_settled",
            "break_latency_ms", "release_all_ms", "latency_from", "main_thread_break_ms", "frame_ms_hitch",
            "hitch_at_ms", "physics_ms_hitch", "break_ms_hitch", "render_ms_hitch", "work_lead_ms", "frame_ms_after",
            "physics_ms_before", "physics_ms_after", "break_ms_before", "break_ms_after", "render_ms_before",
            "render_ms_after", "gpu_ms_before", "gpu_ms_after")


def median(values) -> float | None:
    """Median of the finite values, None when there are none."""
    a = np.asarray([v for v in values if v is not None], dtype=np.float64)
    a = a[np.isfinite(a)]
    return float(np.median(a)) if a.size else None


def ratio(num: float | None, den: float | None) -> float | None:
    """``num / den``, None when either is missing or ``den`` is not positive."""
    if num is None or den is None or not den > 0:
        return None
    return float(num) / float(den)


def frame_times(frames) -> np.ndarray:
    """Each frame's simulated end time (s)."""
    return np.asarray([f.time for f in frames], dtype=np.float64)


def window(times, origin: float, lo: float, hi: float) -> np.ndarray:
    """Mask of the frames whose time minus ``origin`` lies in ``[lo, hi)``."""
    off = np.asarray(times, dtype=np.float64) - origin
    return (off >= lo - EPS) & (off < hi - EPS)


def break_series(frames) -> np.ndarray:
    """Main-thread break ms per frame: ``FrameStats.break_ms``, or, where that is 0 in every
    frame (a pipeline that does not fill it), the breaking system's time ``system_ms["breaking"]``."""
    a = np.asarray([f.break_ms for f in frames], dtype=np.float64)
    if not np.any(a):
        a = np.asarray([f.system_ms.get("breaking", 0.0) for f in frames], dtype=np.float64)
    return a


def awake_series(frames) -> np.ndarray | None:
    """``FrameStats.awake_bodies`` per frame, None where it is never filled in.

    A scene with bodies in which none is ever awake is a pipeline that does not
    count them (a projectile in flight is always awake), not a sleeping scene.
    """
    a = np.asarray([f.awake_bodies for f in frames], dtype=np.float64)
    bodies = max((f.bodies for f in frames), default=0)
    if bodies > 0 and not np.any(a):
        return None
    return a


def impact_of(breaks: Sequence, default: float) -> float:
    """The impact: the first break's ``impact_time`` where it has one, else ``default`` (the scripted time)."""
    first = min(breaks, key=lambda r: r.time, default=None)
    if first is not None and first.impact_time is not None:
        return float(first.impact_time)
    return float(default)


def frame_time_of(frames, index: int) -> float | None:
    """Simulated end time of the frame with ``FrameStats.index == index`` (None if not recorded)."""
    for f in frames:
        if f.index == index:
            return float(f.time)
    return None


def work_start(frames, breaks: Sequence, impact: float) -> float:
    """When the first break work began: the earliest ``started_time`` or first ``stage_frames`` frame,
    where that is before ``impact``; else ``impact``."""
    start = float(impact)
    for r in breaks:
        if r.started_time is not None:
            start = min(start, float(r.started_time))
        for span in (r.stage_frames or {}).values():
            t = frame_time_of(frames, int(span[0]))
            if t is not None:
                start = min(start, t)
    return start


def hitch_metrics(frames, breaks: Sequence, impact: float, ms=None) -> dict:
    """Frame-rate cost of a break: ratios to the second before and the split of the frame.

    Parameters
    ----------
    frames : sequence of FrameStats
        Every frame of the run, in order.
    breaks : sequence of BreakRecord
        The run's breaks (only their work start matters here).
    impact : float
        Simulated time of the impact (:func:`impact_of`).
    ms : sequence of float, optional
        The frame time to judge, one per frame (the benchmarks: CPU time plus
        ``glFinish``); default ``FrameStats.frame_ms``.

    Returns
    -------
    dict
        ``hitch_ratio`` (slowest frame of the hitch window / median frame before),
        ``fps_ratio_after`` (median FPS after / median FPS before),
        ``settled_ratio`` (median frame settled / median before),
        ``physics_ms_settled`` and ``awake_bodies_settled`` (medians over the
        settled window; the latter None where awake bodies are not counted),
        ``frame_ms_before`` / ``frame_ms_after`` / ``frame_ms_hitch`` (median
        before, median after, the slowest of the hitch window), ``hitch_at_ms``
        (when the slowest frame ended, simulated ms after the impact) and its
        own ``{physics,break,render}_ms_hitch``, ``work_lead_ms`` (how long
        before the impact the work began, simulated ms) and the split
        ``{physics,break,render,gpu}_ms_{before,after}`` (medians).
        A value that cannot be computed (an empty window) is None.
    """
    times = frame_times(frames)
    ms = np.asarray([f.frame_ms for f in frames] if ms is None else ms, dtype=np.float64)
    start = work_start(frames, breaks, impact)
    before = window(times, start, -BEFORE_S, 0.0)
    after = window(times, impact, *AFTER_S)
    settled = window(times, impact, *SETTLED_S)
    hitch = window(times, start, 0.0, impact - start + HITCH_S)
    base = median(ms[before])
    worst = int(np.flatnonzero(hitch)[np.argmax(ms[hitch])]) if hitch.any() else None
    slowest = None if worst is None else float(ms[worst])
    fps_before = median(1000.0 / ms[before & (ms > 0)])
    fps_after = median(1000.0 / ms[after & (ms > 0)])
    awake = awake_series(frames)
    out = {
        "hitch_ratio": ratio(slowest, base),
        "fps_ratio_after": ratio(fps_after, fps_before),
        "settled_ratio": ratio(median(ms[settled]), base),
        "physics_ms_settled": median(np.asarray([f.physics_ms for f in frames])[settled]),
        "awake_bodies_settled": None if awake is None else median(awake[settled]),
        "frame_ms_before": base,
        "frame_ms_after": median(ms[after]),
        "frame_ms_hitch": slowest,
        "hitch_at_ms": None if worst is None else round((times[worst] - impact) * 1000.0, 3),
        "work_lead_ms": round((impact - start) * 1000.0, 3),
    }
    series = {"break_ms": break_series(frames)}
    # the slowest frame's own split: what made it slow
    for name in ("physics_ms", "break_ms", "render_ms"):
        a = series.get(name)
        out[f"{name[:-3]}_ms_hitch"] = None if worst is None else float(
            a[worst] if a is not None else getattr(frames[worst], name))
    for name in SPLIT_FIELDS:
        a = series.get(name)
        if a is None:
            a = np.asarray([np.nan if getattr(f, name) is None else getattr(f, name) for f in frames], np.float64)
        out[f"{name}_before"] = median(a[before])
        out[f"{name}_after"] = median(a[after])
    return out


def _reference(r, impact: float | None) -> tuple[float, str]:
    """The impact a record's latency counts from, and which it is: its impact step, else its request,
    else ``impact`` (the scripted impact), else its own time."""
    for t, name in ((r.impact_time, "impact_time"), (r.requested_time, "requested_time"), (impact, "scripted")):
        if t is not None:
            return float(t), name
    return float(r.time), "time"


def _release_end(r, frames) -> float:
    """When a record's last fragment body existed: its time, or the end of a later release stage."""
    end = float(r.time)
    for stage in RELEASE_STAGES:
        span = (r.stage_frames or {}).get(stage)
        if span is not None:
            t = frame_time_of(frames, int(span[1]))
            if t is not None:
                end = max(end, t)
    return end


def latency_metrics(breaks: Sequence, frames=(), impact: float | None = None) -> dict:
    """How long the fragments took to appear after the impact, in simulated ms.

    ``break_latency_ms``: for the first break (earliest ``time``), from its
    impact step (``impact_time``, else ``requested_time``, else ``impact``, the
    scripted impact, else its own time) to its first fragment body
    (``time``). ``release_all_ms``: the largest, over the breaks, from that
    reference to the last fragment body (``time``, or the last frame of a
    ``release`` / ``swap`` stage where it ends later). ``latency_from``: which
    reference the first break's latency counts from (``impact_time``,
    ``requested_time``, ``scripted`` or ``time``). All None without breaks.
    """
    if not breaks:
        return {"break_latency_ms": None, "release_all_ms": None, "latency_from": None}
    first = min(breaks, key=lambda r: r.time)
    ref, name = _reference(first, impact)
    # rounded to the microsecond: differences of sums of 1/240 s steps leave 1e-12 of noise
    return {
        "break_latency_ms": round((float(first.time) - ref) * 1000.0, 3),
        "release_all_ms": round(max((_release_end(r, frames) - _reference(r, impact)[0]) * 1000.0 for r in breaks), 3),
        "latency_from": name,
    }


def main_thread_break_ms(frames) -> float:
    """Break work on the main thread over the whole run (ms): the sum of :func:`break_series`."""
    return float(break_series(frames).sum())


def row_metrics(frames, breaks: Sequence, impact: float, ms=None) -> dict:
    """Every metric of :data:`ROW_KEYS` (plus ``frame_ms_before``) for one benchmark row."""
    out = hitch_metrics(frames, breaks, impact, ms)
    out.update(latency_metrics(breaks, frames, impact))
    out["main_thread_break_ms"] = main_thread_break_ms(frames)
    return out


def passes(value, op: str, limit: float) -> bool | None:
    """Whether ``value op limit`` holds; None where the value is missing."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return None
    return bool(value <= limit) if op == "<=" else bool(value >= limit)


def target_results(row: dict, targets: dict = TARGETS) -> dict:
    """Key -> True (met) / False (missed) / None (not measured) for each target."""
    return {k: passes(row.get(k), op, limit) for k, (op, limit) in targets.items()}


def settle_index(awake, tolerance: float) -> int:
    """First index after which the awake count never again exceeds its final value + ``tolerance``."""
    a = np.asarray(awake, dtype=np.float64)
    if not a.size:
        return 0
    above = np.nonzero(a > a[-1] + tolerance)[0]
    return int(above[-1] + 1) if above.size else 0


def phase_metrics(times, physics_ms, frame_ms, awake=None, fall_s: float = 1.5, min_settled_s: float = 0.5,
                  last_s: float = 1.0) -> dict:
    """Physics cost of a pile of bodies while it falls and once it has settled.

    Parameters
    ----------
    times : sequence of float
        Simulated seconds since the bodies were dropped, one per counted frame.
    physics_ms, frame_ms : sequence of float
        The physics system's ms and the whole frame's ms, per frame.
    awake : sequence of int, optional
        Awake (moving) bodies per frame; None (or never non-zero) where not counted.
    fall_s : float
        The falling phase: the frames before this time.
    min_settled_s : float
        A settled phase shorter than this does not count as reached.
    last_s : float
        Where the settled phase is not reached or awake bodies are not counted,
        it is the last ``last_s`` seconds instead.

    Returns
    -------
    dict
        ``physics_ms_falling``, ``physics_ms_settled``, ``frame_ms_falling``,
        ``frame_ms_settled``, ``awake_bodies_falling``, ``awake_bodies_settled``
        (medians; the awake ones None where not counted), ``settled_physics_ratio``
        (settled / falling physics ms), ``settled_from_s`` (where the settled
        phase begins) and ``settled_reached`` (True: the awake count stopped
        falling at least ``min_settled_s`` before the end; None: not counted).
        The settled phase begins at the later of ``fall_s`` and the frame after
        which the awake count never again exceeds its final value by more than
        2 % of its peak (at least 2 bodies).
    """
    t = np.asarray(times, dtype=np.float64)
    phys = np.asarray(physics_ms, dtype=np.float64)
    fr = np.asarray(frame_ms, dtype=np.float64)
    a = None if awake is None else np.asarray(awake, dtype=np.float64)
    if a is not None and not np.any(a):
        a = None
    falling = t < fall_s - EPS
    fall_end = int(np.count_nonzero(falling))
    last = int(np.searchsorted(t, t[-1] - last_s + EPS)) if t.size else 0
    reached = None
    start = last
    if a is not None:
        settle = max(settle_index(a, max(2.0, 0.02 * float(a.max()))), fall_end)
        reached = bool(t.size and settle < t.size and t[-1] - t[settle] >= min_settled_s - EPS)
        if reached:
            start = settle
    settled = np.zeros(t.size, bool)
    settled[start:] = True
    pf, ps = median(phys[falling]), median(phys[settled])
    return {
        "physics_ms_falling": pf,
        "physics_ms_settled": ps,
        "settled_physics_ratio": ratio(ps, pf),
        "frame_ms_falling": median(fr[falling]),
        "frame_ms_settled": median(fr[settled]),
        "awake_bodies_falling": None if a is None else median(a[falling]),
        "awake_bodies_settled": None if a is None else median(a[settled]),
        "settled_from_s": float(t[start]) if start < t.size else None,
        "settled_reached": reached,
    }
