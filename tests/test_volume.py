"""Tests of the volume method (true 3D Voronoi cells clipped to the solid).

Every (shape, seed count) fracture is computed once per module (``_fracture``
cache); the 20k-triangle icosphere at 100 seeds runs exactly once.
"""
from __future__ import annotations

import os
import warnings

import manifold3d as m3
import numpy as np
import pytest
import trimesh

import fracture
from fracture import FractureError, FractureWarning, UnrepairableMeshError, shapes
from fracture import tolerances as tol
from fracture.volume import FAR, fracture_volume_detailed, solid_for
from fracture.volume.convex_few import _few_seeds

try:
    import pybullet_data

    _PB = pybullet_data.getDataPath()
except ImportError:  # pragma: no cover
    _PB = None

VOL_REL = 1e-4
AREA_REL = 1e-4
SEEDS = (1, 10, 50, 100)
RANDOM_URDFS = ("random_urdfs/000/000.obj", "random_urdfs/014/014.obj", "random_urdfs/023/023.obj")
PYBULLET = ("bunny.obj", "teddy2_VHACD_CHs.obj", "objects/mug_col.obj") + RANDOM_URDFS


def _load(name: str) -> trimesh.Trimesh:
    if name in ("cube", "cylinder", "icosphere20k"):
        return shapes.by_name(name)
    if _PB is None:
        pytest.skip("pybullet_data not installed")
    return trimesh.load(os.path.join(_PB, name), force="mesh", process=False)


_MESHES: dict = {}
_RESULTS: dict = {}


def _mesh(name):
    if name not in _MESHES:
        _MESHES[name] = _load(name)
    return _MESHES[name]


def _fracture(name, n):
    key = (name, n)
    if key not in _RESULTS:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FractureWarning)  # mug / teddy: bodies merged (tested below)
            _RESULTS[key] = fracture_volume_detailed(_mesh(name), n, np.random.default_rng(1234))
    return _RESULTS[key]


CASES = [(s, n) for s in ("cube", "cylinder", "icosphere20k") + PYBULLET for n in SEEDS]


def _frag_arrays(fr):
    return fr.arrays()


def _area(v, f):
    t = v[f]
    return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)


@pytest.mark.parametrize("name,n", CASES)
def test_fragments_closed_and_conserve_volume(name, n):
    res = _fracture(name, n)
    solid = solid_for(_mesh(name))
    assert res.fragments
    for fr in res.fragments:
        assert fr.mesh.is_watertight
        assert fr.mesh.is_winding_consistent
        assert fr.volume > 0
        assert fr.interior.shape == (len(fr.mesh.faces),)
        assert len(fr.hull_vertices) <= tol.MAX_HULL_VERTICES
    total = sum(fr.volume for fr in res.fragments)
    assert abs(total - solid.prep.volume) <= VOL_REL * solid.prep.volume
    if name in ("cube", "cylinder", "icosphere20k", "bunny.obj") or name.startswith("random"):
        # closed input: the prepared volume is the input's own
        assert abs(total - abs(_mesh(name).volume)) <= VOL_REL * abs(_mesh(name).volume)


@pytest.mark.parametrize("name,n", CASES)
def test_fragments_inside_their_cells_and_cuts_on_bisectors(name, n):
    """Every fragment lies in its Voronoi cell (so fragments cannot overlap:
    the cells are disjoint) and every interior face lies on one bisector plane
    of its cell."""
    res = _fracture(name, n)
    diag = solid_for(_mesh(name)).prep.diagonal
    eps = 1e-7 * diag
    if res.cells is None:
        assert all(not fr.interior.any() for fr in res.fragments)
        return
    for fr, i in zip(res.fragments, res.cell):
        v, f = _frag_arrays(fr)
        nrm, off = res.cells.planes(int(i))
        d = v @ nrm.T - off  # (V, k)
        assert (d <= eps).all(), f"fragment of cell {i} leaves its cell by {d.max():.3g}"
        if fr.interior.any():
            tri = d[f[fr.interior]]  # (T, 3, k)
            on = (np.abs(tri) <= eps).all(axis=1)  # (T, k): all three corners on plane k
            assert on.any(axis=1).all(), "an interior face is not on a bisector plane of its cell"


@pytest.mark.parametrize("name,n", CASES)
def test_exterior_faces_cover_input_surface(name, n):
    res = _fracture(name, n)
    solid = solid_for(_mesh(name))
    area_in = _area(solid.prep.vertices, solid.prep.faces).sum()
    area_out = 0.0
    for fr in res.fragments:
        v, f = _frag_arrays(fr)
        area_out += _area(v, f[~fr.interior]).sum()
    assert abs(area_out - area_in) <= AREA_REL * area_in
    # every input face ends up (whole or in parts) in some fragment
    src = np.unique(np.concatenate([fr.source_faces for fr in res.fragments]))
    expected = np.unique(solid.prep.face_index[solid.prep.face_index >= 0])
    np.testing.assert_array_equal(src, expected)
    # cut faces are shared by two fragments (back to back), or lie on the far part
    if res.cells is not None and n > 1:
        cut = sum(_area(*_frag_arrays(fr))[fr.interior].sum() for fr in res.fragments)
        assert cut > 0


@pytest.mark.parametrize("name", ["cube", "cylinder", "icosphere20k", "bunny.obj", "objects/mug_col.obj"])
def test_union_volume_equals_sum_no_overlap(name):
    """Boolean union of all fragments has the summed volume (no overlaps, no gaps)."""
    res = _fracture(name, 50)
    parts = []
    for fr in res.fragments:
        v, f = _frag_arrays(fr)
        parts.append(m3.Manifold(m3.Mesh64(np.ascontiguousarray(v), np.ascontiguousarray(f, dtype=np.uint64))))
    union = m3.Manifold.batch_boolean(parts, m3.OpType.Add)
    total = sum(fr.volume for fr in res.fragments)
    assert abs(union.volume() - total) <= VOL_REL * total
    # neighbouring pairs: intersection volume zero
    for a in range(min(len(parts), 12)):
        for b in range(a + 1, min(len(parts), 12)):
            assert (parts[a] ^ parts[b]).volume() <= VOL_REL * total / len(parts)


@pytest.mark.parametrize("name", ["cube", "cylinder", "icosphere20k"])
@pytest.mark.parametrize("n", SEEDS)
def test_fragment_count_follows_seed_count_on_convex_solids(name, n):
    res = _fracture(name, n)
    assert len(res.fragments) == n
    assert sorted(res.cell.tolist()) == list(range(n))


def test_thesis_cylinder_100_fragments_via_api():
    cyl = shapes.cylinder()
    assert len(cyl.faces) == 80
    frags = fracture.fracture_mesh(cyl, 100, method="volume", seed=3)
    assert len(frags) == 100
    assert all(f.mesh.is_watertight for f in frags)


def test_non_convex_islands_give_one_fragment_each():
    """The bunny (non-convex): some cell meets it in several islands, each its own fragment."""
    res = _fracture("bunny.obj", 50)
    assert len(res.fragments) >= 50
    counts = np.bincount(res.cell)
    assert (counts >= 1).all()


def test_determinism():
    m = shapes.icosphere(0.5, 2)
    a = fracture.fracture_mesh(m, 30, method="volume", seed=7)
    b = fracture.fracture_mesh(m, 30, method="volume", seed=7)
    c = fracture.fracture_mesh(m, 30, method="volume", seed=8)
    assert len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.mesh.vertices, y.mesh.vertices)
        np.testing.assert_array_equal(x.mesh.faces, y.mesh.faces)
        np.testing.assert_array_equal(x.interior, y.interior)
    assert not np.allclose(sorted(f.volume for f in a), sorted(f.volume for f in c)[: len(a)])


