"""The physics world: one pybullet client in DIRECT mode, owned by :class:`Physics`.

There is no global pybullet client: every call goes through ``self.client``
(a :class:`pybullet_utils.bullet_client.BulletClient`, which passes its
``physicsClientId`` on every call).

Conventions
-----------
* Y up, gravity (0, -9.81, 0), a static plane at y = 0 with normal +Y.
* Poses are those of the body's centre of mass; quaternions are (x, y, z, w).
* Dynamic bodies are convex hulls given in the *body frame* (centre of mass at
  the origin). Their inertia tensor is that of the actual mesh: pybullet only
  takes a diagonal inertia, so the hull is handed to pybullet rotated into the
  principal axes of the tensor and the rotation ``q_p`` is remembered per body;
  :meth:`Physics.read_states` turns pybullet's orientation back into the body
  frame (``q_body = q_bullet * conj(q_p)``). Callers never see principal frames.
* pybullet's ``fixedTimeStep`` is the clock step; sleeping is enabled per body.
* A *frozen* body (:meth:`Physics.freeze`) is a settled dynamic body made static
  (mass 0) until :meth:`Physics.thaw` gives its mass and inertia back. Bullet
  sleeps a whole island (every body whose box overlaps another's) or none of it,
  so one piece still rocking at the edge of a pile keeps the pile awake; a
  static body joins no island, so a frozen body costs nothing while its
  neighbours move (game/systems/sleep.py freezes, game/systems/wake.py thaws).

Collision filter bits: dynamic bodies are in group 1 with mask all, the ground
in Bullet's static group 2 (not colliding with itself), a frozen body too.
pybullet collides a pair when either body's group is in the other's mask.
Bits 2..29 are free for "ghost" groups (see
game/systems/ghosts.py): bodies sharing a ghost bit ignore each other.
"""
from __future__ import annotations

import contextlib
import functools
import itertools
import os
import tempfile

import numpy as np
import pybullet as p
from pybullet_utils import bullet_client

from .colliders import obj_chunks
from .quat import matrices_to_quats, quat_conj, quat_mul
from .settings import PhysicsSettings

GRAVITY = (0.0, -9.81, 0.0)
DEFAULT_STEP = PhysicsSettings.step
DEFAULT_GROUP = 1
ALL_MASK = -1
#: Bullet's static filter group: static bodies (the ground) are in it and do not collide with each other
STATIC_GROUP = 2
GHOST_BITS = tuple(range(2, 30))
#: pybullet's contact breaking threshold (m; Bullet's default 0.02). Broadphase boxes are grown by it and
#: manifold points live until the bodies are this far apart; a pile of slivers (the surface method's
#: fragments) then has many pairs that are near but not touching. 5 mm keeps contacts between the hulls
#: (1 mm margin each) and cuts the narrowphase by about a fifth.
CONTACT_BREAKING_THRESHOLD = 0.005
#: m; bodies whose boxes come this close to a removed body are woken (they may have rested on it)
WAKE_MARGIN = 0.02


def boxes_touch(lo_a, hi_a, lo_b, hi_b, margin: float = 0.0) -> np.ndarray:
    """(K, M) bool: whether box k of ``lo_a``/``hi_a`` (K, 3) overlaps box m of ``lo_b``/``hi_b`` (M, 3),
    each grown by ``margin`` (m)."""
    lo_a, hi_a = np.asarray(lo_a, dtype=np.float64) - margin, np.asarray(hi_a, dtype=np.float64) + margin
    return np.all((lo_a[:, None, :] <= np.asarray(hi_b)[None]) & (np.asarray(lo_b)[None] <= hi_a[:, None, :]), axis=2)


@contextlib.contextmanager
def _quiet_stdout():
    """File descriptor 1 silenced while pybullet's C code prints to it (``argv[0]=`` when connecting,
    ``b3Warning``s), which would pollute the CLI's one-line summaries."""
    import sys

    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # stdout replaced: nothing to silence
        yield
        return
    sys.stdout.flush()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def _connect_quietly() -> bullet_client.BulletClient:
    """A DIRECT client, connected with stdout silenced (:func:`_quiet_stdout`)."""
    with _quiet_stdout():
        return bullet_client.BulletClient(connection_mode=p.DIRECT)


def _without_pybullet_renderer(client) -> None:
    """Unload pybullet's built-in TinyRenderer plugin: we never ask pybullet for images (moderngl draws),
    and with it every new body gets a visual shape converted from its collider; a compound's collider
    file is parsed a second time for it (an island of 89 pieces: createMultiBody 5-8 -> 2 ms)."""
    uid = client.loadPlugin("tinyRendererPlugin")      # a plugin already loaded: its id
    if uid >= 0:
        client.unloadPlugin(uid)

def _changes(method):
    """Marks a :class:`Physics` method that changes what the next step does (a body added, removed, woken,
    moved, frozen, filtered): the physics system steps the next frame even where every body slept."""
    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        self.changed = True
        return method(self, *args, **kwargs)
    return wrapper


