"""Scenario specs to entities: meshes, placement, destructibles, the schedule of projectiles and breaks."""
import numpy as np
import pytest

from game import scenario
from game.components import Destructible, FragmentOf, Name, Projectile, RigidBody, Transform
from game.loop import Game
from game.populate import destructible_from, object_mesh, populate
from game.scene import make_world, release

SCENE = """
name = "t"
[[objects]]
name = "box"
shape = "cube"
position = [1.0, 0.5, 0.0]
rotation = [0.0, 90.0, 0.0]
scale = [2.0, 1.0, 1.0]
density = 300.0
[objects.destructible]
seeds = 12
method = "volume"
threshold = 7.0
[[objects]]
name = "floor"
shape = "cylinder"
position = [5.0, 1.0, 0.0]
static = true
[[breaks]]
object = "box"
time = 0.1
[[projectiles]]
time = 0.05
velocity = [0.0, 0.0, -2.0]
position = [1.0, 0.5, 3.0]
"""


@pytest.fixture
def world():
    w = make_world()
    yield w
    release(w)


def test_object_mesh_scales_and_destructible_from_copies_the_spec():
    sc = scenario.parse(SCENE)
    box, floor = sc.objects
    assert object_mesh(box).volume == pytest.approx(2.0)
    d = destructible_from(box)
    assert (d.seeds, d.method, d.threshold, d.density) == (12, "volume", 7.0, 300.0)
    assert destructible_from(floor) is None


def test_populate_places_every_object_and_schedules_every_event(world):
    sc = scenario.parse(SCENE)
    ids = populate(world, sc)
    assert set(ids) == {"box", "floor"} and world.entity_count == 2
    box = ids["box"]
    assert world.get(box, Name).value == "box" and world.get(box, Destructible).seeds == 12
    assert world.get(box, RigidBody).mass == pytest.approx(300.0 * 2.0)
    assert np.allclose(world.get(box, Transform).position, (1.0, 0.5, 0.0))   # a centred primitive: COM = position
    q = world.get(box, Transform).orientation
    assert abs(abs(q[1]) - np.sqrt(0.5)) < 1e-9                              # 90 degrees about Y
    assert world.get(ids["floor"], RigidBody).mass == 0.0
    assert [t for t, _ in sorted(world.resources.script.schedule, key=lambda e: e[0])] == [0.05, 0.1]


def test_the_schedule_fires_the_projectile_and_the_break(world):
    ids = populate(world, scenario.parse(SCENE))
    game = Game(world)
    game.run_for(0.06)
    assert len(list(world.query(Projectile))) == 1 and world.alive(ids["box"])
    game.run_for(0.2)                    # budgeted breaking: a few frames to the swap
    assert not world.alive(ids["box"])
    assert [b.object for b in world.resources.breaks] == ["box"]
    assert all(f.parent == ids["box"] for _, f in world.query(FragmentOf))
    assert not world.resources.script.schedule


def _areas(shape):
    """(interior, exterior) area of an entity's Shape."""
    t = np.asarray(shape.vertices)[np.asarray(shape.faces)]
    a = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    i = np.zeros(len(a), bool) if shape.interior is None else np.asarray(shape.interior, bool)
    return a[i].sum(), a[~i].sum()


@pytest.mark.parametrize("method", ["surface", "volume"])
def test_an_open_mesh_objects_caps_stay_interior_through_breaks(world, tmp_path, method):
    """A cube file without its top side: the repaired object's top is interior material (not the
    file's surface), so are its fragments' pieces of it, and a fragment broken again keeps its old
    cuts interior: at every generation the exterior area is the file's 5 m^2."""
    import warnings

    import fracture
    import trimesh

    from game.components import Shape
    from game.systems.breaking import break_entity

    box = fracture.cube()
    trimesh.Trimesh(box.vertices, box.faces[box.face_normals[:, 1] < 0.5], process=False).export(tmp_path / "open.obj")
    sc = scenario.parse(f"""
[[objects]]
name = "open"
shape = "mesh"
mesh = "open.obj"
position = [0.0, 3.0, 0.0]
[objects.destructible]
seeds = 6
method = "{method}"
rebreak = true
max_depth = 2
min_volume = 0.0
""", base_dir=tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fracture.FractureWarning)    # the repair is announced
        ids = populate(world, sc)
    shape = world.get(ids["open"], Shape)
    assert shape.interior is not None
    assert _areas(shape) == pytest.approx((1.0, 5.0), rel=1e-9)      # the hole's patch is interior
    frags = break_entity(world, ids["open"])
    assert frags and sum(_areas(world.get(f, Shape))[1] for f in frags) == pytest.approx(5.0, rel=1e-6)
    target = max(frags, key=lambda f: sum(_areas(world.get(f, Shape))))
    old_int, old_ext = _areas(world.get(target, Shape))
    grand = break_entity(world, target)
    assert grand and len(grand) > 1
    new = np.array([_areas(world.get(f, Shape)) for f in grand]).sum(axis=0)
    assert new[1] == pytest.approx(old_ext, rel=1e-6)                   # the old cuts did not turn exterior
    assert new[0] >= old_int * (1 - 1e-6)


