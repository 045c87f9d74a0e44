"""Destruction system: turn contacts and break requests into fractures, inside the frame.

Runs right after the loop's event delivery point, so it reads every
:class:`Contact` and :class:`BreakRequest` posted earlier this frame (script,
physics) and nothing is applied while another system iterates.

Breaking rule
    For each destructible entity and each physics step, the normal impulses of
    that step's contact points on it are summed; when the sum, less the
    body's own weight support ``m |g| dt`` (so an object resting on the ground
    never breaks itself; setting ``subtract_weight``), exceeds
    ``Destructible.threshold`` (N s) the entity breaks. A BreakRequest breaks
    it unconditionally. Each entity breaks at most once per frame. Contacts in
    the first ``break_grace_s`` of a body's life (spawn settling, fragments just
    released) do not count.

Breaking (:func:`break_entity`, thesis 5.4)
    ``fracture.fracture_mesh`` on the body-frame mesh (method, seeds, a seed
    drawn from ``world.resources["rng"]``; impact point in the body frame and
    radius for the volume method). The intact body is removed and one entity
    per fragment is spawned at the parent's transform: fragment COM in world =
    ``p + R c``; velocity ``v + w x (R c)``, angular ``w`` (linear momentum is
    conserved); mass = density x fragment volume, inertia of the fragment mesh.
    Fragments get :class:`FragmentOf` and, when ``rebreak`` is set, the child
    generation ``depth + 1 < max_depth`` and the volume >= ``min_volume``, a
    :class:`Destructible` of depth ``depth + 1``.

No explosion at release (thesis 6.3/6.4)
    Fragments fanned to a shared centre have convex hulls that overlap where a
    fragment is not convex; a physics engine then pushes them apart. Two
    measures, at the cause:

    1. colliders that do not overlap: a convex fragment is its hull; a
       non-convex one (a pyramid fan over a bent surface patch, whose single
       hull would reach into its neighbours) is a compound of the convex
       pyramids ``(apex, surface triangle)`` (:func:`collider_pieces`); every
       piece is inset by ``hull_shrink_m`` (:func:`shrink_piece`), so pieces
       that shared a face are a few mm apart, margins included;
    2. where a collider may still reach outside its fragment (a hull of a
       non-convex piece, fragments with their own apex that overlap;
       :func:`colliders_disjoint` says when not), the fragments of that break
       share a *ghost* collision-filter bit (group =
       bit, mask = all but bit; set before the first step): siblings ignore each
       other while they still collide with everything else. Every
       ``ghost_check_s`` the siblings are re-tested (AABB prefilter, then
       ``getClosestPoints``) and a fragment that overlaps no sibling gets its
       normal filter back. A fragment that still interpenetrates a sibling stays
       a ghost until they have moved apart - it is never pushed out.

    :func:`game.scene.release_max_speed` measures the result.

Failure
    Any exception from the fracture, an empty or degenerate result leaves the
    object intact (it also loses nothing), logs one warning and the frame goes on.

Records
    Each break appends a :class:`game.stats.BreakRecord` (fracture, spawn and
    GPU upload ms) to ``world.resources["breaks"]`` and ``frame.stats.breaks``.
"""
from __future__ import annotations

import logging
import time
import warnings
from collections import defaultdict

import numpy as np

import fracture
from fracture.finish import fragment_arrays
from fracture import mass_properties_batch

from ..components import (Destructible, FragmentOf, Name, RenderMesh, RigidBody, Shape, Transform, Velocity)
from ..events import BreakRequest, Contact
from ..physics import ALL_MASK, DEFAULT_GROUP, GHOST_BITS, quat_to_matrix
from ..scene import shape_mesh
from ..stats import BreakRecord

log = logging.getLogger("game.systems.destruction")

#: Fragments below this fraction of the parent volume, or with a flat hull, are dropped as dust.
DUST_RELATIVE = 1e-7
#: Fragments below this fraction of the parent volume get the (SVD) flat-hull test.
_FLAT_CHECK_RELATIVE = 1e-3
#: A fracture whose fragment volumes do not sum to the parent's within this fraction is degenerate.
VOLUME_SUM_TOLERANCE = 0.25


