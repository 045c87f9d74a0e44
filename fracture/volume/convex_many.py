"""The volume method's convex many-plane path: input triangles clipped to the cells, no booleans.

A convex solid the few-plane path does not take (more planes or faces;
convexity from a local test at every edge of the one-body mesh,
:func:`fracture.volume.convexity._convex_many`, cached with the solid) is
fractured by :func:`_fracture_convex_many`: a triangle whose corners all lie
in one cell (nearest seed) is kept whole; every other triangle is clipped by
the planes of each cell it can reach (its corners' cells, their neighbours
within the longest edge, then the cell across every plane such a pair
violates, until no pair is new; Sutherland-Hodgman, vectorised over
(triangle, cell) pairs, crossings computed from the lexicographically smaller
end so triangles sharing an edge share the crossing's bits). The exterior
faces are therefore pieces of the input triangles themselves (exact area,
exact ``source_faces``, UVs by barycentric interpolation in their triangle).
Each interior face (cell face ∩ solid, convex) is the clipped polygons'
crossing points on that bisector plus the cell corners inside the solid on
it, ordered by angle. Every fragment is checked to be closed by index (each
directed edge has its reverse once) and the volumes to sum to the solid's;
otherwise the path declines (returns None) and the boolean path runs.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .. import tolerances as tol
from ..finish import cross3, support_points_batch
from ..voronoi import VoronoiCells
from .polytopes import _convex_fragments, _fan, _fan_polygons, _open_cells, _per_cell
from .solid import _Solid
from .vec import _corner_planar_uv, _ramp, _surface_uv, _unique_cell_points, _unique_values, _used

__all__ = ["_fracture_convex_many"]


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


def _candidate_pairs(solid: _Solid, cells: VoronoiCells, vert_cell: np.ndarray, mixed: np.ndarray):
    """The (cell, triangle) pairs to clip, and the planes each pair's triangle violates.

    Parameters
    ----------
    vert_cell : (V,) int64
        Nearest seed of every prepared vertex.
    mixed : (M,) int64
        The triangles whose corners are not all in one cell.

    Returns
    -------
    (pair_cell (K,), pair_tri (K,), vrow (R,), vplane (R,)) int64, or None
        Pairs sorted by cell, then triangle; violation ``r`` is pair ``vrow[r]`` crossing the
        cell's bisector plane ``vplane[r]`` (CSR position in ``cells.indices``), sorted by pair,
        then plane. None when the search does not settle (the caller declines).
    """
    prep = solid.prep
    V, F = prep.vertices, prep.faces
    n = len(cells.seeds)
    eps_corner = tol.CONVEX_PLANE_RELATIVE * prep.diagonal
    bis_normal, bis_offset = cells.all_planes()
    indptr, indices = cells.indptr, cells.indices
    cell_nplanes = np.diff(indptr)
    # candidate (triangle, cell) pairs. Per vertex of a mixed triangle: its owner, and each
    # neighbour k of the owner whose side of their bisector comes within the longest edge of
    # the mesh of the vertex (every point of a triangle at the vertex is that close)
    reach = solid.edge_max + eps_corner
    mixed_tris = F[mixed]
    mixed_verts = _used(mixed_tris, len(V))
    mixed_cell = vert_cell[mixed_verts]
    cnt = cell_nplanes[mixed_cell]
    pair_vert = np.repeat(np.arange(len(mixed_verts)), cnt)
    pair_plane = np.repeat(indptr[mixed_cell], cnt) + _ramp(cnt)
    within = _plane_dist(V[mixed_verts[pair_vert]], bis_normal[pair_plane], bis_offset[pair_plane]) >= -reach
    cand_vert = np.concatenate([np.arange(len(mixed_verts)), pair_vert[within]])
    cand_cell = np.concatenate([mixed_cell, indices[pair_plane[within]]])
    by_vert = np.argsort(cand_vert, kind="stable")
    cand_cell = cand_cell[by_vert]
    cand_ptr = np.searchsorted(cand_vert[by_vert], np.arange(len(mixed_verts) + 1))
    corner_slot = np.searchsorted(mixed_verts, mixed_tris)
    pair_keys = []
    for k in range(3):
        cnt = cand_ptr[corner_slot[:, k] + 1] - cand_ptr[corner_slot[:, k]]
        pair_keys.append(cand_cell[np.repeat(cand_ptr[corner_slot[:, k]], cnt) + _ramp(cnt)] * np.int64(len(F)) + np.repeat(mixed, cnt))
    first_pairs = _unique_values(np.concatenate(pair_keys))
    nF = np.int64(len(F))
    nV = np.int64(len(V))

    def sides(pair_cell, pair_tri):
        """Pairs that surely miss (all corners outside one plane) and the planes each pair violates."""
        corner_key = pair_cell[:, None] * nV + F[pair_tri]
        ucorner, corner_of = np.unique(corner_key, return_inverse=True)
        corner_of = corner_of.reshape(-1, 3)
        ucell, uvert = ucorner // nV, ucorner % nV
        cnt = cell_nplanes[ucell]
        rstart = np.cumsum(cnt) - cnt
        urow = np.repeat(np.arange(len(ucorner)), cnt)
        uplane = np.repeat(indptr[ucell], cnt) + _ramp(cnt)
        outside = _plane_dist(V[uvert[urow]], bis_normal[uplane], bis_offset[uplane]) > 0
        cnt = cell_nplanes[pair_cell]
        prow = np.repeat(np.arange(len(pair_cell)), cnt)
        j = _ramp(cnt)
        plane_idx = indptr[pair_cell][prow] + j
        out0, out1, out2 = (outside[rstart[corner_of[prow, k]] + j] for k in range(3))
        miss = np.zeros(len(pair_cell), bool)
        miss[prow[out0 & out1 & out2]] = True
        viol = (out0 | out1 | out2) & ~miss[prow]
        return ~miss, prow[viol], plane_idx[viol]

    # a triangle that meets cell k and crosses its plane towards site j may meet cell j too:
    # add such pairs until none is new (big triangles span cells that own none of their corners)
    seen, batch = first_pairs, first_pairs
    kept_pairs, viol_pairs, viol_planes = [], [], []
    for _ in range(n + 1):
        bcell, btri = batch // nF, batch % nF
        kept, vrow, vplane = sides(bcell, btri)
        kept_pairs.append(batch[kept])
        viol_pairs.append(batch[vrow])
        viol_planes.append(vplane)
        new_pairs = _unique_values(indices[vplane] * nF + btri[vrow])
        new_pairs = new_pairs[~np.isin(new_pairs, seen)]
        if len(new_pairs) == 0:
            break
        seen = np.union1d(seen, new_pairs)
        batch = new_pairs
    else:
        return None
    sorted_pairs = np.concatenate(kept_pairs)
    by_key = np.argsort(sorted_pairs, kind="stable")
    sorted_pairs = sorted_pairs[by_key]
    pair_cell, pair_tri = sorted_pairs // nF, sorted_pairs % nF    # sorted by cell, then triangle
    viol_key, vplane = np.concatenate(viol_pairs), np.concatenate(viol_planes)
    vrow = np.searchsorted(sorted_pairs, viol_key)
    by_viol = np.lexsort((vplane, vrow))
    vrow, vplane = vrow[by_viol], vplane[by_viol]
    return pair_cell, pair_tri, vrow, vplane


def _clip_pairs(V, F, pair_tri, vrow, vplane, bis_normal, bis_offset):
    """Clip each pair's triangle by the planes it violates (Sutherland-Hodgman, all pairs at once).

    Returns
    -------
    poly : (K, W, 3) float64
        Polygon points per pair (the first ``poly_size`` columns), counter-clockwise like the triangle.
    poly_vid : (K, W) int64
        Input vertex index of each point, -1 for a crossing.
    poly_size : (K,) int64
        Point count per polygon (below 3: nothing of the triangle is in the cell).
    """
    n_pairs = len(pair_tri)
    n_viol = np.bincount(vrow, minlength=n_pairs)
    width = 3 + (int(n_viol.max()) if n_pairs else 0)
    poly = np.zeros((n_pairs, width, 3))
    poly_vid = np.full((n_pairs, width), -1, np.int64)
    poly[:, :3] = V[F[pair_tri]]
    poly_vid[:, :3] = F[pair_tri]
    poly_size = np.full(n_pairs, 3, np.int64)
    viol_start = np.cumsum(n_viol) - n_viol
    cols = np.arange(width)
    for r in range(int(n_viol.max()) if n_pairs else 0):
        sel = np.flatnonzero(n_viol > r)
        plane = vplane[viol_start[sel] + r]
        ring_size = poly_size[sel]
        # only the columns in use this round (a polygon grows by at most one point a plane)
        w_in = int(ring_size.max())
        ring_pts = poly[sel, :w_in]
        ring_vid = poly_vid[sel, :w_in]
        c_in = cols[:w_in]
        dist = _plane_dist(ring_pts, bis_normal[plane][:, None, :], bis_offset[plane][:, None])
        valid = c_in[None, :] < ring_size[:, None]
        next_col = np.where(c_in[None, :] + 1 < ring_size[:, None], c_in[None, :] + 1, 0)
        dist_next = np.take_along_axis(dist, next_col, axis=1)
        keep_pt = valid & (dist <= 0)
        crossing = valid & (((dist < 0) & (dist_next > 0)) | ((dist > 0) & (dist_next < 0)))
        flags = np.stack([keep_pt, crossing], axis=2).reshape(len(sel), 2 * w_in)
        slot = np.cumsum(flags, axis=1) - 1
        new_size = flags.sum(axis=1)
        w_out = min(width, max(w_in, int(new_size.max())))
        out_pts = np.zeros((len(sel), w_out, 3))
        out_vid = np.full((len(sel), w_out), -1, np.int64)
        rs, js = np.nonzero(keep_pt)
        out_pts[rs, slot[rs, 2 * js]] = ring_pts[rs, js]
        out_vid[rs, slot[rs, 2 * js]] = ring_vid[rs, js]
        rs, js = np.nonzero(crossing)
        jn = next_col[rs, js]
        out_pts[rs, slot[rs, 2 * js + 1]] = _lerp_canonical(ring_pts[rs, js], ring_pts[rs, jn], dist[rs, js], dist[rs, jn])
        poly[sel, :w_out], poly_vid[sel, :w_out], poly_size[sel] = out_pts, out_vid, new_size
    return poly, poly_vid, poly_size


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
    prep = solid.prep
    V, F = prep.vertices, prep.faces
    n = len(cells.seeds)
    seeds = cells.seeds
    diag = prep.diagonal
    eps_on = tol.CONVEX_ON_PLANE_RELATIVE * diag
    eps_corner = tol.CONVEX_PLANE_RELATIVE * diag
    nV = np.int64(len(V))
    bis_normal, bis_offset = cells.all_planes()
    indptr = cells.indptr
    cell_nplanes = np.diff(indptr)
    vert_cell = cKDTree(seeds).query(V)[1].astype(np.int64)
    corner_cell = vert_cell[F]                                     # (F, 3)
    whole = (corner_cell[:, 0] == corner_cell[:, 1]) & (corner_cell[:, 1] == corner_cell[:, 2])
    mixed = np.flatnonzero(~whole)
    got = _candidate_pairs(solid, cells, vert_cell, mixed)
    if got is None:
        return None
    pair_cell, pair_tri, vrow, vplane = got
    poly, poly_vid, poly_size = _clip_pairs(V, F, pair_tri, vrow, vplane, bis_normal, bis_offset)
    cols = np.arange(poly.shape[1])
    ok = poly_size >= 3
    pair_cell, pair_tri, poly, poly_vid, poly_size = pair_cell[ok], pair_tri[ok], poly[ok], poly_vid[ok], poly_size[ok]
    # ---- vertex ids: input vertices by index, new points by (cell, exact coordinates)
    valid = cols[None, :] < poly_size[:, None]
    pt_cell = np.broadcast_to(pair_cell[:, None], poly_vid.shape)[valid]
    pt_vid = poly_vid[valid]
    pt_xyz = poly[valid]
    is_new = pt_vid < 0
    new_key = np.concatenate([pt_cell[is_new, None].astype(np.float64), pt_xyz[is_new]], axis=1)
    new_pts, uinv = _unique_cell_points(new_key)
    pt_gid = np.empty(len(pt_vid), np.int64)                       # global point id: V + new index
    pt_gid[~is_new] = pt_vid[~is_new]
    pt_gid[is_new] = nV + uinv
    all_pts = np.vstack([V, new_pts[:, 1:]])
    # cell corners inside the solid
    tets, cc = cells.tets[cells.tet_ok], cells.centres[cells.tet_ok]
    in_box = np.isfinite(cc).all(axis=1) & (tets < n).any(axis=1) & (cc > solid.lo).all(axis=1) & (cc < solid.hi).all(axis=1)
    corner_tets = np.flatnonzero(in_box)
    corner_tets = corner_tets[solid.grid.contains(cc[corner_tets])]
    corner_sites = tets[corner_tets].reshape(-1)
    real = corner_sites < n
    cvert_cell = corner_sites[real]
    cvert_pts = cc[np.repeat(corner_tets, 4)[real]]
    cvert_id = len(all_pts) + np.arange(len(cvert_pts))
    all_pts = np.vstack([all_pts, cvert_pts])
    # ---- interior faces: points on each bisector of each cell
    # candidates: new points (with their cell) and corners; an input vertex lies on a bisector
    # only by coincidence (the closure check below then fails and the manifold path runs)
    on_cell = np.concatenate([pt_cell[is_new], cvert_cell])
    on_pt = np.concatenate([pt_gid[is_new], cvert_id])
    on_key = _unique_values(on_cell * np.int64(len(all_pts)) + on_pt)
    on_cell, on_pt = on_key // len(all_pts), on_key % len(all_pts)
    is_cvert = on_pt >= cvert_id[0] if len(cvert_id) else np.zeros(len(on_pt), bool)
    cnt = cell_nplanes[on_cell]
    on_row = np.repeat(np.arange(len(on_pt)), cnt)
    on_plane = np.repeat(indptr[on_cell], cnt) + _ramp(cnt)
    plane_gap = np.abs(_plane_dist(all_pts[on_pt[on_row]], bis_normal[on_plane], bis_offset[on_plane]))
    on = plane_gap <= np.where(is_cvert[on_row], eps_corner, eps_on)
    on_row, on_plane = on_row[on], on_plane[on]
    # order the points of each (cell, plane) group by angle around their mean
    o = np.argsort(on_plane, kind="stable")
    on_row, on_plane = on_row[o], on_plane[o]
    gstart = np.flatnonzero(np.r_[True, on_plane[1:] != on_plane[:-1]])
    gsize = np.diff(np.r_[gstart, len(on_plane)])
    grp = np.repeat(np.arange(len(gstart)), gsize)
    pts = all_pts[on_pt[on_row]]
    cen = np.zeros((len(gstart), 3))
    np.add.at(cen, grp, pts)
    cen /= gsize[:, None]
    nrm = bis_normal[on_plane[gstart]]
    helper = np.where(np.abs(nrm[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    ua = cross3(nrm, helper)
    ua /= np.linalg.norm(ua, axis=1, keepdims=True)
    wa = cross3(nrm, ua)
    rel = pts - cen[grp]
    ang = np.arctan2(np.einsum("ij,ij->i", rel, wa[grp]), np.einsum("ij,ij->i", rel, ua[grp]))
    o = np.lexsort((ang, grp))
    on_row, grp = on_row[o], grp[o]
    big = gsize >= 3
    sel = big[grp]
    ring = on_pt[on_row[sel]]
    rsize = gsize[big]
    rcell = on_cell[on_row[gstart[big]]]                           # groups keep their positions after the sort
    rplane = on_plane[gstart[big]]
    # ---- triangles: interior fans, exterior fans, whole triangles
    int_tri, tf = _fan_polygons(ring, rsize)
    int_cell = rcell[tf]
    int_plane = rplane[tf]
    poly_gid = np.full(poly_vid.shape, -1, np.int64)
    poly_gid[valid] = pt_gid
    tf, j = _fan(poly_size)
    ext_tri = np.stack([poly_gid[tf, 0], poly_gid[tf, j], poly_gid[tf, j + 1]], axis=1)
    ext_cell, ext_src = pair_cell[tf], pair_tri[tf]
    whole_tris = np.flatnonzero(whole)
    tri_all = np.concatenate([int_tri, ext_tri, F[whole_tris]])
    tcell = np.concatenate([int_cell, ext_cell, corner_cell[whole_tris, 0]])
    tsrc = np.concatenate([np.full(len(int_tri), -1, np.int64), ext_src, whole_tris])
    tplane = np.concatenate([int_plane, np.full(len(ext_tri) + len(whole_tris), -1, np.int64)])
    o = np.argsort(tcell, kind="stable")
    tri_all, tcell, tsrc, tplane = tri_all[o], tcell[o], tsrc[o], tplane[o]
    exterior = tsrc >= 0
    n_all = np.int64(len(all_pts))
    if len(tri_all) == 0 or len(_open_cells(tri_all, tcell, n_all)):     # closed by index, cell by cell
        return None
    cellv = _per_cell(all_pts, tri_all, tcell)
    if abs(cellv.volume.sum() - prep.volume) > 10 * tol.VOLUME_RELATIVE * prep.volume or (cellv.volume < 0).any():
        return None
    ukey, inv, verts, cells_out, cell_vstart, vcount = cellv.ukey, cellv.inv, cellv.verts, cellv.cells, cellv.vstart, cellv.vcount
    rank = cellv.rank
    # source faces (input face index) per fragment
    src_pairs = np.stack([rank[exterior], prep.face_index[tsrc[exterior]]], axis=1)
    src_pairs = src_pairs[src_pairs[:, 1] >= 0]
    # keyed by (fragment, input face): input faces may outnumber the prepared ones
    n_in = np.int64(max(int(prep.face_index.max()), 0) + 1)
    src_pairs = src_pairs[np.unique(src_pairs[:, 0] * n_in + src_pairs[:, 1], return_index=True)[1]]
    uv_all = None
    if solid.has_uv:
        uv_all = np.zeros((len(verts), 2))
        int_tris = np.flatnonzero(~exterior)
        if len(int_tris):
            _corner_planar_uv(uv_all, verts, inv[int_tris], bis_normal[tplane[int_tris]])
        ext_tris = np.flatnonzero(exterior)
        if len(ext_tris):
            _surface_uv(uv_all, verts, inv[ext_tris], tsrc[ext_tris], solid.uv_barycentric)
    # collider points: support points along the Fibonacci directions. An input vertex none of whose
    # triangles was clipped has the solid's own neighbourhood in the fragment, so (convex solid) it
    # is extreme in a direction only if it is the whole solid's support point there: the search
    # skips the other such vertices (same maxima, far fewer points)
    vert_gid = ukey % n_all
    keep_vert = vert_gid >= nV
    may_extreme = np.zeros(len(V) + 1, bool)
    may_extreme[F[mixed].reshape(-1)] = True
    may_extreme[solid.support_ids] = True
    keep_vert[~keep_vert] = may_extreme[vert_gid[~keep_vert]]
    kept_count = np.bincount(np.repeat(np.arange(len(cells_out)), vcount)[keep_vert], minlength=len(cells_out))
    if (kept_count == 0).any():
        hulls = support_points_batch(verts, np.r_[cell_vstart, len(verts)])
    else:
        hulls = support_points_batch(verts[keep_vert], np.r_[0, np.cumsum(kept_count)])
    return _convex_fragments(cellv, exterior, uv_all, src_pairs, hulls, prep.volume)

