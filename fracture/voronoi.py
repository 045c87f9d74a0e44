"""3D Voronoi cells and a fast point-in-solid test for the volume method.

Two independent pieces of geometry used by :mod:`fracture.volume`:

* :func:`voronoi_cells` - bounded convex Voronoi cells of a seed set, from one
  ``scipy.spatial.Delaunay`` (qhull) call. The seeds' mirror images across the
  six faces of the padded region box bound every cell by that box (small cell
  hulls), and eight far "guard" points keep qhull's input full-dimensional.
  The box faces and the guards' bisectors lie outside the region of interest,
  so every face of a cell that can touch the solid lies on the bisector plane
  of its seed and a Delaunay neighbour. A cell's vertices are the circumcentres
  of the Delaunay tetrahedra incident to its seed; the cell is their convex hull.
* :class:`ParityGrid` - vectorised "is this point inside the closed mesh"
  test: a ray along +X from every query point, crossings counted against the
  triangles binned on a uniform YZ grid. Shared edges are evaluated in one
  canonical direction so a ray through an edge is counted exactly once.

Only numpy and scipy are used.
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import permutations

import numpy as np
from scipy.spatial import Delaunay, QhullError

from . import tolerances as tol
from .errors import FractureError
from .finish import cross3

__all__ = ["VoronoiCells", "voronoi_cells", "cell_faces", "ParityGrid", "dedupe_seeds"]


@dataclass(eq=False)
class VoronoiCells:
    """Bounded Voronoi cells of ``S`` seeds.

    Attributes
    ----------
    seeds : (S, 3) float64
    vertices : list of (K_i, 3) float64
        Vertices of cell ``i`` (circumcentres of its incident Delaunay
        tetrahedra; may repeat). The cell is their convex hull.
    indptr, indices : (S + 1,) int64, (E,) int64
        CSR Delaunay adjacency between real seeds: the neighbours of ``i`` are
        ``indices[indptr[i]:indptr[i + 1]]``. Every cell face that can touch
        the solid lies on the bisector of ``i`` and one of these.
    sites, tets, centres, tet_ok, neighbors
        The Delaunay triangulation (see below). Built by qhull on first use
        when the cells were made with ``lazy=True`` (the convex few-seed path
        never reads them).
    """

    seeds: np.ndarray
    _vertices: list | None = None
    _indptr: np.ndarray | None = None
    _indices: np.ndarray | None = None
    _planes: tuple | None = None
    #: all Delaunay sites (seeds first, then extra sites, mirrors, guards), (P, 3)
    _sites: np.ndarray | None = None
    #: Delaunay tetrahedra into ``sites`` (T, 4) and their circumcentres (T, 3)
    _tets: np.ndarray | None = None
    _centres: np.ndarray | None = None
    #: (T,) bool: tetrahedra that are not flat (only those have a circumcentre)
    _tet_ok: np.ndarray | None = None
    #: (T, 4) int64: tetrahedron across the face opposite each corner (-1 on the hull), qhull's ``neighbors``
    _neighbors: np.ndarray | None = None
    #: ``(lo, hi, extra, mirror)`` of :func:`voronoi_cells` while the triangulation is deferred
    _pending: tuple | None = None

    def _triangulate(self):
        args, self._pending = self._pending, None
        pts = _delaunay_sites(self.seeds, *args)
        n = len(self.seeds)
        try:
            dt = Delaunay(pts, qhull_options="Qbb Qc Qz Q12")
        except QhullError as exc:  # pragma: no cover - guards span 3D
            raise FractureError(f"qhull could not build the Voronoi diagram of {n} seeds: {exc}") from exc
        self._tets = dt.simplices.astype(np.int64)
        self._centres, self._tet_ok = _circumcentres(pts, self._tets)
        self._neighbors = dt.neighbors.astype(np.int64)
        self._sites = pts

    def _get(self, name):
        if self._pending is not None:
            self._triangulate()
        return getattr(self, name)

    sites = property(lambda self: self._get("_sites"))
    tets = property(lambda self: self._get("_tets"))
    centres = property(lambda self: self._get("_centres"))
    tet_ok = property(lambda self: self._get("_tet_ok"))
    neighbors = property(lambda self: self._get("_neighbors"))

    # vertices and adjacency are derived on first use (the convex fast path needs neither)
    @property
    def vertices(self) -> list:
        if self._vertices is None:
            n = len(self.seeds)
            tets, cc = self.tets[self.tet_ok], self.centres[self.tet_ok]
            flat_v = tets.reshape(-1)
            flat_t = np.repeat(np.arange(len(tets)), 4)
            real = flat_v < n
            flat_v, flat_t = flat_v[real], flat_t[real]
            order = np.argsort(flat_v, kind="stable")
            flat_v, flat_t = flat_v[order], flat_t[order]
            bounds = np.searchsorted(flat_v, np.arange(n + 1))
            self._vertices = [cc[flat_t[bounds[i]:bounds[i + 1]]] for i in range(n)]
        return self._vertices

    def _adjacency(self):
        n = len(self.seeds)
        tets = self.tets[self.tet_ok]
        ii, jj = np.triu_indices(4, 1)
        ea, eb = np.take(tets, ii, axis=1).reshape(-1), np.take(tets, jj, axis=1).reshape(-1)
        real = (ea < n) & (eb < n)
        ea, eb = ea[real], eb[real]
        key = _unique_values(np.concatenate([ea * n + eb, eb * n + ea]))
        self._indptr = np.searchsorted(key, np.arange(n + 1) * n).astype(np.int64)
        self._indices = (key % n).astype(np.int64)

    @property
    def indptr(self) -> np.ndarray:
        if self._indptr is None:
            self._adjacency()
        return self._indptr

    @property
    def indices(self) -> np.ndarray:
        if self._indices is None:
            self._adjacency()
        return self._indices

    def neighbours(self, i: int) -> np.ndarray:
        """(k,) int64: Delaunay neighbours of seed ``i`` among the real seeds."""
        return self.indices[self.indptr[i]:self.indptr[i + 1]]

    def planes(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Bisector planes of cell ``i``.

        Returns
        -------
        normals : (k, 3) float64
            Unit normals pointing from seed ``i`` towards each neighbour.
        offsets : (k,) float64
            ``normals[j] @ x == offsets[j]`` on the bisector; the cell is
            ``normals @ x <= offsets``.
        """
        if self._planes is None:
            src = np.repeat(np.arange(len(self.seeds)), np.diff(self.indptr))
            sj, si = np.take(self.seeds, self.indices, axis=0), np.take(self.seeds, src, axis=0)
            d = sj - si
            # (np.linalg.norm's sum of squares, ((x0 + x1) + x2), column by column)
            n = d / np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])[:, None]
            mid = 0.5 * (sj + si)
            self._planes = (n, np.einsum("ij,ij->i", n, mid))
        a, b = self.indptr[i], self.indptr[i + 1]
        return self._planes[0][a:b], self._planes[1][a:b]

    def all_planes(self) -> tuple[np.ndarray, np.ndarray]:
        """All bisector planes, CSR-aligned with ``indices``: (E, 3) normals, (E,) offsets."""
        self.planes(0)
        return self._planes


