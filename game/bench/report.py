"""Table 1's report: report.md (tables, targets, the two break modes side by side) and frametime.png.

``rows`` are results.json rows (:data:`game.bench.table1.KEYS`); ``curves``
one dict per row for the plot: ``label``, ``shape``, ``method``, ``seeds``,
``mode``, ``ms`` (frame ms per frame, index = ``FrameStats.index``),
``stages`` (``(stage, first_frame, last_frame)`` over the row's break records)
and ``breaks`` (the frame index of each break's fragments appearing).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from game.bench.metrics import STRETCH, TARGETS, passes, ratio, target_results

#: the thesis's Table 1 (Unity 6, cylinder, "high-performance PC"): seeds -> (batches, tris, verts, shadow casters)
THESIS_TABLE1 = {10: (53, 6300, 7000, 24), 50: (112, 5200, 7200, 49), 100: (189, 5200, 7400, 84)}

#: target key -> its column title
TARGET_TITLES = {"hitch_ratio": "hitch", "settled_ratio": "settled", "fps_ratio_after": "FPS after",
                 "physics_ms_settled": "physics settled ms", "break_latency_ms": "latency ms"}


def fmt(v, d: int = 2) -> str:
    """A cell: '-' for a missing value, floats to ``d`` decimals."""
    if v is None:
        return "-"
    return f"{v:.{d}f}" if isinstance(v, float) else str(v)


def verdict(ok: bool | None) -> str:
    return "-" if ok is None else ("pass" if ok else "FAIL")


def _targets_text() -> str:
    parts = [f"{TARGET_TITLES[k]} {op} {limit:g}" for k, (op, limit) in TARGETS.items()]
    parts += [f"stretch {TARGET_TITLES[k]} {op} {limit:g}" for k, (op, limit) in STRETCH.items()]
    return ", ".join(parts)


def table(titles: list[str], body: list[list[str]]) -> list[str]:
    """Markdown table lines: the header, its rule and one line per list of cells."""
    return ["| " + " | ".join(titles) + " |", "|" + "---|" * len(titles)] + ["| " + " | ".join(c) + " |" for c in body]


#: the columns that name a row
CASE = ["shape", "method", "seeds", "mode", "support"]


def _case(r: dict) -> list[str]:
    return [r["shape"], r["method"], str(r["seeds"]), r["mode"],
            r.get("support", "none") + (" (baked)" if r.get("source") == "baked" else "")]


def clip_cell(r: dict) -> list[str]:
    """The row's clip as a link (``shatter bench --video``), or nothing where no row has one."""
    return [f"[{r['video']}]({r['video']})" if r.get("video") else "-"]


def main_table(rows: list[dict]) -> list[str]:
    """The Table 1 columns of every row (scene totals, frame times, break costs, release checks); with
    ``shatter bench --video`` a clip column beside the row's name links its MP4."""
    clips = any(r.get("video") for r in rows)
    cell = clip_cell if clips else (lambda r: [])
    titles = CASE + (["clip"] if clips else []) + ["fragments", "batches", "tris", "verts", "shadow casters", "ms before", "impact ms", "p99 after",
                     "max after", "FPS before", "FPS after", "fracture ms", "spawn ms", "upload ms",
                     "release max speed m/s", "below ground"]
    return table(titles, [_case(r) + cell(r) + [
        str(r["fragments"]), str(r["batches"]), str(r["triangles"]), str(r["vertices"]), str(r["shadow_casters"]),
        fmt(r["frame_ms_before"]), fmt(r["impact_frame_ms"]), fmt(r["frame_ms_p99_after"]),
        fmt(r["frame_ms_max_after"]), fmt(r["fps_before"], 0), fmt(r["fps_after"], 0), fmt(r["fracture_ms"]),
        fmt(r["spawn_ms"]), fmt(r["upload_ms"]), fmt(r["release_max_speed"], 4), str(r["below_ground"])]
        for r in rows])


