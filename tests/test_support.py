"""game/support.py: bonds, damage, islands and anchors (the support graph), alone and in the game."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

import fracture
from game import populate
from game import scenario as scenario_mod
from game.components import Destructible, FragmentOf, Island, RigidBody, Shape, Transform, Velocity
from game.events import BreakRequest
from game.loop import Game
from game.quat import quat_to_matrix
from game.scenario import ScenarioError
from game.scene import make_world, release, spawn_body, spawn_projectile
from game.support import anchored_boxes, bond_damage, damage_reach, group_mass, partition

ROOT = Path(__file__).resolve().parents[1]


# -- pure functions ------------------------------------------------------------------------
def test_damage_falls_off_to_zero_at_the_radius():
    lo = np.array([[0.0, 0, 0], [0.25, 0, 0], [0.5, 0, 0], [2.0, 0, 0]])
    d = bond_damage(lo, lo, np.zeros(3), 10.0, 0.5)
    np.testing.assert_allclose(d, [10.0, 2.5, 0.0, 0.0])
    # the distance is to the bond's box: a bond reaching to the impact point takes the whole impulse
    assert bond_damage([[-1.0, 0, 0]], [[1.0, 0, 0]], np.zeros(3), 10.0, 0.5)[0] == 10.0


def test_the_reach_grows_with_the_cube_root_of_a_hit_harder_than_damage_impulse():
    assert damage_reach(50.0, 0.5, 200.0) == damage_reach(200.0, 0.5, 200.0) == 0.5     # up to it: the radius
    assert damage_reach(1600.0, 0.5, 200.0) == pytest.approx(1.0)                       # 8x as hard: twice as far
    assert damage_reach(1e6, 0.5, None) == 0.5
    lo = np.array([[0.75, 0, 0]])                                  # beyond the radius, inside the grown reach
    assert bond_damage(lo, lo, np.zeros(3), 1600.0, damage_reach(1600.0, 0.5, 200.0))[0] > 0.0
    assert bond_damage(lo, lo, np.zeros(3), 150.0, damage_reach(150.0, 0.5, 200.0))[0] == 0.0


def test_a_bond_takes_its_strength_times_its_area():
    """Health = bond_strength x shared area: the same damage breaks the smaller bond and not the bigger one;
    in the game, the bonds an island keeps from a scripted radius break (no damage outside it) have exactly
    that health."""
    pairs, centers = np.array([[0, 1], [1, 2]]), np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]])
    area = np.array([0.01, 0.02])
    part = partition(3, pairs, 100.0 * area, np.array([1.5, 1.5]), centers)
    assert part.alive.tolist() == [False, True]                    # 1.5 N s: more than 1.0, less than 2.0
    for strength in (40.0, 250.0):
        w = make_world(renderer=None, gravity=False, seed=2, settings={"rest_despawn_s": None})
        try:
            _radius_break(w, 2.0, bond_strength=strength)
            isl = max((isl for _, isl in w.query(Island)), key=lambda i: len(i.volumes))
            assert len(isl.area) and (isl.area > 0).all()
            np.testing.assert_allclose(isl.health, strength * isl.area, rtol=1e-12)
        finally:
            release(w)


def test_partition_groups_what_stays_bonded():
    # a chain 0-1-2-3: the middle bond breaks
    pairs = np.array([[0, 1], [1, 2], [2, 3]])
    centers = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]])
    part = partition(4, pairs, np.array([5.0, 5.0, 5.0]), np.array([1.0, 6.0, 1.0]), centers, impact=[3.0, 0, 0])
    assert [sorted(g.tolist()) for g in part.groups] == [[2, 3], [0, 1]]       # nearest the impact first
    assert part.alive.tolist() == [True, False, True] and part.bonds_broken == 1 and part.islands == 2
    np.testing.assert_allclose(part.health, [4.0, 0.0, 4.0])                   # damage adds up
    # no damage given: every bond breaks
    assert len(partition(4, pairs, np.ones(3), None, centers).groups) == 4
    # anchors: an island with an anchored member is static; a lone anchored fragment is free
    part = partition(4, pairs, np.ones(3), np.array([0.0, 2.0, 2.0]), centers,
                     anchored=np.array([True, False, False, True]))
    assert [(sorted(g.tolist()), s) for g, s in zip(part.groups, part.static)] == [([0, 1], True), ([2], False),
                                                                                    ([3], False)]


def test_anchors_are_boxes_touching_the_ground_or_a_static_box():
    lo = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [5.0, 1.0, 0.0]])
    hi = lo + 0.5
    out = anchored_boxes(lo, hi, np.array([[4.0, 0.0, -1.0]]), np.array([[5.005, 3.0, 1.0]]), 0.0)
    assert out.tolist() == [True, False, True]
    assert anchored_boxes(lo, hi, np.zeros((0, 3)), np.zeros((0, 3)), None).tolist() == [False] * 3


def test_island_mass_and_centre_are_the_sums_of_its_fragments():
    frags = fracture.fracture_mesh(fracture.cube(), 12, method="volume", seed=4)
    idx = np.arange(0, 12, 2)
    vol = np.array([f.volume for f in frags])
    com = np.array([f.center_mass for f in frags])
    _, _, inertia = fracture.mass_properties_batch([f.arrays()[0] for f in frags], [f.arrays()[1] for f in frags],
                                                   refs=com)
    v, c, inertia_sum = group_mass(vol, com, inertia, idx)
    union = trimesh.util.concatenate([frags[i].mesh for i in idx])
    assert v == pytest.approx(union.volume, rel=1e-9)
    np.testing.assert_allclose(c, union.center_mass, atol=1e-9)
    np.testing.assert_allclose(inertia_sum, union.moment_inertia, atol=1e-9)


# -- in the game -----------------------------------------------------------------------------
def _moving(world):
    rows = list(world.query(RigidBody, Velocity))
    return (sum(rb.mass * v.linear for _, rb, v in rows if rb.mass > 0),
            max(float(np.linalg.norm(v.linear)) for _, rb, v in rows))


def _radius_break(w, y: float, **destructible) -> Game:
    """A 40-seed volume cube at height ``y`` broken within 0.45 m of its top corner (an island and some
    free pieces); returns the game, the break done."""
    from test_break_jobs import _run_until_broken

    e = spawn_body(w, fracture.cube(), (0, y, 0),
                   destructible=Destructible(seeds=40, method="volume", **destructible))
    w.events.post(BreakRequest(e, impact=np.array([0.5, y + 0.5, 0.5]), radius=0.45))
    g = Game(w)
    _run_until_broken(g, w, e, frames=30)
    return g


@pytest.mark.parametrize("mode", ["budgeted", "immediate"])
def test_a_radius_break_leaves_an_island_that_stays_at_rest(mode):
    w = make_world(renderer=None, gravity=False, seed=2, settings={"rest_despawn_s": None, "break_mode": mode})
    try:
        g = _radius_break(w, 2.0)
        rec = w.resources.breaks[-1]
        islands = [(eid, isl, rb) for eid, isl, rb in w.query(Island, RigidBody)]
        assert rec.islands == len(islands) >= 1 and rec.bodies_created < rec.fragments
        # the island's body: the sum of its members
        eid, isl, rb = islands[0]
        assert rb.mass == pytest.approx(500.0 * isl.volumes.sum())
        np.testing.assert_allclose((isl.volumes[:, None] * isl.centers).sum(0), 0.0, atol=1e-9)  # its COM is its origin
        g.run_for(1.0)
        _, fastest = _moving(w)
        assert fastest < 0.01                               # released with gravity off: nothing pushes it apart
    finally:
        release(w)


def test_momentum_is_conserved_when_an_island_splits():
    w = make_world(renderer=None, gravity=False, seed=5, settings={"rest_despawn_s": None})
    try:
        e = spawn_body(w, fracture.cylinder(), (0, 2, 0), destructible=Destructible(seeds=40, method="volume"))
        w.events.post(BreakRequest(e, impact=np.array([0.0, 3.0, 0.0]), radius=0.3))
        g = Game(w)
        g.run(10)
        eid = next(eid for eid, _ in w.query(Island))
        isl = w.get(eid, Island)
        rb = w.get(eid, RigidBody)
        v = np.array([0.5, 0.2, -0.3])
        w.resources.physics.set_velocity(rb.body_id, v, np.zeros(3))
        w.get(eid, Velocity).linear = v.copy()
        g.run(2)
        p_before, _ = _moving(w)
        n_members = len(isl.volumes)
        w.events.post(BreakRequest(eid))                      # scripted: every remaining bond breaks
        for _ in range(30):
            g.frame(1 / 60)
            if not w.alive(eid):
                break
        assert not w.alive(eid)
        rec = w.resources.breaks[-1]
        assert rec.island and rec.fragments == n_members == rec.bodies_created
        p_after, _ = _moving(w)
        np.testing.assert_allclose(p_after, p_before, rtol=1e-6, atol=1e-6)
    finally:
        release(w)


def test_an_island_splits_into_ghosts_of_the_siblings_it_overlapped():
    """The surface method's pieces of a non-convex mesh overlap (a shared apex) and start as ghosts of
    one bit; an island of them splits into pieces that keep that bit, so they go on ignoring the siblings
    they overlap: with gravity off nothing moves. (With a bit of their own they collided with those,
    5 cm deep, and flew apart at 1.6 m/s.)"""
    from game.bench.table1 import bunny_mesh

    w = make_world(renderer=None, gravity=False, seed=5, settings={"rest_despawn_s": None, "fracture_budget_ms": None})
    try:
        e = spawn_body(w, bunny_mesh(), (0, 2, 0), destructible=Destructible(seeds=10, method="surface"))
        w.events.post(BreakRequest(e, impact=np.array([0.6, 2.0, 0.0]), radius=0.4))
        g = Game(w)
        g.run(60)
        groups = w.resources.ghosts.groups
        eid = next(eid for eid, _ in w.query(Island))
        bit = next(b for b, grp in groups.items() if eid in grp.members)
        w.events.post(BreakRequest(eid))
        for _ in range(30):
            g.frame(1 / 60)
            if not w.alive(eid):
                break
        rec = w.resources.breaks[-1]
        assert rec.island and rec.bodies_created > 1
        split = {be for be, f in w.query(FragmentOf) if f.break_id == max(x.break_id for _, x in w.query(FragmentOf))}
        assert len(split) == rec.bodies_created and split <= groups[bit].members and len(groups) == 1
        g.run_for(1.0)
        _, fastest = _moving(w)
        assert fastest < 0.01
    finally:
        release(w)


def test_a_graze_takes_a_chunk_and_a_hard_hit_more():
    """The same 100-seed volume cylinder hit at its edge, softly and hard: the soft hit leaves one big island
    and few free fragments; the hard one breaks more bonds, farther out."""
    out = {}
    for speed in (6.0, 60.0):
        w = make_world(renderer=None, gravity=True, seed=3)
        try:
            e = spawn_body(w, fracture.cylinder(), (0, 1, 0), destructible=Destructible(seeds=100, method="volume"))
            w.resources.script.add(0.3, lambda w_: spawn_projectile(w_, (0.35, 1.7, 1.0), (0, 0, -speed), 0.1, 2.0))
            Game(w).run_for(0.8)
            assert not w.alive(e)
            rec = w.resources.breaks[0]
            big = max(len(i.volumes) for _, i in w.query(Island))
            out[speed] = (rec.bonds_broken, rec.bodies_created, big)
        finally:
            release(w)
    (soft_broken, soft_bodies, soft_big), (hard_broken, hard_bodies, hard_big) = out[6.0], out[60.0]
    assert soft_bodies <= 25 and soft_big >= 75           # a chunk: most of it stays one body
    assert hard_broken > soft_broken and hard_bodies > soft_bodies and hard_big < soft_big


def _playground_cylinder(w):
    """The playground's cylinder, with the scenario's own destructible settings."""
    sc = scenario_mod.load(ROOT / "scenarios" / "playground.toml")
    spec = next(o for o in sc.objects if o.name == "cylinder")
    return spawn_body(w, fracture.cylinder(), spec.position, density=spec.density,
                      destructible=populate.destructible_from(spec))


def test_the_playground_cylinder_grazed_stands_as_one_body_and_hit_hard_shatters():
    """Issue 14: grazed, it loses a chunk and stands, one upright body; hit hard (4 kg at 40 m/s through its
    middle), its damage reaches beyond damage_radius and it shatters: every fragment free, as without bonds."""
    out = {}
    for name, start, speed, mass in (("graze", (0.35, 1.7, 1.5), 20.0, 2.0), ("hard", (0.0, 1.0, 1.5), 40.0, 4.0)):
        w = make_world(renderer=None, gravity=True, seed=7)
        try:
            e = _playground_cylinder(w)
            w.resources.script.add(0.3, lambda w_: spawn_projectile(w_, start, (0, 0, -speed), 0.12, mass))
            Game(w).run_for(3.0)
            assert not w.alive(e)
            first = w.resources.breaks[0]
            islands = [(len(isl.volumes), float(quat_to_matrix(w.get(eid, Transform).orientation)[1, 1]))
                       for eid, isl in w.query(Island)]
            out[name] = (first, sorted(islands, reverse=True))
        finally:
            release(w)
    graze, islands = out["graze"]
    assert graze.bodies_created <= 0.25 * graze.fragments
    assert islands and islands[0][0] >= 0.75 * graze.fragments and islands[0][1] > 0.99    # one body, upright
    hard, islands = out["hard"]
    assert hard.bodies_created > 0.75 * hard.fragments and not islands                      # every fragment free


def test_a_wider_damage_radius_breaks_more_bonds():
    out = []
    for radius in (0.3, 0.6):
        w = make_world(renderer=None, gravity=False, seed=3)
        try:
            e = spawn_body(w, fracture.cube(), (0, 2, 0),
                           destructible=Destructible(seeds=60, method="volume", damage_radius=radius))
            w.resources.script.add(0.1, lambda w_: spawn_projectile(w_, (0.1, 2.2, 2.0), (0, 0, -20.0), 0.1, 2.0))
            Game(w).run_for(0.6)
            assert not w.alive(e)
            out.append(w.resources.breaks[0])
        finally:
            release(w)
    assert out[0].fragments == out[1].fragments
    assert out[1].bonds_broken > out[0].bonds_broken and out[1].bodies_created > out[0].bodies_created


def test_a_scripted_break_with_a_radius_breaks_only_the_bonds_within_it():
    from game.support import bond_distance

    w = make_world(renderer=None, gravity=False, seed=2, settings={"rest_despawn_s": None})
    try:
        _radius_break(w, 2.0)                               # within 0.45 m of the cube's corner (0.5, 2.5, 0.5)
        islands = list(w.query(Island, Transform))
        assert islands
        for _eid, isl, tr in islands:                       # every bond an island kept is beyond the radius
            corner = quat_to_matrix(tr.orientation).T @ (np.array([0.5, 2.5, 0.5]) - tr.position)  # body frame
            assert (bond_distance(isl.lo, isl.hi, corner) > 0.45 - 1e-9).all()
        rec = w.resources.breaks[-1]
        assert 0 < rec.bonds_broken and rec.bodies_created < rec.fragments
    finally:
        release(w)


def test_a_dynamic_destructible_has_no_anchors():
    """Resting on the ground, a dynamic object's islands are dynamic: only a static object is anchored."""
    w = make_world(renderer=None, gravity=True, seed=2, settings={"rest_despawn_s": None})
    try:
        e = spawn_body(w, fracture.cube(), (0, 0.5, 0), destructible=Destructible(seeds=40, method="volume"))
        g = Game(w)
        g.run(30)
        w.events.post(BreakRequest(e, impact=np.array([0.5, 1.0, 0.5]), radius=0.45))
        for _ in range(30):
            g.frame(1 / 60)
            if not w.alive(e):
                break
        islands = [(isl, rb) for _, isl, rb in w.query(Island, RigidBody)]
        assert islands and all(not isl.static and rb.mass > 0 for isl, rb in islands)
        assert not any(isl.anchored.any() for isl, _ in islands)
    finally:
        release(w)


