"""The Fragment record returned by every fracture method."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh


@dataclass(eq=False)
class Fragment:
    """One closed piece of a fractured mesh.

    What a game needs from a fragment is public here: :meth:`arrays` (the
    triangle arrays for rendering and physics, without building the trimesh
    object), ``volume`` / ``center_mass`` (mass properties), ``hull_vertices``
    (collider points) and ``convex`` (whether those points' hull *is* the
    fragment). Fragments returned by :func:`fracture.fracture_mesh` build
    ``mesh`` and ``hull_vertices`` lazily, on first access.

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
        Convex-hull vertices for a physics collider, H <= tolerances.MAX_HULL_VERTICES:
        the exact hull's vertices, or (above that cap) support points whose hull
        is a close inner approximation of it.
    apex : (3,) float or None
        For the surface method, the apex the fragment was fanned to.
    source_faces : (K,) int
        Indices of input faces that ended up in this fragment (surface method: exactly
        the original triangles it keeps).
    convex : bool or None
        True when the fracture method has established that the fragment is
        convex (the volume method's convex paths; the surface method, where
        it could confirm it): one convex collider around ``hull_vertices`` is
        then exact. False from the surface method otherwise (not convex, or too
        large to confirm cheaply). None when the method does not know (the
        volume method's boolean path, fragments built by hand).
    """

    mesh: trimesh.Trimesh
    interior: np.ndarray
    volume: float
    center_mass: np.ndarray
    hull_vertices: np.ndarray
    uv: np.ndarray | None = None
    apex: np.ndarray | None = None
    source_faces: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    convex: bool | None = None

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """The fragment's triangles as arrays, for rendering and physics.

        Returns
        -------
        vertices : (V, 3) float64
            In the input mesh's frame.
        faces : (F, 3) int64
            Closed, outward-wound triangles into ``vertices``; aligned with
            ``interior``.

        Notes
        -----
        A lazy fragment returns the arrays it was built from and does not
        build ``mesh``; the arrays are shared, not copied: do not modify them.
        """
        m = self.mesh
        return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)
