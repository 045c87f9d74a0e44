"""fracture.solid_repair (issue 18): open, multi-shell, holed and self-intersecting meshes break.

End-to-end invariants on the meshes users try first (``../shared/meshes``: the Utah teapot,
Suzanne, the scanned bunny, a wall with a hole; pybullet_data's duck), both methods, 10 and
50 seeds, and a hypothesis property test on closed solids with faces deleted and shells added.

The shared meshes are read from ``SHATTER_SHARED_MESHES`` or ``<workspace>/shared/meshes``
(never copied into the project): without them these tests skip, or fail where ``CI=true``.
"""
from __future__ import annotations

import os
import warnings
from pathlib import Path

import manifold3d as m3
import numpy as np
import pybullet_data
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import fracture
from fracture import FractureWarning, prepare_mesh
from fracture import solid_repair
from fracture.solid_repair import boundary_faces, solidify
from fracture.volume import solid_for
from fracture.winding import winding_number

SHARED = Path(os.environ.get("SHATTER_SHARED_MESHES", Path(__file__).resolve().parents[2] / "shared" / "meshes"))
SHARED_MESHES = ["teapot.stl", "suzanne.ply", "bunny.ply", "wallhole.obj"]
DUCK = Path(pybullet_data.getDataPath()) / "duck.obj"
VOLUME_SUM = 1e-3  # issue 18: fragment volumes sum to the solid's within this (relative)
EXTERIOR_COVER = 0.99  # ... and this much of the input area on the solid's boundary is exterior faces


def _load(name: str) -> trimesh.Trimesh:
    if name == "duck.obj":
        return trimesh.load(DUCK, force="mesh")
    path = SHARED / name
    if not path.is_file():
        msg = f"{path} is missing: the shared open meshes of issue 18 (set SHATTER_SHARED_MESHES to their folder)"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(msg)
        pytest.skip(msg)
    return trimesh.load(path, force="mesh")


def _on_surface(points: np.ndarray, tris: np.ndarray, eps: float) -> np.ndarray:
    """(P,) bool: whether each point lies within ``eps`` of the triangle soup ``tris`` (T, 3, 3)."""
    if len(tris) == 0:
        return np.zeros(len(points), bool)
    soup = trimesh.Trimesh(tris.reshape(-1, 3), np.arange(3 * len(tris)).reshape(-1, 3), process=False)
    _, dist, _ = trimesh.proximity.closest_point(soup, points)
    return dist <= eps


def _sample(tris: np.ndarray, n: int, rng) -> np.ndarray:
    """(n, 3) points uniform by area on the triangles (T, 3, 3)."""
    area = 0.5 * np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)
    k = rng.choice(len(tris), n, p=area / area.sum())
    r = rng.random((n, 2))
    flip = r.sum(axis=1) > 1
    r[flip] = 1 - r[flip]
    t = tris[k]
    return t[:, 0] + r[:, :1] * (t[:, 1] - t[:, 0]) + r[:, 1:] * (t[:, 2] - t[:, 0])


_BOUNDARY: dict = {}


def _boundary_samples(mesh: trimesh.Trimesh, prep, n: int = 1500):
    """Area-weighted points on the input's faces, and which lie on the solid's boundary (cached per mesh).

    On the boundary means: on a face of the solid, with the solid's winding number above 1/2 on
    one side of the input face there and below on the other (a zero-thickness membrane of the
    solid, outside on both sides, is no boundary).

    Returns
    -------
    points : (n, 3) float64
    on : (n,) bool
    """
    key = (hash(mesh), n)
    if key not in _BOUNDARY:
        rng = np.random.default_rng(7)
        tin = np.asarray(mesh.vertices, float)[np.asarray(mesh.faces)]
        area = 0.5 * np.linalg.norm(np.cross(tin[:, 1] - tin[:, 0], tin[:, 2] - tin[:, 0]), axis=1)
        tin = tin[area > 1e-14 * prep.diagonal**2]
        s = _sample(tin, n, rng)
        solid_tris = prep.vertices[prep.faces]
        near = _on_surface(s, solid_tris, 1e-6 * prep.diagonal)
        soup = trimesh.Trimesh(tin.reshape(-1, 3), np.arange(3 * len(tin)).reshape(-1, 3), process=False)
        _, _, tri = trimesh.proximity.closest_point(soup, s)
        nrm = soup.face_normals[tri]
        d = 1e-5 * prep.diagonal
        w = winding_number(prep.vertices, prep.faces, np.concatenate([s + d * nrm, s - d * nrm]))
        a, b = w[:n] > 0.5, w[n:] > 0.5
        _BOUNDARY[key] = (s, near & (a != b))
    return _BOUNDARY[key]


