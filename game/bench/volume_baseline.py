"""Volume-fracture benchmark: the library's volume method against the straightforward approach.

``naive_volume_fracture`` is what a user would write with the same libraries:
scipy Voronoi cells (bounded by far points), each cell a
``Manifold.hull_points``, intersected with the mesh's Manifold one at a time,
islands split with ``decompose`` and returned as trimesh meshes.

``compare`` times both in the same process on the same seed points:

* ``naive_ms``: the naive function, Manifold built inside it (as a user writes it);
* ``naive_prebuilt_ms``: the naive loop with the mesh Manifold built beforehand
  (its fairest version for repeated fractures of one mesh);
* ``cold_ms``: ``fracture_mesh(method="volume")`` with its per-mesh cache cleared
  (``fracture.clear_caches``; includes prepare_mesh, Manifold construction,
  inside-test grid, pieces tree);
* ``warm_ms``: the same call on an already prepared mesh (the real-time case:
  a prop that is broken many times, or prepared at load);
* ``warm_mesh_ms``: warm, plus building every fragment's trimesh (Fragment
  meshes are otherwise built lazily on first access);
* ``game_ms``: warm, plus every fragment's vertex/face arrays and collider
  points (what a game pays in the break frame; ``fracture_bench``'s ``ms_game``);
* ``path``: ``convex`` when the convex fast path (half-space clipping, no
  booleans) ran, ``convex_many`` when the convex many-plane path (input
  triangles clipped to the cells, no booleans) ran, else ``manifold``
  (from ``fracture_mesh(..., stats=...)``), ``clipped+Kb`` when the clipping path
  (:mod:`fracture.volume.clipped`: non-convex solids, input triangles clipped to the cells)
  ran and left K cells to manifold3d booleans;
* ``fresh_ms``: prepared mesh but new seed points on every run (the cached
  tree of solid pieces may still have to grow for them).

Ratios are naive / ours. Run ``python -m game.bench.volume_baseline``.
"""
from __future__ import annotations

import statistics
import time
import warnings

import manifold3d as m3
import numpy as np
import trimesh
from scipy.spatial import Voronoi

import fracture


def _mesh_manifold(mesh: trimesh.Trimesh) -> m3.Manifold:
    return m3.Manifold(
        m3.Mesh64(np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.uint64))
    )


def _naive_cells(mesh: trimesh.Trimesh, points: np.ndarray) -> list:
    lo, hi = mesh.bounds
    c, d = 0.5 * (lo + hi), float(np.linalg.norm(hi - lo))
    far = c + 10.0 * d * np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    vor = Voronoi(np.vstack([points, far]))
    cells = []
    for i in range(len(points)):
        region = vor.regions[vor.point_region[i]]
        if not region or -1 in region:
            continue
        cells.append(vor.vertices[region])
    return cells


def naive_volume_fracture(mesh: trimesh.Trimesh, points: np.ndarray, manifold: m3.Manifold | None = None) -> list:
    """Straightforward 3D Voronoi fracture.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Closed mesh.
    points : (S, 3) float
        Seeds.
    manifold : manifold3d.Manifold, optional
        Prebuilt Manifold of ``mesh`` (otherwise built here).

    Returns
    -------
    list of trimesh.Trimesh
        One per island of each cell ∩ mesh (no interior flags, no UVs).
    """
    M = _mesh_manifold(mesh) if manifold is None else manifold
    out = []
    for verts in _naive_cells(mesh, np.asarray(points, dtype=np.float64)):
        hull = m3.Manifold.hull_points(verts)
        for part in (M ^ hull).decompose():
            g = part.to_mesh()
            if len(g.tri_verts):
                out.append(trimesh.Trimesh(np.asarray(g.vert_properties)[:, :3], np.asarray(g.tri_verts), process=False))
    return out


def load_shape(name: str) -> trimesh.Trimesh:
    """A mesh by name: :func:`fracture.shape_by_name`, or a path in pybullet_data for ``*.obj``
    (``bunny.obj``, ``teddy2_VHACD_CHs.obj``, ``random_urdfs/000/000.obj``, ...)."""
    if name.endswith(".obj"):
        import os

        import pybullet_data

        return trimesh.load(os.path.join(pybullet_data.getDataPath(), name), force="mesh", process=False)
    return fracture.shape_by_name(name)


def _time(fn, repeat: int) -> float:
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return 1e3 * statistics.median(ts)


