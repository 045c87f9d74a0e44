"""Local momentum transfer: the projectile's impulse goes into the fragments it hits.

Bullet resolves the impact step against the intact object, all of its mass,
so a 2 kg ball stops dead on a 772 kg cylinder and every fragment then moves
with the cylinder's tiny rigid velocity. At the swap (game/break_jobs.py)
the game undoes that: the object's velocity before the hit is restored
(its observed contact impulse ``J`` taken back out, linear part), and the
collision is resolved again, explicitly, against the freed fragments near
the contact point.

The impulse model
    Fragment ``i`` (mass ``m_i``, centre ``c_i``) takes part with weight
    ``w_i = exp(-(|c_i - p| / radius)^2)`` around the contact point ``p``. The
    fragments act as one body of effective mass
    ``M = (sum m_i w_i)^2 / sum m_i w_i^2`` hit along ``n`` (the direction of
    ``J``) by the projectile (mass ``m_p``, normal speed ``u`` relative to
    the object before the hit) with restitution ``e``: a central collision
    gives the impulse ``J' = (1 + e) m_p M / (m_p + M) u``. Fragment ``i``
    gets ``dv_i = J' w_i / (sum m_j w_j) n`` and the projectile
    ``-J' / m_p n``. Linear momentum is conserved exactly (``sum m_i dv_i =
    J'``), and with that ``M`` the fragments' kinetic energy is
    ``J'^2 / (2 M)``, the one of the two-body collision, so with ``e <= 1``
    the break never adds energy.
"""
from __future__ import annotations

import numpy as np


def local_transfer(masses: np.ndarray, centers: np.ndarray, contact: np.ndarray, impulse: np.ndarray,
                   projectile_mass: float, projectile_velocity: np.ndarray, object_velocity: np.ndarray,
                   radius: float, restitution: float):
    """The velocity changes of a local impact (see the module docstring).

    Parameters
    ----------
    masses : (N,) float
        Fragment masses.
    centers : (N, 3) float
        Fragment centres of mass, world.
    contact : (3,) float
        The contact point, world.
    impulse : (3,) float
        The impulse the intact object received from the projectile (on the object), world.
    projectile_mass : float
    projectile_velocity : (3,) float
        The projectile's velocity now (after the engine's impact step).
    object_velocity : (3,) float
        The intact object's velocity now.
    radius : float
        Fall-off distance of the fragments' participation (m).
    restitution : float
        In [0, 1].

    Returns
    -------
    object_dv : (3,) float
        To add to every fragment: takes the engine's impulse back out of the object's velocity.
    fragment_dv : (N, 3) float
        To add per fragment: its share of the local collision.
    projectile_velocity : (3,) float
        The projectile's velocity after the local collision.
    """
    m = np.asarray(masses, dtype=np.float64).reshape(-1)
    J = np.asarray(impulse, dtype=np.float64).reshape(3)
    mass_object = float(m.sum())
    mp = float(projectile_mass)
    vp = np.asarray(projectile_velocity, dtype=np.float64).reshape(3)
    vo = np.asarray(object_velocity, dtype=np.float64).reshape(3)
    object_dv = -J / mass_object                       # the object before the hit
    vp_before = vp + J / mp                            # the projectile before the hit
    jn = float(np.linalg.norm(J))
    zero = np.zeros((len(m), 3))
    if jn <= 0.0 or mp <= 0.0:
        return np.zeros(3), zero, vp
    n = J / jn
    u = float(np.dot(vp_before - (vo + object_dv), n))  # approach speed along n
    if u <= 0.0:
        return np.zeros(3), zero, vp
    d = np.linalg.norm(np.asarray(centers, dtype=np.float64) - np.asarray(contact, dtype=np.float64), axis=1)
    w = np.exp(-(d / float(radius)) ** 2)
    mw, mww = float((m * w).sum()), float((m * w * w).sum())
    if mw <= 0.0 or mww <= 0.0:
        return np.zeros(3), zero, vp
    m_eff = mw * mw / mww
    j_local = (1.0 + float(restitution)) * mp * m_eff / (mp + m_eff) * u
    fragment_dv = (j_local / mw) * w[:, None] * n[None, :]
    return object_dv, fragment_dv, vp_before - (j_local / mp) * n
