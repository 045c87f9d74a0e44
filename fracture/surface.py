"""The thesis's surface method (sections 3.2, 3.3, 5.1-5.3).

Pipeline
--------
1. **Preparation** (:func:`fracture.prepare.prepare_mesh`): weld, drop
   degenerate triangles, repair / orient. Mesh-only data (the prepared mesh,
   face normals, centroids, which faces see the centre) is cached on the
   trimesh object (its own ``_cache``, cleared by trimesh when the mesh
   changes), so fracturing the same mesh again skips this step.
2. **Seeds** (5.1): ``n`` points uniform over the bounding box projected on
   XZ, drawn from the caller's generator; or explicit points.
3. **Grouping** (5.2): every triangle goes to the seed nearest its centroid in
   XZ (exact; brute force, a uniform grid of candidate seeds per cell, or
   ``scipy.spatial.cKDTree`` for many seeds, see :func:`_group`). Empty groups
   give no fragment.
4. **Patches**: a group whose triangles form several edge-disconnected patches
   (e.g. top-cap and bottom-cap triangles of a cylinder) gives one fragment
   per patch (``scipy.sparse.csgraph.connected_components`` on the face
   adjacency restricted to same-group neighbours).
5. **Closure** (3.3 / 5.3): each patch is closed by fanning each of its
   boundary *edges* to an apex. This is the retopology of the thesis's
   per-triangle pyramids: the union of the pyramids ``{v1, v2, v3, C}`` of a
   patch's triangles is exactly this fan solid; the pyramid side faces on
   edges shared by two triangles of the patch are coincident, opposite and
   internal, so they are dropped, and only the sides on boundary edges remain.
   The original triangles are kept unchanged and one vertex (the apex) is
   added per fragment, so a fragment of k triangles with b boundary edges has
   k + b faces instead of the 4k of separate pyramids, and is one closed
   manifold instead of k solids touching along edges.

When the shared centre is used
------------------------------
The thesis uses one apex, ``C = mean of the mesh vertices`` (after welding),
for every fragment. That is valid only where C sees each triangle of the patch
from the inside, i.e. the tetrahedron ``(C, v1, v2, v3)`` has positive signed
volume (C lies behind the triangle's plane by more than
``APEX_VISIBILITY_RELATIVE * diagonal``). It is used for every patch where it is
valid, which on star-shaped inputs (cube, cylinder, sphere...) is every patch,
and then the fragment volumes sum exactly to the input volume.

Where C does not see a patch (real meshes are rarely star-shaped about their
vertex mean), that patch gets **its own apex**: on the line through the
patch's area-weighted centroid along its mean inward normal, inside the mesh
(found by casting that line against the mesh, vectorised Moller-Trumbore, and
keeping the parts of it inside the solid), at the middle of the interval from
which every triangle of the patch is seen from the inside. A patch that no
such apex serves, or whose boundary passes twice through one vertex (a pinch,
which would make edge ``(v, apex)`` non-manifold), is split in two (at the
median of its triangles along their principal axis of position and normal)
and each edge-connected part is retried (C first, then its own apex),
recursively down to single triangles, whose apex lies just behind the face
centroid (``APEX_DEPTH_FRACTION`` of the way to the opposite wall). Every
fragment is therefore closed, consistently wound, of positive volume and
star-shaped from its apex, on any closed input. For non-star-shaped inputs the
fragments may overlap each other (the volume is not conserved there) -- the
thesis's construction does not partition such solids either.

Known limitation: star-shapedness is checked per triangle (each triangle faces
the apex). A patch that wraps more than once around its apex (a spiral) would
pass that test and overlap itself; grouping by XZ cells makes this practically
impossible, but it is not checked.
"""
from __future__ import annotations

import warnings

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from . import tolerances as tol
from .errors import FractureError, FractureWarning
from .finish import _trusted_fragment, cross3
from .fragment import Fragment
from .prepare import PreparedMesh, prepare_mesh

__all__ = ["fracture_surface", "surface_data", "SurfaceData"]

_CACHE_KEY = "shatter_surface_data"