def run(world, frame) -> None:
    _update_ghosts(world, frame)
    todo: dict[int, tuple[np.ndarray | None, float, str]] = {}
    for req in world.events.read(BreakRequest):
        if world.alive(req.entity) and req.entity not in todo:
            todo[req.entity] = (None if req.impact is None else np.asarray(req.impact, dtype=np.float64),
                                float(req.impulse), req.reason)
    contacts = world.events.read(Contact)
    grace = world.resources.setdefault("grace", {})
    clock = world.resources.get("clock")
    now = clock.time if clock is not None else frame.time
    for e in [e for e, until in grace.items() if until <= now or not world.alive(e)]:
        del grace[e]
    if contacts:
        for e, (excess, point) in _impact_excess(world, contacts, grace).items():
            if excess > world.store(Destructible)[e].threshold and e not in todo and world.alive(e):
                todo[e] = (point, excess, "contact")
    for eid in todo:  # insertion order: requests first, then contacts by entity id
        impact, impulse, reason = todo[eid]
        break_entity(world, eid, impact=impact, reason=reason, frame=frame)


def _impact_excess(world, contacts, grace) -> dict[int, tuple[float, np.ndarray]]:
    """Per destructible entity: the largest per-step *impact* impulse this frame and where it acted.

    A resting load is not an impact: for every contact pair (entity, other body)
    a baseline follows the pair's recent impulse (a peak that decays by
    ``contact_baseline_decay`` per step), and only the part of a step's impulse
    above the pair's baseline counts. A new contact (a projectile, a landing)
    counts in full; a stack resting on a cube, or the ground under it, does not,
    however heavy. The body's own weight support ``m |g| dt`` is subtracted as
    well (setting ``subtract_weight``), so the first touch of the ground after
    a spawn settles instead of breaking.
    """
    dstore = world.store(Destructible)
    settings = world.resources.get("settings", {})
    # Why a decaying peak and not the previous step alone: pybullet's resting
    # impulses alternate between neighbouring steps; the peak rides over that.
    decay = float(settings.get("contact_baseline_decay", 0.97))
    base: dict = world.resources.setdefault("contact_baseline", {})
    per_pair: dict = defaultdict(float)          # (step, e, other) -> impulse
    where: dict = defaultdict(lambda: np.zeros(3))
    for c in contacts:
        for e, other in ((c.entity_a, c.entity_b), (c.entity_b, c.entity_a)):
            if e is not None and e in dstore:
                key = (c.step, e, -1 if other is None else other)
                per_pair[key] += c.impulse
                where[key] = where[key] + c.impulse * c.position
    ph = world.resources["physics"]
    g = float(np.linalg.norm(ph.gravity))
    subtract = settings.get("subtract_weight", True)
    best: dict[int, tuple[float, np.ndarray]] = {}
    steps = sorted({k[0] for k in per_pair})
    for step in steps:
        rows = [(k, v) for k, v in per_pair.items() if k[0] == step]
        excess: dict = defaultdict(float)
        point: dict = defaultdict(lambda: np.zeros(3))
        weight: dict = defaultdict(float)
        seen = set()
        for (s_, e, other), imp in rows:
            pair = (e, other)
            seen.add(pair)
            previous = base.get(pair, 0.0)
            if imp > previous:
                excess[e] += imp - previous
                point[e] = point[e] + where[(s_, e, other)]
                weight[e] += imp
            base[pair] = max(imp, previous * decay)
        for pair in [p for p in base if p not in seen]:
            base[pair] *= decay
            if base[pair] < 1e-6:
                del base[pair]
        for e, x in excess.items():
            if e in grace:
                continue
            rb = world.get(e, RigidBody)
            if subtract and rb is not None:
                x -= rb.mass * g * ph.step_size
            if x > 0 and (e not in best or x > best[e][0]):
                best[e] = (x, point[e] / weight[e])
    for pair in [p for p in base if not world.alive(p[0])]:
        del base[pair]
    return best


