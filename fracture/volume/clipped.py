"""The volume method's non-convex path: input triangles clipped to the cells, booleans only where needed.

A closed solid the convex paths do not take is fractured by
:func:`_fracture_clipped`, with no manifold3d boolean for the cells it can
build exactly:

* **Exterior faces** are the input triangles clipped by the bisector planes
  of every cell they can reach, exactly as the convex many-plane path does
  (:func:`fracture.volume.convex_many._candidate_pairs`; a triangle whose
  corners share one cell is kept whole). Every clipped point carries the
  planes it was cut on (:func:`_clip_pairs_tagged`: up to two, exact
  bookkeeping instead of distance tests).
* **Interior faces.** The face of cell ``i`` on bisector ``p`` is the cell's
  convex face polygon (:func:`fracture.voronoi.cell_faces`) intersected with
  the solid, a polygon that may be non-convex with holes. Its boundary is
  (a) every clipped-triangle edge lying on ``p``, reversed, and (b) the
  stretches of the polygon's own edges (cell edges, on ``p`` and a second
  plane ``q``) inside the solid: a cell edge is split at the clipped points
  tagged with both ``p`` and ``q`` (where it crosses the surface) and its
  pieces alternate in / out from its first corner's ray-parity inside test.
  A face whose whole ring is inside and that meets no surface is the convex
  polygon itself (a fan); every other face's edges are chained into loops
  (:func:`fracture.volume.faces2d._loops`), fanned where a loop point sees the
  whole loop, else triangulated by ``manifold3d.triangulate``: one call for all
  such faces, laid apart in the plane (:func:`fracture.volume.faces2d._triangulate_faces`;
  it returns triangles over the given points, matching the loops' edges).
* **Planes skipped**: a bisector whose cell face lies strictly on one side of a
  triangle's plane cannot cut that triangle inside the cell and is left out of
  its clipping (:func:`_drop_redundant`); crossings on input edges are computed
  from the edge's input corners, so both triangles of an edge agree.
* **Islands**: connected components of each cell's triangles, one fragment
  each.

A cell is handed to the boolean path (:func:`fracture.volume.boolean._clip_cells`)
instead when anything about it is not exact by construction: a cell edge
whose surface crossings do not agree with its corners' inside tests, a point
where two loops of one face touch, a triangle corner lying exactly on a
plane, a result that is not closed by index (each directed edge has its
reverse once), or an island of negative volume (a cavity shell). The caller
also checks that the volumes sum to the solid's.
"""
from __future__ import annotations

import itertools

import numpy as np
from scipy.spatial import cKDTree

from .. import tolerances as tol
from ..finish import _trusted_fragment, cross3
from ..voronoi import VoronoiCells, cell_faces
from .convex_many import _plane_dist
from .faces2d import _loops, _triangulate_faces, _triangulate_faces_one_by_one
from .islands import _cell_point_ids, _closed_islands
from .polytopes import _fan, _fan_polygons
from .solid import _Solid
from .vec import (_corner_planar_uv, _ramp, _rows, _sort_order, _stable_order, _surface_uv, _unique_cell_points,
                  _unique_inverse, _unique_values, _used)

__all__ = ["_fracture_clipped", "_clip_pairs_tagged"]


#: input edges (bits 1: corner 0-1, 2: 1-2, 4: 2-0) through each triangle corner
_CORNER_EDGES = np.array([5.0, 3.0, 6.0])
#: the edge of a one-bit mask (index = mask; -1: none, or two edges, a degenerate ring), and the
#: corner after each corner
_EDGE_OF_BIT = np.array([-1, 0, 1, -1, 2, -1, -1, -1], np.int64)
_NEXT3 = np.array([1, 2, 0], np.int64)
#: one clipping record (x y z, vertex, two tags, edge bits: 7 float64) as one item
_REC = np.dtype((np.void, 56))


def _shared_tag(ta: np.ndarray, tb: np.ndarray) -> np.ndarray:
    """(...,) int64: the first plane in both tag pairs ``ta``, ``tb`` (..., 2), -1 where none."""
    a0, a1 = ta[..., 0], ta[..., 1]
    in0 = (a0 >= 0) & ((a0 == tb[..., 0]) | (a0 == tb[..., 1]))
    in1 = (a1 >= 0) & ((a1 == tb[..., 0]) | (a1 == tb[..., 1]))
    return np.where(in0, a0, np.where(in1, a1, -1))


