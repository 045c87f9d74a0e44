"""Surface method invariants (thesis 3.2, 3.3, 5.1-5.3) on primitives and real meshes."""
import os
import warnings

import numpy as np
import pytest
import trimesh
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import fracture
from fracture import shapes, surface
from fracture import tolerances as tol
from fracture.prepare import prepare_mesh

pybullet_data = pytest.importorskip("pybullet_data")
DATA = pybullet_data.getDataPath()


def _load(rel):
    return trimesh.load(os.path.join(DATA, rel), force="mesh", process=False)


def _closed_as_given(mesh):
    """``mesh`` with vertices merged by position only (no UVs): no seams left open."""
    _, first, inv = np.unique(np.asarray(mesh.vertices), axis=0, return_index=True, return_inverse=True)
    return trimesh.Trimesh(np.asarray(mesh.vertices)[first], inv.reshape(-1)[np.asarray(mesh.faces)], process=False)


def _teddy_body():
    # teddy2_VHACD_CHs.obj is a set of 15 overlapping convex hulls (a V-HACD decomposition), not one
    # closed solid; fracturing the union would need a boolean union first. We split it into its
    # bodies and fracture the largest hull on its own.
    bodies = _load("teddy2_VHACD_CHs.obj").split(only_watertight=False)
    return max(bodies, key=lambda b: abs(b.volume))


STAR = {"cube": shapes.cube, "cylinder": shapes.cylinder, "icosphere": lambda: shapes.icosphere(subdivisions=3)}
REAL = {
    "bunny": lambda: _load("bunny.obj"),
    # the duck's file is open at its UV seams, where fracture_mesh checks that the fans tile it (they
    # do not: it falls back to the volume method, tests/test_solid_repair.py); welded by position
    # (UVs dropped) it is closed as given, and the thesis path is what is tested here
    "duck": lambda: _closed_as_given(_load("duck.obj")),
    "teddy_hull": _teddy_body,
    "urdf000": lambda: _load("random_urdfs/000/000.obj"),
    "urdf008": lambda: _load("random_urdfs/008/008.obj"),
    "urdf010": lambda: _load("random_urdfs/010/010.obj"),
}
MESHES = {**STAR, **REAL}


@pytest.fixture(scope="module")
def meshes():
    return {k: f() for k, f in MESHES.items()}


def check_fragments(mesh, pieces, star_shaped):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prep = prepare_mesh(mesh)
    assert pieces
    src = np.concatenate([p.source_faces for p in pieces])
    # every original triangle in exactly one fragment
    np.testing.assert_array_equal(np.sort(src), np.arange(len(prep.faces)))
    total = 0.0
    for p in pieces:
        m = p.mesh
        assert m.is_watertight and m.is_winding_consistent
        assert p.interior.shape == (len(m.faces),) and p.interior.dtype == bool
        assert p.volume > 0 and m.volume > 0
        assert p.volume == pytest.approx(m.volume, rel=1e-7, abs=1e-15)
        np.testing.assert_allclose(p.center_mass, m.center_mass, atol=1e-7 * prep.diagonal)
        assert 4 <= len(p.hull_vertices) <= tol.MAX_HULL_VERTICES
        assert p.uv.shape == (len(m.vertices), 2)
        surf = ~p.interior
        assert surf.sum() == len(p.source_faces)
        # the kept surface triangles are the original ones
        np.testing.assert_allclose(m.vertices[m.faces[surf]], prep.vertices[prep.faces[p.source_faces]])
        if p.interior.any():  # a whole closed body kept as is has no apex faces
            t = m.vertices[m.faces[surf]] - p.apex
            det = np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2]))
            assert (det > 0).all(), "a triangle faces the apex from the wrong side"
            # all interior faces are the fan to the apex
            ai = np.flatnonzero((m.vertices == p.apex).all(axis=1))
            assert len(ai) == 1 and (m.faces[p.interior] == ai[0]).any(axis=1).all()
        # original surface of a fragment is one edge-connected patch
        sub = trimesh.Trimesh(m.vertices, m.faces[surf], process=False)
        assert len(trimesh.graph.connected_components(sub.face_adjacency, nodes=np.arange(len(sub.faces)))) == 1
        total += p.volume
    if star_shaped:
        assert total == pytest.approx(prep.volume, rel=tol.VOLUME_RELATIVE)


