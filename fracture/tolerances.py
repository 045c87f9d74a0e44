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

# --- volume method (fracture.volume, fracture.voronoi) ---
#: Seeds closer than this (relative to the bounding-box diagonal) are one seed.
SEED_MERGE_RELATIVE = 1e-9
#: Delaunay tetrahedra with |det| below this times (edge length)**3 are flat and skipped.
TET_DEGENERATE_RELATIVE = 1e-12
#: Distance of the eight Voronoi guard points from the box centre, in bounding-box diagonals.
GUARD_DISTANCE = 2.5
#: Tolerance (relative to the diagonal) for "a cut face lies on its cell's bisector plane".
CUT_PLANE_RELATIVE = 1e-7
#: Rejection sampling gives up after this many rounds (thin or tiny solids).
SEED_SAMPLING_ROUNDS = 40
#: Tree of solid pieces (fracture.volume.solid._Chunk): a child's box is this fraction of its parent's per axis ...
CHUNK_SHRINK = 0.65
#: ... at one of CHUNK_STEPS + 1 evenly spaced offsets per axis.
CHUNK_STEPS = 2
#: Pieces with at most this many triangles are not subdivided further.
CHUNK_MIN_TRIANGLES = 2000
#: Depth limit of the octree of pieces.
CHUNK_MAX_DEPTH = 2
#: Resolution (per axis) of the coarse material grid that tightens cell bounds before clipping.
COARSE_GRID = 16
#: Most closed bodies the volume method merges by boolean union when they touch non-manifoldly.
MAX_UNION_BODIES = 256
#: Voronoi cells are bounded by the region box grown by this fraction of its diagonal (seed mirrors).
CELL_BOX_PAD = 0.01
#: Seeds closer to a box face than this many mean seed spacings get a mirror image across it.
MIRROR_REACH = 1.0
#: A missing piece of the tree is built only when at least this many cells of one call can use it.
CHUNK_MIN_USES = 3
#: Convex fast path (fracture.volume.convexity): solids with at most this many triangles are tested for convexity ...
CONVEX_MAX_FACES = 1024
#: ... and use it when their faces lie on at most this many distinct planes (any count up to the
#: face limit: which convex path runs is the cost model's choice, ``CONVEX_FEW_COST_MS`` below).
CONVEX_MAX_PLANES = 1024
#: Distance (relative to the diagonal) within which a vertex counts as on a plane (coplanar faces, convexity, clipping).
CONVEX_PLANE_RELATIVE = 1e-9
#: Convex fast path: cell vertices come from all seed triples (no Delaunay triangulation) while
#: C(seeds, 3) * (seeds + planes) stays below this (its cost): the measured crossover on the
#: 22-plane thesis cylinder (docs/performance.md).
CONVEX_FEW_SEEDS_WORK = 16_000
#: Cost model of the two convex paths at 100 seeds (ms on the 2-core development machine, fitted on
#: cylinders of 20..256 segments and icospheres of subdivision 1..5, docs/performance.md): the few-plane
#: path costs about ``a + b * faces``; the many-plane path ``a + b * faces * (1 + edge / cell)**2``
#: (``edge`` the longest input edge, ``cell`` the cell size ``(volume / seeds)**(1/3)``: how many
#: cells a triangle spans). The cheaper estimate picks the path.
CONVEX_FEW_COST_MS = (7.0, 0.03)
CONVEX_MANY_COST_MS = (12.0, 0.005)
#: ... where a Voronoi edge counts as parallel to a solid plane when the sine of their angle is below this.
EDGE_PARALLEL_SINE = 1e-12
#: Convex many-plane path (fracture.volume.convex_many): a clipped polygon's point counts as on a cell plane (an
#: interior face's corner) within this fraction of the diagonal (crossings lie on it to rounding).
CONVEX_ON_PLANE_RELATIVE = 1e-12
#: An impact point this close outside the solid (relative to the diagonal) is moved to
#: the surface silently: physics contact points sit on the collision margin, a few mm out.
#: Farther out, the move comes with a FractureWarning.
IMPACT_SNAP_RELATIVE = 1e-2

# --- bonds between fragments (fracture.adjacency) ---
#: Two cut faces lie on one plane when their offsets differ by at most this (relative to the diagonal) ...
BOND_PLANE_RELATIVE = 1e-6
#: ... and their normals are opposite to within this sine.
BOND_NORMAL_SINE = 1e-4
#: Shared areas (and triangles) below this times diagonal**2 are no bond.
BOND_MIN_AREA_RELATIVE = 1e-10
#: A cut face is covered by a neighbour (hidden while the two stay together) when the neighbour's faces
#: overlap all but this fraction of its area.
BOND_COVERED_FRACTION = 1e-6

