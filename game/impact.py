"""Local momentum transfer: the projectile's impulse goes into the pieces it hits.

Bullet resolves the impact step against the intact object, all of its mass,
so a 2 kg ball stops dead on a 772 kg cylinder and every fragment then moves
with the cylinder's tiny rigid velocity. At the swap (game/break_jobs.py)
the game undoes that: the object's velocity before the hit is restored
(its observed contact impulse ``J`` taken back out, linear part), the
projectile gets its velocity before the hit back, and the collision is
resolved again, explicitly, against the pieces the projectile meets. The
engine then passes the momentum on from piece to piece through their contacts.

The impulse model (per body: a free fragment or an island)
    *The struck set.* The projectile's path (from the contact, back along
    ``n``, the direction of ``J``) is cast against the fragments' triangles:
    the first fragment it enters is the one struck (:func:`first_hit`). Its
    body, every body whose surface lies within ``CONTACT_M`` of the contact
    (a seam), and then the next bodies by distance from the contact (of their
    surface: a long wedge that reaches the contact is near), form the set
    ``S`` until their mass reaches ``min_mass_ratio`` times the projectile's:
    a ball driven through a sliver meets what lies behind it in the same step.
    If the struck body is static (an anchored island) nothing changes: it
    takes the hit as the ground would, as the engine already resolved it.
    *The collision.* ``S`` (mass ``M``) is hit centrally along ``n`` by the
    projectile (mass ``m_p``, normal speed ``u`` relative to the object before
    the hit) with restitution ``e``: ``J' = (1 + e) m_p M / (m_p + M) u``, and
    the projectile leaves with ``v_p - J' / m_p n``.
    *Ejecta.* The collision dissipates ``dE = (1 - e^2) m_p M u^2 / (2 (m_p +
    M))``; the share ``ejecta_share`` of it throws the other free fragments
    whose surface comes within ``radius`` of the contact out of the crater, each along
    ``-n + spread * r_i`` (``r_i``: the unit vector from the shot's line to
    its centre) at one common speed ``w``. Their momentum is taken from ``S``,
    the crater's floor, which is driven in harder (the recoil): ``S`` gets
    ``(J' n - sum m_i w d_i) / M``. ``w`` solves the kinetic energy balance
    exactly (a quadratic), so the pieces' energy is that of the two-body
    collision plus ``ejecta_share * dE``.
    Linear momentum is conserved exactly; with ``e <= 1`` and
    ``ejecta_share <= 1`` the break never adds energy.
"""
from __future__ import annotations

import numpy as np
import trimesh

#: Ray-triangle tests: determinants below this (relative to the edge lengths squared) are parallel.
_PARALLEL = 1e-12
#: m: every piece whose surface is this close to the contact is struck with the first one (a shot on
#: the seam between two pieces meets both).
CONTACT_M = 0.02


def first_hit(triangles: np.ndarray, origin, direction) -> tuple[int, float]:
    """The first triangle a ray meets (Möller-Trumbore, every triangle at once).

    One ray against a few thousand triangles, once per break: testing them all in one
    vectorised pass costs less than building trimesh's ray intersector (its BVH) for it.

    Parameters
    ----------
    triangles : (T, 3, 3) float
        Corners per triangle.
    origin : (3,) float
    direction : (3,) float
        Need not be unit.

    Returns
    -------
    index : int
        The triangle with the smallest ``t >= 0``; -1 where the ray meets none.
    t : float
        The distance along ``direction`` (in its units); inf where none.
    """
    tri = np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
    o = np.asarray(origin, dtype=np.float64).reshape(3)
    d = np.asarray(direction, dtype=np.float64).reshape(3)
    if len(tri) == 0:
        return -1, float("inf")
    e1 = tri[:, 1] - tri[:, 0]
    e2 = tri[:, 2] - tri[:, 0]
    p = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, p)
    scale = np.einsum("ij,ij->i", e1, e1) * float(d @ d)
    ok = np.abs(det) > _PARALLEL * np.maximum(scale, 1e-300)
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = o - tri[:, 0]
    u = np.einsum("ij,ij->i", s, p) * inv
    q = np.cross(s, e1)
    v = (q @ d) * inv
    t = np.einsum("ij,ij->i", e2, q) * inv
    hit = ok & (u >= 0.0) & (v >= 0.0) & (u + v <= 1.0) & (t >= 0.0)
    if not hit.any():
        return -1, float("inf")
    t = np.where(hit, t, np.inf)
    k = int(np.argmin(t))
    return k, float(t[k])


