"""Destruction: thresholds, momentum, no explosion at release, failures, no leaks (physics-only)."""
import logging

import numpy as np
import pytest

import fracture
from fracture import cube, cylinder
from game.components import Destructible, FragmentOf, RigidBody, Shape, Velocity
from game.events import BreakRequest
from game.bench.table1 import release_max_speed
from game.loop import ORDER, Game
from game.scene import find_entity, make_world, release, reset, shape_mesh, spawn_body, spawn_projectile
from game.systems.breaking import break_entity
from conftest import FakeRenderer


@pytest.fixture
def world():
    w = make_world()
    yield w
    release(w)


def _cylinder_on_ground(world, threshold=20.0, seeds=10):
    return spawn_body(world, cylinder(), (0.0, 1.0, 0.0), density=500, name="cyl",
                      destructible=Destructible(seeds=seeds, threshold=threshold))


def test_projectile_above_threshold_breaks_the_cylinder(world):
    e = _cylinder_on_ground(world)
    spawn_projectile(world, (0.0, 1.2, 6.0), (0.0, 0.0, -30.0), radius=0.1, mass=2.0)
    Game(world).run_for(0.5)
    assert not world.alive(e)
    frags = list(world.query(FragmentOf))
    assert len(frags) > 1
    recs = world.resources.breaks
    assert len(recs) == 1 and recs[0].object == "cyl" and recs[0].bodies_created == len(frags)
    assert recs[0].fragments >= len(frags)          # the support graph keeps some of them together
    assert recs[0].upload_ms == 0.0
    stats = [s for s in world.resources.stats.frames if s.breaks]
    assert len(stats) == 1 and stats[0].breaks[0] is recs[0]


def test_projectile_below_threshold_does_not(world):
    e = _cylinder_on_ground(world)
    spawn_projectile(world, (0.0, 1.2, 1.0), (0.0, 0.0, -3.0), radius=0.1, mass=2.0)
    Game(world).run_for(1.0)
    assert world.alive(e)
    assert not world.resources.breaks


def test_resting_heavy_object_does_not_break_itself(world):
    e = _cylinder_on_ground(world, threshold=5.0)
    Game(world).run_for(1.0)
    assert world.alive(e)


def test_a_resting_stack_does_not_break_under_its_own_load(world):
    """The bottom cube carries two others: a steady load is not an impact."""
    ids = [spawn_body(world, cube(), (0.0, 0.5 + i * 1.0, 0.0), density=600, name=f"c{i}",
                      destructible=Destructible(seeds=10, threshold=5.0)) for i in range(3)]
    Game(world).run_for(3.0)
    assert all(world.alive(e) for e in ids)
    assert not world.resources.breaks


def test_a_hit_on_a_loaded_cube_still_breaks_it(world):
    ids = [spawn_body(world, cube(), (0.0, 0.5 + i * 1.0, 0.0), density=600, name=f"c{i}",
                      destructible=Destructible(seeds=10, threshold=5.0)) for i in range(2)]
    game = Game(world)
    game.run_for(0.5)
    spawn_projectile(world, (0.0, 0.5, 2.0), (0.0, 0.0, -20.0), radius=0.1, mass=2.0)
    game.run_for(0.5)
    assert not world.alive(ids[0])
    assert [b.object for b in world.resources.breaks][0] == "c0"


def test_fragments_conserve_linear_momentum():
    w = make_world(gravity=False)
    try:
        e = spawn_body(w, cylinder(), (1.0, 3.0, -2.0), orientation=[0.1, 0.2, 0.3, 0.927],
                       velocity=(2.0, 0.5, -1.0), angular_velocity=(0.3, 1.0, 0.2),
                       destructible=Destructible(seeds=50))
        Game(w).run(3)
        v = w.get(e, Velocity).linear.copy()
        m = w.get(e, RigidBody).mass
        p_before = m * v
        frags = break_entity(w, e)
        assert frags and len(frags) > 5
        p_after = sum(w.get(f, RigidBody).mass * w.get(f, Velocity).linear for f in frags)
        assert np.linalg.norm(p_after - p_before) <= 0.01 * np.linalg.norm(p_before)
        total_mass = sum(w.get(f, RigidBody).mass for f in frags)
        assert total_mass == pytest.approx(m, rel=1e-6)
    finally:
        release(w)