def test_explicit_points_and_outside_points():
    cube = shapes.cube()
    pts = np.array([[-0.25, 0, 0], [0.25, 0, 0], [5.0, 5.0, 5.0]])  # last one outside: no fragment
    frags = fracture.fracture_mesh(cube, method="volume", points=pts)
    assert len(frags) == 2
    np.testing.assert_allclose(sorted(f.volume for f in frags), [0.5, 0.5], rtol=1e-9)
    with pytest.raises(FractureError, match=r"\(S, 3\)"):
        fracture.fracture_mesh(cube, method="volume", points=np.zeros((3, 2)))


def test_uv_exterior_interpolated_interior_planar():
    """A cube whose UV is (x, z) of the position: exterior vertices keep exactly that."""
    cube = shapes.cube()
    cube.visual = trimesh.visual.TextureVisuals(uv=np.asarray(cube.vertices)[:, [0, 2]])
    frags = fracture.fracture_mesh(cube, 20, method="volume", seed=1)
    for fr in frags:
        v = np.asarray(fr.mesh.vertices)
        assert fr.uv is not None and fr.uv.shape == (len(v), 2)
        ext_v = np.unique(np.asarray(fr.mesh.faces)[~fr.interior])
        np.testing.assert_allclose(fr.uv[ext_v], v[ext_v][:, [0, 2]], atol=1e-9)
        assert np.isfinite(fr.uv).all()


def test_source_faces_map_to_input():
    cyl = shapes.cylinder()
    frags = fracture.fracture_mesh(cyl, 10, method="volume", seed=2)
    allsrc = np.unique(np.concatenate([f.source_faces for f in frags]))
    np.testing.assert_array_equal(allsrc, np.arange(len(cyl.faces)))


# --------------------------------------------------------------------------- localised


def _localised(name="icosphere20k", n=40, radius=0.25):
    m = _mesh(name)
    impact = np.array([0.5, 0.0, 0.0]) if name == "icosphere20k" else np.asarray(m.vertices[0])
    return fracture_volume_detailed(m, n, np.random.default_rng(5), impact=impact, radius=radius)


def test_localised_small_near_one_far():
    res = _localised()
    solid = solid_for(_mesh("icosphere20k"))
    far = res.cell == FAR
    assert far.sum() == 1, "exactly one fragment holds the far part"
    near = [fr for fr, c in zip(res.fragments, res.cell) if c != FAR]
    assert len(near) >= 30
    far_frag = res.fragments[int(np.flatnonzero(far)[0])]
    assert np.mean([f.volume for f in near]) < far_frag.volume / 10
    total = sum(f.volume for f in res.fragments)
    assert abs(total - solid.prep.volume) <= VOL_REL * solid.prep.volume
    assert all(f.mesh.is_watertight for f in res.fragments)
    # near fragments stay around the impact; the far part holds most of the solid
    for fr in near:
        assert np.linalg.norm(fr.center_mass - res.impact) < 2.5 * res.radius
    assert far_frag.volume > 0.8 * solid.prep.volume
    assert far_frag.interior.any()


def test_localised_near_fragments_smaller_than_outside():
    """Without a radius cap the density still falls off: pieces near the impact
    are smaller on average than those far from it."""
    m = _mesh("icosphere20k")
    impact = np.array([0.5, 0.0, 0.0])
    res = fracture_volume_detailed(m, 60, np.random.default_rng(9), impact=impact)
    d = np.array([np.linalg.norm(f.center_mass - impact) for f in res.fragments])
    v = np.array([f.volume for f in res.fragments])
    r = 0.35
    assert (d < r).sum() >= 5 and (d >= r).sum() >= 5
    assert v[d < r].mean() < v[d >= r].mean()


def test_localised_via_api_and_impact_outside_is_projected():
    cube = shapes.cube()
    with pytest.warns(fracture.ImpactSnapWarning, match="outside the solid"):   # a FractureWarning
        frags = fracture.fracture_mesh(cube, 20, method="volume", seed=0, impact=(3.0, 0.1, 0.0), radius=0.3)
    assert abs(sum(f.volume for f in frags) - 1.0) <= VOL_REL
    assert all(f.mesh.is_watertight for f in frags)
    with pytest.raises(FractureError, match="radius"):
        fracture.fracture_mesh(cube, 5, method="volume", impact=(0, 0, 0), radius=-1.0)
    with pytest.raises(FractureError, match="impact"):
        fracture.fracture_mesh(cube, 5, method="volume", radius=0.2)


@pytest.mark.parametrize("name", ["cube", "cylinder"])
def test_surface_point_of_convex_solid_matches_trimesh(name):
    """Impact points outside a convex few-plane solid snap to the same surface point as
    trimesh's closest-point query (planes where they decide it, trimesh otherwise)."""
    solid = solid_for(_mesh(name))
    pts = np.random.default_rng(3).uniform(-1.3, 1.3, (600, 3)) * (solid.hi - solid.lo)
    pts = pts[~solid.contains(pts)][:200]
    ref, dref, _ = trimesh.proximity.closest_point(solid.mesh, pts)
    for p, r, dr in zip(pts, ref, dref):
        q, dq = solid.surface_point(p)
        np.testing.assert_allclose(q, r, atol=1e-12)
        assert abs(dq - dr) <= 1e-12
    # a point on the surface (not strictly inside) is its own nearest point, without a warning
    p = np.array([0.0, 0.2, 0.5]) if name == "cylinder" else np.array([0.5, 0.1, 0.2])
    assert not solid.contains(p[None])[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error", FractureWarning)
        res = fracture_volume_detailed(_mesh(name), 20, np.random.default_rng(0), impact=p)
    np.testing.assert_array_equal(res.impact, p)


def test_localised_non_convex_far_part_islands():
    """On the mug a ball can cut the far part into islands: one fragment each,
    all flagged FAR, volume conserved."""
    m = _mesh("objects/mug_col.obj")
    solid = solid_for(m)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FractureWarning)
        res = fracture_volume_detailed(
            m, 30, np.random.default_rng(2), impact=solid.prep.vertices[0], radius=0.2 * solid.prep.diagonal
        )
    assert (res.cell == FAR).sum() >= 1
    total = sum(f.volume for f in res.fragments)
    assert abs(total - solid.prep.volume) <= VOL_REL * solid.prep.volume


# --------------------------------------------------------------------------- repair / fallback


def test_open_mesh_repaired_with_warning():
    box = shapes.cube()
    box.faces = box.faces[1:]  # one triangle missing: fill_holes can close it
    with pytest.warns(FractureWarning):
        frags = fracture.fracture_mesh(box, 8, method="volume", seed=0)
    assert abs(sum(f.volume for f in frags) - 1.0) <= VOL_REL
    assert all(f.mesh.is_watertight for f in frags)


def test_unrepairable_mesh_falls_back_and_errors_cleanly():
    """A lone open strip cannot be closed: the volume method falls back to the
    surface method with a FractureWarning, which cannot close it either and
    raises UnrepairableMeshError (a FractureError) saying so: never a crash or
    a silently wrong result."""
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [2, 0, 0], [2, 1, 0.3]], float)
    f = np.array([[0, 1, 2], [1, 3, 2], [1, 4, 3], [4, 5, 3]])
    strip = trimesh.Trimesh(v, f, process=False)
    reason = (r"mesh is open or non-manifold \(6 unpaired half-edges\) and trimesh could not repair it "
              r"\(6 unpaired half-edges remain\); a closed \(watertight\) mesh is needed")
    with pytest.warns(FractureWarning, match=f"volume method needs a closed solid: {reason}; falling back to the surface method"):
        with pytest.raises(UnrepairableMeshError, match=f"^{reason}$") as exc:
            fracture.fracture_mesh(strip, 4, method="volume", seed=0)
    assert isinstance(exc.value, FractureError) and exc.value.open_edges
    with pytest.raises(UnrepairableMeshError, match=f"^{reason}$"):  # the volume method alone: no fallback
        fracture.volume.fracture_volume(strip, 4, np.random.default_rng(0))


