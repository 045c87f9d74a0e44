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