@pytest.mark.parametrize("shape", ["cube", "cylinder"])
@pytest.mark.parametrize("seeds", [10, 50, 100])
def test_no_explosion_at_release(shape, seeds):
    v = release_max_speed(shape, seeds, method="surface")
    assert v < 0.05, f"{shape} {seeds} seeds: fragments reach {v:.4f} m/s at rest"


def test_the_thesis_setup_does_explode():
    """Control: without non-overlapping colliders and ghosting the fragments push apart (thesis 6.3)."""
    v = release_max_speed("cube", 10, settings={"hull_shrink_m": 0.0, "ghost_siblings": False, "collider_pieces": 1,
                                                "break_mode": "immediate"})
    assert v > 0.5


def test_fracture_failure_leaves_the_object_intact(world, monkeypatch, caplog):
    def boom(*a, **k):
        raise RuntimeError("injected")

    monkeypatch.setattr(fracture, "fracture_mesh", boom)
    e = _cylinder_on_ground(world)
    ph = world.resources.physics
    n = ph.body_count()
    world.events.post(BreakRequest(e))
    g = Game(world)
    with caplog.at_level(logging.WARNING):
        g.run(10)
    assert world.alive(e) and world.has(e, RigidBody) and world.has(e, Destructible)
    assert ph.body_count() == n
    warns = [r for r in caplog.records if r.levelno >= logging.WARNING]
    assert len(warns) == 1 and "injected" in warns[0].getMessage()
    assert g.index == 10 and world.resources.clock.steps_total == 40


@pytest.mark.parametrize("result", [[], None])
def test_empty_fracture_result_is_a_failure(world, monkeypatch, caplog, result):
    monkeypatch.setattr(fracture, "fracture_mesh", lambda *a, **k: result)
    e = _cylinder_on_ground(world)
    with caplog.at_level(logging.WARNING):
        assert break_entity(world, e) is None
    assert world.alive(e)
    assert len([r for r in caplog.records if r.levelno >= logging.WARNING]) == 1


def test_break_then_reset_leaves_nothing_behind(world):
    ph = world.resources.physics
    bodies0, ents0 = ph.body_count(), world.entity_count
    g = Game(world)
    for i in range(50):
        mesh = cube() if i % 2 else cylinder()
        e = spawn_body(world, mesh, (0.0, 1.0, 0.0), destructible=Destructible(seeds=10))
        spawn_projectile(world, (3.0, 1.0, 0.0), (-1.0, 0.0, 0.0))
        world.events.post(BreakRequest(e))
        for _ in range(30):                  # budgeted breaking may take a few frames
            g.frame(1 / 60)
            if not world.alive(e):
                break
        assert not world.alive(e)
        reset(world)
        assert ph.body_count() == bodies0
        assert world.entity_count == ents0
    assert len(world.resources.breaks) == 50


def test_rebreak_depth_is_limited(world):
    e = spawn_body(world, cube(), (0.0, 3.0, 0.0),
                   destructible=Destructible(seeds=10, rebreak=True, max_depth=2, min_volume=0.0))
    frags = break_entity(world, e)
    d = [world.get(f, Destructible) for f in frags]
    assert all(x is not None and x.depth == 1 for x in d)
    grand = break_entity(world, frags[0])
    assert grand and all(world.get(f, Destructible) is None for f in grand)
    assert all(world.get(f, FragmentOf).parent == frags[0] for f in grand)