def test_multi_body_touching_merged_with_warning():
    m = _mesh("objects/mug_col.obj")
    fracture.clear_caches()
    with pytest.warns(FractureWarning, match="bodies"):
        fracture.fracture_mesh(m, 5, method="volume", seed=0)


# --------------------------------------------------------------------------- cavities


def test_buried_impact_far_part_keeps_its_cavity():
    """Impact inside the solid: the near region is a buried ball; the far part is
    one fragment whose surface has two shells (outside + the cavity)."""
    cube = shapes.cube()
    for n in (1, 5, 20):
        res = fracture_volume_detailed(cube, n, np.random.default_rng(n), impact=(0.0, 0.0, 0.0), radius=0.2)
        assert (res.cell == FAR).sum() == 1
        far = res.fragments[int(np.flatnonzero(res.cell == FAR)[0])]
        assert far.mesh.is_watertight and far.mesh.body_count == 2
        assert abs(sum(f.volume for f in res.fragments) - 1.0) <= VOL_REL
        assert far.volume < 1.0 - 1e-3


# --------------------------------------------------------------------------- convex fast path


def _tri_area(fr):
    v, f = fr.arrays()
    return _area(v, f)


def _assert_same_piece(a, b, solid, area_scale):
    """Fragments ``a``, ``b`` of one cell: same volume, centre of mass, exterior and interior area
    and source faces, to rounding."""
    assert abs(a.volume - b.volume) <= 1e-9 * solid.prep.volume
    np.testing.assert_allclose(a.center_mass, b.center_mass, atol=1e-9 * solid.prep.diagonal)
    ta, tb = _tri_area(a), _tri_area(b)
    assert abs(ta[~a.interior].sum() - tb[~b.interior].sum()) <= 1e-9 * area_scale
    assert abs(ta[a.interior].sum() - tb[b.interior].sum()) <= 1e-9 * area_scale
    np.testing.assert_array_equal(a.source_faces, b.source_faces)


@pytest.mark.parametrize("name", ["cube", "cylinder"])
@pytest.mark.parametrize("n", [2, 10, 50, 100])
def test_convex_fast_path_equals_manifold_path(name, n):
    """Convex few-plane solids are clipped by half-spaces (no booleans): the same
    fragments as the manifold3d path, cell by cell, to rounding."""
    m = _mesh(name)
    solid = solid_for(m)
    assert solid.convex is not None
    pts = fracture.sample_seeds(m, n, np.random.default_rng(100 + n))
    fast = fracture_volume_detailed(m, 0, None, points=pts)
    slow = fracture_volume_detailed(m, 0, None, points=pts, convex_path=False)
    assert fast.stats.get("convex") and not slow.stats.get("convex")
    np.testing.assert_array_equal(fast.cell, slow.cell)
    area_scale = _area(solid.prep.vertices, solid.prep.faces).sum()
    for a, b in zip(fast.fragments, slow.fragments):
        _assert_same_piece(a, b, solid, area_scale)
        assert a.convex is True
        # collider points: the fragment's own vertices (all of them, or support points)
        v = a.arrays()[0]
        assert len(a.hull_vertices) <= tol.MAX_HULL_VERTICES
        assert np.isin(a.hull_vertices.view([("", float)] * 3), v.view([("", float)] * 3)).all()


@pytest.mark.parametrize("name", ["cylinder20", "cylinder64", "cylinder80", "cylinder128", "cylinder256",
                                  "icosphere1", "icosphere2", "icosphere3"])
@pytest.mark.parametrize("n", [10, 100])
def test_size_sweep_convex_paths_equal_manifold_path(name, n):
    """Issue 15's size sweep: whichever convex path the cost model picks (the few-plane path
    beyond 64 planes included), closed fragments equal to the manifold3d path's cell by cell."""
    m = fracture.shape_by_name(name)
    solid = solid_for(m)
    pts = fracture.sample_seeds(m, n, np.random.default_rng(200 + n))
    fast = fracture_volume_detailed(m, 0, None, points=pts)
    slow = fracture_volume_detailed(m, 0, None, points=pts, convex_path=False)
    assert fast.stats.get("convex") or fast.stats.get("convex_many")
    assert fast.stats["booleans"] == 0 and slow.stats["booleans"] > 0
    if name.startswith("cylinder"):  # > 64 planes: the few-plane path (planes packed into bytes)
        assert fast.stats.get("convex")
    _assert_same_as_boolean_path(fast, slow, solid)


def _assert_same_as_boolean_path(fast, slow, solid):
    """A fast path's fragments equal the boolean path's cell by cell, closed, and conserve the volume."""
    np.testing.assert_array_equal(fast.cell, slow.cell)
    scale = solid.prep.volume
    area_scale = _area(solid.prep.vertices, solid.prep.faces).sum()
    assert abs(sum(f.volume for f in fast.fragments) - scale) <= VOL_REL * scale
    for a, b in zip(fast.fragments, slow.fragments):
        assert a.mesh.is_watertight and a.mesh.is_winding_consistent
        _assert_same_piece(a, b, solid, area_scale)


def test_convex_path_cost_model():
    """Few planes and small meshes: the few-plane path; many small triangles: the many-plane path."""
    assert solid_for(fracture.shape_by_name("cylinder256")).few_plane_cheaper(100)
    assert solid_for(fracture.shape_by_name("icosphere2")).few_plane_cheaper(100)
    assert solid_for(fracture.shape_by_name("icosphere2")).convex_local


def test_convex_fast_path_used_only_where_it_applies():
    assert solid_for(_mesh("cube")).convex is not None
    assert solid_for(_mesh("cylinder")).convex is not None
    assert solid_for(_mesh("icosphere20k")).convex is None  # too many planes: manifold path
    assert not _fracture("icosphere20k", 10).stats.get("convex")
    if _PB is not None:
        assert solid_for(_mesh("bunny.obj")).convex is None  # not convex
        assert not _fracture("bunny.obj", 10).stats.get("convex")
    # localised fracture (far part by boolean difference) keeps the manifold path
    assert not _localised("cylinder", 10, 0.3).stats.get("convex")


def test_convex_fast_path_uv_affine_and_non_affine():
    """UVs that are one affine map per face plane go through the fast path
    (exterior vertices keep it exactly); other UVs use the manifold path."""
    cyl = shapes.cylinder()
    v = np.asarray(cyl.vertices)
    cyl.visual = trimesh.visual.TextureVisuals(uv=v[:, [0, 1]] * 2.0 + 0.5)
    res = fracture_volume_detailed(cyl, 30, np.random.default_rng(4))
    assert res.stats.get("convex")
    for fr in res.fragments:
        fv, ff = fr.arrays()
        ext_v = np.unique(ff[~fr.interior])
        np.testing.assert_allclose(fr.uv[ext_v], fv[ext_v][:, [0, 1]] * 2.0 + 0.5, atol=1e-9)
        assert np.isfinite(fr.uv).all()
    noisy = shapes.cylinder()
    noisy.visual = trimesh.visual.TextureVisuals(uv=np.random.default_rng(0).uniform(0, 1, (len(noisy.vertices), 2)))
    assert solid_for(noisy).convex is None
    res = fracture_volume_detailed(noisy, 10, np.random.default_rng(4))
    assert not res.stats.get("convex")


