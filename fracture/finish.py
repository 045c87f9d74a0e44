"""Fragment finishing shared by every fracture method.

:func:`make_fragment` turns raw fragment geometry into a :class:`Fragment`:
the trimesh mesh (built with ``process=False``: no merging, no reordering, the
arrays are used as given), volume and centre of mass (divergence theorem,
numpy), and the convex-hull points for a physics collider
(:func:`capped_hull_vertices`: at most ``tolerances.MAX_HULL_VERTICES``; above
that the support points along evenly spread directions, one matrix product).
A caller that computed the collider points (and whether the fragment is
convex) for many fragments at once passes them as ``hull=`` / ``convex=``.

The trimesh object and the hull are the two expensive per-fragment steps, so
they are computed lazily on first access of ``fragment.mesh`` /
``fragment.hull_vertices`` (then cached). Everything else is computed eagerly.
Pass ``lazy=False`` to compute both at once.
"""
from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import ConvexHull, QhullError

from . import tolerances as tol
from .fragment import Fragment

__all__ = ["make_fragment", "mass_properties", "mass_properties_batch", "capped_hull_vertices", "support_points", "support_points_batch",
           "fibonacci_directions", "fragment_arrays", "planar_uv"]


def mass_properties(vertices: np.ndarray, faces: np.ndarray, ref: np.ndarray | None = None) -> tuple[float, np.ndarray]:
    """Volume and centre of mass of a closed, outward-wound triangle mesh.

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int
    ref : (3,) float, optional
        Reference point for the tetrahedra (an apex of a fan makes the fan
        faces contribute zero); defaults to the vertex mean (better conditioning).

    Returns
    -------
    volume : float
        Signed volume (positive for outward winding).
    center_mass : (3,) float64
        Centroid of the solid for uniform density.
    """
    v = np.asarray(vertices, dtype=np.float64)
    r = v.mean(axis=0) if ref is None else np.asarray(ref, dtype=np.float64)
    t = v[faces] - r
    det = np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2]))
    vol6 = det.sum()
    if vol6 == 0:
        return 0.0, v.mean(axis=0)
    com = r + (det[:, None] * t.sum(axis=1)).sum(axis=0) / (4.0 * vol6)
    return float(vol6 / 6.0), com


def mass_properties_batch(vertices: list, faces: list, refs=None):
    """Volume, centre of mass and unit-density inertia tensor of many closed meshes at once.

    One numpy pass over all triangles (tetrahedra against a reference point per
    mesh), reduced per mesh with ``np.add.reduceat``; no per-triangle Python.

    Parameters
    ----------
    vertices : list of (V_i, 3) float
    faces : list of (F_i, 3) int
        Closed, outward-wound meshes.
    refs : (M, 3) float, optional
        Reference point per mesh (default: its vertex mean).

    Returns
    -------
    volumes : (M,) float
    centres : (M, 3) float
    inertias : (M, 3, 3) float
        About each centre, for density 1.
    """
    counts = np.array([len(f) for f in faces], dtype=np.int64)
    if refs is None:
        refs = np.array([np.asarray(v, dtype=np.float64).mean(axis=0) for v in vertices])
    refs = np.asarray(refs, dtype=np.float64).reshape(-1, 3)
    tris = np.concatenate([np.asarray(v, dtype=np.float64)[np.asarray(f)] for v, f in zip(vertices, faces)])
    owner = np.repeat(np.arange(len(faces)), counts)
    t = tris - refs[owner][:, None, :]
    a, b, c = t[:, 0], t[:, 1], t[:, 2]
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    s = a + b + c
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    V = np.add.reduceat(vol, starts)
    first = np.add.reduceat(vol[:, None] * s / 4.0, starts)  # integral of x dV
    # integral of x x^T dV over tetra (0, a, b, c) = V/20 (a a^T + b b^T + c c^T + s s^T)
    outer = (
        np.einsum("ni,nj->nij", a, a) + np.einsum("ni,nj->nij", b, b) + np.einsum("ni,nj->nij", c, c) + np.einsum("ni,nj->nij", s, s)
    )
    second = np.add.reduceat(vol[:, None, None] * outer / 20.0, starts)
    safeV = np.where(np.abs(V) > 0, V, 1.0)
    d = first / safeV[:, None]
    centres = refs + d
    cov = second - V[:, None, None] * np.einsum("ni,nj->nij", d, d)
    inertia = np.trace(cov, axis1=1, axis2=2)[:, None, None] * np.eye(3) - cov
    return V, centres, inertia



