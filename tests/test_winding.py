"""fracture.winding: the exact generalized winding number."""
import numpy as np
import pytest
import trimesh

import fracture.winding as W
from fracture.winding import solid_angles, winding_number


def test_closed_mesh_is_one_inside_zero_outside():
    m = trimesh.creation.icosphere(2)
    inside = np.array([[0, 0, 0], [0.5, 0.2, -0.1], [0, 0, 0.95]])
    outside = np.array([[2, 0, 0], [0, 0, 1.05], [5, 5, 5]])
    np.testing.assert_allclose(winding_number(m.vertices, m.faces, inside), 1.0, atol=1e-12)
    np.testing.assert_allclose(winding_number(m.vertices, m.faces, outside), 0.0, atol=1e-12)
    # inverted winding: -1 inside
    np.testing.assert_allclose(winding_number(m.vertices, m.faces[:, ::-1], inside), -1.0, atol=1e-12)


def test_nested_and_overlapping_shells_count():
    a = trimesh.creation.box()
    b = trimesh.creation.box().apply_translation([0.5, 0, 0])
    v = np.vstack([a.vertices, b.vertices])
    f = np.vstack([a.faces, b.faces + len(a.vertices)])
    w = winding_number(v, f, [[0.25, 0, 0], [-0.4, 0, 0], [0.9, 0, 0], [2, 0, 0]])
    np.testing.assert_allclose(w, [2, 1, 1, 0], atol=1e-12)


def test_open_hemisphere_is_one_half_at_its_centre():
    m = trimesh.creation.icosphere(3)
    keep = m.triangles_center[:, 1] > 0
    # the rim is not exactly planar (y > 0 by centre), so about 1/2, not exactly
    w = winding_number(m.vertices, m.faces[keep], [[0, 0, 0]])
    assert w[0] == pytest.approx(0.5, abs=0.03)


def test_single_triangle_solid_angle():
    # a triangle seen from its normal side is negative, from behind positive; an octant from the origin is 4 pi / 8
    tri = np.array([[[1, 0, 0], [0, 1, 0], [0, 0, 1]]], float)
    om = solid_angles(np.array([[0, 0, 0], [1, 1, 1]], float), tri)
    assert om.shape == (2, 1)
    assert om[0, 0] == pytest.approx(4 * np.pi / 8, rel=1e-12)
    assert om[1, 0] < 0


def test_chunking_does_not_change_the_result(monkeypatch):
    m = trimesh.creation.icosphere(2)
    p = np.random.default_rng(0).uniform(-1.5, 1.5, (57, 3))
    full = winding_number(m.vertices, m.faces, p)
    monkeypatch.setattr(W, "_CHUNK_ELEMENTS", 1)  # one point per chunk
    np.testing.assert_allclose(winding_number(m.vertices, m.faces, p), full, atol=1e-13)
    assert winding_number(m.vertices, m.faces, np.zeros((0, 3))).shape == (0,)
    assert (winding_number(m.vertices, np.zeros((0, 3), int), p) == 0).all()


def test_far_from_the_origin_stays_exact():
    m = trimesh.creation.icosphere(2)
    off = np.array([1e5, -2e5, 3e5])
    w = winding_number(m.vertices + off, m.faces, off + [[0, 0, 0], [3, 0, 0]])
    np.testing.assert_allclose(w, [1, 0], atol=1e-9)