@pytest.mark.parametrize("kind", ["grid", "coplanar", "near_face", "degenerate_cells"])
def test_convex_fast_path_degenerate_seeds(kind, monkeypatch):
    """Cospherical (grid) seeds make flat Delaunay tetrahedra: the fast path
    declines and the manifold path runs; other awkward seeds stay exact."""
    cube = shapes.cube()
    g = np.linspace(-0.375, 0.375, 4)
    if kind == "grid":
        pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    elif kind == "coplanar":
        pts = np.c_[np.random.default_rng(0).uniform(-0.4, 0.4, (20, 2)), np.zeros(20)]
    elif kind == "near_face":
        pts = np.random.default_rng(1).uniform(-0.5, 0.5, (30, 3))
        pts[:10, 0] = 0.5 - 1e-9
    else:
        # neither the vertex enumeration nor the round-by-round clipping can take the cells
        monkeypatch.setattr("fracture.volume.convex_few._convex_enumerate", lambda cells, cs, eps: None)
        monkeypatch.setattr("fracture.volume.convex_few.cell_faces", lambda cells: None)
        pts = np.random.default_rng(2).uniform(-0.5, 0.5, (30, 3))
    res = fracture_volume_detailed(cube, 0, None, points=pts)
    assert bool(res.stats.get("convex")) == (kind in ("coplanar", "near_face"))
    assert len(res.fragments) == len(pts)
    assert abs(sum(f.volume for f in res.fragments) - 1.0) <= 1e-9
    eps = 1e-7 * solid_for(cube).prep.diagonal
    for fr, i in zip(res.fragments, res.cell):
        assert fr.mesh.is_watertight and fr.mesh.is_winding_consistent
        v, f = _frag_arrays(fr)
        nrm, off = res.cells.planes(int(i))
        d = v @ nrm.T - off
        assert (d <= eps).all()
        on = (np.abs(d[f[fr.interior]]) <= eps).all(axis=1)
        assert on.any(axis=1).all()
    area = sum(_area(*_frag_arrays(fr))[~fr.interior].sum() for fr in res.fragments)
    assert abs(area - 6.0) <= 1e-9 * 6.0


def test_convex_fast_path_deterministic_order():
    cyl = shapes.cylinder()
    a = fracture.fracture_mesh(cyl, 40, method="volume", seed=11)
    b = fracture.fracture_mesh(cyl, 40, method="volume", seed=11)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.arrays()[0], y.arrays()[0])
        np.testing.assert_array_equal(x.arrays()[1], y.arrays()[1])
        np.testing.assert_array_equal(x.interior, y.interior)


@pytest.mark.parametrize("name", ["cube", "cylinder"])
@pytest.mark.parametrize("n", [2, 3, 4, 7, 10, 14])
def test_convex_few_seeds_route_equals_delaunay_route(name, n, monkeypatch):
    """Few seeds: cell vertices from all seed triples, no qhull call; the same fragments
    as the Delaunay-tetrahedra enumeration (same topology, same source faces, geometry to
    rounding), in the same order."""
    m = _mesh(name)
    solid = solid_for(m)
    for k in range(3):
        pts = fracture.sample_seeds(m, n, np.random.default_rng(7000 + 10 * n + k))
        few = fracture_volume_detailed(m, 0, None, points=pts)
        assert few.stats.get("convex")
        assert few.cells._pending is not None  # the triangulation was never built
        with monkeypatch.context() as mp:
            mp.setattr(tol, "CONVEX_FEW_SEEDS_WORK", -1)
            ref = fracture_volume_detailed(m, 0, None, points=pts)
        assert ref.stats.get("convex") and ref.cells._pending is None
        np.testing.assert_array_equal(few.cell, ref.cell)
        for a, b in zip(few.fragments, ref.fragments):
            va, fa = _frag_arrays(a)
            vb, fb = _frag_arrays(b)
            assert va.shape == vb.shape and fa.shape == fb.shape
            assert a.interior.sum() == b.interior.sum()
            np.testing.assert_array_equal(a.source_faces, b.source_faces)
            assert abs(a.volume - b.volume) <= 1e-12 * solid.prep.volume
            np.testing.assert_allclose(a.center_mass, b.center_mass, atol=1e-12 * solid.prep.diagonal)
            np.testing.assert_allclose(np.sort(va, axis=0), np.sort(vb, axis=0), atol=1e-12 * solid.prep.diagonal)
        # planes of the cells (qhull adjacency, built on demand) still bound the fragments
        for fr, i in zip(few.fragments, few.cell):
            nrm, off = few.cells.planes(int(i))
            assert (_frag_arrays(fr)[0] @ nrm.T - off <= 1e-7 * solid.prep.diagonal).all()


@pytest.mark.parametrize("kind", ["cube_corners", "square", "collinear", "on_bisector_edge", "pair"])
def test_convex_few_seeds_degenerate(kind):
    """Cospherical, cocircular, collinear seeds and bisectors through solid edges: the
    few-seed route declines where a candidate touches a constraint (the other routes take
    over) and every result is a valid partition of the cube."""
    cube = shapes.cube()
    c8 = np.array([[x, y, z] for x in (-0.25, 0.25) for y in (-0.25, 0.25) for z in (-0.25, 0.25)])
    pts = {
        "cube_corners": c8,
        "square": np.array([[-0.25, -0.25, 0], [0.25, -0.25, 0], [0.25, 0.25, 0], [-0.25, 0.25, 0]]),
        "collinear": np.array([[-0.3, 0.01, 0.02], [0.0, 0.01, 0.02], [0.2, 0.01, 0.02]]),
        "on_bisector_edge": np.array([[0, 0, -0.2], [0, 0, 0.2], [0, 0.2, 0]]),
        "pair": np.array([[-0.25, 0.1, 0.0], [0.25, 0.0, 0.1]]),
    }[kind]
    res = fracture_volume_detailed(cube, 0, None, points=pts)
    assert len(res.fragments) == len(pts)
    assert abs(sum(f.volume for f in res.fragments) - 1.0) <= 1e-9
    area = sum(_area(*_frag_arrays(fr))[~fr.interior].sum() for fr in res.fragments)
    assert abs(area - 6.0) <= 1e-9 * 6.0
    for fr in res.fragments:
        assert fr.mesh.is_watertight and fr.mesh.is_winding_consistent


@pytest.mark.parametrize("subdivisions", [1, 2])
@pytest.mark.parametrize("angle, axis", [(0.0, (0, 0, 1)), (0.7, (1, 2, 3)), (1.3, (0.3, -1, 0.5))])
def test_convex_few_seeds_subdivided_box(subdivisions, angle, axis):
    """A box whose faces are split into coplanar triangles (points inside its edges, on only two
    planes), rotated or not, at 2 to 4 seeds (the few-seed route) and 30 (the Delaunay route):
    the convex few-plane path gives watertight, consistently wound fragments that partition it
    (the edge midpoints used to become extra collinear corners of both faces at that edge, whose
    fans met in a non-manifold fin)."""
    box = trimesh.creation.box(extents=(1.0, 0.6, 0.4))
    for _ in range(subdivisions):
        box = box.subdivide()
    box.apply_transform(trimesh.transformations.rotation_matrix(angle, axis))
    solid = solid_for(box)
    assert solid.convex is not None and _few_seeds(4, solid.convex) and not _few_seeds(30, solid.convex)
    for seed in range(6):
        for n in (2, 3, 4, 30):
            res = fracture_volume_detailed(box, n, np.random.default_rng(seed))
            assert res.stats.get("convex")
            assert len(res.fragments) == n
            parts = []
            for fr in res.fragments:
                assert fr.mesh.is_watertight and fr.mesh.is_winding_consistent
                v, f = _frag_arrays(fr)
                parts.append(m3.Manifold(m3.Mesh64(np.ascontiguousarray(v), np.ascontiguousarray(f, dtype=np.uint64))))
            total = sum(fr.volume for fr in res.fragments)
            assert abs(total - box.volume) <= 1e-6 * box.volume
            union = m3.Manifold.batch_boolean(parts, m3.OpType.Add)
            assert abs(union.volume() - total) <= 1e-6 * total


