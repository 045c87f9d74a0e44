"""fracture: turn one closed triangle mesh into closed fragment meshes.

Pure geometry (numpy, scipy, trimesh, manifold3d); no GL, no physics engine.

>>> import fracture, trimesh
>>> pieces = fracture.fracture_mesh(trimesh.creation.box(), n_seeds=10, seed=0)
>>> all(p.mesh.is_watertight for p in pieces)
True
"""
from .errors import FractureError, FractureWarning, ImpactSnapWarning
from .fragment import Fragment
from .api import fracture_mesh, METHODS
from .prepare import precompute

__all__ = ["fracture_mesh", "precompute", "Fragment", "FractureError", "FractureWarning", "ImpactSnapWarning", "METHODS"]
