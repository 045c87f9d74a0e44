"""Fragment colliders: inset convex pieces inside their fragments, the piece cap, when siblings need no ghosts."""
import numpy as np
import pytest
from scipy.spatial import ConvexHull

import fracture
from game.colliders import collider_pieces, collider_pieces_batch, colliders_disjoint, shrink_piece
from game.break_plan import validated_fragments


def _pieces_of(pc):
    return [pc] if isinstance(pc, np.ndarray) else list(pc)


def _break(mesh, seeds, method="surface", seed=0):
    geo = validated_fragments(fracture.fracture_mesh(mesh, seeds, method=method, seed=seed), mesh)
    hulls = [np.asarray(f.hull_vertices, dtype=np.float64) - geo.centers[i] for i, f in enumerate(geo.fragments)]
    return geo, hulls


def test_shrink_piece_moves_every_face_in_by_the_inset():
    box = fracture.cube(1.0).vertices
    out = shrink_piece(box, 0.01)
    h = ConvexHull(out)
    assert np.allclose(np.abs(h.equations[:, 3]), 0.49)        # faces 1 cm in from 0.5 m
    assert np.array_equal(shrink_piece(box, 0.0), box)            # no inset: the piece itself


def test_shrink_piece_never_collapses_a_thin_piece():
    slab = fracture.cube(1.0).vertices * [1.0, 0.002, 1.0]     # 2 mm thick
    out = shrink_piece(slab, 0.01, min_scale=0.25)
    assert ConvexHull(out).volume == pytest.approx(ConvexHull(slab).volume * 0.25 ** 3)


@pytest.mark.parametrize("seeds", [10, 50])
def test_surface_colliders_lie_inside_their_fragments_and_respect_the_cap(seeds):
    """The inset pieces of one fragment never hold more volume than the fragment, and at most ``cap`` of them."""
    geo, hulls = _break(fracture.cylinder(), seeds)
    cap = 8
    pieces, paths = collider_pieces_batch(geo.fragments, geo.vertices, geo.faces, geo.volumes, geo.centers, hulls,
                                          cap, 0.003, 0.25, 0.0, with_paths=True)
    assert len(pieces) == len(paths) == len(geo.fragments)
    assert set(paths) <= {"convex", "pyramids", "hull", "general"}
    for i, pc in enumerate(pieces):
        parts = _pieces_of(pc)
        assert 1 <= len(parts) <= cap
        if paths[i] in ("convex", "pyramids"):
            assert sum(ConvexHull(p).volume for p in parts) <= geo.volumes[i] * (1 + 1e-9)


def test_one_shared_centre_needs_no_ghosts_and_a_single_hull_does():
    geo, hulls = _break(fracture.cylinder(), 30)
    _, paths = collider_pieces_batch(geo.fragments, geo.vertices, geo.faces, geo.volumes, geo.centers, hulls,
                                     with_paths=True)
    assert colliders_disjoint(geo.fragments, "surface", paths)
    # the thesis's one hull per fragment may reach into a neighbour
    _, paths1 = collider_pieces_batch(geo.fragments, geo.vertices, geo.faces, geo.volumes, geo.centers, hulls,
                                      max_pieces=1, with_paths=True)
    assert set(paths1) == {"hull"} and not colliders_disjoint(geo.fragments, "surface", paths1)


def test_volume_cells_of_a_convex_solid_are_convex_and_disjoint():
    geo, hulls = _break(fracture.cube(1.0), 12, method="volume", seed=2)
    pieces, paths = collider_pieces_batch(geo.fragments, geo.vertices, geo.faces, geo.volumes, geo.centers, hulls,
                                          with_paths=True)
    assert set(paths) == {"convex"} and colliders_disjoint(geo.fragments, "volume", paths)
    assert all(isinstance(pc, np.ndarray) for pc in pieces)


def test_collider_pieces_of_a_convex_fragment_is_its_hull():
    geo, hulls = _break(fracture.cube(1.0), 6, method="volume", seed=1)
    f = geo.fragments[0]
    out = collider_pieces(f, geo.vertices[0], geo.faces[0], geo.volumes[0], geo.centers[0])
    assert len(out) == 1 and np.allclose(out[0], np.asarray(f.hull_vertices) - geo.centers[0])