# --------------------------------------------------------------------------- convex many-plane path


def _support_max(p):
    from fracture.finish import fibonacci_directions

    return (np.asarray(p) @ fibonacci_directions(tol.MAX_HULL_VERTICES)).max(axis=0)


@pytest.mark.parametrize("subdivisions", [3, 5])
@pytest.mark.parametrize("n", [2, 10, 100])
def test_convex_many_path_equals_manifold_path(subdivisions, n):
    """Convex solids with many face planes (icospheres) are fractured by clipping
    their triangles to the cells (no booleans): the same fragments as the
    manifold3d path, cell by cell, to rounding."""
    m = shapes.icosphere(0.5, subdivisions)
    solid = solid_for(m)
    assert solid.convex is None and solid.convex_many
    pts = fracture.sample_seeds(m, n, np.random.default_rng(7 + n))
    fast = fracture_volume_detailed(m, 0, None, points=pts)
    slow = fracture_volume_detailed(m, 0, None, points=pts, convex_path=False)
    assert fast.stats.get("convex_many") and not slow.stats.get("convex_many")
    assert not fast.stats.get("convex") and fast.stats["booleans"] == 0 and slow.stats["booleans"] > 0
    np.testing.assert_array_equal(fast.cell, slow.cell)
    assert len(fast.fragments) == n
    scale = solid.prep.volume
    total = 0.0
    for a, b in zip(fast.fragments, slow.fragments):
        assert abs(a.volume - b.volume) <= 1e-9 * scale
        np.testing.assert_allclose(a.center_mass, b.center_mass, atol=1e-9 * solid.prep.diagonal)
        ta, tb = _tri_area(a), _tri_area(b)
        ea, eb = ta[~a.interior].sum(), tb[~b.interior].sum()
        ia, ib = ta[a.interior].sum(), tb[b.interior].sum()
        assert abs(ea - eb) <= 1e-6 * eb
        assert abs(ia - ib) <= 1e-6 * max(ib, 1e-300)
        np.testing.assert_array_equal(a.source_faces, b.source_faces)
        assert a.convex is True
        assert a.mesh.is_watertight and a.mesh.is_winding_consistent
        total += a.volume
        # collider points: fragment vertices with the same support maxima as all of them
        v = a.arrays()[0]
        assert len(a.hull_vertices) <= tol.MAX_HULL_VERTICES
        assert np.isin(a.hull_vertices.view([("", float)] * 3), v.view([("", float)] * 3)).all()
        np.testing.assert_allclose(_support_max(a.hull_vertices), _support_max(v), atol=1e-12)
    assert abs(total - scale) <= 1e-9 * scale


def test_convex_many_path_used_only_where_it_applies():
    assert _fracture("icosphere20k", 100).stats.get("convex_many")
    assert _fracture("icosphere20k", 10).stats.get("convex_many")
    for name in ("cube", "cylinder"):  # few planes: the half-space path
        assert not solid_for(_mesh(name)).convex_many
        assert _fracture(name, 10).stats.get("convex") and not _fracture(name, 10).stats.get("convex_many")
    if _PB is not None:
        assert not solid_for(_mesh("bunny.obj")).convex_many  # not convex
        assert not _fracture("bunny.obj", 10).stats.get("convex_many")
    # localised fracture and convex_path=False keep the manifold path
    assert not _localised("icosphere20k", 40, 0.25).stats.get("convex_many")
    m = _mesh("icosphere20k")
    assert not fracture_volume_detailed(m, 10, np.random.default_rng(0), convex_path=False).stats.get("convex_many")
    # a dent makes the sphere non-convex
    dent = shapes.icosphere(0.5, 3)
    v = np.asarray(dent.vertices).copy()
    v[0] *= 0.9
    dent = trimesh.Trimesh(v, dent.faces, process=False)
    assert not solid_for(dent).convex_many
    assert not fracture_volume_detailed(dent, 10, np.random.default_rng(0)).stats.get("convex_many")


def test_convex_many_path_uv_and_fallback(monkeypatch):
    """Exterior UVs are the input's, interpolated in their source triangle; a
    fragment that is not closed by index makes the manifold path run."""
    m = shapes.icosphere(0.5, 3)
    v = np.asarray(m.vertices)
    m.visual = trimesh.visual.TextureVisuals(uv=v[:, [0, 2]] * 0.7 + 0.5)
    res = fracture_volume_detailed(m, 20, np.random.default_rng(3))
    assert res.stats.get("convex_many")
    for fr in res.fragments:
        fv, ff = fr.arrays()
        ext_v = np.unique(ff[~fr.interior])
        # UVs linear in position on every input face: interpolation reproduces the map
        np.testing.assert_allclose(fr.uv[ext_v], fv[ext_v][:, [0, 2]] * 0.7 + 0.5, atol=1e-9)
        assert np.isfinite(fr.uv).all()
    monkeypatch.setattr("fracture.volume.dispatch._fracture_convex_many", lambda s, c: None)
    res2 = fracture_volume_detailed(m, 20, np.random.default_rng(3))
    # the general clipping path (issue 15) takes it next, still without booleans
    assert not res2.stats.get("convex_many") and res2.stats.get("clipped") and res2.stats["booleans"] == 0
    assert len(res2.fragments) == len(res.fragments)
    monkeypatch.setattr("fracture.volume.dispatch._fracture_clipped", lambda s, c: None)
    res3 = fracture_volume_detailed(m, 20, np.random.default_rng(3))
    assert not res3.stats.get("clipped") and res3.stats["booleans"] > 0
    assert len(res3.fragments) == len(res.fragments)


def test_convex_many_path_deterministic():
    m = shapes.icosphere(0.5, 4)
    a = fracture.fracture_mesh(m, 30, method="volume", seed=5)
    b = fracture.fracture_mesh(m, 30, method="volume", seed=5)
    assert fracture_volume_detailed(m, 30, np.random.default_rng(5)).stats.get("convex_many")
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.arrays()[0], y.arrays()[0])
        np.testing.assert_array_equal(x.arrays()[1], y.arrays()[1])
        np.testing.assert_array_equal(x.interior, y.interior)
        np.testing.assert_array_equal(x.hull_vertices, y.hull_vertices)