def hull_extents(hulls) -> np.ndarray:
    """(N,) each fragment's farthest collider point from its centre; ``hulls`` (N,) of (H_i, 3)."""
    sizes = np.array([len(h) for h in hulls])
    extent = np.zeros(len(sizes))
    if sizes.sum():
        r2 = (np.concatenate([np.asarray(h, np.float64).reshape(-1, 3) for h in hulls]) ** 2).sum(1)
        extent[sizes > 0] = np.sqrt(np.maximum.reduceat(r2, (np.cumsum(sizes) - sizes)[sizes > 0]))
    return extent


def struck_fragment(vertices, faces, centers: np.ndarray, hulls, point, direction, radius: float, extents=None):
    """Which fragment a shot enters first, and how far each fragment's surface is from its contact.

    Only fragments whose bounding sphere (about its centre, through its farthest collider point)
    reaches near the contact are tested, and of those only the triangles whose box does: a break's
    few thousand triangles are not all walked in the frame of the swap.

    Parameters
    ----------
    vertices : list of (V_i, 3) float
        Each fragment's vertices relative to its centre.
    faces : list of (F_i, 3) int
    centers : (N, 3) float
        Fragment centres (one frame with ``point``).
    hulls : list of (H_i, 3) float
        Collider points relative to each centre (their extent bounds the fragment's).
    point : (3,) float
        The contact.
    direction : (3,) float
        The shot's direction into the object (unit).
    radius : float
        Distances are exact within ``radius`` of the contact (the crater); farther ones are only
        known to be at least ``radius`` plus the path's start offset.
    extents : (N,) float, optional
        :func:`hull_extents` of ``hulls``, where made beforehand (a plan made in the worker has them).

    Returns
    -------
    struck : int
        The fragment the path from a little outside ``point`` along ``direction`` enters first; -1
        where it enters none near the contact.
    distance : (N,) float
        Each fragment's distance from ``point``: of its nearest triangle near the contact, else a lower
        bound (its centre's distance, at least the reach).
    """
    p = np.asarray(point, dtype=np.float64).reshape(3)
    d = np.asarray(direction, dtype=np.float64).reshape(3)
    c = np.asarray(centers, dtype=np.float64).reshape(-1, 3)
    # the path starts outside the contact by a little more than a collider's inset and a contact's depth
    back = 0.05 + 0.05 * float(np.ptp(c, axis=0).max(initial=0.0))
    reach = float(radius) + back
    centre_d = np.linalg.norm(c - p, axis=1)
    extent = hull_extents(hulls) if extents is None else np.asarray(extents, dtype=np.float64)
    near = np.flatnonzero(centre_d - extent < reach)
    distance = np.maximum(centre_d, reach)
    if not len(near):
        return -1, distance
    tris = np.concatenate([np.asarray(vertices[i], np.float64)[np.asarray(faces[i])] + c[i] for i in near])
    owner = np.repeat(near, [len(faces[i]) for i in near])
    gap = np.maximum(np.maximum(tris.min(1) - p, p - tris.max(1)), 0.0)
    keep = (gap * gap).sum(1) < reach * reach                   # triangles whose box is within reach
    tris, owner = tris[keep], owner[keep]
    distance[near] = reach
    if not len(tris):
        return -1, distance
    hit, _t = first_hit(tris, p - back * d, d)
    # trimesh's vectorised point-triangle distance, one point against every kept triangle
    surf = np.linalg.norm(trimesh.triangles.closest_point(tris, np.broadcast_to(p, (len(tris), 3))) - p, axis=1)
    np.minimum.at(distance, owner, surf)
    return (int(owner[hit]) if hit >= 0 else -1), distance


