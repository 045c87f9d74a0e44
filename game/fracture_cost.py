"""The fracture cost model: how many ms ``fracture_mesh`` will take, and how many seeds fit a budget.

Breaking (game/systems/breaking.py) asks it before a fracture so that one
break cannot stall a frame: over the ``fracture_budget_ms`` setting the seed
count is reduced, or the break refused.
"""
from __future__ import annotations

#: Cost of ``fracture_mesh`` + building every fragment's arrays and collider points (ms), from a mesh
#: prepared at load: ``base + per_ktri * k + (per_seed + per_seed_ktri * k) * seeds`` with
#: ``k = triangles / 1000``. Calibrated on ``shatter bench --fracture-only`` (2-core box), with some room:
#: surface: cylinder (80 tris) x 100 seeds 0.5-0.7 ms, 20k icosphere x 100 seeds 7.3-7.9 ms; volume on
#: convex solids (vectorised clipping): cylinder x 100 seeds 6.1-6.5 ms (8-10 ms in the game, where seeds
#: crowd an impact point), 20k icosphere x 10 / 100 seeds 23 / 67 ms; volume on non-convex solids (a
#: manifold3d boolean per cell): bunny (902 tris) x 25 seeds ~33 ms, about 1.3 ms per seed. The surface method
#: on a non-convex mesh is a row of its own, for the whole plan (game/break_plan.py), whose convex
#: decomposition of the non-convex fragments' colliders dominates it: measured 76-142 ms for pybullet's
#: bunny (902 tris, 86-247 fragments) and 283-509 ms for its duck (4212 tris) at 10-100 seeds, nearly
#: independent of the seed count (the row said 1-3 ms before, so a worker's plan was waited for).
COST_MODEL = {
    "surface": {"base": 0.6, "per_ktri": 0.35, "per_seed": 0.01, "per_seed_ktri": 0.0},
    "surface_nonconvex": {"base": 20.0, "per_ktri": 90.0, "per_seed": 0.05, "per_seed_ktri": 0.0},
    "volume": {"base": 3.0, "per_ktri": 1.0, "per_seed": 0.05, "per_seed_ktri": 0.02},
    "volume_nonconvex": {"base": 5.0, "per_ktri": 1.0, "per_seed": 1.2, "per_seed_ktri": 0.05},
}


#: Main-thread cost of one fragment body (ms): pybullet creation (one convex hull, or a compound
#: through a Wavefront file, per piece), its GPU packing and upload (per triangle). Measured in
#: Table 1 on the 2-core box: 0.14-0.2 ms per convex body, 0.6-1.2 ms per compound, ~0.2 us per triangle.
PARK_MS = {"convex": 0.18, "compound_base": 0.45, "compound_piece": 0.03, "per_triangle": 0.0003}
#: The swap: per fragment its pose, velocity, filter and wake-up calls and its entity; plus a fixed part.
SWAP_MS = {"base": 0.2, "per_fragment": 0.03}


def estimate_park_ms(pieces, triangles: int) -> float:
    """Predicted main-thread ms to create one fragment's parked body and hidden mesh."""
    if isinstance(pieces, (list, tuple)) and len(pieces) > 1:
        body = PARK_MS["compound_base"] + PARK_MS["compound_piece"] * len(pieces)
    else:
        body = PARK_MS["convex"]
    return body + PARK_MS["per_triangle"] * triangles


def estimate_swap_ms(fragments: int) -> float:
    """Predicted main-thread ms of a swap of ``fragments`` parked bodies."""
    return SWAP_MS["base"] + SWAP_MS["per_fragment"] * fragments


def cost_key(method: str, mesh=None) -> str:
    """The :data:`COST_MODEL` row for ``method`` on ``mesh`` (both methods are slower on a non-convex one)."""
    if method in ("volume", "surface") and mesh is not None and not mesh.is_convex:  # trimesh caches is_convex
        return f"{method}_nonconvex"
    return method if method in COST_MODEL else "volume_nonconvex"


#: ms per bond-search candidate of :func:`fracture.bonds` per seed (the support graph's plan, game/support.py):
#: measured 12 ms for the 100-seed volume cylinder, 4-34 ms for 66-203 surface fragments (2-core box)
BONDS_MS_PER_SEED = 0.15


def estimate_bonds_ms(seeds: int) -> float:
    """Predicted cost of finding a fracture's bonds (:func:`fracture.bonds`), ms."""
    return BONDS_MS_PER_SEED * seeds


def estimate_fracture_ms(triangles: int, seeds: int, method: str = "surface", mesh=None) -> float:
    """Predicted fracture cost in ms (see :data:`COST_MODEL`); ``mesh`` tells convex from not."""
    m = COST_MODEL[cost_key(method, mesh)]
    k = triangles / 1000.0
    return m["base"] + m["per_ktri"] * k + (m["per_seed"] + m["per_seed_ktri"] * k) * seeds


def seeds_within_budget(triangles: int, seeds: int, method: str, budget_ms: float | None, mesh=None) -> int:
    """The largest seed count up to ``seeds`` whose estimate fits ``budget_ms`` (None or <= 0: no budget,
    ``seeds``); 0 or less when even one seed does not fit."""
    if budget_ms is None or budget_ms <= 0:
        return seeds
    if estimate_fracture_ms(triangles, seeds, method, mesh) <= budget_ms:
        return seeds
    m = COST_MODEL[cost_key(method, mesh)]
    k = triangles / 1000.0
    slope = m["per_seed"] + m["per_seed_ktri"] * k
    fit = int((budget_ms - m["base"] - m["per_ktri"] * k) // slope) if slope > 0 else seeds
    return min(fit, seeds)