@pytest.mark.parametrize("kind", ["grid", "near_surface"])
def test_convex_many_path_degenerate_seeds(kind):
    """Cospherical (grid) seeds, seeds on and outside the surface: the result is
    closed and exact whichever path produced it."""
    m = shapes.icosphere(0.5, 3)
    g = np.linspace(-0.24, 0.24, 4)
    if kind == "grid":
        pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    else:
        rng = np.random.default_rng(5)
        d = rng.normal(size=(30, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        pts = d * np.r_[rng.uniform(0.5, 0.52, 10), rng.uniform(0.47, 0.49, 10), rng.uniform(0.0, 0.4, 10)][:, None]
    res = fracture_volume_detailed(m, 0, None, points=pts)
    ref = fracture_volume_detailed(m, 0, None, points=pts, convex_path=False)
    assert bool(res.stats.get("convex_many")) == (kind == "near_surface")
    solid = solid_for(m)
    assert abs(sum(f.volume for f in res.fragments) - solid.prep.volume) <= 1e-9 * solid.prep.volume
    assert len(res.fragments) == len(ref.fragments)
    eps = 1e-7 * solid.prep.diagonal
    for fr, i in zip(res.fragments, res.cell):
        assert fr.mesh.is_watertight and fr.mesh.is_winding_consistent
        v, f = _frag_arrays(fr)
        nrm, off = res.cells.planes(int(i))
        d = v @ nrm.T - off
        assert (d <= eps).all()
        assert (np.abs(d[f[fr.interior]]) <= eps).all(axis=1).any(axis=1).all()
    for a, b in zip(res.fragments, ref.fragments):
        assert abs(a.volume - b.volume) <= 1e-9 * solid.prep.volume
    area_in = _area(solid.prep.vertices, solid.prep.faces).sum()
    area = sum(_area(*_frag_arrays(fr))[~fr.interior].sum() for fr in res.fragments)
    assert abs(area - area_in) <= 1e-9 * area_in


@pytest.mark.parametrize("n", [3, 30])
def test_convex_many_path_big_triangles_and_seam_free_uvs(n):
    """A convex solid with big triangles (each spans many cells, some owning none
    of its corners) and UVs that are no affine map per plane: the few-plane path
    declines, the many-plane path matches the manifold path, UVs included."""
    from scipy.spatial import cKDTree

    cyl = shapes.cylinder()
    cyl.visual = trimesh.visual.TextureVisuals(uv=np.random.default_rng(0).uniform(0, 1, (len(cyl.vertices), 2)))
    solid = solid_for(cyl)
    assert solid.convex is None and solid.convex_many
    pts = fracture.sample_seeds(cyl, n, np.random.default_rng(n))
    fast = fracture_volume_detailed(cyl, 0, None, points=pts)
    slow = fracture_volume_detailed(cyl, 0, None, points=pts, convex_path=False)
    assert fast.stats.get("convex_many") and not slow.stats.get("convex_many")
    np.testing.assert_array_equal(fast.cell, slow.cell)
    area_scale = _area(solid.prep.vertices, solid.prep.faces).sum()
    for a, b in zip(fast.fragments, slow.fragments):
        assert a.mesh.is_watertight and a.mesh.is_winding_consistent
        assert abs(a.volume - b.volume) <= 1e-9 * solid.prep.volume
        ta, tb = _tri_area(a), _tri_area(b)
        assert abs(ta[~a.interior].sum() - tb[~b.interior].sum()) <= 1e-9 * area_scale
        assert abs(ta[a.interior].sum() - tb[b.interior].sum()) <= 1e-9 * area_scale
        np.testing.assert_array_equal(a.source_faces, b.source_faces)
        # exterior vertices: the manifold path's UV at the same point
        (va, fa), (vb, fb) = a.arrays(), b.arrays()
        ea = np.unique(fa[~a.interior])
        eb = np.unique(fb[~b.interior])
        if len(ea) == 0:  # a cell wholly inside the solid
            assert len(eb) == 0 and b.interior.all()
            continue
        d, j = cKDTree(vb[eb]).query(va[ea])
        close = d <= 1e-9
        assert close.mean() > 0.9
        np.testing.assert_allclose(a.uv[ea][close], b.uv[eb[j[close]]], atol=1e-7)


# --------------------------------------------------------------------------- non-convex clipping path (issue 15)

CLIPPED_MESHES = ("bunny.obj", "teddy2_VHACD_CHs.obj", "objects/mug_col.obj",
                  "random_urdfs/000/000.obj", "random_urdfs/014/014.obj", "torus")


def _clip_mesh(name):
    if name == "torus":
        return trimesh.creation.torus(1.0, 0.35, 24, 12)
    return _mesh(name)


@pytest.mark.parametrize("name", CLIPPED_MESHES)
@pytest.mark.parametrize("n", [10, 50, 100])
def test_clipping_path_equals_manifold_path(name, n, monkeypatch):
    """Non-convex solids are cut by clipping their triangles to the cells (booleans only for the
    cells that path leaves): closed fragments equal to the manifold3d path's, cell by cell (the
    clipping path forced where the cost model would pick the booleans)."""
    monkeypatch.setattr("fracture.volume.solid._Solid.clipping_cheaper", lambda self, n_seeds: True)
    m = _clip_mesh(name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FractureWarning)  # mug / teddy / 000: bodies merged
        solid = solid_for(m)
        pts = fracture.sample_seeds(m, n, np.random.default_rng(300 + n))
        fast = fracture_volume_detailed(m, 0, None, points=pts)
        slow = fracture_volume_detailed(m, 0, None, points=pts, convex_path=False)
    assert solid.convex is None and not solid.convex_many
    assert fast.stats.get("clipped") and not slow.stats.get("clipped")
    assert fast.stats["booleans"] == fast.stats["clipped_redo"] < n  # booleans only for the cells left
    assert slow.stats["booleans"] > 0
    _assert_same_as_boolean_path(fast, slow, solid)


def test_clipping_path_most_cells_without_booleans():
    """On the smooth meshes every cell is built by clipping; on random_urdfs/000 (a union of 15
    overlapping bodies, nearly coincident sheets) crossings swapped by rounding are put back in
    order, crossings on exactly coincident sheets are counted apart, and the few cells still not
    exact would go to manifold3d."""
    for name, most in (("bunny.obj", 0), ("teddy2_VHACD_CHs.obj", 0), ("random_urdfs/014/014.obj", 0),
                       ("random_urdfs/000/000.obj", 2)):
        st = _fracture(name, 100).stats
        assert st.get("clipped") and st["clipped_redo"] <= most, (name, st)


def test_clipping_path_coincident_sheets_without_booleans(monkeypatch):
    """random_urdfs/000's union keeps pairs of exactly coplanar, opposite triangles of touching
    bodies (zero-thickness sheets): a cell edge through them crosses both at bit-identical points.
    Crossings inside a triangle are numbered per polygon, not merged by coordinates, so the edge
    counts both and its corners' parity agrees: the cells are built by clipping, equal to the
    boolean path's cell by cell (these seeds left 5 cells to manifold3d when they were merged)."""
    monkeypatch.setattr("fracture.volume.solid._Solid.clipping_cheaper", lambda self, n_seeds: True)
    m = _clip_mesh("random_urdfs/000/000.obj")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FractureWarning)  # bodies merged
        solid = solid_for(m)
        pts = fracture.sample_seeds(m, 100, np.random.default_rng(100))
        fast = fracture_volume_detailed(m, 0, None, points=pts)
        slow = fracture_volume_detailed(m, 0, None, points=pts, convex_path=False)
    assert fast.stats.get("clipped") and fast.stats["clipped_redo"] == 0
    _assert_same_as_boolean_path(fast, slow, solid)


def test_clipping_path_uv_and_determinism():
    """Exterior UVs interpolate the input's in their source triangle, interior UVs are planar and
    finite; the same seed gives the same arrays."""
    m = trimesh.creation.torus(1.0, 0.35, 24, 12)
    v = np.asarray(m.vertices)
    m.visual = trimesh.visual.TextureVisuals(uv=v[:, [0, 2]] * 0.3 + 0.5)
    res = fracture_volume_detailed(m, 30, np.random.default_rng(4))
    assert res.stats.get("clipped") and res.stats["booleans"] == 0
    for fr in res.fragments:
        fv, ff = fr.arrays()
        ext_v = np.unique(ff[~fr.interior])
        np.testing.assert_allclose(fr.uv[ext_v], fv[ext_v][:, [0, 2]] * 0.3 + 0.5, atol=1e-9)
        assert np.isfinite(fr.uv).all() and fr.interior.any() and (~fr.interior).any()
    again = fracture_volume_detailed(m, 30, np.random.default_rng(4))
    for a, b in zip(res.fragments, again.fragments):
        for x, y in zip(a.arrays(), b.arrays()):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(a.uv, b.uv)
        np.testing.assert_array_equal(a.interior, b.interior)
        np.testing.assert_array_equal(a.source_faces, b.source_faces)


def test_clipping_path_declines_to_booleans(monkeypatch):
    """Cells the clipping path leaves are cut by manifold3d (here: all of them, as if every cell
    had failed a check), with the same fragments."""
    m = _mesh("bunny.obj")
    pts = fracture.sample_seeds(m, 20, np.random.default_rng(9))
    ref = fracture_volume_detailed(m, 0, None, points=pts)
    import fracture.volume.dispatch as dispatch

    real = dispatch._fracture_clipped

    def all_redone(solid, cells):
        frags, cell_of, redo = real(solid, cells)
        return [], [], np.arange(len(cells.seeds))

    monkeypatch.setattr(dispatch, "_fracture_clipped", all_redone)
    res = fracture_volume_detailed(m, 0, None, points=pts)
    assert res.stats["clipped_redo"] == 20 and res.stats["booleans"] > 0
    np.testing.assert_array_equal(res.cell, ref.cell)
    solid = solid_for(m)
    area_scale = _area(solid.prep.vertices, solid.prep.faces).sum()
    for a, b in zip(res.fragments, ref.fragments):
        _assert_same_piece(a, b, solid, area_scale)


def test_clipping_path_cost_model():
    """The boolean path is kept only where it is estimated cheaper: a small mesh at very few seeds."""
    small = solid_for(_mesh("random_urdfs/014/014.obj"))
    assert not small.clipping_cheaper(2) and small.clipping_cheaper(50)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FractureWarning)
        teddy = solid_for(_mesh("teddy2_VHACD_CHs.obj"))
    assert teddy.clipping_cheaper(2) and teddy.clipping_cheaper(100)
    m = _mesh("random_urdfs/014/014.obj")
    pts = fracture.sample_seeds(m, 2, np.random.default_rng(1))
    st = fracture_volume_detailed(m, 0, None, points=pts).stats
    assert not st.get("clipped") and st["booleans"] > 0


