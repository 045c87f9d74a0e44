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