def _fracture_logged(mesh, seeds, method, rng, kw, name):
    """``fracture.fracture_mesh`` with its FractureWarnings turned into this module's log records.

    In the game they are not the caller's mistakes: an impact point is a contact
    point, which lies on the inset collider or inside the projectile's
    penetration, so a few centimetres outside the mesh is normal (the library
    moves it onto the surface; logged at debug level). Anything else it repairs
    is logged as a warning naming the object, instead of a Python warning
    printed in the middle of the frame's output.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", fracture.FractureWarning)
        frags = fracture.fracture_mesh(mesh, seeds, method=method, seed=rng, **kw)
    for w in caught:
        if not issubclass(w.category, fracture.FractureWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
            continue
        level = logging.DEBUG if issubclass(w.category, fracture.ImpactSnapWarning) else logging.WARNING
        log.log(level, "fracture of %s: %s", name, w.message)
    return frags


def _body_frame(tr: Transform, point):
    if point is None:
        return None
    R = quat_to_matrix(tr.orientation)
    return R.T @ (np.asarray(point, dtype=np.float64) - tr.position)


def shrink_piece(points: np.ndarray, inset: float, min_scale: float = 0.25) -> np.ndarray:
    """Scale a convex piece about its vertex centroid so every face moves inward by at least ``inset``.

    With pybullet's 1 mm convex margin added outside every hull, an inset of
    3 mm leaves a gap of about 4 mm between two pieces that shared a face. A
    piece thinner than that is scaled by ``min_scale`` at most (never collapsed).
    """
    from scipy.spatial import ConvexHull

    pts = np.asarray(points, dtype=np.float64)
    if inset <= 0:
        return pts
    try:
        h = ConvexHull(pts)
    except Exception:
        return pts
    hv = pts[h.vertices]
    c = hv.mean(axis=0)
    dist = -(h.equations[:, :3] @ c + h.equations[:, 3])
    dmin = float(dist.min())
    if not np.isfinite(dmin) or dmin <= 0:
        return hv
    s = max(1.0 - inset / dmin, min_scale)
    return c + (hv - c) * s


def break_entity(world, eid: int, impact=None, reason: str = "script", frame=None) -> list[int] | None:
    """Fracture entity ``eid`` now; returns the fragment entities, or None if it did not break.

    ``impact`` is a world-space point (used by the volume method). The entity
    needs Transform, Velocity, Shape and RigidBody; without a Destructible the
    defaults of :class:`Destructible` are used.
    """
    if not world.alive(eid):
        return None
    tr = world.get(eid, Transform)
    vel = world.get(eid, Velocity)
    shape = world.get(eid, Shape)
    rb = world.get(eid, RigidBody)
    if tr is None or shape is None or rb is None:
        return None
    d = world.get(eid, Destructible) or Destructible(density=rb.density)
    name_c = world.get(eid, Name)
    name = name_c.value if name_c and name_c.value else f"entity {eid}"
    settings = world.resources.get("settings", {})
    rng = world.resources.setdefault("rng", np.random.default_rng(0))
    ph = world.resources["physics"]
    clock = world.resources.get("clock")
    now = clock.time if clock is not None else 0.0

    # -- fracture --------------------------------------------------------------
    t0 = time.perf_counter()
    mesh = shape_mesh(shape)
    seeds = budget_seeds(world, eid, name, mesh, d.seeds, d.method)
    if seeds is None:
        return None
    try:
        kw = {}
        if d.method == "volume":
            kw = {"impact": _body_frame(tr, impact), "radius": d.radius}
        frags = _fracture_logged(mesh, seeds, d.method, rng, kw, name)
        geo = _prepare(frags, mesh)
    except Exception as exc:
        log.warning("fracture of %s failed (%s: %s); it stays intact", name, type(exc).__name__, exc)
        return None
    t1 = time.perf_counter()

    frags, verts, faces, vols, coms, inertia = geo
    n = len(frags)
    R = quat_to_matrix(tr.orientation)
    r_world = coms @ R.T                      # COM offsets in world (parent COM is the body origin)
    pos = tr.position + r_world
    v0 = vel.linear if vel is not None else np.zeros(3)
    w0 = vel.angular if vel is not None else np.zeros(3)
    lin = v0 + np.cross(w0, r_world)
    density = d.density if d.density > 0 else rb.density
    masses = density * vols
    shrink_m = float(settings.get("hull_shrink_m", 0.003))
    min_scale = float(settings.get("hull_shrink_min_scale", 0.25))

    # -- remove the intact object (its body and GPU mesh go now; the entity at flush)
    world.remove_component(eid, Destructible)
    world.remove_component(eid, RigidBody)
    world.remove_component(eid, RenderMesh)
    world.despawn(eid)

    break_id = world.resources.get("break_count", 0) + 1
    world.resources["break_count"] = break_id
    child_depth = d.depth + 1
    can_rebreak = d.rebreak and child_depth < d.max_depth

    max_pieces = int(settings.get("collider_pieces", 32))
    convex_tol = float(settings.get("collider_convex_tolerance", 0.0))
    hulls = [np.asarray(f.hull_vertices, dtype=np.float64) - coms[i] for i, f in enumerate(frags)]
    pieces, paths = collider_pieces_batch(frags, verts, faces, vols, coms, hulls, max_pieces, shrink_m, min_scale,
                                          convex_tol, with_paths=True)
    ghosts = world.resources.setdefault("ghosts", {})
    use_ghosts = bool(settings.get("ghost_siblings", True)) and not colliders_disjoint(frags, d.method, paths)
    bit = _ghost_bit(ghosts)
    group_bits = (1 << bit) if use_ghosts else None
    mask = (ALL_MASK ^ group_bits) if use_ghosts else None
    bodies = ph.add_hulls(pieces, masses, inertia * density, pos, tr.orientation, lin, w0, rb.friction,
                          rb.restitution, group=group_bits, mask=mask)
    t2 = time.perf_counter()

    renderer = world.resources.get("renderer")
    handles = [-1] * n
    local_verts = [verts[i] - coms[i] for i in range(n)]
    interiors = [np.asarray(f.interior, dtype=bool) if f.interior is not None else None for f in frags]
    uvs = [f.uv for f in frags]
    t3 = time.perf_counter()
    if renderer is not None:
        handles = renderer.add_meshes([
            dict(vertices=local_verts[i], faces=faces[i], interior=interiors[i], uv=uvs[i],
                 color=np.asarray(shape.color, dtype=np.float64))
            for i in range(n)
        ])
    t4 = time.perf_counter()

    be = world.resources.setdefault("body_entity", {})
    members = set()
    orn = np.asarray(tr.orientation, dtype=np.float64)
    out = []
    for i in range(n):
        comps = [
            Transform(pos[i].copy(), orn.copy(), pos[i].copy(), orn.copy()),
            Velocity(lin[i].copy(), np.array(w0, dtype=np.float64)),
            Shape(local_verts[i], faces[i], interiors[i], uvs[i], hulls[i], "fragment", shape.color),
            RigidBody(bodies[i], float(masses[i]), density, rb.friction, rb.restitution),
            FragmentOf(eid, break_id, now),
            Name(f"{name}/{i}"),
        ]
        if renderer is not None:
            comps.append(RenderMesh(int(handles[i]), len(faces[i]), len(local_verts[i])))
        if can_rebreak and vols[i] >= d.min_volume:
            comps.append(Destructible(seeds=d.seeds, method=d.method, threshold=d.threshold, density=density,
                                      rebreak=True, max_depth=d.max_depth, min_volume=d.min_volume,
                                      radius=d.radius, depth=child_depth))
        feid = world.spawn(*comps)
        be[bodies[i]] = feid
        members.add(feid)
        out.append(feid)
    if use_ghosts:
        grp = ghosts.setdefault(bit, {"members": set(), "next_check": now, "offset": 0, "born": now})
        grp["members"] |= members
        grp["next_check"] = now  # test the new siblings on the next frame
    grace_until = now + float(settings.get("break_grace_s", 0.1))
    grace = world.resources.setdefault("grace", {})
    for feid in out:
        grace[feid] = grace_until
    t5 = time.perf_counter()

    rec = BreakRecord(time=now, object=name, fragments=n, fracture_ms=(t1 - t0) * 1000.0,
                      spawn_ms=((t2 - t1) + (t3 - t2) + (t5 - t4)) * 1000.0,
                      upload_ms=(t4 - t3) * 1000.0 if renderer is not None else 0.0,
                      entity=eid, method=d.method, seeds=d.seeds)
    world.resources.setdefault("breaks", []).append(rec)
    if frame is None:
        frame = world.resources.get("frame")
    if frame is not None and getattr(frame, "stats", None) is not None:
        frame.stats.breaks.append(rec)
    return out


def collider_pieces(frag, verts, faces, volume, com, max_pieces: int = 16) -> list[np.ndarray]:
    """Convex pieces (body frame, relative to ``com``) whose union is the fragment's collider.

    A convex fragment (hull volume = its volume) is its own hull. A non-convex
    fragment that is star-shaped from an apex (every surface-method fragment)
    is split into the tetrahedra ``(apex, surface triangle)``, which are exactly
    the thesis's per-triangle pyramids and do not overlap those of any other
    fragment; with more than ``max_pieces`` triangles, angularly adjacent
    triangles are grouped (recursive median split of their directions from the
    apex) and each group's hull with the apex is one piece. Anything else falls
    back to the convex hull.
    """
    hull = np.asarray(frag.hull_vertices, dtype=np.float64)
    apex = getattr(frag, "apex", None)
    if apex is None or max_pieces <= 1:
        return [hull - com]
    try:
        from scipy.spatial import ConvexHull

        hvol = ConvexHull(hull).volume
    except Exception:
        return [hull - com]
    if abs(hvol - volume) <= 1e-6 * max(volume, 1e-300):
        return [hull - com]
    apex = np.asarray(apex, dtype=np.float64)
    interior = np.asarray(frag.interior, dtype=bool)
    tri = verts[faces[~interior]]                      # (k, 3, 3) surface triangles
    if len(tri) == 0:
        return [hull - com]
    det = np.einsum("ij,ij->i", tri[:, 0] - apex, np.cross(tri[:, 1] - apex, tri[:, 2] - apex))
    tri = tri[det > 1e-12 * max(volume, 1e-300)]
    if len(tri) == 0:
        return [hull - com]
    if len(tri) <= max_pieces:
        groups = [np.array([i]) for i in range(len(tri))]
    else:
        d = tri.mean(axis=1) - apex
        d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
        groups = [np.arange(len(tri))]
        while len(groups) < max_pieces:
            j = max(range(len(groups)), key=lambda g: len(groups[g]))
            g = groups[j]
            if len(g) < 2:
                break
            x = d[g] - d[g].mean(axis=0)
            axis = np.linalg.svd(x, full_matrices=False)[2][0]
            order = g[np.argsort(x @ axis)]
            groups[j:j + 1] = [order[: len(g) // 2], order[len(g) // 2:]]
    from fracture.finish import capped_hull_vertices

    out = []
    for g in groups:
        pts = np.vstack([apex[None], tri[g].reshape(-1, 3)])
        if len(pts) > 64:
            pts = capped_hull_vertices(pts)
        out.append(pts - com)
    return out


# -- colliders, fast path ----------------------------------------------------------
def _shrink_scale(dmin: np.ndarray, inset: float, min_scale: float) -> np.ndarray:
    """Scale factors about the centroid that move faces at least ``dmin`` away inward by ``inset``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        s = 1.0 - inset / dmin
    s = np.where(np.isfinite(s), s, 1.0)
    return np.where(dmin > 0, np.maximum(s, min_scale), 1.0)