@pytest.mark.parametrize("name", ["bunny.obj", "random_urdfs/014/014.obj", "random_urdfs/000/000.obj", "torus"])
@pytest.mark.parametrize("n", [50, 100])
def test_clipping_path_skipped_planes_change_nothing(name, n, monkeypatch):
    """Bisectors whose cell face misses a triangle's plane are left out of its clipping
    (clipped._drop_redundant): fewer clipping rounds, and the same fragments, cell by cell, as with
    every violated plane clipped."""
    import fracture.volume.clipped as clipped

    m = _clip_mesh(name)
    seen = {}
    real = clipped._clip_pairs_tagged

    def count(V, F, pair_tri, vrow, vplane, *rest):
        seen.setdefault("rounds", []).append(int(np.bincount(vrow).max()) if len(vrow) else 0)
        return real(V, F, pair_tri, vrow, vplane, *rest)

    monkeypatch.setattr(clipped, "_clip_pairs_tagged", count)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FractureWarning)
        solid = solid_for(m)
        pts = fracture.sample_seeds(m, n, np.random.default_rng(500 + n))
        fast = fracture_volume_detailed(m, 0, None, points=pts)
        monkeypatch.setattr(tol, "CLIPPED_REDUNDANT_MIN_PLANES", 10 ** 9)  # every violated plane clipped
        full = fracture_volume_detailed(m, 0, None, points=pts)
    assert fast.stats.get("clipped") and full.stats.get("clipped")
    if name != "torus":  # (the torus' cells meet few of its faces: nothing to skip)
        assert seen["rounds"][0] < seen["rounds"][1], seen
    area_scale = _area(solid.prep.vertices, solid.prep.faces).sum()
    vol = solid.prep.volume
    assert abs(sum(f.volume for f in fast.fragments) - vol) <= VOL_REL * vol
    if fast.stats["clipped_redo"] == full.stats["clipped_redo"] == 0:
        np.testing.assert_array_equal(fast.cell, full.cell)
        for a, b in zip(fast.fragments, full.fragments):
            assert a.mesh.is_watertight and a.mesh.is_winding_consistent
            _assert_same_piece(a, b, solid, area_scale)


def test_clipping_path_batched_triangulation_equals_one_call_per_face(monkeypatch):
    """The cut faces that need manifold3d.triangulate go to it in one call, laid apart in the
    plane; with one call per face instead (the fallback) the fragments are the same."""
    import fracture.volume.clipped as clipped
    import fracture.volume.faces2d as faces2d

    m = _mesh("bunny.obj")
    solid = solid_for(m)
    pts = fracture.sample_seeds(m, 100, np.random.default_rng(17))
    calls = []
    real = faces2d._triangulate_faces

    def spy(*args):
        got = real(*args)
        calls.append(int(args[4].sum()))
        return got

    monkeypatch.setattr(clipped, "_triangulate_faces", spy)
    batched = fracture_volume_detailed(m, 0, None, points=pts)
    assert calls and calls[0] > 1  # several faces in the one call
    monkeypatch.setattr(clipped, "_triangulate_faces", lambda *args: None)
    one_by_one = fracture_volume_detailed(m, 0, None, points=pts)
    assert batched.stats["clipped_redo"] == one_by_one.stats["clipped_redo"] == 0
    np.testing.assert_array_equal(batched.cell, one_by_one.cell)
    area_scale = _area(solid.prep.vertices, solid.prep.faces).sum()
    for a, b in zip(batched.fragments, one_by_one.fragments):
        assert a.mesh.is_watertight and a.mesh.is_winding_consistent
        _assert_same_piece(a, b, solid, area_scale)


def test_cut_face_loops_ranked_and_paths_refused():
    """faces2d._loops chains each face's directed edges into its loops (leader first, in order);
    a face where a point is entered twice (a path running into a loop) is refused, not chained."""
    from fracture.volume.faces2d import _loops

    # face 0: two loops 0-1-2 and 3-4-5-6; face 1: a loop 7-8-9 plus a path 10 -> 8
    face = np.array([0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1])
    src = np.array([1, 0, 2, 3, 6, 4, 5, 7, 8, 9, 10])
    dst = np.array([2, 1, 0, 4, 3, 5, 6, 8, 9, 7, 8])
    order, size, loop_face, bad = _loops(face, src, dst)
    np.testing.assert_array_equal(bad, [1])
    np.testing.assert_array_equal(loop_face, [0, 0])
    np.testing.assert_array_equal(size, [3, 4])
    np.testing.assert_array_equal(src[order], [0, 1, 2, 3, 4, 5, 6])
    # a long loop (more pointer-jumping rounds) in shuffled order
    rng = np.random.default_rng(3)
    n = 70
    perm = rng.permutation(n)
    order, size, _, bad = _loops(np.zeros(n, np.int64), np.arange(n)[perm], ((np.arange(n) + 1) % n)[perm])
    assert len(bad) == 0 and size.tolist() == [n]
    np.testing.assert_array_equal(np.arange(n)[perm][order], np.arange(n))