class Physics:
    """pybullet world in DIRECT mode: ground plane, hull and sphere bodies, one-pass state reads.

    Parameters
    ----------
    step : float
        Fixed time step (s); must equal the :class:`game.clock.FixedClock` step.
    gravity : bool
        Y-up gravity on (default) or off.
    solver_iterations : int
        pybullet ``numSolverIterations``.
    ground : bool
        Create the static ground plane at y = 0.
    rolling_friction : float
        Bullet rolling and spinning friction (m) of spheres (:meth:`add_sphere`).
    """

    def __init__(self, step: float = DEFAULT_STEP, gravity: bool = PhysicsSettings.gravity,
                 solver_iterations: int = PhysicsSettings.solver_iterations, ground: bool = True,
                 linear_damping: float = 0.0, angular_damping: float = 0.05, ground_friction: float = 0.8,
                 contact_breaking_threshold: float | None = CONTACT_BREAKING_THRESHOLD, maximal: bool = True,
                 rolling_friction: float = PhysicsSettings.rolling_friction):
        self.step_size = float(step)
        self.client = _connect_quietly()
        _without_pybullet_renderer(self.client)
        self._row_pools: dict[int, list] = {}
        self._tmpdir = None
        self._names = itertools.count()
        self.gravity = GRAVITY if gravity else (0.0, 0.0, 0.0)
        self.linear_damping = linear_damping
        self.angular_damping = angular_damping
        self.solver_iterations = int(solver_iterations)
        self.ground = bool(ground)
        self.ground_friction = float(ground_friction)
        self.rolling_friction = float(rolling_friction)
        self.contact_breaking_threshold = contact_breaking_threshold
        #: pybullet useMaximalCoordinates for hull bodies (:meth:`add_hull`, :meth:`add_hulls`): 1 makes each a
        #: btRigidBody, whose contacts take the plain sequential-impulse path; a link-less btMultiBody (0)
        #: costs about 4x more in the solver per contact (a 63-fragment pile: solver 3.2 -> 0.8 ms per step),
        #: though it is about 40 % cheaper to create. Spheres (projectiles) stay multibodies.
        self.maximal = int(bool(maximal))
        self.steps = 0
        #: True after a change a step has not seen yet (see _changes); the physics system runs no step while
        #: this is False and the last step left every body that is not frozen asleep (velocity exactly 0)
        self.changed = True
        self.resting = False
        #: body id -> (principal rotation xyzw, collision shape id)
        self._bodies: dict[int, tuple[np.ndarray | None, int]] = {}
        #: frozen body id -> (mass, inertia diagonal) to give back at thaw; their boxes, in freezing order
        self._frozen: dict[int, tuple[float, tuple]] = {}
        #: body id -> (group, mask) where not (DEFAULT_GROUP, ALL_MASK): what a thawed body gets back
        self._filters: dict[int, tuple[int, int]] = {}
        self._frozen_ids = np.empty(0, dtype=np.int64)
        self._frozen_lo = np.empty((0, 3))
        self._frozen_hi = np.empty((0, 3))
        self.ground_id = -1
        self._setup()

    def _setup(self) -> None:
        """Engine parameters, gravity and the ground plane (after connecting or resetSimulation)."""
        kw = {}
        if self.contact_breaking_threshold is not None:
            kw["contactBreakingThreshold"] = float(self.contact_breaking_threshold)
        self.client.setPhysicsEngineParameter(
            fixedTimeStep=self.step_size, numSolverIterations=self.solver_iterations, numSubSteps=0,
            deterministicOverlappingPairs=1, enableFileCaching=0, **kw,
        )
        self.client.setGravity(*self.gravity)
        self.ground_id = -1
        if self.ground:
            shape = self.client.createCollisionShape(p.GEOM_PLANE, planeNormal=[0.0, 1.0, 0.0])
            # maximal coordinates (a btRigidBody) like every other body: contacts between a rigid body
            # and a link-less btMultiBody take the multibody solver path, about 1.3x the cost at 1000 bodies
            self.ground_id = self.client.createMultiBody(0.0, shape, basePosition=[0.0, 0.0, 0.0],
                                                         useMaximalCoordinates=1)
            self.client.changeDynamics(self.ground_id, -1, lateralFriction=self.ground_friction, restitution=0.0)
            # pybullet leaves it in the default group; in the static one, frozen bodies (also static) and the
            # ground have no broadphase pair to visit every step
            self.client.setCollisionFilterGroupMask(self.ground_id, -1, STATIC_GROUP, ALL_MASK ^ STATIC_GROUP)

    @_changes
    def reset(self) -> None:
        """Empty the world: ``resetSimulation`` (which frees every body *and* collision shape; removing
        bodies one by one leaves their shapes allocated, about 4 KB each, and ``removeCollisionShape``
        on them only prints a b3Warning), then the same parameters, gravity and ground as at creation.
        Body ids start again from the ground's."""
        self._bodies.clear()
        self._filters.clear()
        self._forget_frozen(list(self._frozen))
        self.client.resetSimulation()
        self._setup()

    # -- bodies ---------------------------------------------------------------
    def _finish(self, body, mass, friction, restitution, inertia_diag=None, group=None, mask=None, sleep=True):
        kw = dict(lateralFriction=friction, restitution=restitution, linearDamping=self.linear_damping,
                  angularDamping=self.angular_damping)
        if inertia_diag is not None:
            kw["localInertiaDiagonal"] = [float(x) for x in inertia_diag]
        if sleep:
            kw["activationState"] = p.ACTIVATION_STATE_ENABLE_SLEEPING
        self.client.changeDynamics(body, -1, **kw)
        if group is not None:
            self._set_filter(body, int(group), int(ALL_MASK if mask is None else mask))

    def add_hull(self, hull_vertices, mass: float, inertia=None, position=(0, 0, 0), orientation=(0, 0, 0, 1),
                 linear_velocity=(0, 0, 0), angular_velocity=(0, 0, 0), friction: float = 0.6,
                 restitution: float = 0.05, group: int | None = None, mask: int | None = None) -> int:
        """A convex-hull body; ``hull_vertices`` (H, 3) in the body frame (COM at origin).

        ``hull_vertices`` may also be a list of (H_i, 3) arrays: the collider is
        then the compound of their convex hulls (for non-convex fragments).
        ``inertia`` is the (3, 3) tensor about the COM in the body frame (kg m^2;
        None: pybullet's own estimate from the hull's box); ``mass`` 0 makes a
        static body. ``group``/``mask`` are set before any step, so the
        broadphase never pairs the body under another filter. One body of
        :meth:`add_hulls`, so every body, fragment or not, is created the same
        way (``useMaximalCoordinates`` = :attr:`maximal`).
        """
        pieces = list(hull_vertices) if isinstance(hull_vertices, (list, tuple)) else hull_vertices
        return self.add_hulls([pieces], [mass], None if inertia is None else [inertia], [position], orientation,
                              [linear_velocity], angular_velocity, friction, restitution, group, mask)[0]

    @_changes
    def add_hulls(self, pieces, masses, inertias, positions, orientation=(0, 0, 0, 1), linear_velocities=None,
                  angular_velocity=(0, 0, 0), friction: float = 0.6, restitution: float = 0.05,
                  group: int | None = None, mask: int | None = None, shapes=None) -> list[int]:
        """Many bodies at once (the fragments of one break): :meth:`add_hull` semantics per body.

        ``pieces[i]``: an (H, 3) array (one convex hull) or a list of them (a
        compound), body frame. ``masses`` (M,), ``inertias`` (M, 3, 3) (or None:
        pybullet's estimate from each collider's bounding box),
        ``positions`` (M, 3); one ``orientation`` and ``angular_velocity`` for
        all, ``linear_velocities`` (M, 3). Principal frames, their quaternions,
        the bodies' orientations and the rotated hull points are computed for
        all bodies in one numpy pass; what is left per body is the pybullet
        calls. Bodies are created with ``useMaximalCoordinates`` = :attr:`maximal`.
        Cost: about 0.12 ms per body, nearly all of it inside ``createMultiBody``
        (pybullet serialises every new body and parses it again on the client).
        ``shapes`` (M,), optional: per body a collision shape made beforehand by
        :meth:`compound_shape` from the same pieces, mass and inertia (or None: made here).
        """
        m = len(pieces)
        if m == 0:
            return []
        masses = np.asarray(masses, dtype=np.float64).reshape(m)
        estimate = inertias is None
        positions = np.asarray(positions, dtype=np.float64).reshape(m, 3)
        lin = np.zeros((m, 3)) if linear_velocities is None else np.asarray(linear_velocities, np.float64).reshape(m, 3)
        ang = [float(x) for x in np.asarray(angular_velocity, dtype=np.float64).reshape(3)]
        orn = np.asarray(orientation, dtype=np.float64).reshape(4)
        rotate, quats, diags, per_body, single = _principal_pieces(pieces, masses, inertias)
        orns = np.broadcast_to(orn, (m, 4)).copy()
        if rotate.any():
            orns[rotate] = quat_mul(orn[None, :], quats[rotate])
        made = [None] * m if shapes is None else list(shapes)
        c = self.client
        kw_dyn = dict(lateralFriction=friction, restitution=restitution, linearDamping=self.linear_damping,
                      angularDamping=self.angular_damping, activationState=p.ACTIVATION_STATE_ENABLE_SLEEPING)
        pos_l = positions.tolist()
        orn_l = orns.tolist()
        lin_l = lin.tolist()
        moving = np.any(lin != 0.0, axis=1).tolist()
        spin = any(x != 0.0 for x in ang)
        diag_l = diags.tolist()
        mass_l = masses.tolist()
        grp = None if group is None else (int(group), int(ALL_MASK if mask is None else mask))
        maximal = self.maximal
        # bound once: every attribute access on a BulletClient builds a new functools.partial
        create_shape, create_body = c.createCollisionShape, c.createMultiBody
        change, set_filter, set_velocity = c.changeDynamics, c.setCollisionFilterGroupMask, c.resetBaseVelocity
        out = []
        for i in range(m):
            plist = per_body[i]
            path = None
            if made[i] is not None:
                shape = int(made[i])
            elif single[i]:
                shape = create_shape(p.GEOM_MESH, vertices=self._vertex_rows(plist[0]))
            else:
                shape, path = self._compound_shape(plist)
            mass = mass_l[i]
            try:
                body = create_body(mass, shape, basePosition=pos_l[i], baseOrientation=orn_l[i],
                                   useMaximalCoordinates=maximal)
            finally:
                if path is not None:
                    os.remove(path)
            self._bodies[body] = (quats[i] if rotate[i] else None, shape)
            if mass > 0 and not estimate:
                # mass again: for a maximal-coordinates body, localInertiaDiagonal alone resets its mass to 0
                change(body, -1, mass=mass, localInertiaDiagonal=diag_l[i], **kw_dyn)
            else:
                change(body, -1, **kw_dyn)
            if grp is not None:
                set_filter(body, -1, grp[0], grp[1])
                self._note_filter(body, grp[0], grp[1])
            if mass > 0 and (moving[i] or spin):   # a new body is at rest: skip the call when it stays so
                set_velocity(body, lin_l[i], ang)
            out.append(body)
        return out

    def compound_file(self, pieces, mass: float, inertia) -> str:
        """First half of a compound collision shape made ahead of its body: the Wavefront file of
        ``pieces`` (list of (H_i, 3) hulls, body frame) in the principal frame :meth:`add_hulls` gives a
        body of this ``mass`` and ``inertia`` (3, 3). :meth:`compound_shape` makes the shape from it, in
        this frame or a later one; :meth:`discard_compound` deletes a file no shape was made from.

        Why in halves: a big island's collider (89 pieces, 2,072 points) took 12-17 ms at load 3, half of it
        writing the file and half pybullet reading it, and a break's budget is 4 ms a frame."""
        pieces = [np.asarray(h, dtype=np.float64).reshape(-1, 3) for h in pieces]
        if len(pieces) < 2:
            raise ValueError(f"a compound needs 2 or more pieces, got {len(pieces)}")
        _, _, _, per_body, _ = _principal_pieces([pieces], np.array([float(mass)]),
                                                 None if inertia is None else [inertia])
        return self._write_compound(per_body[0])

    def compound_shape(self, path: str, frame_position=None, frame_orientation=None) -> int:
        """The collision shape of a :meth:`compound_file` (the file is deleted), to pass in :meth:`add_hulls`'
        ``shapes``; ``frame_position`` / ``frame_orientation`` (x y z w): the shape's collision frame. The
        file can go at once: without pybullet's renderer (:func:`_without_pybullet_renderer`) nothing reads
        it again."""
        kw = {} if frame_position is None else dict(collisionFramePosition=[float(x) for x in frame_position],
                                                    collisionFrameOrientation=[float(x) for x in frame_orientation])
        try:
            return self.client.createCollisionShape(p.GEOM_MESH, fileName=path, **kw)
        finally:
            self.discard_compound(path)

    def compound_shape_from_text(self, text: str, mass: float, inertia, center) -> int:
        """A compound collision shape from Wavefront text in the *parent's* frame (:func:`game.colliders.obj_chunks`
        of a break's fragments, joined for an island's members): the body of ``mass`` and ``inertia``
        (3, 3) centred at ``center`` (3,) of that frame gets the same collider as from :meth:`add_hulls`,
        its points moved into the body's principal frame by pybullet (the shape's collision frame) instead
        of rewritten here. Pass it in :meth:`add_hulls`' ``shapes``."""
        rotate, vecs, _, _ = _principal_frames(np.array([float(mass)]), None if inertia is None else [inertia])
        rt = vecs[0].T if rotate[0] else np.eye(3)           # parent axes -> principal axes
        path = self._new_compound_path()
        with open(path, "w") as fh:
            fh.write(text)
        return self.compound_shape(path, -rt @ np.asarray(center, dtype=np.float64).reshape(3),
                                   matrices_to_quats(rt[None])[0])

    def free_shape(self, shape: int) -> None:
        """Free a collision shape made by :meth:`compound_shape` that no body took."""
        with _quiet_stdout():             # pybullet frees it with a b3Warning ("TODO: dealloc") on stdout
            self.client.removeCollisionShape(int(shape))

    @staticmethod
    def discard_compound(path: str | None) -> None:
        """Delete a :meth:`compound_file` (None and a file already gone are ignored)."""
        if path is not None and os.path.exists(path):
            os.remove(path)

    def _compound_shape(self, pieces) -> tuple[int, str]:
        """Compound of convex hulls: ``(collision shape id, path of its Wavefront file)``; the caller
        deletes the file once the body exists. pybullet builds a compound from a file with one object
        per hull (createCollisionShapeArray takes no vertex lists)."""
        path = self._write_compound(pieces)
        try:
            return self.client.createCollisionShape(p.GEOM_MESH, fileName=path), path
        except Exception:
            os.remove(path)
            raise

    def _write_compound(self, pieces) -> str:
        """The Wavefront file of a compound, one object per hull (:func:`game.colliders.obj_chunks`), in a
        private temp folder (RAM-backed where /dev/shm exists). File caching is off (enableFileCaching=0),
        so names never alias."""
        path = self._new_compound_path()
        with open(path, "w") as fh:
            fh.write(obj_chunks([list(pieces)], np.zeros((1, 3)))[0])
        return path

    def _new_compound_path(self) -> str:
        if self._tmpdir is None:
            base = "/dev/shm" if os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK) else None
            self._tmpdir = tempfile.mkdtemp(prefix="shatter-hulls-", dir=base)
        return os.path.join(self._tmpdir, f"c{next(self._names)}.obj")

    @_changes
    def add_sphere(self, radius: float, mass: float, position=(0, 0, 0), velocity=(0, 0, 0), friction: float = 0.6,
                   restitution: float = 0.1, angular_velocity=(0, 0, 0)) -> int:
        shape = self.client.createCollisionShape(p.GEOM_SPHERE, radius=float(radius))
        body = self.client.createMultiBody(float(mass), shape, basePosition=[float(x) for x in position])
        self._bodies[body] = (None, shape)
        inertia = 0.4 * mass * radius * radius
        self._finish(body, mass, friction, restitution, (inertia,) * 3 if mass > 0 else None)
        self.client.changeDynamics(body, -1, rollingFriction=self.rolling_friction,
                                   spinningFriction=self.rolling_friction)
        if mass > 0:
            self.client.resetBaseVelocity(body, [float(x) for x in velocity], [float(x) for x in angular_velocity])
        return body

    @_changes
    def remove(self, body: int, wake: bool = True) -> None:
        """Remove a body (unknown ids are ignored).

        ``wake``: first wake every body whose bounding box touches this one's
        (grown by :data:`WAKE_MARGIN`). Bullet does not do it: a sleeping body
        resting on a removed one would otherwise stay where it was, in the air.
        """
        rec = self._bodies.pop(int(body), None)
        if rec is None:
            return
        self._forget_frozen([int(body)])
        self._filters.pop(int(body), None)
        if wake:
            lo, hi = self.client.getAABB(int(body))
            near = self.client.getOverlappingObjects([x - WAKE_MARGIN for x in lo], [x + WAKE_MARGIN for x in hi])
            near = [other for other, _link in near or () if other != body and other in self._bodies]
            self.thaw([b for b in near if b in self._frozen])
            for other in near:
                self.client.changeDynamics(other, -1, activationState=p.ACTIVATION_STATE_WAKE_UP)
        # pybullet frees the body's collision shape with it (removeCollisionShape
        # afterwards only warns "it is used"; bullet3 issue #4326).
        self.client.removeBody(int(body))

    # -- parking, sleeping ------------------------------------------------------
    @_changes
    def park(self, body_ids) -> None:
        """Hold bodies out of the simulation: no collisions (group and mask 0), asleep (not integrated).

        A break's fragments wait like this, at their place inside the intact
        object, until :meth:`unpark` lets them replace it in one step.
        """
        c = self.client
        for b in body_ids:
            c.setCollisionFilterGroupMask(int(b), -1, 0, 0)
            c.changeDynamics(int(b), -1, activationState=p.ACTIVATION_STATE_SLEEP)
            self._note_filter(int(b), 0, 0)

    @_changes
    def unpark(self, body_ids, positions, orientation, linear_velocities, angular_velocity,
               group: int = DEFAULT_GROUP, mask: int = ALL_MASK) -> None:
        """Parked bodies enter the simulation at these poses and velocities, awake, under ``group``/``mask``.

        ``positions`` (K, 3) of the centres of mass, one body-frame ``orientation``
        (x, y, z, w) and ``angular_velocity`` (3,) for all, ``linear_velocities`` (K, 3).
        """
        ids = [int(b) for b in body_ids]
        if not ids:
            return
        c = self.client
        q = np.asarray(orientation, dtype=np.float64).reshape(1, 4)
        principal = [self._bodies.get(b, (None, 0))[0] for b in ids]
        orns = np.repeat(q, len(ids), axis=0)
        rows = [i for i, r in enumerate(principal) if r is not None]
        if rows:
            orns[rows] = quat_mul(orns[rows], np.array([principal[i] for i in rows]))
        ang = [float(x) for x in np.asarray(angular_velocity, dtype=np.float64).reshape(3)]
        pos_l = np.asarray(positions, dtype=np.float64).reshape(-1, 3).tolist()
        lin_l = np.asarray(linear_velocities, dtype=np.float64).reshape(-1, 3).tolist()
        reset_pose, reset_vel = c.resetBasePositionAndOrientation, c.resetBaseVelocity
        set_filter, change = c.setCollisionFilterGroupMask, c.changeDynamics
        for b, pos, orn, lin in zip(ids, pos_l, orns.tolist(), lin_l):
            reset_pose(b, pos, orn)
            set_filter(b, -1, int(group), int(mask))
            change(b, -1, activationState=p.ACTIVATION_STATE_WAKE_UP)
            reset_vel(b, lin, ang)
            self._note_filter(b, int(group), int(mask))

    @_changes
    def set_velocity(self, body: int, linear, angular) -> None:
        """Set one body's linear and angular velocity (world, m/s and rad/s); a frozen body is thawed first."""
        if int(body) in self._frozen:
            self.thaw([int(body)])
        self.client.resetBaseVelocity(int(body), [float(x) for x in np.asarray(linear).reshape(3)],
                                      [float(x) for x in np.asarray(angular).reshape(3)])

    @_changes
    def sleep(self, body_ids) -> None:
        """Put bodies to Bullet's sleep now; Bullet wakes them (their whole island) when an awake body touches one."""
        change = self.client.changeDynamics
        for b in body_ids:
            change(int(b), -1, activationState=p.ACTIVATION_STATE_SLEEP)

    @_changes
    def freeze(self, body_ids) -> None:
        """Make settled dynamic bodies static (mass 0, at rest) where they are, until :meth:`thaw`.

        Unlike Bullet's sleep this holds for each body alone: a frozen body joins
        no simulation island, so its neighbours moving neither wake it nor keep
        it in the solver. Nothing thaws it by itself: game/systems/wake.py thaws
        what a moving body is about to touch, :meth:`remove` what rested on the
        removed body, :meth:`set_velocity` the body it moves.
        """
        c = self.client
        ids = [int(b) for b in body_ids if int(b) in self._bodies and int(b) not in self._frozen]
        if not ids:
            return
        zero = [0.0, 0.0, 0.0]
        for b in ids:
            info = c.getDynamicsInfo(b, -1)
            self._frozen[b] = (float(info[0]), tuple(info[2]))
            # asleep as well: pairs of frozen bodies then skip the narrowphase (Bullet collides a pair
            # only while one of the two is active); a static body is never woken by Bullet itself
            c.changeDynamics(b, -1, mass=0.0, activationState=p.ACTIVATION_STATE_SLEEP)
            c.resetBaseVelocity(b, zero, zero)
            c.setCollisionFilterGroupMask(b, -1, *self._frozen_filter(*self._filter_of(b)))
        lo, hi = self.aabbs(ids)
        self._frozen_ids = np.concatenate([self._frozen_ids, np.array(ids, dtype=np.int64)])
        self._frozen_lo = np.concatenate([self._frozen_lo, lo])
        self._frozen_hi = np.concatenate([self._frozen_hi, hi])

    @_changes
    def thaw(self, body_ids) -> None:
        """Give frozen bodies their mass and inertia back, awake and at rest (others are ignored)."""
        c = self.client
        ids = [int(b) for b in body_ids if int(b) in self._frozen]
        for b in ids:
            mass, diag = self._frozen[b]
            c.changeDynamics(b, -1, mass=mass, localInertiaDiagonal=list(diag),
                             activationState=p.ACTIVATION_STATE_WAKE_UP)
            c.setCollisionFilterGroupMask(b, -1, *self._filter_of(b))
        self._forget_frozen(ids)

    def _forget_frozen(self, ids) -> None:
        gone = [b for b in ids if self._frozen.pop(b, None) is not None]
        if gone:
            keep = ~np.isin(self._frozen_ids, gone)
            self._frozen_ids, self._frozen_lo, self._frozen_hi = \
                self._frozen_ids[keep], self._frozen_lo[keep], self._frozen_hi[keep]

    def unfrozen_ids(self) -> list[int]:
        """The ids of the bodies that are not frozen, ascending (static ones included)."""
        return sorted(self._bodies.keys() - self._frozen.keys())

    def is_frozen(self, body: int) -> bool:
        return int(body) in self._frozen

    @property
    def frozen_count(self) -> int:
        return len(self._frozen)

    def frozen_touching(self, lo, hi, above=None) -> list[int]:
        """The frozen bodies whose boxes overlap any of the boxes ``lo``/``hi`` (K, 3) each.

        ``above`` (K,) bool, optional: where False, box k only counts frozen bodies whose box centre lies
        above its own (those that may rest on it); where True (or without ``above``), all it overlaps."""
        if not len(self._frozen_ids) or not len(lo):
            return []
        lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
        hit = boxes_touch(lo, hi, self._frozen_lo, self._frozen_hi)
        if above is not None:
            over = (self._frozen_lo[None, :, 1] + self._frozen_hi[None, :, 1]) > (lo[:, None, 1] + hi[:, None, 1])
            hit &= np.asarray(above, dtype=bool)[:, None] | over
        return self._frozen_ids[hit.any(axis=0)].tolist()

    def ray_test(self, start, end) -> tuple[int, np.ndarray] | None:
        """The first body on the segment ``start`` -> ``end``: ``(body id, hit point)``, or None."""
        hit = self.client.rayTest([float(x) for x in start], [float(x) for x in end])[0]
        if hit[0] < 0:
            return None
        return int(hit[0]), np.asarray(hit[3], dtype=np.float64)

    @_changes
    def set_filter(self, body: int, group: int, mask: int) -> None:
        """A body's collision filter; a frozen body keeps it for its thaw (frozen, it has its frozen form)."""
        self._set_filter(int(body), int(group), int(mask))

    def _filter_of(self, body: int) -> tuple[int, int]:
        return self._filters.get(body, (DEFAULT_GROUP, ALL_MASK))

    def _note_filter(self, body: int, group: int, mask: int) -> None:
        if group == DEFAULT_GROUP and mask == ALL_MASK:
            self._filters.pop(body, None)
        else:
            self._filters[body] = (group, mask)

    def _set_filter(self, body: int, group: int, mask: int) -> None:
        self._note_filter(body, group, mask)
        if body in self._frozen:
            group, mask = self._frozen_filter(group, mask)
        self.client.setCollisionFilterGroupMask(body, -1, group, mask)

    @staticmethod
    def _frozen_filter(group: int, mask: int) -> tuple[int, int]:
        """A frozen body's filter. One with the default filter joins the ground in Bullet's static group, so
        the broadphase has no pair of two frozen bodies (or of one and the ground) for Bullet to visit every
        step. pybullet tests filters with an OR (a pair collides if either body's group is in the other's
        mask), so a ghost (game/systems/ghosts.py) keeps its own filter: in the static group it would
        collide with the siblings it must ignore."""
        if group == DEFAULT_GROUP and mask == ALL_MASK:
            return STATIC_GROUP, ALL_MASK ^ STATIC_GROUP
        return group, mask

    @staticmethod
    def ghost_filter(bit: int) -> tuple[int, int]:
        """``(group, mask)`` under which the bodies of ghost bit ``bit`` (one of :data:`GHOST_BITS`)
        ignore each other and still collide with everything else."""
        group = 1 << int(bit)
        return group, ALL_MASK ^ group

    def restore_filter(self, body: int) -> None:
        """Give a (ghost) body the normal filter back: it collides with everything."""
        self.set_filter(body, DEFAULT_GROUP, ALL_MASK)

    def _vertex_rows(self, points) -> list:
        """``points`` (H, 3) as the list of [x, y, z] rows pybullet wants, in reused list objects.

        Why: pybullet's createCollisionShape(vertices=...) keeps a reference to every
        row sequence it is given and never releases it (about 4.9 KB of Python objects
        per collider of 30 points, measured). Rows that are the same objects every
        call, refilled in place, turn that leak into a refcount that costs nothing.
        """
        pts = np.asarray(points, dtype=np.float64).tolist()
        rows = self._row_pools.get(len(pts))
        if rows is None:
            rows = self._row_pools[len(pts)] = [[0.0, 0.0, 0.0] for _ in pts]
        for row, v in zip(rows, pts):
            row[:] = v
        return rows

    def body_count(self) -> int:
        """All pybullet bodies, the ground plane included."""
        return self.client.getNumBodies()

    def dynamic_count(self) -> int:
        return len(self._bodies)

    # -- stepping and reading ----------------------------------------------------
    def step(self) -> None:
        self.client.stepSimulation()
        self.steps += 1
        self.changed = False

    def skip(self, steps: int) -> None:
        """Count ``steps`` steps without running them: for a world with no dynamic body that is not frozen or
        parked, where a step changes nothing."""
        self.steps += int(steps)

    def read_states(self, body_ids) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Positions (K,3), orientations xyzw (K,4), linear (K,3) and angular (K,3) velocities in one pass.

        Orientations are those of the body frame (principal-axes rotations undone).
        """
        ids = list(body_ids)
        k = len(ids)
        if k == 0:
            return np.empty((0, 3)), np.empty((0, 4)), np.empty((0, 3)), np.empty((0, 3))
        # two pybullet calls per body are the floor (no batch query exists, ~1.2 us each); the
        # tuples are gathered first and converted with one numpy call per array
        po = list(map(self.client.getBasePositionAndOrientation, ids))
        vv = list(map(self.client.getBaseVelocity, ids))
        pos = np.array([t[0] for t in po], dtype=np.float64)
        orn = np.array([t[1] for t in po], dtype=np.float64)
        lin = np.array([t[0] for t in vv], dtype=np.float64)
        ang = np.array([t[1] for t in vv], dtype=np.float64)
        recs = list(map(self._bodies.get, ids))
        fix_rows = [i for i, r in enumerate(recs) if r is not None and r[0] is not None]
        fix_q = [recs[i][0] for i in fix_rows]
        if fix_rows:
            rows = np.array(fix_rows)
            orn[rows] = quat_mul(orn[rows], quat_conj(np.array(fix_q)))
        return pos, orn, lin, ang

    def contacts(self, min_impulse: float = 0.0, bodies=None) -> list[tuple]:
        """Contacts of the last step: ``(bodyA, bodyB, position, normal, impulse)``.

        ``position`` is the midpoint of the two witness points, ``normal`` points
        from B to A, ``impulse`` is the normal impulse over the step (N s).
        ``bodies``: keep only contacts touching one of these ids.
        """
        dt = self.step_size
        out = []
        for c in self.client.getContactPoints():
            imp = c[9] * dt
            if imp <= min_impulse:
                continue
            a, b = c[1], c[2]
            if bodies is not None and a not in bodies and b not in bodies:
                continue
            pa, pb = c[5], c[6]
            out.append((a, b, np.array([(pa[0] + pb[0]) * 0.5, (pa[1] + pb[1]) * 0.5, (pa[2] + pb[2]) * 0.5]),
                        np.array(c[7]), imp))
        return out

    def touching(self, body_ids, among) -> set[int]:
        """The ids in ``among`` of the bodies in contact with any of ``body_ids`` (a contact point of the
        last step, within the contact breaking threshold). A sleeping pair keeps its contact points, so a
        resting pile's contacts are seen too. Bounding boxes first (grown by :data:`WAKE_MARGIN`), then one
        pybullet call per body of ``body_ids`` whose box meets one of ``among``'s: each call walks every
        contact manifold of the world (~0.07 ms with a settled pile), too much for every intact object."""
        ids, cand = [int(b) for b in body_ids], [int(b) for b in among]
        if not ids or not cand:
            return set()
        lo, hi = self.aabbs(ids)
        clo, chi = self.aabbs(cand)
        near = boxes_touch(lo, hi, clo, chi, WAKE_MARGIN)              # (len(ids), len(cand))
        want = {cand[j] for j in np.flatnonzero(near.any(axis=0)).tolist()}
        out: set[int] = set()
        for i in np.flatnonzero(near.any(axis=1)).tolist():
            for c in self.client.getContactPoints(bodyA=ids[i]):
                out.add(c[2])                                          # pybullet puts the asked-for body first
        return out & want

    def closest_distance(self, a: int, b: int, within: float = 0.0) -> float | None:
        """Smallest signed distance between two bodies if below ``within`` (negative = overlap), else None."""
        pts = self.client.getClosestPoints(int(a), int(b), float(within))
        if not pts:
            return None
        return min(q[8] for q in pts)

    def aabbs(self, body_ids) -> tuple[np.ndarray, np.ndarray]:
        ids = list(body_ids)
        lo = np.empty((len(ids), 3))
        hi = np.empty((len(ids), 3))
        for i, b in enumerate(ids):
            lo[i], hi[i] = self.client.getAABB(int(b))
        return lo, hi

    def box_overlaps(self, body_ids) -> np.ndarray:
        """(K, K) bool: whether the bodies' bounding boxes (pybullet's AABBs) overlap; True on the diagonal."""
        lo, hi = self.aabbs(body_ids)
        return boxes_touch(lo, hi, lo, hi)

    def penetrating(self, a: int, b: int) -> bool:
        """Whether two bodies' colliders interpenetrate now (closest distance below 0)."""
        dist = self.closest_distance(a, b, 0.0)
        return dist is not None and dist < 0.0

    def release(self) -> None:
        """Disconnect the client (idempotent)."""
        if getattr(self, "client", None) is not None:
            try:
                self.client.disconnect()
            except Exception:
                pass
            self.client = None
            self._bodies.clear()
        if getattr(self, "_tmpdir", None):
            try:
                os.rmdir(self._tmpdir)
            except OSError:
                pass
            self._tmpdir = None