def check_invariants(mesh: trimesh.Trimesh, pieces: list, *, tiles: bool = True, n_points: int = 300, seed: int = 0) -> dict:
    """Assert the invariants of issue 18 for ``pieces`` of ``mesh``; returns the measured numbers.

    Every fragment watertight, consistently wound, positive volume; with ``tiles``, volumes sum
    to the solid's within ``VOLUME_SUM`` and sampled points lie in at most one fragment, in
    exactly one where inside the solid; at least ``EXTERIOR_COVER`` of the input area on the
    solid's boundary (by area-weighted samples) lies on exterior faces; caps are interior.
    """
    rng = np.random.default_rng(seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FractureWarning)
        # the solid both methods cut: the volume method's (closed overlapping bodies merged by a union)
        prep = solid_for(mesh).prep
    diag = prep.diagonal
    eps = 1e-6 * diag
    assert pieces
    for p in pieces:
        m = p.mesh
        assert m.is_watertight and m.is_winding_consistent and p.volume > 0 and m.volume > 0
        assert len(p.interior) == len(m.faces)
    out = {"fragments": len(pieces), "closed": sum(p.mesh.is_watertight for p in pieces)}
    solid_tris = prep.vertices[prep.faces]
    if tiles:
        total = sum(p.volume for p in pieces)
        assert abs(total - prep.volume) <= VOLUME_SUM * prep.volume, (total, prep.volume)
        pts = rng.uniform(prep.vertices.min(axis=0), prep.vertices.max(axis=0), (n_points, 3))
        count = np.zeros(n_points)
        for p in pieces:
            v, f = p.arrays()
            count += winding_number(v, f, pts) > 0.5
        inside = winding_number(prep.vertices, prep.faces, pts) > 0.5
        assert count.max() <= 1, "two fragments overlap"
        assert (count == inside).all(), "the fragments do not tile the solid"
        # exactly: the volume of their union (manifold3d) is their summed volume
        parts = [m3.Manifold(m3.Mesh64(np.ascontiguousarray(p.arrays()[0], dtype=np.float64),
                                       np.ascontiguousarray(p.arrays()[1], dtype=np.uint64))) for p in pieces]
        assert all(m.status() == m3.Error.NoError for m in parts)
        union = m3.Manifold.batch_boolean(parts, m3.OpType.Add).volume() if len(parts) > 1 else total
        assert total - union <= VOLUME_SUM * prep.volume, ("fragments overlap", total, union)
    # exterior faces: the input surface wherever the solid's boundary lies on it
    s, on_solid = _boundary_samples(mesh, prep)
    ext = np.concatenate([p.mesh.vertices[p.mesh.faces[~p.interior]] for p in pieces])
    covered = _on_surface(s[on_solid], ext, eps)
    out["input_on_boundary"] = float(on_solid.mean())
    out["exterior_cover"] = float(covered.mean()) if on_solid.any() else 1.0
    assert out["exterior_cover"] >= EXTERIOR_COVER, out
    if prep.cap is not None and prep.cap.any():  # caps are interior material
        # points well inside each cap triangle (a random point may lie within eps of the rim edge,
        # next to the exterior face it shares)
        bary = np.array([[1, 1, 1], [4, 1, 1], [1, 4, 1], [1, 1, 4]], float) / np.array([[3], [6], [6], [6]])
        c = np.einsum("kj,tjx->tkx", bary, solid_tris[prep.cap]).reshape(-1, 3)
        assert not _on_surface(c, ext, eps).any(), "a cap is exterior material"
    return out


CASES = [(name, method, n) for name in SHARED_MESHES + ["duck.obj"] for method in ("volume", "surface") for n in (10, 50)]


@pytest.mark.parametrize("name,method,n", CASES)
def test_open_meshes_break_with_the_invariants(name, method, n):
    mesh = _load(name)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pieces = fracture.fracture_mesh(mesh, n, method, seed=1)
    said = [str(w.message) for w in caught if issubclass(w.category, FractureWarning)]
    duck = name == "duck.obj"
    if not duck:
        assert any("generalized winding number" in m for m in said), said
    if method == "surface":
        # the thesis fans do not tile these solids: one warning says so and the volume method cuts them
        # (the duck is open at its UV seams only, closed once welded: no repair, but the same check)
        fb = [m for m in said if "falling back to the volume method" in m]
        assert len(fb) == 1, said
        assert not duck or "open at its UV seams" in fb[0], fb
    check_invariants(mesh, pieces)


