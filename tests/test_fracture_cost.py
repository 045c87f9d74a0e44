"""game.fracture_cost: the estimate grows with seeds and triangles, and the budget is respected exactly."""
import pytest
import trimesh

from game.fracture_cost import COST_MODEL, cost_key, estimate_fracture_ms, seeds_within_budget


def test_each_method_on_a_non_convex_mesh_has_its_own_row():
    box = trimesh.creation.box()
    torus = trimesh.creation.torus(1.0, 0.3)
    for method in ("volume", "surface"):
        assert cost_key(method, box) == method
        assert cost_key(method, torus) == f"{method}_nonconvex"
        assert estimate_fracture_ms(1000, 50, method, torus) > estimate_fracture_ms(1000, 50, method, box)


@pytest.mark.parametrize("method", sorted(COST_MODEL))
def test_estimate_is_monotone(method):
    base = estimate_fracture_ms(1000, 10, method)
    assert estimate_fracture_ms(1000, 100, method) > base
    assert estimate_fracture_ms(20000, 10, method) > base
    assert base > 0


@pytest.mark.parametrize("budget", [2.0, 5.0, 20.0, 80.0])
def test_seeds_within_budget_is_the_largest_count_that_fits(budget):
    tris, want = 20480, 400
    n = seeds_within_budget(tris, want, "volume", budget)
    if n >= 1:
        assert estimate_fracture_ms(tris, n, "volume") <= budget + 1e-9
    if n < want:
        assert estimate_fracture_ms(tris, max(n, 0) + 1, "volume") > budget


def test_no_budget_keeps_every_seed():
    assert seeds_within_budget(10**6, 500, "volume", None) == 500
    assert seeds_within_budget(10**6, 500, "volume", 0) == 500
    assert seeds_within_budget(80, 10, "surface", 100.0) == 10


# ---------------------------------------------------------------- interior masks (fracture_mesh(interior=))


def _mixed_box():
    """A box whose first triangle is interior: its side's plane holds both materials."""
    import numpy as np

    box = trimesh.creation.box().subdivide()
    mask = np.zeros(len(box.faces), bool)
    mask[0] = True
    return box, mask


def _piece():
    """The largest volume fragment of a cube and its cut faces (no cut is coplanar with the cube's sides)."""
    import fracture

    p = max(fracture.fracture_mesh(fracture.cube(), 8, "volume", seed=0), key=lambda f: f.volume)
    return p.mesh, p.interior


def test_material_inputs_tell_grouping_and_mixed_planes_apart():
    import numpy as np

    from game.fracture_cost import material_inputs

    box, mask = _mixed_box()
    assert material_inputs(box, None) == (False, False)
    assert material_inputs(box, np.zeros(len(box.faces), bool)) == (False, False)
    assert material_inputs(box, mask) == (True, True)
    assert material_inputs(box, np.ones(len(box.faces), bool)) == (True, False)   # one material per plane
    piece, cut = _piece()
    assert material_inputs(piece, cut) == (True, False)


def test_material_inputs_are_cached_per_mesh_and_mask(monkeypatch):
    import numpy as np

    import fracture.material
    from game.fracture_cost import material_inputs

    box, mask = _mixed_box()
    calls = []
    real = fracture.material.material_planes
    monkeypatch.setattr(fracture.material, "material_planes", lambda *a: calls.append(1) or real(*a))
    for _ in range(3):
        assert material_inputs(box, mask) == (True, True)
    assert len(calls) == 1
    other = np.zeros(len(box.faces), bool)
    other[box.face_normals[:, 1] > 0.9] = True                         # the whole top: not mixed
    assert material_inputs(box, other) == (True, False) and len(calls) == 2
    box.vertices = box.vertices * 2.0                                  # a changed mesh is looked at again
    assert material_inputs(box, mask) == (True, True) and len(calls) == 3


@pytest.mark.parametrize("method", ["volume", "surface"])
def test_a_mask_adds_the_grouping_and_a_mixed_plane_the_boolean_path(method):
    from game.fracture_cost import MATERIAL_GROUPING_MS, material_grouping_ms

    box, mask = _mixed_box()
    n = len(box.faces)
    plain = estimate_fracture_ms(n, 50, method, box)
    assert estimate_fracture_ms(n, 50, method, box, interior=mask * False) == plain
    grouping = material_grouping_ms(n, True)
    assert grouping == pytest.approx(MATERIAL_GROUPING_MS["base"] + MATERIAL_GROUPING_MS["per_ktri"] * n / 1000)
    top = mask * False
    top[box.face_normals[:, 1] > 0.9] = True
    # one material per plane: the method's own row plus the grouping
    assert estimate_fracture_ms(n, 50, method, box, interior=top) == pytest.approx(plain + grouping)
    mixed = estimate_fracture_ms(n, 50, method, box, interior=mask)
    if method == "volume":   # both materials on one plane: booleans per cell, costlier than the convex path
        assert cost_key("volume", box, mixed=True) == "volume_booleans"
        assert mixed > plain + grouping
        assert estimate_fracture_ms(n, 100, method, box, interior=mask) > mixed
    else:                    # the surface method has no boolean path
        assert mixed == pytest.approx(plain + grouping)
    # without the mesh only the grouping is known
    assert estimate_fracture_ms(n, 50, method, None, interior=mask) == pytest.approx(
        estimate_fracture_ms(n, 50, method) + grouping)


@pytest.mark.parametrize("budget", [5.0, 20.0, 60.0])
def test_seeds_within_budget_counts_the_mask_too(budget):
    box, mask = _mixed_box()
    n_tri, want = len(box.faces), 400
    n = seeds_within_budget(n_tri, want, "volume", budget, box, interior=mask)
    if n >= 1:
        assert estimate_fracture_ms(n_tri, n, "volume", box, interior=mask) <= budget + 1e-9
    if n < want:
        assert estimate_fracture_ms(n_tri, max(n, 0) + 1, "volume", box, interior=mask) > budget
    assert n < seeds_within_budget(n_tri, want, "volume", budget, box)


@pytest.mark.parametrize("case", ["icosphere20k-surface", "icosphere20k-volume", "mixed_box-volume"])
def test_the_mask_terms_are_of_the_measured_size(case):
    """Against a real fracture with a mask (best of 3 runs): the estimate is not under a third of it. Before
    the grouping and boolean terms, the 20k icosphere's surface estimate was 8 ms against ~70 measured."""
    import time
    import warnings

    import numpy as np

    import fracture

    name, method = case.split("-")
    if name == "icosphere20k":
        mesh = fracture.shape_by_name("icosphere20k")
        mask = np.zeros(len(mesh.faces), bool)
        mask[0] = True
        seeds = 10
    else:
        box = trimesh.creation.box().subdivide().subdivide().subdivide()
        mesh = trimesh.Trimesh(box.vertices, box.faces, process=False)
        mask = np.zeros(len(mesh.faces), bool)
        mask[0] = True
        seeds = 50
    best = np.inf
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fracture.FractureWarning)
        fracture.precompute(mesh, method)                               # prepared at load, as in the game
        for _ in range(3):
            t = time.perf_counter()
            fracture.fracture_mesh(mesh, seeds, method, seed=1, interior=mask)
            best = min(best, (time.perf_counter() - t) * 1e3)
    est = estimate_fracture_ms(len(mesh.faces), seeds, method, mesh, interior=mask)
    assert est >= best / 3, (est, best)