def crater_transfer(masses: np.ndarray, distance: np.ndarray, offsets: np.ndarray, free: np.ndarray, struck: int,
                    impulse: np.ndarray, projectile_mass: float, projectile_velocity: np.ndarray,
                    object_velocity: np.ndarray, object_mass: float, *, min_mass_ratio: float, restitution: float,
                    radius: float, ejecta_share: float, spread: float):
    """The velocity changes of a local impact (see the module docstring), per body.

    Parameters
    ----------
    masses : (K,) float
        Body masses; 0: static.
    distance : (K,) float
        Each body's distance from the contact (m): of its surface's nearest point.
    offsets : (K, 3) float
        Each body's centre of mass minus the contact point, world.
    free : (K,) bool
        Free fragments (not islands): those that may be thrown out as ejecta.
    struck : int
        The body the projectile meets first.
    impulse : (3,) float
        The impulse the intact object received from the projectile (on the object), world.
    projectile_mass : float
    projectile_velocity : (3,) float
        The projectile's velocity now (after the engine's impact step).
    object_velocity : (3,) float
        The intact object's velocity now.
    object_mass : float
        The intact object's mass; 0: it was static (the engine's impulse moved nothing).
    min_mass_ratio, restitution, radius, ejecta_share, spread : float
        See the module docstring.

    Returns
    -------
    object_dv : (3,) float
        To add to every body: takes the engine's impulse back out of the object's velocity.
    body_dv : (K, 3) float
        To add per body: its share of the local collision.
    projectile_velocity : (3,) float
        The projectile's velocity after it.
    """
    m = np.asarray(masses, dtype=np.float64).reshape(-1)
    K = len(m)
    J = np.asarray(impulse, dtype=np.float64).reshape(3)
    mp = float(projectile_mass)
    vp = np.asarray(projectile_velocity, dtype=np.float64).reshape(3)
    vo = np.asarray(object_velocity, dtype=np.float64).reshape(3)
    unchanged = np.zeros(3), np.zeros((K, 3)), vp
    jn = float(np.linalg.norm(J))
    if jn <= 0.0 or mp <= 0.0 or not 0 <= struck < K or m[struck] <= 0.0:
        return unchanged
    object_dv = -J / float(object_mass) if object_mass > 0 else np.zeros(3)   # the object before the hit
    vp_before = vp + J / mp                                                    # the projectile before the hit
    n = J / jn
    u = float(np.dot(vp_before - (vo + object_dv), n))                         # approach speed along n
    if u <= 0.0:
        return unchanged
    # the struck set: the struck body, then the nearest dynamic bodies until they weigh enough
    d = np.asarray(distance, dtype=np.float64).reshape(-1).copy()
    d[struck] = -np.inf
    at_contact = (d <= CONTACT_M) & (m > 0.0)
    order = np.argsort(d, kind="stable")
    order = order[m[order] > 0.0]
    need = float(min_mass_ratio) * mp
    take = int(np.searchsorted(np.cumsum(m[order]), need)) + 1      # the prefix whose mass first reaches need
    in_s = np.zeros(K, dtype=bool)
    in_s[order[:min(take, len(order))]] = True
    in_s |= at_contact
    M = float(m[in_s].sum())
    mu = mp * M / (mp + M)
    e = float(restitution)
    j_local = (1.0 + e) * mu * u
    body_dv = np.zeros((K, 3))
    body_dv[in_s] = (j_local / M) * n
    # ejecta: the other free pieces of the crater, thrown out with a share of the dissipated energy
    off = np.asarray(offsets, dtype=np.float64).reshape(-1, 3)
    ej = (~in_s) & (m > 0.0) & np.asarray(free, dtype=bool).reshape(-1) & (np.asarray(distance).reshape(-1) < radius)
    budget = float(ejecta_share) * 0.5 * (1.0 - e * e) * mu * u * u
    if ej.any() and budget > 0.0:
        radial = off[ej] - np.outer(off[ej] @ n, n)                  # away from the shot's line
        rl = np.linalg.norm(radial, axis=1, keepdims=True)
        radial = np.divide(radial, rl, out=np.zeros_like(radial), where=rl > 1e-9)
        dirs = -n[None, :] + float(spread) * radial
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        me = m[ej]
        D = (me[:, None] * dirs).sum(0)                              # ejecta momentum per unit speed
        # kinetic energy added by ejecta speed w: A w^2 + B w (the recoil on S included)
        A = float(D @ D) / (2.0 * M) + 0.5 * float(me.sum())
        B = -j_local * float(n @ D) / M
        w = (-B + np.sqrt(B * B + 4.0 * A * budget)) / (2.0 * A)
        body_dv[ej] = w * dirs
        body_dv[in_s] -= (w / M) * D
    return object_dv, body_dv, vp_before - (j_local / mp) * n