def test_shared_meshes_solids_match_the_winding_number():
    """The solid's volume is the volume where w > 1/2 (Monte Carlo, 2000 points) and what is dropped is said."""
    rng = np.random.default_rng(3)
    for name in SHARED_MESHES:
        mesh = _load(name)
        with pytest.warns(FractureWarning, match="generalized winding number"):
            prep = prepare_mesh(mesh)
        assert prep.cap is not None and len(prep.cap) == len(prep.faces)
        assert (prep.face_index[prep.cap] == -1).all() and (prep.face_index[~prep.cap] >= 0).all()
        lo, hi = prep.vertices.min(axis=0), prep.vertices.max(axis=0)
        pts = rng.uniform(lo, hi, (2000, 3))
        w_solid = winding_number(prep.vertices, prep.faces, pts) > 0.5
        # the input's own field, its shells turned outward as the repair turns them
        v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
        w_in = np.abs(winding_number(v, f, pts))
        agree = np.mean(w_solid == (w_in > 0.5))
        assert agree >= 0.97, (name, agree)


def test_closed_meshes_never_reach_the_repair(monkeypatch):
    """Closed meshes (and ones trimesh's hole filling closes) keep today's path: the repair is not even called."""
    def boom(*a, **k):
        raise AssertionError("solidify called on a closed mesh")

    monkeypatch.setattr(solid_repair, "solidify", boom)
    fracture.clear_caches()
    box = fracture.cube()
    one_hole = trimesh.Trimesh(box.vertices, box.faces[1:], process=False)
    d = Path(pybullet_data.getDataPath())
    for m in (box, fracture.cylinder(), one_hole, trimesh.load(d / "bunny.obj", force="mesh"), _load("duck.obj")):
        for method in fracture.METHODS:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", FractureWarning)
                pieces = fracture.fracture_mesh(m, 8, method, seed=0)
            assert pieces and all(p.mesh.is_watertight for p in pieces)
    fracture.clear_caches()


@pytest.fixture
def solidify_calls(monkeypatch):
    """Counts the calls of ``solid_repair.solidify`` (the open-mesh solid is built once per mesh); caches cleared."""
    fracture.clear_caches()
    calls = []
    real = solid_repair.solidify

    def counting(*a, **k):
        calls.append(1)
        return real(*a, **k)

    monkeypatch.setattr(solid_repair, "solidify", counting)
    yield calls
    fracture.clear_caches()


def _open_icosphere():
    mesh = trimesh.creation.icosphere(2)
    return trimesh.Trimesh(mesh.vertices, mesh.faces[mesh.triangles_center[:, 1] > -0.3], process=False)


def test_preparation_is_cached_per_mesh(solidify_calls):
    mesh = _open_icosphere()
    for method in ("volume", "volume", "surface", "surface"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FractureWarning)
            fracture.fracture_mesh(mesh, 6, method, seed=0)
    assert len(solidify_calls) == 2  # once for the volume method's cache, once for the surface method's


def test_boundary_faces_tells_shells_from_scraps():
    box = trimesh.creation.box()
    scrap = np.array([[3, 0, 0], [4, 0, 0], [3, 1, 0]], float)  # a loose triangle far away
    v = np.vstack([box.vertices, scrap])
    f = np.vstack([box.faces, [[8, 9, 10]]])
    side = boundary_faces(v, f, 1e-5)
    assert (side[:12] == 1).all() and side[12] == 0
    # inverted: w is -1 inside, never above 1/2: no face bounds anything
    assert (boundary_faces(v, f[:, ::-1], 1e-5) == 0).all()
    # a box inside a box, the inner one inverted (a cavity): its faces bound the solid, facing inward
    inner = trimesh.creation.box(extents=[0.5, 0.5, 0.5])
    v2 = np.vstack([box.vertices, inner.vertices])
    f2 = np.vstack([box.faces, inner.faces[:, ::-1] + 8])
    side = boundary_faces(v2, f2, 1e-5)
    assert (side[:12] == 1).all() and (side[12:] == 1).all()
    side = boundary_faces(v2, np.vstack([box.faces, inner.faces + 8]), 1e-5)
    assert (side[12:] == 0).all()  # not inverted: w = 2 inside it, 1 around it, it bounds nothing


