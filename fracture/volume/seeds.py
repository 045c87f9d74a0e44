"""Where the volume method puts its seeds.

Uniform in the solid (vectorised rejection sampling in the bounding box
against :meth:`_Solid.contains`), or dense around an impact point (radial
density falling off as 1/distance, inside the ``radius`` ball when one is
given), or given explicitly (then only deduplicated, elsewhere). For
impact-localised fracture every seed is mirrored across the ball's sphere and
a ring of guard sites sits at twice the radius (:func:`_impact_guards`), so
the union of the seeds' cells approximates the ball. An impact point outside
the solid is first moved to the nearest surface point (:func:`snap_impact`).
"""
from __future__ import annotations

import warnings

import numpy as np

from .. import tolerances as tol
from ..errors import FractureWarning, ImpactSnapWarning
from .solid import _Solid

__all__ = ["sample_in_solid", "snap_impact", "_impact_guards"]


def _rejection(solid: _Solid, need: int, rng: np.random.Generator, draw, frac: float) -> np.ndarray:
    """Draw candidates with ``draw(k) -> (k, 3)`` until ``need`` lie inside the solid."""
    got = []
    have = 0
    frac = max(frac, 1e-3)
    for _ in range(tol.SEED_SAMPLING_ROUNDS):
        k = int(np.ceil((need - have) / frac * 1.25)) + 8
        c = draw(k)
        inside = c[solid.contains(c)]
        if len(inside):
            got.append(inside)
            have += len(inside)
            frac = max(0.5 * frac, min(1.0, len(inside) / k))
        if have >= need:
            break
    if not got:
        return np.zeros((0, 3))
    return np.vstack(got)[:need]


def sample_in_solid(solid: _Solid, n: int, rng: np.random.Generator, impact=None, radius=None) -> np.ndarray:
    """Seed points inside the solid.

    Parameters
    ----------
    solid : _Solid
    n : int
    rng : numpy.random.Generator
    impact : (3,) float, optional
        Inside the solid (:func:`snap_impact` moves an outside point onto it).
    radius : float, optional

    Returns
    -------
    (n', 3) float64
        n' == n except for solids so thin that rejection sampling gives up
        (then n' < n and a FractureWarning says so).
    """
    lo, hi = solid.lo, solid.hi
    if impact is None:
        frac = solid.prep.volume / max(float(np.prod(hi - lo)), 1e-300)
        pts = _rejection(solid, n, rng, lambda k: rng.uniform(lo, hi, (k, 3)), frac)
    else:
        c = np.asarray(impact, np.float64)
        r = float(radius) if radius is not None else float(np.linalg.norm(np.maximum(hi - c, c - lo)))

        def draw(k):
            d = rng.normal(size=(k, 3))
            d /= np.linalg.norm(d, axis=1, keepdims=True) + 1e-300
            # radial density ~ 1/distance: distance = r * sqrt(U)
            return c + d * (r * np.sqrt(rng.uniform(0.0, 1.0, k)))[:, None]

        ball = 4.0 / 3.0 * np.pi * r**3
        frac = min(1.0, solid.prep.volume / ball) * 0.5
        pts = _rejection(solid, n, rng, draw, frac)
    if len(pts) < n:
        warnings.warn(
            f"only {len(pts)} of {n} seeds could be placed inside the solid (it is very thin "
            f"near the sampling region); expect fewer fragments",
            FractureWarning,
            stacklevel=3,
        )
    return pts


def _guard_ring(k: int) -> np.ndarray:
    """(k, 3) unit vectors of a Fibonacci lattice about the Y axis.

    The same lattice as :func:`fracture.finish.fibonacci_directions` up to a
    relabelling of the axes, but computed another way (its last bits differ), and the
    localised fracture's cells depend on these bits: kept as it is.
    """
    i = np.arange(k) + 0.5
    phi = np.arccos(1.0 - 2.0 * i / k)
    th = np.pi * (1.0 + 5**0.5) * i
    return np.stack([np.cos(th) * np.sin(phi), np.cos(phi), np.sin(th) * np.sin(phi)], axis=1)


def _impact_guards(seeds: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray:
    """Mirror images of the seeds across the impact sphere plus a guard ring at 2 * radius."""
    d = seeds - centre
    dist = np.linalg.norm(d, axis=1)
    ok = dist > 1e-6 * radius
    mirrors = centre + d[ok] / dist[ok, None] * (2.0 * radius - dist[ok])[:, None]
    ring = centre + 2.0 * radius * _guard_ring(32)
    return np.vstack([mirrors, ring])


def snap_impact(solid: _Solid, impact: np.ndarray) -> np.ndarray:
    """The impact point to use: ``impact`` (3,) itself inside the solid, else the nearest surface point.

    A point farther out than ``IMPACT_SNAP_RELATIVE`` of the diagonal is moved
    with an ImpactSnapWarning (physics contact points sit on the collision
    margin, a few mm out, and are moved silently).
    """
    if solid.contains(impact[None])[0]:
        return impact
    cp, dist = solid.surface_point(impact)
    if dist > tol.IMPACT_SNAP_RELATIVE * solid.prep.diagonal:
        warnings.warn(
            f"impact point {impact.tolist()} is outside the solid; using the nearest surface point "
            f"{cp.tolist()} ({dist:.3g} m away)",
            ImpactSnapWarning,
            stacklevel=4,
        )
    return cp
