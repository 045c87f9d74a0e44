"""The fracture cost model: how many ms ``fracture_mesh`` will take, and how many seeds fit a budget.

Breaking (game/systems/breaking.py) asks it before a fracture so that one
break cannot stall a frame: over the ``fracture_budget_ms`` setting the seed
count is reduced, or the break refused.
"""
from __future__ import annotations

import numpy as np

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
    # the boolean path that a plane holding input faces of both materials forces on the volume method
    # (fracture_mesh(interior=mask): its convex and clipping paths would merge faces across the material
    # boundary), one manifold3d intersection per cell. Measured (2-core box, load 1.9-2.6, a subdivided box
    # with one interior triangle, grouping included): 12 tris 5.1 / 17.6 / 32.9 ms at 10 / 50 / 100 seeds
    # (1.8 / 3.9 / 6.6 ms without the mask), 192 tris 9.6 / 24.7 / 43.4, 768 tris 21 / 46 / 69,
    # 3072 tris 133 / 205 / 245 (11 / 35 / 62 without)
    "volume_booleans": {"base": 2.0, "per_ktri": 30.0, "per_seed": 0.3, "per_seed_ktri": 0.3},
}

#: The material grouping of ``fracture_mesh(interior=mask)`` when the mask has an interior face
#: (fracture/material.py: the input's faces grouped by plane, then every exterior fragment face matched),
#: on top of the method's row: ``base + per_ktri * triangles / 1000`` ms. Measured (2-core box, load
#: 1.9-2.6): a cube fragment of 28 triangles 0.9-1.3 ms at 10-50 seeds, the 80-triangle cylinder 1.3-1.6 ms
#: (surface), the 20k icosphere 64-78 ms (surface) and 66-120 ms (volume): the plane grouping is 52-56 ms
#: of it, the matching 12-31 ms. It runs in the fracture, so in the worker's plan as in a main-thread break.
MATERIAL_GROUPING_MS = {"base": 1.0, "per_ktri": 4.5}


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


def cost_key(method: str, mesh=None, mixed: bool = False) -> str:
    """The :data:`COST_MODEL` row for ``method`` on ``mesh`` (both methods are slower on a non-convex one);
    ``mixed``: the mask puts both materials on one plane of ``mesh``, so the volume method cuts by booleans."""
    if method == "volume" and mixed:
        return "volume_booleans"
    if method in ("volume", "surface") and mesh is not None and not mesh.is_convex:  # trimesh caches is_convex
        return f"{method}_nonconvex"
    return method if method in COST_MODEL else "volume_nonconvex"


_MATERIAL_CACHE_KEY = "shatter_material_mixed"


def material_inputs(mesh, interior) -> tuple[bool, bool]:
    """What the cost model needs to know of an ``interior`` mask: ``(has_interior, mixed)``.

    ``has_interior``: the mask has an interior face, so the fracture groups materials
    (:data:`MATERIAL_GROUPING_MS`); ``mixed``: some plane of ``mesh`` holds faces of both materials,
    so the volume method takes its boolean path (``COST_MODEL["volume_booleans"]``). Finding ``mixed``
    is the plane grouping itself (``fracture.material.material_planes``, 50 ms on 20k triangles), so it
    is cached on ``mesh`` (its trimesh cache, cleared when the mesh changes) per mask: call it when the
    object or fragment is made, not in the frame that breaks it.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    interior : (F,) bool or None
    """
    if interior is None:
        return False, False
    mask = np.asarray(interior, dtype=bool)
    if not mask.any():
        return False, False
    key = (_MATERIAL_CACHE_KEY, hash(np.packbits(mask).tobytes()), len(mask))
    cache = getattr(mesh, "_cache", None)
    try:
        if cache is not None:
            cache.verify()
            if key in cache.cache:
                return True, cache.cache[key]
    except Exception:  # pragma: no cover - trimesh internals changed
        cache = None
    from fracture.material import material_planes

    planes = material_planes(mesh.vertices, mesh.faces, mask)
    mixed = bool(planes is not None and planes.mixed)
    if cache is not None:
        try:
            cache.cache[key] = mixed
        except Exception:  # pragma: no cover
            pass
    return True, mixed


def material_grouping_ms(triangles: int, has_interior: bool) -> float:
    """Predicted ms of the material grouping (:data:`MATERIAL_GROUPING_MS`); 0 without an interior face."""
    if not has_interior:
        return 0.0
    return MATERIAL_GROUPING_MS["base"] + MATERIAL_GROUPING_MS["per_ktri"] * triangles / 1000.0


#: ms per bond-search candidate of :func:`fracture.bonds` per seed (the support graph's plan, game/support.py):
#: measured 12 ms for the 100-seed volume cylinder, 4-34 ms for 66-203 surface fragments (2-core box)
BONDS_MS_PER_SEED = 0.15


def estimate_bonds_ms(seeds: int) -> float:
    """Predicted cost of finding a fracture's bonds (:func:`fracture.bonds`), ms."""
    return BONDS_MS_PER_SEED * seeds


def _terms(triangles: int, method: str, mesh, interior) -> tuple[float, float]:
    """(fixed ms, ms per seed) of a fracture: its :data:`COST_MODEL` row plus the material grouping."""
    if mesh is not None:
        has_interior, mixed = material_inputs(mesh, interior)
    else:
        has_interior, mixed = interior is not None and bool(np.asarray(interior, dtype=bool).any()), False
    m = COST_MODEL[cost_key(method, mesh, mixed)]
    k = triangles / 1000.0
    fixed = m["base"] + m["per_ktri"] * k + material_grouping_ms(triangles, has_interior)
    return fixed, m["per_seed"] + m["per_seed_ktri"] * k


def estimate_fracture_ms(triangles: int, seeds: int, method: str = "surface", mesh=None, interior=None) -> float:
    """Predicted fracture cost in ms (see :data:`COST_MODEL`); ``mesh`` tells convex from not, and with
    ``interior`` (the mask passed to ``fracture_mesh``) the material grouping and, where the mask mixes
    the materials on a plane of ``mesh``, the volume method's boolean path are counted
    (:func:`material_inputs`; without ``mesh`` only the grouping)."""
    fixed, slope = _terms(triangles, method, mesh, interior)
    return fixed + slope * seeds


def seeds_within_budget(triangles: int, seeds: int, method: str, budget_ms: float | None, mesh=None,
                        interior=None) -> int:
    """The largest seed count up to ``seeds`` whose estimate (:func:`estimate_fracture_ms`, the same
    ``mesh`` and ``interior``) fits ``budget_ms`` (None or <= 0: no budget, ``seeds``); 0 or less when
    even one seed does not fit."""
    if budget_ms is None or budget_ms <= 0:
        return seeds
    fixed, slope = _terms(triangles, method, mesh, interior)
    if fixed + slope * seeds <= budget_ms:
        return seeds
    fit = int((budget_ms - fixed) // slope) if slope > 0 else seeds
    return min(fit, seeds)
