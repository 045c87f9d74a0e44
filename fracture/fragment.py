"""The Fragment record returned by every fracture method."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh


@dataclass(eq=False)
class Fragment:
    """One closed piece of a fractured mesh.

    Attributes
    ----------
    mesh : trimesh.Trimesh
        Closed, consistently wound, outward-facing, positive volume; in the
        same frame as the input mesh (no recentring).
    interior : (F,) bool
        One per face of ``mesh``: True where the face is new (a cut or cap
        face), False where it is part of the original surface.
    uv : (V, 2) float or None
        Texture coordinates per vertex of ``mesh``: the input's UVs on surface
        faces, planar UVs from position on interior faces. None when not computed.
    volume : float
        Volume in m^3 (positive).
    center_mass : (3,) float
        Centre of mass for uniform density, in the mesh frame.
    hull_vertices : (H, 3) float
        Convex-hull vertices for a physics collider, H <= tolerances.MAX_HULL_VERTICES.
    apex : (3,) float or None
        For the surface method, the apex the fragment was fanned to.
    source_faces : (K,) int
        Indices of input faces that ended up in this fragment (surface method: exactly
        the original triangles it keeps).
    """

    mesh: trimesh.Trimesh
    interior: np.ndarray
    volume: float
    center_mass: np.ndarray
    hull_vertices: np.ndarray
    uv: np.ndarray | None = None
    apex: np.ndarray | None = None
    source_faces: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
