"""Components: plain dataclasses, data only, no logic.

Frames: ``Transform`` is the pose of the body's centre of mass in world space
(metres, Y up); ``Shape`` geometry is expressed in that same body frame.
Quaternions are (x, y, z, w), as pybullet uses them.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from .render.settings import DEFAULTS as RENDER_DEFAULTS


def _zeros3():
    return np.zeros(3)


def _identity_quat():
    return np.array([0.0, 0.0, 0.0, 1.0])


@dataclass
class Transform:
    position: np.ndarray = field(default_factory=_zeros3)
    orientation: np.ndarray = field(default_factory=_identity_quat)
    #: Pose at the previous physics step, for render interpolation.
    prev_position: np.ndarray = field(default_factory=_zeros3)
    prev_orientation: np.ndarray = field(default_factory=_identity_quat)


@dataclass
class Velocity:
    linear: np.ndarray = field(default_factory=_zeros3)
    angular: np.ndarray = field(default_factory=_zeros3)


@dataclass
class Shape:
    """Geometry of an entity in its body frame (centre of mass at the origin).

    ``vertices``/``faces`` are the geometry; ``mesh`` is the same as a
    trimesh object, built on first use by :func:`game.scene.shape_mesh`
    (a break's fragments are spawned without one: 50 us a trimesh, 5 ms for
    100 fragments, for an object only a second break reads).
    """

    vertices: np.ndarray                     # (V, 3) float64
    faces: np.ndarray                        # (F, 3) int64, outward winding
    interior: np.ndarray | None = None      # (F,) bool per face, None = all exterior
    uv: np.ndarray | None = None            # (V, 2)
    hull_vertices: np.ndarray | None = None  # (H, 3) collider hull in the body frame
    kind: str = "mesh"                       # cube | cylinder | sphere | mesh | fragment
    color: tuple = RENDER_DEFAULTS.body_color
    mesh: trimesh.Trimesh | None = None      # cache of vertices/faces as a trimesh (see above)


@dataclass
class RigidBody:
    body_id: int = -1          # pybullet unique id
    mass: float = 0.0          # kg, 0 = static
    density: float = 500.0     # kg/m^3
    friction: float = 0.6
    restitution: float = 0.05


@dataclass
class RenderMesh:
    handle: int = -1           # renderer's batch slot
    triangles: int = 0
    vertices: int = 0
    casts_shadow: bool = True


@dataclass
class Destructible:
    seeds: int = 50
    method: str = "surface"    # surface | volume
    threshold: float = 5.0     # contact impulse in N s that breaks it
    density: float = 500.0
    rebreak: bool = False      # fragments may break again
    max_depth: int = 1         # how many generations of breaking are allowed
    min_volume: float = 1e-4   # fragments smaller than this (m^3) never break again
    radius: float | None = None  # volume method: localised breaking radius
    depth: int = 0             # generation of this object (0 = original)
    support: str = "graph"     # graph: bonded fragments stay one body (game/support.py) | none: every fragment free
    damage_radius: float = 0.5   # m; an impact up to damage_impulse damages bonds this far from its point, falling off to 0
    bond_strength: float = 100.0  # N s per m^2 of shared face: a bond breaks when its damage exceeds this x area
    damage_impulse: float = 200.0  # N s: a harder hit damages bonds beyond damage_radius, as (J / this)^(1/3)
    repaired: bool = False     # the mesh is the library's solid of a file not closed as given (game/populate.py):
                               # the surface method checks that its fans tile it (fracture_mesh(repaired=True))
    baked: str | None = None   # a GLB of baked fragments (shatter bake): the break runs no fracture ...
    baked_plan: object = None  # ... but this game.break_plan.BreakPlan, made when the object was spawned


@dataclass
class Island:
    """A body made of bonded fragments (game/support.py): what it needs to split again without a fracture.

    Per member ``k`` (K members), in the island's body frame (centre of mass at the origin):
    ``vertices[k]`` (V_k, 3) relative to the member's own centre, ``faces[k]`` (F_k, 3),
    ``interior[k]`` (F_k,) bool or None, ``uv[k]`` (V_k, 2) or None, ``hulls[k]`` (H_k, 3) and
    ``pieces[k]`` (a convex piece or a list of them) relative to the member's centre.
    Bonds (B of them) join members ``pairs`` (B, 2); ``health`` (B,) is the impulse (N s) each can
    still take; ``centroids`` (B, 3) where they are.
    """

    vertices: list
    faces: list
    interior: list
    uv: list
    hulls: list
    pieces: list
    volumes: np.ndarray           # (K,)
    centers: np.ndarray           # (K, 3) member centres of mass
    inertia: np.ndarray           # (K, 3, 3) unit-density inertia about each member's centre
    anchored: np.ndarray          # (K,) bool: touches the ground or a static body (static parents only)
    pairs: np.ndarray             # (B, 2) int
    area: np.ndarray              # (B,) m^2
    centroids: np.ndarray         # (B, 3)
    lo: np.ndarray                # (B, 3) box of each bond's shared faces
    hi: np.ndarray                # (B, 3)
    health: np.ndarray            # (B,) N s
    source: np.ndarray | None = None  # (K,) int: each member's index among the fragments of the fracture
    static: bool = False          # held by its anchors (mass 0)
    method: str = "volume"
    seeds: int = 0
    partner: list | None = None   # per member (F_k,) int: the member covering each face (-1: none)


@dataclass
class FragmentOf:
    """Marks an entity as a fragment produced by a break."""

    parent: int
    break_id: int
    born_time: float           # simulated seconds
    rest_time: float = 0.0     # seconds spent (nearly) at rest
    index: int = -1            # its index among the fragments of the fracture (-1: an island of several)


@dataclass
class BreakGrace:
    """Contacts before ``until`` (simulated s) never break the entity: its spawn is still settling."""

    until: float


@dataclass
class Projectile:
    radius: float = 0.1
    mass: float = 2.0
    born_time: float = 0.0


@dataclass
class Name:
    value: str = ""
