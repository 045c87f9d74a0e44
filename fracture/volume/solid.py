"""The solid the volume method cuts, prepared once per mesh content and cached.

:func:`solid_for` runs :func:`fracture.prepare_mesh` (weld, validate,
repair) once per mesh content and keeps the result with its
``manifold3d.Manifold`` (per-vertex UVs as vertex properties, the prepared
face index as ``face_id``, a reserved ``run_original_id``) in a small LRU
cache, so repeated fractures of one mesh (the real-time case: a prop breaking
again and again) skip this step. Everything else the methods derive from the
mesh alone is built on first use and cached with it (:class:`_Solid`): the
inside-test grid (with its per-triangle query table), the surface occupancy
table and coarse material grid of the boolean path, its tree of solid pieces
(:class:`_Chunk`), the convexity descriptions of the two convex paths
(:mod:`fracture.volume.convexity`), and what the clipping path reads of every
triangle (:class:`_Triangles`: corners, boxes, bounding spheres, planes; and
the barycentric UV table of a textured mesh).

Meshes that are several bodies become one solid: closed bodies that overlap
(convex-decomposition collision meshes) or that touch along edges
(non-manifold after welding) are merged with a manifold3d boolean union, with
a FractureWarning.
"""
from __future__ import annotations

import warnings
from collections import OrderedDict
from dataclasses import dataclass

import manifold3d as m3
import numpy as np
import trimesh

from .. import tolerances as tol
from ..errors import FractureError, FractureWarning, UnrepairableMeshError
from ..finish import cross3, fibonacci_directions
from ..prepare import PreparedMesh, edge_topology, n_bodies, prepare_mesh
from ..topology import weld_meshgl
from ..voronoi import ParityGrid, VoronoiCells
from .convexity import _ConvexSolid, _convex_many, _convex_solid
from .vec import _dots, _ramp

__all__ = ["_Solid", "_Chunk", "solid_for", "clear_cache"]