class SurfaceData:
    """Mesh-only data of the surface method (computed once per mesh).

    Attributes
    ----------
    prep : PreparedMesh
    vertices : (V, 3) float64
    faces : (F, 3) int64
    normals : (F, 3) float64
        Unit face normals (outward).
    areas : (F,) float64
    centroids : (F, 3) float64
    center : (3,) float64
        C, the mean of the (welded) vertices.
    sees_center : (F,) bool
        Triangle seen from the inside by C (positive tetra volume with margin).
    nbf : (3F,) int64
        Face across each half-edge.
    lo, hi : (2,) float64
        XZ bounding box.
    margin : float
        Visibility margin in metres.
    """

    def __init__(self, prep: PreparedMesh):
        self.prep = prep
        v = self.vertices = prep.vertices
        f = self.faces = prep.faces
        t = v[f]
        cr = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        a2 = np.linalg.norm(cr, axis=1)
        self.areas = 0.5 * a2
        self.normals = cr / a2[:, None]
        self.centroids = t.mean(axis=1)
        self.center = v.mean(axis=0)
        self.margin = tol.APEX_VISIBILITY_RELATIVE * prep.diagonal
        self.sees_center = np.einsum("ij,ij->i", self.normals, t[:, 0] - self.center) > self.margin
        self.all_see_center = bool(self.sees_center.all())
        self.nbf = prep.edge_neighbour // 3
        self.F = len(f)
        self.V = len(v)
        xz = v[:, [0, 2]]
        self.lo, self.hi = xz.min(axis=0), xz.max(axis=0)
        self.cxz = np.ascontiguousarray(self.centroids[:, [0, 2]])
        self.cx = np.ascontiguousarray(self.cxz[:, 0])
        self.cz = np.ascontiguousarray(self.cxz[:, 1])
        self.clo, self.chi = self.cxz.min(axis=0), self.cxz.max(axis=0)
        self.indptr = np.arange(0, 3 * self.F + 1, 3, dtype=np.int32)
        self.self3 = np.repeat(np.arange(self.F, dtype=np.int32), 3)
        self.nbf32 = self.nbf.astype(np.int32)
        self.start_vertex = f.reshape(-1)
        self.end_vertex = f[:, [1, 2, 0]].reshape(-1)
        self.corners_by_vertex = np.argsort(self.start_vertex, kind="stable")
        # first corner of every vertex (None if some vertex is unused) and 0..V-1, for _assemble
        counts = np.bincount(self.start_vertex, minlength=self.V)
        self.vfirst = self.corners_by_vertex[np.cumsum(counts) - counts] if (counts > 0).all() else None
        self.vrange = np.arange(self.V, dtype=np.int64)
        self.face_index = prep.face_index
        self.added = prep.face_index < 0
        self.any_added = bool(self.added.any())
        self.next_he = (3 * (np.arange(3 * self.F) // 3) + (np.arange(3 * self.F) + 1) % 3).astype(np.int64)
        # per-face data relative to C for fragment mass properties
        r = t - self.center
        self.cross = np.cross(r[:, 1] - r[:, 0], r[:, 2] - r[:, 0])  # (F, 3) = 2 * area * normal
        self.det0 = np.einsum("ij,ij->i", r[:, 0], np.cross(r[:, 1], r[:, 2]))  # (F,) 6 * tetra(C, tri)
        self.csum = r.sum(axis=1)  # (F, 3) a + b + c - 3C
        # (F, 7) per-face sums of a patch fanned to C: 6 * volume, its first moments, 2 * area * normal
        self.mass_c = np.ascontiguousarray(np.c_[self.det0, self.det0[:, None] * self.csum, self.cross])
        # convex edges: across half-edge 3f + k the neighbour's far vertex is on or behind f's plane
        partner = prep.edge_neighbour
        opp = f.reshape(-1)[3 * (partner // 3) + (partner % 3 + 2) % 3]
        rel = v[opp] - np.repeat(t[:, 0], 3, axis=0)
        self.edge_convex = np.einsum("ij,ij->i", np.repeat(self.normals, 3, axis=0), rel) <= self.margin
        # fan-edge convexity about C (see _assemble): per half-edge a -> b, ab = a - b, the normal
        # (ab x (C - b)) of its fan face and |ab| * |C - b|
        b = v[self.end_vertex]
        self.he_ab = v[self.start_vertex] - b
        xb = self.center - b
        self.he_fan_normal = cross3(self.he_ab, xb)
        self.he_ab_len = _norm(self.he_ab)
        self.he_scale = self.he_ab_len * _norm(xb)


def surface_data(mesh) -> SurfaceData:
    """Prepared mesh plus per-face data for the surface method, cached on ``mesh``.

    Repairs are warned about (FractureWarning) on every call, cached or not.
    """
    cache = getattr(mesh, "_cache", None)
    sd = None
    if cache is not None:
        try:
            cache.verify()
            sd = cache.cache.get(_CACHE_KEY)
        except Exception:  # pragma: no cover - trimesh internals changed
            cache = None
    if sd is None:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            prep = prepare_mesh(mesh)
        sd = SurfaceData(prep)
        other = [w for w in caught if not issubclass(w.category, FractureWarning)]
        for w in other:  # pragma: no cover
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        if cache is not None:
            try:
                cache.cache[_CACHE_KEY] = sd
            except Exception:  # pragma: no cover
                pass
    for msg in sd.prep.repairs:
        warnings.warn(msg, FractureWarning, stacklevel=3)
    return sd


def _seeds_xz(sd: SurfaceData, n: int, rng: np.random.Generator, points) -> np.ndarray:
    if points is not None:
        p = np.asarray(points, dtype=np.float64)
        return np.ascontiguousarray(p[:, [0, 2]] if p.shape[1] == 3 else p[:, :2])
    return rng.uniform(sd.lo, sd.hi, size=(n, 2))


def _group(sd: SurfaceData, seeds: np.ndarray) -> np.ndarray:
    """(F,) index of the seed nearest each triangle centroid in XZ (exact; ties to the lowest seed index).

    Few (faces x seeds): all squared distances at once. Otherwise a uniform grid of about
    ``_GRID_CELLS_PER_SEED`` cells per seed over the centroids' XZ box: a cell's candidates are the
    seeds whose distance to the cell box is at most the smallest farthest-distance of any seed to the
    box (every point of the cell has its nearest seed among them; the boxes are widened by a guard
    against rounding) and that beat that seed somewhere in the box (the box meets their bisector
    half-plane, with a slack above rounding); each centroid takes the nearest of its cell's
    candidates (a cell with one candidate decides its centroids without distances). Distances are
    ``dx**2 + dz**2`` in float64 everywhere. Many seeds use ``scipy.spatial.cKDTree``.
    """
    n = len(seeds)
    if n == 1:
        return np.zeros(sd.F, dtype=np.int64)
    seeds = np.ascontiguousarray(seeds, dtype=np.float64)
    s0, s1 = seeds[:, 0], seeds[:, 1]
    cx, cz = sd.cx, sd.cz
    if sd.F * n <= _BRUTE_PAIRS:
        d = (cx[:, None] - s0) ** 2
        d += (cz[:, None] - s1) ** 2
        return d.argmin(axis=1)
    if n > _GRID_MAX_SEEDS:
        return cKDTree(seeds).query(sd.cxz, k=1)[1]
    lo = sd.clo
    ext = np.maximum(sd.chi - lo, 1e-12 * (1.0 + np.abs(lo).max()))
    h = np.sqrt(ext[0] * ext[1] / (_GRID_CELLS_PER_SEED * n))
    g = np.clip(np.ceil(ext / h), 1, 256).astype(np.int64)
    i0 = ((cx - lo[0]) * (g[0] / ext[0])).astype(np.int32)
    i1 = ((cz - lo[1]) * (g[1] / ext[1])).astype(np.int32)
    np.clip(i0, 0, g[0] - 1, out=i0)
    np.clip(i1, 0, g[1] - 1, out=i1)
    cell = i0 * np.int32(g[1]) + i1
    guard = 1e-9 * ext + 1e-12
    e0 = lo[0] + np.arange(g[0] + 1) * (ext[0] / g[0])
    e1 = lo[1] + np.arange(g[1] + 1) * (ext[1] / g[1])
    # per axis squared distances of every seed to every cell interval: (g, n)
    a0, b0 = (e0[:-1] - guard[0])[:, None], (e0[1:] + guard[0])[:, None]
    a1, b1 = (e1[:-1] - guard[1])[:, None], (e1[1:] + guard[1])[:, None]
    mn0 = np.maximum(np.maximum(a0 - s0, s0 - b0), 0.0) ** 2
    mx0 = np.maximum(s0 - a0, b0 - s0) ** 2
    mn1 = np.maximum(np.maximum(a1 - s1, s1 - b1), 0.0) ** 2
    mx1 = np.maximum(s1 - a1, b1 - s1) ** 2
    mind = (mn0[:, None, :] + mn1[None, :, :]).reshape(-1, n)  # (cells, n)
    maxd = (mx0[:, None, :] + mx1[None, :, :]).reshape(-1, n)
    top = maxd.argmin(axis=1)  # per cell, the seed with the smallest farthest distance
    thr = maxd[np.arange(len(top)), top] * (1.0 + 1e-9)
    flat = np.flatnonzero(mind <= thr[:, None])
    rc = flat // n
    sc = flat - rc * n
    # tighter: a candidate must beat that seed somewhere in the (guarded) cell box, i.e. the box
    # meets the half-plane |x - s|^2 <= |x - t|^2, x . (t - s) <= (|t|^2 - |s|^2) / 2 (the box's
    # minimum of the linear form is at the corner picked by the signs of t - s)
    t = top[rc]
    d0, d1 = s0[t] - s0[sc], s1[t] - s1[sc]
    r0, r1 = rc // g[1], rc % g[1]
    lin = np.minimum(a0[r0, 0] * d0, b0[r0, 0] * d0) + np.minimum(a1[r1, 0] * d1, b1[r1, 0] * d1)
    rhs = 0.5 * ((s0[t] * s0[t] + s1[t] * s1[t]) - (s0[sc] * s0[sc] + s1[sc] * s1[sc]))
    # slack far above the rounding of both sides (a looser test only adds candidates)
    R = np.abs(np.concatenate([e0, e1])).max() + np.abs(seeds).max()
    keep = lin <= rhs + 1e-9 * (np.abs(rhs) + R * (np.abs(d0) + np.abs(d1))) + 1e-15 * R * R
    rc, sc = rc[keep], sc[keep]                                # row-major: by cell, then seed index
    ncell = len(mind)
    k = np.bincount(rc, minlength=ncell)
    kmax = int(k.max())
    table = np.zeros((ncell, kmax), dtype=np.int64)            # candidates first, ascending seed index
    table[rc, np.arange(len(rc)) - (np.cumsum(k) - k)[rc]] = sc
    best = table[cell, 0]
    kc = k[cell]
    if kmax == 1:
        return best
    # slot by slot, only for centroids whose cell has several candidates: slot j for those with
    # more than j; a strictly smaller distance replaces the best so far (ties keep the lower index)
    multi = np.flatnonzero(kc > 1)
    cm, xm, zm = cell[multi], cx[multi], cz[multi]
    bm = best[multi]
    bd = (xm - s0[bm]) ** 2
    bd += (zm - s1[bm]) ** 2
    kcm = kc[multi]
    for j in range(1, kmax):
        idx = np.flatnonzero(kcm > j) if j > 1 else np.arange(len(multi))
        sj = table[cm[idx], j]
        d = (xm[idx] - s0[sj]) ** 2
        d += (zm[idx] - s1[sj]) ** 2
        better = d < bd[idx]
        upd = idx[better]
        bm[upd] = sj[better]
        bd[upd] = d[better]
    best[multi] = bm
    return best


#: :func:`_patch_labels`: label propagation rounds before falling back to scipy
_PROPAGATION_ROUNDS = 48
_PROPAGATION_MAX_FACES = 1024

#: :func:`_assemble` / :func:`_pinched`: meshes from this many faces number corners by primary
#: patch and gather boundary half-edges by index (below, fewer numpy calls win)
_PRIMARY_MIN_FACES = 1024

#: :func:`_group`: brute force up to this many (face, seed) pairs; grid cells per seed; KD-tree above
_BRUTE_PAIRS = 250_000
_GRID_CELLS_PER_SEED = 6
_GRID_MAX_SEEDS = 512


def _patch_labels(sd: SurfaceData, group: np.ndarray) -> tuple[int, np.ndarray]:
    """Edge-connected components of same-group faces: (n_patches, (F,) labels)."""
    same = np.repeat(group, 3) == np.take(group, sd.nbf)  # group[self3] == group[nbf]
    indices = np.where(same, sd.nbf32, sd.self3)
    # small meshes (where scipy's set-up dominates): min-label propagation with pointer jumping;
    # every face ends with the lowest face index of its component (the adjacency is symmetric),
    # components are numbered in the order of that index, as scipy numbers them
    lab = np.arange(sd.F, dtype=np.int32)
    nb = indices.reshape(-1, 3)
    for _ in range(_PROPAGATION_ROUNDS if sd.F <= _PROPAGATION_MAX_FACES else 0):
        new = np.minimum(np.minimum(lab[nb[:, 0]], lab[nb[:, 1]]), np.minimum(lab[nb[:, 2]], lab))
        new = new[new]
        if np.array_equal(new, lab):
            roots = lab == np.arange(sd.F, dtype=np.int32)
            rank = np.cumsum(roots, dtype=np.int32) - 1
            return int(rank[-1]) + 1, rank[lab]
        lab = new
    # rows sorted (min, middle, max of the three) so that scipy skips sorting the indices
    a, b, c = nb[:, 0], nb[:, 1], nb[:, 2]
    srt = np.empty((sd.F, 3), dtype=np.int32)
    np.minimum(np.minimum(a, b), c, out=srt[:, 0])
    np.maximum(np.maximum(a, b), c, out=srt[:, 2])
    np.subtract(a + b + c - srt[:, 0], srt[:, 2], out=srt[:, 1])
    g = csr_matrix((np.ones(3 * sd.F, dtype=np.int8), srt.reshape(-1), sd.indptr), shape=(sd.F, sd.F))
    return connected_components(g, directed=True, connection="weak")


def _boundary(sd: SurfaceData, label: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(3F,) patch of every half-edge (``label[sd.self3]``) and (3F,) bool: its partner is in another patch."""
    lf = np.repeat(label, 3)
    return lf, lf != np.take(label, sd.nbf)


def _pinched(sd: SurfaceData, label: np.ndarray, n_lab: int, lf=None, bnd=None) -> np.ndarray:
    """(n_lab,) bool: the patch boundary passes through some vertex more than once.

    ``lf``, ``bnd``: :func:`_boundary` of ``label`` when the caller has it.
    """
    if lf is None:
        lf, bnd = _boundary(sd, label)
    if sd.F >= _PRIMARY_MIN_FACES:
        bi = np.flatnonzero(bnd)  # index gathers: cheaper than two boolean-mask gathers over 3F
        kdt = np.int32 if n_lab * sd.V < 2**31 - 1 else np.int64  # smaller keys sort faster
        key = np.take(lf, bi).astype(kdt) * kdt(sd.V) + np.take(sd.start_vertex, bi).astype(kdt)
    else:  # small meshes: fewer calls
        key = lf[bnd].astype(np.int64) * sd.V + sd.start_vertex[bnd]
    if len(key) < 2:
        return np.zeros(n_lab, dtype=bool)
    key.sort()
    dup = key[1:] == key[:-1]
    out = np.zeros(n_lab, dtype=bool)
    out[(key[1:][dup] // sd.V)] = True
    return out


# ----------------------------------------------------------------- ray casting


def _ray_data(sd: SurfaceData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(first corner, edge 1, edge 2) of every face, (F, 3) each: built at the first ray cast of a mesh
    (only meshes that are not star-shaped about C cast rays) and kept on ``sd``."""
    got = getattr(sd, "_ray", None)
    if got is None:
        t = sd.vertices[sd.faces]
        got = sd._ray = (np.ascontiguousarray(t[:, 0]), t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    return got


def _line_hits(sd: SurfaceData, origin: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Sorted parameters t of every crossing of the line ``origin + t * direction`` with the mesh."""
    t0, e1, e2 = _ray_data(sd)
    p = np.cross(direction, e2)
    det = np.einsum("ij,ij->i", e1, p)
    ok = np.abs(det) > 1e-300
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = origin - t0
    u = np.einsum("ij,ij->i", s, p) * inv
    q = np.cross(s, e1)
    w = (q @ direction) * inv
    tt = np.einsum("ij,ij->i", e2, q) * inv
    hit = ok & (u >= 0) & (w >= 0) & (u + w <= 1)
    return np.sort(tt[hit])


def _inside_intervals(hits: np.ndarray) -> list[tuple[float, float]]:
    """Intervals of the line inside the closed mesh (between crossings, odd count beyond)."""
    out = []
    n = len(hits)
    for k in range(n - 1):
        if (n - 1 - k) % 2 == 1:  # crossings beyond a point in (hits[k], hits[k+1])
            out.append((float(hits[k]), float(hits[k + 1])))
    return out


def _own_apex(sd: SurfaceData, S: np.ndarray):
    """An apex inside the mesh that sees every triangle of S from the inside, or None."""
    n = sd.normals[S]
    a = sd.areas[S]
    N = -(a[:, None] * n).sum(axis=0)
    ln = np.linalg.norm(N)
    if not ln > 1e-6 * a.sum():
        return None
    d = N / ln
    c = (a[:, None] * sd.centroids[S]).sum(axis=0) / a.sum()
    p0 = sd.vertices[sd.faces[S, 0]]
    at = np.einsum("ij,ij->i", n, c - p0)
    bt = n @ d
    m = sd.margin
    lo, hi = -np.inf, np.inf
    neg, pos, zer = bt < 0, bt > 0, bt == 0
    if zer.any() and not (at[zer] < -m).all():
        return None
    if neg.any():
        lo = float(((at[neg] + m) / -bt[neg]).max())
    if pos.any():
        hi = float(((-m - at[pos]) / bt[pos]).min())
    if not lo < hi:
        return None
    for t0, t1 in _inside_intervals(_line_hits(sd, c, d)):
        L, U = max(lo, t0), min(hi, t1)
        if U > L:
            # keep clear of the walls: stay within the middle part of the inside interval
            s = L + tol.APEX_DEPTH_FRACTION * (U - L)
            return c + s * d
    return None


def _single_apex(sd: SurfaceData, f: int) -> np.ndarray:
    """Apex just behind triangle f's centroid, inside the mesh."""
    c = sd.centroids[f]
    d = -sd.normals[f]
    hits = _line_hits(sd, c, d)
    ahead = hits[hits > sd.margin]
    depth = float(ahead[0]) if len(ahead) else 1e-3 * sd.prep.diagonal
    return c + d * (tol.APEX_DEPTH_FRACTION * depth)


def _split(sd: SurfaceData, S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two halves of S at the median along the principal axis of (position, normal)."""
    c = sd.centroids[S]
    c = c - c.mean(axis=0)
    ext = np.abs(c).max()
    feat = np.hstack([c / ext if ext > 0 else c, sd.normals[S]])
    feat = feat - feat.mean(axis=0)
    try:
        _, _, vt = np.linalg.svd(feat, full_matrices=False)
        proj = feat @ vt[0]
    except np.linalg.LinAlgError:  # pragma: no cover
        proj = np.arange(len(S), dtype=np.float64)
    order = np.argsort(proj, kind="stable")
    k = len(S) // 2
    return np.sort(S[order[:k]]), np.sort(S[order[k:]])


#: :func:`_subset_components`: label propagation rounds before falling back to scipy
_SUBSET_ROUNDS = 64


def _subset_components(sd: SurfaceData, S: np.ndarray, owner: np.ndarray, tag: int) -> list[np.ndarray]:
    """The edge-connected parts of the faces S (sorted arrays, ordered by their lowest position in S).

    Min-label propagation with pointer jumping (the within-S adjacency is symmetric): every face
    ends with the lowest local index of its part, and parts are numbered in the order of that
    index, as ``scipy.sparse.csgraph.connected_components`` numbers them (its per-call set-up,
    ~0.7 ms, was half of the surface method's time on the 16k-triangle scanned bunny, where the
    patches without the shared centre are split and resolved about a thousand times). Parts
    that do not settle within ``_SUBSET_ROUNDS`` rounds go to scipy.
    """
    owner[S] = tag
    n = len(S)
    if n == 1:
        return [S]
    nb = sd.nbf.reshape(-1, 3)[S]
    local = np.full(sd.F, -1, dtype=np.int64)
    local[S] = np.arange(n)
    ln = local[nb]                                     # (n, 3) local neighbour, -1 outside S
    inside = ln >= 0
    self_ = np.arange(n)
    ln = np.where(inside, ln, self_[:, None])
    lab = self_
    for _ in range(_SUBSET_ROUNDS):
        new = np.minimum(np.minimum(lab[ln[:, 0]], lab[ln[:, 1]]), np.minimum(lab[ln[:, 2]], lab))
        new = new[new]
        if np.array_equal(new, lab):
            roots = lab == self_
            k = int(roots.sum())
            lab = (np.cumsum(roots) - 1)[lab]
            break
        lab = new
    else:
        rows = np.repeat(self_, 3)[inside.reshape(-1)]
        cols = ln[inside]
        g = csr_matrix((np.ones(len(rows), np.int8), (rows, cols)), shape=(n, n))
        k, lab = connected_components(g, directed=False)
    if k == 1:
        return [S]
    order = np.argsort(lab, kind="stable")
    cuts = np.cumsum(np.bincount(lab, minlength=k))[:-1]
    return [np.sort(x) for x in np.split(S[order], cuts)]


def _subset_pinched(sd: SurfaceData, S: np.ndarray, owner: np.ndarray, tag: int) -> bool:
    owner[S] = tag
    he = (3 * S[:, None] + np.arange(3)).reshape(-1)
    bnd = owner[sd.nbf[he]] != tag
    starts = sd.start_vertex[he[bnd]]
    return len(np.unique(starts)) != len(starts)


def _resolve(sd: SurfaceData, S: np.ndarray, owner: np.ndarray, counter: list) -> list[tuple[np.ndarray, np.ndarray]]:
    """Cover the faces S by star-shaped, pinch-free patches with apexes."""
    out = []
    stack = [S]
    while stack:
        S = stack.pop()
        counter[0] += 1
        comps = _subset_components(sd, S, owner, counter[0])
        if len(comps) > 1:
            stack.extend(comps)
            continue
        if len(S) == 1:
            # The shared centre keeps star-shaped inputs exactly tiled; only a
            # triangle that C sees from the wrong side needs an apex of its own.
            f = int(S[0])
            out.append((S, sd.center if sd.sees_center[f] else _single_apex(sd, f)))
            continue
        if not _subset_pinched(sd, S, owner, counter[0]):
            if sd.sees_center[S].all():
                out.append((S, sd.center))
                continue
            apex = _own_apex(sd, S)
            if apex is not None:
                out.append((S, apex))
                continue
        a, b = _split(sd, S)
        stack.append(b)
        stack.append(a)
    return out


# -------------------------------------------------------------------- assembly


def _rows(a: np.ndarray) -> np.ndarray:
    """(N,) void view of a C-contiguous (N, 3) array: row scatters through it move 24-byte items,
    about twice as fast as numpy's row-wise fancy assignment (gathers use ``np.take(axis=0)``)."""
    return a.view(np.dtype((np.void, a.dtype.itemsize * a.shape[1]))).reshape(-1)


def _norm(a: np.ndarray) -> np.ndarray:
    """Row norms of an (N, 3) array, summed in ``np.linalg.norm(a, axis=1)``'s order."""
    s = a[:, 0] * a[:, 0]
    s += a[:, 1] * a[:, 1]
    s += a[:, 2] * a[:, 2]
    return np.sqrt(s)


def _assemble(sd: SurfaceData, label: np.ndarray, apex: np.ndarray, lf=None, bmask=None) -> list[Fragment]:
    """Build one fragment per patch label: original faces + fan of boundary edges to its apex.

    Parameters
    ----------
    label : (F,) int64
        Patch of every prepared face, 0 .. P-1, every value used.
    apex : (P, 3) float64
    lf, bmask : (3F,) int64, (3F,) bool, optional
        :func:`_boundary` of ``label``, when the caller has it.
    """
    P = len(apex)
    V, F = sd.V, sd.F
    small = P < 32767
    lab_k = label.astype(np.int16) if small else label  # int16: numpy's stable sort is a radix sort
    order = np.argsort(lab_k, kind="stable")
    lab_s = label[order]
    fcount = np.bincount(label, minlength=P)
    fstart = np.concatenate([[0], np.cumsum(fcount)])

    # boundary half-edges, grouped by patch
    if lf is None:
        lf, bmask = _boundary(sd, label)
    bnd = np.flatnonzero(bmask)
    blab = lf[bnd]
    border = np.argsort(blab.astype(np.int16) if small else blab, kind="stable")
    bnd = bnd[border]
    blab = blab[border]
    bcount = np.bincount(blab, minlength=P)
    bstart = np.concatenate([[0], np.cumsum(bcount)])

    # local vertex numbering per patch: unique (patch, vertex) keys, grouped by patch
    if small and sd.vfirst is not None and F >= _PRIMARY_MIN_FACES:
        # most corners of a vertex lie in one patch: the patch of the vertex's first corner gives
        # every vertex one key (V of them, no sort); the few corners in another patch (along patch
        # boundaries) add their sorted, deduplicated keys; all keys are then grouped by patch with
        # a stable int16 radix sort of the ~V keys instead of a sort of all 3F corners
        prim = np.take(lf, sd.vfirst)                                # (V,) primary patch per vertex
        sec = np.flatnonzero(lf != np.take(prim, sd.start_vertex))  # corners off their primary patch
        skey = (lf[sec] * V + sd.start_vertex[sec]).astype(np.int32 if P * V < 2**31 - 1 else np.int64)
        so = np.argsort(skey)
        ss = skey[so]
        sfirst = np.empty(len(ss), dtype=bool)
        sfirst[:1] = True
        np.not_equal(ss[1:], ss[:-1], out=sfirst[1:])
        skey_u = ss[sfirst].astype(np.int64)
        srank = np.empty(len(ss), dtype=np.int64)
        srank[so] = np.cumsum(sfirst) - 1                            # unique secondary key of each
        klab = np.concatenate([prim, skey_u // V])                   # (U,) patch of every key
        kvert = np.concatenate([sd.vrange, skey_u % V])
        korder = np.argsort(klab.astype(np.int16), kind="stable")
        U = len(klab)
        pos = np.empty(U, dtype=np.int64)
        pos[korder] = np.arange(U)
        uid = np.take(pos, sd.start_vertex)                           # primary corners: key = vertex
        uid[sec] = pos[V + srank]
        ulab = klab[korder].astype(np.int64)
        uvert = kvert[korder]
    else:
        kdt = np.int32 if P * V < 2**31 - 1 else np.int64
        ckey = (lf.astype(kdt) * kdt(V)) + sd.start_vertex.astype(kdt)  # (3F,) corner keys, original order
        if small:
            # corners sorted by vertex at load, then stably by patch (int16 radix sort): sorted by key
            cv = sd.corners_by_vertex
            corder = cv[np.argsort(lf[cv].astype(np.int16), kind="stable")]
        else:
            corder = np.argsort(ckey)
        sk = ckey[corder]
        first = np.empty(len(sk), dtype=bool)
        first[0] = True
        np.not_equal(sk[1:], sk[:-1], out=first[1:])
        ukey = sk[first]
        uid = np.empty(len(sk), dtype=np.int64)
        uid[corder] = np.cumsum(first) - 1  # unique index of every corner
        U = len(ukey)
        ulab = (ukey // V).astype(np.int64)
        uvert = ukey - ulab * V
    ustart = np.searchsorted(ulab, np.arange(P + 1))  # first unique index of each patch
    nloc = np.diff(ustart)  # vertices per patch without apex
    corner_local = uid - ustart[lf]  # (3F,)
    # global layout: patch p's vertices at [ustart[p] + p, ustart[p+1] + p), apex right after
    VV = np.empty((U + P, 3))
    upos = np.arange(U) + ulab
    _rows(VV)[upos] = _rows(np.take(sd.vertices, uvert, axis=0))
    apex_pos = ustart[1:] + np.arange(P)
    VV[apex_pos] = apex
    vstart = ustart[:-1] + np.arange(P)

    # faces: patch p occupies [fstart[p] + bstart[p], fstart[p+1] + bstart[p+1])
    nb = len(bnd)
    FF = np.empty((F + nb, 3), dtype=np.int64)
    interior = np.zeros(F + nb, dtype=bool)
    dest_o = np.empty(F, dtype=np.int64)
    dest_o[order] = np.arange(F) + bstart[lab_s]
    _rows(FF)[dest_o] = _rows(corner_local.reshape(-1, 3))
    if sd.any_added:
        interior[dest_o] = sd.added
    # fan face (b, a, apex) for boundary half-edge a -> b
    dest_b = np.arange(nb) + fstart[blab + 1]
    FF[dest_b, 0] = corner_local[sd.next_he[bnd]]
    FF[dest_b, 1] = corner_local[bnd]
    FF[dest_b, 2] = nloc[blab]
    interior[dest_b] = True
    fo = fstart + bstart  # face offset of each patch (P+1,)

    # mass properties about each apex (fan faces contribute zero); per-face data is relative to C
    A = apex - sd.center
    if not A.any():
        # every apex the shared centre (star-shaped input): the per-face sums are about it already,
        # one segmented sum over the faces in patch order (every patch has faces)
        sums = np.add.reduceat(np.take(sd.mass_c, order, axis=0), fstart[:-1], axis=0)
        vol6, mom, nsum = sums[:, 0], sums[:, 1:4], sums[:, 4:7]
    else:
        det = sd.det0 - np.einsum("ij,ij->i", sd.cross, A[label])
        vol6 = np.bincount(label, weights=det, minlength=P)
        mom = np.stack([np.bincount(label, weights=det * sd.csum[:, k], minlength=P) for k in range(3)], axis=1)
        nsum = np.stack([np.bincount(label, weights=sd.cross[:, k], minlength=P) for k in range(3)], axis=1)
    com = apex + (mom - 3.0 * A * vol6[:, None]) / (4.0 * vol6[:, None])
    vol = vol6 / 6.0

    # UVs: input UVs at original vertices, planar (dominant axis of the patch normal) elsewhere
    pa = _PLANAR_AXES[np.argmax(np.abs(nsum), axis=1)]  # (P, 2) coordinates kept
    vlab = np.repeat(np.arange(P), nloc + 1)
    UV = VV.reshape(-1)[(3 * np.arange(len(VV)))[:, None] + pa[vlab]]  # take_along_axis(VV, pa[vlab], 1)
    if sd.prep.uv is not None:
        UV[upos] = sd.prep.uv[uvert]

    # convexity (a closed surface whose every edge is convex bounds a convex solid): original edges
    # inside a patch are convex where the input is (precomputed); edges between a kept triangle and
    # its fan face always are (the apex sees the triangle from the inside); the fan edge (b, apex)
    # between the fan faces of consecutive boundary edges a -> b -> c is convex iff c is on or behind
    # the plane of (b, a, apex).
    reflex = np.bincount(lf[~bmask & ~sd.edge_convex], minlength=P) > 0
    if nb:
        pos_of = np.full(U, -1, dtype=np.int64)
        pos_of[uid[bnd]] = np.arange(nb)
        succ = pos_of[uid[sd.next_he[bnd]]]
        bs = bnd[succ]  # successor b -> c: c - b = -(its a - b)
        if not A.any():  # fan normals about C precomputed per half-edge (same arithmetic)
            det = -np.einsum("ij,ij->i", np.take(sd.he_fan_normal, bnd, axis=0), np.take(sd.he_ab, bs, axis=0))
            scale = sd.he_scale[bnd] * sd.he_ab_len[bs]
        else:
            a = sd.vertices[sd.start_vertex[bnd]]
            b = sd.vertices[sd.end_vertex[bnd]]
            c = sd.vertices[sd.end_vertex[bs]]
            X = apex[blab]
            ab, xb, cb = a - b, X - b, c - b
            det = np.einsum("ij,ij->i", cross3(ab, xb), cb)
            scale = _norm(ab) * _norm(xb) * _norm(cb)
        bad = (succ < 0) | (det > tol.APEX_VISIBILITY_RELATIVE * scale)
        reflex |= np.bincount(blab[bad], minlength=P) > 0

    # Edge convexity alone misses a patch that winds around a vertex (all edges convex, the solid
    # not): the candidates are confirmed by "every vertex on or behind every face plane" (one pass
    # over (vertex, face) pairs). That costs V * F per fragment, so fragments above
    # _CONVEX_CHECK_PAIRS pairs are reported non-convex (conservative: a compound collider).
    cand = np.flatnonzero(~reflex)
    if len(cand):
        vcount = (nloc + (bcount > 0))[cand]
        fcount_p = (fo[1:] - fo[:-1])[cand]
        pairs = vcount * fcount_p
        big = pairs > _CONVEX_CHECK_PAIRS
        reflex[cand[big]] = True
        cand, vcount, pairs, fcount_p = cand[~big], vcount[~big], pairs[~big], fcount_p[~big]
    if len(cand):
        # plane of every face of the candidates once, then every (vertex, face) pair of each
        fsum = int(fcount_p.sum())
        fcs = np.cumsum(fcount_p) - fcount_p
        face_owner = np.repeat(np.arange(len(cand)), fcount_p)
        fsel = fo[cand][face_owner] + (np.arange(fsum) - fcs[face_owner])
        tri = np.take(VV, np.take(FF, fsel, axis=0) + vstart[cand][face_owner][:, None], axis=0)
        p0 = tri[:, 0]
        nrm = cross3(tri[:, 1] - p0, tri[:, 2] - p0)
        lim = tol.APEX_VISIBILITY_RELATIVE * sd.prep.diagonal * _norm(nrm)
        tot = int(pairs.sum())
        pair_owner = np.repeat(np.arange(len(cand)), pairs)
        within = np.arange(tot) - np.repeat(np.cumsum(pairs) - pairs, pairs)
        vc = vcount[pair_owner]
        pf = fcs[pair_owner] + within // vc
        vi = vstart[cand][pair_owner] + within % vc
        dist = np.einsum("ij,ij->i", np.take(nrm, pf, axis=0), np.take(VV, vi, axis=0) - np.take(p0, pf, axis=0))
        reflex[cand[np.unique(pair_owner[dist > lim[pf]])]] = True

    # collider points: a fragment with at most MAX_HULL_VERTICES vertices is its own point set (its
    # hull is the fragment's hull, exactly; no qhull); larger ones get support points on first access.
    small_frag = (apex_pos + (bcount > 0) - vstart) <= tol.MAX_HULL_VERTICES

    src = sd.face_index[order]
    # plain Python values for the per-fragment loop (numpy scalar indexing is slow there)
    vs_l = vstart.tolist()
    ve_l = (apex_pos + (bcount > 0)).tolist()  # no boundary: whole body, no apex vertex
    fo_l = fo.tolist()
    fst_l = fstart.tolist()
    vol_l = vol.tolist()
    small_l = small_frag.tolist()
    convex_l = (~reflex).tolist()
    apex = np.ascontiguousarray(apex, dtype=np.float64)
    frags = []
    for p in range(P):
        vs, ve = vs_l[p], ve_l[p]
        fs, fe = fo_l[p], fo_l[p + 1]
        sf = src[fst_l[p] : fst_l[p + 1]]
        if sd.any_added:
            sf = sf[sf >= 0]
        v = VV[vs:ve]
        frags.append(
            _trusted_fragment(
                v, FF[fs:fe], interior[fs:fe], UV[vs:ve], apex[p], sf, vol_l[p], com[p],
                v if small_l[p] else None, convex_l[p],
            )
        )
    return frags


#: Largest (vertices x faces) of a fragment whose convexity is confirmed exactly (see _assemble).
_CONVEX_CHECK_PAIRS = 2048

#: planar UV projection per dominant normal axis: x -> (z, y), y -> (x, z), z -> (x, y)
_PLANAR_AXES = np.array([[2, 1], [0, 2], [0, 1]])


def fracture_surface(mesh, n: int, rng: np.random.Generator, points=None) -> list[Fragment]:
    """Fracture ``mesh`` with the thesis's surface method.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Closed solid (repaired with a FractureWarning if open / inverted).
    n : int
        Number of seeds (ignored when ``points`` is given).
    rng : numpy.random.Generator or None
        Source of the seed positions (unused, may be None, when ``points`` are given).
    points : (S, 2) or (S, 3) float, optional
        Explicit seeds; (S, 2) are (x, z), (S, 3) points are projected on XZ.

    Returns
    -------
    list of Fragment
        One per non-empty edge-connected patch of each seed's group (more
        where a patch had to be split, see the module docstring). Every input
        triangle is in exactly one fragment (``source_faces``); ``mesh`` of
        each fragment is closed, consistently wound, outward, positive volume,
        star-shaped from ``apex``; ``interior`` marks the fan faces.

    Raises
    ------
    FractureError
        Input that cannot be prepared (see :func:`fracture.prepare.prepare_mesh`).
    """
    sd = surface_data(mesh)
    seeds = _seeds_xz(sd, n, rng, points)
    return fracture_groups(sd, _group(sd, seeds))


def fracture_groups(sd: SurfaceData, group: np.ndarray) -> list[Fragment]:
    """Fragments from an explicit grouping (steps 4-5 of the module docstring).

    Parameters
    ----------
    sd : SurfaceData
        From :func:`surface_data`.
    group : (F,) int
        Group of every prepared face (``sd.faces``), any non-negative ints.
    """
    group = np.asarray(group)
    n_lab, label = _patch_labels(sd, group)
    label = label.astype(np.int64)
    lf, bmask = _boundary(sd, label)
    bad = _pinched(sd, label, n_lab, lf, bmask)
    if not sd.all_see_center:
        # a patch without boundary is a whole closed body of the input: kept as is
        has_boundary = np.bincount(lf, weights=bmask, minlength=n_lab) > 0
        bad |= has_boundary & (np.bincount(label, weights=~sd.sees_center, minlength=n_lab) > 0)
    apexes = np.broadcast_to(sd.center, (n_lab, 3))
    if bad.any():
        good_ids = np.flatnonzero(~bad)
        newlab = np.full(n_lab, -1, dtype=np.int64)
        newlab[good_ids] = np.arange(len(good_ids))
        lab2 = newlab[label]
        apex_list = [apexes[good_ids]]
        next_id = len(good_ids)
        owner = np.zeros(sd.F, dtype=np.int64)
        counter = [0]
        order = np.argsort(label, kind="stable")
        cuts = np.cumsum(np.bincount(label, minlength=n_lab))
        starts = np.concatenate([[0], cuts[:-1]])
        for b in np.flatnonzero(bad):
            S = np.sort(order[starts[b] : cuts[b]])
            for T, A in _resolve(sd, S, owner, counter):
                lab2[T] = next_id
                apex_list.append(np.asarray(A, dtype=np.float64)[None, :])
                next_id += 1
        label = lab2
        lf = bmask = None  # labels changed
        apexes = np.concatenate(apex_list, axis=0)
    else:
        apexes = np.ascontiguousarray(apexes)
    if (label < 0).any():  # pragma: no cover - every face is assigned above
        raise FractureError("internal error: a triangle was not assigned to a fragment")
    return _assemble(sd, label, apexes, lf, bmask)