@pytest.mark.parametrize("n", [1, 10, 50, 100])
@pytest.mark.parametrize("name", list(MESHES))
def test_invariants(meshes, name, n):
    mesh = meshes[name]
    pieces = fracture.fracture_mesh(mesh, n_seeds=n, seed=n)
    check_fragments(mesh, pieces, name in STAR)


def test_star_shapes_use_center(meshes):
    m = meshes["cylinder"]
    c = prepare_mesh(m).vertices.mean(axis=0)
    for p in fracture.fracture_mesh(m, n_seeds=50, seed=0):
        np.testing.assert_array_equal(p.apex, c)


def test_bunny_gets_own_apexes(meshes):
    m = meshes["bunny"]
    c = prepare_mesh(m).vertices.mean(axis=0)
    pieces = fracture.fracture_mesh(m, n_seeds=20, seed=0)
    own = [p for p in pieces if not np.array_equal(p.apex, c)]
    shared = [p for p in pieces if np.array_equal(p.apex, c)]
    assert own and shared  # thesis path where valid, own apex elsewhere


def test_cylinder_caps_split():
    # one seed at the axis: one group containing everything -> whole cylinder (no boundary)
    m = shapes.cylinder()
    pieces = fracture.fracture_mesh(m, points=[[0.0, 0.0]])
    assert len(pieces) == 1 and not pieces[0].interior.any()
    # two seeds: each group holds top-cap, bottom-cap and side triangles, which form one patch each
    # through the side; with seeds far apart on X the caps' halves stay connected via the side.
    pieces = fracture.fracture_mesh(m, points=[[-0.3, 0.0], [0.3, 0.0]])
    check_fragments(m, pieces, True)
    # a group holding only cap triangles (centre seed among a ring of seeds) -> top and bottom are separate
    ring = [[0.45 * np.cos(a), 0.45 * np.sin(a)] for a in np.linspace(0, 2 * np.pi, 20, endpoint=False)]
    pieces = fracture.fracture_mesh(m, points=[[0.0, 0.0]] + ring)
    check_fragments(m, pieces, True)
    for p in pieces:
        ny = p.mesh.face_normals[~p.interior][:, 1]
        caps_only = np.allclose(np.abs(ny), 1.0)
        assert not (caps_only and ny.min() < 0 < ny.max()), "top and bottom cap triangles in one fragment"


def _pinched_set(sd):
    """Edge-connected faces whose boundary passes twice through one vertex: the one-rings of two
    vertices a, b that touch only at a vertex, joined by one bridging face elsewhere."""
    f = sd.faces
    vf = [np.flatnonzero((f == v).any(axis=1)) for v in range(sd.V)]
    owner = np.zeros(sd.F, np.int64)
    tag = [0]

    def t():
        tag[0] += 1
        return tag[0]

    for a in range(sd.V):
        for b in range(a + 1, sd.V):
            S = np.union1d(vf[a], vf[b])
            if len(S) != len(vf[a]) + len(vf[b]) or len(surface._subset_components(sd, S, owner, t())) != 2:
                continue
            if len(np.intersect1d(f[vf[a]], f[vf[b]])) != 1:
                continue
            c = np.intersect1d(f[vf[a]], f[vf[b]])[0]
            # dual-graph path between the rings avoiding the faces at c
            blocked = np.zeros(sd.F, bool)
            blocked[vf[c]] = True
            blocked[S] = True
            nb = sd.nbf.reshape(-1, 3)
            rows = np.repeat(np.arange(sd.F), 3)
            ok = ~blocked[rows] & ~blocked[nb.reshape(-1)]
            g = csr_matrix((np.ones(ok.sum()), (rows[ok], nb.reshape(-1)[ok])), shape=(sd.F, sd.F))
            start = np.setdiff1d(np.unique(nb[vf[a]]), np.flatnonzero(blocked))
            goal = set(np.setdiff1d(np.unique(nb[vf[b]]), np.flatnonzero(blocked)).tolist())
            if not len(start) or not goal:
                continue
            dist, pred = shortest_path(g, indices=start[0], return_predecessors=True, unweighted=True)
            end = min(goal, key=lambda x: dist[x])
            if not np.isfinite(dist[end]):
                continue
            path = [end]
            while pred[path[-1]] >= 0:
                path.append(pred[path[-1]])
            T = np.union1d(S, path)
            if len(surface._subset_components(sd, T, owner, t())) == 1 and surface._subset_pinched(sd, T, owner, t()):
                return T
    return None


