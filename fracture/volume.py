"""The volume method: true 3D Voronoi cells clipped to the solid.

Removes the thesis's main limits (sections 4.4, 6.4, 7): cells are real 3D
convex Voronoi regions instead of 2D XZ-projected triangle groups, the cut
faces are planar bisectors instead of fans to a centre apex, fragment count
follows the seed count rather than the triangle count, non-convex solids work
(a cell that meets the solid in several islands gives one fragment per
island), and impact-localised fracture is supported.

Algorithm
---------
1. :func:`fracture.prepare.prepare_mesh` welds / validates / repairs the
   input once; the result and its ``manifold3d.Manifold`` (built once, with
   per-vertex UVs as vertex properties, the prepared face index as
   ``face_id`` and a reserved ``run_original_id``) are cached per mesh
   content, so repeated fractures of one mesh (the real-time case: a prop
   breaking again and again) skip this step.
2. Seeds: uniform in the solid (vectorised rejection sampling in the
   bounding box with :class:`fracture.voronoi.ParityGrid`), or dense around
   an impact point, or given explicitly.
3. Cells: :func:`fracture.voronoi.voronoi_cells` (one qhull Delaunay call,
   cell vertices = circumcentres, cells bounded by the padded bounding box),
   each cell a ``Manifold.hull_points``.
4. Clipping, one manifold3d intersection per cell, except:

   * on big meshes, cells that surely miss the surface (a voxel occupancy
     table of the surface triangles' boxes) and whose seed is inside are
     wholly inside the solid: their hull is the fragment, no boolean;
   * on big meshes (more than ``CHUNK_MIN_TRIANGLES``) a cell is intersected
     with the smallest piece ``solid ∩ box`` of a lazily built, cached tree
     of overlapping boxes that contains the cell's conservative material box
     (:class:`_Chunk`), not with the whole solid: a boolean's cost grows
     with the triangle count of its operands;
   * big-mesh cells left with the whole solid are coloured (no two Delaunay
     neighbours alike) and each colour class is one composed operand.

   ``decompose()`` splits a cell's result into islands (one fragment each).
   Measured alternatives that were slower here: clipping by the cell's
   planes with ``trim_by_plane``, and colour classes on small meshes or on
   pieces (manifold3d holds the GIL, so threads do not help either:
   re-measured with manifold3d 3.5, 2 threads ran 40 booleans no faster).

   **Convex fast path.** A convex solid with few face planes (at most
   ``CONVEX_MAX_PLANES`` distinct planes among at most ``CONVEX_MAX_FACES``
   triangles, UVs one affine map per plane; detected once and cached with the
   solid) is the intersection of its face half-spaces, so every fragment is
   one convex polytope: cell ∩ half-spaces. No boolean runs. All cells are
   intersected with the solid at once by vertex enumeration
   (:func:`_convex_enumerate`: cell corners inside the solid, Voronoi edges
   clipped to the solid, solid edges walked through the cells, solid corners
   by nearest seed; each vertex knows the planes it lies on, a face is the
   vertices of one plane ordered by angle), with no per-plane rounds. With few
   seeds (``CONVEX_FEW_SEEDS_WORK``) the cell corners and edges come from all
   seed triples instead (:func:`_convex_enumerate_seeds`: each triple's
   equidistant line clipped by the other seeds' bisectors and the solid's
   planes), and qhull never runs. Where a
   vertex comes within tolerance of another plane (touching configurations)
   or a polytope is not closed by index, the cells' exact polygon faces from
   :func:`fracture.voronoi.cell_faces` are clipped instead, one vectorised
   Sutherland-Hodgman round per step, each unfinished cell by its most
   violated plane (crossing points shared by edge key; the cap is one polygon
   per cell). Faces on a solid plane are exterior (``source_faces``:
   the plane's input triangles they overlap, by a separating-axis test; UVs
   from the plane's affine map), the rest interior. Mass properties, hull
   points (a convex fragment's vertices) and per-fragment arrays are computed
   for all fragments in one pass. The path declines (the manifold path runs)
   for flat Delaunay tetrahedra at a seed (cospherical seeds, e.g. a grid),
   for localised fracture (``radius``), and when the summed volume misses the
   solid's by more than ``10 * VOLUME_RELATIVE``.

   **Convex many-plane path.** A convex solid the few-plane path does not
   take (more planes or faces; convexity from a local test at every edge of
   the one-body mesh, cached) is fractured without booleans as well
   (:func:`_fracture_convex_many`): a triangle whose corners all lie in one
   cell (nearest seed) is kept whole; every other triangle is clipped by the
   planes of each cell it can reach (its corners' cells, their neighbours
   within the longest edge, then the cell across every plane such a pair
   violates, until no pair is new; Sutherland-Hodgman, vectorised over
   (triangle, cell) pairs, crossings computed from the lexicographically
   smaller end so triangles sharing an edge share the crossing's bits). The
   exterior faces are therefore pieces of the input triangles themselves
   (exact area, exact ``source_faces``, UVs by barycentric interpolation in
   their triangle). Each interior face (cell face ∩ solid, convex) is the
   clipped polygons' crossing points on that bisector plus the cell corners
   inside the solid on it, ordered by angle. Every fragment is checked to be
   closed by index (each directed edge has its reverse once) and the volumes
   to sum to the solid's; otherwise the manifold path runs. Same declines as
   the few-plane path (``radius``, ``convex_path=False``).
5. Faces whose ``run_original_id`` is the solid's are exterior (input
   normals, interpolated input UVs, ``face_id`` gives ``source_faces``);
   all others come from cell planes and are flagged ``interior`` with planar
   UVs of their cut plane.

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
"""
from __future__ import annotations

from typing import NamedTuple

import warnings
from collections import OrderedDict
from dataclasses import dataclass, field

import manifold3d as m3
import numpy as np
import trimesh

from . import tolerances as tol
from .errors import FractureError, FractureWarning, ImpactSnapWarning
from .finish import _trusted_fragment, cross3, make_fragment, planar_uv, support_points_batch
from .fragment import Fragment
from .prepare import PreparedMesh, edge_topology, prepare_mesh
from .voronoi import ParityGrid, VoronoiCells, cell_faces, dedupe_seeds, voronoi_cells

__all__ = ["fracture_volume", "fracture_volume_detailed", "VolumeFracture", "solid_for", "sample_seeds"]

FAR = -1  #: ``VolumeFracture.cell`` value of the far part's fragments


