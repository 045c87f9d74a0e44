"""Public entry points: input checking and the dispatch to the fracture methods.

:func:`fracture_mesh` checks its arguments and hands them to the method
(:mod:`fracture.surface` or :mod:`fracture.volume`); :func:`precompute` does a
method's per-mesh work at load time; :func:`sample_seeds` and
:func:`clear_caches` expose the volume method's seed placement and cache.
The methods are imported on first use (``import fracture`` stays light).

Every rejected input raises :class:`fracture.FractureError` (a ``ValueError``)
whose message says what is wrong; every repair warns with
:class:`fracture.FractureWarning`. See README.md, "Reliability".
"""
from __future__ import annotations

import numbers
import warnings

import numpy as np
import trimesh

from . import tolerances as tol
from .errors import FractureError, FractureWarning, UnrepairableMeshError
from .fragment import Fragment

METHODS = ("surface", "volume")


__all__ = ["fracture_mesh", "precompute", "sample_seeds", "clear_caches", "METHODS"]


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


def _check_mesh(mesh) -> None:
    if not isinstance(mesh, trimesh.Trimesh):
        raise FractureError(f"mesh must be a trimesh.Trimesh, got {type(mesh).__name__}")
    n_tri = len(mesh.faces)
    if n_tri > tol.MAX_TRIANGLES:
        raise FractureError(
            f"mesh has {n_tri} triangles; at most {tol.MAX_TRIANGLES} (tolerances.MAX_TRIANGLES) are accepted, "
            "simplify it first"
        )


def fracture_mesh(
    mesh: trimesh.Trimesh,
    n_seeds: int = 50,
    method: str = "surface",
    seed=None,
    *,
    points=None,
    impact=None,
    radius: float | None = None,
    stats: dict | None = None,
    interior=None,
    repaired: bool = False,
) -> list[Fragment]:
    """Fracture a closed triangle mesh into closed fragments.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The solid to break. Units metres, Y up. At most
        ``tolerances.MAX_TRIANGLES`` triangles. Open, multi-shell, holed and
        self-intersecting meshes break as the solid where their generalized
        winding number exceeds 1/2 (:mod:`fracture.solid_repair`; its caps get
        interior material), with a FractureWarning.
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
    stats : dict, optional
        Filled in place with the volume method's work counters:
        ``free_cells`` (cells taken whole, no boolean), ``booleans`` and
        ``boolean_triangles`` (manifold3d intersections run and the summed
        triangle count of the solid pieces they ran on), and ``convex`` /
        ``convex_many`` (True when the convex few-plane / many-plane path
        cut the cells without booleans), ``clipped`` (True when the clipping
        path of non-convex solids, :mod:`fracture.volume.clipped`, cut them)
        and ``clipped_redo`` (its cells left to booleans). Left as it is by the surface method,
        by the volume method's one-cell and fallback results.
    interior : (F,) bool, optional
        One per face of ``mesh``: True where the input face is itself interior material (an
        earlier cut, a cap). Every fragment face lying on such a face gets ``interior=True``
        (its UVs stay as they are; :mod:`fracture.material`). Faces a repair adds inside the
        fracture (an open mesh closed) lie on no input face and keep the material the method
        gives them. Where one plane holds input faces of both materials, the volume method
        cuts by booleans (not its convex paths, which merge coplanar faces across the
        boundary). None or all False: the fragments are exactly those of no mask.
    repaired : bool
        True when ``mesh`` is the closed solid that :func:`fracture.prepare.solid_mesh` made of
        an input that was not closed as given (its repair faces the ``interior`` mask): the
        surface method then checks that its fans tile the solid and falls back to the volume
        method where they do not, as it does for that input itself (``shatter bake`` passes it).
        The mask alone does not say this: a re-broken fragment carries one too, and keeps
        today's path.

    Returns
    -------
    list of Fragment
        Empty Voronoi groups produce no fragment.

    Raises
    ------
    FractureError
        Bad mesh or parameters; the message says what is wrong.
    UnrepairableMeshError
        The mesh encloses no volume (a plane, loose triangles, flat panels: no
        solid can be made of it; a FractureError); the volume method tries the
        surface method first, with a FractureWarning.

    Warns
    -----
    FractureWarning
        The input was repaired (holes filled, winding fixed, inverted bodies
        flipped, duplicate triangles removed, an open mesh made a solid) or a
        method fell back (the surface method to the volume method where its
        fans do not tile the solid of a mesh that was not closed as given: an
        open mesh, one open at its UV seams, ``repaired``); the result is still valid.
    """
    if not isinstance(method, str) or method not in METHODS:
        raise FractureError(f"unknown method {method!r}; expected one of {', '.join(METHODS)}")
    _check_mesh(mesh)
    # explicit points without a seed need no generator (seeding one from OS entropy is not free)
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
    mask = _check_interior(interior, len(mesh.faces))

    if not isinstance(repaired, (bool, np.bool_)):
        raise FractureError(f"repaired must be True or False, got {repaired!r}")
    if mask is None or not mask.any():
        return _dispatch(mesh, n, method, rng, pts, impact, radius, stats, repaired=bool(repaired))
    from .material import carry_interior, material_planes

    planes = material_planes(mesh.vertices, mesh.faces, mask)
    # a plane of both materials: the convex paths would merge its faces into polygons across the
    # material boundary, the booleans keep the input's triangles
    exact = planes is not None and planes.mixed
    return carry_interior(planes, _dispatch(mesh, n, method, rng, pts, impact, radius, stats, booleans=exact,
                                            repaired=repaired))