def _principal_frames(masses: np.ndarray, inertias):
    """Bodies' principal frames: ``rotate`` (M,) bool (the body frame is turned to its principal axes:
    dynamic, and the inertia not diagonal already), ``vecs`` (M, 3, 3) those axes as columns,
    ``quats`` (M, 4) x y z w of them, ``diags`` (M, 3) principal moments. ``inertias`` (M, 3, 3) or
    None (pybullet's estimate: no rotation)."""
    m = len(masses)
    inertias = np.tile(np.eye(3), (m, 1, 1)) if inertias is None else np.asarray(inertias, np.float64).reshape(m, 3, 3)
    sym = 0.5 * (inertias + np.swapaxes(inertias, 1, 2))
    vals, vecs = np.linalg.eigh(sym)
    flip = np.linalg.det(vecs) < 0
    vecs[flip, :, 2] *= -1.0
    diag_in = np.einsum("nii->ni", sym)
    off = np.abs(sym - diag_in[:, :, None] * np.eye(3)).max(axis=(1, 2))
    already = off <= 1e-9 * np.maximum(np.abs(diag_in).max(axis=1), 1e-300)
    quats = matrices_to_quats(vecs)
    rotate = (masses > 0) & ~already & (np.abs(quats[:, 3]) < 1.0 - 1e-15)
    diags = np.maximum(np.where(already[:, None], diag_in, vals), 1e-12)
    return rotate, vecs, quats, diags