def _dots(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, M) dot products of rows of ``a`` (N, 3) and ``b`` (M, 3).

    ``einsum`` rather than ``a @ b.T``: for these small, skinny products the
    threaded BLAS call costs milliseconds on a busy 2-core machine.
    """
    return np.einsum("ij,kj->ik", a, b)


@dataclass(eq=False)
class _Solid:
    prep: PreparedMesh
    manifold: m3.Manifold
    run_id: int
    lo: np.ndarray
    hi: np.ndarray
    has_uv: bool
    _grid: ParityGrid | None = None
    _trimesh: trimesh.Trimesh | None = None

    @property
    def grid(self) -> ParityGrid:
        if self._grid is None:
            self._grid = ParityGrid(self.prep.vertices, self.prep.faces)
        return self._grid

    _occ: tuple | None = None
    _root: "_Chunk | None" = None

    @property
    def occupancy(self) -> tuple:
        """(origin (3,), voxel (3,), G, prefix (G+1, G+1, G+1) int64): voxels touched by
        surface-triangle bounding boxes, as a 3D summed-area table."""
        if self._occ is None:
            v, f = self.prep.vertices, self.prep.faces
            g = int(np.clip(round(2.0 * len(f) ** (1.0 / 3.0)), 4, 64))
            origin = self.lo
            vox = np.maximum(self.hi - self.lo, 1e-300) / g
            t = v[f]
            i0 = np.clip(np.floor((t.min(axis=1) - origin) / vox).astype(np.int64), 0, g - 1)
            i1 = np.clip(np.floor((t.max(axis=1) - origin) / vox).astype(np.int64), 0, g - 1)
            occ = np.zeros((g, g, g), np.int64)
            ext = i1 - i0 + 1
            cnt = ext.prod(axis=1)
            tri = np.repeat(np.arange(len(f)), cnt)
            k = np.arange(len(tri)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
            e = ext[tri]
            ix = i0[tri, 0] + k % e[:, 0]
            iy = i0[tri, 1] + (k // e[:, 0]) % e[:, 1]
            iz = i0[tri, 2] + k // (e[:, 0] * e[:, 1])
            occ[ix, iy, iz] = 1
            pre = np.zeros((g + 1, g + 1, g + 1), np.int64)
            pre[1:, 1:, 1:] = occ.cumsum(0).cumsum(1).cumsum(2)
            self._occ = (origin, vox, g, pre)
        return self._occ

    def surface_free(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """(C,) bool: boxes ``[lo[c], hi[c]]`` (C, 3) that meet no surface-triangle
        bounding box (conservative: True means the box surely misses the surface)."""
        origin, vox, g, pre = self.occupancy
        a = np.clip(np.floor((lo - origin) / vox).astype(np.int64), 0, g - 1)
        b = np.clip(np.floor((hi - origin) / vox).astype(np.int64), 0, g - 1) + 1
        x0, y0, z0 = a.T
        x1, y1, z1 = b.T
        n = (pre[x1, y1, z1] - pre[x0, y1, z1] - pre[x1, y0, z1] - pre[x1, y1, z0]
             + pre[x0, y0, z1] + pre[x0, y1, z0] + pre[x1, y0, z0] - pre[x0, y0, z0])
        inside_bbox = (lo > self.lo).all(axis=1) & (hi < self.hi).all(axis=1)
        return (n == 0) & inside_bbox

    _coarse: tuple | None = None

    @property
    def coarse(self) -> tuple:
        """(material (G, G, G) bool, voxel (3,)): coarse voxels that may hold solid
        material (touched by a surface-triangle bounding box, or centre inside)."""
        if self._coarse is None:
            g = tol.COARSE_GRID
            v, f = self.prep.vertices, self.prep.faces
            vox = np.maximum(self.hi - self.lo, 1e-300) / g
            t = v[f]
            i0 = np.clip(np.floor((t.min(axis=1) - self.lo) / vox).astype(np.int64), 0, g - 1)
            i1 = np.clip(np.floor((t.max(axis=1) - self.lo) / vox).astype(np.int64), 0, g - 1)
            ext = i1 - i0 + 1
            cnt = ext.prod(axis=1)
            tri = np.repeat(np.arange(len(f)), cnt)
            k = np.arange(len(tri)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
            e = ext[tri]
            occ = np.zeros((g, g, g), bool)
            occ[i0[tri, 0] + k % e[:, 0], i0[tri, 1] + (k // e[:, 0]) % e[:, 1], i0[tri, 2] + k // (e[:, 0] * e[:, 1])] = True
            idx = np.stack(np.meshgrid(np.arange(g), np.arange(g), np.arange(g), indexing="ij"), axis=-1).reshape(-1, 3)
            centres = self.lo + (idx + 0.5) * vox
            mat = occ.reshape(-1).copy()
            mat[~mat] = self.grid.contains(centres[~mat])
            self._coarse = (mat.reshape(g, g, g), vox)
        return self._coarse

    def material_box(self, normals: np.ndarray, offsets: np.ndarray, lo: np.ndarray, hi: np.ndarray):
        """Conservative bounding box of ``cell ∩ solid``.

        Parameters
        ----------
        normals, offsets : (k, 3), (k,)
            The cell is ``normals @ x <= offsets``.
        lo, hi : (3,)
            Bounding box of the cell clipped to the solid's box.

        Returns
        -------
        lo, hi : (3,) ; ``lo > hi`` somewhere when the cell surely misses the solid.
        """
        mat, vox = self.coarse
        g = mat.shape[0]
        a = np.clip(np.floor((lo - self.lo) / vox).astype(np.int64), 0, g - 1)
        b = np.clip(np.floor((hi - self.lo) / vox).astype(np.int64), 0, g - 1) + 1
        sub = mat[a[0]:b[0], a[1]:b[1], a[2]:b[2]]
        ijk = np.argwhere(sub)
        if len(ijk) == 0:
            return hi, lo
        half = 0.5 * vox
        cs = self.lo + (ijk + a + 0.5) * vox
        if len(normals):
            slack = np.einsum("ij,j->i", np.abs(normals), half)
            cs = cs[(_dots(cs, normals) - offsets <= slack).all(axis=1)]
        if len(cs) == 0:
            return hi, lo
        return np.maximum(lo, cs.min(axis=0) - half), np.minimum(hi, cs.max(axis=0) + half)

    def material_boxes(self, cells: VoronoiCells, which: np.ndarray, lo: np.ndarray, hi: np.ndarray):
        """:meth:`material_box` of cells ``which`` with clipped boxes ``lo``/``hi`` (C, 3)."""
        out_lo, out_hi = lo.copy(), hi.copy()
        for k, i in enumerate(which):
            pn, pd = cells.planes(int(i))
            out_lo[k], out_hi[k] = self.material_box(pn, pd, lo[k], hi[k])
        return out_lo, out_hi

    @property
    def root(self) -> "_Chunk":
        if self._root is None:
            pad = 1e-6 * self.prep.diagonal
            self._root = _Chunk(self.lo - pad, self.hi + pad, self.manifold, 0)
        return self._root

    _convex: "_ConvexSolid | bool | None" = None

    @property
    def convex(self) -> "_ConvexSolid | None":
        """The solid's plane description when it is convex with few planes (cached), else None."""
        if self._convex is None:
            self._convex = _convex_solid(self.prep) or False
        return self._convex or None

    _convex_many: bool | None = None
    _support_ids: np.ndarray | None = None
    _edge_max: float | None = None

    @property
    def convex_many(self) -> bool:
        """Whether the solid is convex with more planes than the few-plane path takes (cached)."""
        if self._convex_many is None:
            self._convex_many = self.convex is None and _convex_many(self.prep)
        return self._convex_many

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(Q,) bool: which of ``points`` (Q, 3) lie strictly inside the solid.

        A convex solid with few planes is tested against its planes (one
        (G, Q) product); anything else goes to the ray-parity grid. Why: the
        impact-weighted seed sampling tests thousands of candidates, and on
        the thesis cylinder the grid spent ~3.5 ms on them, the planes ~0.1 ms.
        """
        cs = self.convex
        if cs is None:
            return self.grid.contains(points)
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        # (G, Q) layout: the reduction over planes runs along contiguous rows (~2x faster)
        return (cs.normals @ p.T < cs.offsets[:, None]).all(axis=0)

    def surface_point(self, p: np.ndarray) -> tuple[np.ndarray, float]:
        """Nearest surface point to ``p`` (3,) (a point not strictly inside) and its distance.

        On a convex few-plane solid, a point outside exactly one plane whose projection onto it
        lies inside the others projects there (that plane supports the solid at the projection:
        the exact nearest point), and a point within ``CONVEX_PLANE_RELATIVE`` of every plane it
        violates is on the surface already; anything else asks trimesh's closest-point query.
        """
        cs = self.convex
        if cs is not None:
            eps = tol.CONVEX_PLANE_RELATIVE * self.prep.diagonal
            d = cs.normals @ p - cs.offsets
            out = np.flatnonzero(d > 0)
            if len(out) == 0 or d[out].max() <= eps:
                return p, max(float(d.max()), 0.0)
            if len(out) == 1:
                g = out[0]
                q = p - d[g] * cs.normals[g]
                if (cs.normals @ q - cs.offsets).max() <= eps:
                    return q, float(d[g])
        cp, dist, _ = trimesh.proximity.closest_point(self.mesh, p[None])
        return cp[0], float(dist[0])

    @property
    def mesh(self) -> trimesh.Trimesh:
        if self._trimesh is None:
            self._trimesh = trimesh.Trimesh(self.prep.vertices, self.prep.faces, process=False, validate=False)
        return self._trimesh


class _Chunk:
    """Node of a lazily built tree of overlapping pieces ``solid ∩ box``.

    A child's box is ``CHUNK_SHRINK`` times its parent's along each axis and
    starts at one of ``CHUNK_STEPS + 1`` evenly spaced positions (so any
    interval up to ``CHUNK_SHRINK - 1 / CHUNK_STEPS`` of the parent's extent
    fits one child). A cell whose (conservative) extent fits strictly inside a
    child's box is intersected with that child's piece instead of the whole
    solid: the same result (the cell never reaches the piece's box faces), a
    much smaller boolean. Pieces are built on first use and kept with the
    cached solid, so repeated fractures of one mesh reuse them.
    """

    __slots__ = ("lo", "hi", "piece", "depth", "children", "wanted", "ntri")

    def __init__(self, lo, hi, piece, depth):
        self.lo, self.hi, self.piece, self.depth = lo, hi, piece, depth
        self.children = {}
        self.wanted = {}
        self.ntri = piece.num_tri()

    def find(self, lo: np.ndarray, hi: np.ndarray) -> "_Chunk":
        """Deepest existing chunk whose box strictly contains ``[lo, hi]``.

        A child that does not exist yet is asked for (``wanted`` counter,
        kept across calls) and built once it has been asked for
        ``CHUNK_MIN_USES`` times: a one-off fracture builds only the pieces
        several of its cells share, repeated fractures grow the tree where
        they need it.
        """
        node = self
        steps = tol.CHUNK_STEPS
        while node.ntri > tol.CHUNK_MIN_TRIANGLES and node.depth < tol.CHUNK_MAX_DEPTH:
            ext = node.hi - node.lo
            size = tol.CHUNK_SHRINK * ext
            stride = (ext - size) / steps
            j = np.clip(np.floor((lo - node.lo) / stride), 0, steps).astype(np.int64)
            blo = node.lo + j * stride
            bhi = blo + size
            if not ((lo > blo).all() and (hi < bhi).all()):
                break
            key = tuple(j.tolist())
            c = node.children.get(key)
            if c is None:
                node.wanted[key] = node.wanted.get(key, 0) + 1
                if node.wanted[key] < tol.CHUNK_MIN_USES:
                    break
                box = m3.Manifold.cube(tuple(bhi - blo)).translate(tuple(blo))
                c = _Chunk(blo, bhi, node.piece ^ box, node.depth + 1)
                node.children[key] = c
            node = c
        return node


_CACHE: OrderedDict = OrderedDict()
_CACHE_SIZE = 16


def _cache_key(mesh: trimesh.Trimesh):
    uv = getattr(getattr(mesh, "visual", None), "uv", None)
    uvh = None
    if uv is not None:
        try:
            uvh = hash(np.ascontiguousarray(uv).tobytes())
        except Exception:  # pragma: no cover - exotic visuals
            return None
    return (hash(mesh), uvh)


def solid_for(mesh: trimesh.Trimesh) -> _Solid:
    """Prepared mesh and its Manifold for ``mesh``, cached by mesh content.

    Parameters
    ----------
    mesh : trimesh.Trimesh

    Returns
    -------
    _Solid
        ``.prep`` (PreparedMesh), ``.manifold`` (manifold3d.Manifold of the
        prepared mesh, vertex properties ``x y z [u v]``), ``.run_id`` (its
        original id), ``.grid`` (ParityGrid), ``.lo``/``.hi`` (bounds).

    Raises
    ------
    FractureError
        From :func:`prepare_mesh`, or when manifold3d rejects the prepared mesh.

    Warns
    -----
    FractureWarning
        The repairs ``prepare_mesh`` made (re-issued on cache hits).
    """
    key = _cache_key(mesh)
    if key is not None and key in _CACHE:
        _CACHE.move_to_end(key)
        s = _CACHE[key]
        for msg in s.prep.repairs:
            if "dropped" not in msg:  # prepare_mesh warns for repairs, not for dropped degenerates
                warnings.warn(msg, FractureWarning, stacklevel=3)
        return s
    try:
        prep = prepare_mesh(mesh)
    except FractureError as exc:
        prep = _union_of_bodies(mesh, exc)
    else:
        # several bodies that overlap (e.g. convex-decomposition collision
        # meshes): the solid is their union
        bodies = _body_manifold(prep).decompose() if _n_bodies(prep) > 1 else []
        if len(bodies) > 1:
            union_vol = m3.Manifold.batch_boolean(bodies, m3.OpType.Add).volume()
            if abs(union_vol - prep.volume) > tol.VOLUME_RELATIVE * prep.volume:
                merged = _merge_parts(
                    bodies,
                    f"mesh has {len(bodies)} overlapping bodies ({prep.volume:.6g} m^3 summed, "
                    f"{union_vol:.6g} m^3 as a union); merged them with a boolean union into one solid",
                )
                if merged is not None:
                    prep = merged
    v, f = prep.vertices, prep.faces
    has_uv = prep.uv is not None
    props = np.hstack([v, prep.uv]) if has_uv else v
    rid = m3.Manifold.reserve_ids(1)
    mm = m3.Mesh64(
        np.ascontiguousarray(props, dtype=np.float64),
        np.ascontiguousarray(f, dtype=np.uint64),
        run_index=np.array([0, 3 * len(f)], np.uint64),
        run_original_id=np.array([rid], np.uint32),
        face_id=np.arange(len(f), dtype=np.uint64),
    )
    man = m3.Manifold(mm)
    if man.status() != m3.Error.NoError:
        raise FractureError(f"manifold3d rejects the prepared mesh ({man.status()}); it is not a closed 2-manifold")
    s = _Solid(prep=prep, manifold=man, run_id=rid, lo=v.min(axis=0), hi=v.max(axis=0), has_uv=has_uv)
    if key is not None:
        _CACHE[key] = s
        if len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    return s


def _union_of_bodies(mesh: trimesh.Trimesh, exc: FractureError) -> PreparedMesh:
    """Second chance for a mesh ``prepare_mesh`` rejects as non-manifold.

    Collision meshes such as pybullet's ``objects/mug_col.obj`` are several
    closed bodies that touch along edges: after welding those edges have
    four faces, which is not a 2-manifold. Faces are grouped into bodies by
    adjacency through shared vertex indices (as stored, before welding),
    each body is prepared on its own, and the bodies are merged with a manifold3d boolean union into
    one closed solid (a FractureWarning says so). Input UVs are dropped on
    this path; ``face_index`` still maps to the input faces.

    Raises
    ------
    FractureError
        ``exc`` again when this does not give a closed solid either.
    """
    if "non-manifold" not in str(exc) and "open" not in str(exc):
        raise exc
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    if f.ndim != 2 or len(f) == 0 or not np.isfinite(v).all():
        raise exc
    # bodies by face adjacency through shared vertex *indices* (before welding,
    # which would glue bodies that merely touch)
    try:
        label = trimesh.graph.connected_component_labels(mesh.face_adjacency, node_count=len(f))
    except Exception:
        raise exc from None
    n_body = int(label.max()) + 1 if len(label) else 0
    if n_body < 2 or n_body > tol.MAX_UNION_BODIES:
        raise exc
    parts = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FractureWarning)
        for k in range(n_body):
            sel = np.flatnonzero(label == k)
            try:
                pb = prepare_mesh(trimesh.Trimesh(v, f[sel], process=False, validate=False))
            except FractureError:
                raise exc from None
            parts.append(_body_manifold(pb, sel))
    msg = (
        f"mesh is {n_body} closed bodies that touch along edges (non-manifold where they meet); "
        f"merged them with a boolean union into one solid"
    )
    prep = _merge_parts(parts, msg)
    if prep is None:
        raise exc
    return prep


def _n_bodies(prep: PreparedMesh) -> int:
    """Number of edge-connected bodies of a prepared (closed) mesh."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    nf = len(prep.faces)
    a = np.repeat(np.arange(nf), 3)
    b = prep.edge_neighbour // 3
    g = coo_matrix((np.ones(len(a), np.int8), (a, b)), shape=(nf, nf))
    return int(connected_components(g, directed=False)[0])


def _body_manifold(prep: PreparedMesh, input_faces: np.ndarray | None = None) -> m3.Manifold:
    """Manifold of a prepared mesh with ``face_id`` = input face index + 1 (0: none)."""
    fi = prep.face_index if input_faces is None else np.where(prep.face_index >= 0, input_faces[np.maximum(prep.face_index, 0)], -1)
    return m3.Manifold(
        m3.Mesh64(
            np.ascontiguousarray(prep.vertices, dtype=np.float64),
            np.ascontiguousarray(prep.faces, dtype=np.uint64),
            face_id=np.ascontiguousarray(fi + 1, dtype=np.uint64),
        )
    )


def _merge_parts(parts: list, msg: str) -> PreparedMesh | None:
    """Boolean union of closed bodies (``face_id`` = input face + 1) as a PreparedMesh.

    Input UVs are not carried; ``face_index`` maps to the input faces.
    Warns ``msg`` (FractureWarning) and records it in ``repairs``.
    """
    union = m3.Manifold.batch_boolean(parts, m3.OpType.Add)
    if union.is_empty():
        return None
    v, f, _, fid, _, _, _ = _unpack(union.to_mesh64(), -1)
    # built directly (not re-welded by position: manifold3d may keep distinct
    # coincident vertices where bodies touch, which is still a 2-manifold by index)
    key, nb, closed, consistent = edge_topology(f, len(v))
    if not consistent:
        return None
    diag = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
    prep = PreparedMesh(
        vertices=v,
        faces=f,
        uv=None,
        corner_uv=None,
        face_index=fid - 1,
        volume=float(union.volume()),
        diagonal=diag,
        edges_sorted=key,
        edge_neighbour=nb,
        repairs=[msg],
    )
    warnings.warn(msg, FractureWarning, stacklevel=5)
    return prep


# --------------------------------------------------------------------------- seeds


def _rejection(solid: _Solid, need: int, rng: np.random.Generator, draw, frac: float) -> np.ndarray:
    """Draw candidates with ``draw(k) -> (k, 3)`` until ``need`` lie inside the solid."""
    got = []
    have = 0
    frac = max(frac, 1e-3)
    for _ in range(tol.SEED_SAMPLING_ROUNDS):
        k = int(np.ceil((need - have) / frac * 1.25)) + 8
        c = draw(k)
        inside = c[solid.contains(c)]
        if len(inside):
            got.append(inside)
            have += len(inside)
            frac = max(0.5 * frac, min(1.0, len(inside) / k))
        if have >= need:
            break
    if not got:
        return np.zeros((0, 3))
    return np.vstack(got)[:need]


def sample_seeds(solid: _Solid, n: int, rng: np.random.Generator, impact=None, radius=None) -> np.ndarray:
    """Seed points inside the solid.

    Parameters
    ----------
    solid : _Solid
    n : int
    rng : numpy.random.Generator
    impact : (3,) float, optional
        Inside the solid (see :func:`fracture_volume_detailed` for projection).
    radius : float, optional

    Returns
    -------
    (n', 3) float64
        n' == n except for solids so thin that rejection sampling gives up
        (then n' < n and a FractureWarning says so).
    """
    lo, hi = solid.lo, solid.hi
    if impact is None:
        frac = solid.prep.volume / max(float(np.prod(hi - lo)), 1e-300)
        pts = _rejection(solid, n, rng, lambda k: rng.uniform(lo, hi, (k, 3)), frac)
    else:
        c = np.asarray(impact, np.float64)
        r = float(radius) if radius is not None else float(np.linalg.norm(np.maximum(hi - c, c - lo)))

        def draw(k):
            d = rng.normal(size=(k, 3))
            d /= np.linalg.norm(d, axis=1, keepdims=True) + 1e-300
            # radial density ~ 1/distance: distance = r * sqrt(U)
            return c + d * (r * np.sqrt(rng.uniform(0.0, 1.0, k)))[:, None]

        ball = 4.0 / 3.0 * np.pi * r**3
        frac = min(1.0, solid.prep.volume / ball) * 0.5
        pts = _rejection(solid, n, rng, draw, frac)
    if len(pts) < n:
        warnings.warn(
            f"only {len(pts)} of {n} seeds could be placed inside the solid (it is very thin "
            f"near the sampling region); expect fewer fragments",
            FractureWarning,
            stacklevel=3,
        )
    return pts


def _fibonacci_sphere(k: int) -> np.ndarray:
    i = np.arange(k) + 0.5
    phi = np.arccos(1.0 - 2.0 * i / k)
    th = np.pi * (1.0 + 5**0.5) * i
    return np.stack([np.cos(th) * np.sin(phi), np.cos(phi), np.sin(th) * np.sin(phi)], axis=1)


def _impact_guards(seeds: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray:
    """Mirror images of the seeds across the impact sphere plus a guard ring at 2 * radius."""
    d = seeds - centre
    dist = np.linalg.norm(d, axis=1)
    ok = dist > 1e-6 * radius
    mirrors = centre + d[ok] / dist[ok, None] * (2.0 * radius - dist[ok])[:, None]
    ring = centre + 2.0 * radius * _fibonacci_sphere(32)
    return np.vstack([mirrors, ring])


# --------------------------------------------------------------------------- pieces


def _runs(g) -> tuple[np.ndarray, np.ndarray]:
    ri = np.asarray(g.run_index, dtype=np.int64)
    ro = np.asarray(g.run_original_id, dtype=np.int64)
    return ri, ro


def _unpack(g, run_id: int):
    """MeshGL64 -> welded (vertices, faces, exterior mask, face_id, props)."""
    vp = np.asarray(g.vert_properties, dtype=np.float64)
    tri = np.asarray(g.tri_verts, dtype=np.int64).reshape(-1, 3)
    rep = np.arange(len(vp), dtype=np.int64)
    mf = np.asarray(g.merge_from_vert, dtype=np.int64)
    if len(mf):
        rep[mf] = np.asarray(g.merge_to_vert, dtype=np.int64)
    used = np.zeros(len(vp), bool)
    used[rep] = True
    compact = np.cumsum(used) - 1
    vidx = np.flatnonzero(used)
    faces = compact[rep[tri]]
    ri, ro = _runs(g)
    run_of_tri = np.searchsorted(ri, 3 * np.arange(len(tri)), side="right") - 1
    exterior = ro[run_of_tri] == run_id
    fid = np.asarray(g.face_id, dtype=np.int64) if len(g.face_id) else np.full(len(tri), -1, np.int64)
    return vp[vidx, :3], faces, exterior, fid, vp, tri, compact[rep]


def _piece_geometry(g, solid: _Solid, plane_n: np.ndarray | None, plane_d: np.ndarray | None):
    """MeshGL64 of one piece -> (vertices, faces, interior, uv, source_faces) or None."""
    v, f, ext, fid, vp, tri, rep = _unpack(g, solid.run_id)
    if len(f) < 4:
        return None
    interior = ~ext
    src = solid.prep.face_index[fid[ext]] if ext.any() else np.zeros(0, np.int64)
    src = np.unique(src[src >= 0])
    uv = None
    if solid.has_uv:
        # interior faces: planar UVs of their cut plane
        uv = np.zeros((len(v), 2))
        if interior.any():
            ti = f[interior]
            if plane_n is not None and len(plane_n):
                c = v[ti].mean(axis=1)
                k = np.argmin(np.abs(_dots(c, plane_n) - plane_d), axis=1)
                nrm = plane_n[k]
            else:
                t = v[ti]
                nrm = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
            corner = ti.reshape(-1)
            uv[corner] = planar_uv(v[corner], np.repeat(nrm, 3, axis=0))
        if ext.any():
            corners = tri[ext].reshape(-1)
            uv[rep[corners]] = vp[corners, 3:5]
    return v, f, interior, uv, src


def _finish(geoms: list, solid: _Solid) -> list:
    """Fragments of many piece geometries, mass properties computed in one batch.

    Parameters
    ----------
    geoms : list of (vertices, faces, interior, uv, source_faces) or None

    Returns
    -------
    list of Fragment or None (None for missing or dust pieces), aligned with ``geoms``.
    """
    ok = [k for k, gm in enumerate(geoms) if gm is not None]
    out = [None] * len(geoms)
    if not ok:
        return out
    tris = []
    lab = []
    refs = np.empty((len(ok), 3))
    for j, k in enumerate(ok):
        v, f = geoms[k][0], geoms[k][1]
        refs[j] = v[0]
        tris.append(v[f] - v[0])
        lab.append(np.full(len(f), j))
    t = np.concatenate(tris)
    lab = np.concatenate(lab)
    det = np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2]))
    vol6 = np.bincount(lab, weights=det, minlength=len(ok))
    mom = np.stack([np.bincount(lab, weights=det * t[:, :, a].sum(axis=1), minlength=len(ok)) for a in range(3)], axis=1)
    dust = tol.MIN_FRAGMENT_VOLUME_RELATIVE * solid.prep.volume
    for j, k in enumerate(ok):
        volume = vol6[j] / 6.0
        if not volume > dust:
            continue
        v, f, interior, uv, src = geoms[k]
        com = refs[j] + mom[j] / (4.0 * vol6[j])
        out[k] = make_fragment(v, f, interior, uv=uv, source_faces=src, volume=volume, center_mass=com)
    return out