def _unique_values(a: np.ndarray) -> np.ndarray:
    """Sorted distinct values of a 1-D array (``np.unique(a)``): a sort and a mask, several times
    faster than numpy 2.4's hash-based ``np.unique`` without ``return_*`` (as
    :func:`fracture.volume.vec._unique_values`, which this module cannot import: the volume
    package imports it)."""
    srt = np.sort(a.reshape(-1))
    keep = np.empty(len(srt), bool)
    keep[:1] = True
    np.not_equal(srt[1:], srt[:-1], out=keep[1:])
    return srt[keep]


def _sort_order(key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(np.sort(key), np.argsort(key, kind="stable"))`` for integer keys (N,): one ``np.sort`` of the
    keys with each index packed below them where they fit in 63 bits (numpy sorts int64 with SIMD,
    its argsort not: 2-2.5x faster on AVX2), else ``np.argsort``. The volume package uses it too
    (:mod:`fracture.volume.vec`)."""
    n = len(key)
    if n == 0:
        return key.astype(np.int64), np.zeros(0, np.int64)
    nb = max(int(n - 1).bit_length(), 1)
    lo, hi = int(key.min()), int(key.max())
    if lo < 0 or hi.bit_length() + nb > 63:
        o = np.argsort(key, kind="stable")
        return np.take(key, o), o
    s = np.sort((key.astype(np.int64) << nb) | np.arange(n))
    return s >> nb, s & ((1 << nb) - 1)


def dedupe_seeds(seeds: np.ndarray, scale: float) -> np.ndarray:
    """Drop seeds closer than ``SEED_MERGE_RELATIVE * scale`` to an earlier one.

    Parameters
    ----------
    seeds : (S, 3) float
    scale : float
        Length scale (bounding-box diagonal).

    Returns
    -------
    (S', 3) float64, first occurrences in input order.
    """
    s = np.asarray(seeds, dtype=np.float64)
    if len(s) < 2:
        return s
    q = np.floor(s / (tol.SEED_MERGE_RELATIVE * scale)).astype(np.int64)
    # rows sorted by (x, y, z) cell, stably: the first of each run of equal cells is its earliest seed
    # (np.unique(axis=0) does the same through a slower structured sort)
    o = np.lexsort((q[:, 2], q[:, 1], q[:, 0]))
    qs = q[o]
    first = np.r_[True, (qs[1:] != qs[:-1]).any(axis=1)]
    if first.all():
        return s.copy()
    return s[np.sort(o[first])]


def _circumcentres(p: np.ndarray, tets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Circumcentres (T, 3) of tetrahedra and a mask of the non-flat ones."""
    a = p[tets[:, 0]]
    u = p[tets[:, 1]] - a
    v = p[tets[:, 2]] - a
    w = p[tets[:, 3]] - a
    vw, wu, uv = cross3(v, w), cross3(w, u), cross3(u, v)
    det = np.einsum("ij,ij->i", u, vw)
    uu, vv, ww = (u * u).sum(1), (v * v).sum(1), (w * w).sum(1)
    scale = np.maximum(np.maximum(uu, vv), ww) ** 1.5 + 1e-300
    ok = np.abs(det) > tol.TET_DEGENERATE_RELATIVE * scale
    with np.errstate(divide="ignore", invalid="ignore"):
        cc = a + (uu[:, None] * vw + vv[:, None] * wu + ww[:, None] * uv) / (2.0 * det[:, None])
    ok &= np.isfinite(cc).all(axis=1)
    return cc, ok


#: far guard directions: the cube's corners, slightly irregular so the guards are never cospherical
_GUARD_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], np.float64) * np.array([1.0, 1.013, 0.987])