@pytest.mark.parametrize("mode", ["immediate", "budgeted"])
def test_scripted_break_request_and_one_upload_per_break(mode):
    r = FakeRenderer()
    w = make_world(renderer=r, settings={"break_mode": mode})
    try:
        e = spawn_body(w, cylinder(), (0, 1, 0), name="target", destructible=Destructible(seeds=50))
        w.resources.script.add(0.1, BreakRequest(find_entity(w, "target")))
        g = Game(w, order=[s for s in ORDER if s != "render"])
        g.run_for(0.3)
        assert not w.alive(e)
        n = len(list(w.query(FragmentOf)))
        if mode == "immediate":
            assert r.batches == [n]         # one upload, in the frame of the break
        else:
            assert sum(r.batches) == n and len(r.batches) < n    # a few slices, each one upload
        assert len(r.live) == n and not r.hidden  # the intact mesh was removed, every fragment shown
        rec = w.resources.breaks[0]
        slack = 1 / 60 if mode == "immediate" else 0.15
        assert rec.time == pytest.approx(0.1 + slack / 2, abs=slack / 2 + 1 / 60)
        assert rec.requested_time == pytest.approx(0.1, abs=1 / 60) or mode == "immediate"
        reset(w)
        assert not r.live
    finally:
        release(w)


def test_fracture_budget_refuses_a_huge_estimate(world, caplog):
    from game.fracture_cost import estimate_fracture_ms

    # a 1M-triangle mesh at 100 seeds is far over the default 50 ms budget
    assert estimate_fracture_ms(1_000_000, 100, "surface") > world.resources.settings.destruction.fracture_budget_ms
    # the cylinder now looks like a huge mesh
    world.resources.settings = world.resources.settings.with_overrides(fracture_budget_ms=0.01)
    e = _cylinder_on_ground(world)
    ph = world.resources.physics
    n = ph.body_count()
    with caplog.at_level(logging.WARNING):
        assert break_entity(world, e) is None
        assert break_entity(world, e) is None  # refused again, silently
    assert world.alive(e) and world.has(e, RigidBody) and ph.body_count() == n
    warns = [r for r in caplog.records if r.levelno >= logging.WARNING]
    assert len(warns) == 1 and "budget" in warns[0].getMessage()


def test_fracture_budget_reduces_the_seed_count(world, caplog):
    from game.fracture_cost import COST_MODEL

    m = COST_MODEL["surface"]
    tris = len(cylinder().faces)
    # room for about 5 seeds
    k = tris / 1000
    world.resources.settings = world.resources.settings.with_overrides(
        fracture_budget_ms=m["base"] + m["per_ktri"] * k + 5.5 * (m["per_seed"] + m["per_seed_ktri"] * k))
    e = _cylinder_on_ground(world, seeds=100)
    with caplog.at_level(logging.WARNING):
        frags = break_entity(world, e)
    assert frags and not world.has(e, RigidBody)
    assert len(frags) <= 12  # 5 seeds on the cylinder (a seed's caps may split), not ~60 fragments
    warns = [r for r in caplog.records if r.levelno >= logging.WARNING]
    assert len(warns) == 1 and "reduced from 100 to 5 seeds" in warns[0].getMessage()


def test_cost_model_tells_convex_from_non_convex_volume_meshes():
    import pybullet_data
    import trimesh

    from game.fracture_cost import estimate_fracture_ms

    bunny = trimesh.load(f"{pybullet_data.getDataPath()}/bunny.obj", force="mesh")
    cyl = cylinder()
    assert estimate_fracture_ms(len(cyl.faces), 100, "volume", cyl) < 16.7
    assert estimate_fracture_ms(len(bunny.faces), 100, "volume", bunny) > 50.0


def test_spawn_prepares_the_mesh_at_load(world):
    from fracture import surface

    e = _cylinder_on_ground(world)
    mesh = shape_mesh(world.get(e, Shape))
    assert surface._CACHE_KEY in mesh._cache.cache  # prepared before any break