# --- open meshes (fracture.solid_repair, fracture.winding) ---
#: A mesh whose solid (``w > 1/2``) has less volume than this fraction of its bounding box's encloses
#: no volume (a plane, loose triangles, flat panels) and is refused.
SOLID_MIN_VOLUME_RELATIVE = 1e-6
#: The winding number is sampled this far (relative to the diagonal) off both sides of a face.
WINDING_OFFSET_RELATIVE = 1e-5
#: Faces are sampled to tell which shells bound the solid (at least 4 per shell) until this many
#: solid angles (sample points x triangles) are spent: about 0.5 s on the 2-core machine.
WINDING_SAMPLE_WORK = 16_000_000
#: A shell bounds the solid when at least this fraction of its sampled faces separate w < 1/2 from w > 1/2.
WINDING_SHELL_FRACTION = 0.05
#: The surface method's fragments of a mesh that was not closed as given tile its solid when their
#: volumes, their overlap and what they leave uncovered are each within this of the solid's volume
#: (relative; fracture.solid_repair.tiles), else the volume method breaks it. The rounding of a
#: partition: 1e-3 (the value before) let fans overlap by 0.1 % and leave as much uncovered (a damaged
#: icosphere, 50 seeds).
SURFACE_TILING_RELATIVE = VOLUME_RELATIVE

# --------------------------------------------------------------------------- issue 15: non-convex clipping
#: ``epsilon`` of ``manifold3d.triangulate`` for the cut faces of the non-convex clipping path
#: (:mod:`fracture.volume.clipped`), relative to the mesh diagonal: loops closer than this may
#: be joined; far below any feature the clipping keeps (points are exact lerps of the input).
CLIPPED_TRIANGULATE_RELATIVE = 1e-10
#: Up to this many (cell, mixed triangle) combinations the clipping path finds its candidate pairs
#: by one dense bounding-box test; above, by one ball query of the seeds per triangle.
CLIPPED_DENSE_PAIRS = 1 << 19
#: A non-convex cut-face loop is tried as a fan from this many of its points (spread around it;
#: the first from which every edge turns counter-clockwise); if none, ``manifold3d.triangulate``.
CLIPPED_STAR_APEXES = 6
#: Two surface crossings of one cell edge this close along it (relative to the edge length) may
#: be swapped when their order contradicts the face's boundary (they come from the rounding of
#: two nearly coincident sheets); farther apart, the cell goes to the boolean path instead.
CLIPPED_SWAP_RELATIVE = 1e-9
#: A cell face counts as missing a triangle's plane (its bisector then skipped when the clipping
#: path clips that triangle to the cell) only with every corner farther than this from the plane
#: (relative to the mesh diagonal): far above the rounding of the circumcentres.
CLIPPED_REDUNDANT_RELATIVE = 1e-7
#: That test runs only for the (cell, triangle) pairs violating more planes than this (the pairs
#: that set the number of clipping rounds).
CLIPPED_REDUNDANT_MIN_PLANES = 2
#: Cost model of the clipping path against the boolean path (ms, fitted on the 2-core development
#: machine, 2026-12-16, over bunny, teddy, random_urdfs/014 and tori of 576 to 40,000 triangles at 2
#: to 100 seeds): clipping ``a + b * seeds + c * sqrt(faces)``, booleans ``d * seeds + e * faces``.
#: Booleans come out cheaper only for small meshes at a handful of seeds (014 at 2-5 seeds).
CLIPPED_COST_MS = (2.0, 0.3, 0.1)
BOOLEAN_COST_MS = (0.5, 0.006)

# --- interior material carried over from the input (fracture.material, fracture_mesh(interior=...)) ---
#: A fragment face lies on an input face's plane when their offsets differ by at most this
#: (relative to the diagonal) ...
MATERIAL_PLANE_RELATIVE = 1e-6
#: ... and their normals agree (either orientation) to within this sine.
MATERIAL_NORMAL_SINE = 1e-4
#: Faces with less area than this times diagonal**2 have no trustworthy normal: input faces are not
#: matched against, fragment faces keep the material their method gave them.
MATERIAL_MIN_AREA_RELATIVE = 1e-10
#: A fragment face's centroid is in an input triangle when its smallest barycentric coordinate is at
#: least minus this (on a plane whose input faces differ in material).
MATERIAL_BARY_TOLERANCE = 1e-9
#: Most (fragment face, input triangle) pairs tested at once on such planes (memory bound).
MATERIAL_PAIR_CHUNK = 1 << 20
