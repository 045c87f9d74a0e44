"""Public entry point: :func:`fracture_mesh`, input checking and dispatch."""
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
    if seed is None or isinstance(seed, numbers.Integral):
        return np.random.default_rng(seed)
    raise FractureError(f"seed must be an int, None or a numpy Generator, got {type(seed).__name__}")


def _check_count(n_seeds) -> int:
    if isinstance(n_seeds, bool) or not isinstance(n_seeds, numbers.Integral):
        raise FractureError(f"n_seeds must be an integer, got {n_seeds!r}")
    n = int(n_seeds)
    if n < 1:
        raise FractureError(f"n_seeds must be at least 1, got {n}")
    if n > tol.MAX_SEEDS:
        raise FractureError(f"n_seeds must be at most {tol.MAX_SEEDS}, got {n}")
    return n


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
        The solid to break. Units metres, Y up.
    n_seeds : int
        Number of Voronoi seeds (1 .. ``tolerances.MAX_SEEDS``); ignored when
        ``points`` is given.
    method : {"surface", "volume"}
        ``"surface"``: the thesis method (2D Voronoi on XZ, triangles fanned to
        an apex). ``"volume"``: true 3D Voronoi cells clipped to the solid.
    seed : int, numpy.random.Generator or None
        Makes seed placement deterministic.
    points : (S, 2) or (S, 3) float, optional
        Explicit seeds instead of a count. For the surface method (S, 2) are
        XZ coordinates and (S, 3) points are projected onto XZ.
    impact : (3,) float, optional
        Impact point (volume method): seeds are concentrated around it.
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
    """
    if method not in METHODS:
        raise FractureError(f"unknown method {method!r}; expected one of {', '.join(METHODS)}")
    if not isinstance(mesh, trimesh.Trimesh):
        raise FractureError(f"mesh must be a trimesh.Trimesh, got {type(mesh).__name__}")
    rng = _rng(seed)
    if points is not None:
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] not in (2, 3) or len(pts) == 0:
            raise FractureError(f"points must have shape (S, 2) or (S, 3) with S >= 1, got {pts.shape}")
        if not np.isfinite(pts).all():
            raise FractureError("points contain NaN or infinite coordinates")
        if len(pts) > tol.MAX_SEEDS:
            raise FractureError(f"at most {tol.MAX_SEEDS} seed points are accepted, got {len(pts)}")
        n = len(pts)
    else:
        pts = None
        n = _check_count(n_seeds)
    if method == "surface":
        from .surface import fracture_surface

        return fracture_surface(mesh, n, rng, points=pts)
    from .volume import fracture_volume

    return fracture_volume(mesh, n, rng, points=pts, impact=impact, radius=radius)