def _clip_pairs_tagged(V, F, pair_tri, vrow, vplane, bis_normal, bis_offset, tri_xyz=None):
    """Clip each pair's triangle by the planes it violates, recording the planes of every point.

    Sutherland-Hodgman over all pairs at once, as
    :func:`fracture.volume.convex_many._clip_pairs`, plus tags: a crossing made
    by plane ``p`` on a polygon edge whose ends share plane ``q`` lies on both.
    A crossing on an input edge is computed from that edge's two input corners (not from the
    piece of it left by earlier planes), so the two triangles sharing the edge get the same bits
    whichever of the cell's planes each was clipped by (:func:`_drop_redundant` leaves them
    different plane lists).

    Parameters
    ----------
    V : (V, 3) float64
    F : (F, 3) int64
    pair_tri : (K,) int64
        The triangle of each (cell, triangle) pair.
    vrow, vplane : (R,) int64
        Violation ``r``: pair ``vrow[r]`` crosses plane ``vplane[r]`` (sorted by pair, then plane).
    bis_normal, bis_offset : (E, 3), (E,) float64
        The bisector planes.
    tri_xyz : (F, 3, 3) float64, optional
        ``V[F]`` (the solid's cached :attr:`~fracture.volume.solid._Solid.triangles`), else
        gathered here.

    Returns
    -------
    rec : (K, W, 7) float64
        One row of point records per pair (row ``pair_row[k]`` for pair ``k``), its first
        ``poly_size`` records the polygon, counter-clockwise like the triangle; a record is x y z,
        the input vertex index (-1 for a crossing), the (up to two) planes (indices into
        ``bis_normal``, -1 for none) the point was cut on, and its input-edge bits. Slots past a
        ring's end are stale.
    pair_row : (K,) int64
    poly_size : (K,) int64
        Point count per polygon (below 3: nothing of the triangle is in the cell).
    """
    n_pairs = len(pair_tri)
    n_viol = np.bincount(vrow, minlength=n_pairs)
    viol_start = np.cumsum(n_viol) - n_viol
    # pairs by falling violation count: the pairs still clipping in round r are a prefix (views,
    # no gathers)
    by = _stable_order(int(n_viol.max()) - n_viol) if n_pairs else np.zeros(0, np.int64)
    n_viol, viol_start = n_viol[by], viol_start[by]
    rounds = int(n_viol[0]) if n_pairs else 0
    width = 3 + rounds
    # one record per point: x y z, input vertex (-1: none), two plane tags (-1: none), the input
    # edges it lies on (bits 1, 2, 4: edges 01, 12, 20), all exact in float64, so each round moves
    # points with one gather and one scatter; column ``size`` repeats column 0 (the ring closed),
    # so a point's successor is the next column
    w1 = width + 1
    rec = np.full((n_pairs, w1, 7), -1.0)
    tri = F[pair_tri[by]]
    rec[:, :3, :3] = _rows(V, tri) if tri_xyz is None else _rows(tri_xyz, pair_tri[by])
    rec[:, :3, 3] = tri
    rec[:, :3, 6] = _CORNER_EDGES
    rec[:, 3] = rec[:, 0]
    tri_flat = tri.reshape(-1)
    size = np.full(n_pairs, 3, np.int64)
    cols = np.arange(w1)
    live = np.searchsorted(-n_viol, -(np.arange(rounds) + 1), side="right")   # pairs with n_viol > r
    # rounds read one buffer and write the other (``rec`` and a second one, in turn), rows at full
    # width (prefixes of the pairs: contiguous, no copies); rows write only the pairs still
    # clipping, so a pair's last round's rows are copied into ``rec`` once (a no-op when that
    # round wrote ``rec``). Slots past a ring's end hold stale, finite points, never read: every
    # use masks by the size
    src, dst = rec, np.zeros_like(rec)
    src_flat, dst_flat = src.reshape(-1, 7), dst.reshape(-1, 7)
    # (records also seen as one 56-byte item each: np.put of items scatters 2-3x faster than an
    # assignment of (N, 7) rows)
    src_v, dst_v = src_flat.view(_REC).reshape(-1), dst_flat.view(_REC).reshape(-1)
    for r in range(rounds):
        m = int(live[r])
        m_next = int(live[r + 1]) if r + 1 < rounds else 0
        plane = vplane[viol_start[:m] + r]
        ring_size = size[:m]
        w_in = int(ring_size.max())
        if w_in == 0:  # every polygon still clipping is empty already
            continue
        ring = src[:m, :w_in + 1]
        dist = _plane_dist(ring[:, :, :3], _rows(bis_normal, plane)[:, None, :], np.take(bis_offset, plane)[:, None])
        d0, d1 = dist[:, :w_in], dist[:, 1:]
        valid = cols[None, :w_in] < ring_size[:, None]
        keep_pt = valid & (d0 <= 0)
        crossing = valid & (((d0 < 0) & (d1 > 0)) | ((d0 > 0) & (d1 < 0)))
        # output slots, point j's kept copy before its edge's crossing: with cs the running count
        # of both, cs[j] - crossing[j] - 1 and cs[j] - 1
        cs = np.cumsum(np.add(keep_pt, crossing, dtype=np.int64), axis=1)
        new_size = cs[:, -1]
        # flat row indices and np.take: 2D fancy indexing costs several times more here
        dist_flat = dist.reshape(-1)
        cs_flat = cs.reshape(-1)
        cross_flat = crossing.reshape(-1)
        kf = np.flatnonzero(keep_pt.reshape(-1))                   # r * w_in + j
        rs, js = kf // w_in, kf % w_in
        np.put(dst_v, rs * w1 + np.take(cs_flat, kf) - 1 - np.take(cross_flat, kf), np.take(src_v, rs * w1 + js))
        cf = np.flatnonzero(cross_flat)
        rs, js = cf // w_in, cf % w_in
        at = rs * w1 + js
        a, b = np.take(src_flat, at, axis=0), np.take(src_flat, at + 1, axis=0)
        dat = rs * (w_in + 1) + js                                  # the same point in ``dist``
        rec_new = np.empty((len(cf), 7))
        pl = np.take(plane, rs)
        common = a[:, 6].astype(np.int64) & b[:, 6].astype(np.int64)
        k_all = np.take(_EDGE_OF_BIT, common)
        # a crossing inside the triangle is made once (by this pair): from this polygon edge; one on
        # input edge k is made by both triangles of the edge: from the whole edge, its corners in
        # vertex order, so both get the same bits whatever planes clipped each before
        p_lo, p_hi = a[:, :3], b[:, :3]
        d_lo, d_hi = np.take(dist_flat, dat), np.take(dist_flat, dat + 1)
        on_edge = np.flatnonzero(k_all >= 0)
        if len(on_edge):
            k = np.take(k_all, on_edge)
            r3 = np.take(rs, on_edge) * 3
            e0, e1 = np.take(tri_flat, r3 + k), np.take(tri_flat, r3 + np.take(_NEXT3, k))
            e0, e1 = np.minimum(e0, e1), np.maximum(e0, e1)
            pa, pb = _rows(V, e0), _rows(V, e1)
            pe = np.take(pl, on_edge)
            nrm, off = _rows(bis_normal, pe), np.take(bis_offset, pe)
            p_lo[on_edge], p_hi[on_edge] = pa, pb
            d_lo[on_edge], d_hi[on_edge] = _plane_dist(pa, nrm, off), _plane_dist(pb, nrm, off)
        t = d_lo / (d_lo - d_hi)
        rec_new[:, :3] = p_lo + t[:, None] * (p_hi - p_lo)
        rec_new[:, 3] = -1.0
        rec_new[:, 4] = pl
        rec_new[:, 5] = _shared_tag(a[:, 4:6], b[:, 4:6])
        rec_new[:, 6] = np.where(k_all >= 0, common, 0)
        np.put(dst_v, rs * w1 + np.take(cs_flat, cf) - 1, rec_new.view(_REC).reshape(-1))
        # the ring closed (an empty ring copies its stale first slot onto itself)
        base = np.arange(m) * w1
        np.put(dst_v, base + new_size, np.take(dst_v, base))
        size[:m] = new_size
        if m_next < m and dst is not rec:
            rec[m_next:m] = dst[m_next:m]
        src, dst, src_flat, dst_flat, src_v, dst_v = dst, src, dst_flat, src_flat, dst_v, src_v
    back = np.empty_like(by)
    back[by] = np.arange(n_pairs)
    return rec, back, np.take(size, back)


