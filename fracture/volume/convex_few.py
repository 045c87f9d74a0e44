"""The volume method's convex few-plane path: every cell ∩ solid by vertex enumeration, no booleans.

A convex solid with few face planes (:func:`fracture.volume.convexity._convex_solid`:
at most ``CONVEX_MAX_PLANES`` distinct planes among at most ``CONVEX_MAX_FACES``
triangles, UVs one affine map per plane; detected once and cached with the
solid) is the intersection of its face half-spaces, so every fragment is one
convex polytope: cell ∩ half-spaces. All cells are intersected with the solid
at once by vertex enumeration (:func:`_convex_enumerate`: cell corners inside
the solid, Voronoi edges clipped to the solid, solid edges walked through the
cells, solid corners by nearest seed; each vertex knows the planes it lies on,
a face is the vertices of one plane ordered by angle), with no per-plane
rounds. With few seeds (``CONVEX_FEW_SEEDS_WORK``) the cell corners and edges
come from all seed triples instead (:func:`_convex_enumerate_seeds`: each
triple's equidistant line clipped by the other seeds' bisectors and the
solid's planes), and qhull never runs.

Where a vertex comes within tolerance of another plane (touching
configurations) or a polytope is not closed by index, the cells' exact
polygon faces from :func:`fracture.voronoi.cell_faces` are clipped instead
(:func:`fracture.volume.polytopes._clip_polytopes`). Faces on a solid plane
are exterior (``source_faces``: the plane's input triangles they overlap, by
a separating-axis test; UVs from the plane's affine map), the rest interior.
Mass properties, hull points (a convex fragment's vertices) and per-fragment
arrays are computed for all fragments in one pass. The path declines (returns
None, the boolean path runs) for flat Delaunay tetrahedra at a seed
(cospherical seeds, e.g. a grid) and when the summed volume misses the
solid's by more than ``10 * VOLUME_RELATIVE``.
"""
from __future__ import annotations

from itertools import combinations

import numpy as np

from .. import tolerances as tol
from ..finish import cross3, support_points_batch
from ..voronoi import VoronoiCells, cell_faces
from .convexity import _ConvexSolid
from .polytopes import _clip_polytopes, _convex_fragments, _fan_polygons, _per_cell
from .solid import _Solid
from .vec import _corner_planar_uv, _dots

