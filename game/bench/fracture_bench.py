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

Open meshes (issue 18, ``open_meshes`` in results.json): the teapot and the scanned bunny from
the shared meshes folder, preparation (``ms_prepare``) and fracture (``ms_fracture``) apart.
"""
from __future__ import annotations

import json
import os
import platform
import time
import warnings
from pathlib import Path

import numpy as np

SHAPES = ("cylinder", "icosphere20k")
#: Issue 15's size sweep (volume method, 100 seeds): the time should grow with the triangle
#: count, without jumps (``sweep`` rows of results.json, ratio to the 20-segment cylinder).
SWEEP = tuple(f"cylinder{s}" for s in (20, 24, 32, 48, 64, 96, 128, 256)) + tuple(f"icosphere{k}" for k in range(1, 6))
SWEEP_SEEDS = 100
#: Open meshes (issue 18): the solid is built from the generalized winding number at preparation.
#: Read from ``SHATTER_SHARED_MESHES`` or ``<workspace>/shared/meshes`` (never copied into the project).
OPEN_MESHES = ("teapot.stl", "bunny.ply")
OPEN_SEEDS = (10, 50)
#: Non-convex pybullet_data meshes compared with one boolean per cell (issue 15).
NONCONVEX = ("bunny.obj", "teddy2_VHACD_CHs.obj", "random_urdfs/000/000.obj", "random_urdfs/014/014.obj",
             "random_urdfs/023/023.obj")


def _time(fn, repeat: int) -> float:
    ts = []
    for i in range(repeat):
        t0 = time.perf_counter()
        fn(i)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts) * 1e3)


def shared_meshes_dir() -> Path:
    """The folder of the shared open test meshes (``SHATTER_SHARED_MESHES`` overrides)."""
    return Path(os.environ.get("SHATTER_SHARED_MESHES", Path(__file__).resolve().parents[3] / "shared" / "meshes"))


def open_mesh_rows(methods, repeat: int) -> list:
    """Issue 18's rows: preparation and fracture ms apart, for the open meshes in ``OPEN_MESHES``.

    ``ms_prepare``: ``fracture.precompute`` on a fresh copy with the caches emptied (the winding-number
    solid built, once per mesh at load); ``ms_fracture``: ``fracture_mesh`` plus every fragment's arrays and
    collider points on the prepared mesh (as ``ms_game``); ``closed``: fragments that are watertight.
    Skipped, with a message, when the meshes are not there.

    Returns
    -------
    list of dict
    """
    import trimesh

    import fracture

    folder = shared_meshes_dir()
    rows = []
    print(f"\nopen meshes (issue 18), from {folder}: ms_prepare (winding-number solid, at load) and ms_fracture apart")
    for name in OPEN_MESHES:
        path = folder / name
        if not path.is_file():
            print(f"  skipped {name}: {path} is missing (set SHATTER_SHARED_MESHES to the shared meshes folder)")
            continue
        base = trimesh.load(path, force="mesh")
        for method in methods:
            def prepare(i):
                fracture.clear_caches()
                fracture.precompute(base.copy(), method)

            with warnings.catch_warnings():
                warnings.simplefilter("ignore", fracture.FractureWarning)
                ms_prepare = _time(prepare, repeat)
                mesh = base.copy()
                fracture.precompute(mesh, method)
                for n in OPEN_SEEDS:
                    pieces = fracture.fracture_mesh(mesh, n_seeds=n, method=method, seed=0)  # warm-up
                    closed = sum(p.mesh.is_watertight and p.mesh.is_winding_consistent for p in pieces)

                    def run(i):
                        for p in fracture.fracture_mesh(mesh, n_seeds=n, method=method, seed=i):
                            p.arrays(), p.hull_vertices  # noqa: B018

                    ms = _time(run, repeat)
                    rows.append({"mesh": name, "triangles": int(len(base.faces)), "method": method, "seeds": n,
                                 "fragments": len(pieces), "closed": int(closed), "ms_prepare": ms_prepare,
                                 "ms_fracture": ms, "repeat": repeat})
                    print(f"  {name:12s} {method:8s} {n:4d} seeds  prepare {ms_prepare:8.1f} ms  fracture {ms:8.1f} ms  "
                          f"{closed}/{len(pieces)} fragments closed")
    return rows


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
    sweep = []
    if "volume" in methods:
        print(f"\nsize sweep: volume method, {SWEEP_SEEDS} seeds, ms_lazy (fracture_mesh on a prepared mesh)")
        for shape in SWEEP:
            mesh = fracture.shape_by_name(shape)
            fracture.precompute(mesh, "volume")
            st: dict = {}
            fracture.fracture_mesh(mesh, n_seeds=SWEEP_SEEDS, method="volume", seed=0, stats=st)  # warm-up
            ms = _time(lambda i: fracture.fracture_mesh(mesh, n_seeds=SWEEP_SEEDS, method="volume", seed=i), repeat)
            path = "convex" if st.get("convex") else "convex_many" if st.get("convex_many") else \
                "clipped" if st.get("clipped") else "manifold"
            sweep.append({"shape": shape, "triangles": int(len(mesh.faces)), "seeds": SWEEP_SEEDS, "ms_lazy": ms, "path": path})
        tri = np.array([r["triangles"] for r in sweep], float)
        ms = np.array([r["ms_lazy"] for r in sweep])
        fit = np.polyval(np.polyfit(tri, ms, 1), tri)
        for r, f in zip(sweep, fit):
            r["fit_ratio"] = float(r["ms_lazy"] / f) if f > 0 else float("inf")
            r["ratio_to_cylinder20"] = float(r["ms_lazy"] / sweep[0]["ms_lazy"])
            print(f"{r['shape']:14s} {r['triangles']:6d} tris {r['ms_lazy']:8.2f} ms  x{r['ratio_to_cylinder20']:5.2f} "
                  f"of cylinder20  {r['fit_ratio']:5.2f} of the line fit  {r['path']}")
    baseline = []
    if "volume" in methods:
        # Issue 5's comparison, in the same process: each cell's hull intersected with
        # the mesh in manifold3d one at a time (what a user would write) vs the library.
        from .volume_baseline import compare, format_table

        print("\nvolume method against the straightforward approach (same seed points):")
        baseline = compare(SHAPES, seeds, repeat=min(repeat, 5))
        try:
            import pybullet_data  # noqa: F401
        except ImportError:
            pass
        else:  # issue 15: non-convex meshes, at 50 and 100 seeds
            nonconvex = compare(NONCONVEX, (50, 100), repeat=min(repeat, 3))
            baseline += nonconvex
        print(format_table(baseline))
        # issue 15's target, from this run: ours (warm) >= 3x one boolean per cell
        for r in (r for r in baseline if r["shape"] in NONCONVEX):
            verdict = "met" if r["ratio_warm"] >= 3.0 else "short of 3x"
            print(f"  issue 15: {r['shape']:26s} {r['seeds']:4d} seeds  ours {r['warm_ms']:7.1f} ms  one boolean "
                  f"per cell {r['naive_ms']:7.1f} ms  x{r['ratio_warm']:5.2f}  {verdict}  ({r['path']})")
    open_rows = open_mesh_rows(methods, min(repeat, 5))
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
            "volume_vs_naive": baseline, "sweep": sweep, "open_meshes": open_rows}, fh, indent=2)
    print(f"wrote {path}")
    return 0