def collider_pieces_batch(frags, verts, faces, vols, coms, hulls, max_pieces: int = 32, inset: float = 0.003,
                          min_scale: float = 0.25, convex_tolerance: float = 0.0, with_paths: bool = False):
    """Shrunk convex collider pieces (body frame) of every fragment, mostly in one numpy pass.

    Same colliders as :func:`collider_pieces` followed by :func:`shrink_piece`,
    without qhull where the fracture told us enough:

    * a fragment the fracture reports convex (``fragment.convex``; the surface
      method does) is one piece, its collider points scaled about their
      centroid; the inset distance is measured to the fragment's own face
      planes, which for a convex solid are its hull's planes (capped collider
      points lie inside them, so the gap to a sibling is never smaller);
    * a non-convex star-shaped fragment with at most ``max_pieces`` surface
      triangles is the compound of its pyramids ``(apex, triangle)``; a
      tetrahedron's centroid lies ``3 V / (4 A_i)`` from face i, so the inset
      is exact and vectorised over all pyramids of the break;
    * a non-convex fragment whose hull is within ``convex_tolerance`` of its
      volume (a slight bend: hull volume <= (1 + tol) x volume) is one piece,
      its hull inset against the hull's own planes (qhull) - a compound costs
      the narrowphase one convex test per piece and pair, and the few mm its
      hull may reach into a neighbour are left to the ghost filter (siblings
      ignore each other until they have moved apart). Off by default: in a
      resting pile such siblings never move apart and sink into each other;
    * anything else (unknown convexity: the volume method; more triangles
      than ``max_pieces``) takes the general path (qhull), whose pieces are
      groups of angularly adjacent pyramids, at most ``max_pieces`` of them.

    Returns a list with, per fragment, an (H, 3) array (one convex piece) or a
    list of them (a compound); with ``with_paths``, also a list of the path each
    fragment took: ``"convex"`` and ``"pyramids"`` colliders lie inside their
    own fragment, ``"hull"`` and ``"general"`` ones may reach outside it.
    """
    n = len(frags)
    out: list = [None] * n
    convex_ids, pyr_ids, slow_ids, hull_ids = [], [], [], []
    pyr_tris = []
    for i, f in enumerate(frags):
        cv = getattr(f, "convex", None)
        apex = getattr(f, "apex", None)
        if max_pieces <= 1 or cv is True:
            convex_ids.append(i)
            continue
        if cv is False and convex_tolerance > 0 and _nearly_convex(hulls[i], vols[i], convex_tolerance):
            hull_ids.append(i)
            continue
        if cv is False and apex is not None:
            interior = np.asarray(f.interior, dtype=bool)
            tri = verts[i][faces[i][~interior]]
            a = np.asarray(apex, dtype=np.float64)
            det = np.einsum("ij,ij->i", tri[:, 0] - a, np.cross(tri[:, 1] - a, tri[:, 2] - a))
            tri = tri[det > 1e-12 * max(vols[i], 1e-300)]
            if 0 < len(tri) <= max_pieces:
                pyr_ids.append(i)
                pyr_tris.append(np.concatenate([np.broadcast_to(a - coms[i], (len(tri), 1, 3)), tri - coms[i]], axis=1))
                continue
        slow_ids.append(i)
    if convex_ids:
        if max_pieces <= 1:
            # the thesis's single hull: shrink against the hull itself (qhull), the fragment may be non-convex
            for i in convex_ids:
                out[i] = shrink_piece(hulls[i], inset, min_scale)
        else:
            hc = np.array([len(hulls[i]) for i in convex_ids])
            hstart = np.concatenate([[0], np.cumsum(hc)[:-1]])
            hpts = np.concatenate([hulls[i] for i in convex_ids])
            cents = np.add.reduceat(hpts, hstart, axis=0) / hc[:, None]
            counts = np.array([len(faces[i]) for i in convex_ids])
            tris = np.concatenate([verts[i][faces[i]] - coms[i] for i in convex_ids])
            owner = np.repeat(np.arange(len(convex_ids)), counts)
            nrm = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
            ln = np.linalg.norm(nrm, axis=1)
            ok = ln > 0
            dist = np.full(len(tris), np.inf)
            dist[ok] = np.einsum("ij,ij->i", nrm[ok], tris[ok, 0] - cents[owner[ok]]) / ln[ok]
            dmin = np.minimum.reduceat(dist, np.concatenate([[0], np.cumsum(counts)[:-1]]))
            scale = _shrink_scale(dmin, inset, min_scale)
            own = np.repeat(np.arange(len(convex_ids)), hc)
            shrunk = cents[own] + (hpts - cents[own]) * scale[own, None]
            for i, piece in zip(convex_ids, np.split(shrunk, np.cumsum(hc)[:-1])):
                out[i] = piece
    if pyr_ids:
        tet = np.concatenate(pyr_tris)                      # (T, 4, 3): apex, a, b, c (body frame)
        counts = [len(t) for t in pyr_tris]
        x, a, b, c = tet[:, 0], tet[:, 1], tet[:, 2], tet[:, 3]
        vol6 = np.abs(np.einsum("ij,ij->i", a - x, np.cross(b - x, c - x)))
        area2 = np.stack([np.linalg.norm(np.cross(b - a, c - a), axis=1), np.linalg.norm(np.cross(b - x, c - x), axis=1),
                          np.linalg.norm(np.cross(a - x, c - x), axis=1), np.linalg.norm(np.cross(a - x, b - x), axis=1)], 1)
        # distance centroid -> face i = h_i / 4 = (3 V / A_i) / 4 = vol6 / (4 * area2_i)
        dmin = vol6 / (4.0 * np.maximum(area2.max(axis=1), 1e-300))
        scale = _shrink_scale(dmin, inset, min_scale)
        cen = tet.mean(axis=1)
        shrunk = cen[:, None, :] + (tet - cen[:, None, :]) * scale[:, None, None]
        start = 0
        for i, k in zip(pyr_ids, counts):
            out[i] = list(shrunk[start:start + k])
            start += k
    for i in hull_ids:
        out[i] = shrink_piece(hulls[i], inset, min_scale)
    for i in slow_ids:
        pcs = collider_pieces(frags[i], verts[i], faces[i], vols[i], coms[i], max_pieces)
        pcs = [shrink_piece(pc, inset, min_scale) for pc in pcs]
        out[i] = pcs[0] if len(pcs) == 1 else pcs
    if not with_paths:
        return out
    paths = [""] * n
    # max_pieces <= 1 puts every fragment on the "convex" list, but its single hull may reach outside it
    for ids, name in ((convex_ids, "convex" if max_pieces > 1 else "hull"), (pyr_ids, "pyramids"),
                      (hull_ids, "hull"), (slow_ids, "general")):
        for i in ids:
            paths[i] = name
    return out, paths


