"""fracture.material: the input's interior faces stay interior in the fragments (fracture_mesh(interior=...))."""
import os
import warnings

import numpy as np
import pytest
import trimesh

import fracture
from fracture import FractureError, FractureWarning
from fracture.material import carry_interior, material_planes

REL = 1e-6


def _areas(frags):
    """(interior area, exterior area) summed over fragments."""
    out = np.zeros(2)
    for fr in frags:
        v, f = fr.arrays()
        t = v[f]
        a = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
        i = np.asarray(fr.interior, bool)
        out += a[i].sum(), a[~i].sum()
    return out


def _face_areas(mesh):
    t = mesh.triangles
    return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)


def _bunny():
    pb = pytest.importorskip("pybullet_data")
    return trimesh.load(os.path.join(pb.getDataPath(), "bunny.obj"), force="mesh", process=False)


def _piece(mesh, method, n=4, seed=1):
    """The largest fragment of ``mesh`` as (trimesh, interior mask): what a re-break starts from."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FractureWarning)
        big = max(fracture.fracture_mesh(mesh, n, method=method, seed=seed), key=lambda f: f.volume)
    v, f = big.arrays()
    return trimesh.Trimesh(v, f, process=False), np.asarray(big.interior, bool)


@pytest.mark.parametrize("shape", ["cube", "cylinder", "bunny"])
@pytest.mark.parametrize("first", fracture.METHODS)
@pytest.mark.parametrize("second", fracture.METHODS)
def test_a_rebroken_fragment_keeps_its_old_cuts_interior(shape, first, second):
    mesh = _bunny() if shape == "bunny" else fracture.shape_by_name(shape)
    piece, cut = _piece(mesh, first)
    a = _face_areas(piece)
    old_int, old_ext = a[cut].sum(), a[~cut].sum()
    assert old_int > 0 and old_ext > 0
    for n in (3, 20):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FractureWarning)
            new = fracture.fracture_mesh(piece, n, method=second, seed=2, interior=cut)
            plain = fracture.fracture_mesh(piece, n, method=second, seed=2)
        new_int, new_ext = _areas(new)
        plain_int, plain_ext = _areas(plain)
        assert new_ext == pytest.approx(old_ext, rel=REL)                 # only the original surface is exterior
        assert new_int >= old_int * (1 - REL)
        assert new_int == pytest.approx(plain_int + old_int, rel=REL)     # the new cuts and the old ones
        assert plain_ext == pytest.approx(old_ext + old_int, rel=REL)     # without the mask: the old bug
        for a_, b_ in zip(new, plain):                                    # the mask only adds interior faces
            assert np.array_equal(a_.arrays()[1], b_.arrays()[1])
            assert np.all(np.asarray(a_.interior) >= np.asarray(b_.interior))


def _path_case(path):
    """A mesh, seeds and method that make the volume method take ``path`` (checked by its stats)."""
    if path == "convex":
        return fracture.cube(), 20
    if path == "convex_many":
        return fracture.shape_by_name("icosphere20k"), 30
    piece, _ = _piece(_bunny(), "volume")
    return (piece, 30) if path == "clipped" else (piece, 3)


@pytest.mark.parametrize("path", ["surface", "convex", "convex_many", "clipped", "booleans"])
def test_fragment_faces_on_marked_input_faces_are_interior_on_every_path(path):
    """A mask over random faces (no two coplanar input faces of different material, which would turn the
    convex paths off): the fragment area turned interior is exactly the marked input area."""
    mesh, n = (fracture.cylinder(), 20) if path == "surface" else _path_case(path)
    a = _face_areas(mesh)
    rng = np.random.default_rng(5)
    mask = rng.random(len(mesh.faces)) < 0.4
    planes = material_planes(mesh.vertices, mesh.faces, mask)
    if planes.mixed:   # whole planes instead (the cube's sides, the cylinder's caps): one material each
        g = planes.group
        assert len(g) == len(mesh.faces)
        mask = np.isin(g, np.nonzero(rng.random(g.max() + 1) < 0.5)[0])
        assert mask.any() and not material_planes(mesh.vertices, mesh.faces, mask).mixed
    method = "surface" if path == "surface" else "volume"
    stats, plain_stats = {}, {}
    new = fracture.fracture_mesh(mesh, n, method=method, seed=3, interior=mask, stats=stats)
    plain = fracture.fracture_mesh(mesh, n, method=method, seed=3, stats=plain_stats)
    if method == "volume":
        assert stats == plain_stats and stats.get(path, 0)               # the path under test ran, as without a mask
    (ni, ne), (pi, pe) = _areas(new), _areas(plain)
    assert ni - pi == pytest.approx(a[mask].sum(), rel=REL)
    assert pe - ne == pytest.approx(a[mask].sum(), rel=REL)


@pytest.mark.parametrize("method", fracture.METHODS)
def test_a_plane_of_both_materials_is_split_at_the_input_triangles(method):
    """One triangle of each cube side marked: the volume method's convex paths would merge each side into
    one polygon, so it cuts by booleans; the marked area comes out interior exactly."""
    mesh = fracture.cube()
    mask = np.zeros(len(mesh.faces), bool)
    mask[::2] = True
    assert material_planes(mesh.vertices, mesh.faces, mask).mixed
    stats = {}
    new = fracture.fracture_mesh(mesh, 12, method=method, seed=4, interior=mask, stats=stats)
    plain = fracture.fracture_mesh(mesh, 12, method=method, seed=4)
    if method == "volume":
        assert stats.get("booleans", 0) > 0 and not stats.get("convex")
    a = _face_areas(mesh)
    assert _areas(new)[0] - _areas(plain)[0] == pytest.approx(a[mask].sum(), rel=REL)
    assert _areas(new)[1] == pytest.approx(a[~mask].sum(), rel=REL)


def _same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        (vx, fx), (vy, fy) = x.arrays(), y.arrays()
        assert np.array_equal(vx, vy) and np.array_equal(fx, fy)
        assert np.array_equal(x.interior, y.interior) and x.interior.dtype == y.interior.dtype
        assert (x.uv is None) == (y.uv is None) and (x.uv is None or np.array_equal(x.uv, y.uv))
        assert x.volume == y.volume and np.array_equal(x.center_mass, y.center_mass)
        assert x.convex == y.convex and np.array_equal(x.source_faces, y.source_faces)


@pytest.mark.parametrize("method", fracture.METHODS)
@pytest.mark.parametrize("shape", ["cube", "cylinder"])
def test_no_mask_and_an_all_false_mask_change_nothing(method, shape):
    mesh = fracture.shape_by_name(shape)
    s0, s1, s2 = {}, {}, {}
    base = fracture.fracture_mesh(mesh, 15, method=method, seed=9, stats=s0)
    _same(base, fracture.fracture_mesh(mesh, 15, method=method, seed=9, interior=None, stats=s1))
    _same(base, fracture.fracture_mesh(mesh, 15, method=method, seed=9, stats=s2,
                                       interior=np.zeros(len(mesh.faces), bool)))
    _same(base, fracture.fracture_mesh(mesh, 15, method=method, seed=9, interior=[0] * len(mesh.faces)))
    assert s0 == s1 == s2


def test_a_bad_mask_is_refused_with_what_would_be_right():
    mesh = fracture.cube()
    with pytest.raises(FractureError, match=r"shape \(12,\).*got shape \(11,\)"):
        fracture.fracture_mesh(mesh, 4, seed=0, interior=np.zeros(11, bool))
    with pytest.raises(FractureError, match=r"shape \(12,\).*got shape \(12, 1\)"):
        fracture.fracture_mesh(mesh, 4, seed=0, interior=np.zeros((12, 1), bool))
    with pytest.raises(FractureError, match="0 and 1"):
        fracture.fracture_mesh(mesh, 4, seed=0, interior=np.full(12, 2))
    with pytest.raises(FractureError, match="bool"):
        fracture.fracture_mesh(mesh, 4, seed=0, interior=np.array(["x"] * 12))
    ones = fracture.fracture_mesh(mesh, 4, seed=0, interior=np.ones(12))            # 0/1 numbers are accepted
    assert all(np.asarray(f.interior).all() for f in ones)


def test_an_open_input_is_repaired_and_the_mask_still_maps():
    """A cube without its top side, one bottom triangle marked: the fracture closes the hole (its
    patch lies on no input face and keeps the method's material), the marked area comes out interior."""
    box = fracture.cube()
    mesh = trimesh.Trimesh(box.vertices, box.faces[box.face_normals[:, 1] < 0.5], process=False)
    mask = np.zeros(len(mesh.faces), bool)
    mask[np.nonzero(mesh.face_normals[:, 1] < -0.5)[0][0]] = True
    marked = _face_areas(mesh)[mask].sum()
    for method in fracture.METHODS:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FractureWarning)
            new = fracture.fracture_mesh(mesh, 8, method=method, seed=1, interior=mask)
            plain = fracture.fracture_mesh(mesh, 8, method=method, seed=1)
        (ni, ne), (pi, pe) = _areas(new), _areas(plain)
        assert ne == pytest.approx(pe - marked, rel=REL) and ni == pytest.approx(pi + marked, rel=REL)


def test_carry_interior_replaces_the_mask_it_changes_and_never_clears_one():
    mesh = fracture.cube()
    frags = fracture.fracture_mesh(mesh, 6, method="volume", seed=2)
    before = [f.interior for f in frags]
    copies = [f.interior.copy() for f in frags]
    mask = np.zeros(len(mesh.faces), bool)
    mask[:2] = True
    carry_interior(material_planes(mesh.vertices, mesh.faces, mask), frags)
    assert all(np.array_equal(b, c) for b, c in zip(before, copies))              # old arrays untouched
    assert any(f.interior is not b for f, b in zip(frags, before))
    assert all(np.all(f.interior >= c) for f, c in zip(frags, copies))
    assert material_planes(mesh.vertices, mesh.faces, np.zeros(len(mesh.faces), bool)) is None