__all__ = ["_fracture_convex", "_few_seeds"]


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
    the cell's bisector planes, inside the cell, (d) solid corners (``cs.vert[cs.corner]``) inside the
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
    tets, centres, tet_nbr, sites = cells.tets, cells.centres, cells.neighbors, cells.sites
    if tets is None or tet_nbr is None:
        return None
    NS, G = len(sites), len(cs.offsets)                            # plane codes: sites, then solid planes
    realt = (tets < n).any(axis=1)
    if not cells.tet_ok[realt].all():
        return None
    tid = np.flatnonzero(realt)
    row = np.full(len(tets), -1, np.int64)
    row[tid] = np.arange(len(tid))
    centre_dist = _dots(centres[tid], cs.normals) - cs.offsets                   # (Tr, G)
    if (np.abs(centre_dist) <= eps).any():
        return None
    real_tets = tets[tid]
    xs, cl, codes = [], [], []                                     # records: point, cell, (K, 3) plane codes
    # (a) cell corners inside the solid: one record per real corner of the tetrahedron
    ins = centre_dist.max(axis=1) < 0
    ti, k = np.nonzero((real_tets < n) & ins[:, None])
    xs.append(centres[tid[ti]])
    cl.append(real_tets[ti, k])
    codes.append(real_tets[ti[:, None], _OTHER3[k]])
    # (b) cell edges: the Delaunay triangle opposite corner i of tetrahedron t, shared with t2 > t
    t2 = tet_nbr[tid]
    ti, i = np.nonzero(t2 > tid[:, None])
    t2 = t2[ti, i]
    tri = real_tets[ti[:, None], _OTHER3[i]]                             # (E0, 3) sites of the triangle
    ei, m = np.nonzero(tri < n)                                    # one edge per real site of it
    e1, e2 = ti[ei], row[t2[ei]]
    ecell = tri[ei, m]
    ecode = tri[ei[:, None], _OTHER2[m]]
    # the part of each edge inside the solid (Cyrus-Beck): it enters at the last entering plane
    # and leaves at the first leaving one; those two crossings are its records
    # Cohen-Sutherland: edges with both ends inside, or both outside one plane, have no records
    # (outside bits packed 8 planes a byte: any plane count)
    out_bits = np.packbits(centre_dist > 0, axis=1)
    out1, out2 = out_bits[e1], out_bits[e2]
    cut = (out1 | out2).any(axis=1) & ~(out1 & out2).any(axis=1)
    e1, e2, ecell, ecode = e1[cut], e2[cut], ecell[cut], ecode[cut]
    d1, d2 = centre_dist[e1], centre_dist[e2]                                        # (E, G)
    t_cross = d1 / (d1 - d2)
    t_in = np.where((d1 > 0) & (d2 < 0), t_cross, -np.inf)
    t_out = np.where((d1 < 0) & (d2 > 0), t_cross, np.inf)
    t_out[((d1 > 0) & (d2 > 0)).any(axis=1)] = -np.inf             # wholly outside some plane
    g_in, g_out = t_in.argmax(axis=1), t_out.argmin(axis=1)
    ar = np.arange(len(e1))
    lo_t, hi_t = t_in[ar, g_in], t_out[ar, g_out]
    hit = lo_t < hi_t
    if hit.any():
        p1, p2 = centres[tid[e1]], centres[tid[e2]]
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
    vert_rel = cs.vert[:, None, :] - seeds[None]
    vert_dist2 = np.einsum("kij,kij->ki", vert_rel, vert_rel)           # (W, n)
    vert_seed = vert_dist2.argmin(axis=1)
    # signed distance to the bisector of the own seed c and seed s: (|x-c|^2 - |x-s|^2) / (2 |s-c|)
    seed_diff = seeds[:, None, :] - seeds[None]
    twice_dist = 2.0 * np.sqrt(np.einsum("ijk,ijk->ij", seed_diff, seed_diff))
    twice_dist[np.arange(n), np.arange(n)] = np.inf                # own column: -0 / inf, replaced below
    ar = np.arange(len(vert_seed))
    bisector_dist = (vert_dist2[ar, vert_seed][:, None] - vert_dist2) / twice_dist[vert_seed]
    bisector_dist[ar, vert_seed] = -np.inf
    max_dist = bisector_dist.max(axis=1)
    if (np.abs(max_dist) <= eps).any():
        return None
    # only the corners: a point inside a solid edge (a subdivided mesh's midpoint) is no vertex of
    # the polytope, and as an extra collinear corner of both faces on that edge it would make
    # their fans meet in a degenerate fin (that edge in four triangles: not manifold)
    inside_cell = (max_dist < 0) & cs.corner
    # records so far have three planes each; (d) records have three or more
    K3 = sum(len(x) for x in xs)
    X = np.concatenate(xs + [cs.vert[inside_cell]])
    rcell = np.concatenate(cl + [vert_seed[inside_cell]])
    newid = np.full(len(inside_cell), -1, np.int64)
    newid[inside_cell] = K3 + np.arange(int(inside_cell.sum()))
    vp = cs.vert_plane[inside_cell[cs.vert_plane[:, 0]]]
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