def test_a_hit_on_an_island_splits_it_with_no_new_fracture():
    """A projectile on an island damages its bonds and splits it: an island break, its members' own pieces."""
    w = make_world(renderer=None, gravity=False, seed=2, settings={"rest_despawn_s": None})
    try:
        g = _radius_break(w, 2.0)
        eid, isl = max(w.query(Island), key=lambda r: len(r[1].volumes))
        n = len(isl.volumes)
        members = {int(k) for k in isl.source}
        c = np.asarray(w.get(eid, Transform).position, np.float64)
        before = len(w.resources.breaks)
        w.resources.script.add(w.resources.clock.time + 0.2,            # after the island's break grace
                               lambda w_: spawn_projectile(w_, c + (0.0, 0.0, 1.5), (0, 0, -30.0), 0.1, 4.0))
        for _ in range(60):
            g.frame(1 / 60)
            if not w.alive(eid):
                break
        assert not w.alive(eid)
        rec = w.resources.breaks[before]
        assert rec.island and rec.fragments == n and rec.bonds_broken > 0 and rec.bodies_created > 1
        kept = {int(f.index) for _, f in w.query(FragmentOf)}
        assert members <= kept | {int(k) for _, i in w.query(Island) for k in i.source}   # the same fragments
    finally:
        release(w)