_DIRECTIONS: dict[int, np.ndarray] = {}


def fibonacci_directions(k: int) -> np.ndarray:
    """(3, k) unit vectors spread evenly over the sphere (Fibonacci lattice), cached per ``k``."""
    k = max(int(k), 1)
    d = _DIRECTIONS.get(k)
    if d is None:
        i = np.arange(k, dtype=np.float64) + 0.5
        z = 1.0 - 2.0 * i / k
        r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
        phi = i * (np.pi * (3.0 - np.sqrt(5.0)))
        d = _DIRECTIONS[k] = np.ascontiguousarray(np.stack([r * np.cos(phi), r * np.sin(phi), z]))
    return d


_DIRECTIONS_T: dict[int, np.ndarray] = {}


def _directions_t(k: int) -> np.ndarray:
    """(k, 3) C-contiguous transpose of :func:`fibonacci_directions`, cached per ``k``."""
    d = _DIRECTIONS_T.get(k)
    if d is None:
        d = _DIRECTIONS_T[k] = np.ascontiguousarray(fibonacci_directions(k).T)
    return d


def support_points(points: np.ndarray, cap: int | None = None) -> np.ndarray:
    """At most ``cap`` extreme points of ``points``: the argmax along ``cap`` Fibonacci directions.

    Every support point is a vertex of the point set's convex hull, so their
    hull is the exact hull when it has few vertices and a close inner
    approximation otherwise; one (N, 3) @ (3, cap) product, no qhull.
    """
    cap = tol.MAX_HULL_VERTICES if cap is None else int(cap)
    p = np.asarray(points, dtype=np.float64)
    # (cap, N) with the argmax along rows: about twice as fast as argmax down the columns of (N, cap)
    idx = np.argmax(_directions_t(cap) @ p.T, axis=1)
    keep = np.zeros(len(p), dtype=bool)  # same rows as p[np.unique(idx)], without the sort
    keep[idx] = True
    return p[keep]


def support_points_batch(points: np.ndarray, starts: np.ndarray, cap: int | None = None) -> list[np.ndarray]:
    """:func:`support_points` of many point sets stored back to back, in one pass.

    Parameters
    ----------
    points : (N, 3) float
        All point sets concatenated.
    starts : (M + 1,) int
        Set m is ``points[starts[m]:starts[m + 1]]`` (non-empty).
    cap : int, optional
        Defaults to ``tolerances.MAX_HULL_VERTICES``.

    Returns
    -------
    list of (H_m, 3) float64
        Sets with at most ``cap`` points are returned whole (their hull is the
        set's hull, exactly); larger ones as their support points along ``cap``
        Fibonacci directions (segment maxima with ``np.maximum.reduceat``).
    """
    cap = tol.MAX_HULL_VERTICES if cap is None else int(cap)
    p = np.asarray(points, dtype=np.float64)
    starts = np.asarray(starts, dtype=np.int64)
    counts = np.diff(starts)
    out = [p[starts[m]:starts[m + 1]] for m in range(len(counts))]
    big = np.flatnonzero(counts > cap)
    if len(big) == 0:
        return out
    sel = np.concatenate([np.arange(starts[m], starts[m + 1]) for m in big])
    bc = counts[big]
    bstart = np.concatenate([[0], np.cumsum(bc)[:-1]])
    owner = np.repeat(np.arange(len(big)), bc)
    proj = p[sel] @ fibonacci_directions(cap)                 # (n, cap)
    seg_max = np.maximum.reduceat(proj, bstart, axis=0)        # (len(big), cap)
    hit = (proj >= seg_max[owner]).any(axis=1)
    n_hit = np.bincount(owner[hit], minlength=len(big))
    for j, m in enumerate(big):
        if n_hit[j] <= cap:
            rows = sel[bstart[j]:bstart[j] + bc[j]][hit[bstart[j]:bstart[j] + bc[j]]]
            out[m] = p[rows]
        else:  # ties along some direction: one point per direction
            out[m] = support_points(out[m], cap)
    return out


