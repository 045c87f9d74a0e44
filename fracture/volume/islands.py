"""Closure and islands of the clipping path's cells (:mod:`fracture.volume.clipped`), by
(cell, point) ids numbered without a sort."""
from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from .polytopes import _per_cell
from .vec import _rows, _stable_order

__all__ = ["_cell_point_ids", "_closed_islands"]

#: the corner after each triangle corner
_NEXT3 = np.array([1, 2, 0], np.int64)


def _cell_point_ids(tri, tcell, tsrc, tplane, bad, n_int, vert_cell, corner_base, tets):
    """Number every (cell, point) of the cells' triangles without a sort, dropping the bad cells.

    Points of ``all_pts`` (input vertices, then the cells' new points, then the tetrahedra's
    circumcentres from ``corner_base``) are shared between cells only as input vertices and
    corners: a new point is made per cell; an input vertex belongs to the cell of its nearest seed
    (``vert_cell``), where its triangles put it (a use by another cell, a vertex within rounding of
    a bisector, leaves that cell to the booleans: ``bad`` is updated); a corner (tetrahedron ``t``)
    is shared by the four cells of its sites, told apart by the cell's place ``k`` in ``tets[t]``.
    The id of a (cell, point) is then the point for the first two kinds and
    ``corner_base + 4 t + k`` for corners: one id per (cell, point), ``corner_base + 4 T`` in all.

    ``tri`` (T, 3) int64 point ids, ``tcell``, ``tsrc``, ``tplane`` (T,): the triangles (the first
    ``n_int`` interior: the only ones with corners; the others the only ones with input vertices).

    Returns ``tcell, tsrc, tplane, gid`` (T', 3) int64 of the triangles of the cells not bad, and
    the id count.
    """
    nV = np.int64(len(vert_cell))
    flat = tri.reshape(-1).copy()
    m = 3 * int(n_int)
    ic = flat[:m]
    isc = np.flatnonzero(ic >= corner_base)
    if len(isc):
        t = np.take(ic, isc) - corner_base
        cc = np.take(tcell, isc // 3)
        A = _rows(tets, t)
        eq = A == cc[:, None]
        k = np.argmax(eq, axis=1)
        okc = np.take_along_axis(eq, k[:, None], axis=1)[:, 0]
        if not okc.all():
            bad[cc[~okc]] = True
        flat[isc] = corner_base + 4 * t + k
    ev = flat[m:]
    isv = np.flatnonzero(ev < nV)
    if len(isv):
        cv = np.take(tcell, (isv + m) // 3)
        wrong = np.take(vert_cell, np.take(ev, isv)) != cv
        if wrong.any():
            bad[cv[wrong]] = True
    gid = flat.reshape(-1, 3)
    keep_t = ~np.take(bad, tcell)
    if not keep_t.all():
        sel = np.flatnonzero(keep_t)
        tcell, tsrc, tplane, gid = np.take(tcell, sel), np.take(tsrc, sel), np.take(tplane, sel), _rows(gid, sel)
    return tcell, tsrc, tplane, gid, corner_base + 4 * np.int64(len(tets))


def _closed_islands(all_pts, corner_base, n_ids, gid, tcell, tsrc, tplane, bad):
    """The closure test and the islands of the cells' triangles, by (cell, point) ids.

    ``gid`` (T, 3) int64: the triangles over the ids of :func:`_cell_point_ids` (``n_ids`` of
    them, one cell each). A cell is closed when every directed edge of its triangles has its
    reverse exactly once and no triangle repeats a corner: keyed by the undirected edge, its
    direction the lowest bit, one sort puts each edge of a closed cell as (forward, reverse) side by
    side; any other run names its cell (``bad`` is updated). The sorted keys, one per edge, are the
    rows of the vertex graph (no other sort) whose connected components are the islands.

    Returns ``(isl, tri, tcell, tsrc, tplane)`` with ``isl`` (:func:`_per_cell`, one entry per
    island, ``tri`` into ``isl.verts``, triangles sorted by island), or ``(None, ...)`` when no
    triangle is left.
    """
    a = gid.reshape(-1)
    b = np.take(gid, _NEXT3, axis=1).reshape(-1)
    n_ids = np.int64(n_ids)
    bits = np.int64(max(int(n_ids - 1).bit_length(), 1))           # (an id pair fits: n_ids < 2^31)
    s = np.sort((((np.minimum(a, b) << bits) | np.maximum(a, b)) << 1) | (a > b))
    n = len(s)
    inc = s[1:] == s[:-1] + 1
    dup = s[1:] == s[:-1]
    odd = (s & 1).astype(bool)
    good = np.zeros(n, bool)
    # forward: its reverse next, no equal one before; reverse: its forward before, no equal one next
    good[:-1] = ~odd[:-1] & inc
    good[1:] &= ~dup
    gr = np.zeros(n, bool)
    gr[1:] = odd[1:] & inc
    gr[:-1] &= ~dup
    good |= gr
    if not good.all():
        owner = np.empty(n_ids, np.int64)
        owner[a] = np.repeat(tcell, 3)
        bad[np.take(owner, s[~good] >> (bits + 1))] = True
        keep_t = ~np.take(bad, tcell)
        sel = np.flatnonzero(keep_t)
        tcell, tsrc, tplane, gid = np.take(tcell, sel), np.take(tsrc, sel), np.take(tplane, sel), _rows(gid, sel)
        s = s[~np.take(bad, np.take(owner, s >> (bits + 1)))]
        a = gid.reshape(-1)
    if len(tcell) == 0:
        return None, None, tcell, tsrc, tplane
    mark = np.zeros(n_ids, bool)
    mark[a] = True
    used = np.flatnonzero(mark)
    nu = len(used)
    lut = np.empty(n_ids, np.int64)
    lut[used] = np.arange(nu)
    inv = np.take(lut, gid)
    # (every edge once: the forward keys, rows ascending as the ids do)
    e = s[0::2] >> 1
    row, col = np.take(lut, e >> bits), np.take(lut, e & ((1 << bits) - 1))
    indptr = np.zeros(nu + 1, np.int64)
    np.cumsum(np.bincount(row, minlength=nu), out=indptr[1:])
    g = csr_matrix((np.ones(len(col)), col, indptr), shape=(nu, nu))
    _, vlabel = connected_components(g, directed=False)
    vorder = _stable_order(vlabel)
    pos = np.empty(nu, np.int64)
    pos[vorder] = np.arange(nu)
    tcomp = np.take(vlabel, inv[:, 0])
    o = _stable_order(tcomp)
    tri = np.take(pos, _rows(inv, o))
    tcell, tsrc, tplane, tcomp = np.take(tcell, o), np.take(tsrc, o), np.take(tplane, o), np.take(tcomp, o)
    ids = np.take(used, vorder)
    pts = _rows(all_pts, np.where(ids < corner_base, ids, corner_base + (ids - corner_base) // 4))
    return _per_cell(pts, tri, tcomp, owner=np.take(vlabel, vorder)), tri, tcell, tsrc, tplane
