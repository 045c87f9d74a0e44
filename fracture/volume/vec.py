"""Small vectorised helpers shared by the volume method's modules."""
from __future__ import annotations

import numpy as np

from ..voronoi import _sort_order  # noqa: F401  (one integer sort for the whole library; re-exported here)


def _dots(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, M) dot products of rows of ``a`` (N, 3) and ``b`` (M, 3).

    ``einsum`` rather than ``a @ b.T``: for these small, skinny products a
    threaded BLAS call costs more than the product on a busy machine.
    """
    return np.einsum("ij,kj->ik", a, b)


def _rows(a: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``a[idx]`` for an (N, ...) array and integer indices (any shape): ``np.take`` along axis 0,
    several times faster than fancy indexing for row gathers in this numpy (2.4)."""
    return np.take(a, idx, axis=0)


def _unique_values(a: np.ndarray) -> np.ndarray:
    """Sorted distinct values of a 1-D array (``np.unique(a)``): a sort and a mask, several times
    faster than numpy 2.4's hash-based ``np.unique`` without ``return_*`` (10x on 10^5 int64 keys)."""
    s = np.sort(a.reshape(-1))
    keep = np.empty(len(s), bool)
    keep[:1] = True
    np.not_equal(s[1:], s[:-1], out=keep[1:])
    return s[keep]



