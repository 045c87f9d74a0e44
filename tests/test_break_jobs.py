"""game.break_jobs: budgeted breaking - parked fragments, one swap, anticipation, the worker, sleep."""
import json
import logging
import os
import subprocess
import sys
from concurrent.futures import Future
from pathlib import Path

import numpy as np
import pytest

import fracture
from conftest import FakeRenderer
from game.components import Destructible, FragmentOf, Projectile, RigidBody, Transform, Velocity
from game.events import BreakRequest
from game.loop import Game
from game.scene import make_world, release, spawn_body, spawn_projectile

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def world():
    w = make_world(renderer=FakeRenderer(), gravity=False, settings={"rest_despawn_s": None})
    yield w
    release(w)


def _fragments(w):
    return [e for e, _ in w.query(FragmentOf)]


def _run_until_broken(g, w, e, frames=60):
    for _ in range(frames):
        g.frame(1 / 60)
        if not w.alive(e):
            return
    raise AssertionError("the object never broke")


def test_budgeted_break_conserves_mass_momentum_and_volume(world):
    mesh = fracture.cylinder()
    e = spawn_body(world, mesh, (0, 2, 0), velocity=(1.0, 0.0, -0.5), destructible=Destructible(seeds=60))
    m0 = world.get(e, RigidBody).mass
    world.events.post(BreakRequest(e))
    g = Game(world)
    _run_until_broken(g, world, e)
    frags = _fragments(world)
    masses = np.array([world.get(f, RigidBody).mass for f in frags])
    assert masses.sum() == pytest.approx(m0, rel=1e-6)
    mom = sum(world.get(f, RigidBody).mass * world.get(f, Velocity).linear for f in frags)
    assert np.allclose(mom, m0 * np.array([1.0, 0.0, -0.5]), rtol=1e-6)
    rec = world.resources.breaks[-1]
    assert rec.fragments == len(frags) and rec.frames > 1            # the work was spread over frames
    assert set(rec.stage_frames) >= {"fracture", "park", "swap"}


def test_parked_fragments_touch_nothing_until_the_swap(world):
    """While the intact object exists its fragments are parked: asleep, colliding with nothing, hidden."""
    w = world
    r = w.resources.renderer
    e = spawn_body(w, fracture.cube(), (0, 0.5, 0), destructible=Destructible(seeds=80, method="volume"))
    ph = w.resources.physics
    w.events.post(BreakRequest(e))
    g = Game(w)
    parked_seen = 0
    for _ in range(60):
        g.frame(1 / 60)
        jobs = w.resources.breaking.jobs
        if not jobs:
            break
        job = jobs[0]
        if job.parked is not None and job.parked.ids:
            parked_seen = max(parked_seen, len(job.parked.ids))
            assert w.alive(e)                                   # the object stays until the swap
            pc = ph.client
            for b in job.parked.ids:
                assert not pc.getContactPoints(bodyA=b)          # no contact with the object or anything
                assert pc.getBaseVelocity(b) == ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
            assert set(job.parked.handles) <= r.hidden
    assert parked_seen > 0 and not w.alive(e)
    frags = _fragments(w)
    assert len(frags) == w.resources.breaks[-1].fragments and not r.hidden   # every fragment a shown body


def test_every_fragment_becomes_a_body_for_several_breaks_sharing_the_budget(world):
    w = world
    es = [spawn_body(w, fracture.cube(0.8), (3.0 * k, 0.5, 0), destructible=Destructible(seeds=40)) for k in range(3)]
    for e in es:
        w.events.post(BreakRequest(e))
    g = Game(w)
    for _ in range(120):
        g.frame(1 / 60)
        if not w.resources.breaking.jobs:
            break
    assert not any(w.alive(e) for e in es)
    recs = w.resources.breaks
    assert len(recs) == 3 and sum(r.fragments for r in recs) == len(_fragments(w))
    assert w.resources.physics.dynamic_count() == len(_fragments(w))          # no parked body left over