def break_table(rows: list[dict]) -> list[str]:
    """The frame-rate cost of each break against the targets, one verdict per target, and the three ratios
    over the no-break shot's (the control, :func:`control_table`)."""
    order = ("hitch_ratio", "fps_ratio_after", "settled_ratio", "physics_ms_settled", "break_latency_ms")
    titles = CASE + ["hitch", "FPS after", "settled", "physics settled ms", "awake settled", "latency ms (from)",
                     "release all ms", "main-thread break ms", "work lead ms",
                     "verdicts (hitch / FPS / settled / physics / latency)",
                     "vs the no-break shot (hitch / FPS after / settled)"]
    body = []
    for r in rows:
        t = target_results(r)
        stretch = passes(r.get("hitch_ratio"), *STRETCH["hitch_ratio"])
        verdicts = [verdict(t[k]) + (" (stretch)" if k == "hitch_ratio" and stretch else "") for k in order]
        body.append(_case(r) + [
            fmt(r["hitch_ratio"]), fmt(r["fps_ratio_after"]), fmt(r["settled_ratio"]), fmt(r["physics_ms_settled"]),
            fmt(r["awake_bodies_settled"], 0), f"{fmt(r['break_latency_ms'], 1)} ({r['latency_from'] or '-'})",
            fmt(r["release_all_ms"], 1),
            fmt(r["main_thread_break_ms"], 1), fmt(r["work_lead_ms"], 1), " / ".join(verdicts),
            " / ".join(fmt(r.get(k)) for k in CONTROL_RATIOS)])
    return table(titles, body)


#: a row's ratios over its control's (game.bench.table1.AGAINST_CONTROL), in the order the report shows them
CONTROL_RATIOS = ("hitch_vs_control", "fps_after_vs_control", "settled_vs_control")


def control_table(controls: list[dict]) -> list[str]:
    """One line per shape: the same shot at the same object, which does not break
    (game.bench.table1.run_control): its ratios, by the same definitions as a break's, and its split."""
    titles = ["shape", "ms before", "ms after", "slowest frame", "at ms", "hitch", "FPS after", "settled",
              "physics settled ms", "physics before / after", "render CPU before / after", "GPU before / after",
              "slowest frame's physics / render"]
    return table(titles, [[
        c["shape"], fmt(c["frame_ms_before"]), fmt(c["frame_ms_after"]), fmt(c["frame_ms_hitch"]),
        fmt(c["hitch_at_ms"], 1), fmt(c["hitch_ratio"]), fmt(c["fps_ratio_after"]), fmt(c["settled_ratio"]),
        fmt(c["physics_ms_settled"]), f"{fmt(c['physics_ms_before'])} / {fmt(c['physics_ms_after'])}",
        f"{fmt(c['render_ms_before'])} / {fmt(c['render_ms_after'])}",
        f"{fmt(c['gpu_ms_before'])} / {fmt(c['gpu_ms_after'])}",
        f"{fmt(c['physics_ms_hitch'])} / {fmt(c['render_ms_hitch'])}"] for c in controls])


def split_table(rows: list[dict]) -> list[str]:
    """Median physics / break / render CPU / GPU / frame ms, the second before vs the 2 s after, and the
    slowest frame's own split (GPU left out there: its timer query reports a frame a few frames old)."""
    names = ("physics", "break", "render", "gpu", "frame")
    titles = CASE + [f"{n if n != 'gpu' else 'GPU'} {w}" for n in names for w in ("before", "after")]
    titles += ["slowest frame", "at ms", "its physics", "its break", "its render"]
    body = []
    for r in rows:
        cells = _case(r) + [fmt(r[f"{n}_ms_{w}"]) for n in names for w in ("before", "after")]
        cells += [fmt(r["frame_ms_hitch"]), fmt(r["hitch_at_ms"], 1)]
        cells += [fmt(r[f"{n}_ms_hitch"]) for n in ("physics", "break", "render")]
        body.append(cells)
    return table(titles, body)