def _piece_fragment(g, solid: _Solid, plane_n=None, plane_d=None) -> Fragment | None:
    """One piece's Fragment (None for an empty or dust piece)."""
    return _finish([_piece_geometry(g, solid, plane_n, plane_d)], solid)[0]


@dataclass(eq=False)
class VolumeFracture:
    """Everything the volume method computed (for tests, tools and debugging).

    Attributes
    ----------
    fragments : list of Fragment
    cell : (N,) int64
        Seed / cell index of each fragment; ``FAR`` (-1) for far-part pieces.
    seeds : (S, 3) float64
    cells : VoronoiCells or None
        None when one seed (and no radius) made the whole solid one cell.
    impact : (3,) float64 or None
        The impact point actually used (projected onto the surface if it was outside).
    radius : float or None
    stats : dict
        Work counters of the clipping step (``free_cells``: cells taken whole
        without a boolean, ``booleans``, ``boolean_triangles``).
    """

    fragments: list
    cell: np.ndarray
    seeds: np.ndarray
    cells: VoronoiCells | None
    impact: np.ndarray | None = None
    radius: float | None = None
    stats: dict = field(default_factory=dict)


class _Joined:
    """Several MeshGL64 shells as one mesh (an island and the cavities inside it)."""

    def __init__(self, meshes: list):
        nprop = max(np.asarray(g.vert_properties).shape[1] for g in meshes)
        vp, tri, mf, mt, ri, ro, fid = [], [], [], [], [0], [], []
        nv = nt = 0
        for g in meshes:
            p = np.asarray(g.vert_properties, dtype=np.float64)
            if p.shape[1] < nprop:
                p = np.hstack([p, np.zeros((len(p), nprop - p.shape[1]))])
            t = np.asarray(g.tri_verts, dtype=np.int64).reshape(-1, 3)
            vp.append(p)
            tri.append(t + nv)
            mf.append(np.asarray(g.merge_from_vert, dtype=np.int64) + nv)
            mt.append(np.asarray(g.merge_to_vert, dtype=np.int64) + nv)
            r = np.asarray(g.run_index, dtype=np.int64)
            ri.extend((r[1:] + 3 * nt).tolist())
            ro.extend(np.asarray(g.run_original_id, dtype=np.int64).tolist())
            f = np.asarray(g.face_id, dtype=np.int64)
            fid.append(f if len(f) == len(t) else np.full(len(t), -1, np.int64))
            nv += len(p)
            nt += len(t)
        self.vert_properties = np.vstack(vp)
        self.tri_verts = np.vstack(tri)
        self.merge_from_vert = np.concatenate(mf)
        self.merge_to_vert = np.concatenate(mt)
        self.run_index = np.asarray(ri, np.int64)
        self.run_original_id = np.asarray(ro, np.int64)
        self.face_id = np.concatenate(fid)


def _compose(parts: list) -> m3.Manifold:
    """One Manifold of disjoint Manifolds ``parts``, with no boolean.

    manifold3d 4 dropped ``Manifold.compose``; a union (``batch_boolean``)
    would run a real boolean wherever bounding boxes overlap, so the parts'
    meshes are concatenated (they do not intersect by construction) and
    rebuilt, which is what ``compose`` did.
    """
    if len(parts) == 1:
        return parts[0]
    meshes = [p.to_mesh64() for p in parts]
    props = [np.asarray(m.vert_properties, dtype=np.float64)[:, :3] for m in meshes]
    tris = [np.asarray(m.tri_verts, dtype=np.uint64).reshape(-1, 3) for m in meshes]
    offset = np.cumsum([0] + [len(p) for p in props[:-1]]).astype(np.uint64)
    tri = np.concatenate([t + o for t, o in zip(tris, offset)])
    return m3.Manifold(m3.Mesh64(np.ascontiguousarray(np.concatenate(props)), np.ascontiguousarray(tri)))


def _islands(man: m3.Manifold) -> list:
    """Connected pieces of ``man`` as meshes (MeshGL64 or :class:`_Joined`).

    ``decompose()`` also separates the boundary of a cavity (an inward-facing
    shell, negative volume) from the island around it; such shells are joined
    back to the smallest island that contains them, so each fragment is one
    solid with its voids (e.g. the far part around a buried impact).
    """
    if man.is_empty():
        return []
    parts = man.decompose()
    if len(parts) == 1:
        return [parts[0].to_mesh64()]
    vols = [p.volume() for p in parts]
    eps = tol.MIN_FRAGMENT_VOLUME_RELATIVE * sum(abs(v) for v in vols)
    pos = [k for k, v in enumerate(vols) if v > eps]
    neg = [k for k, v in enumerate(vols) if v < -eps]  # zero-volume slivers are dropped
    meshes = [p.to_mesh64() for p in parts]
    if not neg:
        return meshes
    if not pos:
        return []
    groups = {k: [meshes[k]] for k in pos}
    for c in neg:
        pt = np.asarray(meshes[c].vert_properties)[:1, :3]
        best = None
        for k in pos:
            if len(pos) > 1:
                g = meshes[k]
                inside = ParityGrid(np.asarray(g.vert_properties)[:, :3], np.asarray(g.tri_verts, dtype=np.int64)).contains(pt)[0]
                if not inside:
                    continue
            if best is None or vols[k] < vols[best]:
                best = k
        if best is not None:
            groups[best].append(meshes[c])
    return [groups[k][0] if len(groups[k]) == 1 else _Joined(groups[k]) for k in pos]


def _clip_cells(solid: _Solid, cells: VoronoiCells, which: np.ndarray, seed_inside: np.ndarray) -> tuple[list, dict]:
    """Intersect cells ``which`` with the solid.

    A cell whose box meets no surface triangle and whose seed is inside the
    solid lies wholly inside it: its hull is the fragment, no boolean. Every
    other cell is intersected with the smallest cached octree piece of the
    solid that contains it (:class:`_Chunk`), islands via ``decompose``.

    Returns
    -------
    pieces : list of (cell index, MeshGL64)
    hulls : dict cell index -> Manifold
    stats : dict
        ``free_cells`` (no boolean), ``booleans``, ``boolean_triangles``
        (summed size of the solid pieces the booleans ran on).
    """
    hulls = {}
    pieces = []
    stats = {"free_cells": 0, "booleans": 0, "boolean_triangles": 0}
    lo_all, hi_all = solid.lo, solid.hi
    big = solid.prep.faces.shape[0] > tol.CHUNK_MIN_TRIANGLES
    boxes_lo = np.array([np.maximum(cells.vertices[i].min(axis=0), lo_all) for i in which]).reshape(-1, 3)
    boxes_hi = np.array([np.minimum(cells.vertices[i].max(axis=0), hi_all) for i in which]).reshape(-1, 3)
    if big:  # worth tightening: a smaller box finds a smaller piece of the solid
        boxes_lo, boxes_hi = solid.material_boxes(cells, np.asarray(which), boxes_lo, boxes_hi)
    if big:
        free = solid.surface_free(boxes_lo, boxes_hi)
    else:
        # small meshes: a boolean costs ~0.15 ms; every exact "cell misses the
        # surface" test tried (separating axes against all triangles) cost more
        free = np.zeros(len(which), bool)
    free &= seed_inside[which]
    root = solid.root
    todo = []
    for k, i in enumerate(which):
        i = int(i)
        h = m3.Manifold.hull_points(cells.vertices[i])
        hulls[i] = h
        if free[k]:
            pieces.append((i, h.to_mesh64()))
            stats["free_cells"] += 1
        elif not (boxes_lo[k] > boxes_hi[k]).any():  # else: cell misses the solid
            todo.append(k)
    # cells in a stable order of their boxes, so which cell triggers a piece is deterministic
    order = sorted(todo, key=lambda k: tuple(boxes_lo[k]))
    nodes = {k: root.find(boxes_lo[k], boxes_hi[k]) for k in order} if big else {}
    at_root = []
    for k in todo:
        i = int(which[k])
        node = nodes[k] if big else root
        if big and node is root:
            at_root.append(i)
            continue
        stats["booleans"] += 1
        stats["boolean_triangles"] += node.ntri
        for part in _islands(node.piece ^ hulls[i]):
            pieces.append((i, part))
    # big solids, cells without a smaller piece: cells that are not Delaunay
    # neighbours (share no face) are composed into one operand, one boolean on
    # the whole solid for several cells (measured ~40% cheaper than one each);
    # each island goes to the member whose seed is nearest to all its vertices,
    # and an island whose vertices disagree (degenerate seeds: same-class cells
    # touching at an edge or a vertex) makes its members be redone one by one
    for cls in _colour_classes(cells, at_root):
        stats["booleans"] += 1
        stats["boolean_triangles"] += root.ntri
        if len(cls) == 1:
            pieces.extend((cls[0], part) for part in _islands(root.piece ^ hulls[cls[0]]))
            continue
        sd = cells.seeds[cls]
        redo: set = set()
        got = []
        for part in _islands(root.piece ^ _compose([hulls[i] for i in cls])):
            pv = np.asarray(part.vert_properties)[:, :3]
            d = (pv * pv).sum(axis=1)[:, None] - 2.0 * _dots(pv, sd) + (sd * sd).sum(axis=1)[None, :]
            owner = np.unique(np.argmin(d, axis=1))
            if len(owner) == 1:
                got.append((cls[int(owner[0])], part))
            else:
                redo.update(cls[int(o)] for o in owner)
        pieces.extend((i, g) for i, g in got if i not in redo)
        for i in sorted(redo):
            stats["booleans"] += 1
            stats["boolean_triangles"] += root.ntri
            pieces.extend((i, part) for part in _islands(root.piece ^ hulls[i]))
    return pieces, hulls, stats


def _colour_classes(cells: VoronoiCells, members: list) -> list:
    """Greedy colouring of ``members``: no two Delaunay neighbours share a class."""
    pos = {m: k for k, m in enumerate(members)}
    colour = [-1] * len(members)
    classes: list = []
    for k, i in enumerate(members):
        used = {colour[pos[j]] for j in cells.neighbours(i).tolist() if j in pos}
        c = 0
        while c in used:
            c += 1
        colour[k] = c
        if c == len(classes):
            classes.append([])
        classes[c].append(i)
    return classes


def _order_key(frag: Fragment):
    return tuple(np.round(frag.center_mass, 12))


# --------------------------------------------------------------------------- convex fast path


@dataclass(eq=False)
class _ConvexSolid:
    """A convex solid as the intersection of its face planes (``normals @ x <= offsets``).

    ``group`` (F,) gives each prepared face's plane; ``frames`` (G, 3, 3) rows
    origin, u, w of each plane's 2D frame; ``uv_map`` (G, 2, 3) the affine
    map ``(u, w, 1) -> uv`` of the input UVs on each plane (None without UVs);
    ``tri2d`` (F, 3, 2) the prepared faces in their plane's frame.
    """

    normals: np.ndarray
    offsets: np.ndarray
    group: np.ndarray
    frames: np.ndarray
    uv_map: np.ndarray | None
    tri2d: np.ndarray
    #: boundary structure for :func:`_convex_enumerate`: points of the mesh on two or more planes
    #: (polytope corners and points on its edges) ``vert`` (W, 3), their planes as pairs
    #: ``vert_plane`` (Q, 2) (point, plane), and the mesh edges between faces of two planes
    #: ``edge`` (E, 2) (points) with those planes ``edge_plane`` (E, 2)
    vert: np.ndarray | None = None
    vert_plane: np.ndarray | None = None
    edge: np.ndarray | None = None
    edge_plane: np.ndarray | None = None
    #: faces per plane: (count (G,), first position (G,), faces sorted by plane (F,))
    plane_faces: tuple | None = None
    #: (F, 3, 3) per edge of ``tri2d``: outward normal x, y (edge length) and offset
    tri_axes: np.ndarray | None = None
    #: (F,) the one edge of a face shared with a face of its plane, -1 for none or several
    tri_one: np.ndarray | None = None