def compare(shapes=("cylinder", "icosphere20k"), seeds=(10, 50, 100), repeat: int = 5) -> list[dict]:
    """Time the naive and the library volume fracture on the same seeds.

    Parameters
    ----------
    shapes : sequence of str
        Names for :func:`load_shape`.
    seeds : sequence of int
    repeat : int
        Timed runs per measurement (median reported; one untimed warm-up).

    Returns
    -------
    list of dict
        Keys: shape, triangles, seeds, fragments, naive_fragments, naive_ms,
        naive_prebuilt_ms, cold_ms, warm_ms, warm_mesh_ms, game_ms, path,
        fresh_ms, ratio_warm (naive_ms / warm_ms), ratio_prebuilt
        (naive_prebuilt_ms / warm_ms), ratio_cold (naive_ms / cold_ms),
        ratio_game (naive_ms / game_ms).
    """
    rows = []
    for name in shapes:
        mesh = load_shape(name)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", fracture.FractureWarning)  # teddy: bodies merged
            fracture.precompute(mesh, "volume")
        for n in seeds:
            pts = fracture.sample_seeds(mesh, n, np.random.default_rng(n))
            M = _mesh_manifold(mesh)
            naive = naive_volume_fracture(mesh, pts)
            naive_ms = _time(lambda: naive_volume_fracture(mesh, pts), repeat)
            naive_pre_ms = _time(lambda: naive_volume_fracture(mesh, pts, M), repeat)

            def ours():
                return fracture.fracture_mesh(mesh, method="volume", points=pts)

            def cold():
                fracture.clear_caches()
                return ours()

            cold()
            cold_ms = _time(cold, repeat)
            frags = ours()
            warm_ms = _time(ours, repeat)
            warm_mesh_ms = _time(lambda: [f.mesh for f in ours()], repeat)
            game_ms = _time(lambda: [(f.arrays(), f.hull_vertices) for f in ours()], repeat)
            st: dict = {}
            fracture.fracture_mesh(mesh, method="volume", points=pts, stats=st)
            path = ("convex" if st.get("convex") else "convex_many" if st.get("convex_many")
                    else f"clipped+{st['booleans']}b" if st.get("clipped") else "manifold")
            fresh = []  # prepared mesh, but new seeds every time (pieces tree still growing)
            for k in range(repeat):
                p2 = fracture.sample_seeds(mesh, n, np.random.default_rng(1000 * n + k))
                t = time.perf_counter()
                fracture.fracture_mesh(mesh, method="volume", points=p2)
                fresh.append(time.perf_counter() - t)
            fresh_ms = 1e3 * statistics.median(fresh)
            rows.append(
                dict(
                    shape=name,
                    triangles=len(mesh.faces),
                    seeds=n,
                    fragments=len(frags),
                    naive_fragments=len(naive),
                    naive_ms=naive_ms,
                    naive_prebuilt_ms=naive_pre_ms,
                    cold_ms=cold_ms,
                    warm_ms=warm_ms,
                    warm_mesh_ms=warm_mesh_ms,
                    game_ms=game_ms,
                    path=path,
                    fresh_ms=fresh_ms,
                    ratio_warm=naive_ms / warm_ms,
                    ratio_prebuilt=naive_pre_ms / warm_ms,
                    ratio_cold=naive_ms / cold_ms,
                    ratio_game=naive_ms / game_ms,
                )
            )
    return rows


def format_table(rows: list[dict]) -> str:
    """Plain-text table of :func:`compare` rows."""
    head = (
        f"{'shape':<13}{'tris':>7}{'seeds':>6}{'frags':>6}{'naive':>9}{'naive*':>9}"
        f"{'cold':>9}{'warm':>9}{'warm+m':>9}{'game':>9}{'fresh':>9}{'x warm':>8}{'x pre':>7}{'x cold':>8}{'x game':>8}  path"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(
            f"{r['shape']:<13}{r['triangles']:>7}{r['seeds']:>6}{r['fragments']:>6}"
            f"{r['naive_ms']:>9.1f}{r['naive_prebuilt_ms']:>9.1f}{r['cold_ms']:>9.1f}{r['warm_ms']:>9.1f}"
            f"{r['warm_mesh_ms']:>9.1f}{r['game_ms']:>9.1f}{r['fresh_ms']:>9.1f}{r['ratio_warm']:>8.2f}{r['ratio_prebuilt']:>7.2f}"
            f"{r['ratio_cold']:>8.2f}{r['ratio_game']:>8.2f}  {r['path']}"
        )
    lines.append("times in ms (median); naive* = naive with a prebuilt Manifold; x = naive / ours")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shapes", default="cylinder,icosphere20k")
    ap.add_argument("--seeds", default="10,50,100")
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    print(format_table(compare(tuple(a.shapes.split(",")), tuple(int(s) for s in a.seeds.split(",")), a.repeat)))