def test_anticipated_projectile_breaks_within_two_frames_of_the_impact():
    w = make_world(renderer=None, gravity=True)
    try:
        e = spawn_body(w, fracture.cylinder(), (0, 1, 0), destructible=Destructible(seeds=50, method="volume"))
        w.resources.script.add(0.5, lambda w_: spawn_projectile(w_, (0, 1.2, 2.6), (0, 0, -20.0), 0.1, 2.0))
        g = Game(w)
        started = None
        for _ in range(120):
            g.frame(1 / 60)
            jobs = w.resources.breaking.jobs
            if jobs and started is None:
                started = (jobs[0].triggered, w.resources.clock.time)
            if not w.alive(e):
                break
        assert started is not None and started[0] is False      # it began before any contact
        rec = w.resources.breaks[-1]
        assert rec.anticipated and rec.impact_time is not None
        assert rec.time - rec.impact_time <= 2 / 60 + 1e-9       # the fragments are bodies within two frames
    finally:
        release(w)


def test_an_anticipated_break_that_never_comes_is_dropped():
    w = make_world(renderer=FakeRenderer(), gravity=False)
    try:
        e = spawn_body(w, fracture.cube(), (0, 1, 0), destructible=Destructible(seeds=30, threshold=1e6))
        spawn_projectile(w, (0, 1, 3.0), (0, 0, -20.0), 0.1, 1e5)   # heavy enough to look like a break
        g = Game(w)
        g.frame(1 / 60)
        assert w.resources.breaking.jobs                          # anticipated
        for _ in range(90):
            g.frame(1 / 60)
        assert w.alive(e) and not w.resources.breaking.jobs       # threshold too high: nothing broke
        assert w.resources.physics.dynamic_count() == 2           # the cube and the projectile, nothing parked
        assert len(w.resources.renderer.live) == 2 and not w.resources.renderer.hidden   # parked meshes gone
    finally:
        release(w)


def test_a_failed_worker_fracture_leaves_the_object_intact(world, caplog):
    class BrokenWorker:
        def submit(self, *a, **k):
            f = Future()
            f.set_exception(RuntimeError("injected"))
            return f

    world.resources.worker = BrokenWorker()
    e = spawn_body(world, fracture.cube(), (0, 1, 0), destructible=Destructible(seeds=20))
    world.events.post(BreakRequest(e))
    g = Game(world)
    with caplog.at_level(logging.WARNING):
        g.run(10)
    assert world.alive(e) and world.has(e, RigidBody) and not world.resources.breaking.jobs
    warns = [r for r in caplog.records if r.levelno >= logging.WARNING]
    assert len(warns) == 1 and "injected" in warns[0].getMessage() and "stays intact" in warns[0].getMessage()
    world.resources.worker = None


def _cube_break_in_worker(worker, mesh, settings):
    """A world whose fracture worker is ``worker``, a destructible ``mesh`` in it and a break requested:
    (world, entity, game)."""
    w = make_world(renderer=FakeRenderer(), gravity=False, settings={"rest_despawn_s": None, **settings})
    w.resources.worker = worker
    e = spawn_body(w, mesh, (0, 1, 0), destructible=Destructible(seeds=8, method="volume"))
    w.events.post(BreakRequest(e))
    return w, e, Game(w)


