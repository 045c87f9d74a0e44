"""fracture.voronoi: bounded 3D Voronoi cells, their exact polygon faces, seed deduplication, the ray-parity inside test."""
import manifold3d as m3
import numpy as np
import pytest
import trimesh

import fracture
from fracture.voronoi import ParityGrid, cell_faces, dedupe_seeds, voronoi_cells


def test_parity_grid_matches_exact_inside_test():
    sph = fracture.icosphere(0.5, 3)
    g = ParityGrid(sph.vertices, sph.faces)
    p = np.random.default_rng(0).uniform(-0.6, 0.6, (3000, 3))
    r = np.linalg.norm(p, axis=1)
    inside = g.contains(p)
    # the icosphere is inscribed in the sphere: exact answers away from the shell
    assert inside[r < 0.49].all()
    assert not inside[r > 0.5].any()
    # rays through vertices/edges of a grid-aligned cube are counted once
    cube = fracture.cube()
    gc = ParityGrid(cube.vertices, cube.faces)
    q = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.5 - 1e-12, 0.0], [0.0, 0.25, 0.25]])
    assert gc.contains(q).all()


def test_parity_grid_non_convex_and_empty_queries():
    torus = trimesh.creation.torus(1.0, 0.3, 32, 16)
    g = ParityGrid(torus.vertices, torus.faces)
    p = np.random.default_rng(1).uniform(-1.5, 1.5, (4000, 3))
    ref = torus.contains(p)
    got = g.contains(p)
    assert got.shape == (4000,) and got.dtype == bool
    # away from the surface (where the exact test is unambiguous) both agree
    d = np.abs(trimesh.proximity.signed_distance(torus, p))
    far = d > 1e-6
    np.testing.assert_array_equal(got[far], ref[far])
    assert g.contains(np.zeros((0, 3))).shape == (0,)
    assert not g.contains(np.array([[0.0, 1e-3, 0.013]]))[0]  # in the hole


def test_voronoi_cells_are_exact():
    rng = np.random.default_rng(0)
    s = rng.uniform(-1, 1, (60, 3))
    cells = voronoi_cells(s, -np.ones(3), np.ones(3))
    for i in range(60):
        v = cells.vertices[i]
        d = ((v[:, None, :] - s[None]) ** 2).sum(axis=2)
        # every cell vertex is (to rounding) equidistant to its seed and the nearest seed
        assert np.allclose(d[:, i], d.min(axis=1), rtol=1e-7, atol=1e-9)
        # neighbours are symmetric
        for j in cells.neighbours(i):
            assert i in cells.neighbours(int(j))


def test_cell_planes_bound_the_cells_and_are_csr_aligned():
    s = np.random.default_rng(2).uniform(-1, 1, (40, 3))
    cells = voronoi_cells(s, -np.ones(3), np.ones(3))
    normals, offsets = cells.all_planes()
    assert normals.shape == (len(cells.indices), 3) and offsets.shape == (len(cells.indices),)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, rtol=1e-12)
    for i in range(len(s)):
        n_i, o_i = cells.planes(i)
        a, b = cells.indptr[i], cells.indptr[i + 1]
        np.testing.assert_array_equal(n_i, normals[a:b])
        # the seed is inside its own cell, every cell vertex on or inside every plane
        assert (n_i @ s[i] < o_i).all()
        assert (cells.vertices[i] @ n_i.T - o_i <= 1e-9).all()
        # each plane is the bisector towards its neighbour
        mid = 0.5 * (s[i] + s[cells.neighbours(i)])
        np.testing.assert_allclose(np.einsum("kj,kj->k", n_i, mid), o_i, atol=1e-12)


def test_lazy_triangulation_gives_the_same_cells():
    s = np.random.default_rng(3).uniform(-1, 1, (25, 3))
    eager = voronoi_cells(s, -np.ones(3), np.ones(3))
    lazy = voronoi_cells(s, -np.ones(3), np.ones(3), lazy=True)
    assert lazy._pending is not None  # nothing triangulated yet
    np.testing.assert_array_equal(lazy.tets, eager.tets)
    np.testing.assert_array_equal(lazy.centres[lazy.tet_ok], eager.centres[eager.tet_ok])
    np.testing.assert_array_equal(lazy.indices, eager.indices)
    assert lazy._pending is None