def modes_table(rows: list[dict]) -> list[str]:
    """The budgeted break and the thesis's immediate one side by side, per shape x method x seeds."""
    modes = list(dict.fromkeys(r["mode"] for r in rows))
    by = {(r["shape"], r["method"], r["seeds"], _case(r)[4], r["mode"]): r for r in rows}
    cases = list(dict.fromkeys((r["shape"], r["method"], r["seeds"], _case(r)[4]) for r in rows))
    cols = [("fragments", "fragments", 0), ("hitch_ratio", "hitch", 2), ("fps_ratio_after", "FPS after", 2),
            ("settled_ratio", "settled", 2), ("break_latency_ms", "latency ms", 1),
            ("main_thread_break_ms", "break ms", 1)]
    titles = CASE[:3] + ["support"] + [f"{title} ({m})" for _k, title, _d in cols for m in modes]
    body = []
    for case in cases:
        cells = [case[0], case[1], str(case[2]), case[3]]
        for k, _title, d in cols:
            for m in modes:
                r = by.get((*case, m))
                cells.append("-" if r is None else fmt(r.get(k), d))
        body.append(cells)
    return table(titles, body)


def against_none(row: dict, rows: list[dict], key: str) -> float | None:
    """``row[key]`` over the same break's with ``support = "none"`` in ``rows`` (same shape, method, seeds,
    mode and source): what the support graph changes (issue 14: hitch <= 1.2x the graph-less break's);
    None for a row without the graph or without its counterpart."""
    if row.get("support", "none") == "none":
        return None
    same = ("shape", "method", "seeds", "mode")
    for r in rows:
        if (r.get("support", "none") == "none" and all(r[k] == row[k] for k in same)
                and r.get("source", "runtime") == row.get("source", "runtime")):
            return ratio(row.get(key), r.get(key))
    return None


def support_table(rows: list[dict]) -> list[str]:
    """The support graph's bodies, its hitch against the same break without it, and where a shot's momentum
    went (game.bench.table1.impact_momentum)."""
    titles = CASE + ["fragments", "bodies", "bodies / fragments", "islands", "bonds broken", "hitch",
                     "hitch vs none", "slowest frame vs none", "near momentum share",
                     "projectile m/s after", "fastest fragment m/s", "energy ratio"]
    return table(titles, [_case(r) + [
        str(r["fragments"]), str(r.get("bodies_created", r["fragments"])),
        fmt(ratio(r.get("bodies_created", r["fragments"]), r["fragments"])), str(r.get("islands", 0)),
        str(r.get("bonds_broken", 0)), fmt(r["hitch_ratio"]), fmt(against_none(r, rows, "hitch_ratio")),
        fmt(against_none(r, rows, "frame_ms_hitch")), fmt(r.get("near_momentum_share")),
        fmt(r.get("projectile_speed_after")), fmt(r.get("max_fragment_speed")), fmt(r.get("energy_ratio"), 3)]
        for r in rows])


def summary_lines(rows: list[dict]) -> list[str]:
    """One line per mode: how many rows meet each target, and all of them."""
    out = []
    for mode in dict.fromkeys(r["mode"] for r in rows):
        sub = [r for r in rows if r["mode"] == mode]
        results = [target_results(r) for r in sub]
        parts = []
        for k, (op, limit) in TARGETS.items():
            part = f"{TARGET_TITLES[k]} {op} {limit:g}: {sum(1 for t in results if t[k])}/{len(sub)}"
            if k in STRETCH:
                n = sum(1 for r in sub if passes(r.get(k), *STRETCH[k]))
                part += f" (stretch {STRETCH[k][0]} {STRETCH[k][1]:g}: {n}/{len(sub)})"
            parts.append(part)
        every = sum(1 for t in results if all(v is True for v in t.values()))
        out.append(f"- **{mode}**: {', '.join(parts)}; all {len(TARGETS)} targets: {every}/{len(sub)} rows")
        if any(r.get(k) is not None for r in sub for k in CONTROL_RATIOS):
            shot = [f"{TARGET_TITLES[k]} {TARGETS[k][0]} {TARGETS[k][1]:g}x the shot's: "
                    f"{sum(1 for r in sub if passes(r.get(c), *TARGETS[k]))}/{len(sub)}"
                    for k, c in zip(("hitch_ratio", "fps_ratio_after", "settled_ratio"), CONTROL_RATIOS)]
            out.append(f"- **{mode}, over the no-break shot** (not the targets' reading): {', '.join(shot)}")
    return out


