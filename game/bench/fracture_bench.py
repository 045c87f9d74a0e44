"""`shatter bench --fracture-only`: median fracture time per (shape, method, seeds).

Numbers per row, all medians over ``repeat`` runs with seeds 0..repeat-1:

* ``ms_game`` (the headline): what a game pays in the break frame, from a mesh
  whose preparation was done at load (``fracture.precompute``, as
  ``game.scene.spawn_body`` does): ``fracture_mesh`` plus every fragment's
  vertex/face arrays (``Fragment.arrays()``, what the renderer
  and physics take) and collider points (``fragment.hull_vertices``);
* ``ms_lazy``: ``fracture_mesh`` alone on the prepared mesh (fragment meshes
  and hulls that are built lazily are not built: a lower bound, not a cost);
* ``ms_full``: ``ms_game`` plus building every ``fragment.mesh`` trimesh object;
* ``ms_cold``: a fresh copy of the mesh each run (preparation included), then as ``ms_game``.
"""
from __future__ import annotations

import json
import os
import platform
import time

import numpy as np

SHAPES = ("cylinder", "icosphere20k")


def _time(fn, repeat: int) -> float:
    ts = []
    for i in range(repeat):
        t0 = time.perf_counter()
        fn(i)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts) * 1e3)


def main(seeds, methods, repeat: int = 20, out: str = "out/bench-fracture") -> int:
    """Run the fracture benchmark, print a table, write ``out/results.json``.

    Parameters
    ----------
    seeds : list of int
        Seed counts.
    methods : list of str
        ``"surface"`` and/or ``"volume"``.
    repeat : int
        Runs per timing (median reported).
    out : str
        Output folder.

    Returns
    -------
    int
        0.
    """
    import fracture

    repeat = max(1, int(repeat))
    rows = []

    def game_cost(pieces):
        for p in pieces:
            p.arrays(), p.hull_vertices  # noqa: B018

    print("ms_game: fracture_mesh + every fragment's arrays and collider points, mesh prepared at load (headline)")
    print("ms_lazy: fracture_mesh only (lazy parts not built); ms_full: ms_game + fragment.mesh trimesh objects;")
    print("ms_cold: like ms_game on a fresh, unprepared copy of the mesh (preparation included)")
    print(f"{'shape':14s} {'method':8s} {'seeds':>6s} {'frags':>6s} {'ms_game':>9s} {'ms_lazy':>9s} {'ms_full':>9s} {'ms_cold':>9s}")
    for shape in SHAPES:
        base = fracture.shape_by_name(shape)
        for method in methods:
            for n in seeds:
                row = {"shape": shape, "method": method, "seeds": int(n), "triangles": int(len(base.faces)), "repeat": repeat}
                mesh = base.copy()
                fracture.precompute(mesh, method)  # load time
                pieces = fracture.fracture_mesh(mesh, n_seeds=n, method=method, seed=0)  # warm-up
                row["fragments"] = len(pieces)
                row["ms_game"] = _time(lambda i: game_cost(fracture.fracture_mesh(mesh, n_seeds=n, method=method, seed=i)), repeat)
                row["ms_lazy"] = _time(lambda i: fracture.fracture_mesh(mesh, n_seeds=n, method=method, seed=i), repeat)
                row["ms"] = row["ms_game"]

                def full(i):
                    for p in fracture.fracture_mesh(mesh, n_seeds=n, method=method, seed=i):
                        p.arrays(), p.hull_vertices, p.mesh  # noqa: B018

                row["ms_full"] = _time(full, repeat)
                copies = [base.copy() for _ in range(repeat)]
                row["ms_cold"] = _time(lambda i: game_cost(fracture.fracture_mesh(copies[i], n_seeds=n, method=method, seed=i)), repeat)
                rows.append(row)
                print(
                    f"{shape:14s} {method:8s} {n:6d} {row['fragments']:6d} {row['ms_game']:9.3f} {row['ms_lazy']:9.3f} "
                    f"{row['ms_full']:9.3f} {row['ms_cold']:9.3f}"
                )
    baseline = []
    if "volume" in methods:
        # Issue 5's comparison, in the same process: each cell's hull intersected with
        # the mesh in manifold3d one at a time (what a user would write) vs the library.
        from .volume_baseline import compare, format_table

        print("\nvolume method against the straightforward approach (same seed points):")
        baseline = compare(SHAPES, seeds, repeat=min(repeat, 5))
        print(format_table(baseline))
    os.makedirs(out, exist_ok=True)
    path = os.path.join(out, "results.json")
    meta = {"machine": platform.platform(), "cpus": os.cpu_count(), "python": platform.python_version()}
    with open(path, "w") as fh:
        json.dump({"meta": meta, "columns": {
            "ms_game": "fracture_mesh + every fragment's arrays and collider points, mesh prepared at load (headline)",
            "ms": "same as ms_game (kept for old readers)",
            "ms_lazy": "fracture_mesh only, lazy fragment parts not built",
            "ms_full": "ms_game + every fragment.mesh trimesh object",
            "ms_cold": "ms_game on a fresh unprepared copy (preparation included)"}, "rows": rows,
            "volume_vs_naive": baseline}, fh, indent=2)
    print(f"wrote {path}")
    return 0