def test_pinched_patch_is_split():
    m = shapes.icosphere(subdivisions=2)
    sd = surface.surface_data(m)
    S = _pinched_set(sd)
    assert S is not None
    group = np.ones(sd.F, np.int64)
    group[S] = 0
    # the rest of the sphere is one group too, and may itself pinch
    pieces = surface.fracture_groups(sd, group)
    check_fragments(m, pieces, True)
    assert len(pieces) >= 3
    lab = np.zeros(sd.F, bool)
    lab[S] = True
    assert surface._pinched(sd, lab.astype(np.int64), 2).any()


def test_determinism(meshes):
    for name in ("cylinder", "bunny"):
        a = fracture.fracture_mesh(meshes[name], n_seeds=30, seed=7)
        b = fracture.fracture_mesh(meshes[name].copy(), n_seeds=30, seed=np.random.default_rng(7))
        assert len(a) == len(b)
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x.mesh.vertices, y.mesh.vertices)
            np.testing.assert_array_equal(x.mesh.faces, y.mesh.faces)
            np.testing.assert_array_equal(x.interior, y.interior)
            np.testing.assert_array_equal(x.source_faces, y.source_faces)


def test_seeds_uniform_in_bbox_and_grouping_matches_kdtree():
    from scipy.spatial import cKDTree

    m = shapes.icosphere(subdivisions=3)
    sd = surface.surface_data(m)
    seeds = surface._seeds_xz(sd, 1000, np.random.default_rng(0), None)
    assert (seeds >= sd.lo).all() and (seeds <= sd.hi).all()
    g = surface._group(sd, seeds[:40])
    d = np.linalg.norm(sd.cxz[:, None] - seeds[None, :40], axis=2)
    np.testing.assert_allclose(d[np.arange(sd.F), g], d.min(axis=1))
    # 3D points are projected on XZ
    p3 = np.c_[seeds[:5, 0], np.ones(5), seeds[:5, 1]]
    a = fracture.fracture_mesh(m, points=p3)
    b = fracture.fracture_mesh(m, points=seeds[:5])
    assert [len(x.source_faces) for x in a] == [len(x.source_faces) for x in b]
    del cKDTree


def test_uvs_kept_on_surface():
    m = _load("duck.obj")
    assert getattr(m.visual, "uv", None) is not None
    prep = prepare_mesh(m)
    # the thesis method itself: fracture_mesh falls back to the volume method on the duck, whose
    # fans do not tile it (tests/test_solid_repair.py)
    pieces = surface.fracture_surface(m, 10, np.random.default_rng(0))
    for p in pieces[:20]:
        vi = np.unique(p.mesh.faces[~p.interior])
        # surface vertex UVs come from the input (welded: first merged vertex's UV)
        keyed = {tuple(v): uv for v, uv in zip(prep.vertices, prep.uv)}
        for i in vi[:10]:
            np.testing.assert_allclose(p.uv[i], keyed[tuple(p.mesh.vertices[i])])