@pytest.mark.parametrize("late", ["wait", "defer"])
def test_a_late_worker_plan_is_waited_for_or_deferred_without_waiting(late, caplog):
    """"wait": the due frame blocks until the plan is in (repeatable runs); "defer": no frame waits, the
    break happens in the first frame after the plan is done; a plan never done gives up after the timeout."""
    import threading
    import time as _time

    from game.break_plan import ColliderOptions, plan_break
    from game.settings import DestructionSettings

    mesh = fracture.cube()
    plan = plan_break(mesh, 8, "volume", 0, None, None, ColliderOptions.from_settings(DestructionSettings()))
    futures = []

    class SlowWorker:                       # done only when the test says so (or, for "wait", after 0.3 s)
        def submit(self, *a, **k):
            f = Future()
            futures.append(f)
            if late == "wait":
                threading.Timer(0.3, f.set_result, (plan,)).start()
            return f

        def prepare(self, *a, **k):
            pass

    w, e, g = _cube_break_in_worker(SlowWorker(), mesh, {"worker_late": late, "worker_timeout_s": 0.5})
    try:
        slowest = 0.0
        for _ in range(30):
            t0 = _time.perf_counter()
            g.frame(1 / 60)
            slowest = max(slowest, _time.perf_counter() - t0)
        if late == "wait":
            assert not w.alive(e) and slowest >= 0.2             # one frame waited for the plan
        else:
            assert w.alive(e) and slowest < 0.2                  # nothing waited, nothing broke yet
            futures[0].set_result(plan)
            g.run(5)
            assert not w.alive(e) and len(_fragments(w)) == len(plan)
            e2 = spawn_body(w, mesh, (3, 1, 0), destructible=Destructible(seeds=8, method="volume"))
            w.events.post(BreakRequest(e2))
            with caplog.at_level(logging.WARNING):
                t_end = _time.perf_counter() + 0.8
                while _time.perf_counter() < t_end:
                    g.frame(1 / 60)
                    _time.sleep(0.02)
            assert w.alive(e2) and not w.resources.breaking.jobs  # given up: it stays intact
            assert any("stays intact" in r.getMessage() for r in caplog.records)
    finally:
        w.resources.worker = None
        release(w)


def test_a_deferred_worker_plan_done_early_is_taken_before_its_due_frame():
    """"defer" fixes no frame: a plan the worker has done is taken at once, not at the cost model's due
    frame; "wait" takes it at that frame, the same every run."""
    from game.break_plan import ColliderOptions, plan_break
    from game.settings import DestructionSettings

    mesh = fracture.cube()
    plan = plan_break(mesh, 8, "volume", 0, None, None, ColliderOptions.from_settings(DestructionSettings()))

    class DoneWorker:                       # every plan done as it is submitted
        def submit(self, *a, **k):
            f = Future()
            f.set_result(plan)
            return f

        def prepare(self, *a, **k):
            pass

    frames = {}
    for late in ("defer", "wait"):
        w, e, g = _cube_break_in_worker(DoneWorker(), mesh, {"worker_late": late, "worker_frames": 6})
        try:
            for k in range(30):
                g.frame(1 / 60)
                if not w.alive(e):
                    frames[late] = k
                    break
        finally:
            w.resources.worker = None
            release(w)
    assert frames["defer"] + 4 <= frames["wait"]               # not held back to the due frame, 6 frames on


def test_the_worker_gives_the_plan_the_main_thread_gives():
    from game.break_plan import ColliderOptions, plan_break
    from game.fracture_worker import FractureWorker
    from game.settings import DestructionSettings

    mesh = fracture.cylinder()
    opts = ColliderOptions.from_settings(DestructionSettings())
    here = plan_break(mesh, 30, "volume", 7, np.array([0.0, 0.2, 0.5]), None, opts)
    mask = mesh.face_normals[:, 1] > 0.5                      # the top cap as interior (a re-broken piece's cut)
    here_mask = plan_break(mesh, 12, "surface", 3, None, None, opts, interior=mask)
    with FractureWorker() as wk:
        there = wk.submit(mesh.vertices, mesh.faces, 30, "volume", 7, np.array([0.0, 0.2, 0.5]), None, opts).result()
        there_mask = wk.submit(mesh.vertices, mesh.faces, 12, "surface", 3, None, None, opts, interior=mask).result()
    assert len(here) == len(there)
    assert all(np.array_equal(a, b) for a, b in zip(here.vertices, there.vertices))
    assert np.array_equal(here.centers, there.centers) and here.ghosts == there.ghosts
    assert all(np.array_equal(a, b) for a, b in zip(here_mask.interior, there_mask.interior))
    plain = plan_break(mesh, 12, "surface", 3, None, None, opts)
    assert sum(int(i.sum()) for i in here_mask.interior) > sum(int(i.sum()) for i in plain.interior)