def _assert_collider_is_the_union_of_pieces(w, body_id: int, isl, tr, tol: float = 0.006) -> None:
    """Rays from 26 directions onto the island's body hit it on the union of its members' convex pieces
    (within ``tol``: Bullet's margin), and every piece's vertices lie on its collider: nothing added, nothing
    left out."""
    from scipy.spatial import ConvexHull

    R, t = quat_to_matrix(tr.orientation), np.asarray(tr.position, np.float64)
    pieces = [(np.asarray(q, np.float64) + c) @ R.T + t                # every member's pieces, in the world
              for p, c in zip(isl.pieces, isl.centers) for q in (p if isinstance(p, list) else [p])]
    eqs = [ConvexHull(q).equations for q in pieces]
    client = w.resources.physics.client
    dirs = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1) if (i, j, k) != (0, 0, 0)],
                    np.float64)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    centre = np.concatenate(pieces).mean(0)
    hits = 0
    for d in dirs:
        for h in client.rayTestBatch([(centre + 3.0 * d).tolist()], [centre.tolist()]):
            if h[0] == body_id:
                hp = np.asarray(h[3])
                outside = min(float((e[:, :3] @ hp + e[:, 3]).max()) for e in eqs)
                assert outside < tol                       # the hit point is on (or in) some member's piece
                hits += 1
    assert hits >= 20
    probe = client.createMultiBody(0.0, client.createCollisionShape(client.GEOM_SPHERE, radius=1e-4))
    try:
        for q in pieces:
            for v in q[:: max(1, len(q) // 6)]:
                client.resetBasePositionAndOrientation(probe, v.tolist(), (0, 0, 0, 1))
                pts = client.getClosestPoints(body_id, probe, 0.05)
                assert pts and min(c[8] for c in pts) < tol    # the piece is in the collider
    finally:
        client.removeBody(probe)


def test_an_island_keeps_the_parents_velocity_at_its_centre_and_its_members_pieces():
    """A spinning, moving cube split by a radius break: each island moves as the parent did at its centre."""
    w = make_world(renderer=None, gravity=False, seed=2, settings={"rest_despawn_s": None})
    try:
        e = spawn_body(w, fracture.cube(), (0, 2, 0), destructible=Destructible(seeds=40, method="volume"))
        rb = w.get(e, RigidBody)
        v, om = np.array([0.3, 0.0, -0.2]), np.array([0.0, 1.5, 0.4])
        w.resources.physics.set_velocity(rb.body_id, v, om)
        g = Game(w)
        g.run(2)
        w.events.post(BreakRequest(e, impact=np.array([0.5, 2.5, 0.5]), radius=0.45))
        last = None
        for _ in range(30):
            if w.alive(e):
                last = (np.asarray(w.get(e, Transform).position, np.float64).copy(),
                        np.asarray(w.get(e, Velocity).linear).copy(), np.asarray(w.get(e, Velocity).angular).copy())
            g.frame(1 / 60)
            if not w.alive(e):
                break
        assert not w.alive(e) and last is not None
        com, v0, w0 = last
        for eid, isl, irb, vel, tr in w.query(Island, RigidBody, Velocity, Transform):
            expect = v0 + np.cross(w0, np.asarray(tr.position) - com)
            np.testing.assert_allclose(vel.linear, expect, atol=0.02 * np.linalg.norm(v0 + np.cross(w0, [1, 1, 1])))
            np.testing.assert_allclose(vel.angular, w0, atol=0.02 * np.linalg.norm(w0))
            _assert_collider_is_the_union_of_pieces(w, irb.body_id, isl, tr)
    finally:
        release(w)


def _fragment_centres(world):
    """Original fragment index -> world centre, for free fragments and island members alike."""
    out = {}
    for eid, frag, tr in world.query(FragmentOf, Transform):
        isl = world.get(eid, Island)
        if isl is None:
            out[frag.index] = np.asarray(tr.position, np.float64).copy()
        else:
            R = quat_to_matrix(tr.orientation)
            for k, src in enumerate(isl.source):
                out[int(src)] = tr.position + R @ isl.centers[k]
    return out


def test_the_wall_loses_a_hole_and_the_rest_stands_then_a_part_falls():
    sc = scenario_mod.load(ROOT / "scenarios" / "wall.toml")
    d = next(o.destructible for o in sc.objects if o.destructible is not None)
    w = make_world(None, seed=sc.seed, gravity=sc.gravity)
    try:
        populate.populate(w, sc)
        g = Game(w)
        start = None
        while w.resources.clock.time < sc.projectiles[1].time - 0.05:
            g.frame(1 / 60)
            if start is None and w.resources.breaks:
                start = _fragment_centres(w)                  # the frame of the first break: nothing moved yet
        assert start is not None
        first = w.resources.breaks[0]
        assert first.bodies_created <= 0.25 * first.fragments
        now = _fragment_centres(w)
        impact = np.array([sc.projectiles[0].position[0], sc.projectiles[0].position[1], 0.125])
        dist = {k: float(np.linalg.norm(p - impact)) for k, p in start.items()}
        far = [k for k in start if dist[k] > d.damage_radius]
        near = [k for k in start if dist[k] < 0.25 * d.damage_radius]
        assert far and near
        moved = {k: float(np.linalg.norm(now[k] - start[k])) for k in start}
        assert max(moved[k] for k in far) < 0.01             # beyond the damage radius nothing moved
        assert min(moved[k] for k in near) > 0.05            # every fragment near the impact did
        static = [isl for _, isl in w.query(Island) if isl.static]
        assert len(static) == 1                              # the rest stands, in one piece
        n_static = len(static[0].volumes)
        # the second shot, below the hole: a part of the wall is cut off from the pillar and falls
        cut_loose = set()
        while w.resources.clock.time < sc.duration - 1e-9:
            g.frame(1 / 60)
            for _, isl in w.query(Island):
                if not isl.static and len(isl.volumes) >= 5:
                    cut_loose |= {int(k) for k in isl.source}
        still = [isl for _, isl in w.query(Island) if isl.static]
        assert len(still) == 1 and len(still[0].volumes) < n_static
        end = _fragment_centres(w)
        assert cut_loose and all(start[k][1] > 1.0 for k in cut_loose)     # a part of the wall (it spans y 1..2.6)
        assert all(end[k][1] < 1.0 for k in cut_loose)                      # ... that fell to the ground
        # at the end too, what is beyond damage_radius of both impacts and not the part cut loose stands
        second = np.array([sc.projectiles[1].position[0], sc.projectiles[1].position[1], 0.125])
        far_both = [k for k in far if np.linalg.norm(start[k] - second) > d.damage_radius and k not in cut_loose]
        assert len(far_both) > 20 and max(float(np.linalg.norm(end[k] - start[k])) for k in far_both) < 0.01
        # nothing below the ground, as Table 1 counts it (no centre more than 1 cm under it): a thin piece
        # pinned under a 17x heavier one sinks ~1.5 cm into the ground (Bullet's soft contact), its
        # centre ~0.1 mm under it
        assert min(p[1] for p in end.values()) > -0.01
        for eid, _f, shape, tr in w.query(FragmentOf, Shape, Transform):         # no vertex below it either
            assert (shape.vertices @ quat_to_matrix(tr.orientation).T + tr.position)[:, 1].min() > -0.02
    finally:
        release(w)


def test_the_same_seed_gives_the_same_islands_in_a_fresh_process(tmp_path):
    runs = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        env = dict(os.environ, PYTHONHASHSEED=str(k))
        subprocess.run([sys.executable, "-m", "game", "run", "wall", "--no-render", "--duration", "2.5",
                        "--out", str(out)], check=True, capture_output=True, env=env, cwd=ROOT)
        m = json.loads((out / "metrics.json").read_text())
        runs.append(([(e["object"], e["fragments"], e["bodies_created"], e["islands"], e["bonds_broken"])
                      for e in m["events"]],
                     sorted((b["name"], tuple(np.round(b["position"], 6))) for b in m["bodies_final"])))
    assert runs[0][0] and any(e[3] for e in runs[0][0])
    assert runs[0] == runs[1]


@pytest.mark.parametrize("key,value,message", [
    ("damage_radius", "-1.0", "damage_radius"),
    ("damage_radius", "0.0", "damage_radius"),
    ("bond_strength", "-5.0", "bond_strength"),
    ("support", '"glue"', "support"),
    ("damage_impulse", "0.0", "damage_impulse"),
    ("damage_impulse", "-3.0", "damage_impulse"),
    ("damage_impulse", '"hard"', "damage_impulse"),
])
def test_bad_support_settings_are_scenario_errors_naming_the_key(key, value, message):
    text = f"""
[[objects]]
name = "w"
shape = "cube"
[objects.destructible]
{key} = {value}
"""
    with pytest.raises(ScenarioError, match=message) as exc:
        scenario_mod.parse(text)
    assert "\n" not in str(exc.value)                     # one line


def test_support_settings_reach_the_destructible():
    sc = scenario_mod.parse("""
[[objects]]
name = "w"
shape = "cube"
[objects.destructible]
support = "none"
damage_radius = 0.8
bond_strength = 40.0
damage_impulse = 75.0
[[breaks]]
time = 1.0
object = "w"
radius = 0.3
point = [0.0, 0.5, 0.5]
""")
    d = populate.destructible_from(sc.objects[0])
    assert (d.support, d.damage_radius, d.bond_strength, d.damage_impulse) == ("none", 0.8, 40.0, 75.0)
    plain = populate.destructible_from(scenario_mod.parse('[[objects]]\nname = "w"\n[objects.destructible]\n').objects[0])
    assert (plain.support, plain.damage_radius, plain.bond_strength, plain.damage_impulse) == (
        "graph", 0.5, 100.0, 200.0)                        # the defaults: the support graph
    assert (sc.breaks[0].radius, sc.breaks[0].point) == (0.3, (0.0, 0.5, 0.5))
    with pytest.raises(ScenarioError, match="point"):
        scenario_mod.parse('[[objects]]\nname = "w"\n[[breaks]]\nobject = "w"\npoint = [0.0, 0.0, 0.0]\n')


def test_support_none_is_the_thesis_every_fragment_free():
    w = make_world(renderer=None, gravity=True, seed=3)
    try:
        e = spawn_body(w, fracture.cylinder(), (0, 1, 0),
                       destructible=Destructible(seeds=50, method="volume", support="none"))
        w.resources.script.add(0.3, lambda w_: spawn_projectile(w_, (0.0, 1.2, 1.5), (0, 0, -20.0), 0.1, 2.0))
        Game(w).run_for(0.8)
        assert not w.alive(e)
        rec = w.resources.breaks[0]
        assert rec.bodies_created == rec.fragments and rec.islands == 0 and not list(w.query(Island))
    finally:
        release(w)


def test_graph_hit_sends_the_pieces_at_the_contact_flying_and_keeps_the_rest():
    """Issue 19 on the support graph: the projectile's impulse goes to the free fragments at the contact."""
    w = make_world(renderer=None, gravity=False, seed=50, settings={"rest_despawn_s": None})
    try:
        e = spawn_body(w, fracture.cylinder(), (0, 1, 0), destructible=Destructible(seeds=100, method="volume"))
        w.resources.script.add(0.3, lambda w_: spawn_projectile(w_, (0, 1.2, 1.5), (0, 0, -20.0), 0.1, 2.0))
        g = Game(w)
        for _ in range(90):
            g.frame(1 / 60)
            if not w.alive(e):
                break        # the frame of the swap: the free pieces start with their share of the hit
        rows = [(rb.mass, tr.position, v.linear, w.get(eid, Island) is not None)
                for eid, _f, rb, tr, v in w.query(FragmentOf, RigidBody, Transform, Velocity)]
        m = np.array([r[0] for r in rows])
        d = np.linalg.norm(np.array([r[1] for r in rows]) - np.array([0.0, 1.2, 0.5]), axis=1)
        vz = -np.array([r[2][2] for r in rows])
        island = np.array([r[3] for r in rows])
        assert np.abs(vz).max() >= 1.0                            # the pieces at the contact fly
        # the island's members at the contact take their share too (the 742 kg island of this hit: ~40 %)
        assert (m * vz)[d < 0.3].sum() >= 0.4 * (m * vz).sum()
        assert np.abs(vz[island]).max() < 0.2                     # the island stays with the object's motion
    finally:
        release(w)


@pytest.mark.parametrize("boost", [1.0, 2.0])
def test_an_anticipated_hit_keeps_the_bodies_parked_for_it_unless_it_is_not_the_predicted_one(boost):
    """The projectile's predicted impulse decides the bodies parked before the hit; the hit keeps them
    when it is the predicted one, and decides them again when it is not (here: twice as fast as it was)."""
    w = make_world(renderer=None, gravity=True, seed=1)
    try:
        e = spawn_body(w, fracture.cylinder(), (0, 1, 0), destructible=Destructible(seeds=100, method="volume"))
        shot = {}
        # 4 m at 20 m/s: time to park the big island a step per frame before the hit
        w.resources.script.add(0.5, lambda w_: shot.setdefault("p", spawn_projectile(w_, (0.2, 1.2, 4.0),
                                                                                   (0, 0, -20.0), 0.1, 2.0)))
        g = Game(w)
        while "p" not in shot or w.resources.clock.time < 0.55:
            g.frame(1 / 60)
        job = w.resources.breaking.jobs[0]
        assert not job.triggered and job.predicted_impulse == pytest.approx(40.0, rel=0.05)
        if boost != 1.0:                                  # after the anticipation looked at it
            p = shot["p"]
            v = w.get(p, Velocity).linear * boost
            w.get(p, Velocity).linear = v
            w.resources.physics.set_velocity(w.get(p, RigidBody).body_id, v, np.zeros(3))
        for _ in range(60):
            g.frame(1 / 60)
            if not w.alive(e):
                break
        rec = w.resources.breaks[-1]
        parked_until, swapped = rec.stage_frames["park"][1], rec.stage_frames["swap"][0]
        triggered = rec.stage_frames["partition"][1]
        if boost == 1.0:
            assert parked_until < triggered                   # every body was parked before the hit
        else:
            assert parked_until >= triggered                  # some were parked again after it
        assert swapped >= parked_until
    finally:
        release(w)


def _shoot_the_100_seed_cylinder(monkeypatch, z: float):
    """A shot from ``z`` m at 20 m/s into the 100-seed volume cylinder (support graph): the frame of each
    big-island parking step (game/break_jobs.py), the break record and the world (to release)."""
    import game.break_jobs as bj

    steps = []
    real = bj._park_step
    monkeypatch.setattr(bj, "_park_step", lambda world, job, k, f: (steps.append(f), real(world, job, k, f))[1])
    w = make_world(renderer=None, gravity=True, seed=1)
    e = spawn_body(w, fracture.cylinder(), (0, 1, 0), destructible=Destructible(seeds=100, method="volume"))
    w.resources.script.add(0.3, lambda w_: spawn_projectile(w_, (0.1, 1.2, z), (0, 0, -20.0), 0.1, 2.0))
    g = Game(w)
    for _ in range(120):
        g.frame(1 / 60)
        if not w.alive(e):
            break
    return steps, w.resources.breaks[-1], w


def test_a_big_island_is_parked_a_step_per_frame_when_the_shot_gives_time(monkeypatch):
    """The 100-seed cylinder's big island (~20 ms of main-thread work) is parked a step per frame (merged,
    its shape, its body) when the shot is seen far enough ahead, not in one frame; the fragments still
    move within LATENCY_FRAMES of the hit, and no collider file or shape is left over."""
    import game.break_jobs as bj

    steps, rec, w = _shoot_the_100_seed_cylinder(monkeypatch, 6.0)
    try:
        assert rec.anticipated and list(w.query(Island)) and len(steps) >= 3
        assert len(set(steps)) == len(steps)                       # one step per frame
        assert rec.time - rec.impact_time <= bj.LATENCY_FRAMES / 60 + 1e-9
        ph = w.resources.physics
        assert ph._tmpdir is None or os.listdir(ph._tmpdir) == []
    finally:
        release(w)


def test_a_big_island_for_a_shot_seen_late_is_parked_in_time(monkeypatch):
    """Seen too late for a step per frame, the island's steps run back to back: latency, not a frame,
    is what the budget gives up (the fragments move within LATENCY_FRAMES of the hit)."""
    import game.break_jobs as bj

    steps, rec, w = _shoot_the_100_seed_cylinder(monkeypatch, 2.0)
    try:
        assert steps and len(set(steps)) < len(steps)              # some frame took several steps
        assert rec.time - rec.impact_time <= bj.LATENCY_FRAMES / 60 + 1e-9
    finally:
        release(w)


def test_after_one_hit_the_islands_never_split_again_while_the_pile_settles():
    """A settling pile beside an island is frozen piece by piece (game/systems/sleep.py): no neighbour of the
    island turns into a static support that takes its weight (that split the island again and again)."""
    w = make_world(renderer=None, gravity=True, seed=100, settings={"rest_despawn_s": None})
    try:
        e = spawn_body(w, fracture.cylinder(), (0, 1.0, 0), destructible=Destructible(seeds=60, method="volume"))
        w.resources.script.add(0.3, lambda w_: spawn_projectile(w_, (0, 1.2, 2.0), (0, 0, -20.0), 0.1, 2.0))
        g = Game(w)
        g.run_for(1.0)
        assert not w.alive(e) and len(w.resources.breaks) == 1
        g.run_for(3.0)
        assert len(w.resources.breaks) == 1                      # no later split
        assert w.resources.physics.frozen_count > 0              # and the loose pieces froze meanwhile
    finally:
        release(w)


def test_an_island_draws_only_the_faces_no_member_covers_and_looks_the_same(gl_ctx):
    """The faces one member covers on another are inside the island: not uploaded (fewer triangles), and
    the picture is the one the whole members' meshes give; a freed fragment draws all of its faces."""
    from game.components import RenderMesh
    from game.render.camera import Camera
    from game.render.renderer import Renderer

    r = Renderer(gl_ctx, (320, 240), shadow_size=512)
    w = make_world(renderer=r, gravity=False, seed=2, settings={"rest_despawn_s": None})
    try:
        _radius_break(w, 1.0)
        (eid, isl, shape, rm), = [row for row in w.query(Island, Shape, RenderMesh)]
        covered = np.concatenate([p >= 0 for p in isl.partner])
        assert covered.any() and rm.triangles == int((~covered).sum()) < len(shape.faces)
        for k, part in enumerate(isl.partner):               # covered by a member of this island
            assert ((part >= -1) & (part < len(isl.partner)) & (part != k)).all()
        for fe, _f, fshape, frm in w.query(FragmentOf, Shape, RenderMesh):
            if fe != eid:
                assert frm.triangles == len(fshape.faces)    # a free fragment: every face drawn
        cam = Camera(eye=(2.5, 2.2, 3.0), target=(0.0, 1.0, 0.0), aspect=320 / 240)
        tr = w.get(eid, Transform)
        r.set_transforms([rm.handle], [tr.position], [tr.orientation])     # no camera: no render system ran
        r.render(cam)
        culled = r.read_pixels().astype(int)
        whole = r.add_mesh(shape.vertices, shape.faces, shape.interior, None, shape.color)
        r.set_transforms([whole], [tr.position], [tr.orientation])
        r.set_visible([rm.handle], False)
        r.render(cam)
        full = r.read_pixels().astype(int)
        assert (np.abs(culled - full).max(axis=2) > 8).mean() < 1e-3
        assert (culled != r.read_pixels()[0, 0]).any()       # the island is in the picture at all
    finally:
        release(w)
        r.release()


def test_an_island_break_draws_in_as_many_batches_as_the_intact_object(gl_ctx):
    """Rendering does not change with the graph: a drifting cube, then its island and free pieces, in the
    same draw calls; the island is one mesh that moves with its body."""
    from game.components import RenderMesh
    from game.render.camera import Camera
    from game.render.renderer import Renderer

    r = Renderer(gl_ctx, (320, 240), shadow_size=512)
    w = make_world(renderer=r, gravity=False, seed=2, settings={"rest_despawn_s": None})
    try:
        w.resources.camera = Camera(eye=(2.5, 2.2, 3.0), target=(0.0, 1.0, 0.0), aspect=320 / 240)
        e = spawn_body(w, fracture.cube(), (0, 1.0, 0), destructible=Destructible(seeds=40, method="volume"))
        w.resources.physics.set_velocity(w.get(e, RigidBody).body_id, np.array([0.05, 0.0, 0.0]), np.zeros(3))
        g = Game(w)
        before = [g.frame(1 / 60).batches for _ in range(10)]
        w.events.post(BreakRequest(e, impact=np.array([0.5, 1.5, 0.5]), radius=0.45))
        after = []
        for _ in range(40):
            after.append(g.frame(1 / 60).batches)
        assert not w.alive(e) and list(w.query(Island)) and len(list(w.query(FragmentOf))) > 2
        assert max(after) <= max(before)          # no more draw calls for 40 pieces than for one (the layers vary)
        for eid, _isl, rm, tr in w.query(Island, RenderMesh, Transform):
            pos, quat = r.poses([rm.handle])
            np.testing.assert_allclose(pos[0], tr.position, atol=1e-3)   # the island's mesh is where its body is
    finally:
        release(w)
        r.release()