def _pairs_and_sides(solid: _Solid, cells: VoronoiCells, tree: cKDTree, cell_lo, cell_hi, mixed: np.ndarray,
                     vert_cell: np.ndarray):
    """The (cell, triangle) pairs to clip and the planes each pair's triangle violates.

    Candidates (a superset of the pairs that meet, no search across cells): on small inputs the
    pairs whose bounding boxes overlap, else the seeds within reach of each triangle's centre
    (``tree``, a cKDTree of the seeds). Pairs whose three corners lie beyond the bisector between the
    cell's seed and the nearest seed of one of them (``vert_cell`` (V,) int64: nearest seed of every
    vertex) are dropped first (about 70 % of the box pairs on bunny, teddy and random_urdfs at
    50-100 seeds, before the per-plane work); then those with all three corners beyond one
    bisector plane of the cell.

    Returns
    -------
    pair_cell, pair_tri : (K,) int64
        Sorted by cell, then triangle.
    vrow, vplane : (R,) int64
        Violation ``r``: pair ``vrow[r]`` crosses bisector plane ``vplane[r]`` (CSR position),
        sorted by pair, then plane.
    """
    V, F = solid.prep.vertices, solid.prep.faces
    nF, nV = np.int64(len(F)), np.int64(len(V))
    bis_normal, bis_offset = cells.all_planes()
    indptr = cells.indptr
    cell_nplanes = np.diff(indptr)
    tab = solid.triangles
    if len(cell_lo) * len(mixed) <= tol.CLIPPED_DENSE_PAIRS:
        # few enough for one dense (cells, triangles) bounding-box test
        tlo, thi = np.take(tab.lo_t, mixed, axis=1), np.take(tab.hi_t, mixed, axis=1)
        pad = tol.CONVEX_PLANE_RELATIVE * solid.prep.diagonal
        clo, chi = (cell_lo - pad).T[:, :, None], (cell_hi + pad).T[:, :, None]
        # one axis at a time: a reduction over a last axis of 3 costs more than the comparisons
        hit = (tlo[0] <= chi[0]) & (tlo[1] <= chi[1]) & (tlo[2] <= chi[2])
        hit &= (thi[0] >= clo[0]) & (thi[1] >= clo[1]) & (thi[2] >= clo[2])
        pc, pt = np.nonzero(hit)
        key = pc * nF + mixed[pt]
    else:
        # a triangle within r of its centre c meets cell i only if |c - s_i| <= d_nn(c) + 2 r
        # (a point of it nearer s_i than any seed is within r of c): one ball query per triangle
        c, r = _rows(tab.centre, mixed), np.take(tab.radius, mixed)
        d_nn = tree.query(c)[0]
        reach = d_nn + 2.0 * r + tol.CONVEX_PLANE_RELATIVE * solid.prep.diagonal
        lists = tree.query_ball_point(c, reach, return_sorted=False)
        cnt = np.fromiter(map(len, lists), np.int64, len(lists))
        pc = np.fromiter(itertools.chain.from_iterable(lists), np.int64, int(cnt.sum()))
        key = np.sort(pc * nF + np.repeat(mixed, cnt))
    pair_cell, pair_tri = key // nF, key % nF
    # (any seed's bisector bounds the cell, Delaunay neighbour or not; unnormalised planes, the
    # margin scaled to match)
    pad = tol.CONVEX_PLANE_RELATIVE * solid.prep.diagonal
    # corner j beyond the bisector of s_c and s_m: p_j . s_m - |s_m|^2 / 2 - (p_j . s_c - |s_c|^2 / 2)
    # > pad |s_m - s_c|; the s_m terms per triangle (m: the corners' seeds), the s_c ones per pair
    seeds = cells.seeds
    n_s = len(seeds)
    pm = _rows(tab.xyz, mixed)                                          # (M, 3, 3)
    cm = np.take(vert_cell, _rows(F, mixed))                            # (M, 3)
    sm = _rows(seeds, cm)
    am = np.einsum("mjx,mkx->mkj", pm, sm) - 0.5 * np.einsum("mkx,mkx->mk", sm, sm)[:, :, None]
    posm = np.empty(nF, np.int64)
    posm[mixed] = np.arange(len(mixed))
    r = np.take(posm, pair_tri)
    si = _rows(seeds, pair_cell)
    bp = np.einsum("kjx,kx->kj", _rows(pm, r), si) - 0.5 * np.einsum("kx,kx->k", si, si)[:, None]
    gap = seeds[:, None, :] - seeds[None, :, :]
    sep = pad * np.sqrt(gap[:, :, 0] * gap[:, :, 0] + gap[:, :, 1] * gap[:, :, 1] + gap[:, :, 2] * gap[:, :, 2])
    cr = _rows(cm, r)                                                   # (K, 3)
    beyond = (_rows(am, r) - bp[:, None, :]) > np.take(sep.reshape(-1), cr * n_s + pair_cell[:, None])[:, :, None]
    # (k: the candidate seed; the cell's own seed bounds nothing)
    far_k = beyond[:, :, 0] & beyond[:, :, 1] & beyond[:, :, 2] & (cr != pair_cell[:, None])
    near = np.flatnonzero(~(far_k[:, 0] | far_k[:, 1] | far_k[:, 2]))
    pair_cell, pair_tri = np.take(pair_cell, near), np.take(pair_tri, near)
    # each (cell, corner) once against the cell's planes
    corner_key = pair_cell[:, None] * nV + _rows(F, pair_tri)
    ucorner, corner_of = _unique_inverse(corner_key)
    corner_of = corner_of.reshape(-1, 3)
    ucell, uvert = ucorner // nV, ucorner % nV
    cnt = cell_nplanes[ucell]
    rstart = np.cumsum(cnt) - cnt
    urow = np.repeat(np.arange(len(ucorner)), cnt)
    uplane = np.repeat(indptr[ucell], cnt) + _ramp(cnt)
    outside = _plane_dist(_rows(V, np.take(uvert, urow)), _rows(bis_normal, uplane), np.take(bis_offset, uplane)) > 0
    cnt = cell_nplanes[pair_cell]
    prow = np.repeat(np.arange(len(pair_cell)), cnt)
    j = _ramp(cnt)
    plane_idx = indptr[pair_cell][prow] + j
    co = np.ascontiguousarray(corner_of.T)
    out0, out1, out2 = (np.take(outside, np.take(rstart, np.take(co[k], prow)) + j) for k in range(3))
    miss = np.zeros(len(pair_cell), bool)
    miss[prow[out0 & out1 & out2]] = True
    viol = (out0 | out1 | out2) & ~miss[prow]
    kept = np.flatnonzero(~miss)
    new_row = np.cumsum(~miss) - 1
    return pair_cell[kept], pair_tri[kept], new_row[prow[viol]], plane_idx[viol]