def voronoi_cells(
    seeds: np.ndarray, lo: np.ndarray, hi: np.ndarray, extra: np.ndarray | None = None, mirror: bool = True,
    lazy: bool = False,
) -> VoronoiCells:
    """Bounded 3D Voronoi cells of ``seeds``.

    Parameters
    ----------
    seeds : (S, 3) float
        Distinct seed points (see :func:`dedupe_seeds`), S >= 1.
    lo, hi : (3,) float
        Region of interest (the solid's bounding box); seeds may lie outside.
    extra : (G, 3) float, optional
        Further sites that take part in the diagram but whose cells are not
        returned (e.g. the mirror guards of impact-localised fracture). Cells
        of ``seeds`` are bounded by them too.
    mirror : bool
        Bound the cells by the padded box with seed mirror images (smaller
        cells, a larger triangulation); without, cells reach the far guards.
    lazy : bool
        Defer the qhull call until the triangulation is first read (callers
        that may not need it: the convex few-seed path of
        :mod:`fracture.volume.convex_few` works from the seeds alone).

    Returns
    -------
    VoronoiCells
        Cells of the S seeds only; adjacency lists only seed-seed neighbours.

    Raises
    ------
    FractureError
        When qhull cannot triangulate the sites (it should not: the eight
        guard points always span 3D); with ``lazy``, on first read.
    """
    s = np.asarray(seeds, dtype=np.float64)
    cells = VoronoiCells(seeds=s, _pending=(lo, hi, extra, mirror))
    if not lazy:
        cells._triangulate()
    return cells


