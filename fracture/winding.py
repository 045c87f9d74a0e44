"""Exact generalized winding number of a triangle soup (Jacobson et al. 2013).

For a closed, outward-wound mesh the winding number is 1 inside and 0
outside; for open, multi-shell or self-intersecting input it is a smooth
field that still says "inside" where it exceeds 1/2. Each triangle
contributes its signed solid angle seen from the query point (Van Oosterom and
Strackee 1983), summed and divided by 4 pi. Exact, O(points x triangles):
the meshes this library repairs are small (thousands of triangles), and the
evaluation is chunked over points so memory stays bounded.

Only numpy is used.
"""
from __future__ import annotations

import numpy as np

__all__ = ["winding_number", "solid_angles"]

#: Elements (points x triangles) per chunk: small enough that the ~20 temporaries stay in cache
#: (measured on the 2-core machine: 60-90 ns per element, against 160-300 ns at 1 << 16 and above).
_CHUNK_ELEMENTS = 1 << 12


def solid_angles(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Signed solid angle of every triangle seen from every point.

    Parameters
    ----------
    points : (P, 3) float
    triangles : (T, 3, 3) float
        Corner positions; counter-clockwise seen from the side with positive angles.

    Returns
    -------
    (P, T) float64
        In steradians, in (-2 pi, 2 pi); positive where the point is behind the
        triangle (on the side its normal points away from).
    """
    p = np.asarray(points, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.float64)
    return _angles(p, _corners(t))


def _corners(t: np.ndarray) -> np.ndarray:
    """(T, 3, 3) corners -> (9, 1, T) contiguous rows ax, ay, az, bx, ..., cz (for broadcasting)."""
    return np.ascontiguousarray(t.reshape(-1, 9).T)[:, None, :]


def _angles(p: np.ndarray, c9: np.ndarray) -> np.ndarray:
    """Solid angles (P, T) of points (P, 3) against corners from :func:`_corners`."""
    # one (P, T) array per coordinate: plain elementwise ops, no (P, T, 3) temporaries or einsum
    px, py, pz = p[:, 0, None], p[:, 1, None], p[:, 2, None]
    ax, ay, az = c9[0] - px, c9[1] - py, c9[2] - pz
    bx, by, bz = c9[3] - px, c9[4] - py, c9[5] - pz
    cx, cy, cz = c9[6] - px, c9[7] - py, c9[8] - pz
    la = np.sqrt(ax * ax + ay * ay + az * az)
    lb = np.sqrt(bx * bx + by * by + bz * bz)
    lc = np.sqrt(cx * cx + cy * cy + cz * cz)
    num = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
    den = (la * lb * lc + (ax * bx + ay * by + az * bz) * lc
           + (bx * cx + by * cy + bz * cz) * la + (cx * ax + cy * ay + cz * az) * lb)
    return 2.0 * np.arctan2(num, den)


def winding_number(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Generalized winding number of the triangles ``vertices[faces]`` at ``points``.

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int
    points : (P, 3) float

    Returns
    -------
    (P,) float64
        About 1 inside and 0 outside an outward-wound closed mesh (n inside n
        nested or overlapping shells); fractional near holes. "Inside" is
        ``w > 0.5``. Points on a triangle get an undefined but finite value.
    """
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces, dtype=np.int64)]
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    out = np.zeros(len(pts))
    if len(tri) == 0 or len(pts) == 0:
        return out
    # centre the data: the formula's products lose digits far from the origin
    ref = tri.reshape(-1, 3).mean(axis=0)
    tri = tri - ref
    pts = pts - ref
    c9 = _corners(tri)
    step = max(1, _CHUNK_ELEMENTS // len(tri))
    for s in range(0, len(pts), step):  # loop over point chunks only, bounded memory
        out[s:s + step] = _angles(pts[s:s + step], c9).sum(axis=1)
    return out / (4.0 * np.pi)
