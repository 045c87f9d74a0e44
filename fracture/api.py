"""Public entry point: :func:`fracture_mesh`, input checking and dispatch.

Every rejected input raises :class:`fracture.FractureError` (a ``ValueError``)
whose message says what is wrong; every repair warns with
:class:`fracture.FractureWarning`. See README.md, "Reliability".
"""
from __future__ import annotations

import numbers

import numpy as np
import trimesh

from . import tolerances as tol
from .errors import FractureError
from .fragment import Fragment

METHODS = ("surface", "volume")



def _rng(seed) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is None or (isinstance(seed, numbers.Integral) and not isinstance(seed, bool)):
        try:
            return np.random.default_rng(seed)
        except (ValueError, TypeError) as exc:  # negative seeds
            raise FractureError(f"seed must be a non-negative integer, got {seed!r} ({exc})") from None
    raise FractureError(f"seed must be an int, None or a numpy Generator, got {type(seed).__name__} {seed!r}")


def _check_count(n_seeds) -> int:
    if isinstance(n_seeds, bool) or not isinstance(n_seeds, numbers.Integral):
        raise FractureError(f"n_seeds must be an integer, got {type(n_seeds).__name__} {n_seeds!r}")
    n = int(n_seeds)
    if n < 1:
        raise FractureError(f"n_seeds must be at least 1, got {n}")
    if n > tol.MAX_SEEDS:
        raise FractureError(f"n_seeds must be at most {tol.MAX_SEEDS} (tolerances.MAX_SEEDS), got {n}")
    return n


def _check_impact(impact, radius):
    c = None
    if impact is not None:
        try:
            c = np.asarray(impact, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise FractureError(f"impact must be a finite (x, y, z) point, got {impact!r}") from None
        if c.shape != (3,) or not np.isfinite(c).all():
            raise FractureError(f"impact must be a finite (x, y, z) point, got {impact!r}")
    if radius is not None:
        if impact is None:
            raise FractureError("radius needs an impact point (impact=(x, y, z))")
        if isinstance(radius, bool) or not isinstance(radius, numbers.Real) or not np.isfinite(radius) or radius <= 0:
            raise FractureError(f"radius must be a positive finite length in metres, got {radius!r}")
    return c


def fracture_mesh(
    mesh: trimesh.Trimesh,
    n_seeds: int = 50,
    method: str = "surface",
    seed=None,
    *,
    points=None,
    impact=None,
    radius: float | None = None,
) -> list[Fragment]:
    """Fracture a closed triangle mesh into closed fragments.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The solid to break. Units metres, Y up. At most
        ``tolerances.MAX_TRIANGLES`` triangles.
    n_seeds : int
        Number of Voronoi seeds (1 .. ``tolerances.MAX_SEEDS``); ignored when
        ``points`` is given.
    method : {"surface", "volume"}
        ``"surface"``: the thesis method (2D Voronoi on XZ, triangles fanned to
        an apex). ``"volume"``: true 3D Voronoi cells clipped to the solid.
    seed : int >= 0, numpy.random.Generator or None
        Makes seed placement deterministic.
    points : (S, 2) or (S, 3) float, optional
        Explicit seeds instead of a count (finite, 1 .. ``MAX_SEEDS`` of them).
        For the surface method (S, 2) are XZ coordinates and (S, 3) points are
        projected onto XZ; the volume method needs (S, 3).
    impact : (3,) float, optional
        Impact point (volume method): seeds are concentrated around it. A
        point outside the solid is moved to the nearest surface point with a
        FractureWarning. Checked (finite (3,)) but not used by the surface
        method, whose seeds live on the XZ plane.
    radius : float, optional
        With ``impact``: only the region within ``radius`` breaks into small
        pieces, the rest stays one fragment.

    Returns
    -------
    list of Fragment
        Empty Voronoi groups produce no fragment.

    Raises
    ------
    FractureError
        Bad mesh or parameters; the message says what is wrong.

    Warns
    -----
    FractureWarning
        The input was repaired (holes filled, winding fixed, inverted bodies
        flipped, duplicate triangles removed) or a method fell back; the
        result is still valid.
    """
    if not isinstance(method, str) or method not in METHODS:
        raise FractureError(f"unknown method {method!r}; expected one of {', '.join(METHODS)}")
    if not isinstance(mesh, trimesh.Trimesh):
        raise FractureError(f"mesh must be a trimesh.Trimesh, got {type(mesh).__name__}")
    n_tri = len(mesh.faces)
    if n_tri > tol.MAX_TRIANGLES:
        raise FractureError(
            f"mesh has {n_tri} triangles; at most {tol.MAX_TRIANGLES} (tolerances.MAX_TRIANGLES) are accepted, "
            "simplify it first"
        )
    # explicit points without a seed need no generator (seeding one from OS entropy costs ~15 us)
    rng = None if seed is None and points is not None else _rng(seed)
    if points is not None:
        try:
            pts = np.asarray(points, dtype=np.float64)
        except (TypeError, ValueError):
            raise FractureError(f"points must be an (S, 2) or (S, 3) array of numbers, got {points!r}") from None
        if pts.ndim != 2 or pts.shape[1] not in (2, 3) or len(pts) == 0:
            raise FractureError(f"points must have shape (S, 2) or (S, 3) with S >= 1, got {pts.shape}")
        if not np.isfinite(pts).all():
            bad = int((~np.isfinite(pts).all(axis=1)).sum())
            raise FractureError(f"points contain NaN or infinite coordinates ({bad} of {len(pts)} points)")
        if len(pts) > tol.MAX_SEEDS:
            raise FractureError(f"at most {tol.MAX_SEEDS} seed points are accepted, got {len(pts)}")
        n = len(pts)
    else:
        pts = None
        n = _check_count(n_seeds)
    impact = _check_impact(impact, radius)

    return _dispatch(mesh, n, method, rng, pts, impact, radius)


def _dispatch(mesh, n, method, rng, pts, impact, radius):
    if method == "surface":
        from .surface import fracture_surface

        return fracture_surface(mesh, n, rng, points=pts)
    from .volume import fracture_volume

    return fracture_volume(mesh, n, rng, points=pts, impact=impact, radius=radius)