ZOOM_BEFORE = 12   # frames shown before a break's first work in the zoomed view
ZOOM_AFTER = 30    # ... and after its fragments appear


def _zoom_range(rows: list[dict], impact_frame: int) -> tuple[int, int]:
    """The frames around every break of ``rows``: from the first stage to the last fragments' frame."""
    firsts = [a for c in rows for _s, a, _b in c["stages"]] + [b for c in rows for b in c["breaks"]]
    lasts = [b for c in rows for _s, _a, b in c["stages"]] + [b for c in rows for b in c["breaks"]]
    lo = min(firsts, default=impact_frame)
    hi = max(lasts, default=impact_frame)
    return lo - ZOOM_BEFORE, hi + ZOOM_AFTER


def plot_frametimes(curves: list[dict], path: Path, title: str, impact_frame: int) -> None:
    """One row of panels per shape x method (colour: seeds, line: mode): the whole run on the left; on the
    right the frames around the break, and under them one lane per run with the frames each break stage
    spans (a stage per strip of the lane) and a tick where the fragments appear."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    panels = list(dict.fromkeys((c["shape"], c["method"]) for c in curves))
    seeds = sorted({c["seeds"] for c in curves})
    # a line style per (break mode, support, source): rows of one seed count differ by these
    variants = list(dict.fromkeys(_variant(c) for c in curves))
    stage_names = list(dict.fromkeys(s for c in curves for s, _a, _b in c["stages"]))
    palette = plt.get_cmap("tab10").colors
    seed_colour = {n: palette[k % len(palette)] for k, n in enumerate(seeds)}
    stage_colour = {s: plt.get_cmap("Dark2").colors[k % 8] for k, s in enumerate(stage_names)}
    styles = ("-", "--", ":", "-.")
    lanes = max(sum(1 for c in curves if (c["shape"], c["method"]) == p) for p in panels)
    lane_h = 0.35 + 0.18 * lanes
    fig = plt.figure(figsize=(14, len(panels) * (3.6 + lane_h) + 1.2), dpi=90)
    outer = fig.add_gridspec(len(panels), 1, hspace=0.3)
    for k, panel in enumerate(panels):
        rows = [c for c in curves if (c["shape"], c["method"]) == panel]
        grid = outer[k].subgridspec(2, 2, width_ratios=[1.6, 1.0], height_ratios=[2.9, lane_h], hspace=0.06,
                                    wspace=0.12)
        full = fig.add_subplot(grid[:, 0])
        zoom = fig.add_subplot(grid[0, 1])
        lane_ax = fig.add_subplot(grid[1, 1], sharex=zoom)
        lo, hi = _zoom_range(rows, impact_frame)
        top = 1.0
        for lane, c in enumerate(rows):
            ms = np.asarray(c["ms"], dtype=np.float64)
            style = dict(lw=0.9, ls=styles[variants.index(_variant(c)) % len(styles)], color=seed_colour[c["seeds"]])
            x = np.arange(len(ms))
            full.plot(x, ms, label=f"{c['seeds']} seeds, " + ", ".join(_variant(c)), **style)
            zoom.plot(x, ms, marker=".", ms=2.5, **style)
            # the first frames (shader compilation) would flatten everything else: the axis ends above the rest
            top = max(top, float(ms[3:].max()) if len(ms) > 3 else float(ms.max()))
            h = 0.8 / max(len(stage_names), 1)
            for stage, first, last in c["stages"]:
                # each stage in a strip of its own: stages that share frames stay visible
                y = lane - 0.4 + stage_names.index(stage) * h
                lane_ax.broken_barh([(first - 0.5, last - first + 1)], (y, h), color=stage_colour[stage])
            for b in c["breaks"]:
                lane_ax.plot([b, b], [lane - 0.48, lane + 0.48], color="k", lw=1.3)
        for ax in (full, zoom):
            ax.axvline(impact_frame, color="k", ls="--", lw=0.7)
            ax.axhline(1000 / 60, color="r", ls=":", lw=0.7)
            ax.set_ylim(0, top * 1.08)
            ax.tick_params(labelsize=7)
        full.set_title(f"{panel[0]}, {panel[1]}: the whole run", fontsize=9)
        full.set_ylabel("frame ms (CPU + glFinish)", fontsize=8)
        full.set_xlabel("frame (1/60 s of simulated time each)", fontsize=7)
        full.legend(fontsize=6, ncol=2, loc="upper right")
        zoom.set_title(f"{panel[0]}, {panel[1]}: frames {lo}-{hi}, around the break", fontsize=9)
        zoom.set_xlim(lo, hi)
        zoom.tick_params(labelbottom=False)
        lane_ax.set_yticks(range(len(rows)), [f"{c['seeds']} " + " ".join(_variant(c)) for c in rows], fontsize=6)
        lane_ax.set_ylim(len(rows) - 0.5, -0.5)
        lane_ax.tick_params(axis="x", labelsize=7)
        lane_ax.grid(axis="x", lw=0.3, alpha=0.5)
    handles = [Patch(color=stage_colour[s], label=f"stage: {s}") for s in stage_names]
    handles += [Line2D([], [], color="k", lw=1.3, label="fragments appear (break record time)"),
                Line2D([], [], color="k", ls="--", lw=0.7, label="impact (scripted)"),
                Line2D([], [], color="r", ls=":", lw=0.7, label="16.7 ms (60 FPS)")]
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 5), fontsize=7)
    height = fig.get_figheight()
    fig.suptitle(title, fontsize=10, y=1 - 0.15 / height, va="top")
    fig.subplots_adjust(left=0.06, right=0.98, top=1 - 0.75 / height, bottom=1.0 / height)
    fig.savefig(path)
    plt.close(fig)


def _worker_late_text(rows: list[dict]) -> str:
    """When the budgeted rows took a worker plan: at its frame (waiting for it), or as soon as it was done."""
    # every row of a run has the key (None on the immediate rows, which have no worker)
    policies = sorted({r["worker_late"] for r in rows if r["worker_late"]})
    if policies == ["wait"]:
        return ("A worker plan was taken at the frame the cost model gave it, and waited for there if it was "
                "late (worker_late = wait): the rows' physics repeat from run to run, and the wait is in that "
                "frame's time.")
    if policies == ["defer"]:
        return ("A worker plan was taken in the first frame it was done in, before or after the frame the cost "
                "model gave it (worker_late = defer, as shatter play): no frame waits, but when the break comes "
                "depends on the machine's load, so the rows' physics differ from run to run.")
    return ""


def write_report(rows: list[dict], curves: list[dict], out: Path, size, machine: str, impact_time: float,
                 frame_delta: float, controls: list[dict] | None = None) -> None:
    """Write ``out/report.md`` and ``out/frametime.png`` (``controls``: the no-break shots, one per shape)."""
    out = Path(out)
    impact_frame = int(round(impact_time / frame_delta)) - 1
    plot_frametimes(curves, out / "frametime.png",
                    f"shatter Table 1 scenes, headless {size[0]}x{size[1]}: {machine} (frame ms = CPU + glFinish)",
                    impact_frame)
    lines = [
        "# Table 1, reproduced and extended",
        "",
        f"Machine: {machine}; renderer: headless EGL {size[0]}x{size[1]}. The projectile reaches the object at "
        f"t = {impact_time} s (the impact: the first break's physics step where recorded); frames are fixed "
        f"{frame_delta * 1000:.2f} ms steps of simulated time, timed on the CPU including glFinish. "
        "'before' = median of the second before the impact (before the break's first work where it was anticipated); "
        "'after' = 0-2 s after the impact (p99 / max after: the second after the frame the fragments appeared in); "
        "'settled' = 2-3 s after. mode: 'budgeted' spreads a break's main-thread work over frames; 'immediate' is "
        "the thesis's behaviour, every fragment a body in the impact frame. "
        + _worker_late_text(rows)
        + (" Frames were paced to 60 Hz (--pace): each slept out the rest of its 1/60 s, outside its timing, as "
           "a game locked to a 60 Hz display does; the fracture worker ran meanwhile."
           if any(r.get("paced") for r in rows) else "")
        + (" clip: the row's video, 0.5 s before the impact to 2.5 s after, with the stats overlay; recorded "
           "outside each frame's timing, but ffmpeg encodes it on the same CPU, so time a bench without --video."
           if any(r.get("video") for r in rows) else ""),
        "",
        *main_table(rows),
        "",
        "## Breaks and frame rate",
        "",
        "hitch = slowest frame from the impact (or the anticipated work's start) to 3 s after / median frame "
        "before; FPS after = median FPS 0-2 s after / median FPS before; settled = median frame 2-3 s after / "
        "median before; physics settled = median physics ms 2-3 s after; latency = simulated ms from the impact's "
        "physics step to the first fragment body; release all = ... to the last; main-thread break ms = break "
        f"work summed over every frame. Targets: {_targets_text()}.",
        "",
        *break_table(rows),
        "",
        "### Targets met",
        "",
        *summary_lines(rows),
        "",
        *(["## The same shot, nothing broken (the control)", "",
           "Per shape, the same scene and projectile at the same object, which cannot break: the frames after "
           "the impact carry only the shot (the ball's contact and bounce, the object rocking, the shadows they "
           "move). Its ratios, by the same definitions, are the floor of the break rows' on this machine and "
           "renderer: a break cannot cost less than the shot that makes it. 'vs the no-break shot' above divides "
           "a row's ratio by its shape's here.", "", *control_table(controls), ""] if controls else []),
        "## Budgeted against immediate (the thesis)",
        "",
        *modes_table(rows),
        "",
        "## Support graph and momentum",
        "",
        "support: none = every fragment a free body (the thesis), graph = bonded fragments stay one island body "
        "until damage breaks the bonds (game/support.py). Momentum columns: a separate gravity-off shot "
        "(2 kg at 20 m/s, side-on): the share of the momentum the object got that the pieces within 0.3 m of "
        "the contact carry, the projectile's speed and the fastest piece's in the frame of the swap, and the "
        "largest kinetic energy over the second after it / the projectile's (<= 1: breaking adds no energy).",
        "",
        *support_table(rows),
        "",
        "## Where the frame goes (median ms, the second before vs 0-2 s after; the slowest frame of the hitch "
        "window, when it ended after the impact, and its own split)",
        "",
        *split_table(rows),
        "",
        "## The thesis's Table 1 (Unity 6, cylinder, high-performance PC)",
        "",
        "| seeds | batches | tris | verts | shadow casters | frame-rate impact |",
        "|---|---|---|---|---|---|",
    ]
    for s, (b, t, v, c) in THESIS_TABLE1.items():
        lines.append(f"| {s} | {b} | {t} | {v} | {c} | \"No noticeable difference\" |")
    lines += ["", "## Draw calls and release", ""]
    for r in rows:
        lines.append(f"- {r['shape']}/{r['method']}/{r['seeds']}/{r['mode']}/{r.get('support', 'none')}: release max speed "
                     f"{fmt(r['release_max_speed'], 4)} m/s (target < 0.01), {r['below_ground']} below the ground (centre > 1 cm under it)")
    by: dict = {}
    for r in rows:
        by.setdefault((r["shape"], r["method"], r["mode"], r.get("support", "none")), set()).add(r["batches"])
    for (s, m, mode, sup), b in by.items():
        lines.append(f"- batches across seed counts for {s}/{m}/{mode}/{sup}: {sorted(b)} "
                     f"({'constant' if len(b) == 1 else 'NOT constant'}; Unity rose 53 -> 112 -> 189)")
    lines += ["", "![frame time](frametime.png)", ""]
    (out / "report.md").write_text("\n".join(lines))


def _variant(curve) -> tuple:
    """What tells a plot curve from the others of its seed count: break mode, then support and source where
    the row has them (``support none`` and ``runtime`` are the defaults, left out)."""
    out = (curve["mode"],)
    if curve.get("support", "none") != "none":
        out += (f"support {curve['support']}",)
    if curve.get("source", "runtime") != "runtime":
        out += (curve["source"],)
    return out