def _drop_redundant(solid: _Solid, pair_cell, pair_tri, vrow, vplane, corner_xyz, fstart, face_size, face_of_plane):
    """Drop the violated planes that cannot cut a pair's triangle inside its cell, and the pairs
    whose triangle's plane misses the cell.

    Within the plane ``π`` of a triangle, the cell ``C`` ∩ ``π`` is bounded only by the faces
    that ``π`` meets: where ``C`` ∩ ``π`` is not empty (some violated face has corners strictly on
    both sides of ``π``), a plane whose face lies strictly on one side of ``π`` bounds nothing
    there, and clipping by the others gives the same polygon (fewer clipping rounds: about half on
    bunny, teddy and random_urdfs). A pair whose violated faces all lie strictly on one side has
    ``C`` ∩ ``π`` empty (else the triangle would lie in ``C``): nothing of it is in the cell.
    Pairs with a face within ``CLIPPED_REDUNDANT_RELATIVE`` of ``π`` keep every plane, and so do
    the pairs violating at most ``CLIPPED_REDUNDANT_MIN_PLANES`` planes.

    Parameters
    ----------
    pair_cell, pair_tri : (K,) int64
    vrow, vplane : (R,) int64
        As :func:`_pairs_and_sides` returns them.
    corner_xyz : (C, 3) float64
        The cells' face corners, faces as contiguous runs (:func:`fracture.voronoi.cell_faces`).
    fstart, face_size : (F,) int64
        Each face's first corner and corner count.
    face_of_plane : (E,) int64
        The face of each CSR plane, -1 for none (such planes are always kept).

    Returns
    -------
    pair_cell, pair_tri, vrow, vplane
        The same, with fewer pairs and violations (``vrow`` renumbered).
    """
    eps = tol.CLIPPED_REDUNDANT_RELATIVE * solid.prep.diagonal
    n_pairs = len(pair_cell)
    n_viol = np.bincount(vrow, minlength=n_pairs)
    # only the pairs that set the round count: the test costs more than a few planes' rounds
    heavy = np.flatnonzero(n_viol > tol.CLIPPED_REDUNDANT_MIN_PLANES)
    if len(heavy) == 0:
        return pair_cell, pair_tri, vrow, vplane
    f = np.take(face_of_plane, vplane)
    is_heavy = np.zeros(n_pairs, bool)
    is_heavy[heavy] = True
    has = np.flatnonzero(np.take(is_heavy, vrow) & (f >= 0))
    fh = np.take(f, has)
    fs = np.take(face_size, fh)
    tab = solid.triangles
    with np.errstate(invalid="ignore", divide="ignore"):
        # every corner of each violated face against its pair's triangle plane (the triangles'
        # unit normals and offsets: per mesh, cached)
        pt = np.take(pair_tri, np.repeat(np.take(vrow, has), fs))
        d = _plane_dist(_rows(corner_xyz, np.repeat(np.take(fstart, fh), fs) + _ramp(fs)), _rows(tab.normal, pt),
                        np.take(tab.offset, pt))
    runs = np.cumsum(fs) - fs
    dmin, dmax = np.minimum.reduceat(d, runs), np.maximum.reduceat(d, runs)
    # (NaN from a degenerate triangle or corner: neither test holds, every plane kept)
    fin = np.isfinite(dmin) & np.isfinite(dmax)
    side = np.zeros(len(vrow), bool)
    side[has] = fin & ((dmin > eps) | (dmax < -eps))
    meets = np.zeros(len(vrow), bool)
    meets[has] = fin & (dmin < -eps) & (dmax > eps)
    pair_meets = np.bincount(vrow, weights=meets, minlength=n_pairs) > 0
    empty = (np.bincount(vrow, weights=side, minlength=n_pairs) == n_viol) & (n_viol > 0)
    keep_viol = ~(side & np.take(pair_meets, vrow)) & ~np.take(empty, vrow)
    keep_pair = ~empty
    new_row = np.cumsum(keep_pair) - 1
    vrow, vplane = vrow[keep_viol], vplane[keep_viol]
    return pair_cell[keep_pair], pair_tri[keep_pair], np.take(new_row, vrow), vplane