def test_unique_helpers_match_numpy(monkeypatch):
    """vec._unique_cell_points is np.unique over the rows' exact bits (as a set, with its inverse),
    also when its hash collides (then it falls back to np.unique); _unique_values and _used are
    np.unique."""
    import fracture.volume.vec as vec

    rng = np.random.default_rng(5)
    pts = rng.random((400, 4))
    pts[:, 0] = rng.integers(0, 30, 400)
    pts[::3, 1:] = np.round(pts[::3, 1:], 1)
    rows = np.vstack([pts, pts[rng.integers(0, 400, 300)], [[1.0, 0.0, 0.0, 0.0], [1.0, -0.0, 0.0, 0.0]]])
    want = np.unique(np.ascontiguousarray(rows).view(np.dtype((np.void, 32))).reshape(-1))
    for collide in (False, True):
        if collide:  # every row of a cell on one key: the collision check must notice
            monkeypatch.setattr(vec, "_HASH", np.zeros(3, np.uint64))
        u, inv = vec._unique_cell_points(rows)
        assert len(u) == len(want)
        np.testing.assert_array_equal(u[inv].view(np.uint64), rows.view(np.uint64))
        assert len(np.unique(np.ascontiguousarray(u).view(np.dtype((np.void, 32))))) == len(u)
    k = rng.integers(0, 1 << 40, 5000)
    np.testing.assert_array_equal(vec._unique_values(k), np.unique(k))
    idx = rng.integers(0, 77, (50, 3))
    np.testing.assert_array_equal(vec._used(idx, 77), np.unique(idx))


@pytest.mark.parametrize("name", ["bunny.obj", "random_urdfs/014/014.obj", "torus"])
def test_per_mesh_tables_are_what_the_clipping_path_computed(name):
    """What the clipping path reads of the triangles is built once per solid (solid._Solid.triangles,
    .uv_barycentric) and gathered per fracture: equal, bit for bit, to the per-pair arithmetic it
    replaces, and reused by the next fracture of the same mesh."""
    from fracture.finish import cross3

    m = _clip_mesh(name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FractureWarning)
        solid = solid_for(m)
        tab = solid.triangles
        v, f = solid.prep.vertices, solid.prep.faces
        sel = np.random.default_rng(2).integers(0, len(f), 500)  # (a subset, with repeats, as pairs are)
        t = v[f[sel]]
        c = t.mean(axis=1)
        nrm = cross3(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        with np.errstate(invalid="ignore", divide="ignore"):
            nrm /= np.sqrt(np.einsum("ij,ij->i", nrm, nrm))[:, None]
        for got, want in [(tab.xyz[sel], t), (tab.lo_t[:, sel], t.min(axis=1).T), (tab.hi_t[:, sel], t.max(axis=1).T),
                          (tab.centre[sel], c), (tab.radius[sel], np.sqrt(((t - c[:, None]) ** 2).sum(axis=2).max(axis=1))),
                          (tab.normal[sel], nrm), (tab.offset[sel], np.einsum("ij,ij->i", nrm, t[:, 0]))]:
            np.testing.assert_array_equal(got.view(np.uint64), np.ascontiguousarray(want).view(np.uint64))
        pts = fracture.sample_seeds(m, 30, np.random.default_rng(3))
        fracture_volume_detailed(m, 0, None, points=pts)
        assert solid_for(m).triangles is tab and solid_for(m).grid is solid.grid


def test_surface_uv_table_matches_barycentric_arithmetic():
    """vec._surface_uv with the per-mesh table (solid._Solid.uv_barycentric) gives the bits of the
    per-corner barycentric arithmetic, and _corner_planar_uv those of fracture.finish.planar_uv."""
    import fracture.volume.vec as vec
    from fracture.finish import planar_uv

    m = fracture.icosphere(0.5, 2)
    m.visual = trimesh.visual.TextureVisuals(uv=m.vertices[:, :2] * 0.5 + 0.5)
    solid = solid_for(m)
    assert solid.has_uv
    v, f, uvs = solid.prep.vertices, solid.prep.faces, solid.prep.uv
    rng = np.random.default_rng(4)
    src = rng.integers(0, len(f), 300)
    w = rng.dirichlet((1, 1, 1), (300, 3))                    # points on the source triangles
    verts = np.einsum("tck,tkj->tcj", w, v[f[src]]).reshape(-1, 3)
    tris = np.arange(900).reshape(-1, 3)
    got = np.zeros((900, 2))
    vec._surface_uv(got, verts, tris, src, solid.uv_barycentric)
    s3 = np.repeat(src, 3)
    a, b, c = (v[f[s3, k]] for k in range(3))
    v0, v1, v2 = b - a, c - a, verts - a
    d00, d01, d11 = (v0 * v0).sum(1), (v0 * v1).sum(1), (v1 * v1).sum(1)
    d20, d21 = (v2 * v0).sum(1), (v2 * v1).sum(1)
    den = d00 * d11 - d01 * d01
    bv, bw = (d11 * d20 - d01 * d21) / den, (d00 * d21 - d01 * d20) / den
    uvt = uvs[f[s3]]
    want = (1 - bv - bw)[:, None] * uvt[:, 0] + bv[:, None] * uvt[:, 1] + bw[:, None] * uvt[:, 2]
    np.testing.assert_array_equal(got.view(np.uint64), want.view(np.uint64))
    nrm = rng.standard_normal((300, 3))
    nrm[::7, 1] = nrm[::7, 0]  # ties
    got = np.zeros((900, 2))
    vec._corner_planar_uv(got, verts, tris, nrm)
    np.testing.assert_array_equal(got.view(np.uint64), planar_uv(verts, np.repeat(nrm, 3, axis=0)).view(np.uint64))


@pytest.mark.parametrize("name, clipping", [("bunny.obj", True), ("torus", True), ("cylinder", False)])
def test_precompute_builds_the_per_mesh_data(name, clipping):
    """fracture.precompute(mesh, "volume") (the game's load-time step) leaves the breaks only the
    work their seeds decide: the inside-test grid with its query table, the convexity descriptions
    and, where the clipping path can run, the per-triangle tables exist before the first fracture,
    and fracturing builds none of them again."""
    m = _clip_mesh(name) if name != "cylinder" else fracture.shape_by_name("cylinder")
    fracture.clear_caches()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FractureWarning)
        fracture.precompute(m, "volume")
        s = solid_for(m)
        assert s._grid is not None and s._grid._table is not None
        assert s._convex is not None and s._convex_many is not None
        assert (s._triangles is not None) == clipping
        before = (s._grid, s._convex, s._triangles)
        pts = fracture.sample_seeds(m, 20, np.random.default_rng(8))
        fracture.fracture_mesh(m, method="volume", points=pts)
        assert (s._grid, s._convex, s._triangles) == before


def test_unique_inverse_matches_numpy():
    """vec._unique_inverse is np.unique(return_inverse=True) (the inverse flat), on keys with and
    without repeats, any shape, empty included."""
    import fracture.volume.vec as vec

    rng = np.random.default_rng(9)
    for a in (rng.integers(0, 50, (400, 3)), rng.integers(0, 1 << 50, 1000), np.arange(7)[::-1], np.zeros(0, np.int64)):
        u, inv = vec._unique_inverse(a)
        wu, winv = np.unique(a, return_inverse=True)
        np.testing.assert_array_equal(u, wu)
        np.testing.assert_array_equal(inv, winv.reshape(-1))
        assert inv.dtype == np.int64