def test_cell_faces_are_closed_polyhedra_that_tile_space():
    """The polygon faces of every cell close by index, wind outward and bound the cell's hull;
    the cells cut from a box inside the seeds' region fill it exactly (no gaps, no overlaps)."""
    s = np.random.default_rng(4).uniform(-1, 1, (30, 3))
    # without mirror sites (a seed, its mirror and another pair are cocircular: flat tetrahedra)
    cells = voronoi_cells(s, -np.ones(3), np.ones(3), mirror=False)
    got = cell_faces(cells)
    assert got is not None
    corner, size, fcell, fsite = got
    assert corner.shape == (size.sum(),) and fcell.shape == fsite.shape == size.shape
    assert (size >= 3).all() and (np.diff(fcell) >= 0).all()
    assert set(fcell.tolist()) == set(range(len(s)))
    start = np.cumsum(size) - size
    box = m3.Manifold.cube((1.6, 1.6, 1.6), center=True)
    in_box = 0.0
    for i in range(len(s)):
        tris = []
        for f in np.flatnonzero(fcell == i):
            ring = corner[start[f]:start[f] + size[f]]
            tris += [(ring[0], ring[k], ring[k + 1]) for k in range(1, len(ring) - 1)]
        tris = np.array(tris)
        # closed by index: every directed edge has its reverse
        e = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
        fwd = set(map(tuple, e.tolist()))
        assert all((b, a) in fwd for a, b in fwd)
        vol, _ = fracture.mass_properties(cells.centres, tris)
        hull = m3.Manifold.hull_points(cells.vertices[i])
        assert vol > 0 and vol == pytest.approx(hull.volume(), rel=1e-9)  # outward wound, the cell itself
        in_box += (hull ^ box).volume()
    assert in_box == pytest.approx(1.6**3, rel=1e-9)


def test_dedupe_seeds_keeps_first_occurrences_in_order():
    s = np.array([[0.0, 0, 0], [1, 0, 0], [0, 0, 1e-12], [2, 0, 0], [1, 0, 0]])
    out = dedupe_seeds(s, 1.0)
    np.testing.assert_array_equal(out, s[[0, 1, 3]])
    assert out.dtype == np.float64
    distinct = np.random.default_rng(5).uniform(size=(10, 3))
    got = dedupe_seeds(distinct, 1.0)
    np.testing.assert_array_equal(got, distinct)
    assert got is not distinct  # a copy
    assert dedupe_seeds(distinct[:1], 1.0).shape == (1, 3)


def test_degenerate_sites_are_reported_not_crashed():
    """Cospherical seeds (a grid) make flat tetrahedra at the seeds: cell_faces declines (None)."""
    g = np.linspace(-0.375, 0.375, 4)
    grid = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    cells = voronoi_cells(grid, -0.5 * np.ones(3), 0.5 * np.ones(3))
    assert not cells.tet_ok.all()
    assert cell_faces(cells) is None


@pytest.mark.parametrize("shape", ["torus", "bunny"])
def test_parity_grid_reuse_table_changes_nothing(shape):
    """ParityGrid(reuse=True) (the cached solid's: per-triangle table built once) answers exactly as
    the one-off grid, and both as the test without unbinned degenerate projections: points on
    vertices, edges and faces included."""
    if shape == "torus":
        m = trimesh.creation.torus(1.0, 0.3, 32, 16)
    else:
        pytest.importorskip("pybullet_data")
        import os

        import pybullet_data

        m = trimesh.load(os.path.join(pybullet_data.getDataPath(), "bunny.obj"), force="mesh", process=False)
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    rng = np.random.default_rng(6)
    lo, hi = v.min(axis=0), v.max(axis=0)
    p = np.vstack([lo + (hi - lo) * rng.uniform(-0.1, 1.1, (5000, 3)), v[:300], v[f[:300]].mean(axis=1),
                   0.5 * (v[f[:300, 0]] + v[f[:300, 1]])])
    a = ParityGrid(v, f).contains(p)
    b = ParityGrid(v, f, reuse=True).contains(p)
    np.testing.assert_array_equal(a, b)
    # a flat (zero-area in YZ) triangle added changes nothing: it is not binned
    v2 = np.vstack([v, [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]])
    f2 = np.vstack([f, [[len(v), len(v) + 1, len(v) + 2]]])
    np.testing.assert_array_equal(ParityGrid(v2, f2, reuse=True).contains(p), a)
