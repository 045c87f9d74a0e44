"""Cut-face helpers of the non-convex clipping path (:mod:`fracture.volume.clipped`): directed
edges chained into loops, and the loops of many faces triangulated with one
``manifold3d.triangulate`` call."""
from __future__ import annotations

import manifold3d as m3
import numpy as np

from .vec import _ramp, _rows, _sort_order, _unique_values

__all__ = ["_loops", "_triangulate_faces", "_triangulate_faces_one_by_one"]


def _loops(edge_face: np.ndarray, edge_from: np.ndarray, edge_to: np.ndarray):
    """Chain directed edges (E,) of several faces into closed loops.

    Returns
    -------
    order : (E,) int64
        Edges in loop order, loops of one face consecutive, faces ascending.
    loop_size : (L,) int64
        Edge count of each loop (runs of ``order``).
    loop_face : (L,) int64
    bad_face : (B,) int64
        Faces whose edges do not chain (a point with several outgoing or incoming edges, or an
        edge with no successor); their edges are left out of ``order``.
    """
    ne = len(edge_face)
    if ne == 0:
        z = np.zeros(0, np.int64)
        return z, z, z, z
    big = np.int64(max(int(edge_from.max()), int(edge_to.max())) + 1)
    key = edge_face * big + edge_from
    ks, o = _sort_order(key)  # (keys repeat only in faces refused below: any order would do)
    dup = np.zeros(ne, bool)
    dup[1:] = ks[1:] == ks[:-1]
    dup[:-1] |= dup[1:]
    want = edge_face[o] * big + edge_to[o]
    j = np.minimum(np.searchsorted(ks, want), ne - 1)
    missing = ks[j] != want
    # (a point entered twice and left once makes another left but never entered: a path into a
    # cycle, not a loop)
    ids = np.arange(ne)
    twice = np.bincount(j, weights=~(dup | missing), minlength=ne) > 1
    bad_face = _unique_values(edge_face[o][dup | missing | twice])
    ok = ~np.isin(edge_face[o], bad_face)
    succ = np.where(ok, j, ids)                        # successor, in sorted positions
    # loop label: the smallest position on the cycle (pointer doubling; a loop is no longer than
    # its face's edge count, so log2 of the largest count rounds settle every label)
    doublings = int(np.ceil(np.log2(int(np.bincount(edge_face).max()) + 1))) + 1
    lab = ids
    s = succ.copy()
    for _ in range(doublings):
        lab = np.minimum(lab, np.take(lab, s))
        s = np.take(s, s)
    leaders = np.flatnonzero((lab == ids) & ok)
    size_all = np.bincount(lab[ok], minlength=ne)
    size = size_all[leaders]
    off_all = np.zeros(ne, np.int64)
    off_all[leaders] = np.cumsum(size) - size
    # place in the loop by list ranking: the cycle cut before its leader, each edge's distance
    # to the cut (pointer jumping, as many rounds)
    nxt = np.where(np.take(lab, succ) == succ, ids, succ)
    dist = (nxt != ids).astype(np.int64)
    for _ in range(doublings):
        dist = dist + np.take(dist, nxt)
        nxt = np.take(nxt, nxt)
    out = np.empty(int(size.sum()), np.int64)
    okp = np.flatnonzero(ok)
    lab_ok = np.take(lab, okp)
    out[np.take(off_all, lab_ok) + np.take(size_all, lab_ok) - 1 - np.take(dist, okp)] = okp
    return o[out], size, edge_face[o][leaders], bad_face


def _triangulate_faces(uv2, lstart, loop_size, loop_face_rank, rest, fan_loop, eps):
    """Triangulate the loops of several cut faces with one ``manifold3d.triangulate`` call.

    Each face's 2D loops (in its own frame, about its first point) are moved to a cell of a grid
    far apart from the others, so the polygons of different faces neither overlap nor come
    within ``eps``; the call then returns each face's triangulation.

    Parameters
    ----------
    uv2 : (P, 2) float64
        Loop points, loops as runs (``lstart``, ``loop_size``: (L,) int64).
    loop_face_rank : (L,) int64
        The face (rank among the faces, ascending with the loops) of each loop.
    rest : (G,) bool
        The faces to triangulate; of each, its loops not in ``fan_loop`` (L,) bool.
    eps : float
        ``manifold3d.triangulate``'s epsilon.

    Returns
    -------
    (t_idx, t_rank) or None
        ``t_idx`` (T, 3) int64: triangles over the points of ``uv2``; ``t_rank`` (T,) int64:
        the face rank of each. None when a triangle joins two faces.
    """
    tl = np.flatnonzero(np.take(rest, loop_face_rank) & ~fan_loop)
    ls = np.take(loop_size, tl)
    idx = np.repeat(np.take(lstart, tl), ls) + _ramp(ls)
    rank = np.repeat(np.take(loop_face_rank, tl), ls)
    pts = _rows(uv2, idx)
    # grid slot per face: every face's points lie within ``span`` of its origin
    span = float(np.abs(pts).max()) if len(pts) else 0.0
    pitch = 4.0 * span + 1e6 * eps
    slot = np.cumsum(rest) - 1
    n_rest = int(rest.sum())
    cols = int(np.ceil(np.sqrt(n_rest)))
    fs = np.take(slot, rank)
    pts = pts + np.stack([fs % cols, fs // cols], axis=1) * pitch
    ends = np.cumsum(ls).tolist()
    # (slices by hand: np.split costs a few microseconds a piece)
    t = np.asarray(m3.triangulate([pts[a:b] for a, b in zip([0] + ends[:-1], ends)], eps), np.int64).reshape(-1, 3)
    tr = np.take(rank, t)
    if not ((tr[:, 0] == tr[:, 1]) & (tr[:, 1] == tr[:, 2])).all():
        return None
    return np.take(idx, t), tr[:, 0]


def _triangulate_faces_one_by_one(uv2, lstart, loop_size, fl_first, face_loops_end, rest, fan_loop, eps):
    """:func:`_triangulate_faces` with one ``manifold3d.triangulate`` call per face (same
    arguments, plus each face's first loop and end ``fl_first``, ``face_loops_end`` (G,) int64)."""
    out_t, out_r = [np.zeros((0, 3), np.int64)], [np.zeros(0, np.int64)]
    for g in np.flatnonzero(rest).tolist():
        lps = [q for q in range(int(fl_first[g]), int(face_loops_end[g])) if not fan_loop[q]]
        idx = np.concatenate([np.arange(lstart[q], lstart[q] + loop_size[q]) for q in lps])
        bounds = np.cumsum([0] + [int(loop_size[q]) for q in lps]).tolist()
        pts2 = uv2[idx]
        t = np.asarray(m3.triangulate([pts2[a:b] for a, b in zip(bounds[:-1], bounds[1:])], eps), np.int64)
        if len(t):
            out_t.append(idx[t.reshape(-1, 3)])
            out_r.append(np.full(len(t), g, np.int64))
    return np.concatenate(out_t), np.concatenate(out_r)