def capped_hull_vertices(points: np.ndarray, cap: int | None = None) -> np.ndarray:
    """Convex-hull vertices of a point set, at most ``cap`` of them.

    Parameters
    ----------
    points : (N, 3) float
    cap : int, optional
        Defaults to ``tolerances.MAX_HULL_VERTICES``.

    Returns
    -------
    (H, 3) float64
        H <= cap, every row a vertex of the hull of ``points``. With at most
        ``cap`` points the exact hull vertices (scipy ``ConvexHull``); with
        more, the support points along ``cap`` Fibonacci directions
        (:func:`support_points`: one matrix product, no qhull), whose hull is
        the exact hull when it has few vertices and a close inner
        approximation otherwise. Degenerate (flat) input returns the unique
        points, capped the same way.
    """
    cap = tol.MAX_HULL_VERTICES if cap is None else int(cap)
    p = np.asarray(points, dtype=np.float64)
    if len(p) > cap:
        return support_points(p, cap)
    try:
        return p[ConvexHull(p).vertices]
    except (QhullError, ValueError):
        hv = np.unique(p, axis=0)
    return hv if len(hv) <= cap else support_points(hv, cap)


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (N, 3) arrays: ``np.cross``'s arithmetic without its set-up cost
    (which dominates for the small arrays of one fracture)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    np.subtract(a1 * b2, a2 * b1, out=out[..., 0])
    np.subtract(a2 * b0, a0 * b2, out=out[..., 1])
    np.subtract(a0 * b1, a1 * b0, out=out[..., 2])
    return out


def fragment_arrays(frag: Fragment) -> tuple[np.ndarray, np.ndarray]:
    """``frag.arrays()``: (vertices (V, 3) float64, faces (F, 3) int64); see :meth:`Fragment.arrays`."""
    return frag.arrays()


