"""game/impact.py: the struck-set collision and the crater's ejecta, as pure functions."""
import numpy as np
import pytest
import trimesh

from game.impact import crater_transfer, first_hit, struck_fragment

OPTS = dict(min_mass_ratio=2.0, restitution=0.1, radius=0.25, ejecta_share=0.5, spread=0.5)


def test_first_hit_finds_the_nearest_triangle_along_the_ray():
    a = trimesh.creation.box((1, 1, 1))
    b = trimesh.creation.box((1, 1, 1))
    b.apply_translation((0, 0, -2))
    tris = np.concatenate([a.triangles, b.triangles])
    k, t = first_hit(tris, (0.1, 0.2, 5.0), (0, 0, -2.0))           # direction need not be unit
    assert k < len(a.faces) and np.isclose(t, (5.0 - 0.5) / 2.0)     # a's top face, not b's
    k, t = first_hit(tris, (0.1, 0.2, -1.0), (0, 0, -1.0))            # from between them: b
    assert k >= len(a.faces) and np.isclose(t, 0.5)
    assert first_hit(tris, (3.0, 0.0, 5.0), (0, 0, -1.0)) == (-1, float("inf"))   # misses both
    assert first_hit(np.zeros((0, 3, 3)), (0, 0, 0), (1, 0, 0))[0] == -1


def _case(rng, K=40):
    masses = rng.uniform(0.5, 8.0, K)
    offsets = rng.normal(size=(K, 3)) * 0.4
    distance = np.linalg.norm(offsets, axis=1)
    free = rng.random(K) < 0.8
    return masses, distance, offsets, free


@pytest.mark.parametrize("seed", range(8))
def test_momentum_is_exact_and_energy_is_the_collisions_plus_the_ejecta_share(seed):
    rng = np.random.default_rng(seed)
    masses, distance, offsets, free = _case(rng)
    M_obj = masses.sum()
    J = np.array([0.0, 0.0, -30.0])                  # the engine's impulse on the whole object
    vp_now = np.array([0.0, 0.0, -20.0]) - J / 2.0    # ... and the projectile after it
    v_obj = J / M_obj
    struck = int(np.argmin(distance))
    dv0, dv, vp = crater_transfer(masses, distance, offsets, free, struck, J, 2.0, vp_now, v_obj, M_obj, **OPTS)
    v = v_obj + dv0 + dv
    np.testing.assert_allclose(dv0 + v_obj, 0.0, atol=1e-12)         # the object before the hit
    np.testing.assert_allclose(2.0 * vp + (masses[:, None] * v).sum(0), [0.0, 0.0, -40.0], atol=1e-9)
    ke = 0.5 * 2.0 * vp @ vp + 0.5 * float((masses * (v * v).sum(1)).sum())
    # the struck set and its two-body collision
    moved_in = (dv @ [0, 0, -1.0]) > 1e-12
    M = masses[moved_in].sum()
    assert moved_in[struck] and M >= 2.0 * 2.0 - 1e-12
    mu = 2.0 * M / (2.0 + M)
    j = 1.1 * mu * 20.0
    np.testing.assert_allclose(vp, [0.0, 0.0, -20.0 + j / 2.0])
    ejecta = (dv @ [0, 0, -1.0]) < -1e-12
    assert not (ejecta & ~free).any() and (distance[ejecta] < 0.25).all()
    dissipated = 0.5 * (1 - 0.1 ** 2) * mu * 20.0 ** 2
    expected = 0.5 * 2.0 * vp @ vp + j * j / (2 * M) + (0.5 * dissipated if ejecta.any() else 0.0)
    np.testing.assert_allclose(ke, expected, rtol=1e-9)
    assert ke <= 0.5 * 2.0 * 20.0 ** 2                                # nothing made
    assert np.abs(dv[~(moved_in | ejecta)]).max(initial=0.0) == 0.0   # the rest keeps the object's motion


def test_every_ejected_piece_leaves_the_crater_towards_the_shooter_at_one_speed():
    rng = np.random.default_rng(3)
    masses, distance, offsets, free = _case(rng, 60)
    free[:] = True
    J = np.array([0.0, 0.0, -30.0])
    dv0, dv, vp = crater_transfer(masses, distance, offsets, free, int(np.argmin(distance)), J, 2.0,
                                  np.array([0.0, 0.0, -5.0]), np.zeros(3), 0.0, **OPTS)
    assert not dv0.any()                          # a static object: the engine's impulse moved nothing
    ej = (dv @ [0, 0, -1.0]) < 0
    assert ej.sum() >= 2
    speeds = np.linalg.norm(dv[ej], axis=1)
    np.testing.assert_allclose(speeds, speeds[0])
    assert (dv[ej][:, 2] > 0).all()               # back along the shot (+z), out of the crater


