"""Convex polyhedra in polygon layout, shared by the two convex paths of the volume method.

Layout: points ``P`` (K, 3); faces are contiguous runs of ``size`` (F,)
corners ``cv`` into ``P`` (counter-clockwise seen from outside), each face of
cell ``fcell`` (F,) with a label ``flabel`` (F,) (the site across a bisector
face, ``-1 - g`` on solid plane ``g``), faces sorted by cell.

* :func:`_clip_polytopes`: clip many such polyhedra by half-spaces, all at
  once, one vectorised Sutherland-Hodgman round per step (the few-plane
  path's exact fallback for touching configurations);
* :func:`_fan_polygons`, :func:`_per_cell`: fan triangulation, then per-cell vertex
  sets, volumes and centres of mass in one pass;
* :func:`_convex_fragments`: one convex Fragment per cell.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .. import tolerances as tol
from ..finish import _trusted_fragment, cross3
from .vec import _unique_values

__all__ = ["_clip_polytopes", "_fan", "_fan_polygons", "_PerCell", "_per_cell", "_convex_fragments"]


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


def _open_cells(tri: np.ndarray, tcell: np.ndarray, n_points: int) -> np.ndarray:
    """Cells whose triangles are not closed by index (the exactness test of the clipping paths).

    A cell is closed when every directed edge of its triangles has its reverse exactly once and no
    triangle repeats a corner.

    Parameters
    ----------
    tri : (T, 3) int
        Triangles into a shared point array.
    tcell : (T,) int
        Each triangle's cell.
    n_points : int
        Length of the point array.

    Returns
    -------
    (K,) int
        The cells that fail, unique.
    """
    n = np.int64(n_points)
    ea = tri.reshape(-1)
    eb = tri[:, [1, 2, 0]].reshape(-1)
    ec = np.repeat(tcell, 3)
    fwd = np.sort((ec * n + ea) * n + eb)
    rev = np.sort((ec * n + eb) * n + ea)
    # The keys lead with the cell, so both sorts group by cell, and a closed cell has as many of either:
    # a mismatch stays within its own cell's range and names it.
    wrong = fwd != rev
    wrong[1:] |= fwd[1:] == fwd[:-1]
    return _unique_values(np.concatenate([(fwd[wrong] // n) // n, ec[ea == eb]]))


def _fan(size: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fan triangulation of polygons with ``size`` (P,) corners: for every triangle, its
    polygon (T,) and the corner offset ``j`` (T,) of the triangle (0, j, j + 1)."""
    ntri = size - 2
    poly = np.repeat(np.arange(len(size)), ntri)
    j = np.arange(int(ntri.sum())) - np.repeat(np.cumsum(ntri) - ntri, ntri) + 1
    return poly, j


def _fan_polygons(corners: np.ndarray, size: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fan triangulation of polygons stored back to back (runs of ``size`` (P,) entries of
    ``corners`` (C,)): the triangles (T, 3) of corner entries and the polygon of each (T,)."""
    poly, j = _fan(size)
    base = (np.cumsum(size) - size)[poly]
    return np.stack([corners[base], corners[base + j], corners[base + j + 1]], axis=1), poly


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
        verts = np.take(points, ukey % n, axis=0)  # (take: faster than fancy row gathers)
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
    ref = np.take(verts, vstart, axis=0)
    tv = np.take(verts, inv, axis=0) - np.take(ref, rank, axis=0)[:, None, :]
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


def _convex_fragments(cellv: "_PerCell", exterior, uv_all, src_pairs, hulls, solid_volume):
    """One convex Fragment per cell of ``cellv`` (dust dropped); returns (fragments, cell ids).

    ``exterior`` (T,) flags the triangles on the input surface, ``uv_all`` (U, 2) (or None) are
    the UVs of ``cellv.verts``, ``src_pairs`` (K, 2) the sorted (fragment rank, input face) pairs,
    ``hulls`` the collider points per cell.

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
    sstart = np.searchsorted(src_pairs[:, 0], np.arange(len(cellv.cells) + 1))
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