def planar_uv(positions: np.ndarray, normals: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """Planar (triplanar-style) UVs from world position (thesis 5.3).

    Each point is projected on the axis plane most perpendicular to its normal:
    |n_y| largest -> (x, z), |n_x| largest -> (z, y), else (x, y).

    Parameters
    ----------
    positions : (N, 3) float
    normals : (N, 3) float
    scale : float
        UV units per metre.

    Returns
    -------
    (N, 2) float64
    """
    p = np.asarray(positions, dtype=np.float64) * scale
    ax = np.argmax(np.abs(np.asarray(normals)), axis=1)
    uv = np.where((ax == 1)[:, None], p[:, [0, 2]], np.where((ax == 0)[:, None], p[:, [2, 1]], p[:, [0, 1]]))
    return uv


class _LazyFragment(Fragment):
    """Fragment whose ``mesh`` and ``hull_vertices`` are built on first access (from ``_geom``)."""

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        if self.__dict__.get("_mesh") is None:
            return self._geom
        return Fragment.arrays(self)

    def _get_mesh(self):
        m = self.__dict__.get("_mesh")
        if m is None:
            v, f = self._geom
            m = trimesh.Trimesh(v, f, process=False, validate=False)
            if self.uv is not None:
                m.visual = trimesh.visual.TextureVisuals(uv=self.uv)
            self.__dict__["_mesh"] = m
        return m

    def _set_mesh(self, value):
        self.__dict__["_mesh"] = value

    def _get_hull(self):
        h = self.__dict__.get("_hull")
        if h is None:
            v = self._geom[0]
            h = support_points(v) if len(v) > tol.MAX_HULL_VERTICES else capped_hull_vertices(v)
            self.__dict__["_hull"] = h
        return h

    def _set_hull(self, value):
        self.__dict__["_hull"] = value

    mesh = property(_get_mesh, _set_mesh)
    hull_vertices = property(_get_hull, _set_hull)

    def __repr__(self):
        v, f = self._geom
        return f"Fragment(vertices={len(v)}, faces={len(f)}, volume={self.volume:.6g}, apex={self.apex})"


def make_fragment(
    vertices: np.ndarray,
    faces: np.ndarray,
    interior: np.ndarray,
    uv: np.ndarray | None = None,
    apex: np.ndarray | None = None,
    source_faces: np.ndarray | None = None,
    *,
    volume: float | None = None,
    center_mass: np.ndarray | None = None,
    lazy: bool = True,
    hull: np.ndarray | None = None,
    convex: bool | None = None,
) -> Fragment:
    """Build a :class:`Fragment` from closed fragment geometry.

    Parameters
    ----------
    vertices : (V, 3) float
        Fragment vertices in the input mesh's frame.
    faces : (F, 3) int
        Closed, consistently and outward-wound triangles into ``vertices``.
    interior : (F,) bool
        True for faces that are not part of the original surface.
    uv : (V, 2) float, optional
        Per-vertex texture coordinates (also attached to ``mesh.visual``).
    apex : (3,) float, optional
        Fan apex (surface method); also the reference point for volume.
    source_faces : (K,) int, optional
        Input-face indices kept by this fragment.
    volume, center_mass : float, (3,) float, optional
        Precomputed mass properties (the caller vouches for them); computed
        here when omitted.
    lazy : bool
        Build the trimesh object and the collider hull on first access.
    hull : (H, 3) float, optional
        Precomputed collider points (H <= ``MAX_HULL_VERTICES``, their convex
        hull is the fragment's hull or a close inner approximation); computed
        lazily with :func:`capped_hull_vertices` when omitted.
    convex : bool, optional
        Whether the fragment is convex, when the caller knows (set as
        ``fragment.convex``; None = unknown).

    Returns
    -------
    Fragment
        ``volume`` > 0 for valid input (not checked here; callers drop dust).
    """
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    interior = np.asarray(interior, dtype=bool)
    if interior.shape != (len(f),):
        raise ValueError(f"interior must have shape ({len(f)},), got {interior.shape}")
    if volume is None or center_mass is None:
        volume, center_mass = mass_properties(v, f, apex)
    sf = np.zeros(0, np.int64) if source_faces is None else np.asarray(source_faces, dtype=np.int64)
    ap = None if apex is None else np.asarray(apex, dtype=np.float64)
    frag = _LazyFragment(
        mesh=None,
        interior=interior,
        volume=float(volume),
        center_mass=np.asarray(center_mass, dtype=np.float64),
        hull_vertices=None,
        uv=None if uv is None else np.asarray(uv, dtype=np.float64),
        apex=ap,
        source_faces=sf,
    )
    frag._geom = (v, f)
    frag.convex = None if convex is None else bool(convex)
    if hull is not None:
        frag.hull_vertices = np.asarray(hull, dtype=np.float64)
    if not lazy:
        frag.mesh  # noqa: B018 - force construction
        frag.hull_vertices  # noqa: B018
    return frag


def _trusted_fragment(v, f, interior, uv, apex, source_faces, volume, center_mass, hull, convex) -> Fragment:
    """:func:`make_fragment` (lazy) for arguments already in its output form, without its checks.

    For batch builders (the surface method's assembly) that hand over C-contiguous float64
    ``v`` / ``uv`` / ``apex`` / ``center_mass`` / ``hull`` (or None), int64 ``f`` / ``source_faces``,
    a bool ``interior`` of one entry per face, a Python float ``volume`` and a bool ``convex``: the
    fragment is the one :func:`make_fragment` returns for them (same attributes, same objects).
    """
    frag = _LazyFragment.__new__(_LazyFragment)
    frag.__dict__.update(
        _mesh=None, interior=interior, volume=volume, center_mass=center_mass, _hull=hull, uv=uv,
        apex=apex, source_faces=source_faces, _geom=(v, f), convex=convex,
    )
    return frag