@dataclass(eq=False)
class _Solid:
    """One prepared solid and everything derived from it, built on first use and cached.

    Attributes
    ----------
    prep : PreparedMesh
        The prepared (welded, closed, outward) mesh, or the union of its bodies.
    manifold : manifold3d.Manifold
        ``prep`` as a Manifold, vertex properties ``x y z [u v]``, ``face_id`` the
        prepared face index, original id ``run_id``.
    run_id : int
        The Manifold's original id: faces of a boolean result that carry it are exterior.
    lo, hi : (3,) float64
        Bounding box of the prepared vertices.
    has_uv : bool
        Whether ``prep.uv`` exists (and the Manifold carries it).
    """

    prep: PreparedMesh
    manifold: m3.Manifold
    run_id: int
    lo: np.ndarray
    hi: np.ndarray
    has_uv: bool
    # caches of the properties below (None: not built yet; False for a declined convexity)
    _grid: ParityGrid | None = None
    _trimesh: trimesh.Trimesh | None = None
    _occ: tuple | None = None
    _root: "_Chunk | None" = None
    _coarse: tuple | None = None
    _convex: "_ConvexSolid | bool | None" = None
    _convex_many: bool | None = None
    _convex_local: bool | None = None
    _support_ids: np.ndarray | None = None
    _edge_max: float | None = None
    _triangles: "_Triangles | None" = None
    _uv_barycentric: np.ndarray | None = None

    @property
    def grid(self) -> ParityGrid:
        """Ray-parity inside test of the prepared mesh (cached)."""
        if self._grid is None:
            self._grid = ParityGrid(self.prep.vertices, self.prep.faces, reuse=True)
        return self._grid

    @property
    def triangles(self) -> "_Triangles":
        """What the clipping path reads of every prepared triangle, whatever the seeds (cached)."""
        if self._triangles is None:
            self._triangles = _Triangles.of(self.prep.vertices, self.prep.faces)
        return self._triangles

    @property
    def uv_barycentric(self) -> np.ndarray:
        """(F, 19) float64 per prepared triangle ``(a, b, c)``, for barycentric UVs of points on it
        (``has_uv`` only; cached): ``a`` (3), ``v0 = b - a`` (3), ``v1 = c - a`` (3), ``v0.v0``,
        ``v0.v1``, ``v1.v1``, ``v0.v0 * v1.v1 - (v0.v1)**2``, the corners' UVs (2 each)."""
        if self._uv_barycentric is None:
            v, f = self.prep.vertices, self.prep.faces
            a, b, c = (np.take(v, f[:, k], axis=0) for k in range(3))
            v0, v1 = b - a, c - a
            d00, d01, d11 = (v0 * v0).sum(1), (v0 * v1).sum(1), (v1 * v1).sum(1)
            uvt = np.take(self.prep.uv, f, axis=0).reshape(-1, 6)
            self._uv_barycentric = np.column_stack([a, v0, v1, d00, d01, d11, d00 * d11 - d01 * d01, uvt])
        return self._uv_barycentric

    def warm(self) -> None:
        """Build now the per-mesh data every fracture of this solid reads, whatever its seeds: the
        inside-test grid, the convexity descriptions, and, where the clipping path can run (no caps,
        neither convex path), the per-triangle tables (:attr:`triangles`, :attr:`uv_barycentric`).

        :func:`solid_for` calls it when it prepares a solid, so that
        :func:`fracture.precompute` (``method="volume"``, what the game runs at load) leaves the
        first break only the work its seeds decide. Built lazily otherwise; the same values.
        """
        self.grid
        cs, many = self.convex, self.convex_many
        if cs is not None:
            self.convex_local  # (read where the cost model prefers the many-plane path)
        clipping = cs is None and not many and self.prep.cap is None
        if clipping:
            self.triangles
        if self.has_uv and (many or clipping):
            self.uv_barycentric

    def _touched_voxels(self, g: int) -> tuple[np.ndarray, np.ndarray]:
        """(voxel size (3,), touched (G, G, G) bool): the voxels of a ``g``-per-axis grid over the
        solid's box that some surface triangle's bounding box touches."""
        v, f = self.prep.vertices, self.prep.faces
        vox = np.maximum(self.hi - self.lo, 1e-300) / g
        t = v[f]
        i0 = np.clip(np.floor((t.min(axis=1) - self.lo) / vox).astype(np.int64), 0, g - 1)
        i1 = np.clip(np.floor((t.max(axis=1) - self.lo) / vox).astype(np.int64), 0, g - 1)
        ext = i1 - i0 + 1
        cnt = ext.prod(axis=1)
        tri = np.repeat(np.arange(len(f)), cnt)
        k = _ramp(cnt)
        e = ext[tri]
        touched = np.zeros((g, g, g), bool)
        touched[i0[tri, 0] + k % e[:, 0], i0[tri, 1] + (k // e[:, 0]) % e[:, 1], i0[tri, 2] + k // (e[:, 0] * e[:, 1])] = True
        return vox, touched

    @property
    def occupancy(self) -> tuple:
        """(origin (3,), voxel (3,), G, prefix (G+1, G+1, G+1) int64): voxels touched by
        surface-triangle bounding boxes, as a 3D summed-area table."""
        if self._occ is None:
            g = int(np.clip(round(2.0 * len(self.prep.faces) ** (1.0 / 3.0)), 4, 64))
            vox, touched = self._touched_voxels(g)
            pre = np.zeros((g + 1, g + 1, g + 1), np.int64)
            pre[1:, 1:, 1:] = touched.cumsum(0).cumsum(1).cumsum(2)
            self._occ = (self.lo, vox, g, pre)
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

    @property
    def coarse(self) -> tuple:
        """(material (G, G, G) bool, voxel (3,)): coarse voxels that may hold solid
        material (touched by a surface-triangle bounding box, or centre inside)."""
        if self._coarse is None:
            g = tol.COARSE_GRID
            vox, touched = self._touched_voxels(g)
            idx = np.stack(np.meshgrid(np.arange(g), np.arange(g), np.arange(g), indexing="ij"), axis=-1).reshape(-1, 3)
            centres = self.lo + (idx + 0.5) * vox
            mat = touched.reshape(-1).copy()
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
        """The whole solid as the root of the tree of pieces (:class:`_Chunk`)."""
        if self._root is None:
            pad = 1e-6 * self.prep.diagonal
            self._root = _Chunk(self.lo - pad, self.hi + pad, self.manifold, 0)
        return self._root

    @property
    def convex(self) -> "_ConvexSolid | None":
        """The solid's plane description when it is convex with few planes (cached), else None."""
        if self._convex is None:
            self._convex = _convex_solid(self.prep) or False
        return self._convex or None

    @property
    def convex_many(self) -> bool:
        """Whether the solid is convex with more planes than the few-plane path takes (cached)."""
        if self._convex_many is None:
            self._convex_many = self.convex is None and _convex_many(self.prep)
        return self._convex_many

    @property
    def convex_local(self) -> bool:
        """Whether the solid is convex by the many-plane path's local edge test, whatever its plane
        count (cached): the many-plane path may also take a few-plane solid when it is cheaper there."""
        if self._convex_local is None:
            self._convex_local = bool(self.convex_many) or _convex_many(self.prep)
        return self._convex_local

    def few_plane_cheaper(self, n_seeds: int) -> bool:
        """Whether the convex few-plane path's estimated cost at ``n_seeds`` seeds is at most the
        many-plane path's (``CONVEX_FEW_COST_MS``, ``CONVEX_MANY_COST_MS``)."""
        faces = len(self.prep.faces)
        cell = (abs(self.prep.volume) / max(n_seeds, 1)) ** (1.0 / 3.0)
        span = 1.0 + self.edge_max / max(cell, 1e-300)
        fa, fb = tol.CONVEX_FEW_COST_MS
        ma, mb = tol.CONVEX_MANY_COST_MS
        return fa + fb * faces <= ma + mb * faces * span * span

    def clipping_cheaper(self, n_seeds: int) -> bool:
        """Whether the clipping path's estimated cost at ``n_seeds`` seeds is below the boolean
        path's (``CLIPPED_COST_MS``: ``a + b * seeds + c * sqrt(faces)``; ``BOOLEAN_COST_MS``:
        ``d * seeds + e * faces``): the booleans win only on small meshes with very few seeds."""
        faces = len(self.prep.faces)
        a, b, c = tol.CLIPPED_COST_MS
        d, e = tol.BOOLEAN_COST_MS
        return a + b * n_seeds + c * faces ** 0.5 < d * n_seeds + e * faces

    @property
    def edge_max(self) -> float:
        """Length of the longest edge of the prepared triangles, in metres (cached)."""
        if self._edge_max is None:
            t = self.prep.vertices[self.prep.faces]
            self._edge_max = float(np.sqrt(max(((t[:, 1] - t[:, 0]) ** 2).sum(1).max(), ((t[:, 2] - t[:, 1]) ** 2).sum(1).max(),
                                               ((t[:, 0] - t[:, 2]) ** 2).sum(1).max())))
        return self._edge_max

    @property
    def support_ids(self) -> np.ndarray:
        """(K,) int64, sorted: the prepared vertices that are the solid's support point along at
        least one of the ``MAX_HULL_VERTICES`` Fibonacci directions (cached)."""
        if self._support_ids is None:
            proj = np.einsum("ij,jk->ik", self.prep.vertices, fibonacci_directions(tol.MAX_HULL_VERTICES))
            self._support_ids = np.unique(np.flatnonzero((proj >= proj.max(axis=0)).any(axis=1)))
        return self._support_ids

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(Q,) bool: which of ``points`` (Q, 3) lie strictly inside the solid.

        A convex solid with few planes is tested against its planes (one
        (G, Q) product), much cheaper than the ray-parity grid for the
        thousands of candidates of impact-weighted seed sampling; anything
        else goes to the grid.
        """
        cs = self.convex
        if cs is None:
            return self.grid.contains(points)
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        # (G, Q) layout: the reduction over planes runs along contiguous rows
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
        """The prepared mesh as a trimesh object (for closest-point queries; cached)."""
        if self._trimesh is None:
            self._trimesh = trimesh.Trimesh(self.prep.vertices, self.prep.faces, process=False, validate=False)
        return self._trimesh


@dataclass(eq=False)
class _Triangles:
    """Per-triangle data of a prepared mesh that the clipping path (:mod:`fracture.volume.clipped`)
    gathers for its (cell, triangle) pairs: built once per solid, not per fracture. Every row is
    computed as the clipping path computed it for its pairs, so gathering gives the same bits.

    Attributes
    ----------
    xyz : (F, 3, 3) float64
        The corners.
    lo_t, hi_t : (3, F) float64
        The bounding box, one row per axis.
    centre : (F, 3) float64
        Mean of the corners.
    radius : (F,) float64
        Largest corner distance from ``centre``.
    normal : (F, 3) float64
        Unit normal ``(b - a) x (c - a)`` normalised (NaN for a degenerate triangle).
    offset : (F,) float64
        ``normal . a``.
    """

    xyz: np.ndarray
    lo_t: np.ndarray
    hi_t: np.ndarray
    centre: np.ndarray
    radius: np.ndarray
    normal: np.ndarray
    offset: np.ndarray

    @classmethod
    def of(cls, vertices: np.ndarray, faces: np.ndarray) -> "_Triangles":
        t = np.take(vertices, faces, axis=0)
        c = t.mean(axis=1)
        r = np.sqrt(((t - c[:, None]) ** 2).sum(axis=2).max(axis=1))
        with np.errstate(invalid="ignore", divide="ignore"):
            nrm = cross3(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
            nrm /= np.sqrt(np.einsum("ij,ij->i", nrm, nrm))[:, None]
            off = np.einsum("ij,ij->i", nrm, t[:, 0])
        return cls(t, np.ascontiguousarray(t.min(axis=1).T), np.ascontiguousarray(t.max(axis=1).T), c, r, nrm, off)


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


#: Prepared solids by mesh content (:func:`_cache_key`), least recently used first.
_CACHE: OrderedDict = OrderedDict()
_CACHE_SIZE = 16


def clear_cache() -> None:
    """Forget every cached solid (the next fracture of any mesh prepares it again)."""
    _CACHE.clear()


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
        for msg in s.prep.warned:  # what the first preparation warned about, again
            warnings.warn(msg, FractureWarning, stacklevel=3)
        return s
    try:
        prep = prepare_mesh(mesh)
    except UnrepairableMeshError as exc:
        prep = _union_of_bodies(mesh, exc)
    else:
        # several bodies that overlap (e.g. convex-decomposition collision
        # meshes): the solid is their union
        bodies = _body_manifold(prep).decompose() if n_bodies(prep) > 1 else []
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
    s.warm()
    if key is not None:
        _CACHE[key] = s
        if len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    return s


def _union_of_bodies(mesh: trimesh.Trimesh, exc: UnrepairableMeshError) -> PreparedMesh:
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
    UnrepairableMeshError
        ``exc`` again when this does not give a closed solid either, or at
        once when the mesh's edges all pair up (inconsistent winding only).
    """
    if not exc.open_edges:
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
        warned=[msg],
    )
    warnings.warn(msg, FractureWarning, stacklevel=5)
    return prep



# --------------------------------------------------------------------------- Manifold meshes


def _runs(g) -> tuple[np.ndarray, np.ndarray]:
    ri = np.asarray(g.run_index, dtype=np.int64)
    ro = np.asarray(g.run_original_id, dtype=np.int64)
    return ri, ro


def _unpack(g, run_id: int):
    """MeshGL64 -> welded (vertices, faces, exterior mask, face_id, props)."""
    vp, tri, rep, used, compact = weld_meshgl(g)
    vidx = np.flatnonzero(used)
    faces = compact[rep[tri]]
    ri, ro = _runs(g)
    run_of_tri = np.searchsorted(ri, 3 * np.arange(len(tri)), side="right") - 1
    exterior = ro[run_of_tri] == run_id
    fid = np.asarray(g.face_id, dtype=np.int64) if len(g.face_id) else np.full(len(tri), -1, np.int64)
    return vp[vidx, :3], faces, exterior, fid, vp, tri, compact[rep]


