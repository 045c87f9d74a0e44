"""fracture.finish: mass properties, collider points, planar UVs and the Fragment record it builds."""
import numpy as np
import pytest
import trimesh
from scipy.spatial import ConvexHull

import fracture
from fracture import Fragment, capped_hull_vertices, fragment_arrays, mass_properties, mass_properties_batch, prepare_mesh
from fracture.finish import cross3, fibonacci_directions, make_fragment, planar_uv, support_points, support_points_batch


def _solids():
    torus = trimesh.creation.torus(1.0, 0.35, 24, 12)
    torus.apply_translation([0.3, -0.2, 0.1])
    box = trimesh.creation.box(extents=(1.0, 2.0, 0.5))
    box.apply_transform(trimesh.transformations.rotation_matrix(0.7, [1.0, 2.0, 3.0], [0.5, 0.0, 0.0]))
    return [fracture.icosphere(0.5, 3), fracture.cylinder(), box, torus]


@pytest.mark.parametrize("k", range(4))
def test_mass_properties_match_trimesh(k):
    m = _solids()[k]
    vol, com = mass_properties(m.vertices, m.faces)
    assert vol == pytest.approx(m.volume, rel=1e-12)
    np.testing.assert_allclose(com, m.center_mass, atol=1e-12)
    # any reference point gives the same solid (an apex of a fan, here a vertex)
    vol2, com2 = mass_properties(m.vertices, m.faces, ref=m.vertices[0])
    assert vol2 == pytest.approx(vol, rel=1e-12)
    np.testing.assert_allclose(com2, com, atol=1e-12)
    # inward winding: negative volume
    assert mass_properties(m.vertices, m.faces[:, ::-1])[0] == pytest.approx(-vol, rel=1e-12)


def test_mass_properties_batch_matches_trimesh():
    ms = _solids()
    vols, centres, inertia = mass_properties_batch([m.vertices for m in ms], [m.faces for m in ms])
    assert vols.shape == (4,) and centres.shape == (4, 3) and inertia.shape == (4, 3, 3)
    for m, v, c, i in zip(ms, vols, centres, inertia):
        assert v == pytest.approx(m.volume, rel=1e-12)
        np.testing.assert_allclose(c, m.center_mass, atol=1e-12)
        np.testing.assert_allclose(i, m.moment_inertia, atol=1e-12 * np.abs(m.moment_inertia).max())  # density 1
        np.testing.assert_allclose(i, i.T, atol=0)
    # explicit reference points, one per mesh
    v2, c2, i2 = mass_properties_batch([m.vertices for m in ms], [m.faces for m in ms], refs=[m.vertices[0] for m in ms])
    np.testing.assert_allclose(v2, vols, rtol=1e-12)
    np.testing.assert_allclose(c2, centres, atol=1e-12)


def test_fibonacci_directions_and_cross3():
    d = fibonacci_directions(64)
    assert d.shape == (3, 64) and d.flags.c_contiguous
    np.testing.assert_allclose(np.linalg.norm(d, axis=0), 1.0, rtol=1e-12)
    assert fibonacci_directions(64) is d  # cached
    assert np.linalg.norm(d.mean(axis=1)) < 0.01  # spread evenly: no preferred direction
    a, b = np.random.default_rng(0).normal(size=(2, 50, 3))
    np.testing.assert_array_equal(cross3(a, b), np.cross(a, b))
    np.testing.assert_array_equal(cross3(a[:1], b), np.cross(a[:1], b))  # broadcasting


def test_make_fragment_fields():
    c = fracture.icosphere(subdivisions=3)
    p = prepare_mesh(c)
    fr = make_fragment(p.vertices, p.faces, np.zeros(len(p.faces), bool), source_faces=np.arange(len(p.faces)))
    assert fr.mesh.is_watertight and fr.mesh.is_winding_consistent
    assert fr.volume == pytest.approx(c.volume, rel=1e-9)
    np.testing.assert_allclose(fr.center_mass, c.center_mass, atol=1e-9)
    assert 4 <= len(fr.hull_vertices) <= 64
    assert fr.interior.shape == (len(p.faces),)


def test_capped_hull():
    pts = np.random.default_rng(1).normal(size=(500, 3))
    h = capped_hull_vertices(pts, cap=16)
    assert 4 <= len(h) <= 16
    flat = np.c_[np.random.default_rng(2).random((10, 2)), np.zeros(10)]
    assert len(capped_hull_vertices(flat)) <= 10