def _volume(shape) -> float:
    """A Shape's enclosed volume (m^3)."""
    import trimesh

    return float(trimesh.Trimesh(shape.vertices, shape.faces, process=False).volume)


@pytest.fixture
def unbudgeted():
    """A world without the fracture budget (the surface teapot's estimate is over the default)."""
    w = make_world(settings={"fracture_budget_ms": None})
    yield w
    release(w)


@pytest.mark.parametrize("method", ["surface", "volume"])
def test_the_shared_teapot_is_a_scenario_object_that_breaks_into_closed_pieces(unbudgeted, method):
    """Issue 18's game case: ``shape = "mesh"`` accepts the open Utah teapot (``../shared/meshes``); the
    object is its winding-number solid with the caps interior, and its break gives watertight pieces
    whose exterior is the object's exterior (the file's surface), none of it lost or added."""
    import warnings

    import fracture

    from game.components import Shape
    from game.systems.breaking import break_entity
    from test_solid_repair import SHARED, _load

    _load("teapot.stl")                                                # skips, or fails on CI, without the folder
    world = unbudgeted
    sc = scenario.parse(f"""
[[objects]]
name = "teapot"
shape = "mesh"
mesh = "{SHARED / 'teapot.stl'}"
scale = [0.05, 0.05, 0.05]
position = [0.0, 3.0, 0.0]
[objects.destructible]
seeds = 12
method = "{method}"
""")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fracture.FractureWarning)    # the repair is announced
        ids = populate(world, sc)
    shape = world.get(ids["teapot"], Shape)
    cap, ext = _areas(shape)
    assert shape.interior is not None and cap > 0 and ext > 0
    frags = break_entity(world, ids["teapot"])
    assert len(frags) > 1
    pieces = [world.get(f, Shape) for f in frags]
    import trimesh

    for s in pieces:
        m = trimesh.Trimesh(s.vertices, s.faces, process=False)
        assert m.is_watertight and m.is_winding_consistent and m.volume > 0
    got = np.array([_areas(s) for s in pieces]).sum(axis=0)
    assert got[1] == pytest.approx(ext, rel=1e-6)                     # the caps stayed interior
    assert got[0] >= cap * (1 - 1e-6)
    # the pieces are the solid: the surface method's fans, which do not tile it, fell back
    assert sum(map(_volume, pieces)) == pytest.approx(_volume(shape), rel=1e-3)


@pytest.mark.parametrize("method", ["surface", "volume"])
def test_a_mesh_open_at_its_uv_seams_breaks_into_pieces_that_are_its_solid(unbudgeted, method, caplog):
    """pybullet_data's duck is closed only once welded: the object is marked repaired, so its surface
    break checks the thesis's fans (they do not tile the duck) and falls back to the volume method,
    logged; a closed file (the bunny) is not marked."""
    import logging

    from game.components import Shape
    from game.systems.breaking import break_entity

    sc = scenario.parse(f"""
[[objects]]
name = "duck"
shape = "mesh"
mesh = "pybullet_data:duck.obj"
scale = [0.3, 0.3, 0.3]
position = [0.0, 1.0, 0.0]
[objects.destructible]
seeds = 12
method = "{method}"
[[objects]]
name = "bunny"
shape = "mesh"
mesh = "pybullet_data:bunny.obj"
position = [3.0, 1.0, 0.0]
[objects.destructible]
seeds = 8
""")
    world = unbudgeted
    ids = populate(world, sc)
    assert world.get(ids["duck"], Destructible).repaired and not world.get(ids["bunny"], Destructible).repaired
    shape = world.get(ids["duck"], Shape)
    with caplog.at_level(logging.WARNING):
        frags = break_entity(world, ids["duck"])
    assert len(frags) > 1
    pieces = [world.get(f, Shape) for f in frags]
    assert sum(map(_volume, pieces)) == pytest.approx(_volume(shape), rel=1e-3)
    fell_back = [r for r in caplog.records if "tile" in r.getMessage()]
    assert len(fell_back) == (1 if method == "surface" else 0)
    assert all(not world.get(f, Destructible).repaired for f in frags if world.get(f, Destructible))
