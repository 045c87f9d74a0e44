"""Every numeric tolerance the fracture library uses, in one place.

Lengths are in metres, volumes in cubic metres; relative tolerances are
dimensionless. Change a value here, never inline in an algorithm.
"""

#: Vertices closer than this (relative to the bounding-box diagonal) are welded.
WELD_RELATIVE = 1e-8
#: Triangles with area below this (relative to diagonal**2) are degenerate.
DEGENERATE_AREA_RELATIVE = 1e-14
#: Signed apex-to-face distance (relative to the diagonal) that still counts as
#: "seen from the inside"; anything smaller is treated as a zero-volume sliver.
APEX_VISIBILITY_RELATIVE = 1e-9
#: How deep (as a fraction of the local inscribed depth) a patch apex may sit.
APEX_DEPTH_FRACTION = 0.5
#: Maximum convex-hull vertices handed to a physics engine for one collider.
MAX_HULL_VERTICES = 64
#: Fragment volume below this (relative to the input volume) is discarded as dust.
MIN_FRAGMENT_VOLUME_RELATIVE = 1e-9
#: Relative tolerance for "volumes sum to the input volume".
VOLUME_RELATIVE = 1e-6
#: Largest seed count accepted by fracture_mesh.
MAX_SEEDS = 10_000
#: Largest triangle count accepted by fracture_mesh (beyond: refused, see FractureError).
MAX_TRIANGLES = 2_000_000