def test_support_points_are_hull_vertices():
    from scipy.spatial import ConvexHull

    from fracture.finish import support_points, support_points_batch

    pts = np.random.default_rng(3).normal(size=(2000, 3))
    hv = set(map(tuple, pts[ConvexHull(pts).vertices]))
    s = support_points(pts, 64)
    assert 4 <= len(s) <= 64 and all(tuple(x) in hv for x in s)
    assert len(capped_hull_vertices(pts)) <= 64
    sets = support_points_batch(np.vstack([pts, pts[:30]]), np.array([0, 2000, 2030]))
    np.testing.assert_array_equal(np.sort(sets[0], axis=0), np.sort(s, axis=0))
    assert len(sets[1]) == 30  # small sets are kept whole




def test_capped_hull_is_the_exact_hull_for_few_points():
    pts = np.random.default_rng(4).normal(size=(40, 3))
    h = capped_hull_vertices(pts, cap=64)
    ref = pts[ConvexHull(pts).vertices]
    assert sorted(map(tuple, h)) == sorted(map(tuple, ref))
    assert h.dtype == np.float64 and h.shape[1] == 3
    # more points than the cap: support points, every one a hull vertex
    many = np.random.default_rng(5).normal(size=(3000, 3))
    hv = set(map(tuple, many[ConvexHull(many).vertices]))
    capped = capped_hull_vertices(many, cap=32)
    assert len(capped) <= 32 and all(tuple(x) in hv for x in capped)


def test_support_points_maximise_every_direction():
    p = np.random.default_rng(6).normal(size=(500, 3))
    s = support_points(p, 16)
    d = fibonacci_directions(16)
    np.testing.assert_array_equal((s @ d).max(axis=0), (p @ d).max(axis=0))


def test_planar_uv_projects_on_the_dominant_axis_plane():
    pos = np.array([[1.0, 2.0, 3.0], [1.0, 2.0, 3.0], [1.0, 2.0, 3.0]])
    nrm = np.array([[0.1, 0.9, 0.2], [-0.9, 0.1, 0.2], [0.1, 0.2, -0.9]])  # y, x, z dominant
    uv = planar_uv(pos, nrm, scale=2.0)
    assert uv.shape == (3, 2) and uv.dtype == np.float64
    np.testing.assert_array_equal(uv, [[2.0, 6.0], [6.0, 4.0], [2.0, 4.0]])  # (x, z), (z, y), (x, y)


def test_fragment_arrays_are_public_and_lazy():
    c = fracture.cube()
    p = prepare_mesh(c)
    fr = make_fragment(p.vertices, p.faces, np.zeros(12, bool), convex=True)
    v, f = fr.arrays()
    assert v.shape == (8, 3) and v.dtype == np.float64 and f.shape == (12, 3) and f.dtype == np.int64
    np.testing.assert_array_equal(v, p.vertices)
    np.testing.assert_array_equal(f, p.faces)
    assert fr.convex is True and make_fragment(p.vertices, p.faces, np.zeros(12, bool)).convex is None
    assert fragment_arrays(fr)[0] is v  # the same arrays, nothing copied or built
    # a replaced mesh is what the arrays then describe
    fr.mesh = trimesh.Trimesh(p.vertices * 2.0, p.faces, process=False)
    np.testing.assert_array_equal(fr.arrays()[0], p.vertices * 2.0)
    # a Fragment built by hand reads its mesh
    plain = Fragment(mesh=c, interior=np.zeros(12, bool), volume=1.0, center_mass=np.zeros(3), hull_vertices=c.vertices)
    np.testing.assert_array_equal(plain.arrays()[1], c.faces)
    assert plain.convex is None
    with pytest.raises(ValueError, match="interior"):
        make_fragment(p.vertices, p.faces, np.zeros(5, bool))


def test_fracture_results_report_convexity():
    """Convex paths say True, the surface method True or False, the volume method's boolean path None."""
    assert all(f.convex is True for f in fracture.fracture_mesh(fracture.cylinder(), 10, "volume", seed=0))
    assert {f.convex for f in fracture.fracture_mesh(fracture.cylinder(), 10, "surface", seed=0)} <= {True, False}
    torus = trimesh.creation.torus(1.0, 0.35, 24, 12)
    assert all(f.convex is None for f in fracture.fracture_mesh(torus, 10, "volume", seed=0))
