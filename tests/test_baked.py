"""game.baked.load_baked: fracture -> export -> load_baked gives back the same fragments."""
import os

import numpy as np
import pytest
import trimesh

import fracture
from game.baked import load_baked
from game.errors import UsageError
from game.export import write_glb

pybullet_data = pytest.importorskip("pybullet_data")
BUNNY = os.path.join(pybullet_data.getDataPath(), "bunny.obj")


@pytest.mark.parametrize("shape,method", [("bunny", "volume"), ("bunny", "surface"), ("box", "volume")])
def test_round_trip(tmp_path, shape, method):
    mesh = (trimesh.load(BUNNY, force="mesh", process=False) if shape == "bunny"
            else trimesh.creation.box(extents=(1.0, 0.5, 2.0)))
    pieces = fracture.fracture_mesh(mesh, n_seeds=12, method=method, seed=4)
    path = tmp_path / "f.glb"
    write_glb(pieces, path)
    baked = load_baked(path)
    assert len(baked) == len(pieces)
    for a, b in zip(pieces, baked):
        assert isinstance(b, fracture.Fragment)
        assert b.volume == a.volume                                     # the extras: exact
        np.testing.assert_array_equal(b.center_mass, a.center_mass)
        assert b.mesh.is_watertight                                     # welded back into a closed solid
        assert b.mesh.volume == pytest.approx(a.volume, rel=1e-4)       # float32 positions in the file
        # interior flags: the same faces (the file orders them outside first), so same count and area
        assert len(b.interior) == len(a.interior) == len(b.mesh.faces)
        assert b.interior.sum() == a.interior.sum()
        assert b.mesh.area_faces[b.interior].sum() == pytest.approx(a.mesh.area_faces[a.interior].sum(), rel=1e-4)
        assert b.uv is not None and b.uv.shape == (len(b.mesh.vertices), 2)
        assert 4 <= len(b.hull_vertices) and b.convex is None
    # what the export writes from a loaded fragment is the file it came from (nothing lost for rendering)
    again = tmp_path / "g.glb"
    write_glb(baked, again)
    assert len(load_baked(again)) == len(pieces)


def test_baked_by_bake_reads_too(tmp_path):
    """A GLB with shatter bake's record in asset.extras reads the same (the record is ignored)."""
    import pygltflib

    from game.export import fragments_gltf

    pieces = fracture.fracture_mesh(trimesh.creation.box(), n_seeds=6, method="volume", seed=0)
    doc = fragments_gltf(pieces)
    doc.asset.extras = {"shatter_bake": {"seeds": 6}}
    (tmp_path / "b.glb").write_bytes(b"".join(doc.save_to_bytes()))
    assert [p.volume for p in load_baked(tmp_path / "b.glb")] == [p.volume for p in pieces]
    assert pygltflib.GLTF2.load_binary(str(tmp_path / "b.glb")).asset.extras["shatter_bake"]["seeds"] == 6


@pytest.mark.parametrize("case", ["missing", "garbage", "foreign"])
def test_bad_files_name_the_file(tmp_path, case):
    path = tmp_path / "x.glb"
    if case == "garbage":
        path.write_bytes(b"not a glb at all")
    elif case == "foreign":  # a GLB, but of a plain mesh, not fragments
        trimesh.creation.box().export(path)
    with pytest.raises(UsageError) as info:
        load_baked(path)
    msg = str(info.value)
    assert str(path) in msg and "\n" not in msg


# -- baked fractures in the game ([objects.destructible] baked) ------------------------------------
def _baked_scenario(tmp_path, support="none", extra=""):
    import trimesh

    mesh = trimesh.creation.box((1.0, 0.6, 0.8))
    mesh.export(tmp_path / "crate.obj")
    frags = fracture.fracture_mesh(mesh, 25, method="volume", seed=5)
    write_glb(frags, tmp_path / "crate.glb")
    (tmp_path / "crate.toml").write_text(f"""
name = "baked"
duration = 1.0
[[objects]]
name = "crate"
shape = "mesh"
mesh = "crate.obj"
position = [0.0, 2.0, 0.0]
{extra}
[objects.destructible]
baked = "crate.glb"
support = "{support}"
[[breaks]]
time = 0.2
object = "crate"
""")
    return frags, tmp_path / "crate.toml"


@pytest.mark.parametrize("mode", ["budgeted", "immediate"])
def test_a_baked_destructible_breaks_into_exactly_its_baked_fragments(tmp_path, mode):
    from game import populate, scenario
    from game.components import FragmentOf, Shape
    from game.loop import Game
    from game.scene import make_world, release

    frags, path = _baked_scenario(tmp_path)
    sc = scenario.load(path)
    w = make_world(None, seed=0, gravity=False, settings={"break_mode": mode, "rest_despawn_s": None})
    try:
        populate.populate(w, sc)
        Game(w).run_for(0.5)
        rec = w.resources.breaks[0]
        assert rec.baked and rec.fracture_ms < 1.0 and rec.fragments == len(frags) == rec.bodies_created
        pieces = [(s.vertices, s.faces, s.interior) for _, _f, s in w.query(FragmentOf, Shape)]
        assert len(pieces) == len(frags)
        vols = sorted(fracture.mass_properties_batch([v for v, _, _ in pieces], [f for _, f, _ in pieces])[0])
        np.testing.assert_allclose(vols, sorted(f.volume for f in frags), rtol=1e-5)
        assert sorted(int(i.sum()) for _, _, i in pieces) == sorted(int(f.interior.sum()) for f in frags)
    finally:
        release(w)


def test_a_baked_fracture_composes_with_the_support_graph(tmp_path):
    from game import populate, scenario
    from game.loop import Game
    from game.scene import make_world, release

    frags, path = _baked_scenario(tmp_path, support="graph")
    text = path.read_text().replace('object = "crate"', 'object = "crate"\nradius = 0.3\npoint = [0.5, 2.3, 0.4]')
    path.write_text(text)
    w = make_world(None, seed=0, gravity=False)
    try:
        populate.populate(w, scenario.load(path))
        Game(w).run_for(0.5)
        rec = w.resources.breaks[0]
        assert rec.baked and rec.islands >= 1 and rec.bodies_created < rec.fragments == len(frags)
    finally:
        release(w)


def test_baked_fragments_of_another_mesh_or_a_missing_file_are_scenario_errors(tmp_path):
    from game import populate, scenario
    from game.errors import ScenarioError
    from game.scene import make_world, release

    _, path = _baked_scenario(tmp_path, extra="scale = [2.0, 1.0, 1.0]")   # at twice the length: scaled too, fits
    w = make_world(None)
    try:
        populate.populate(w, scenario.load(path))
    finally:
        release(w)
    trimesh.creation.box((1.0, 1.0, 1.0)).export(tmp_path / "crate.obj")   # the mesh is not the one baked
    w = make_world(None)
    try:
        with pytest.raises(ScenarioError, match="not this object's mesh"):
            populate.populate(w, scenario.load(path))
    finally:
        release(w)
    with pytest.raises(ScenarioError, match="baked"):
        scenario.parse('[[objects]]\nname = "a"\n[objects.destructible]\nbaked = "nothere.glb"\n', base_dir=tmp_path)
    with pytest.raises(ScenarioError, match=r"\.glb"):
        scenario.parse('[[objects]]\nname = "a"\n[objects.destructible]\nbaked = "crate.obj"\n', base_dir=tmp_path)