def test_a_settled_pile_sleeps_and_a_projectile_wakes_it():
    w = make_world(renderer=None, gravity=True, settings={"rest_despawn_s": None})
    try:
        for k in range(6):
            spawn_body(w, fracture.cube(0.3), (0.05 * k, 0.2 + 0.35 * k, 0.0))
        g = Game(w)
        awake = [g.frame(1 / 60).awake_bodies for _ in range(300)]
        assert awake[0] == 6 and awake[-1] == 0                        # the stack fell asleep
        asleep_at = awake.index(0) / 60.0
        assert asleep_at < 4.0
        spawn_projectile(w, (0.0, 0.5, 3.0), (0.0, 0.0, -15.0), 0.1, 2.0)
        woke = max(g.frame(1 / 60).awake_bodies for _ in range(30))
        assert woke >= 3                                               # the shot woke the pile, not just itself
    finally:
        release(w)


def test_sleep_policy_off_keeps_bullets_own_behaviour():
    w = make_world(renderer=None, gravity=True, settings={"sleep": False})
    try:
        spawn_body(w, fracture.cube(0.3), (0.0, 0.16, 0.0))
        g = Game(w)
        awake = [g.frame(1 / 60).awake_bodies for _ in range(60)]
        assert awake[-1] == 1                 # 1 s: Bullet's own 2 s timer has not run out
    finally:
        release(w)


