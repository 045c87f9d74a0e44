"""Fragment finishing shared by every fracture method.

:func:`make_fragment` turns raw fragment geometry into a :class:`Fragment`:
the trimesh mesh (built with ``process=False``: no merging, no reordering, the
arrays are used as given), volume and centre of mass (divergence theorem,
numpy), and the convex-hull vertices for a physics collider (scipy
``ConvexHull``, capped to ``tolerances.MAX_HULL_VERTICES`` by farthest-point
subsampling of the hull vertices and re-hulling).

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

__all__ = ["make_fragment", "mass_properties", "capped_hull_vertices", "planar_uv"]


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
        H <= cap. When the hull has more than ``cap`` vertices, ``cap`` of them
        are chosen by farthest-point sampling and re-hulled (so the result is
        again exactly the vertex set of a convex hull). Degenerate (flat)
        input returns the unique points, capped the same way.
    """
    cap = tol.MAX_HULL_VERTICES if cap is None else int(cap)
    p = np.asarray(points, dtype=np.float64)
    try:
        hv = p[ConvexHull(p).vertices]
    except (QhullError, ValueError):
        hv = np.unique(p, axis=0)
    if len(hv) <= cap:
        return hv
    # farthest-point sampling, start at the point farthest from the centroid
    d = np.linalg.norm(hv - hv.mean(axis=0), axis=1)
    chosen = [int(np.argmax(d))]
    dist = np.linalg.norm(hv - hv[chosen[0]], axis=1)
    for _ in range(cap - 1):
        i = int(np.argmax(dist))
        chosen.append(i)
        np.minimum(dist, np.linalg.norm(hv - hv[i], axis=1), out=dist)
    sub = hv[np.array(chosen)]
    try:
        return sub[ConvexHull(sub).vertices]
    except (QhullError, ValueError):
        return sub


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
    """Fragment whose ``mesh`` and ``hull_vertices`` are built on first access."""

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
            h = capped_hull_vertices(self._geom[0])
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
    if not lazy:
        frag.mesh  # noqa: B018 - force construction
        frag.hull_vertices  # noqa: B018
    return frag