def _delaunay_sites(s: np.ndarray, lo, hi, extra, mirror: bool) -> np.ndarray:
    """(P, 3) qhull input of :func:`voronoi_cells`: seeds, extra sites, mirrors, guards."""
    n = len(s)
    lo = np.minimum(np.asarray(lo, np.float64), s.min(axis=0))
    hi = np.maximum(np.asarray(hi, np.float64), s.max(axis=0))
    if extra is not None and len(extra):
        lo = np.minimum(lo, np.asarray(extra).min(axis=0))
        hi = np.maximum(hi, np.asarray(extra).max(axis=0))
    centre = 0.5 * (lo + hi)
    ext = hi - lo
    diag = max(float(np.sqrt(ext @ ext)), 1e-12)
    guards = centre + (tol.GUARD_DISTANCE * diag) * _GUARD_CORNERS
    parts = [s] if extra is None or len(extra) == 0 else [s, np.asarray(extra, np.float64)]
    # mirror images of the seeds across the six faces of the (padded) box: every
    # cell is then bounded by the box, so its hull stays small (cheaper booleans);
    # the box faces lie outside the solid and never become fragment faces
    # (a mirror never owns a point inside the box, so any subset is exact; only
    # seeds near a face have cells that reach it)
    if mirror:
        pad = tol.CELL_BOX_PAD * diag
        blo, bhi = lo - pad, hi + pad
        reach = tol.MIRROR_REACH * float(np.prod(np.maximum(bhi - blo, 1e-300)) / max(n, 1)) ** (1.0 / 3.0)
    for ax in range(3 if mirror else 0):
        for plane in (blo[ax], bhi[ax]):
            near = np.abs(s[:, ax] - plane) < reach
            if near.any():
                m = s[near].copy()
                m[:, ax] = 2.0 * plane - m[:, ax]
                parts.append(m)
    return np.vstack(parts + [guards])


# the 12 even permutations (x, y, k, l) of a tetrahedron's corners: for a
# positively oriented tetrahedron det(y - x, k - x, l - x) > 0
_EVEN = np.array([p for p in permutations(range(4))
                  if sum(p[i] > p[j] for i in range(4) for j in range(i + 1, 4)) % 2 == 0], np.int64)