def test_open_and_inverted_inputs():
    c = shapes.cylinder()
    inv = trimesh.Trimesh(c.vertices, c.faces[:, ::-1], process=False)
    with pytest.warns(fracture.FractureWarning):
        pieces = fracture.fracture_mesh(inv, n_seeds=10, seed=0)
    check_fragments(inv, pieces, True)
    with pytest.warns(fracture.FractureWarning):
        pieces = fracture.fracture_mesh(trimesh.Trimesh(c.vertices, c.faces[2:], process=False), n_seeds=10, seed=0)
    for p in pieces:
        assert p.mesh.is_watertight and p.volume > 0


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    name=st.sampled_from(["cube", "cylinder", "icosphere", "bunny", "urdf000"]),
    pts=st.lists(st.tuples(st.floats(-0.6, 0.6), st.floats(-0.6, 0.6)), min_size=1, max_size=60),
)
def test_property_random_seed_sets(meshes, name, pts):
    m = meshes[name]
    pieces = fracture.fracture_mesh(m, points=np.array(pts) * m.extents[[0, 2]] / 1.2 + m.bounds.mean(axis=0)[[0, 2]])
    check_fragments(m, pieces, name in STAR)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(n=st.integers(1, 200), seed=st.integers(0, 2**32 - 1))
def test_property_counts(meshes, n, seed):
    m = meshes["cylinder"]
    check_fragments(m, fracture.fracture_mesh(m, n_seeds=n, seed=seed), True)


@pytest.mark.parametrize("name", ["cylinder", "cube", "icosphere", "bunny", "duck"])
def test_convex_flag_is_never_wrong_when_true(meshes, name):
    from scipy.spatial import ConvexHull

    for n in (5, 10, 50):
        for p in fracture.fracture_mesh(meshes[name], n_seeds=n, seed=n):
            assert p.convex in (True, False)
            if p.convex:
                assert ConvexHull(p.mesh.vertices).volume == pytest.approx(p.volume, rel=1e-6)


@pytest.mark.parametrize("subdivisions", [2, 5])
def test_grouping_exact_nearest_lowest_index_on_ties(subdivisions):
    # _group picks brute force, the seed grid or the KD-tree by size; every path gives the exact
    # nearest seed (float64 dx**2 + dz**2); grid and brute force break ties to the lowest seed index
    from scipy.spatial import cKDTree

    sd = surface.surface_data(shapes.icosphere(subdivisions=subdivisions))
    rng = np.random.default_rng(3)
    for n in (2, 7, 40, 100, 300, 600):
        for spread in (0.0, 0.5):
            seeds = rng.uniform(sd.lo - spread, sd.hi + spread, size=(n, 2))
            g = surface._group(sd, seeds)
            d = (sd.cx[:, None] - seeds[:, 0]) ** 2 + (sd.cz[:, None] - seeds[:, 1]) ** 2
            np.testing.assert_array_equal(d[np.arange(sd.F), g], d.min(axis=1))
            if n <= surface._GRID_MAX_SEEDS:
                np.testing.assert_array_equal(g, d.argmin(axis=1))
            np.testing.assert_array_equal(g, cKDTree(seeds).query(sd.cxz)[1])
    # exact ties: duplicated seeds and seeds on a lattice (equidistant centroids)
    base = rng.uniform(sd.lo, sd.hi, size=(30, 2))
    seeds = np.concatenate([base, base[::-1]])
    gx, gz = np.meshgrid(np.linspace(sd.lo[0], sd.hi[0], 9), np.linspace(sd.lo[1], sd.hi[1], 9))
    lat = np.stack([gx.ravel(), gz.ravel()], axis=1)
    for s in (seeds, lat, np.round(rng.uniform(sd.lo, sd.hi, size=(200, 2)), 1)):
        d = (sd.cx[:, None] - s[:, 0]) ** 2 + (sd.cz[:, None] - s[:, 1]) ** 2
        np.testing.assert_array_equal(surface._group(sd, s), d.argmin(axis=1))