def _check_interior(interior, n_faces: int):
    """The ``interior`` mask as an (F,) bool array (None stays None); FractureError if it is not one."""
    if interior is None:
        return None
    try:
        a = np.asarray(interior)
    except (TypeError, ValueError):
        raise FractureError(f"interior must be an ({n_faces},) bool array (one per face), got {interior!r}") from None
    if a.shape != (n_faces,):
        raise FractureError(
            f"interior must have shape ({n_faces},) (one bool per face of the mesh), got shape {a.shape}"
        )
    if a.dtype == bool:
        return a
    if a.dtype.kind in "iuf" and np.isin(a, (0, 1)).all():
        return a.astype(bool)
    raise FractureError(
        f"interior must be bool (or 0/1 numbers), one per face; got dtype {a.dtype}"
        + (" with values other than 0 and 1" if a.dtype.kind in "iuf" else "")
    )


def _dispatch(mesh, n, method, rng, pts, impact, radius, stats, booleans=False, repaired=False):
    if method == "surface":
        return _surface_or_volume(mesh, n, rng, pts, impact, radius, stats, booleans, repaired)
    return _volume(mesh, n, rng, pts, impact, radius, stats, fallback=True, booleans=booleans)


def _volume(mesh, n, rng, pts, impact, radius, stats, *, fallback: bool, booleans: bool = False):
    """The volume method; ``booleans``: no convex path (they merge coplanar input faces)."""
    from .volume import fracture_volume, solid_for

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FractureWarning)  # warned again by the fracture below
            capped = solid_for(mesh).prep.cap is not None
        # the convex paths take every solid face as original surface; an open mesh's caps are
        # interior material, which only the boolean path marks
        options = {"convex_path": False} if capped or booleans else {}
        return fracture_volume(mesh, n, rng, points=pts, impact=impact, radius=radius, stats=stats, **options)
    except UnrepairableMeshError as exc:
        if not fallback:
            raise
        reason = str(exc)
    from .surface import fracture_surface

    warnings.warn(
        f"volume method needs a closed solid: {reason}; falling back to the surface method",
        FractureWarning,
        stacklevel=3,
    )
    return fracture_surface(mesh, n, rng, points=pts)


def _surface_or_volume(mesh, n, rng, pts, impact, radius, stats, booleans=False, repaired=False):
    """The surface method, or the volume method where the thesis closure cannot make valid solids.

    That is (issue 18) a mesh only the volume method can make one solid of (closed bodies
    touching along edges), and a mesh that was not closed as given where the fragments' fans do
    not tile its solid (their volumes, or the volume of their union, miss the solid's by more
    than ``tolerances.SURFACE_TILING_RELATIVE``: fans overlap or leave gaps; see
    :func:`fracture.solid_repair.tiles`). Not closed as given means: an open mesh closed by its
    winding-number solid (``PreparedMesh.cap``); one closed by trimesh's hole filling (faces with
    ``face_index == -1``); a mesh open at its UV seams, closed only once they are welded
    (``PreparedMesh.seams``, pybullet_data's duck); and the closed solid of such an input that
    the caller made itself (``repaired``: :func:`fracture.prepare.solid_mesh`, ``shatter
    bake``). The last three are not checked where the solid is one body whose every triangle
    faces the vertex mean C: the fans to C then tile it exactly (each ray from C crosses the
    surface once). Each falls back with one FractureWarning saying why; meshes closed as given
    are never checked (today's results, unchanged), nor re-broken fragments.
    """
    from .prepare import n_bodies
    from .surface import fracture_surface, surface_data

    state = rng.bit_generator.state if rng is not None else None  # the fallback places the seeds the volume method would
    try:
        frags = fracture_surface(mesh, n, rng, points=pts)
    except UnrepairableMeshError as exc:
        if not exc.closed_bodies:
            raise
        why = f"the surface method cannot make one solid of this mesh ({exc})"
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FractureWarning)
            sd = surface_data(mesh)
        prep = sd.prep
        if prep.cap is not None:
            what = "this open mesh's solid"
        elif not (prep.seams or repaired or sd.any_added):
            return frags
        elif sd.all_see_center and n_bodies(prep) == 1:
            return frags  # one body seen from C by every triangle: star-shaped, the fans tile it exactly
        else:
            what = ("this mesh, open at its UV seams," if prep.seams
                    else "this repaired open mesh's solid" if repaired
                    else "this mesh closed by trimesh's hole filling")
        from .solid_repair import tiles

        bad = tiles(frags, prep.volume, tol.SURFACE_TILING_RELATIVE)
        if bad is None:
            return frags
        why = f"the thesis closure does not tile {what} ({bad}: its fans cross the surface)"
    if pts is not None and pts.shape[1] != 3:
        raise FractureError(f"{why}; the volume method it would fall back to needs (S, 3) seed points, got {pts.shape}")
    warnings.warn(f"{why}; falling back to the volume method", FractureWarning, stacklevel=4)
    if state is not None:
        rng.bit_generator.state = state
    return _volume(mesh, n, rng, pts, impact, radius, stats, fallback=False, booleans=booleans)