def test_solidify_caps_a_hole_and_merges_overlapping_shells():
    a = trimesh.creation.icosphere(2)
    keep = a.triangles_center[:, 1] < 0.6  # a big hole at the top
    b = trimesh.creation.box(extents=[0.6, 0.6, 0.6]).apply_translation([0, -1.0, 0])  # through the bottom
    v = np.vstack([a.vertices, b.vertices])
    f = np.vstack([a.faces[keep], b.faces + len(a.vertices)])
    rs = solidify(v, f, None, float(np.linalg.norm(np.ptp(v, axis=0))))
    assert rs is not None and rs.cap.any()
    m = trimesh.Trimesh(rs.vertices, rs.faces, process=False)
    assert m.is_watertight and m.is_winding_consistent and m.volume == pytest.approx(rs.volume)
    # the union: more than the cut sphere, less than sphere + box
    assert 3.5 < rs.volume < 4.19 + 0.216
    # faces keep their input face; caps have -1
    assert (rs.face_index[rs.cap] == -1).all() and (rs.face_index[~rs.cap] >= 0).all()
    # a flat mesh has no solid
    assert solidify(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float), np.array([[0, 1, 2], [1, 3, 2]]), None, 1.4) is None


# --------------------------------------------------------------------------- hypothesis


def _closed_solid(kind: int, seed: int) -> trimesh.Trimesh:
    rng = np.random.default_rng(seed)
    if kind == 0:
        m = trimesh.creation.icosphere(2)
    elif kind == 1:
        m = trimesh.creation.box(extents=rng.uniform(0.5, 2.0, 3)).subdivide().subdivide()
    elif kind == 2:
        m = trimesh.creation.cylinder(radius=0.6, height=1.5, sections=24)
    else:  # a union of two overlapping primitives (manifold3d)
        a = m3.Manifold.sphere(0.8, 32)
        b = m3.Manifold.cube([1.0, 1.0, 1.0], True).translate([0.7, 0.2, 0.1])
        g = (a + b).to_mesh()
        m = trimesh.Trimesh(np.asarray(g.vert_properties)[:, :3], np.asarray(g.tri_verts), process=False)
    rot = trimesh.transformations.random_rotation_matrix(rng.random(3))
    return trimesh.Trimesh(m.vertices @ rot[:3, :3].T, m.faces, process=False)


@settings(max_examples=int(os.environ.get("SHATTER_HYPOTHESIS_EXAMPLES", 16)), deadline=None, derandomize=os.environ.get("SHATTER_HYPOTHESIS_RANDOM") != "1", suppress_health_check=[HealthCheck.too_slow])
@given(
    kind=st.integers(0, 3),
    seed=st.integers(0, 10_000),
    delete=st.floats(0.002, 0.05),
    shells=st.lists(st.tuples(st.floats(0.1, 0.4), st.floats(0.0, 1.2)), max_size=2),
    n=st.sampled_from([10, 50]),
    method=st.sampled_from(["volume", "surface"]),
)
def test_damaged_solids_fracture_with_the_invariants(kind, seed, delete, shells, n, method):
    """Issue 18's property: random closed solids with up to 5 % of their faces deleted and closed shells
    added inside or through them fracture at 10 and 50 seeds, both methods, with every invariant of
    :func:`check_invariants` (closed fragments tiling the solid, no overlap, the surface exterior). Holes
    trimesh's fill_holes closes are included: the surface method checks its fans there too."""
    rng = np.random.default_rng(seed)
    base = _closed_solid(kind, seed)
    # up to 5 % of the faces deleted, as small patches (a face and its neighbours: holes trimesh's
    # fill_holes cannot close, so the mesh takes the winding-number repair; single-face holes it fills)
    budget = max(1, int(delete * len(base.faces)))
    gone = np.zeros(len(base.faces), bool)
    adj = base.face_adjacency
    for f0 in rng.permutation(len(gone)):
        patch = np.unique(np.r_[f0, adj[(adj == f0).any(axis=1)].ravel()])
        if gone.sum() + (~gone[patch]).sum() > budget:
            break
        gone[patch] = True
    if not gone.any():
        gone[rng.integers(len(gone))] = True
    faces = base.faces[~gone]
    v, f = [np.asarray(base.vertices)], [faces]
    off = len(base.vertices)
    for radius, reach in shells:  # extra closed shells: inside (reach small) or through the surface
        s = trimesh.creation.icosphere(1, radius=radius)
        d = rng.normal(size=3)
        s.apply_translation(d / np.linalg.norm(d) * reach * 0.6)
        v.append(s.vertices)
        f.append(s.faces + off)
        off += len(s.vertices)
    mesh = trimesh.Trimesh(np.vstack(v), np.vstack(f), process=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FractureWarning)
        pieces = fracture.fracture_mesh(mesh, n, method, seed=seed)
    check_invariants(mesh, pieces, n_points=200, seed=seed)