def colliders_disjoint(frags, method: str, paths) -> bool:
    """Whether the colliders of one break provably do not touch each other at release.

    True when the fragments tile the solid without overlap (every volume-method
    cell; surface-method fragments when all share one apex, the thesis's centre
    C: those with their own apex on a non-star input may overlap) and every
    collider lies inside its own fragment, inset (``paths`` from
    :func:`collider_pieces_batch`: "convex" or "pyramids"). Then no sibling
    pair starts in contact and the ghost filter, with its pairwise overlap
    tests in the frames after the break, is not needed.
    """
    if any(p not in ("convex", "pyramids") for p in paths):
        return False
    if method == "volume":
        return True
    apexes = [getattr(f, "apex", None) for f in frags]
    if any(a is None for a in apexes):
        return False
    a = np.asarray(apexes, dtype=np.float64)
    return bool(np.all(a == a[0]))


def _nearly_convex(hull: np.ndarray, volume: float, tolerance: float) -> bool:
    """Whether the convex hull of ``hull`` has at most ``(1 + tolerance) x volume``."""
    from scipy.spatial import ConvexHull

    try:
        return ConvexHull(np.asarray(hull, dtype=np.float64)).volume <= (1.0 + tolerance) * volume
    except Exception:
        return False


# -- fracture budget -----------------------------------------------------------------
#: Cost model of ``fracture_mesh`` + building every fragment's arrays and collider points (ms), from a
#: mesh prepared at load: ``base + per_ktri * k + (per_seed + per_seed_ktri * k) * seeds`` with
#: ``k = triangles / 1000``. Calibrated on ``shatter bench --fracture-only`` (2-core box, load ~1,
#: 2026-12-13, session 2), with some room: surface: cylinder (80 tris) x 100 seeds 0.5-0.7 ms, 20k
#: icosphere x 100 seeds 7.3-7.9 ms; volume on convex solids (vectorised clipping): cylinder x 100
#: seeds 6.1-6.5 ms (8-10 ms in the game, where seeds crowd an impact point), 20k icosphere x 10 / 100
#: seeds 23 / 67 ms; volume on non-convex solids (a manifold3d boolean per cell): bunny (902 tris) x 25
#: seeds ~33 ms, about 1.3 ms per seed.
COST_MODEL = {
    "surface": {"base": 0.6, "per_ktri": 0.35, "per_seed": 0.01, "per_seed_ktri": 0.0},
    "volume": {"base": 3.0, "per_ktri": 1.0, "per_seed": 0.05, "per_seed_ktri": 0.02},
    "volume_nonconvex": {"base": 5.0, "per_ktri": 1.0, "per_seed": 1.2, "per_seed_ktri": 0.05},
}