def test_reset_frees_pybullet_state(world):
    ph = world.resources.physics
    g = Game(world)
    for _ in range(3):
        e = _cylinder_on_ground(world)
        world.events.post(BreakRequest(e))
        g.frame(1 / 60)
        reset(world)
        assert ph.body_count() == 1 and ph.dynamic_count() == 0
    # the world still works after the reset: ground, gravity
    e = spawn_body(world, cube(0.5), (0.0, 2.0, 0.0))
    g.run_for(1.5)
    from game.components import Transform

    assert abs(world.get(e, Transform).position[1] - 0.25) < 1e-2


@pytest.mark.parametrize("shape", ["cube", "cylinder"])
@pytest.mark.parametrize("seeds", [10, 50, 100])
def test_release_is_still(shape, seeds):
    assert release_max_speed(shape, seeds, method="surface") < 0.01


@pytest.mark.parametrize("shape", ["cube", "cylinder"])
@pytest.mark.parametrize("seeds", [10, 50, 100])
def test_volume_release_is_still(shape, seeds):
    """Real 3D cells are convex and disjoint: released at rest, they stay at rest."""
    assert release_max_speed(shape, seeds, method="volume") < 0.05


def test_volume_fragment_breaks_again_at_the_impact(world):
    e = spawn_body(world, cube(), (0.0, 3.0, 0.0),
                   destructible=Destructible(seeds=8, method="volume", rebreak=True, max_depth=2, min_volume=1e-3))
    frags = break_entity(world, e, impact=np.array([0.4, 3.4, 0.4]))
    vols = {f: shape_mesh(world.get(f, Shape)).volume for f in frags}
    breakable = [f for f in frags if world.get(f, Destructible) is not None]
    assert breakable and all(vols[f] >= 1e-3 for f in breakable)
    assert all(world.get(f, Destructible) is None for f in frags if vols[f] < 1e-3)
    target = max(breakable, key=vols.get)
    grand = break_entity(world, target)
    assert grand and len(grand) > 1
    assert sum(shape_mesh(world.get(f, Shape)).volume for f in grand) == pytest.approx(vols[target], rel=1e-4)
    assert all(world.get(f, Destructible) is None for f in grand)


@pytest.mark.parametrize("options", [None, (6, 0.02)])
@pytest.mark.parametrize("seeds", [10, 50, 100])
def test_collider_pieces_respect_cap_and_tolerance(seeds, options):
    """At most ``collider_pieces`` convex pieces per fragment; a nearly convex fragment is one hull."""
    from scipy.spatial import ConvexHull

    from game.colliders import collider_pieces_batch
    from game.settings import DestructionSettings
    from game.break_plan import validated_fragments

    mesh = cylinder()
    frags = fracture.fracture_mesh(mesh, seeds, seed=np.random.default_rng(seeds))
    fr, verts, faces, vols, coms, _ = validated_fragments(frags, mesh)
    hulls = [np.asarray(f.hull_vertices, dtype=np.float64) - coms[i] for i, f in enumerate(fr)]
    defaults = DestructionSettings()
    cap, tol = options or (defaults.collider_pieces, defaults.collider_convex_tolerance)
    pieces = collider_pieces_batch(fr, verts, faces, vols, coms, hulls, cap, 0.003, 0.25, tol)
    for i, pc in enumerate(pieces):
        n = 1 if isinstance(pc, np.ndarray) else len(pc)
        assert 1 <= n <= cap
        if ConvexHull(hulls[i]).volume <= (1 + tol) * vols[i]:
            assert n == 1