def test_a_static_struck_body_or_a_receding_projectile_changes_nothing():
    rng = np.random.default_rng(1)
    masses, distance, offsets, free = _case(rng)
    masses[0] = 0.0
    J = np.array([0.0, 0.0, -30.0])
    vp = np.array([0.0, 0.0, -1.0])
    for struck, vel in ((0, vp), (1, np.array([0.0, 0.0, 30.0]))):    # static; moving away after the hit
        dv0, dv, out = crater_transfer(masses, distance, offsets, free, struck, J, 2.0, vel, np.zeros(3),
                                       masses.sum(), **OPTS)
        assert not dv0.any() and not dv.any() and np.array_equal(out, vel)
    dv0, dv, out = crater_transfer(masses, distance, offsets, free, 1, np.zeros(3), 2.0, vp, np.zeros(3),
                                   masses.sum(), **OPTS)
    assert not dv.any() and np.array_equal(out, vp)                   # no impulse seen


def test_no_ejecta_share_is_the_plain_collision_and_a_light_sliver_meets_what_lies_behind_it():
    masses = np.array([0.1, 1.5, 3.0, 50.0])
    distance = np.array([0.01, 0.05, 0.1, 1.2])
    offsets = np.array([[0, 0, -0.01], [0.05, 0, -0.02], [0, 0.1, -0.05], [0, 0, -1.2]])
    J = np.array([0.0, 0.0, -30.0])
    dv0, dv, vp = crater_transfer(masses, distance, offsets, np.ones(4, bool), 0, J, 2.0,
                                  np.array([0.0, 0.0, -5.0]), J / masses.sum(), masses.sum(),
                                  **{**OPTS, "ejecta_share": 0.0})
    moved = np.abs(dv).sum(1) > 0
    assert moved.tolist() == [True, True, True, False]   # 0.1 + 1.5 < 4 kg: the third piece too
    np.testing.assert_allclose(dv[:3] - dv[0], 0.0)      # the set moves as one


def test_the_struck_fragment_is_the_first_one_on_the_shots_path_and_distances_are_to_surfaces():
    """Three boxes in a row along -z (the shot's direction); the shot enters the front one at its face.
    The side box touching the contact's edge is at distance 0 too; the far one only gets a lower bound."""
    box = trimesh.creation.box((0.2, 0.2, 0.2))
    centers = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -0.2], [0.2, 0.0, 0.0], [0.0, 0.0, -3.0]])
    verts = [box.vertices.copy() for _ in centers]
    faces = [box.faces.copy() for _ in centers]
    hulls = [box.vertices.copy() for _ in centers]
    contact = np.array([0.1, 0.0, 0.1])          # on the front box's +z face, on its edge with the side box
    struck, d = struck_fragment(verts, faces, centers, hulls, contact, np.array([0.0, 0.0, -1.0]), 0.2)
    assert struck == 0
    np.testing.assert_allclose(d[[0, 2]], 0.0, atol=1e-12)
    assert d[1] == pytest.approx(0.2)           # the box behind: its front face is 0.2 m deeper
    assert d[3] > 0.2 and d[3] <= np.linalg.norm(centers[3] - contact)
    struck, d = struck_fragment(verts, faces, centers, hulls, np.array([3.0, 0.0, 0.1]), np.array([0.0, 0.0, -1.0]),
                                0.2)
    assert struck == -1 and (d > 0.2).all()      # a shot beside them all meets none


def test_extents_made_with_the_plan_give_the_same_search():
    """A plan made in the worker carries its fragments' extents (game/break_plan.py); the search with them
    is the search that computes them (every one a collider point's distance from its centre)."""
    from game.impact import hull_extents

    rng = np.random.default_rng(4)
    hulls = [rng.normal(0, 0.1, (int(n), 3)) for n in rng.integers(4, 30, 12)]
    ext = hull_extents(hulls)
    np.testing.assert_allclose(ext, [np.linalg.norm(h, axis=1).max() for h in hulls])
    box = trimesh.creation.box((0.2, 0.2, 0.2))
    centers = rng.uniform(-0.5, 0.5, (12, 3))
    verts, faces = [box.vertices.copy()] * 12, [box.faces.copy()] * 12
    for contact in rng.uniform(-0.5, 0.5, (5, 3)):
        a = struck_fragment(verts, faces, centers, hulls, contact, np.array([0.0, 0.0, -1.0]), 0.2)
        b = struck_fragment(verts, faces, centers, hulls, contact, np.array([0.0, 0.0, -1.0]), 0.2, ext)
        assert a[0] == b[0] and np.array_equal(a[1], b[1])