def _unique_inverse(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(a, return_inverse=True)`` for integer keys (any shape; the inverse flat): one
    sort (:func:`_sort_order`), a mask and a cumulative sum, without numpy's general set-up."""
    a = a.reshape(-1)
    s, o = _sort_order(a)
    first = np.empty(len(s), bool)
    first[:1] = True
    np.not_equal(s[1:], s[:-1], out=first[1:])
    inv = np.empty(len(a), np.int64)
    inv[o] = np.cumsum(first) - 1
    return s[first], inv


#: odd 64-bit multipliers of the row hash in :func:`_unique_cell_points`
_HASH = np.array([0x9E3779B97F4A7C15, 0xC2B2AE3D27D4EB4F, 0x165667B19E3779F9], np.uint64)


def _unique_cell_points(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distinct rows of ``rows`` (N, 4) float64 (a cell id, then x y z), compared by their exact bits,
    and the inverse (N,) int64: ``np.unique`` over 32-byte void keys, from one argsort of an int64
    key (the cell in the high bits, a hash of the coordinates' bits below) instead of a byte-string
    sort (about 4x faster at 10^4 rows). Equal keys of different rows (a hash collision) are
    detected, and then the void-key ``np.unique`` runs instead. The order of the distinct rows is
    unspecified (neither is numeric; callers use the inverse).
    """
    n = len(rows)
    b = np.ascontiguousarray(rows).view(np.uint64)
    h = b[:, 1] * _HASH[0] + b[:, 2] * _HASH[1] + b[:, 3] * _HASH[2]       # (wraps: a hash)
    # the cell in the high bits, the hash's top bits, the row index in the low bits: one np.sort
    # (:func:`_sort_order`) gives the order; equal (cell, hash) keys are checked below
    cell = rows[:, 0].astype(np.int64) if n else np.zeros(0, np.int64)
    nb = max(int(n - 1).bit_length(), 1)
    cb = max(int(cell.max()).bit_length(), 1) if n else 1
    hb = 63 - nb - cb
    if n == 0 or hb < 24 or int(cell.min()) < 0:
        key = (cell.astype(np.uint64) << np.uint64(40)) | (h >> np.uint64(24))
        o = np.argsort(key)
        ks = key[o]
    else:
        key = (cell.astype(np.uint64) << np.uint64(hb)) | (h >> np.uint64(64 - hb))
        s = np.sort((key << np.uint64(nb)) | np.arange(n, dtype=np.uint64))
        o = (s & np.uint64((1 << nb) - 1)).astype(np.int64)
        ks = s >> np.uint64(nb)
    bs = np.take(b, o, axis=0)
    first = np.empty(n, bool)
    first[:1] = True
    np.not_equal(ks[1:], ks[:-1], out=first[1:])
    same = np.flatnonzero(~first[1:])
    if len(same) and (bs[same + 1] != bs[same]).any():
        vk = np.ascontiguousarray(rows).view(np.dtype((np.void, 32))).reshape(-1)
        u, inv = np.unique(vk, return_inverse=True)
        return np.ascontiguousarray(u).view(np.float64).reshape(-1, 4), inv.reshape(-1)
    inv = np.empty(n, np.int64)
    inv[o] = np.cumsum(first) - 1
    return rows[o[first]], inv


def _stable_order(labels: np.ndarray) -> np.ndarray:
    """``np.argsort(labels, kind="stable")`` for non-negative integer labels (N,): through uint16
    when they fit, where numpy sorts by radix (3-4x faster than its int32/int64 timsort)."""
    if len(labels) and int(labels.max()) < (1 << 16) and int(labels.min()) >= 0:
        return np.argsort(labels.astype(np.uint16), kind="stable")
    return np.argsort(labels, kind="stable")


def _used(idx: np.ndarray, n: int) -> np.ndarray:
    """Sorted distinct entries of ``idx`` (any shape, values in ``[0, n)``), by marking."""
    mark = np.zeros(n, bool)
    mark[idx.reshape(-1)] = True
    return np.flatnonzero(mark)


def _ramp(cnt: np.ndarray) -> np.ndarray:
    """0, 1, ..., cnt[0] - 1, 0, 1, ..., cnt[1] - 1, ... (int64)."""
    return np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)


def _corner_planar_uv(uv: np.ndarray, verts: np.ndarray, tris: np.ndarray, normals: np.ndarray) -> None:
    """Write planar UVs (:func:`fracture.finish.planar_uv`) of the corners of triangles ``tris``
    (T, 3) into ``uv`` (V, 2), each corner projected by its triangle's normal ``normals`` (T, 3)
    (a vertex shared by several such triangles gets the last one's)."""
    # planar_uv's choice (the axis plane most perpendicular to the normal: |n_y| largest -> (x, z),
    # |n_x| -> (z, y), else (x, y)) made once per triangle, and the coordinates copied as it copies them
    corner = tris.reshape(-1)
    ax = np.repeat(np.argmax(np.abs(normals), axis=1), 3)
    cu = np.where(ax == 0, 2, 0)
    cv = np.where(ax == 1, 2, 1)
    flat = np.take(verts, corner, axis=0).reshape(-1)
    base = 3 * np.arange(len(corner))
    uv[corner, 0] = np.take(flat, base + cu)
    uv[corner, 1] = np.take(flat, base + cv)


def _surface_uv(uv: np.ndarray, verts: np.ndarray, tris: np.ndarray, src: np.ndarray, table: np.ndarray) -> None:
    """Write the input UVs of the corners of triangles ``tris`` (T, 3) (into ``verts``) lying on
    input triangles ``src`` (T,) into ``uv`` (V, 2): barycentric in the source triangle, from its
    row of ``table`` (:attr:`fracture.volume.solid._Solid.uv_barycentric`, per mesh: corner ``a``,
    edges ``v0``, ``v1``, their dot products and the corners' UVs), one gather per corner."""
    corner = tris.reshape(-1)
    tb = np.take(table, np.repeat(src, 3), axis=0)
    v2 = np.take(verts, corner, axis=0) - tb[:, 0:3]
    v0, v1 = tb[:, 3:6], tb[:, 6:9]
    d00, d01, d11, den = tb[:, 9], tb[:, 10], tb[:, 11], tb[:, 12]
    # (column by column: the same sums as ``(v2 * v0).sum(1)``, ((x0 + x1) + x2), several times faster)
    d20 = v2[:, 0] * v0[:, 0] + v2[:, 1] * v0[:, 1] + v2[:, 2] * v0[:, 2]
    d21 = v2[:, 0] * v1[:, 0] + v2[:, 1] * v1[:, 1] + v2[:, 2] * v1[:, 2]
    bv = (d11 * d20 - d01 * d21) / den
    bw = (d00 * d21 - d01 * d20) / den
    uv[corner] = (1 - bv - bw)[:, None] * tb[:, 13:15] + bv[:, None] * tb[:, 15:17] + bw[:, None] * tb[:, 17:19]