def cell_faces(cells: VoronoiCells):
    """Polygon faces of every seed's Voronoi cell, combinatorially exact.

    The face of cell ``x`` towards site ``y`` is the ring of tetrahedra around
    Delaunay edge ``(x, y)``; its order comes from tetrahedron orientation
    (tetrahedron ``(x, y, k, l)`` with positive orientation is followed by the
    one holding ``(x, y, l, m)``), not from angles, so faces sharing a cell edge
    always list it in opposite directions (a closed, outward-wound polyhedron,
    counter-clockwise seen from outside) even where circumcentres coincide.

    Returns
    -------
    (corner_vertex, face_size, face_cell, face_site) or None
        ``corner_vertex`` (C,) int64 indexes ``cells.centres``; faces are
        contiguous runs of ``face_size`` (F,) corners, sorted by ``face_cell``
        (F,) (the seed); ``face_site`` (F,) is the site across the face. None
        when a tetrahedron at a seed is flat or the rings do not close
        (degenerate input; callers fall back to another method).
    """
    if cells.tets is None:
        return None
    n = len(cells.seeds)
    t = cells.tets
    ns = np.int64(len(cells.sites))
    real = (t < n).any(axis=1)
    if not cells.tet_ok[real].all():
        return None
    tid = np.flatnonzero(real)
    tt = t[tid]
    p = cells.sites
    a = p[tt[:, 0]]
    sign = np.einsum("ij,ij->i", p[tt[:, 1]] - a, cross3(p[tt[:, 2]] - a, p[tt[:, 3]] - a)) > 0
    q = tt[:, _EVEN]                                      # (T, 12, 4)
    neg = ~sign
    q[neg, :, 2], q[neg, :, 3] = q[neg, :, 3], q[neg, :, 2].copy()
    q = q.reshape(-1, 4)
    el_t = np.repeat(tid, 12)
    keep = q[:, 0] < n
    q, el_t = q[keep], el_t[keep]
    face_key = q[:, 0] * ns + q[:, 1]
    k2 = face_key * ns + q[:, 2]
    # (any sort: keys that repeat make the cells degenerate, checked next, so the order is the
    # one permutation that sorts distinct keys; numpy's default sort is 2-3x faster than stable)
    k2s, order = _sort_order(k2)
    if len(k2s) > 1 and (k2s[1:] == k2s[:-1]).any():
        return None
    want = face_key[order] * ns + q[order, 3]
    j = np.searchsorted(k2s, want)
    j = np.minimum(j, len(k2s) - 1)
    if not (k2s[j] == want).all():
        return None
    nxt = j                                               # successor, in sorted positions
    fk = face_key[order]
    start = np.flatnonzero(np.r_[True, fk[1:] != fk[:-1]])
    size = np.diff(np.r_[start, len(fk)])
    out = np.empty(len(fk), np.int64)
    cur = start.copy()
    off = start.copy()
    for step in range(int(size.max())):
        live = size > step
        out[off[live] + step] = cur[live]
        cur[live] = nxt[cur[live]]
    if not (cur == start).all():
        return None
    corner_vertex = el_t[order][out]
    face_cell = fk[start] // ns
    face_site = fk[start] % ns
    return corner_vertex, size, face_cell, face_site


