"""fracture.prepare: prepare_mesh (validation, welding, repair, orientation) and its helpers."""
import warnings

import numpy as np
import pytest
import trimesh

from fracture import FractureError, FractureWarning, UnrepairableMeshError, mass_properties, shapes
from fracture.prepare import edge_topology, n_bodies, prepare_mesh, signed_volumes, weld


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


def test_repairs_record_what_was_warned():
    """Every warned repair is in ``warned``; dropping degenerate triangles is recorded, not warned."""
    c = shapes.cube()
    v = np.vstack([c.vertices, c.vertices[:1]])
    f = np.vstack([c.faces[1:], [[0, 0, 1]]])  # one triangle missing, one degenerate
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        p = prepare_mesh(trimesh.Trimesh(v, f, process=False))
    said = [str(x.message) for x in w if issubclass(x.category, FractureWarning)]
    assert p.warned == said and len(said) == 1 and "open" in said[0]
    assert len(p.repairs) == 2 and p.repairs[0].startswith("dropped 1 degenerate")
    assert p.warned == p.repairs[1:]
    assert prepare_mesh(shapes.cube()).warned == []


def test_unrepairable_meshes_raise_the_typed_error():
    # an open strip encloses no volume: no solid can be made of it (issue 18 closes open meshes that do)
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [2, 0, 0], [2, 1, 0.3]], float)
    strip = trimesh.Trimesh(v, [[0, 1, 2], [1, 3, 2], [1, 4, 3], [4, 5, 3]], process=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FractureWarning)
        with pytest.raises(UnrepairableMeshError, match=r"open or non-manifold .* a closed \(watertight\) mesh is needed") as exc:
            prepare_mesh(strip)
    assert isinstance(exc.value, FractureError) and exc.value.open_edges and not exc.value.closed_bodies
    # other bad input stays a plain FractureError
    with pytest.raises(FractureError) as exc:
        prepare_mesh(trimesh.Trimesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]), [[0, 1, 2], [0, 2, 1]], process=False))
    assert not isinstance(exc.value, UnrepairableMeshError)


def test_body_count_and_signed_volumes():
    a, b = shapes.cube(), shapes.cube()
    two = trimesh.Trimesh(np.vstack([a.vertices, b.vertices + 3.0]), np.vstack([a.faces, b.faces + 8]), process=False)
    p = prepare_mesh(two)
    assert n_bodies(p) == 2 and n_bodies(prepare_mesh(a)) == 1
    labels = (np.arange(len(p.faces)) >= 12).astype(np.int64)
    vols = signed_volumes(p.vertices, p.faces, labels, 2)
    np.testing.assert_allclose(vols, [1.0, 1.0], rtol=1e-12)
    np.testing.assert_allclose(signed_volumes(p.vertices, p.faces), [2.0], rtol=1e-12)


def _textured(mesh, uv_of_corner):
    """``mesh`` with one vertex per corner and the UVs ``uv_of_corner`` (3F, 2)."""
    v = np.asarray(mesh.vertices)[np.asarray(mesh.faces)].reshape(-1, 3)
    return trimesh.Trimesh(v, np.arange(len(v)).reshape(-1, 3), visual=trimesh.visual.TextureVisuals(uv=uv_of_corner),
                           process=False)


def test_seams_are_uv_seams_only():
    """``PreparedMesh.seams``: closed once welded, but open where vertices with different UVs meet (trimesh's
    is_watertight False); not for split corners without UVs (an STL) or with one UV per position."""
    box = shapes.cube()
    corners = np.asarray(box.vertices)[np.asarray(box.faces)].reshape(-1, 3)
    rng = np.random.default_rng(0)
    seamed = _textured(box, rng.random((len(corners), 2)))            # every corner its own UV: seams everywhere
    by_position = _textured(box, corners[:, :2] * 0.5 + 0.25)         # one UV per position: no seam
    assert not trimesh.load(trimesh.util.wrap_as_stream(seamed.export(file_type="obj")), file_type="obj",
                            force="mesh").is_watertight
    assert prepare_mesh(seamed).seams
    assert not prepare_mesh(by_position).seams
    assert not prepare_mesh(_unwelded_cube()).seams                   # no UVs: an STL's split corners
    assert not prepare_mesh(box).seams
    with pytest.warns(FractureWarning):                               # repaired: what its repair says instead
        holed = prepare_mesh(_textured(trimesh.Trimesh(box.vertices, box.faces[1:], process=False),
                                       rng.random((33, 2))))
    assert not holed.seams


def test_solid_mesh_marks_what_the_repair_added():
    from fracture.prepare import solid_mesh

    box = shapes.cube()
    closed, mask = solid_mesh(box)
    assert mask is None and closed.is_watertight and len(closed.faces) == 12
    with pytest.warns(FractureWarning, match="fill_holes"):
        solid, mask = solid_mesh(trimesh.Trimesh(box.vertices, box.faces[2:], process=False))
    pm = prepare_mesh(solid)
    assert solid.is_watertight and mask is not None and mask.shape == (len(solid.faces),) and mask.sum() == 2
    assert pm.volume == pytest.approx(1.0) and not pm.repairs      # the solid is closed as given
    # the mask is the faces that lie on none of the input's: the two that close the hole
    kept = {tuple(sorted(map(tuple, np.round(box.vertices[f], 9)))) for f in box.faces[2:]}
    got = [tuple(sorted(map(tuple, np.round(solid.vertices[f], 9)))) for f in solid.faces]
    assert [g not in kept for g in got] == mask.tolist()
    # UVs travel with the solid
    uv = np.random.default_rng(1).random((len(box.vertices), 2))
    tex = trimesh.Trimesh(box.vertices, box.faces[2:], visual=trimesh.visual.TextureVisuals(uv=uv), process=False)
    with pytest.warns(FractureWarning):
        solid, _ = solid_mesh(tex)
    np.testing.assert_allclose(solid.visual.uv, uv[: len(solid.vertices)])
