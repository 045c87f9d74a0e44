"""fracture.prepare.prepare_mesh and fracture.finish.make_fragment."""
import warnings

import numpy as np
import pytest
import trimesh

from fracture import FractureError, FractureWarning, shapes
from fracture.finish import capped_hull_vertices, make_fragment, mass_properties
from fracture.prepare import edge_topology, prepare_mesh, weld


def _unwelded_cube():
    c = shapes.cube()
    v = c.vertices[c.faces].reshape(-1, 3)
    return trimesh.Trimesh(v, np.arange(len(v)).reshape(-1, 3), process=False)


def test_weld_split_vertices():
    m = _unwelded_cube()
    assert len(m.vertices) == 36
    p = prepare_mesh(m)
    assert p.vertices.shape == (8, 3) and p.faces.shape == (12, 3)
    assert p.volume == pytest.approx(1.0, rel=1e-12)
    assert p.repairs == []
    _, nb, closed, consistent = edge_topology(p.faces, len(p.vertices))
    assert closed and consistent and (nb >= 0).all()
    np.testing.assert_array_equal(p.face_index, np.arange(12))


def test_weld_function_identity_and_merge():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 0, 0], [1, 0, 1e-12]], float)
    keep, inv = weld(v, 1e-9)
    np.testing.assert_array_equal(keep, [0, 1])
    np.testing.assert_array_equal(inv, [0, 1, 0, 1])
    keep, inv = weld(v[:2], 1e-9)
    np.testing.assert_array_equal(inv, [0, 1])


@pytest.mark.parametrize(
    "mesh, what",
    [
        (trimesh.Trimesh(np.zeros((3, 3)), np.zeros((0, 3), int), process=False), "no triangles"),
        (trimesh.Trimesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [np.nan, 0, 0]]), [[0, 1, 2], [0, 2, 3]], process=False), "NaN"),
        (trimesh.Trimesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [np.inf, 0, 0]]), [[0, 1, 2], [0, 2, 3]], process=False), "NaN or infinite"),
        (trimesh.Trimesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]), [[0, 1, 2], [0, 2, 1]], process=False), "zero volume"),
    ],
)
def test_bad_input(mesh, what):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(FractureError, match=what):
            prepare_mesh(mesh)


def test_not_a_mesh():
    with pytest.raises(FractureError, match="trimesh.Trimesh"):
        prepare_mesh("cube")


def test_open_mesh_repaired_with_warning():
    c = shapes.cube()
    m = trimesh.Trimesh(c.vertices, c.faces[1:], process=False)
    with pytest.warns(FractureWarning, match="open"):
        p = prepare_mesh(m)
    _, _, closed, consistent = edge_topology(p.faces, len(p.vertices))
    assert closed and consistent
    assert p.volume == pytest.approx(1.0, rel=1e-9)
    assert (p.face_index == -1).sum() >= 1 and p.repairs


def test_inverted_winding_fixed_with_warning():
    c = shapes.cube()
    m = trimesh.Trimesh(c.vertices, c.faces[:, ::-1], process=False)
    with pytest.warns(FractureWarning, match="inverted"):
        p = prepare_mesh(m)
    assert p.volume == pytest.approx(1.0)
    vol, _ = mass_properties(p.vertices, p.faces)
    assert vol == pytest.approx(1.0)


def test_degenerate_triangles_dropped():
    c = shapes.cube()
    v = np.vstack([c.vertices, c.vertices[:1]])  # unused duplicate vertex
    f = np.vstack([c.faces, [[0, 0, 1]]])
    p = prepare_mesh(trimesh.Trimesh(v, f, process=False))
    assert len(p.faces) == 12 and len(p.vertices) == 8
    assert any("degenerate" in r for r in p.repairs)


def test_uv_kept():
    m = trimesh.creation.box()
    v = m.vertices[m.faces].reshape(-1, 3)
    uv = np.random.default_rng(0).random((len(v), 2))
    mm = trimesh.Trimesh(v, np.arange(len(v)).reshape(-1, 3), visual=trimesh.visual.TextureVisuals(uv=uv), process=False)
    p = prepare_mesh(mm)
    assert p.uv.shape == (8, 2) and p.corner_uv.shape == (12, 3, 2)
    np.testing.assert_allclose(p.corner_uv.reshape(-1, 2), uv)


def test_make_fragment_fields():
    c = shapes.icosphere(subdivisions=3)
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


def test_precompute_caches_and_follows_changes():
    import fracture
    from fracture import surface

    m = shapes.cylinder()
    fracture.precompute(m)
    assert surface._CACHE_KEY in m._cache.cache
    before = fracture.fracture_mesh(m, n_seeds=10, seed=0)
    m.vertices = m.vertices * 2.0  # the mesh changes: its cache is dropped, the next fracture prepares again
    after = fracture.fracture_mesh(m, n_seeds=10, seed=0)
    assert sum(p.volume for p in after) == pytest.approx(8.0 * sum(p.volume for p in before), rel=1e-9)
    with pytest.raises(FractureError, match="unknown method"):
        fracture.precompute(m, "nope")