def test_fragments_collide_with_each_other_once_separated(world):
    """After the break and the landing every fragment has its normal filter back and none sinks into another."""
    e = spawn_body(world, cylinder(), (0.0, 1.5, 0.0), density=500, name="cyl", destructible=Destructible(seeds=50))
    world.events.post(BreakRequest(e))
    g = Game(world)
    g.run_for(4.0)
    assert not world.alive(e)
    assert not world.resources.ghosts.groups              # every sibling was released
    ph = world.resources.physics
    ids = [rb.body_id for _, rb, _f in world.query(RigidBody, FragmentOf)]
    deepest = min((ph.closest_distance(a, b, 0.0) or 0.0) for k, a in enumerate(ids) for b in ids[k + 1:])
    assert deepest > -0.01                                   # resting contacts, no sibling inside another
    from game.components import Transform

    assert all(tr.position[1] > 0.0 for _, tr, _f in world.query(Transform, FragmentOf))


def test_ghost_filter_only_where_colliders_may_overlap():
    """Colliders that lie inside their own fragments of a tiling need no ghost filter; hulls of a
    non-convex fragment, or surface fragments with their own apexes (which may overlap), do."""
    import trimesh
    import pybullet_data

    from game.colliders import collider_pieces_batch, colliders_disjoint
    from game.break_plan import validated_fragments

    def paths_for(mesh, method, seeds):
        fr = fracture.fracture_mesh(mesh, seeds, method=method, seed=3)
        keep, verts, faces, vols, coms, _ = validated_fragments(fr, mesh)
        hulls = [np.asarray(f.hull_vertices) - coms[i] for i, f in enumerate(keep)]
        _, paths = collider_pieces_batch(keep, verts, faces, vols, coms, hulls, with_paths=True)
        return keep, paths

    keep, paths = paths_for(cylinder(), "surface", 50)
    assert colliders_disjoint(keep, "surface", paths)          # one shared centre, convex or pyramids
    keep, paths = paths_for(cube(1.0), "volume", 20)
    assert colliders_disjoint(keep, "volume", paths)           # convex cells of a convex solid
    bunny = trimesh.load(f"{pybullet_data.getDataPath()}/bunny.obj", force="mesh")
    keep, paths = paths_for(bunny, "surface", 30)
    assert len({tuple(np.round(f.apex, 9)) for f in keep}) > 1
    assert not colliders_disjoint(keep, "surface", paths)      # per-patch apexes: fragments may overlap
    # a hull-path collider anywhere in the break turns the filter on
    assert not colliders_disjoint(keep[:2], "volume", ["convex", "general"])


def test_a_break_without_overlap_starts_no_ghost_group(world):
    e = spawn_body(world, cylinder(), (0.0, 1.0, 0.0), density=500, name="cyl", destructible=Destructible(seeds=30))
    out = break_entity(world, e)
    assert out and not world.resources.ghosts.groups
    ph = world.resources.physics
    ids = [rb.body_id for _, rb, _f in world.query(RigidBody, FragmentOf)]
    # no sibling pair starts within the 1 mm margins: nothing to push apart
    assert min((ph.closest_distance(a, b, 0.01) or 1.0) for k, a in enumerate(ids) for b in ids[k + 1:]) > 0.0


def test_a_contact_point_outside_the_mesh_is_logged_not_warned(world, caplog):
    """Contact points sit on inset colliders or inside the projectile: the library's snap onto the
    surface is routine in the game, so it goes to the log (debug), not out as a Python warning."""
    import warnings

    e = spawn_body(world, cube(1.0), (0.0, 0.5, 0.0), density=500, name="box",
                   destructible=Destructible(seeds=10, method="volume"))
    with warnings.catch_warnings(record=True) as caught, caplog.at_level(logging.DEBUG, "game.systems.breaking"):
        warnings.simplefilter("always")
        out = break_entity(world, e, impact=(0.0, 0.5, 0.53))          # 3 cm in front of the +z face
    assert out and not [w for w in caught if issubclass(w.category, fracture.FractureWarning)]
    assert any("impact point" in r.getMessage() and r.levelno == logging.DEBUG for r in caplog.records)