def test_local_breaks_and_explicit_points_on_an_open_mesh():
    mesh = _load("teapot.stl")
    c = mesh.bounds.mean(axis=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FractureWarning)
        pieces = fracture.fracture_mesh(mesh, 30, "volume", seed=0, impact=c + [0, 0, 10], radius=8.0)
        check_invariants(mesh, pieces)
        # the surface method would fall back, but the volume method needs 3D points: said in one line
        with pytest.raises(fracture.FractureError, match=r"needs \(S, 3\) seed points"):
            fracture.fracture_mesh(mesh, 5, "surface", points=np.random.default_rng(0).uniform(-20, 20, (5, 2)))


def test_closed_bodies_touching_keep_the_union_and_the_surface_method_falls_back():
    # pybullet's mug collision mesh: closed bodies touching along edges, merged by the volume method's union
    mug = trimesh.load(Path(pybullet_data.getDataPath()) / "objects" / "mug_col.obj", force="mesh")
    fracture.clear_caches()
    with pytest.warns(FractureWarning, match="falling back to the volume method") as caught:
        pieces = fracture.fracture_mesh(mug, 8, "surface", seed=0)
    said = [str(w.message) for w in caught]
    assert any("closed bodies that touch along edges" in m for m in said)
    assert not any("generalized winding number" in m for m in said)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FractureWarning)
        direct = fracture.fracture_mesh(mug, 8, "volume", seed=0)
    # the fallback places the seeds the volume method places: the same fragments
    assert len(pieces) == len(direct)
    for a, b in zip(pieces, direct):
        np.testing.assert_array_equal(a.arrays()[0], b.arrays()[0])
    fracture.clear_caches()


def test_precompute_surface_also_prepares_the_fallback_solid(solidify_calls):
    mesh = _open_icosphere()
    fracture.precompute(mesh, "surface")
    assert len(solidify_calls) == 2  # the surface method's preparation and the volume method's solid
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FractureWarning)
        fracture.fracture_mesh(mesh, 6, "surface", seed=0)
        fracture.fracture_mesh(mesh, 6, "volume", seed=0)
    assert len(solidify_calls) == 2  # nothing prepared in the break


def test_an_inverted_open_bowl_far_from_the_origin_is_turned_outward():
    # which way a shell faces comes from its capped (closed) volume, not from its open one
    s = trimesh.creation.icosphere(3)
    keep = s.triangles_center[:, 1] < -0.05
    v = np.asarray(s.vertices) + [50.0, 20.0, -30.0]
    f = np.asarray(s.faces)[keep][:, ::-1]  # inward-wound bowl
    rs = solidify(v, f, None, float(np.linalg.norm(np.ptp(v, axis=0))))
    assert rs is not None and rs.cap.any()
    assert rs.volume == pytest.approx(2 / 3 * np.pi, rel=0.1)  # about half the unit ball
    m = trimesh.Trimesh(rs.vertices, rs.faces, process=False)
    assert m.is_watertight and m.volume > 0


def test_precompute_surface_prepares_the_duck_s_fallback_too(monkeypatch):
    """The duck (open at its UV seams) may fall back from the surface method: ``precompute(mesh, "surface")``
    prepares the volume method's solid at load, so the break itself prepares nothing."""
    import fracture.surface
    import fracture.volume.solid

    duck = _load("duck.obj")
    fracture.clear_caches()
    fracture.precompute(duck, "surface")
    calls = []

    def counting(*a, **k):
        calls.append(1)
        return prepare_mesh(*a, **k)

    monkeypatch.setattr(fracture.volume.solid, "prepare_mesh", counting)
    monkeypatch.setattr(fracture.surface, "prepare_mesh", counting)
    with pytest.warns(FractureWarning, match="open at its UV seams"):
        pieces = fracture.fracture_mesh(duck, 10, "surface", seed=1)
    assert pieces and calls == []
    fracture.clear_caches()
