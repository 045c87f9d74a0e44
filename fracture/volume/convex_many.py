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
from .polytopes import _convex_fragments, _fan, _fan_polygons, _per_cell
from .solid import _Solid
from .vec import _corner_planar_uv, _ramp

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
    reach = solid.edge_max + eps_corner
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
    eplane = np.repeat(indptr[ecell], cnt) + _ramp(cnt)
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
    it, tf = _fan_polygons(ring, rsize)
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
    uv_all = None
    if solid.has_uv:
        uv_all = np.zeros((len(verts), 2))
        itr = np.flatnonzero(~exterior)
        if len(itr):
            _corner_planar_uv(uv_all, verts, inv[itr], pn_all[tplane[itr]])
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
    gp = ukey % NP
    keepv = gp >= nV
    near = np.zeros(len(V) + 1, bool)
    near[F[mixed].reshape(-1)] = True
    near[solid.support_ids] = True
    keepv[~keepv] = near[gp[~keepv]]
    ccount = np.bincount(np.repeat(np.arange(len(cells_out)), vcount)[keepv], minlength=len(cells_out))
    if (ccount == 0).any():
        hulls = support_points_batch(verts, np.r_[vst, len(verts)])
    else:
        hulls = support_points_batch(verts[keepv], np.r_[0, np.cumsum(ccount)])
    return _convex_fragments(cellv, exterior, uv_all, sp, hulls, prep.volume)