def _cost_key(method: str, mesh=None) -> str:
    if method == "volume" and mesh is not None and not mesh.is_convex:  # trimesh caches is_convex
        return "volume_nonconvex"
    return method if method in COST_MODEL else "volume_nonconvex"


def estimate_fracture_ms(triangles: int, seeds: int, method: str = "surface", mesh=None) -> float:
    """Predicted fracture cost in ms (see :data:`COST_MODEL`); ``mesh`` tells convex from not."""
    m = COST_MODEL[_cost_key(method, mesh)]
    k = triangles / 1000.0
    return m["base"] + m["per_ktri"] * k + (m["per_seed"] + m["per_seed_ktri"] * k) * seeds


def budget_seeds(world, eid: int, name: str, mesh, seeds: int, method: str) -> int | None:
    """The seed count to fracture with under ``settings["fracture_budget_ms"]`` (None or <= 0: no budget).

    Within budget: ``seeds``. Over it: the largest seed count the model fits in
    the budget (one warning). If even one seed does not fit: None, the object
    stays intact (one warning per object; later attempts are refused silently).
    """
    budget = world.resources.get("settings", {}).get("fracture_budget_ms", 50.0)
    if budget is None or budget <= 0:
        return seeds
    tris = len(mesh.faces)
    est = estimate_fracture_ms(tris, seeds, method, mesh)
    if est <= budget:
        return seeds
    m = COST_MODEL[_cost_key(method, mesh)]
    k = tris / 1000.0
    slope = m["per_seed"] + m["per_seed_ktri"] * k
    fit = int((budget - m["base"] - m["per_ktri"] * k) // slope) if slope > 0 else seeds
    warned = world.resources.setdefault("fracture_budget_warned", set())
    if fit < 1:
        if eid not in warned:
            warned.add(eid)
            log.warning("fracture of %s refused: %d triangles x %d seeds (%s) is estimated at %.1f ms, over the "
                        "%.1f ms fracture budget even with one seed; it stays intact", name, tris, seeds, method, est,
                        budget)
        return None
    fit = min(fit, seeds)
    log.warning("fracture of %s reduced from %d to %d seeds: %d triangles x %d seeds (%s) is estimated at %.1f ms, "
                "over the %.1f ms fracture budget", name, seeds, fit, tris, seeds, method, est, budget)
    return fit



def _prepare(frags, parent_mesh):
    """Validate a fracture result; returns the kept fragments and their geometry or raises ValueError.

    The checks run on all fragments at once (one concatenation, no per-fragment numpy calls
    but the flat-hull SVD, which only tiny fragments get)."""
    if frags is None or len(frags) == 0:
        raise ValueError("the fracture produced no fragments")
    parent_volume = float(abs(parent_mesh.volume))
    arrays = [fragment_arrays(f) for f in frags]
    verts = [np.asarray(v, dtype=np.float64) for v, _ in arrays]
    faces = [np.asarray(fc, dtype=np.int64) for _, fc in arrays]
    vols = np.array([float(f.volume) for f in frags])
    coms = np.array([np.asarray(f.center_mass, dtype=np.float64).reshape(3) for f in frags])
    finite = np.isfinite(np.concatenate(verts)).all() and np.isfinite(vols).all() and np.isfinite(coms).all()
    if not finite or min(len(fc) for fc in faces) < 4:
        raise ValueError("a fragment has non-finite geometry or fewer than 4 faces")
    if (vols <= 0).any():
        raise ValueError(f"a fragment has non-positive volume {vols[vols <= 0][0]}")
    keep_mask = vols >= DUST_RELATIVE * parent_volume       # below: dust, too small to simulate
    for i in np.nonzero(keep_mask)[0]:
        h = np.asarray(frags[i].hull_vertices, dtype=np.float64)    # collider points: lazy, dust never pays
        # flat hull (rank < 3): only possible for a tiny volume, so the SVD runs only there
        if len(h) < 4 or (vols[i] < _FLAT_CHECK_RELATIVE * parent_volume
                          and np.linalg.matrix_rank(h - h.mean(0), 1e-9) < 3):
            keep_mask[i] = False
    idx = np.nonzero(keep_mask)[0]
    if len(idx) == 0:
        raise ValueError("every fragment was degenerate")
    keep = [frags[i] for i in idx]
    verts = [verts[i] for i in idx]
    faces = [faces[i] for i in idx]
    vols, coms = vols[idx], coms[idx]
    if parent_volume > 0 and abs(vols.sum() - parent_volume) > VOLUME_SUM_TOLERANCE * parent_volume:
        raise ValueError(f"fragment volumes sum to {vols.sum():.6g}, the object has {parent_volume:.6g}")
    _, _, inertia = mass_properties_batch(verts, faces, refs=coms)
    return keep, verts, faces, vols, coms, inertia


# -- ghost groups ------------------------------------------------------------------
def _ghost_bit(ghosts: dict) -> int:
    for b in GHOST_BITS:
        if b not in ghosts:
            return b
    return min(ghosts, key=lambda b: ghosts[b]["born"])  # all in use: share the oldest group's bit


def _update_ghosts(world, frame) -> None:
    ghosts = world.resources.get("ghosts")
    if not ghosts:
        return
    clock = world.resources.get("clock")
    now = clock.time if clock is not None else frame.time
    settings = world.resources.get("settings", {})
    interval = float(settings.get("ghost_check_s", 0.05))
    budget = int(settings.get("ghost_pairs_per_frame", 4000))
    ph = world.resources["physics"]
    for bit in list(ghosts):
        grp = ghosts[bit]
        alive = {e for e in grp["members"] if world.alive(e) and world.has(e, RigidBody)}
        grp["members"] = alive
        if not alive:
            del ghosts[bit]
            continue
        if now + 1e-12 < grp["next_check"] or budget <= 0:
            continue
        grp["next_check"] = now + interval
        ents = sorted(alive)
        ids = [world.get(e, RigidBody).body_id for e in ents]
        if len(ents) == 1:
            ph.set_filter(ids[0], DEFAULT_GROUP, ALL_MASK)
            del ghosts[bit]
            continue
        lo, hi = ph.aabbs(ids)
        ov = np.all((lo[:, None, :] <= hi[None, :, :]) & (lo[None, :, :] <= hi[:, None, :]), axis=2)
        iu, ju = np.nonzero(np.triu(ov, 1))
        m = len(iu)
        overlapping = np.zeros(len(ents), bool)
        checked = np.zeros(len(ents), np.int64)
        need = ov.sum(axis=1) - 1   # candidate pairs per member
        if m:
            start = grp["offset"] % m
            order = np.roll(np.arange(m), -start)[:budget]
            grp["offset"] = start + len(order)
            budget -= len(order)
            for k in order:
                i, j = iu[k], ju[k]
                checked[i] += 1
                checked[j] += 1
                if overlapping[i] and overlapping[j]:
                    continue
                dist = ph.closest_distance(ids[i], ids[j], 0.0)
                if dist is not None and dist < 0.0:
                    overlapping[i] = overlapping[j] = True
        free = (~overlapping) & (checked >= need)
        for k in np.nonzero(free)[0]:
            ph.set_filter(ids[k], DEFAULT_GROUP, ALL_MASK)
            alive.discard(ents[k])
        if not alive:
            del ghosts[bit]