def _convex_solid(prep: PreparedMesh) -> _ConvexSolid | None:
    """The plane description of a convex prepared mesh, or None (not convex, too many planes, non-affine UVs)."""
    v, f = prep.vertices, prep.faces
    if len(f) > tol.CONVEX_MAX_FACES:
        return None
    eps = tol.CONVEX_PLANE_RELATIVE * prep.diagonal
    t = v[f]
    cr = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    area2 = np.linalg.norm(cr, axis=1)
    if not (area2 > 0).all():
        return None
    nrm = cr / area2[:, None]
    off = np.einsum("ij,ij->i", nrm, t[:, 0])
    # faces on one plane: the lowest-index face coplanar with each
    same = (np.einsum("ij,kj->ik", nrm, nrm) > 1.0 - 1e-10) & (np.abs(off[:, None] - off[None, :]) <= eps)
    first = np.argmax(same, axis=1)
    reps, group = np.unique(first, return_inverse=True)
    group = group.reshape(-1)
    g = len(reps)
    if g > tol.CONVEX_MAX_PLANES or g < 4:
        return None
    n = np.zeros((g, 3))
    np.add.at(n, group, cr)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    d = np.zeros(g)
    cnt = np.bincount(group, minlength=g)
    np.add.at(d, group, np.einsum("ij,ij->i", n[group], t.mean(axis=1)))
    d /= cnt
    # on its plane, and every vertex inside every plane: convex
    if np.abs(np.einsum("fkj,fj->fk", t, n[group]) - d[group, None]).max() > eps:
        return None
    if (v @ n.T - d).max() > eps:
        return None
    # plane frames
    helper = np.where(np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    u = np.cross(n, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    w = np.cross(n, u)
    origin = n * d[:, None]
    frames = np.stack([origin, u, w], axis=1)
    rel = t - origin[group][:, None, :]
    tri2d = np.stack([np.einsum("fkj,fj->fk", rel, u[group]), np.einsum("fkj,fj->fk", rel, w[group])], axis=2)
    uv_map = None
    if prep.uv is not None:
        uvc = prep.uv[f]  # (F, 3, 2): what the Manifold carries as vertex properties
        uv_map = np.zeros((g, 2, 3))
        for k in range(g):
            sel = group == k
            a = np.concatenate([tri2d[sel].reshape(-1, 2), np.ones((3 * sel.sum(), 1))], axis=1)
            b = uvc[sel].reshape(-1, 2)
            m, *_ = np.linalg.lstsq(a, b, rcond=None)
            scale = 1.0 + np.abs(b).max()
            if np.abs(a @ m - b).max() > 1e-9 * scale:
                return None  # UVs not one affine map per plane (seams): use the general path
            uv_map[k] = m.T
    # boundary structure: mesh vertices on >= 2 planes, mesh edges between two planes
    nv = len(v)
    vg = np.unique(f.reshape(-1) * g + np.repeat(group, 3))
    vid, vgrp = vg // g, vg % g
    multi = np.bincount(vid, minlength=nv) >= 2
    local = np.full(nv, -1, np.int64)
    local[multi] = np.arange(int(multi.sum()))
    keep = multi[vid]
    nbr = prep.edge_neighbour
    a, b = f.reshape(-1), f[:, [1, 2, 0]].reshape(-1)
    ga, gb = np.repeat(group, 3), group[nbr // 3]
    e = (ga != gb) & (a < b)
    order_f = np.argsort(group, kind="stable")
    # outward normals (unnormalised) and offsets of the triangles' edges in their plane frame
    # (triangles are counter-clockwise there: u x w is the outward normal)
    nxt2 = tri2d[:, [1, 2, 0]]
    tnx, tny = nxt2[:, :, 1] - tri2d[:, :, 1], tri2d[:, :, 0] - nxt2[:, :, 0]
    tri_axes = np.stack([tnx, tny, tnx * tri2d[:, :, 0] + tny * tri2d[:, :, 1]], axis=2)
    inner = (gb == ga).reshape(-1, 3)                                # edge k of face f: (f[k], f[k + 1])
    return _ConvexSolid(n, d, group, frames, uv_map, tri2d, v[multi], np.stack([local[vid[keep]], vgrp[keep]], axis=1),
                        np.stack([local[a[e]], local[b[e]]], axis=1), np.stack([ga[e], gb[e]], axis=1),
                        (cnt, np.cumsum(cnt) - cnt, order_f), tri_axes,
                        np.where(inner.sum(axis=1) == 1, inner.argmax(axis=1), -1))


def _reorder_faces(size: np.ndarray, perm: np.ndarray) -> np.ndarray:
    """Corner gather index putting faces (contiguous runs of ``size``) in order ``perm``."""
    start = np.cumsum(size) - size
    s = size[perm]
    return np.repeat(start[perm] - (np.cumsum(s) - s), s) + np.arange(int(s.sum()))


def _cap_polygons(cap_s, cap_e, cap_cell, nv):
    """Cap faces from directed cap edges ``s -> e`` (grouped by cell).

    Each cell's edges normally form one cycle: it becomes one polygon. Where
    they do not (degenerate touching configurations), every cell's cap is a fan
    of triangles from its first vertex instead (closed either way).

    Returns
    -------
    corners, sizes, cells : cap faces in the polygon layout of :func:`_clip_polytopes`.
    """
    if len(cap_cell) == 0:
        z = np.zeros(0, np.int64)
        return z, z, z
    ks = cap_cell * nv + cap_s
    o = np.argsort(ks, kind="stable")
    kss = ks[o]
    S = cap_s[o]
    nxt = np.searchsorted(kss, cap_cell[o] * nv + cap_e[o])
    nxt = np.minimum(nxt, len(kss) - 1)
    c_sorted = cap_cell[o]
    start = np.flatnonzero(np.r_[True, c_sorted[1:] != c_sorted[:-1]])
    count = np.diff(np.r_[start, len(c_sorted)])
    ok = (kss[nxt] == c_sorted * nv + cap_e[o]).all() and not (kss[1:] == kss[:-1]).any()
    if ok:
        out = np.empty(len(S), np.int64)
        cur = start.copy()
        for step in range(int(count.max())):
            live = count > step
            out[start[live] + step] = S[cur[live]]
            cur[live] = nxt[cur[live]]
        if (cur == start).all():
            return out, count, c_sorted[start]
    # fan fallback
    cst = np.flatnonzero(np.r_[True, cap_cell[1:] != cap_cell[:-1]])
    v0 = np.repeat(cap_s[cst], np.diff(np.r_[cst, len(cap_cell)]))
    tri_ok = (cap_s != v0) & (cap_e != v0)
    capf = np.stack([v0, cap_s, cap_e], axis=1)[tri_ok]
    return capf.reshape(-1), np.full(len(capf), 3, np.int64), cap_cell[tri_ok]


def _clip_polytopes(P, cv, size, fcell, flabel, normals, offsets, eps):
    """Clip many convex polyhedra by a set of half-spaces, all at once.

    Polyhedron ``c`` is the faces with ``fcell == c`` (polygons: contiguous runs
    of ``size`` corners ``cv`` into points ``P``, counter-clockwise seen from
    outside, faces sorted by cell). Each round clips every unfinished cell by
    its most violated plane ``normals[g] @ x <= offsets[g]`` (Sutherland-Hodgman
    on every face, crossing points shared by edge key, the cap fanned from one
    of its vertices and labelled ``-1 - g``), until no vertex of any cell is
    farther than ``eps`` outside any plane.

    Returns
    -------
    P, cv, size, fcell, flabel
        The clipped polyhedra in the same layout (cells that vanished have no faces).
    """
    done = []
    G = len(offsets)
    P = np.where(np.isfinite(P), P, 0.0)                   # centres of flat tetrahedra away from the cells are unused
    DP = P @ normals.T - offsets                           # signed plane distances of every point (P, G)
    for _ in range(G + 1):
        if len(size) == 0:
            break
        ncor = len(cv)
        cf = np.repeat(np.arange(len(size)), size)
        ccell = fcell[cf]
        D = DP[cv]                                         # (C, G)
        cstart = np.flatnonzero(np.r_[True, ccell[1:] != ccell[:-1]])
        round_cells = ccell[cstart]
        M = np.maximum.reduceat(D, cstart, axis=0)         # (A, G)
        gbest = M.argmax(axis=1)
        fin = M[np.arange(len(gbest)), gbest] <= eps
        cell_rank = np.cumsum(np.r_[False, ccell[1:] != ccell[:-1]])
        if fin.any():
            fface = fin[cell_rank[np.cumsum(size) - size]]
            done.append((cv[fin[cell_rank]], size[fface], fcell[fface], flabel[fface]))
            if fin.all():
                size = size[:0]
                break
            act = ~fin[cell_rank]
            keepf = ~fface
            cv, size, fcell, flabel = cv[act], size[keepf], fcell[keepf], flabel[keepf]
            ccell, cell_rank = ccell[act], cell_rank[act]
            ncor = len(cv)
            cf = np.repeat(np.arange(len(size)), size)
        g_c = gbest[cell_rank]
        dist = DP[cv, g_c]
        inn = dist <= eps
        on = inn & (dist >= -eps)
        fstart = (np.cumsum(size) - size)[cf]
        nxt = np.arange(1, ncor + 1)
        last = np.cumsum(size) - 1
        nxt[last] = fstart[last]
        ib = inn[nxt]
        vb = cv[nxt]
        exit_ = inn & ~ib
        newpt = (inn != ib) & ~np.where(inn, on, on[nxt])
        # crossing points, one per (cell, edge)
        nv = np.int64(len(P))
        kidx = np.flatnonzero(newpt)
        a, b = cv[kidx], vb[kidx]
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        key = (ccell[kidx] * nv + lo) * nv + hi
        ukey, ufirst, uinv = np.unique(key, return_index=True, return_inverse=True)
        fk = kidx[ufirst]
        da, db = dist[fk], dist[nxt[fk]]
        swap = cv[fk] > vb[fk]
        d_lo = np.where(swap, db, da)
        d_hi = np.where(swap, da, db)
        p_lo = P[np.where(swap, vb[fk], cv[fk])]
        p_hi = P[np.where(swap, cv[fk], vb[fk])]
        tpar = d_lo / (d_lo - d_hi)
        newP = p_lo + tpar[:, None] * (p_hi - p_lo)
        cross_id = np.full(ncor, -1, np.int64)
        cross_id[kidx] = nv + uinv.reshape(-1)
        P = np.vstack([P, newP])
        DP = np.vstack([DP, newP @ normals.T - offsets])
        # emission: slot 2k the corner itself (if inside), 2k+1 the crossing
        ev = np.stack([cv, cross_id], axis=1).reshape(-1)
        emask = np.stack([inn, newpt], axis=1).reshape(-1)
        eexit = np.stack([exit_ & on, exit_ & ~on], axis=1).reshape(-1)
        ev, eexit = ev[emask], eexit[emask]
        eface = np.repeat(cf, 2)[emask]
        nsize = np.bincount(eface, minlength=len(size))
        estart = np.cumsum(nsize) - nsize
        enxt = np.arange(1, len(ev) + 1)
        elast = estart[nsize > 0] + nsize[nsize > 0] - 1
        enxt[elast] = estart[nsize > 0]
        # cap edges s -> e (reverse of the face's edge on the plane), fanned per cell
        ex = np.flatnonzero(eexit)
        cap_e, cap_s = ev[ex], ev[enxt[ex]]
        cap_cell = fcell[eface[ex]]
        ok = cap_s != cap_e
        cap_e, cap_s, cap_cell = cap_e[ok], cap_s[ok], cap_cell[ok]
        cap_corner, cap_size, cap_cell = _cap_polygons(cap_s, cap_e, cap_cell, np.int64(len(P)))
        keepf = nsize >= 3
        kc = keepf[eface]
        cv2 = np.concatenate([ev[kc], cap_corner])
        size2 = np.concatenate([nsize[keepf], cap_size])
        fcell2 = np.concatenate([fcell[keepf], cap_cell])
        cap_lab = -1 - gbest[np.searchsorted(round_cells, cap_cell)] if len(cap_cell) else np.zeros(0, np.int64)
        flabel2 = np.concatenate([flabel[keepf], cap_lab])
        perm = np.argsort(fcell2, kind="stable")
        cv = cv2[_reorder_faces(size2, perm)]
        size, fcell, flabel = size2[perm], fcell2[perm], flabel2[perm]
    if len(size):
        done.append((cv, size, fcell, flabel))
    cv = np.concatenate([d[0] for d in done]) if done else np.zeros(0, np.int64)
    size = np.concatenate([d[1] for d in done]) if done else np.zeros(0, np.int64)
    fcell = np.concatenate([d[2] for d in done]) if done else np.zeros(0, np.int64)
    flabel = np.concatenate([d[3] for d in done]) if done else np.zeros(0, np.int64)
    perm = np.argsort(fcell, kind="stable")
    return P, cv[_reorder_faces(size, perm)], size[perm], fcell[perm], flabel[perm]


#: corners of a tetrahedron other than corner k (the face opposite k), k = 0..3
_OTHER3 = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])
#: :func:`_convex_enumerate` numbers faces through a dense (cell, plane) table up to this many keys
_DENSE_KEYS = 1 << 16
#: (k + 1) % 3 for k = 0..3 (axis after k, cyclically; index k + 1 gives the one after that)
_NEXT3 = np.array([1, 2, 0, 1])
#: corners of a triangle other than corner k, k = 0..2
_OTHER2 = np.array([[1, 2], [0, 2], [0, 1]])


def _walk_rounds(A: np.ndarray, B: np.ndarray, tol_t: np.ndarray):
    """Lower envelopes of the lines ``A[e, s] + B[e, s] t`` on ``0 <= t <= 1``, walked from t = 0,
    all rows together, one crossing per round.

    Parameters
    ----------
    A, B : (E, S) float
    tol_t : (E,) float
        Crossings closer than this (in t) to another crossing or to t = 1 are degenerate.

    Returns
    -------
    (edge (R,), t (R,), from site (R,), to site (R,)) or None when degenerate.
    """
    idx = np.arange(len(A))                                       # rows still walking, compacted
    cur = A.argmin(axis=1)
    thr = tol_t.copy()                                              # crossings must come after this t
    At, Bt, tl = A, B, tol_t
    rec_e, rec_t, rec_a, rec_b = [], [], [], []
    for _ in range(A.shape[1]):
        if len(idx) == 0:
            break
        ar = np.arange(len(idx))
        db = Bt[ar, cur][:, None] - Bt
        tc = (At - At[ar, cur][:, None]) / db
        tc = np.where((db > 0) & (tc > thr[:, None]), tc, np.inf)
        nxt = tc.argmin(axis=1)
        tn = tc[ar, nxt]
        go = tn < 1.0
        # a second site (nearly) as near at the crossing: it lies on a cell edge
        tc[ar, nxt] = np.inf
        if (go & (tc.min(axis=1) <= tn + tl)).any() or (np.abs(tn - 1.0) <= tl).any():
            return None
        idx, nxt, tn = idx[go], nxt[go], tn[go]
        rec_e.append(idx)
        rec_t.append(tn)
        rec_a.append(cur[go])
        rec_b.append(nxt)
        At, Bt, tl = At[go], Bt[go], tl[go]
        cur, thr = nxt, tn + tl
    if len(idx):  # pragma: no cover - at most one crossing per site
        return None
    if not rec_e:
        z = np.zeros(0, np.int64)
        return z, np.zeros(0), z, z
    return np.concatenate(rec_e), np.concatenate(rec_t), np.concatenate(rec_a), np.concatenate(rec_b)


def _convex_enumerate(cells: VoronoiCells, cs: _ConvexSolid, eps: float):
    """Every cell ∩ convex solid at once, by vertex enumeration (no clipping rounds).

    The vertices of ``R = cell ∩ solid`` (both convex) are (a) cell corners (circumcentres)
    inside the solid, (b) crossings of cell edges (Voronoi edges: Delaunay triangles between two
    tetrahedra) with solid planes, inside the other solid planes, (c) crossings of solid edges with
    the cell's bisector planes, inside the cell, (d) solid boundary points (``cs.vert``) inside the
    cell. Each is one record with the planes it lies on (known by construction, not measured);
    a face of R is the records on one plane, ordered by angle about their mean (CCW about the
    outward normal). Same polygon layout as :func:`_clip_polytopes`.

    Returns
    -------
    (P (K, 3), cv (C,), size (F,), fcell (F,), flabel (F,)) or None
        ``flabel`` is the site across a bisector face, ``-1 - g`` on solid plane ``g``. None when
        a record lies within ``eps`` of a plane it is not built on (touching configurations), a
        face has fewer than three records, or some polyhedron is not closed by index: callers then
        clip with :func:`_clip_polytopes`.
    """
    n = len(cells.seeds)
    T, cc, nbt, sites = cells.tets, cells.centres, cells.neighbors, cells.sites
    if T is None or nbt is None:
        return None
    NS, G = len(sites), len(cs.offsets)                            # plane codes: sites, then solid planes
    realt = (T < n).any(axis=1)
    if not cells.tet_ok[realt].all():
        return None
    tid = np.flatnonzero(realt)
    row = np.full(len(T), -1, np.int64)
    row[tid] = np.arange(len(tid))
    DP = _dots(cc[tid], cs.normals) - cs.offsets                   # (Tr, G)
    if (np.abs(DP) <= eps).any():
        return None
    Tr = T[tid]
    xs, cl, codes = [], [], []                                     # records: point, cell, (K, 3) plane codes
    # (a) cell corners inside the solid: one record per real corner of the tetrahedron
    ins = DP.max(axis=1) < 0
    ti, k = np.nonzero((Tr < n) & ins[:, None])
    xs.append(cc[tid[ti]])
    cl.append(Tr[ti, k])
    codes.append(Tr[ti[:, None], _OTHER3[k]])
    # (b) cell edges: the Delaunay triangle opposite corner i of tetrahedron t, shared with t2 > t
    t2 = nbt[tid]
    ti, i = np.nonzero(t2 > tid[:, None])
    t2 = t2[ti, i]
    tri = Tr[ti[:, None], _OTHER3[i]]                             # (E0, 3) sites of the triangle
    ei, m = np.nonzero(tri < n)                                    # one edge per real site of it
    e1, e2 = ti[ei], row[t2[ei]]
    ecell = tri[ei, m]
    ecode = tri[ei[:, None], _OTHER2[m]]
    # the part of each edge inside the solid (Cyrus-Beck): it enters at the last entering plane
    # and leaves at the first leaving one; those two crossings are its records
    # Cohen-Sutherland: edges with both ends inside, or both outside one plane, have no records
    outb = (DP > 0).astype(np.uint64) @ (np.uint64(1) << np.arange(G, dtype=np.uint64))
    o1, o2 = outb[e1], outb[e2]
    cut = ((o1 | o2) != 0) & ((o1 & o2) == 0)
    e1, e2, ecell, ecode = e1[cut], e2[cut], ecell[cut], ecode[cut]
    d1, d2 = DP[e1], DP[e2]                                        # (E, G)
    tg = d1 / (d1 - d2)
    t_in = np.where((d1 > 0) & (d2 < 0), tg, -np.inf)
    t_out = np.where((d1 < 0) & (d2 > 0), tg, np.inf)
    t_out[((d1 > 0) & (d2 > 0)).any(axis=1)] = -np.inf             # wholly outside some plane
    g_in, g_out = t_in.argmax(axis=1), t_out.argmin(axis=1)
    ar = np.arange(len(e1))
    lo_t, hi_t = t_in[ar, g_in], t_out[ar, g_out]
    hit = lo_t < hi_t
    if hit.any():
        p1, p2 = cc[tid[e1]], cc[tid[e2]]
        span = np.sqrt(np.einsum("ij,ij->i", p2 - p1, p2 - p1))
        tol_t = eps / np.where(span > 0, span, 1.0)
        # two planes entered (or left) at one point, or entering where leaving: the edge passes
        # (nearly) through an edge or corner of the solid
        t_in[ar, g_in] = -np.inf
        t_out[ar, g_out] = np.inf
        fin_lo, fin_hi = np.isfinite(lo_t), np.isfinite(hi_t)
        both = fin_lo & fin_hi
        near = both & (np.abs(np.where(both, hi_t - lo_t, 1.0)) <= tol_t)
        near |= hit & fin_lo & (t_in.max(axis=1) >= lo_t - tol_t)
        near |= hit & fin_hi & (t_out.min(axis=1) <= hi_t + tol_t)
        if near.any():
            return None
        for tt, gg in ((lo_t, g_in), (hi_t, g_out)):
            ok = hit & np.isfinite(tt)
            x = p1[ok] + tt[ok, None] * (p2[ok] - p1[ok])
            xs.append(x)
            cl.append(ecell[ok])
            codes.append(np.concatenate([ecode[ok], NS + gg[ok, None]], axis=1))
    return _enumerate_tail(xs, cl, codes, sites, n, cs, eps)


_COMBOS: dict = {}


def _combos(n: int, k: int) -> np.ndarray:
    """(C(n, k), k) int64: the k-subsets of range(n), increasing (a constant table per (n, k))."""
    got = _COMBOS.get((n, k))
    if got is None:
        from itertools import combinations

        got = np.array(list(combinations(range(n), k)), np.int64).reshape(-1, k)
        _COMBOS[(n, k)] = got
    return got


def _few_seeds(n: int, cs: _ConvexSolid) -> bool:
    """Whether :func:`_convex_enumerate_seeds` (work ~ C(n, 3) * (n + planes)) is the cheaper route."""
    return n * (n - 1) * (n - 2) // 6 * (n + len(cs.offsets)) <= tol.CONVEX_FEW_SEEDS_WORK


def _convex_enumerate_seeds(seeds: np.ndarray, cs: _ConvexSolid, eps: float):
    """:func:`_convex_enumerate` for few seeds, from the seeds alone (no Delaunay triangulation).

    Every 3 seeds ``(i, j, k)`` (not collinear) have an equidistant line ``c + t u`` (``c``
    their circumcentre, ``u`` the unit normal of their plane). Its part in cells ``i, j, k``
    and in the solid is an interval of ``t`` cut out by one linear constraint per other seed
    (its bisector with ``i``) and per solid plane (Cyrus-Beck), all rows at once. A non-empty
    interval is an edge of the three cells inside the solid; each end is (a) a cell corner
    where another seed's bisector bounds it (records for the four cells, from one of its four
    edges, so they share their bits) or (b) a crossing with a solid plane (a record for each of
    the three cells). (c) and (d) are as in
    :func:`_convex_enumerate`. The solid's planes bound every interval, so no guard or mirror
    site is needed; bisector codes are seed indices.

    Parameters
    ----------
    seeds : (n, 3) float64
        Distinct seeds, n >= 2.
    cs : _ConvexSolid
    eps : float
        Length tolerance (touching configurations).

    Returns
    -------
    As :func:`_convex_enumerate`; None when an interval end lies within ``eps`` of a constraint
    it is not built on (touching configurations, cospherical seeds) or the faces do not close.
    """
    n = len(seeds)
    nrm, off = cs.normals, cs.offsets
    xs, cl, codes = [], [], []
    if n >= 3:
        tri = _combos(n, 3)
        t0 = tri[:, 0]
        si = seeds[t0]
        a, b = seeds[tri[:, 1]] - si, seeds[tri[:, 2]] - si
        axb = cross3(a, b)
        aa, bb, l2 = np.einsum("ij,ij->i", a, a), np.einsum("ij,ij->i", b, b), np.einsum("ij,ij->i", axb, axb)
        ok = l2 > tol.EDGE_PARALLEL_SINE * aa * bb                   # collinear seeds have no such line
        if not ok.all():
            tri, t0, si, a, b, axb, aa, bb, l2 = tri[ok], t0[ok], si[ok], a[ok], b[ok], axb[ok], aa[ok], bb[ok], l2[ok]
        c = si + cross3(aa[:, None] * b - bb[:, None] * a, axb) / (2.0 * l2[:, None])
        u = axb / np.sqrt(l2)[:, None]
        # constraints alpha + beta t <= 0 (signed distances, length units): the bisector of seed i
        # and each seed s, (s - i).(x - (s + i) / 2) / |s - i|, then the solid planes
        sq = np.einsum("ij,ij->i", seeds, seeds)
        dn = np.sqrt(np.maximum(sq[:, None] + sq[None] - 2.0 * (seeds @ seeds.T), 0.0))[t0]
        dn[dn == 0] = 1.0                                            # seed i itself (masked below)
        sn = np.concatenate([seeds, nrm])                            # (n + G, 3)
        alpha = c @ sn.T                                             # (T, n + G)
        beta = u @ sn.T
        alpha[:, :n] -= (np.einsum("ij,ij->i", si, c) - 0.5 * sq[t0])[:, None] + 0.5 * sq[None]
        alpha[:, :n] /= dn
        beta[:, :n] -= np.einsum("ij,ij->i", si, u)[:, None]
        beta[:, :n] /= dn
        alpha[:, n:] -= off
        rows = np.arange(len(tri))[:, None]
        alpha[rows, tri] = -np.inf                                   # the three seeds themselves
        beta[rows, tri] = 0.0
        tb = -alpha / beta                                           # (the caller ignores division warnings)
        lower = np.where(beta < -tol.EDGE_PARALLEL_SINE, tb, -np.inf)
        upper = np.where(beta > tol.EDGE_PARALLEL_SINE, tb, np.inf)
        par = np.abs(beta) <= tol.EDGE_PARALLEL_SINE
        ilo, ihi = lower.argmax(1), upper.argmin(1)
        ar = np.arange(len(tri))
        lo, hi = lower[ar, ilo], upper[ar, ihi]
        # rows that are an edge, or miss being one by at most eps: their ends must be clear of
        # every other constraint by more than eps
        live = (beta[ar, ihi] * (lo - hi) <= eps) & ~(par & (alpha > eps)).any(1)
        rl = np.flatnonzero(live)
        if len(rl):
            t2 = np.concatenate([lo[rl], hi[rl]])
            it = np.concatenate([ilo[rl], ihi[rl]])
            r2 = np.concatenate([rl, rl])
            h = alpha[r2] + beta[r2] * t2[:, None]
            h[np.arange(len(r2)), it] = -np.inf
            if (np.abs(h) <= eps).any():
                return None
            e = np.flatnonzero(lo[r2] < hi[r2])                     # ends of the edges
            t2, it, r2 = t2[e], it[e], r2[e]
            # (a) a corner is the end of its four edges; the edge of its three lowest seeds, bounded
            # by the highest, gives its four records (one point: the cells share its bits)
            corner = it < n
            first = corner & (it > tri[r2, 2])
            if first.any():
                rf = r2[first]
                q = np.concatenate([tri[rf], it[first, None]], axis=1)   # (C, 4), increasing
                x = c[rf] + t2[first, None] * u[rf]
                for k in range(4):
                    xs.append(x)
                    cl.append(q[:, k])
                    codes.append(q[:, _OTHER3[k]])
            cut = ~corner                                            # (b) on solid plane it - n
            if cut.any():
                rc = r2[cut]
                x = c[rc] + t2[cut, None] * u[rc]
                trc = tri[rc]
                for k in range(3):
                    xs.append(x)
                    cl.append(trc[:, k])
                    codes.append(np.concatenate([trc[:, _OTHER2[k]], it[cut, None]], axis=1))
    return _enumerate_tail(xs, cl, codes, seeds, n, cs, eps)


def _enumerate_tail(xs: list, cl: list, codes: list, sites: np.ndarray, n: int, cs: _ConvexSolid, eps: float):
    """Records (c) and (d) of :func:`_convex_enumerate`, then the faces from all records.

    Parameters
    ----------
    xs, cl, codes : lists of (K, 3) float, (K,) int, (K, 3) int
        Records (a) and (b) so far: points, their cell, their three plane codes (sites
        ``< len(sites)``, solid plane ``g`` as ``len(sites) + g``).
    sites : (NS, 3) float
        Sites the codes refer to; the first ``n`` are the seeds.

    Returns
    -------
    As :func:`_convex_enumerate`.
    """
    NS, G = len(sites), len(cs.offsets)
    W = NS + G
    # (c) solid edges crossing from one cell into another: along edge p + t (q - p) the squared
    # distance to site s is |d|^2 t^2 + B_s t + A_s, so the nearest site is the lower envelope of
    # the lines A_s + B_s t; walk it from t = 0, all edges together, one crossing per round.
    # Only the seeds compete: every point of the sites' box is nearer to a seed than to any far
    # guard (several box diagonals away) or mirror image (across a padded box face), and the
    # convex path has no other extra sites
    seeds = sites[:n]
    p, q = cs.vert[cs.edge[:, 0]], cs.vert[cs.edge[:, 1]]
    rp = p[:, None, :] - seeds[None]                               # (E, n, 3)
    A = np.einsum("eij,eij->ei", rp, rp)
    B = 2.0 * np.einsum("eij,ej->ei", rp, q - p)
    # an edge whose ends have one nearest site lies in that (convex) cell: no crossing
    cross = np.flatnonzero(A.argmin(axis=1) != (A + B).argmin(axis=1))
    tol_t = eps / np.sqrt(np.einsum("ij,ij->i", q[cross] - p[cross], q[cross] - p[cross]))
    got = _walk_rounds(A[cross], B[cross], tol_t)
    if got is None:
        return None
    re, rt, ra, rb = got
    re = cross[re]
    if len(re):
        x = p[re] + rt[:, None] * (q[re] - p[re])
        gp = NS + cs.edge_plane[re]
        for c, o in ((ra, rb), (rb, ra)):                      # the crossing is a corner of both cells
            xs.append(x)
            cl.append(c)
            codes.append(np.concatenate([o[:, None], gp], axis=1))
    # (d) solid boundary points inside a seed's cell (the nearest site)
    rv = cs.vert[:, None, :] - seeds[None]
    d2s = np.einsum("kij,kij->ki", rv, rv)                         # (W, n)
    c = d2s.argmin(axis=1)
    # signed distance to the bisector of the own seed c and seed s: (|x-c|^2 - |x-s|^2) / (2 |s-c|)
    ss = seeds[:, None, :] - seeds[None]
    sd = 2.0 * np.sqrt(np.einsum("ijk,ijk->ij", ss, ss))
    sd[np.arange(n), np.arange(n)] = np.inf                        # own column: -0 / inf, replaced below
    ar = np.arange(len(c))
    dx = (d2s[ar, c][:, None] - d2s) / sd[c]
    dx[ar, c] = -np.inf
    mx = dx.max(axis=1)
    if (np.abs(mx) <= eps).any():
        return None
    okv = mx < 0
    # records so far have three planes each; (d) records have two or more
    K3 = sum(len(x) for x in xs)
    X = np.concatenate(xs + [cs.vert[okv]])
    rcell = np.concatenate(cl + [c[okv]])
    newid = np.full(len(okv), -1, np.int64)
    newid[okv] = K3 + np.arange(int(okv.sum()))
    vp = cs.vert_plane[okv[cs.vert_plane[:, 0]]]
    inc_r = np.concatenate([np.repeat(np.arange(K3), 3), newid[vp[:, 0]]])
    inc_c = np.concatenate([np.concatenate(codes).reshape(-1) if codes else np.zeros(0, np.int64), NS + vp[:, 1]])
    if len(inc_r) == 0:
        return None
    key = rcell[inc_r] * W + inc_c
    if n * W <= max(_DENSE_KEYS, 4 * len(key)):
        # few possible (cell, plane) keys: number the faces through a dense table (no sort)
        cnt = np.bincount(key, minlength=n * W)
        ukey = np.flatnonzero(cnt)
        size = cnt[ukey]
        fmap = np.cumsum(cnt > 0) - 1
        rg = inc_r
        fid = fmap[key]                                            # face of each record
    else:
        ko = np.argsort(key, kind="stable")                        # records grouped by face
        ks = key[ko]
        newf = np.empty(len(ks), bool)
        newf[0] = True
        np.not_equal(ks[1:], ks[:-1], out=newf[1:])
        fst = np.flatnonzero(newf)
        ukey = ks[fst]
        size = np.diff(np.append(fst, len(ks)))
        rg = inc_r[ko]
        fid = np.cumsum(newf) - 1
    if (size < 3).any():
        return None
    # ordering about the face's mean point, in the coordinate plane across the normal's largest
    # component (a linear map of the face plane: it keeps the cyclic order; the second axis is
    # flipped where that component is negative, so the order is counter-clockwise about n)
    ucell, ucode = ukey // W, ukey % W
    bis = ucode < NS
    nrm = np.where(bis[:, None], sites[np.minimum(ucode, NS - 1)] - sites[ucell], cs.normals[np.maximum(ucode - NS, 0)])
    ax = np.abs(nrm).argmax(axis=1)
    flip = np.where(nrm[np.arange(len(ax)), ax] < 0, -1.0, 1.0)
    xi = X[rg]
    ctr = np.stack([np.bincount(fid, weights=xi[:, k], minlength=len(ukey)) for k in range(3)], axis=1)
    rel = xi - (ctr / size[:, None])[fid]
    ar = np.arange(len(rg))
    a_f = ax[fid]
    ang = np.arctan2(rel[ar, _NEXT3[a_f + 1]] * flip[fid], rel[ar, _NEXT3[a_f]])
    order = np.argsort(fid * 8.0 + ang)                            # by face, then angle (|ang| <= pi < 4)
    cv = rg[order]
    # closed by index: every edge of a face appears in exactly two faces, in opposite directions
    start = np.cumsum(size) - size
    nxt = np.arange(1, len(cv) + 1)
    nxt[start + size - 1] = start
    K = np.int64(len(X))
    a, b = cv, cv[nxt]
    ek = np.sort(2 * (np.minimum(a, b) * K + np.maximum(a, b)) + (a < b))
    if len(ek) % 2 or not ((ek[0::2] >> 1 == ek[1::2] >> 1).all() and (ek[0::2] & 1 == 0).all()
                           and (ek[1::2] & 1 == 1).all() and (ek[2::2] >> 1 != ek[1:-1:2] >> 1).all()):
        return None
    flabel = np.where(bis, ucode, -1 - (ucode - NS))
    # records grouped by cell (each belongs to one cell: :func:`_per_cell` keeps them as they are)
    perm = np.argsort(rcell, kind="stable")
    back = np.empty(len(perm), np.int64)
    back[perm] = np.arange(len(perm))
    return X[perm], back[cv], size, ucell, flabel, rcell[perm]


def _fan(size: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fan triangulation of polygons with ``size`` (P,) corners: for every triangle, its
    polygon (T,) and the corner offset ``j`` (T,) of the triangle (0, j, j + 1)."""
    ntri = size - 2
    poly = np.repeat(np.arange(len(size)), ntri)
    j = np.arange(int(ntri.sum())) - np.repeat(np.cumsum(ntri) - ntri, ntri) + 1
    return poly, j


class _PerCell(NamedTuple):
    ukey: np.ndarray     # (U,) cell * len(points) + point index, sorted
    inv: np.ndarray      # (T, 3) triangle corners into verts
    verts: np.ndarray    # (U, 3) vertices, grouped by cell
    cells: np.ndarray    # (C,) cell ids that own triangles, sorted
    vstart: np.ndarray   # (C,) first vertex of each cell
    vcount: np.ndarray   # (C,)
    tstart: np.ndarray   # (C,) first triangle of each cell
    tcount: np.ndarray   # (C,)
    rank: np.ndarray     # (T,) position of each triangle's cell in ``cells``
    volume: np.ndarray   # (C,) signed volume per cell
    com: np.ndarray      # (C, 3) centre of mass per cell


def _per_cell(points: np.ndarray, tri: np.ndarray, tcell: np.ndarray, owner: np.ndarray | None = None) -> _PerCell:
    """Split triangles (T, 3) into ``points`` (sorted by their cell ``tcell`` (T,)) into per-cell
    vertex sets, and the volume and centre of mass of every cell in one vectorised pass.

    ``owner`` (N,), when given: the points are already per cell (point ``i`` is used by cell
    ``owner[i]`` only, every point is used, ``owner`` is sorted), so they are kept as they are.
    """
    n = np.int64(len(points))
    if owner is None:
        ukey, inv = np.unique((tcell[:, None] * n + tri).reshape(-1), return_inverse=True)
        inv = inv.reshape(-1, 3)
        verts = points[ukey % n]
        cells, vstart = np.unique(ukey // n, return_index=True)
    else:
        ukey, inv, verts = owner * n + np.arange(n), tri, points
        first = np.ones(len(owner), bool)
        np.not_equal(owner[1:], owner[:-1], out=first[1:])
        vstart = np.flatnonzero(first)
        cells = owner[vstart]
    vcount = np.diff(np.append(vstart, len(ukey)))
    tstart = np.searchsorted(tcell, cells)
    tcount = np.diff(np.append(tstart, len(tcell)))
    rank = np.repeat(np.arange(len(cells)), tcount)
    ref = verts[vstart]
    tv = verts[inv] - ref[rank][:, None, :]
    det = np.einsum("ij,ij->i", tv[:, 0], cross3(tv[:, 1], tv[:, 2]))
    wsum = det[:, None] * (tv[:, 0] + tv[:, 1] + tv[:, 2])       # (T, 3) moment terms
    if len(cells) and (tcount > 0).all():
        # triangles are grouped by cell: one segmented sum each
        vol6 = np.add.reduceat(det, tstart)
        mom = np.add.reduceat(wsum, tstart, axis=0)
    else:
        vol6 = np.bincount(rank, weights=det, minlength=len(cells))
        mom = np.stack([np.bincount(rank, weights=wsum[:, a], minlength=len(cells)) for a in range(3)], axis=1)
    com = ref + mom / (4.0 * np.where(vol6 == 0, 1.0, vol6))[:, None]
    return _PerCell(ukey, inv, verts, cells, vstart, vcount, tstart, tcount, rank, vol6 / 6.0, com)


def _fracture_convex(solid: _Solid, cs: _ConvexSolid, cells: VoronoiCells):
    """Every cell ∩ convex solid by half-space clipping (no booleans).

    Returns
    -------
    (fragments, cell index per fragment) or None when the cell complex is
    degenerate or the result fails the volume check (callers use manifold3d).
    """
    eps = tol.CONVEX_PLANE_RELATIVE * solid.prep.diagonal
    # one floating-point context for the enumeration's guarded divisions (entering one costs
    # microseconds, and it would run once per edge-walk round)
    # few seeds: every candidate vertex from seed subsets (no qhull call); else from the Delaunay
    # tetrahedra. A None from the first (near-touching candidates) retries the second, then clipping
    few = _few_seeds(len(cells.seeds), cs)
    with np.errstate(divide="ignore", invalid="ignore"):
        got = _convex_enumerate_seeds(cells.seeds, cs, eps) if few else None
        if got is None:
            few = False
            got = _convex_enumerate(cells, cs, eps)
    if got is None:  # touching configurations: clip round by round (exact there)
        cf = cell_faces(cells)
        if cf is None:
            return None
        cv, size, fcell, fsite = cf
        got = _clip_polytopes(cells.centres, cv, size, fcell, fsite, cs.normals, cs.offsets, eps)
    P, cv, size, fcell, flabel = got[:5]
    owner = got[5] if len(got) > 5 else None
    if len(size) == 0:
        return None
    # fan triangles
    fstart = np.cumsum(size) - size
    tface, j = _fan(size)
    base = fstart[tface]
    tri_g = np.stack([cv[base], cv[base + j], cv[base + j + 1]], axis=1)
    tcell = fcell[tface]
    tlab = flabel[tface]
    cellv = _per_cell(P, tri_g, tcell, owner)
    if abs(cellv.volume.sum() - solid.prep.volume) > 10 * tol.VOLUME_RELATIVE * solid.prep.volume:
        return None
    inv, verts, cells_out, vstart = cellv.inv, cellv.verts, cellv.cells, cellv.vstart
    exterior = tlab < 0
    # source faces: input triangles of the plane that an exterior triangle overlaps
    ext_t = np.flatnonzero(exterior)
    gp = -1 - tlab[ext_t]
    src_pairs = _source_pairs_faces(cs, solid.prep.face_index, P, cv, size, fcell, flabel, cells_out, eps)
    sstart = np.searchsorted(src_pairs[:, 0], np.arange(len(cells_out) + 1))
    # UVs: interior vertices planar UVs of their bisector, exterior ones the input's affine map
    uv_all = None
    if solid.has_uv:
        uv_all = np.zeros((len(verts), 2))
        it = np.flatnonzero(~exterior)
        if len(it):
            sites = cells.seeds if few else cells.sites               # what the labels index
            nrm = sites[tlab[it]] - sites[tcell[it]]
            corner = inv[it].reshape(-1)
            uv_all[corner] = planar_uv(verts[corner], np.repeat(nrm, 3, axis=0))
        if len(ext_t):
            corner = inv[ext_t].reshape(-1)
            g3 = np.repeat(gp, 3)
            fr = cs.frames[g3]
            rel = verts[corner] - fr[:, 0]
            uw1 = np.stack([np.einsum("kj,kj->k", rel, fr[:, 1]), np.einsum("kj,kj->k", rel, fr[:, 2]), np.ones(len(corner))], axis=1)
            uv_all[corner] = np.einsum("kij,kj->ki", cs.uv_map[g3], uw1)
    hulls = support_points_batch(verts, np.append(vstart, len(verts)))
    return _convex_fragments(cellv, exterior, uv_all, src_pairs, sstart, hulls, solid.prep.volume)


def _source_pairs_faces(cs: _ConvexSolid, face_index, P, cv, size, fcell, flabel, cells_out, eps):
    """(K, 2) sorted unique (fragment rank, input face) pairs from the polytope faces.

    Every exterior face (``flabel < 0``: on solid plane ``-1 - flabel``) is a convex polygon;
    an input triangle of its plane is a source face of the fragment when the two overlap with
    positive area (separating axes: the polygon's edge normals and the triangle's). Testing
    whole faces rather than their fan triangles needs several times fewer pairs.

    Parameters
    ----------
    P : (K, 3) float
        Polytope points; faces are runs of ``size`` (F,) corners ``cv`` into ``P``, of cells
        ``fcell`` (F,), labels ``flabel`` (F,).
    cells_out : (C,) int
        Sorted cell ids; the rank in it is the fragment rank.

    Returns
    -------
    (K, 2) int64, sorted by rank then face.
    """
    ext = np.flatnonzero(flabel < 0)
    if len(ext) == 0:
        return np.zeros((0, 2), np.int64)
    gp = -1 - flabel[ext]
    sz = size[ext]
    # polygons padded to a common corner count by repeating their last corner: the padding
    # adds zero-length edges (masked) and keeps the closing edge last -> first
    kmax = int(sz.max())
    # plane-frame coordinates of the faces' corners (flat), then padded (E, kmax)
    zst = np.cumsum(sz) - sz
    face_of = np.repeat(gp, sz)
    fr = cs.frames[face_of]                                          # (L, 3, 3)
    rel = P[cv[np.repeat((np.cumsum(size) - size)[ext] - zst, sz) + np.arange(len(face_of))]] - fr[:, 0]
    idx = zst[:, None] + np.minimum(np.arange(kmax)[None, :], sz[:, None] - 1)
    px = np.einsum("kj,kj->k", rel, fr[:, 1])[idx]                  # (E, kmax)
    py = np.einsum("kj,kj->k", rel, fr[:, 2])[idx]
    # pairs (exterior face, input triangle of its plane)
    gcount, gstart, order_f = cs.plane_faces
    reps = gcount[gp]
    pe = np.repeat(np.arange(len(ext)), reps)
    pf = order_f[np.repeat(gstart[gp] - (np.cumsum(reps) - reps), reps) + np.arange(int(reps.sum()))]
    hit = reps[pe] == 1                                              # the plane's only input triangle
    m = np.flatnonzero(~hit)
    if len(m):
        e, f = pe[m], pf[m]
        # a triangle with one edge inside its plane's polygon (the others on the polygon's
        # boundary, which the face cannot cross) is that polygon cut by the edge's line: the face
        # overlaps it unless wholly outside that line (no other axis can separate them)
        k1 = cs.tri_one[f]
        one = k1 >= 0
        if one.any():
            ax = cs.tri_axes[f[one], k1[one]]                          # (M1, 3): nx, ny, offset
            d = (ax[:, :1] * px[e[one]] + ax[:, 1:2] * py[e[one]]).min(axis=1) - ax[:, 2]
            hit[m[one]] = d < -eps * (np.abs(ax[:, 0]) + np.abs(ax[:, 1]))
            m, e, f = m[~one], e[~one], f[~one]
    if len(m):
        # both shapes are convex and counter-clockwise in the plane frame, so (separating
        # axes) they are apart when the other shape lies wholly outside one edge's line
        # (within eps, scaled like the unnormalised edge normal)
        nxt = np.arange(1, kmax + 1)
        nxt[-1] = 0
        enx, eny = py[:, nxt] - py, px - px[:, nxt]                # (E, kmax) outward edge normals
        eo = enx * px + eny * py
        et = np.where((enx != 0) | (eny != 0), -eps * (np.abs(enx) + np.abs(eny)), np.inf)
        enx, eny, eo, et = enx[e], eny[e], eo[e], et[e]            # (M, kmax)
        tri = cs.tri2d[f]                                          # (M, 3, 2)
        dmin = np.minimum(np.minimum(enx * tri[:, 0, :1] + eny * tri[:, 0, 1:],
                                     enx * tri[:, 1, :1] + eny * tri[:, 1, 1:]),
                          enx * tri[:, 2, :1] + eny * tri[:, 2, 1:]) - eo
        sep = (dmin >= et).any(axis=1)
        tax = cs.tri_axes[f]                                       # (M, 3, 3): nx, ny, offset per edge
        qx, qy = px[e], py[e]
        # the triangle's three edge lines in one (M, 3, kmax) pass
        d = (tax[:, :, :1] * qx[:, None, :] + tax[:, :, 1:2] * qy[:, None, :]).min(axis=2) - tax[:, :, 2]
        sep |= (d >= -eps * (np.abs(tax[:, :, 0]) + np.abs(tax[:, :, 1]))).any(axis=1)
        hit[m] = ~sep
    rk = np.searchsorted(cells_out, fcell[ext])
    src = face_index[pf[hit]]
    nf = np.int64(len(cs.group) + 1)
    key = np.sort(rk[pe[hit]][src >= 0] * nf + src[src >= 0])
    if len(key) > 1:
        key = key[np.concatenate([[True], key[1:] != key[:-1]])]
    return np.stack([key // nf, key % nf], axis=1)


def _convex_fragments(cellv: "_PerCell", exterior, uv_all, src_pairs, sstart, hulls, solid_volume):
    """One convex Fragment per cell of ``cellv`` (dust dropped); returns (fragments, cell ids).

    The arrays are built here in the form :func:`fracture.finish.make_fragment` would convert
    them to (C-contiguous float64 / int64 / bool slices, Python floats), so the fragments are
    made without its per-fragment conversions and checks.
    """
    dust = tol.MIN_FRAGMENT_VOLUME_RELATIVE * solid_volume
    frags, cell_of = [], []
    keep = np.flatnonzero(cellv.volume > dust)
    if len(keep) == 0:
        return frags, cell_of
    verts, inv = cellv.verts, cellv.inv
    interior = ~exterior
    src = np.ascontiguousarray(src_pairs[:, 1], dtype=np.int64)
    vol = cellv.volume.tolist()
    v0s, v1s = cellv.vstart.tolist(), (cellv.vstart + cellv.vcount).tolist()
    t0s, t1s = cellv.tstart.tolist(), (cellv.tstart + cellv.tcount).tolist()
    s0s, s1s = sstart[:-1].tolist(), sstart[1:].tolist()
    cells = cellv.cells.tolist()
    for k in keep.tolist():
        v0, v1, t0, t1 = v0s[k], v1s[k], t0s[k], t1s[k]
        frags.append(_trusted_fragment(
            verts[v0:v1], inv[t0:t1] - v0, interior[t0:t1], None if uv_all is None else uv_all[v0:v1], None,
            src[s0s[k]:s1s[k]], vol[k], cellv.com[k], np.asarray(hulls[k], dtype=np.float64), True,
        ))
        cell_of.append(cells[k])
    return frags, cell_of


# --------------------------------------------------------------------------- convex many-plane path


def _convex_many(prep: PreparedMesh) -> bool:
    """Whether a prepared mesh is convex (any plane count), by a local test at every edge.

    Every edge's neighbouring face has its far vertex on the inner side of the
    face's plane (within ``CONVEX_PLANE_RELATIVE``), the mesh is one body and
    outward wound: a closed, connected, locally convex surface bounds a convex solid.
    """
    v, f = prep.vertices, prep.faces
    if len(f) < 4 or prep.volume <= 0 or _n_bodies(prep) != 1:
        return False
    t = v[f]
    cr = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    area2 = np.linalg.norm(cr, axis=1)
    if not (area2 > 0).all():
        return False
    nrm = cr / area2[:, None]
    off = np.einsum("ij,ij->i", nrm, t[:, 0])
    g = prep.edge_neighbour // 3                      # (3F,) neighbour face across each edge
    far = v[f[g]]                                      # (3F, 3, 3): every vertex of the neighbour
    own = np.repeat(np.arange(len(f)), 3)
    d = np.einsum("kmj,kj->km", far, nrm[own]) - off[own, None]
    return bool(d.max() <= tol.CONVEX_PLANE_RELATIVE * prep.diagonal)


def _ramp(cnt: np.ndarray) -> np.ndarray:
    """0, 1, ..., cnt[0] - 1, 0, 1, ..., cnt[1] - 1, ... (int64)."""
    return np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)


def _lerp_canonical(a, b, da, db):
    """Crossing of segments ``a``-``b`` (K, 3) with a plane (signed distances ``da``, ``db``),
    computed from the lexicographically smaller end, so a segment gives the same
    bits whichever way it is traversed."""
    lt = (a[:, 0] < b[:, 0]) | ((a[:, 0] == b[:, 0]) & ((a[:, 1] < b[:, 1]) | ((a[:, 1] == b[:, 1]) & (a[:, 2] < b[:, 2]))))
    p_lo = np.where(lt[:, None], a, b)
    p_hi = np.where(lt[:, None], b, a)
    d_lo = np.where(lt, da, db)
    d_hi = np.where(lt, db, da)
    t = d_lo / (d_lo - d_hi)
    return p_lo + t[:, None] * (p_hi - p_lo)


def _plane_dist(p, n, o):
    """Signed distances, elementwise (same bits for the same point and plane everywhere)."""
    return p[..., 0] * n[..., 0] + p[..., 1] * n[..., 1] + p[..., 2] * n[..., 2] - o


def _fracture_convex_many(solid: _Solid, cells: VoronoiCells):
    """Every cell ∩ convex solid (any number of face planes), no booleans.

    Exterior faces are the input triangles clipped by the cell's bisector
    planes (triangles with all corners in one cell are kept whole; the others
    are clipped, vectorised over (triangle, cell) pairs, Sutherland-Hodgman
    by each plane the triangle violates, crossings computed canonically so
    triangles sharing an edge share the crossing's bits). Each interior face
    (cell ∩ solid on one bisector) is convex: the clipped polygons' points on
    that plane plus the cell corners inside the solid on it, ordered by angle.
    Returns (fragments, cell per fragment), or None (degenerate: not closed by
    index, or the volume check fails) so the caller uses manifold3d.
    """
    from scipy.spatial import cKDTree

    from .finish import fibonacci_directions, support_points_batch

    prep = solid.prep
    V, F = prep.vertices, prep.faces
    n = len(cells.seeds)
    seeds = cells.seeds
    diag = prep.diagonal
    eps_on = tol.CONVEX_ON_PLANE_RELATIVE * diag
    eps_corner = tol.CONVEX_PLANE_RELATIVE * diag
    pn_all, po_all = cells.all_planes()
    indptr, indices = cells.indptr, cells.indices
    npl = np.diff(indptr)
    owner = cKDTree(seeds).query(V)[1].astype(np.int64)
    fo = owner[F]                                                  # (F, 3)
    whole = (fo[:, 0] == fo[:, 1]) & (fo[:, 1] == fo[:, 2])
    mixed = np.flatnonzero(~whole)
    # candidate (triangle, cell) pairs. Per vertex of a mixed triangle: its owner, and each
    # neighbour k of the owner whose side of their bisector comes within the longest edge of
    # the mesh of the vertex (every point of a triangle at the vertex is that close)
    if solid._edge_max is None:
        tt = V[F]
        solid._edge_max = float(np.sqrt(max(((tt[:, 1] - tt[:, 0]) ** 2).sum(1).max(), ((tt[:, 2] - tt[:, 1]) ** 2).sum(1).max(),
                                            ((tt[:, 0] - tt[:, 2]) ** 2).sum(1).max())))
    reach = solid._edge_max + eps_corner
    tm = F[mixed]
    mv = np.unique(tm)
    o = owner[mv]
    cnt = npl[o]
    rr = np.repeat(np.arange(len(mv)), cnt)
    pl = np.repeat(indptr[o], cnt) + _ramp(cnt)
    hit = _plane_dist(V[mv[rr]], pn_all[pl], po_all[pl]) >= -reach
    vc_v = np.concatenate([np.arange(len(mv)), rr[hit]])
    vc_c = np.concatenate([o, indices[pl[hit]]])
    so = np.argsort(vc_v, kind="stable")
    vc_c = vc_c[so]
    vptr = np.searchsorted(vc_v[so], np.arange(len(mv) + 1))
    loc = np.searchsorted(mv, tm)
    keys = []
    for k in range(3):
        cnt = vptr[loc[:, k] + 1] - vptr[loc[:, k]]
        keys.append(vc_c[np.repeat(vptr[loc[:, k]], cnt) + _ramp(cnt)] * np.int64(len(F)) + np.repeat(mixed, cnt))
    key = np.unique(np.concatenate(keys))
    nF = np.int64(len(F))
    nV = np.int64(len(V))

    def sides(pc, pt):
        """Pairs that surely miss (all corners outside one plane) and the planes each pair violates."""
        cvk = pc[:, None] * nV + F[pt]
        ucv, inv3 = np.unique(cvk, return_inverse=True)
        inv3 = inv3.reshape(-1, 3)
        ucell, uvert = ucv // nV, ucv % nV
        cnt = npl[ucell]
        rstart = np.cumsum(cnt) - cnt
        ur = np.repeat(np.arange(len(ucv)), cnt)
        upl = np.repeat(indptr[ucell], cnt) + _ramp(cnt)
        outside = _plane_dist(V[uvert[ur]], pn_all[upl], po_all[upl]) > 0
        cnt = npl[pc]
        prow = np.repeat(np.arange(len(pc)), cnt)
        j = _ramp(cnt)
        pidx = indptr[pc][prow] + j
        o0, o1, o2 = (outside[rstart[inv3[prow, k]] + j] for k in range(3))
        miss = np.zeros(len(pc), bool)
        miss[prow[o0 & o1 & o2]] = True
        viol = (o0 | o1 | o2) & ~miss[prow]
        return ~miss, prow[viol], pidx[viol]

    # a triangle that meets cell k and crosses its plane towards site j may meet cell j too:
    # add such pairs until none is new (big triangles span cells that own none of their corners)
    seen, batch = key, key
    got_p, got_vk, got_vp = [], [], []
    for _ in range(n + 1):
        bc, bt = batch // nF, batch % nF
        kb, vrow, vplane = sides(bc, bt)
        got_p.append(batch[kb])
        got_vk.append(batch[vrow])
        got_vp.append(vplane)
        nb = np.unique(indices[vplane] * nF + bt[vrow])
        nb = nb[~np.isin(nb, seen)]
        if len(nb) == 0:
            break
        seen = np.union1d(seen, nb)
        batch = nb
    else:
        return None
    keys = np.concatenate(got_p)
    ko = np.argsort(keys, kind="stable")
    keys = keys[ko]
    pc, pt = keys // nF, keys % nF                                # sorted by cell, then triangle
    vk, vplane = np.concatenate(got_vk), np.concatenate(got_vp)
    vrow = np.searchsorted(keys, vk)
    vo = np.lexsort((vplane, vrow))
    vrow, vplane = vrow[vo], vplane[vo]
    nv = np.bincount(vrow, minlength=len(pc))
    K = len(pc)
    W = 3 + (int(nv.max()) if K else 0)
    poly = np.zeros((K, W, 3))
    pid = np.full((K, W), -1, np.int64)
    poly[:, :3] = V[F[pt]]
    pid[:, :3] = F[pt]
    pcnt = np.full(K, 3, np.int64)
    vstart = np.cumsum(nv) - nv
    cols = np.arange(W)
    for r in range(int(nv.max()) if K else 0):
        sel = np.flatnonzero(nv > r)
        g = vplane[vstart[sel] + r]
        P = poly[sel]
        I = pid[sel]
        c = pcnt[sel]
        dd = _plane_dist(P, pn_all[g][:, None, :], po_all[g][:, None])
        valid = cols[None, :] < c[:, None]
        nj = np.where(cols[None, :] + 1 < c[:, None], cols[None, :] + 1, 0)
        dn = np.take_along_axis(dd, nj, axis=1)
        inn = valid & (dd <= 0)
        crs = valid & (((dd < 0) & (dn > 0)) | ((dd > 0) & (dn < 0)))
        flags = np.stack([inn, crs], axis=2).reshape(len(sel), 2 * W)
        posn = np.cumsum(flags, axis=1) - 1
        newc = flags.sum(axis=1)
        outP = np.zeros_like(P)
        outI = np.full_like(I, -1)
        rs, js = np.nonzero(inn)
        outP[rs, posn[rs, 2 * js]] = P[rs, js]
        outI[rs, posn[rs, 2 * js]] = I[rs, js]
        rs, js = np.nonzero(crs)
        jn = nj[rs, js]
        outP[rs, posn[rs, 2 * js + 1]] = _lerp_canonical(P[rs, js], P[rs, jn], dd[rs, js], dd[rs, jn])
        poly[sel], pid[sel], pcnt[sel] = outP, outI, newc
    ok = pcnt >= 3
    pc, pt, poly, pid, pcnt = pc[ok], pt[ok], poly[ok], pid[ok], pcnt[ok]
    # ---- vertex ids: input vertices by index, new points by (cell, exact coordinates)
    valid = cols[None, :] < pcnt[:, None]
    cell_c = np.broadcast_to(pc[:, None], pid.shape)[valid]
    pid_c = pid[valid]
    pts_c = poly[valid]
    new = pid_c < 0
    nk = np.concatenate([cell_c[new, None].astype(np.float64), pts_c[new]], axis=1)
    nk = np.ascontiguousarray(nk).view(np.dtype((np.void, 32))).reshape(-1)
    ukey, uinv = np.unique(nk, return_inverse=True)
    uinv = uinv.reshape(-1)
    newpts = np.ascontiguousarray(ukey).view(np.float64).reshape(-1, 4)
    gid = np.empty(len(pid_c), np.int64)                           # global point id: V + new index
    gid[~new] = pid_c[~new]
    gid[new] = nV + uinv
    allP = np.vstack([V, newpts[:, 1:]])
    # cell corners inside the solid
    tets, cc = cells.tets[cells.tet_ok], cells.centres[cells.tet_ok]
    inb = np.isfinite(cc).all(axis=1) & (tets < n).any(axis=1) & (cc > solid.lo).all(axis=1) & (cc < solid.hi).all(axis=1)
    tin = np.flatnonzero(inb)
    tin = tin[solid.grid.contains(cc[tin])]
    tv4 = tets[tin].reshape(-1)
    real = tv4 < n
    ccell = tv4[real]
    cpts = cc[np.repeat(tin, 4)[real]]
    corner_id = len(allP) + np.arange(len(cpts))
    allP = np.vstack([allP, cpts])
    # ---- interior faces: points on each bisector of each cell
    # candidates: new points (with their cell) and corners; an input vertex lies on a bisector
    # only by coincidence (the closure check below then fails and the manifold path runs)
    ecell = np.concatenate([cell_c[new], ccell])
    eid = np.concatenate([gid[new], corner_id])
    u = np.unique(ecell * np.int64(len(allP)) + eid)
    ecell, eid = u // len(allP), u % len(allP)
    iscorner = eid >= corner_id[0] if len(corner_id) else np.zeros(len(eid), bool)
    cnt = npl[ecell]
    erow = np.repeat(np.arange(len(eid)), cnt)
    eplane = np.repeat(indptr[ecell], cnt) + np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    de = np.abs(_plane_dist(allP[eid[erow]], pn_all[eplane], po_all[eplane]))
    on = de <= np.where(iscorner[erow], eps_corner, eps_on)
    erow, eplane = erow[on], eplane[on]
    # order the points of each (cell, plane) group by angle around their mean
    o = np.argsort(eplane, kind="stable")
    erow, eplane = erow[o], eplane[o]
    gstart = np.flatnonzero(np.r_[True, eplane[1:] != eplane[:-1]])
    gsize = np.diff(np.r_[gstart, len(eplane)])
    grp = np.repeat(np.arange(len(gstart)), gsize)
    pts = allP[eid[erow]]
    cen = np.zeros((len(gstart), 3))
    np.add.at(cen, grp, pts)
    cen /= gsize[:, None]
    nrm = pn_all[eplane[gstart]]
    helper = np.where(np.abs(nrm[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    ua = cross3(nrm, helper)
    ua /= np.linalg.norm(ua, axis=1, keepdims=True)
    wa = cross3(nrm, ua)
    rel = pts - cen[grp]
    ang = np.arctan2(np.einsum("ij,ij->i", rel, wa[grp]), np.einsum("ij,ij->i", rel, ua[grp]))
    o = np.lexsort((ang, grp))
    erow, grp = erow[o], grp[o]
    big = gsize >= 3
    sel = big[grp]
    ring = eid[erow[sel]]
    rsize = gsize[big]
    rcell = ecell[erow[gstart[big]]]                               # groups keep their positions after the sort
    rplane = eplane[gstart[big]]
    # ---- triangles: interior fans, exterior fans, whole triangles
    rst = np.cumsum(rsize) - rsize
    tf, j = _fan(rsize)
    b0 = rst[tf]
    it = np.stack([ring[b0], ring[b0 + j], ring[b0 + j + 1]], axis=1)
    it_cell = rcell[tf]
    it_plane = rplane[tf]
    gidm = np.full(pid.shape, -1, np.int64)
    gidm[valid] = gid
    tf, j = _fan(pcnt)
    et = np.stack([gidm[tf, 0], gidm[tf, j], gidm[tf, j + 1]], axis=1)
    et_cell, et_src = pc[tf], pt[tf]
    wt = np.flatnonzero(whole)
    tri_all = np.concatenate([it, et, F[wt]])
    tcell = np.concatenate([it_cell, et_cell, fo[wt, 0]])
    tsrc = np.concatenate([np.full(len(it), -1, np.int64), et_src, wt])
    tplane = np.concatenate([it_plane, np.full(len(et) + len(wt), -1, np.int64)])
    o = np.argsort(tcell, kind="stable")
    tri_all, tcell, tsrc, tplane = tri_all[o], tcell[o], tsrc[o], tplane[o]
    exterior = tsrc >= 0
    # closed by index: every directed edge has its reverse, once
    NP = np.int64(len(allP))
    ea = tri_all.reshape(-1)
    eb = tri_all[:, [1, 2, 0]].reshape(-1)
    ec = np.repeat(tcell, 3)
    fwd = (ec * NP + ea) * NP + eb
    rev = (ec * NP + eb) * NP + ea
    fs = np.sort(fwd)
    if len(fs) == 0 or (fs[1:] == fs[:-1]).any() or (ea == eb).any() or not np.array_equal(fs, np.sort(rev)):
        return None
    cellv = _per_cell(allP, tri_all, tcell)
    if abs(cellv.volume.sum() - prep.volume) > 10 * tol.VOLUME_RELATIVE * prep.volume or (cellv.volume < 0).any():
        return None
    ukey, inv, verts, cells_out, vst, vcount = cellv.ukey, cellv.inv, cellv.verts, cellv.cells, cellv.vstart, cellv.vcount
    rank = cellv.rank
    # source faces (input face index) per fragment
    sp = np.stack([rank[exterior], prep.face_index[tsrc[exterior]]], axis=1)
    sp = sp[sp[:, 1] >= 0]
    sp = sp[np.unique(sp[:, 0] * (len(F) + 1) + sp[:, 1], return_index=True)[1]]
    sst = np.searchsorted(sp[:, 0], np.arange(len(cells_out) + 1))
    uv_all = None
    if solid.has_uv:
        uv_all = np.zeros((len(verts), 2))
        itr = np.flatnonzero(~exterior)
        if len(itr):
            corner = inv[itr].reshape(-1)
            uv_all[corner] = planar_uv(verts[corner], np.repeat(pn_all[tplane[itr]], 3, axis=0))
        etr = np.flatnonzero(exterior)
        if len(etr):
            corner = inv[etr].reshape(-1)
            src = np.repeat(tsrc[etr], 3)
            a, b, c = (V[F[src, k]] for k in range(3))
            p = verts[corner]
            v0, v1, v2 = b - a, c - a, p - a
            d00, d01, d11 = (v0 * v0).sum(1), (v0 * v1).sum(1), (v1 * v1).sum(1)
            d20, d21 = (v2 * v0).sum(1), (v2 * v1).sum(1)
            den = d00 * d11 - d01 * d01
            bv = (d11 * d20 - d01 * d21) / den
            bw = (d00 * d21 - d01 * d20) / den
            uvt = prep.uv[F[src]]
            uv_all[corner] = (1 - bv - bw)[:, None] * uvt[:, 0] + bv[:, None] * uvt[:, 1] + bw[:, None] * uvt[:, 2]
    # collider points: support points along the Fibonacci directions. An input vertex none of whose
    # triangles was clipped has the solid's own neighbourhood in the fragment, so (convex solid) it
    # is extreme in a direction only if it is the whole solid's support point there: the search
    # skips the other such vertices (same maxima, far fewer points)
    if solid._support_ids is None:
        proj = np.einsum("ij,jk->ik", V, fibonacci_directions(tol.MAX_HULL_VERTICES))
        solid._support_ids = np.unique(np.flatnonzero((proj >= proj.max(axis=0)).any(axis=1)))
    gp = ukey % NP
    keepv = gp >= nV
    near = np.zeros(len(V) + 1, bool)
    near[F[mixed].reshape(-1)] = True
    near[solid._support_ids] = True
    keepv[~keepv] = near[gp[~keepv]]
    ccount = np.bincount(np.repeat(np.arange(len(cells_out)), vcount)[keepv], minlength=len(cells_out))
    if (ccount == 0).any():
        hulls = support_points_batch(verts, np.r_[vst, len(verts)])
    else:
        hulls = support_points_batch(verts[keepv], np.r_[0, np.cumsum(ccount)])
    return _convex_fragments(cellv, exterior, uv_all, sp, sst, hulls, prep.volume)


def fracture_volume_detailed(
    mesh: trimesh.Trimesh,
    n: int,
    rng: np.random.Generator,
    *,
    points=None,
    impact=None,
    radius: float | None = None,
    convex_path: bool = True,
) -> VolumeFracture:
    """Volume fracture with its bookkeeping; see :func:`fracture_volume`.

    ``convex_path=False`` forces the manifold3d clipping even where the convex
    fast path applies (for tests and comparisons).

    Returns
    -------
    VolumeFracture
    """
    solid = solid_for(mesh)
    diag = solid.prep.diagonal
    c = None
    if radius is not None:
        if impact is None:
            raise FractureError("radius needs an impact point (impact=(x, y, z))")
        radius = float(radius)
        if not np.isfinite(radius) or radius <= 0:
            raise FractureError(f"radius must be a positive finite length, got {radius!r}")
    if impact is not None:
        c = np.asarray(impact, dtype=np.float64).reshape(-1)
        if c.shape != (3,) or not np.isfinite(c).all():
            raise FractureError(f"impact must be a finite (3,) point, got {impact!r}")
        if not solid.contains(c[None])[0]:
            cp, dist = solid.surface_point(c)
            if dist > tol.IMPACT_SNAP_RELATIVE * diag:
                warnings.warn(
                    f"impact point {c.tolist()} is outside the solid; using the nearest surface point "
                    f"{cp.tolist()} ({dist:.3g} m away)",
                    ImpactSnapWarning,
                    stacklevel=3,
                )
            c = cp

    if points is not None:
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise FractureError(f"the volume method needs (S, 3) seed points, got shape {pts.shape}")
        seeds = dedupe_seeds(pts, diag)
    else:
        seeds = sample_seeds(solid, n, rng, impact=c, radius=radius)
        if len(seeds) == 0:
            seeds = np.zeros((0, 3))

    M = solid.manifold
    if len(seeds) <= 1 and radius is None:
        frags = []
        for part in _islands(M):
            fr = _piece_fragment(part, solid, None, None)
            if fr is not None:
                frags.append(fr)
        frags.sort(key=_order_key)
        return VolumeFracture(frags, np.zeros(len(frags), np.int64), seeds, None, c, radius)
    if len(seeds) == 0:  # radius set, but no seed could be placed: nothing breaks
        frags = [fr for fr in (_piece_fragment(p, solid, None, None) for p in _islands(M)) if fr is not None]
        return VolumeFracture(frags, np.full(len(frags), FAR, np.int64), seeds, None, c, radius)

    extra = _impact_guards(seeds, c, radius) if radius is not None else None
    # box-bounded cells (smaller hulls) pay off only where booleans are expensive
    big = solid.prep.faces.shape[0] > tol.CHUNK_MIN_TRIANGLES
    cs = solid.convex if radius is None and convex_path else None
    # the convex few-seed path needs no triangulation: qhull runs only if something reads it
    lazy = cs is not None and _few_seeds(len(seeds), cs)
    cells = voronoi_cells(seeds, solid.lo, solid.hi, extra=extra, mirror=big, lazy=lazy)
    if cs is not None:
        got = _fracture_convex(solid, cs, cells)
        if got is not None:
            return VolumeFracture(got[0], np.asarray(got[1], np.int64), seeds, cells, c, radius,
                                  {"free_cells": 0, "booleans": 0, "boolean_triangles": 0, "convex": True})
    elif radius is None and convex_path and solid.convex_many:
        got = _fracture_convex_many(solid, cells)
        if got is not None:
            return VolumeFracture(got[0], np.asarray(got[1], np.int64), seeds, cells, c, radius,
                                  {"free_cells": 0, "booleans": 0, "boolean_triangles": 0, "convex_many": True})
    which = np.arange(len(seeds))
    seed_inside = np.ones(len(seeds), bool) if points is None else solid.grid.contains(seeds)
    pieces, hulls, stats = _clip_cells(solid, cells, which, seed_inside)
    geoms = [_piece_geometry(g, solid, *cells.planes(i)) for i, g in pieces]
    out = [(i, fr) for (i, _), fr in zip(pieces, _finish(geoms, solid)) if fr is not None]
    out.sort(key=lambda t: (t[0],) + _order_key(t[1]))
    frags = [fr for _, fr in out]
    cell_of = [i for i, _ in out]
    if radius is not None:
        union = m3.Manifold.batch_boolean([hulls[int(i)] for i in which], m3.OpType.Add)
        # the union of face-touching cells can leave zero-volume sliver shells: drop them
        up = union.decompose()
        if len(up) > 1:
            uv = [p.volume() for p in up]
            keep = [p for p, v in zip(up, uv) if v > tol.MIN_FRAGMENT_VOLUME_RELATIVE * sum(uv)]
            union = _compose(keep) if keep else union
        far = []
        for part in _islands(M - union):
            fr = _piece_fragment(part, solid, None, None)
            if fr is not None:
                far.append(fr)
        far.sort(key=_order_key)
        frags += far
        cell_of += [FAR] * len(far)
    return VolumeFracture(frags, np.asarray(cell_of, np.int64), seeds, cells, c, radius, stats)


def fracture_volume(
    mesh: trimesh.Trimesh,
    n: int,
    rng: np.random.Generator,
    *,
    points=None,
    impact=None,
    radius: float | None = None,
) -> list[Fragment]:
    """Fracture a closed mesh into 3D Voronoi cells (``method="volume"``).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Closed solid (open meshes are repaired where trimesh can; otherwise
        the surface method is used instead, with a FractureWarning).
    n : int
        Seed count (ignored when ``points`` is given).
    rng : numpy.random.Generator or None
        Seed placement randomness (determinism: same generator state, same result); unused,
        may be None, when ``points`` are given.
    points : (S, 3) float, optional
        Explicit seeds; seeds outside the solid give no fragment.
    impact : (3,) float, optional
        Seeds are concentrated around this point (projected onto the surface,
        with a FractureWarning, if it lies outside the solid).
    radius : float, optional
        With ``impact``: only the solid within (about) ``radius`` of the
        impact breaks, into ``n`` cells; the rest stays one fragment per
        connected island (see the module docstring).

    Returns
    -------
    list of Fragment
        Closed, outward-wound fragments whose volumes sum to the input's.
        ``interior`` marks the cut faces (on Voronoi bisector planes).

    Raises
    ------
    FractureError
        Unusable input or parameters.
    """
    try:
        return fracture_volume_detailed(mesh, n, rng, points=points, impact=impact, radius=radius).fragments
    except FractureError as exc:
        if "closed (watertight) mesh is needed" not in str(exc) or "could not repair" not in str(exc):
            raise
        reason = str(exc)
    try:
        from .surface import fracture_surface
    except ImportError as exc:  # pragma: no cover - surface method missing
        raise FractureError(f"{reason}; the surface-method fallback is unavailable ({exc})") from exc
    warnings.warn(
        f"volume method needs a closed solid: {reason}; falling back to the surface method",
        FractureWarning,
        stacklevel=3,
    )
    pts = None if points is None else np.asarray(points, dtype=np.float64)
    return fracture_surface(mesh, n, rng, points=pts)
