"""`shatter bench --fracture-only`: median fracture time per (shape, method, seeds).

Three numbers per row, all medians over ``repeat`` runs with seeds 0..repeat-1:

* ``ms``: ``fracture_mesh`` on a mesh already fractured once (its prepared
  data is cached on the trimesh object, as in a game where one prefab breaks
  many times); fragment trimesh objects and collider hulls are lazy and not built;
* ``ms_full``: the same plus building every ``fragment.mesh`` and ``fragment.hull_vertices``;
* ``ms_cold``: a fresh copy of the mesh each run (input preparation included), lazy parts not built.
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
        ``"surface"`` and/or ``"volume"`` (skipped with a note if unavailable).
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
    from fracture import shapes

    repeat = max(1, int(repeat))
    rows = []
    print(f"{'shape':14s} {'method':8s} {'seeds':>6s} {'frags':>6s} {'ms':>9s} {'ms_full':>9s} {'ms_cold':>9s}")
    for shape in SHAPES:
        base = shapes.by_name(shape)
        for method in methods:
            for n in seeds:
                row = {"shape": shape, "method": method, "seeds": int(n), "triangles": int(len(base.faces)), "repeat": repeat}
                try:
                    mesh = base.copy()
                    pieces = fracture.fracture_mesh(mesh, n_seeds=n, method=method, seed=0)  # warm-up / cache
                    row["fragments"] = len(pieces)
                    row["ms"] = _time(lambda i: fracture.fracture_mesh(mesh, n_seeds=n, method=method, seed=i), repeat)

                    def full(i):
                        for p in fracture.fracture_mesh(mesh, n_seeds=n, method=method, seed=i):
                            p.mesh, p.hull_vertices  # noqa: B018

                    row["ms_full"] = _time(full, repeat)
                    copies = [base.copy() for _ in range(repeat)]
                    row["ms_cold"] = _time(lambda i: fracture.fracture_mesh(copies[i], n_seeds=n, method=method, seed=i), repeat)
                except (ImportError, NotImplementedError) as exc:
                    row["skipped"] = f"{type(exc).__name__}: {exc}"
                    print(f"{shape:14s} {method:8s} {n:6d}  skipped ({row['skipped']})")
                    rows.append(row)
                    continue
                rows.append(row)
                print(
                    f"{shape:14s} {method:8s} {n:6d} {row['fragments']:6d} {row['ms']:9.3f} {row['ms_full']:9.3f} {row['ms_cold']:9.3f}"
                )
    os.makedirs(out, exist_ok=True)
    path = os.path.join(out, "results.json")
    meta = {"machine": platform.platform(), "cpus": os.cpu_count(), "python": platform.python_version()}
    with open(path, "w") as fh:
        json.dump({"meta": meta, "rows": rows}, fh, indent=2)
    print(f"wrote {path}")
    return 0