def test_determinism_across_processes_with_the_worker(tmp_path):
    """The same scenario twice, each in a fresh process with the worker on: same events and final poses."""
    outs = []
    for k in range(2):
        out = tmp_path / f"r{k}"
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        r = subprocess.run([sys.executable, "-m", "game", "run", "cube", "--no-render", "--duration", "2.0",
                            "--out", str(out)], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        outs.append(json.loads((out / "metrics.json").read_text()))
    a, b = outs
    key = lambda m: [(e["time"], e["object"], e["fragments"], e["frames"], e["anticipated"]) for e in m["events"]]
    assert key(a) == key(b) and len(a["events"]) == 1
    pa = np.array([x["position"] + x["orientation"] for x in a["bodies_final"]])
    pb = np.array([x["position"] + x["orientation"] for x in b["bodies_final"]])
    assert pa.shape == pb.shape and np.abs(pa - pb).max() <= 1e-9


def test_an_immediate_break_also_hands_the_hit_to_the_pieces_at_the_contact():
    """The thesis's immediate mode resolves the hit locally too: pieces fly, momentum is conserved."""
    w = make_world(renderer=None, gravity=False, seed=50, settings={"rest_despawn_s": None, "break_mode": "immediate"})
    try:
        e = spawn_body(w, fracture.cylinder(), (0, 3, 0),          # in the air: the ground takes no part
                       destructible=Destructible(seeds=50, method="volume", support="none"))
        shot = {}
        w.resources.script.add(0.3, lambda w_: shot.setdefault("p", spawn_projectile(w_, (0, 3.2, 1.5), (0, 0, -20.0),
                                                                                   0.1, 2.0)))
        g = Game(w)
        for _ in range(90):
            g.frame(1 / 60)
            if not w.alive(e):
                break
        assert not w.alive(e)
        p = shot["p"]
        rows = [(rb.mass, v.linear) for _, rb, v in w.query(RigidBody, Velocity)]
        total = sum(m * v for m, v in rows)
        np.testing.assert_allclose(total, [0.0, 0.0, -40.0], atol=0.4)       # 1 % of the shot's momentum
        assert max(np.linalg.norm(v.linear) for eid, _f, v in w.query(FragmentOf, Velocity)) >= 1.0
        assert np.linalg.norm(w.get(p, Velocity).linear) > 0.5               # it does not stop dead
    finally:
        release(w)


@pytest.mark.parametrize("method,seeds", [("surface", 50), ("surface", 100), ("volume", 50), ("volume", 100)])
def test_a_projectile_hit_goes_into_the_fragments_it_hits_and_adds_no_energy(method, seeds):
    """Gravity off, 2 kg at 20 m/s into the thesis cylinder (issue 19's targets): the pieces at the contact
    take the impulse; the model itself is tested in tests/test_impact.py."""
    w = make_world(renderer=None, gravity=False, seed=50, settings={"rest_despawn_s": None})
    try:   # every fragment free (the thesis): the support graph's version is in tests/test_support.py
        e = spawn_body(w, fracture.cylinder(), (0, 1, 0),
                       destructible=Destructible(seeds=seeds, method=method, support="none"))
        # at 0.6 s: the cylinder, pushed out of the ground at spawn, is at rest (asleep) by then
        w.resources.script.add(0.6, lambda w_: spawn_projectile(w_, (0, 1.2, 2.6), (0, 0, -20.0), 0.1, 2.0))
        g = Game(w)

        def totals():
            rows = list(w.query(RigidBody, Velocity))
            return (sum(rb.mass * v.linear for _, rb, v in rows),
                    sum(0.5 * rb.mass * float(v.linear @ v.linear) for _, rb, v in rows))

        p_before = ke_before = None
        while w.alive(e):
            g.frame(1 / 60)
            if p_before is None and list(w.query(Projectile)):
                p_before, ke_before = totals()
        p_after, ke_after = totals()
        assert np.allclose(p_after, p_before, rtol=0.01, atol=0.01 * np.linalg.norm(p_before))
        assert ke_after <= ke_before
        (ball,) = [v.linear for _, _p, v in w.query(Projectile, Velocity)]
        rows = [(rb.mass, tr.position, v.linear) for _, _f, rb, tr, v in w.query(FragmentOf, RigidBody, Transform, Velocity)]
        m = np.array([r[0] for r in rows])
        d = np.linalg.norm(np.array([r[1] for r in rows]) - np.array([0.0, 1.2, 0.5]), axis=1)
        vz = -np.array([r[2][2] for r in rows])                      # along the shot (-z)
        speed = np.linalg.norm(np.array([r[2] for r in rows]), axis=1)
        transferred = 2.0 * (20.0 + ball[2])                          # what the projectile lost along the shot
        assert speed.max() >= 1.0                                    # the pieces at the contact fly
        assert (m * vz)[d < 0.3].sum() >= 0.5 * transferred          # ... carrying most of the momentum
        assert speed[d > 1.0].max() <= 0.2 * speed.max()             # far pieces keep the object's motion
        assert np.linalg.norm(ball) > 0.3                            # the ball does not stop dead
        for _ in range(60):                                           # and the break never adds energy later
            g.frame(1 / 60)
            assert totals()[1] <= ke_before
    finally:
        release(w)


def test_the_worker_client_mirrors_the_workers_mesh_cache():
    """More meshes than the worker keeps, used in turn: every plan arrives, so the client resent each
    mesh the worker had dropped (a client that did not know would get the worker's KeyError)."""
    from game.break_plan import ColliderOptions
    from game.fracture_worker import FractureWorker
    from game.settings import DestructionSettings

    opts = ColliderOptions.from_settings(DestructionSettings())
    boxes = [fracture.cube(0.5 + 0.1 * k) for k in range(4)]
    with FractureWorker(max_meshes=2) as wk:
        for _ in range(2):
            for b in boxes:
                plan = wk.submit(b.vertices, b.faces, 6, "surface", 1, None, None, opts).result()
                assert len(plan) >= 1 and np.isclose(plan.volumes.sum(), b.volume)


def test_the_fracture_budget_refuses_on_the_main_thread_and_only_trims_in_the_worker():
    from game.break_jobs import budget_seeds

    w = make_world(renderer=None, settings={"fracture_budget_ms": 0.5})
    try:
        e = spawn_body(w, fracture.cube(), (0, 1, 0))
        mesh = fracture.cube()
        assert budget_seeds(w, e, "cube", mesh, 40, "volume") is None               # main thread: refused
        assert budget_seeds(w, e, "cube", mesh, 40, "volume", refuse=False) == 40   # worker: broken, later
    finally:
        release(w)
    w = make_world(renderer=None, settings={"fracture_budget_ms": 4.0})
    try:
        e = spawn_body(w, fracture.cube(), (0, 1, 0))
        fit = budget_seeds(w, e, "cube", fracture.cube(), 400, "volume", refuse=False)
        assert 1 <= fit < 400 and fit == budget_seeds(w, e, "cube", fracture.cube(), 400, "volume")  # trimmed alike
    finally:
        release(w)