def _fracture_convex(solid: _Solid, cs: _ConvexSolid, cells: VoronoiCells):
    """Every cell ∩ convex solid by half-space clipping (no booleans).

    Returns
    -------
    (fragments, cell index per fragment) or None when the cell complex is
    degenerate or the result fails the volume check (callers use manifold3d).
    """
    eps = tol.CONVEX_PLANE_RELATIVE * solid.prep.diagonal
    # few seeds: every candidate vertex from seed subsets (no qhull call); else from the Delaunay
    # tetrahedra. A None from the first (near-touching candidates) retries the second, then clipping
    few = _few_seeds(len(cells.seeds), cs)
    # one floating-point context for the enumerations' guarded divisions (entering one costs
    # microseconds, and it would run once per edge-walk round)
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
    tri_g, tface = _fan_polygons(cv, size)
    tcell = fcell[tface]
    tlab = flabel[tface]
    cellv = _per_cell(P, tri_g, tcell, owner)
    if abs(cellv.volume.sum() - solid.prep.volume) > 10 * tol.VOLUME_RELATIVE * solid.prep.volume:
        return None
    inv, verts, cells_out, vstart = cellv.inv, cellv.verts, cellv.cells, cellv.vstart
    exterior = tlab < 0
    ext_tris = np.flatnonzero(exterior)
    ext_plane = -1 - tlab[ext_tris]
    # source faces: input triangles of the plane that an exterior face overlaps
    src_pairs = _source_pairs_faces(cs, solid.prep.face_index, P, cv, size, fcell, flabel, cells_out, eps)
    # UVs: interior vertices planar UVs of their bisector, exterior ones the input's affine map
    uv_all = None
    if solid.has_uv:
        uv_all = np.zeros((len(verts), 2))
        int_tris = np.flatnonzero(~exterior)
        if len(int_tris):
            sites = cells.seeds if few else cells.sites               # what the labels index
            _corner_planar_uv(uv_all, verts, inv[int_tris], sites[tlab[int_tris]] - sites[tcell[int_tris]])
        if len(ext_tris):
            corner = inv[ext_tris].reshape(-1)
            corner_plane = np.repeat(ext_plane, 3)
            frame = cs.frames[corner_plane]                            # (K, 3, 3): origin, u, w
            rel = verts[corner] - frame[:, 0]
            uw1 = np.stack([np.einsum("kj,kj->k", rel, frame[:, 1]), np.einsum("kj,kj->k", rel, frame[:, 2]),
                            np.ones(len(corner))], axis=1)
            uv_all[corner] = np.einsum("kij,kj->ki", cs.uv_map[corner_plane], uw1)
    hulls = support_points_batch(verts, np.append(vstart, len(verts)))
    return _convex_fragments(cellv, exterior, uv_all, src_pairs, hulls, solid.prep.volume)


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
    face_plane = -1 - flabel[ext]
    face_size = size[ext]
    # polygons padded to a common corner count by repeating their last corner: the padding
    # adds zero-length edges (masked) and keeps the closing edge last -> first
    kmax = int(face_size.max())
    # plane-frame coordinates of the faces' corners (flat), then padded (E, kmax)
    face_start = np.cumsum(face_size) - face_size
    face_of = np.repeat(face_plane, face_size)
    frame = cs.frames[face_of]                                          # (L, 3, 3)
    rel = P[cv[np.repeat((np.cumsum(size) - size)[ext] - face_start, face_size) + np.arange(len(face_of))]] - frame[:, 0]
    idx = face_start[:, None] + np.minimum(np.arange(kmax)[None, :], face_size[:, None] - 1)
    px = np.einsum("kj,kj->k", rel, frame[:, 1])[idx]                  # (E, kmax)
    py = np.einsum("kj,kj->k", rel, frame[:, 2])[idx]
    # pairs (exterior face, input triangle of its plane)
    gcount, gstart, order_f = cs.plane_faces
    plane_ntri = gcount[face_plane]
    pair_face = np.repeat(np.arange(len(ext)), plane_ntri)
    pair_tri = order_f[np.repeat(gstart[face_plane] - (np.cumsum(plane_ntri) - plane_ntri), plane_ntri) + np.arange(int(plane_ntri.sum()))]
    hit = plane_ntri[pair_face] == 1                                              # the plane's only input triangle
    m = np.flatnonzero(~hit)
    if len(m):
        # boxes in the plane frame apart by more than eps: disjoint (an edge axis separates them too)
        e, f = pair_face[m], pair_tri[m]
        tlo, thi = cs.tri2d[f].min(axis=1), cs.tri2d[f].max(axis=1)             # (M, 2)
        apart = ((tlo[:, 0] > px.max(axis=1)[e] + eps) | (thi[:, 0] < px.min(axis=1)[e] - eps)
                 | (tlo[:, 1] > py.max(axis=1)[e] + eps) | (thi[:, 1] < py.min(axis=1)[e] - eps))
        m = m[~apart]
    if len(m):
        e, f = pair_face[m], pair_tri[m]
        # a triangle with one edge inside its plane's polygon (the others on the polygon's
        # boundary, which the face cannot cross) is that polygon cut by the edge's line: the face
        # overlaps it unless wholly outside that line (no other axis can separate them)
        inner_edge = cs.tri_one[f]
        one = inner_edge >= 0
        if one.any():
            ax = cs.tri_axes[f[one], inner_edge[one]]                          # (M1, 3): nx, ny, offset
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
        tri_edges = cs.tri_axes[f]                                       # (M, 3, 3): nx, ny, offset per edge
        qx, qy = px[e], py[e]
        # the triangle's three edge lines in one (M, 3, kmax) pass
        d = (tri_edges[:, :, :1] * qx[:, None, :] + tri_edges[:, :, 1:2] * qy[:, None, :]).min(axis=2) - tri_edges[:, :, 2]
        sep |= (d >= -eps * (np.abs(tri_edges[:, :, 0]) + np.abs(tri_edges[:, :, 1]))).any(axis=1)
        hit[m] = ~sep
    face_rank = np.searchsorted(cells_out, fcell[ext])
    src = face_index[pair_tri[hit]]
    key_base = np.int64(len(cs.group) + 1)
    key = np.sort(face_rank[pair_face[hit]][src >= 0] * key_base + src[src >= 0])
    if len(key) > 1:
        key = key[np.concatenate([[True], key[1:] != key[:-1]])]
    return np.stack([key // key_base, key % key_base], axis=1)