def _fracture_clipped(solid: _Solid, cells: VoronoiCells):
    """Every cell ∩ solid for any closed solid, booleans only for the cells this cannot build.

    Parameters
    ----------
    solid : _Solid
        Closed, without caps (``prep.cap`` None).
    cells : VoronoiCells
        Built with the triangulation (not lazy).

    Returns
    -------
    (fragments, cell_of, redo) or None
        ``fragments`` (list of Fragment) with their cells ``cell_of`` (list of int), unsorted;
        ``redo`` (R,) int64: the cells left to the boolean path. None when the cells'
        faces cannot be listed (degenerate tetrahedra): the boolean path takes all cells.
    """
    prep = solid.prep
    V, F = prep.vertices, prep.faces
    n = len(cells.seeds)
    faces_info = cell_faces(cells)
    if faces_info is None:
        return None
    corner_vertex, face_size, face_cell, face_site = faces_info
    bis_normal, bis_offset = cells.all_planes()
    indptr, indices = cells.indptr, cells.indices
    n_planes = np.int64(len(indices))
    nV = np.int64(len(V))
    bad = np.zeros(n, bool)                               # cells left to the boolean path
    tets, centres = cells.tets, cells.centres
    if len(face_cell) == 0 or np.count_nonzero(face_cell[1:] != face_cell[:-1]) + 1 != n:  # (sorted by cell)
        return None

    # ---- exterior: input triangles clipped to the cells (as the convex many-plane path)
    tree = cKDTree(cells.seeds)
    vert_cell = tree.query(V)[1].astype(np.int64)
    corner_cell = vert_cell[F]
    whole = (corner_cell[:, 0] == corner_cell[:, 1]) & (corner_cell[:, 1] == corner_cell[:, 2])
    mixed = np.flatnonzero(~whole)
    # cell boxes from their corners (faces are sorted by cell, every cell has faces)
    corner_xyz = _rows(centres, corner_vertex)
    cstart = np.searchsorted(np.repeat(face_cell, face_size), np.arange(n))
    cell_lo = np.minimum.reduceat(corner_xyz, cstart, axis=0)
    cell_hi = np.maximum.reduceat(corner_xyz, cstart, axis=0)
    # the cells' face polygons on real bisectors (CSR plane of each face, face of each plane)
    real_face = face_site < n
    fstart = np.cumsum(face_size) - face_size
    csr_key = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr)) * n + indices
    fkey = face_cell * n + np.where(real_face, face_site, 0)
    fplane = np.minimum(np.searchsorted(csr_key, fkey), n_planes - 1)
    if not (csr_key[fplane] == fkey)[real_face].all():
        return None
    fplane = np.where(real_face, fplane, -1)
    face_of_plane = np.full(n_planes, -1, np.int64)
    face_of_plane[fplane[real_face]] = np.flatnonzero(real_face)
    pair_cell, pair_tri, vrow, vplane = _pairs_and_sides(solid, cells, tree, cell_lo, cell_hi, mixed, vert_cell)
    pair_cell, pair_tri, vrow, vplane = _drop_redundant(
        solid, pair_cell, pair_tri, vrow, vplane, corner_xyz, fstart, face_size, face_of_plane)
    rec, pair_row, poly_size = _clip_pairs_tagged(V, F, pair_tri, vrow, vplane, bis_normal, bis_offset,
                                                  solid.triangles.xyz)
    # the points of the polygons with 3 or more, in pair order (the others: nothing in the cell),
    # gathered straight from the clipping records (one 56-byte item each)
    ok = np.flatnonzero(poly_size >= 3)
    pair_cell, pair_tri, poly_size = np.take(pair_cell, ok), np.take(pair_tri, ok), np.take(poly_size, ok)
    w1 = rec.shape[1]
    pt_rec = np.take(rec.reshape(-1, 7).view(_REC).reshape(-1),
                     np.repeat(np.take(pair_row, ok) * w1, poly_size) + _ramp(poly_size)).view(np.float64).reshape(-1, 7)
    # vertex ids: input vertices by index, new points on input edges by (cell, exact coordinates)
    pt_cell = np.repeat(pair_cell, poly_size)                   # (the valid points in row order)
    pt_vid, pt_xyz, pt_tag = pt_rec[:, 3].astype(np.int64), pt_rec[:, :3], pt_rec[:, 4:6].astype(np.int64)
    # a crossing on an input edge is made by both triangles of the edge (the same bits): those are
    # merged by (cell, exact coordinates); one inside a triangle (no input-edge bit) is made once,
    # by its own polygon, and numbered as it comes
    is_new = pt_vid < 0
    on_edge = pt_rec[:, 6] != 0
    shared = np.flatnonzero(is_new & on_edge)
    own = np.flatnonzero(is_new & ~on_edge)
    new_key = np.concatenate([np.take(pt_cell, shared)[:, None].astype(np.float64), _rows(pt_xyz, shared)], axis=1)
    u_pts, uinv = _unique_cell_points(new_key)
    n_shared = len(u_pts)
    new_pts = np.concatenate([u_pts, np.concatenate([np.take(pt_cell, own)[:, None].astype(np.float64),
                                                     _rows(pt_xyz, own)], axis=1)])
    n_new = np.int64(len(new_pts))
    new_cell = new_pts[:, 0].astype(np.int64)
    new_tag = np.full((len(new_pts), 2), -1, np.int64)
    new_tag[uinv] = _rows(pt_tag, shared)
    new_tag[n_shared:] = _rows(pt_tag, own)
    pt_gid = np.empty(len(pt_vid), np.int64)
    old_pt = np.flatnonzero(~is_new)
    pt_gid[old_pt] = np.take(pt_vid, old_pt)
    pt_gid[shared] = nV + uinv
    pt_gid[own] = nV + n_shared + np.arange(len(own))
    all_pts = np.vstack([V, new_pts[:, 1:], np.where(np.isfinite(centres), centres, 0.0)])
    corner_base = nV + n_new
    # (a) clipped-triangle edges on a plane: reversed, they bound that plane's face of the cell
    # (over the polygons' points back to back, in row order: each point's successor is the next
    # one, the last of a polygon's its first)
    pt_next = np.arange(1, len(pt_vid) + 1)
    pt_end = np.cumsum(poly_size)
    pt_start = pt_end - poly_size
    pt_next[pt_end - 1] = pt_start
    on = _shared_tag(pt_tag, np.take(pt_tag, pt_next, axis=0))
    sel = np.flatnonzero(on >= 0)
    rs = np.take(np.repeat(np.arange(len(poly_size)), poly_size), sel)
    a_plane = np.take(on, sel)
    a_from = np.take(pt_gid, np.take(pt_next, sel))
    a_to = np.take(pt_gid, sel)

    # ---- the cells' corners' inside tests
    used_tets = _used(corner_vertex, len(tets))
    cc = _rows(centres, used_tets)
    in_box = np.isfinite(cc).all(axis=1) & (cc > solid.lo).all(axis=1) & (cc < solid.hi).all(axis=1)
    tet_in = np.zeros(len(tets), bool)
    tet_in[used_tets[in_box]] = solid.grid.contains(cc[in_box])
    # faces the surface touches: those with clipped-triangle edges on them, and the two faces of
    # every cell edge a clipped point lies on (its two tags); only their rings are split below
    n_faces = len(face_size)
    a_face_all = np.take(face_of_plane, a_plane)
    touched = np.zeros(n_faces, bool)
    touched[a_face_all[a_face_all >= 0]] = True
    f_tag = np.take(face_of_plane, new_tag[(new_tag >= 0).all(axis=1)].reshape(-1))
    touched[f_tag[f_tag >= 0]] = True
    # an untouched face is wholly inside (a fan) or wholly outside: corners on both sides with no
    # crossing between them contradict each other (the parity test below, for untouched faces)
    all_ring_face = np.repeat(np.arange(n_faces), face_size)
    corner_in = np.take(tet_in, corner_vertex)
    n_in_face = np.bincount(all_ring_face, weights=corner_in, minlength=n_faces)
    all_in = real_face & (n_in_face == face_size)
    mixed_face = real_face & ~touched & (n_in_face > 0) & ~all_in
    bad[face_cell[mixed_face]] = True
    # ring edges (corner k -> k + 1) of touched faces, and the second plane q of each (the third site)
    sel = np.flatnonzero(np.take(touched, all_ring_face))
    ring_face = np.take(all_ring_face, sel)
    k = sel - np.take(fstart, ring_face)
    ta = np.take(corner_vertex, sel)
    tb = np.take(corner_vertex, np.take(fstart, ring_face) + (k + 1) % np.take(face_size, ring_face))
    x, y = face_cell[ring_face], face_site[ring_face]
    # consecutive tetrahedra around edge (x, y) share a third site l: with a, b their other
    # sites, sums and sums of squares give a - b and a + b, hence a and l (integer arithmetic;
    # columns added one by one: reductions over a last axis of 4 cost more than the adds)
    A, B = _rows(tets, ta).T, _rows(tets, tb).T
    sa, sb = A[0] + A[1] + A[2] + A[3], B[0] + B[1] + B[2] + B[3]
    diff = sa - sb
    if (diff == 0).any():
        return None
    A2, B2 = A * A, B * B
    plus = (A2[0] + A2[1] + A2[2] + A2[3] - B2[0] - B2[1] - B2[2] - B2[3]) // diff
    site_l = sa - x - y - (diff + plus) // 2
    # (exactly when the sets are as described: l is in both and is neither x nor y)
    l_in_a = (A[0] == site_l) | (A[1] == site_l) | (A[2] == site_l) | (A[3] == site_l)
    l_in_b = (B[0] == site_l) | (B[1] == site_l) | (B[2] == site_l) | (B[3] == site_l)
    if not (l_in_a & l_in_b & (site_l != x) & (site_l != y)).all():
        return None
    lkey = x * n + np.where(site_l < n, site_l, 0)
    qplane = np.minimum(np.searchsorted(csr_key, lkey), n_planes - 1)
    qplane = np.where((site_l < n) & (csr_key[qplane] == lkey), qplane, -1)
    pplane = fplane[ring_face]
    # (b) cell edges split where they cross the surface (new points tagged with both planes)
    two = (new_tag >= 0).all(axis=1)
    sp = np.flatnonzero(two)
    sp_key = np.sort(new_tag[sp], axis=1)
    sp_key = sp_key[:, 0] * n_planes + sp_key[:, 1]
    sp_key, o = _sort_order(sp_key)
    sp = np.take(sp, o)
    e_key = np.where(qplane >= 0, np.minimum(pplane, qplane) * n_planes + np.maximum(pplane, qplane), -1)
    lo_i = np.searchsorted(sp_key, e_key, side="left")
    cnt = np.searchsorted(sp_key, e_key, side="right") - lo_i
    cnt[e_key < 0] = 0
    in_a, in_b = tet_in[ta], tet_in[tb]
    # parity: a cell edge crossing the surface m times changes side m times
    agree = (in_a ^ (cnt % 2 == 1)) == in_b
    bad[x[~agree]] = True
    erow = np.repeat(np.arange(len(ta)), cnt)
    spt = sp[lo_i[erow] + _ramp(cnt)]
    pa, pb = _rows(all_pts, corner_base + ta), _rows(all_pts, corner_base + tb)
    pe = _rows(pa, erow)
    tpar = np.einsum("ij,ij->i", _rows(all_pts, nV + spt) - pe, _rows(pb, erow) - pe)
    o = np.lexsort((tpar, erow))
    spt = spt[o]
    # crossings closer than rounding can come out of the sort swapped (nearly coincident sheets:
    # random_urdfs/000, a union of 15 overlapping bodies):
    # along a -> b the face's boundary leaves the edge at an exit (the start of one of its
    # clipped-triangle edges) and comes back at an entry (the end of one), alternately, starting
    # with an exit when a is inside; two neighbours that are both the wrong kind are swapped
    if len(spt):
        g_all = np.int64(nV + n_new)
        a_fc = face_of_plane[a_plane]
        from_keys = np.sort(a_fc * g_all + a_from)
        ck = ring_face[erow] * g_all + nV + spt
        jf = np.minimum(np.searchsorted(from_keys, ck), len(from_keys) - 1)
        is_exit = from_keys[jf] == ck
        pos = _ramp(cnt)
        want_exit = in_a[erow] ^ (pos % 2 == 1)
        wrong = is_exit != want_exit
        # only where they are that close (along the edge, relative to its length)
        ts = tpar[o]
        elen2 = np.einsum("ij,ij->i", pb - pa, pb - pa)[erow]
        near = np.abs(ts[1:] - ts[:-1]) <= tol.CLIPPED_SWAP_RELATIVE * elen2[1:]
        pair = wrong[:-1] & wrong[1:] & (erow[:-1] == erow[1:]) & near
        if pair.any():
            # in a run of swappable neighbours, swap at its even offsets only
            run_start = np.r_[True, ~pair[:-1]]
            idx = np.arange(len(pair))
            first = np.maximum.accumulate(np.where(run_start, idx, 0))
            j = np.flatnonzero(pair & ((idx - first) % 2 == 0))
            spt[j], spt[j + 1] = spt[j + 1], spt[j].copy()
    # nodes per ring edge: corner a, its crossings in order, corner b; piece j is inside
    # when in_a xor (j odd)
    nn = cnt + 2
    nstart = np.cumsum(nn) - nn
    node = np.empty(int(nn.sum()), np.int64)
    node[nstart] = corner_base + ta
    node[nstart + nn - 1] = corner_base + tb
    inner = np.ones(len(node), bool)
    inner[nstart] = False
    inner[nstart + nn - 1] = False
    node[inner] = nV + spt
    seg_row = np.repeat(np.arange(len(ta)), cnt + 1)
    seg_j = _ramp(cnt + 1)
    seg_in = in_a[seg_row] ^ (seg_j % 2 == 1)
    s0 = nstart[seg_row] + seg_j
    b_face = ring_face[seg_row[seg_in]]
    b_from, b_to = node[s0[seg_in]], node[s0[seg_in] + 1]

    # ---- faces: whole rings inside and untouched -> fan; the others -> loops, triangulated
    a_face = a_face_all
    bad[pair_cell[rs[a_face < 0]]] = True
    a_ok = a_face >= 0
    a_face, a_from, a_to = a_face[a_ok], a_from[a_ok], a_to[a_ok]
    fan_face = all_in & ~touched
    loop_face = touched
    fan_sel = np.take(fan_face, all_ring_face)
    fan_corners = corner_base + corner_vertex[fan_sel]
    fan_tri, fan_of = _fan_polygons(fan_corners, face_size[fan_face])
    fan_tri_face = np.flatnonzero(fan_face)[fan_of]
    keep_b = loop_face[b_face]
    e_face = np.concatenate([a_face, b_face[keep_b]])
    e_from = np.concatenate([a_from, b_from[keep_b]])
    e_to = np.concatenate([a_to, b_to[keep_b]])
    order, loop_size, loop_of, bad_faces = _loops(e_face, e_from, e_to)
    bad[face_cell[bad_faces]] = True
    tri_parts, tri_face_parts = [fan_tri], [fan_tri_face]
    if len(order):
        # 2D frame per face (u x w = the face's outward normal): counter-clockwise loops
        # bound it, clockwise ones are holes, as triangulate expects
        nrm = _rows(bis_normal, fplane[loop_of])
        helper = np.where(np.abs(nrm[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
        ua = cross3(helper, nrm)
        ua /= np.linalg.norm(ua, axis=1, keepdims=True)
        wa = cross3(nrm, ua)
        pid = e_from[order]
        lrow = np.repeat(np.arange(len(loop_size)), loop_size)
        p3 = _rows(all_pts, pid)
        # relative to the face's first point, for precision
        fl_first = np.flatnonzero(np.r_[True, loop_of[1:] != loop_of[:-1]])
        face_first_loop = np.repeat(fl_first, np.diff(np.r_[fl_first, len(loop_of)]))
        lstart = np.cumsum(loop_size) - loop_size
        ref = _rows(p3, lstart[face_first_loop])
        rel = p3 - _rows(ref, lrow)
        uv2 = np.stack([np.einsum("ij,ij->i", rel, _rows(ua, lrow)), np.einsum("ij,ij->i", rel, _rows(wa, lrow))], axis=1)
        eps = tol.CLIPPED_TRIANGULATE_RELATIVE * prep.diagonal
        face_loops_end = np.r_[fl_first[1:], len(loop_of)]
        # a face bounded by one loop turning left at every point is convex: a fan
        nxt1 = np.arange(len(pid)) + 1
        nxt1[lstart + loop_size - 1] = lstart
        d = _rows(uv2, nxt1) - uv2
        turn = d[:, 0] * d[nxt1, 1] - d[:, 1] * d[nxt1, 0]
        left = np.bincount(lrow, weights=turn > 0, minlength=len(loop_size)) == loop_size
        # signed area per loop (shoelace about the face's first point): a face with no clockwise
        # loop has no holes, so each of its loops is a polygon of its own
        area2 = np.bincount(lrow, weights=uv2[:, 0] * uv2[nxt1, 1] - uv2[:, 1] * uv2[nxt1, 0], minlength=len(loop_size))
        loop_face_rank = np.repeat(np.arange(len(fl_first)), face_loops_end - fl_first)
        face_has_hole = np.bincount(loop_face_rank, weights=area2 <= 0, minlength=len(fl_first)) > 0
        single = ~face_has_hole[loop_face_rank] & ~bad[face_cell[loop_of]]
        # otherwise, a one-loop face is a fan from a loop point that sees every edge
        # (every fan triangle counter-clockwise: the polygon is star-shaped from that point)
        apex = np.where(left, 0, -1)
        star = np.flatnonzero(single & ~left)
        if len(star):
            # apex candidates: CLIPPED_STAR_APEXES points spread evenly around the loop
            ls = loop_size[star]
            na = tol.CLIPPED_STAR_APEXES
            cand = (np.arange(na)[None, :] * ls[:, None]) // na                      # (S, na)
            lk = np.repeat(np.arange(len(star)), ls * na)                           # (loop, apex, edge)
            r = _ramp(ls * na)
            ka, ii = r // ls[lk], r % ls[lk]
            kk = cand[lk, ka]
            base = lstart[star][lk]
            pk, pi, pj = _rows(uv2, base + kk), _rows(uv2, base + ii), _rows(uv2, np.take(nxt1, base + ii))
            cr = (pi[:, 0] - pk[:, 0]) * (pj[:, 1] - pk[:, 1]) - (pi[:, 1] - pk[:, 1]) * (pj[:, 0] - pk[:, 0])
            adjacent = (ii == kk) | ((ii + 1) % ls[lk] == kk)
            fail = np.bincount(lk * na + ka, weights=~((cr > 0) | adjacent), minlength=len(star) * na).reshape(-1, na)
            good = fail == 0
            has = good.any(axis=1)
            apex[star[has]] = cand[has, np.argmax(good[has], axis=1)]
        fan_loop = single & (apex >= 0)
        tri_out, tri_out_face = [], []
        if fan_loop.any():
            ls = loop_size[fan_loop]
            # loop points rotated to start at the apex
            lrep = np.repeat(np.flatnonzero(fan_loop), ls)
            off = (_ramp(ls) + np.repeat(apex[fan_loop], ls)) % np.repeat(ls, ls)
            t, which = _fan_polygons(pid[lstart[lrep] + off], ls)
            tri_out.append(t)
            tri_out_face.append(loop_of[fan_loop][which])
        # the rest (faces with holes, loops seen whole from none of their points): triangulated
        rest = np.bincount(loop_face_rank, weights=~fan_loop, minlength=len(fl_first)) > 0
        rest &= ~bad[face_cell[loop_of[fl_first]]]
        if rest.any():
            got = _triangulate_faces(uv2, lstart, loop_size, loop_face_rank, rest, fan_loop, eps)
            if got is None:  # (the faces laid side by side did not come out apart: one call each)
                got = _triangulate_faces_one_by_one(uv2, lstart, loop_size, fl_first, face_loops_end, rest,
                                                    fan_loop, eps)
            t_idx, t_rank = got
            tri_out.append(np.take(pid, t_idx))
            tri_out_face.append(np.take(loop_of, np.take(fl_first, t_rank)))
        if tri_out:
            tri_parts.append(np.concatenate(tri_out))
            tri_face_parts.append(np.concatenate(tri_out_face))
    int_tri = np.concatenate(tri_parts).reshape(-1, 3)
    int_face = np.concatenate(tri_face_parts)
    int_cell = face_cell[int_face]
    int_plane = fplane[int_face]

    # ---- all triangles of all cells; exactness checks per cell
    tf, j = _fan(poly_size)
    tf0 = np.take(pt_start, tf)
    ext_tri = np.stack([np.take(pt_gid, tf0), np.take(pt_gid, tf0 + j), np.take(pt_gid, tf0 + j + 1)], axis=1)
    whole_tris = np.flatnonzero(whole)
    tri_all = np.concatenate([int_tri, ext_tri, _rows(F, whole_tris)])
    tcell = np.concatenate([int_cell, pair_cell[tf], corner_cell[whole_tris, 0]])
    tsrc = np.concatenate([np.full(len(int_tri), -1, np.int64), pair_tri[tf], whole_tris])
    tplane = np.concatenate([int_plane, np.full(len(ext_tri) + len(whole_tris), -1, np.int64)])
    # (a kept input corner exactly on a plane is not tagged: its cell fails the closure test)
    tcell, tsrc, tplane, gid, n_ids = _cell_point_ids(
        tri_all, tcell, tsrc, tplane, bad, len(int_tri), vert_cell, corner_base, tets)
    if len(tcell) == 0:
        return [], [], np.flatnonzero(bad)
    isl, tri_all, tcell, tsrc, tplane = _closed_islands(all_pts, corner_base, n_ids, gid, tcell, tsrc, tplane, bad)
    if isl is None:
        return [], [], np.flatnonzero(bad)
    comp_cell = tcell[isl.tstart]
    dust = tol.MIN_FRAGMENT_VOLUME_RELATIVE * prep.volume
    neg = isl.volume < -dust
    if neg.any():  # a cavity shell: the boolean path joins it to the island around it
        bad[comp_cell[neg]] = True
    keep = ~bad[comp_cell] & (isl.volume > dust)
    exterior = tsrc >= 0
    inv, verts = isl.inv, isl.verts
    uv_all = None
    if solid.has_uv:
        uv_all = np.zeros((len(verts), 2))
        int_tris = np.flatnonzero(~exterior)
        if len(int_tris):
            _corner_planar_uv(uv_all, verts, inv[int_tris], bis_normal[tplane[int_tris]])
        ext_tris = np.flatnonzero(exterior)
        if len(ext_tris):
            _surface_uv(uv_all, verts, inv[ext_tris], tsrc[ext_tris], solid.uv_barycentric)
    # source faces per island
    ext_at = np.flatnonzero(exterior)
    src_face = np.take(prep.face_index, np.take(tsrc, ext_at))
    has_src = np.flatnonzero(src_face >= 0)
    # keyed by (fragment, input face): input faces may outnumber the prepared ones (merged bodies)
    n_in = np.int64(max(int(prep.face_index.max()), 0) + 1)
    src_key = _unique_values(np.take(isl.rank, np.take(ext_at, has_src)) * n_in + np.take(src_face, has_src))
    src_pairs = np.stack([src_key // n_in, src_key % n_in], axis=1)
    sstart = np.searchsorted(src_pairs[:, 0], np.arange(len(isl.cells) + 1))
    frags, cell_of = [], []
    interior = ~exterior
    src_all = np.ascontiguousarray(src_pairs[:, 1], dtype=np.int64)
    vol = isl.volume.tolist()
    v0s, v1s = isl.vstart.tolist(), (isl.vstart + isl.vcount).tolist()
    t0s, t1s = isl.tstart.tolist(), (isl.tstart + isl.tcount).tolist()
    s0s, s1s = sstart[:-1].tolist(), sstart[1:].tolist()
    ccell = comp_cell.tolist()
    com = np.ascontiguousarray(isl.com)
    # (the triangles into their island's vertices, all islands at once)
    local = inv - np.take(isl.vstart, isl.rank)[:, None]
    for kk in np.flatnonzero(keep).tolist():
        v0, v1, t0, t1 = v0s[kk], v1s[kk], t0s[kk], t1s[kk]
        # the arrays already in make_fragment's output form; hull points built lazily as there
        frags.append(_trusted_fragment(
            verts[v0:v1], local[t0:t1], interior[t0:t1], None if uv_all is None else uv_all[v0:v1], None,
            src_all[s0s[kk]:s1s[kk]], vol[kk], com[kk].copy(), None, None))
        cell_of.append(ccell[kk])
    return frags, cell_of, np.flatnonzero(bad)