def test_patch_labels_match_scipy():
    from scipy.sparse.csgraph import connected_components

    for m in (shapes.cylinder(), shapes.icosphere(subdivisions=3), trimesh.creation.torus(1.0, 0.3)):
        sd = surface.surface_data(m)
        rng = np.random.default_rng(0)
        for n in (1, 2, 10, 100, 1000):
            group = surface._group(sd, rng.uniform(sd.lo, sd.hi, size=(n, 2)))
            k, lab = surface._patch_labels(sd, group)
            same = group[sd.self3] == group[sd.nbf]
            idx = np.where(same, sd.nbf32, sd.self3)
            g = csr_matrix((np.ones(3 * sd.F, dtype=np.int8), idx, sd.indptr), shape=(sd.F, sd.F))
            k0, lab0 = connected_components(g, directed=True, connection="weak")
            assert k == k0
            np.testing.assert_array_equal(lab, lab0)


def test_support_points_and_trusted_fragments_unchanged():
    from fracture import finish

    rng = np.random.default_rng(1)
    for t in range(300):
        p = rng.normal(size=(int(rng.integers(1, 400)), 3))
        if t % 2:
            p = np.round(p, 1)  # ties along some directions
        for cap in (8, 64):
            ref = p[np.unique(np.argmax(p @ finish.fibonacci_directions(cap), axis=0))]
            np.testing.assert_array_equal(finish.support_points(p, cap), ref)
    # the assembly's fast constructor gives what make_fragment gives for the same arrays
    for a in fracture.fracture_mesh(shapes.cylinder(), 20, seed=4):
        v, f = a.arrays()
        b = finish.make_fragment(v, f, a.interior, uv=a.uv, apex=a.apex, source_faces=a.source_faces,
                                 volume=a.volume, center_mass=a.center_mass,
                                 hull=a.__dict__["_hull"], convex=a.convex)
        assert type(a) is type(b) and set(a.__dict__) == set(b.__dict__)
        for key, x in a.__dict__.items():
            y = b.__dict__[key]
            if key == "_geom":
                for xi, yi in zip(x, y):
                    assert xi.dtype == yi.dtype and xi.flags.c_contiguous
                    np.testing.assert_array_equal(xi, yi)
            elif isinstance(x, np.ndarray):
                assert x.dtype == y.dtype
                np.testing.assert_array_equal(x, y)
            else:
                assert x == y and type(x) is type(y), key
        np.testing.assert_array_equal(a.hull_vertices, b.hull_vertices)


def test_subset_components_equal_scipy_s(meshes, monkeypatch):
    """The label-propagation parts of a face subset are scipy's, in scipy's order (the resolve's splits,
    and so every own-apex fragment, depend on it): random subsets and grown patches of the bunny."""
    sd = surface.surface_data(meshes["bunny"])
    rng = np.random.default_rng(4)
    subsets = [np.sort(rng.choice(sd.F, k, replace=False)) for k in (2, 5, 40, 300, sd.F // 2)]
    for seed in range(3):   # connected patches, grown by breadth from a face, with holes punched in
        grown = {int(rng.integers(sd.F))}
        for _ in range(12):
            grown |= set(sd.nbf.reshape(-1, 3)[list(grown)].ravel().tolist())
        g = np.array(sorted(grown))
        subsets.append(np.sort(g[rng.random(len(g)) < 0.7]))
    owner = np.zeros(sd.F, np.int64)
    for S in subsets:
        fast = surface._subset_components(sd, S, owner, 1)
        monkeypatch.setattr(surface, "_SUBSET_ROUNDS", 0)       # scipy's connected_components
        ref = surface._subset_components(sd, S, owner, 2)
        monkeypatch.undo()
        assert len(fast) == len(ref) and all(np.array_equal(a, b) for a, b in zip(fast, ref))
        assert (owner[S] == 2).all()
    assert any(len(surface._subset_components(sd, S, owner, 3)) > 1 for S in subsets)