def _principal_pieces(pieces, masses: np.ndarray, inertias):
    """Bodies' principal frames and their collider points rotated into them (one numpy pass for all).

    ``pieces`` (M,): per body an (H, 3) hull or a list of them; ``masses`` (M,); ``inertias`` (M, 3, 3)
    or None (pybullet's estimate: no rotation). Returns ``rotate`` (M,) bool (the body frame is turned
    to its principal axes), ``quats`` (M, 4) x y z w of those axes, ``diags`` (M, 3) principal moments,
    ``per_body`` (M,) lists of (H_i, 3) points in the principal frame, ``single`` (M,) bool (one hull).
    """
    m = len(pieces)
    rotate, vecs, quats, diags = _principal_frames(masses, inertias)
    # every piece of every body in one matmul: body -> principal is v @ Rp (principal axes as columns)
    flat, owner, single = [], [], []
    for i, pc in enumerate(pieces):
        if isinstance(pc, (list, tuple)):
            single.append(len(pc) == 1)
            for h in pc:
                flat.append(np.asarray(h, dtype=np.float64).reshape(-1, 3))
                owner.append(i)
        else:
            single.append(True)
            flat.append(np.asarray(pc, dtype=np.float64).reshape(-1, 3))
            owner.append(i)
    counts = np.array([len(h) for h in flat])
    pts = np.concatenate(flat)
    own = np.repeat(np.array(owner), counts)
    rot = np.where(rotate[:, None, None], vecs, np.eye(3))
    pts = np.einsum("nj,njk->nk", pts, rot[own])
    split = np.split(pts, np.cumsum(counts)[:-1])
    per_body: list[list] = [[] for _ in range(m)]
    for k, i in enumerate(owner):
        per_body[i].append(split[k])
    return rotate, quats, diags, per_body, single