class ParityGrid:
    """Point-in-closed-mesh test by +X ray parity on a binned YZ projection.

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int
        Closed triangle mesh (any orientation; parity ignores winding).
    reuse : bool
        Build the per-triangle table the queries read (each triangle's canonical edges, its
        plane) once, here, for a grid that answers many queries (the cached solid's); without,
        each query computes the rows of the triangles it meets (a one-off grid). Same results.

    Notes
    -----
    Triangles are binned by their YZ bounding box on a ``G x G`` grid
    (``G ~ sqrt(F) / 2``). A query point is inside when the number of
    triangles whose YZ projection contains it, at an X greater than the
    point's, is odd. Edge functions are computed once per undirected edge in
    a canonical direction (sign 0 counts as positive), so a ray passing
    exactly through a shared edge hits exactly one of its two triangles.
    Triangles whose YZ projection is degenerate (zero area) are hit by no
    ray and are not binned.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, reuse: bool = False):
        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces, dtype=np.int64)
        self._v, self._f = v, f
        yz = v[:, 1:3]
        self._lo = yz.min(axis=0)
        span = np.maximum(yz.max(axis=0) - self._lo, 1e-300)
        g = int(np.clip(np.sqrt(len(f)) / 2.0, 1, 256))
        self._g = g
        self._cell = span / g
        # plane x = x0 + a*(y-y0) + b*(z-z0) per triangle, from its YZ projection
        p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        d1, d2 = p1 - p0, p2 - p0
        det = d1[:, 1] * d2[:, 2] - d1[:, 2] * d2[:, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            a = (d1[:, 0] * d2[:, 2] - d2[:, 0] * d1[:, 2]) / det
            b = (d2[:, 0] * d1[:, 1] - d1[:, 0] * d2[:, 1]) / det
        self._det_sign = np.sign(det)
        self._a, self._b = a, b
        t = yz[f]  # (F, 3, 2)
        c0 = np.clip(((t.min(axis=1) - self._lo) / self._cell).astype(np.int64), 0, g - 1)
        c1 = np.clip(((t.max(axis=1) - self._lo) / self._cell).astype(np.int64), 0, g - 1)
        ny = c1[:, 0] - c0[:, 0] + 1
        nz = c1[:, 1] - c0[:, 1] + 1
        cnt = np.where(det != 0, ny * nz, 0)
        tri = np.repeat(np.arange(len(f)), cnt)
        start = np.repeat(np.cumsum(cnt) - cnt, cnt)
        k = np.arange(len(tri)) - start
        by = c0[tri, 0] + k % ny[tri]
        bz = c0[tri, 1] + k // ny[tri]
        key = by * g + bz
        order = np.argsort(key, kind="stable")
        self._tri = tri[order]
        self._ptr = np.searchsorted(key[order], np.arange(g * g + 1))
        self._table = self._rows_of(np.arange(len(f))) if reuse else None

    def _rows_of(self, tri: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """What a query reads of triangles ``tri`` (P,): (17, P) float64 (per edge k: the
        canonical start's y and z, the edge's dy and dz; then the first corner's x y z and the
        plane's a, b) and (3, P) bool (per edge: the edge-function sign, ``>= 0``, of a point the
        triangle's projection covers)."""
        f = self._f[tri]
        v = self._v
        out = np.empty((17, len(tri)))
        want = np.empty((3, len(tri)), bool)
        pos = self._det_sign[tri] > 0
        for k in range(3):
            ia, ib = f[:, k], f[:, (k + 1) % 3]
            flip = ia > ib
            lo_i = np.where(flip, ib, ia)
            hi_i = np.where(flip, ia, ib)
            ya, za = v[lo_i, 1], v[lo_i, 2]
            out[4 * k] = ya
            out[4 * k + 1] = za
            out[4 * k + 2] = v[hi_i, 1] - ya
            out[4 * k + 3] = v[hi_i, 2] - za
            want[k] = flip ^ pos
        out[12:15] = v[f[:, 0]].T
        out[15] = self._a[tri]
        out[16] = self._b[tri]
        return out, want

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Inside test.

        Parameters
        ----------
        points : (Q, 3) float

        Returns
        -------
        (Q,) bool
            True for points strictly inside (points on the surface are
            classified arbitrarily but consistently).
        """
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        q = len(p)
        if q == 0:
            return np.zeros(0, bool)
        g = self._g
        c = np.floor((p[:, 1:3] - self._lo) / self._cell).astype(np.int64)
        valid = ((c >= 0) & (c < g)).all(axis=1)
        key = np.where(valid, c[:, 0] * g + np.clip(c[:, 1], 0, g - 1), 0)
        key = np.clip(key, 0, g * g - 1)
        s, e = self._ptr[key], self._ptr[key + 1]
        cnt = np.where(valid, e - s, 0)
        pid = np.repeat(np.arange(q), cnt)
        if len(pid) == 0:
            return np.zeros(q, bool)
        start = np.repeat(np.cumsum(cnt) - cnt, cnt)
        tri = self._tri[s[pid] + np.arange(len(pid)) - start]
        if self._table is None:
            tab, want = self._rows_of(tri)
        else:
            tab, want = np.take(self._table[0], tri, axis=1), np.take(self._table[1], tri, axis=1)
        py, pz = np.take(p[:, 1], pid), np.take(p[:, 2], pid)
        # (every binned triangle's projection has a nonzero area: det_sign is +-1)
        inside = ((tab[2] * (pz - tab[1]) - tab[3] * (py - tab[0])) >= 0) == want[0]
        for k in (1, 2):
            ya, za, dy, dz = tab[4 * k:4 * k + 4]
            inside &= ((dy * (pz - za) - dz * (py - ya)) >= 0) == want[k]
        with np.errstate(invalid="ignore", over="ignore"):
            xs = tab[12] + tab[15] * (py - tab[13]) + tab[16] * (pz - tab[14])
            hit = inside & (xs > np.take(p[:, 0], pid))
        return (np.bincount(pid[hit], minlength=q) % 2) == 1