def precompute(mesh: trimesh.Trimesh, method: str = "surface") -> None:
    """Do the per-mesh work of a fracture method now (at load time), not at the first break.

    The preparation (:func:`fracture.prepare_mesh`) and the method's mesh-only data are
    cached on / keyed by the mesh's content: ``method="surface"`` stores them
    in the trimesh object's own cache (cleared by trimesh when the vertices
    or faces change, so a changed mesh is prepared again on its next
    fracture), ``method="volume"`` in the volume method's content-keyed cache
    (:func:`clear_caches` empties it). Calling it again on an unchanged mesh
    costs a hash. For an open mesh (its winding-number solid, issue 18), for
    closed bodies touching along edges, and for a mesh open at its UV seams or
    closed by trimesh's hole filling that is not one star-shaped body,
    ``method="surface"`` also prepares the volume method's solid, which the
    surface method may fall back to there.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    method : {"surface", "volume"}

    Raises
    ------
    FractureError
        As :func:`fracture.prepare_mesh` (bad mesh) or for an unknown method.
    """
    if method == "surface":
        from .surface import surface_data

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FractureWarning)  # repairs are warned about at fracture time
            from .volume import solid_for

            try:
                sd = surface_data(mesh)
                from .prepare import n_bodies

                # the inputs whose surface fracture is checked and may fall back (see _surface_or_volume)
                capped = sd.prep.cap is not None or (
                    (sd.prep.seams or sd.any_added) and not (sd.all_see_center and n_bodies(sd.prep) == 1))
            except UnrepairableMeshError as exc:
                if not exc.closed_bodies:
                    raise
                capped = True  # closed bodies touching: the surface method falls back to the volume method
            if capped:
                # an open mesh's solid: the surface method may fall back to the volume method, whose
                # data is then built now too (not in the break frame)
                solid_for(mesh)
    elif method == "volume":
        from .volume import solid_for

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FractureWarning)
            solid_for(mesh)
    else:
        raise FractureError(f"unknown method {method!r}; expected 'surface' or 'volume'")


def sample_seeds(mesh: trimesh.Trimesh, n_seeds: int, seed=None) -> np.ndarray:
    """Seed points spread uniformly in the solid, as the volume method places them.

    With the same ``seed`` these are the seeds
    ``fracture_mesh(mesh, n_seeds, "volume", seed=seed)`` places (no impact);
    pass them back as ``points=`` to fracture several ways from one seed set.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        A closed solid (prepared and cached as by :func:`precompute` with
        ``method="volume"``).
    n_seeds : int
        1 .. ``MAX_SEEDS``.
    seed : int >= 0, numpy.random.Generator or None

    Returns
    -------
    (S, 3) float64
        S == ``n_seeds`` except for solids so thin that rejection sampling
        gives up (then S < ``n_seeds`` and a FractureWarning says so).

    Raises
    ------
    FractureError
        Bad mesh (as :func:`fracture_mesh`) or parameters.
    """
    _check_mesh(mesh)
    n = _check_count(n_seeds)
    rng = _rng(seed)
    from .volume import sample_in_solid, solid_for

    return sample_in_solid(solid_for(mesh), n, rng)


def clear_caches() -> None:
    """Forget every solid the volume method has prepared and kept (up to 16, by mesh content).

    The next volume fracture (or :func:`precompute`) of any mesh prepares it
    again. The surface method keeps its data on each trimesh object instead
    (dropped with the object, or by trimesh when the mesh changes).
    """
    from .volume import clear_cache

    clear_cache()
