"""fracture.adjacency: the bonds between fragments (shared cut faces and their area)."""
import numpy as np
import pytest
import trimesh

import fracture
from fracture import Fragment


def _box_fragment(center, size=(1.0, 1.0, 1.0), interior_axis=None):
    """A box fragment; every face is interior (a cut) unless ``interior_axis`` limits it to faces normal to that axis."""
    m = trimesh.creation.box(size)
    m.apply_translation(center)
    interior = np.ones(len(m.faces), bool)
    if interior_axis is not None:
        interior = np.abs(m.face_normals[:, interior_axis]) > 0.5
    return Fragment(m, interior, float(m.volume), np.asarray(m.center_mass), np.asarray(m.vertices))


def test_two_boxes_share_one_face():
    a, b = _box_fragment((0, 0, 0)), _box_fragment((1, 0, 0))
    bo = fracture.bonds([a, b])
    assert bo.pairs.tolist() == [[0, 1]]
    assert bo.area[0] == pytest.approx(1.0, rel=1e-9)
    np.testing.assert_allclose(bo.centroid[0], [0.5, 0, 0], atol=1e-9)
    np.testing.assert_allclose(bo.normal[0], [1, 0, 0], atol=1e-9)        # out of fragment 0, into 1
    np.testing.assert_allclose(bo.lo[0], [0.5, -0.5, -0.5], atol=1e-9)
    np.testing.assert_allclose(bo.hi[0], [0.5, 0.5, 0.5], atol=1e-9)


def test_partial_overlap_is_the_overlap_area():
    # shifted by 0.5 in y and 0.25 in z: the shared part of the face is 0.5 x 0.75
    a, b = _box_fragment((0, 0, 0)), _box_fragment((1, 0.5, 0.25))
    bo = fracture.bonds([a, b])
    assert bo.area[0] == pytest.approx(0.375, rel=1e-9)
    np.testing.assert_allclose(bo.centroid[0], [0.5, 0.25, 0.125], atol=1e-9)


def test_exterior_faces_and_gaps_are_no_bond():
    a = _box_fragment((0, 0, 0), interior_axis=1)        # only its y faces are cuts: the x face is surface
    b = _box_fragment((1, 0, 0))
    assert len(fracture.bonds([a, b])) == 0
    c = _box_fragment((1.001, 0, 0))                      # a millimetre apart: not touching
    assert len(fracture.bonds([_box_fragment((0, 0, 0)), c])) == 0
    assert len(fracture.bonds([_box_fragment((0, 0, 0))])) == 0


def test_coplanar_faces_facing_the_same_way_are_no_bond():
    # side by side in x: their +y faces are coplanar but face the same way; only the x faces are shared
    a, b = _box_fragment((0, 0, 0)), _box_fragment((1, 0, 0))
    bo = fracture.bonds([a, b])
    assert len(bo) == 1 and bo.area[0] == pytest.approx(1.0)


@pytest.mark.parametrize("method", ["volume", "surface"])
@pytest.mark.parametrize("shape", ["cube", "cylinder"])
def test_bonds_cover_every_cut_face(method, shape):
    """On a convex solid every cut face is shared by exactly one neighbour: per fragment, the bond areas
    add up to the area of its interior faces, measured on the fragment meshes."""
    mesh = fracture.shape_by_name(shape)
    frags = fracture.fracture_mesh(mesh, 40, method=method, seed=3)
    bo = fracture.bonds(frags)
    assert len(bo) > len(frags) // 2
    assert (bo.pairs[:, 0] < bo.pairs[:, 1]).all()
    assert len({tuple(p) for p in bo.pairs.tolist()}) == len(bo)         # each pair once
    assert (bo.area > 0).all()
    interior_area = np.array([f.mesh.area_faces[np.asarray(f.interior, bool)].sum() for f in frags])
    bonded = np.bincount(bo.pairs.ravel(), weights=np.repeat(bo.area, 2), minlength=len(frags))
    np.testing.assert_allclose(bonded, interior_area, rtol=1e-6, atol=1e-9)
    # a volume bond is one planar facet: its centroid lies on both fragments' surfaces (a surface-method
    # bond may join several fan faces on different planes, whose mean point is inside)
    for (i, j), c in zip(bo.pairs[:12] if method == "volume" else [], bo.centroid[:12]):
        for k in (i, j):
            _, dist, _ = trimesh.proximity.closest_point(frags[k].mesh, c[None])
            assert dist[0] < 1e-6
    # the box of a bond holds its centroid
    assert ((bo.lo <= bo.centroid + 1e-12) & (bo.centroid <= bo.hi + 1e-12)).all()


def test_bonds_are_the_same_from_arrays():
    frags = fracture.fracture_mesh(fracture.cube(), 20, method="volume", seed=1)
    a = fracture.bonds(frags)
    b = fracture.bonds_from_arrays([f.arrays()[0] for f in frags], [f.arrays()[1] for f in frags],
                                   [f.interior for f in frags])
    np.testing.assert_array_equal(a.pairs, b.pairs)
    np.testing.assert_allclose(a.area, b.area)


@pytest.mark.parametrize("method", ["volume", "surface"])
def test_partners_name_the_one_neighbour_that_covers_each_cut_face(method):
    """Per face, the neighbour covering it: a bonded one; together the covered faces of a pair are twice
    its bond's area (both sides); on a convex solid every cut face is covered, and no exterior one is."""
    frags = fracture.fracture_mesh(fracture.cylinder(), 40, method=method, seed=3)
    bo, partners = fracture.bonds(frags, partners=True)
    plain = fracture.bonds(frags)
    np.testing.assert_array_equal(bo.pairs, plain.pairs)                  # the bonds do not change
    np.testing.assert_allclose(bo.area, plain.area)
    bonded = {tuple(p) for p in bo.pairs.tolist()}
    covered = np.zeros(len(bo))
    index = {tuple(p): k for k, p in enumerate(bo.pairs.tolist())}
    for i, (f, part) in enumerate(zip(frags, partners)):
        interior = np.asarray(f.interior, bool)
        assert part.shape == (len(f.mesh.faces),)
        assert (part[~interior] == -1).all() and (part[interior] >= 0).all()
        assert (part != i).all()
        for j in np.unique(part[part >= 0]):
            key = (min(i, int(j)), max(i, int(j)))
            assert key in bonded
            covered[index[key]] += f.mesh.area_faces[part == j].sum()
    np.testing.assert_allclose(covered, 2.0 * bo.area, rtol=1e-9)


def test_a_face_covered_only_in_part_has_no_partner():
    a = trimesh.creation.box((1, 1, 1))
    b = trimesh.creation.box((1, 1, 1))
    b.apply_translation((1.0, 0.3, 0.0))           # touching a's +x side over 70 % of it
    c = trimesh.creation.box((1, 1, 1))
    c.apply_translation((1.0, 0.0, 0.0))           # touching a's +x side over all of it
    for other, whole in ((b, False), (c, True)):
        bo, (pa, pb) = fracture.bonds_from_arrays([a.vertices, other.vertices], [a.faces, other.faces],
                                                  partners=True)
        plus_x = a.face_normals[:, 0] > 0.5
        assert len(bo) == 1
        assert ((pa[plus_x] == 1).all() if whole else (pa[plus_x] == -1).all())
        assert (pa[~plus_x] == -1).all()
    _, none = fracture.bonds_from_arrays([a.vertices], [a.faces], partners=True)   # one fragment: nothing
    assert (none[0] == -1).all()
