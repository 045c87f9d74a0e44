"""fracture: turn one closed triangle mesh into closed fragment meshes.

Pure geometry (numpy, scipy, trimesh, manifold3d); no GL, no physics engine.

>>> import fracture, trimesh
>>> pieces = fracture.fracture_mesh(trimesh.creation.box(), n_seeds=10, seed=0)
>>> all(p.mesh.is_watertight for p in pieces)
True
"""
from .errors import FractureError, FractureWarning, ImpactSnapWarning, UnrepairableMeshError
from .fragment import Fragment
from .api import METHODS, clear_caches, fracture_mesh, precompute, sample_seeds
from .prepare import PreparedMesh, prepare_mesh
from .finish import capped_hull_vertices, fragment_arrays, mass_properties, mass_properties_batch
from .shapes import by_name as shape_by_name, cube, cylinder, icosphere, sphere
from .tolerances import MAX_SEEDS, MAX_TRIANGLES
from .adjacency import Bonds, bonds, bonds_from_arrays

# The public surface: game/ and other users import these names only, never a submodule.
__all__ = [
    "fracture_mesh", "precompute", "sample_seeds", "clear_caches", "METHODS", "MAX_SEEDS", "MAX_TRIANGLES",
    "prepare_mesh", "PreparedMesh", "Fragment",
    "FractureError", "UnrepairableMeshError", "FractureWarning", "ImpactSnapWarning",
    "capped_hull_vertices", "fragment_arrays", "mass_properties", "mass_properties_batch",
    "shape_by_name", "cube", "cylinder", "icosphere", "sphere",
    "Bonds", "bonds", "bonds_from_arrays",
]
