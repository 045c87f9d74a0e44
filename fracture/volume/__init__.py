"""The volume method: true 3D Voronoi cells clipped to the solid.

Removes the thesis's main limits (sections 4.4, 6.4, 7): cells are real 3D
convex Voronoi regions instead of 2D XZ-projected triangle groups, the cut
faces are planar bisectors instead of fans to a centre apex, fragment count
follows the seed count rather than the triangle count, non-convex solids work
(a cell that meets the solid in several islands gives one fragment per
island), and impact-localised fracture is supported.

Algorithm, one module per step or strategy
-------------------------------------------
1. :mod:`~fracture.volume.solid`: :func:`fracture.prepare_mesh` welds /
   validates / repairs the input once; the result, its ``manifold3d.Manifold``
   and everything derived from the mesh alone are cached per mesh content.
2. :mod:`~fracture.volume.seeds`: seeds uniform in the solid, dense around an
   impact point, or given explicitly.
3. Cells: :func:`fracture.voronoi.voronoi_cells` (one qhull Delaunay call,
   cell vertices = circumcentres, cells bounded by the padded bounding box).
4. Cutting the cells with the solid, by the first path that takes them
   (:mod:`~fracture.volume.dispatch`):

   * :mod:`~fracture.volume.convex_few`: a convex solid with few face planes
     is the intersection of its half-spaces; every cell ∩ solid by vertex
     enumeration, no boolean;
   * :mod:`~fracture.volume.convex_many`: any other convex solid; the input
     triangles clipped to the cells, no boolean;
   * :mod:`~fracture.volume.clipped`: any other closed solid (non-convex), where
     a cost model prefers it: the input triangles clipped to the cells, the cut
     faces built from the clipped edges and the cell edges inside the solid,
     islands as separate fragments (closure and islands:
     :mod:`~fracture.volume.islands`); manifold3d only for the cells it cannot
     build exactly;
   * :mod:`~fracture.volume.boolean`: one manifold3d intersection per cell
     (smaller solid pieces, cells taken whole, composed colour classes on big
     meshes), islands as separate fragments.

5. Faces on the input surface are exterior (input UVs, ``source_faces``);
   faces on cell planes are ``interior`` with planar UVs of their cut plane.

Impact-localised fracture (``impact`` and ``radius``)
-----------------------------------------------------
All seeds are placed in the ball of ``radius`` around the impact (radial
density falling off as 1/distance). Every seed is mirrored across the ball's
sphere and a ring of guard sites sits at twice the radius, so the union of
the seeds' cells (the *near region*) approximates the ball. The near region
intersected with the solid breaks into one fragment per cell (and island);
the *far part* ``solid - union(near cells)`` stays whole: one fragment per
connected island of it (exactly one for a solid the ball does not cut
apart). Without ``radius`` the seeds fill the whole solid with density
falling off with distance from the impact and every cell is a fragment.
An impact point outside the solid is moved to the nearest surface point
with an ImpactSnapWarning (a FractureWarning).

Measurements behind the design choices (which path where, crossovers,
alternatives that were slower) are in ``docs/performance.md``.
"""
from .dispatch import FAR, VolumeFracture, fracture_volume, fracture_volume_detailed
from .seeds import sample_in_solid
from .solid import clear_cache, solid_for

__all__ = ["fracture_volume", "fracture_volume_detailed", "VolumeFracture", "FAR", "solid_for", "sample_in_solid",
           "clear_cache"]
