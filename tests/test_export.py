"""game.export: a GLB that tools import as one object per fragment, two material slots each."""
import numpy as np
import pygltflib
import pytest
import trimesh

import fracture
from game.export import fragment_primitives, write_glb


def _read(doc, index):
    """The array behind accessor ``index`` of a loaded GLB."""
    acc = doc.accessors[index]
    view = doc.bufferViews[acc.bufferView]
    blob = doc.binary_blob()
    dtype = {pygltflib.FLOAT: np.float32, pygltflib.UNSIGNED_INT: np.uint32}[acc.componentType]
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3}[acc.type]
    start = view.byteOffset + (acc.byteOffset or 0)
    return np.frombuffer(blob, dtype, acc.count * width, start).reshape(acc.count, width)


@pytest.fixture(scope="module", params=["surface", "volume"])
def written(request, tmp_path_factory):
    mesh = trimesh.creation.icosphere(subdivisions=2)
    pieces = fracture.fracture_mesh(mesh, n_seeds=12, method=request.param, seed=4)
    path = tmp_path_factory.mktemp("glb") / "f.glb"
    write_glb(pieces, path)
    return pieces, pygltflib.GLTF2.load(str(path))


def test_one_node_and_mesh_per_fragment(written):
    pieces, doc = written
    assert len(doc.nodes) == len(pieces) == len(doc.meshes)
    assert [n.name for n in doc.nodes] == [f"fragment_{i:03d}" for i in range(len(pieces))]
    assert doc.scenes[doc.scene].nodes == list(range(len(pieces)))
    assert sorted(m.name for m in doc.materials) == ["inside", "outside"]


def test_primitives_match_each_fragment(written):
    pieces, doc = written
    names = [m.name for m in doc.materials]
    for node, frag in zip(doc.nodes, pieces):
        mesh = doc.meshes[node.mesh]
        inside = np.asarray(frag.interior, bool)
        want = {"outside": int((~inside).sum()), "inside": int(inside.sum())}
        want = {k: v for k, v in want.items() if v}
        got = {names[p.material]: _read(doc, p.indices).size // 3 for p in mesh.primitives}
        assert got == want                      # triangles per material = the fragment's
        assert len(mesh.primitives) == len(want)
        # every primitive shares one set of attributes with normals and UVs
        attrs = {(p.attributes.POSITION, p.attributes.NORMAL, p.attributes.TEXCOORD_0) for p in mesh.primitives}
        assert len(attrs) == 1
        pos_i, nrm_i, uv_i = attrs.pop()
        pos, nrm = _read(doc, pos_i), _read(doc, nrm_i)
        assert _read(doc, uv_i).shape == (len(pos), 2)
        assert np.allclose(np.linalg.norm(nrm, axis=1), 1.0, atol=1e-5)
        # the welded triangles still enclose the fragment's volume
        tri = np.concatenate([_read(doc, p.indices).reshape(-1, 3) for p in mesh.primitives])
        back = trimesh.Trimesh(pos.astype(np.float64), tri, process=False)
        assert back.volume == pytest.approx(frag.volume, rel=1e-4)
        assert node.extras["volume"] == pytest.approx(frag.volume)
        assert np.allclose(node.extras["center_mass"], frag.center_mass)


def test_fragment_without_interior_has_one_primitive():
    box = trimesh.creation.box()
    frag = fracture.Fragment(mesh=box, interior=np.zeros(len(box.faces), bool), volume=float(box.volume),
                             center_mass=np.zeros(3), hull_vertices=np.asarray(box.vertices))
    attrs, faces = fragment_primitives(frag)
    assert list(faces) == ["outside"] and len(faces["outside"]) == 12
    assert attrs.shape[1] == 8
    assert len(attrs) == 24                     # a box's corners: 8 positions x 3 crease normals
