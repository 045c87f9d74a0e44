"""Mesh packing: triangle meshes to the renderer's un-welded vertex layout (pure numpy).

Layout, 10 float32 per vertex: position(3) normal(3) uv(2) interior(1) body(1).
Faces are un-welded (3 vertices per triangle) so each corner carries its face's
material flag and a flat-or-smooth normal. Also used by the GLB writer.
:func:`weld_indices` finds, for each packed vertex, the first vertex of its mesh with
the same record (the renderer draws through those indices: llvmpipe shades each
distinct vertex once).
"""
from __future__ import annotations

import math

import numpy as np

FLOATS_PER_VERTEX = 10
VERTEX_BYTES = FLOATS_PER_VERTEX * 4
_SMOOTH_COS = math.cos(math.radians(35.0))   # crease angle for smooth exterior normals
# odd 64-bit multipliers hashing a vertex record (five 64-bit words) and its mesh number into one key
_WELD_MULT = (np.random.default_rng(0x5EED).integers(1, 2 ** 63, FLOATS_PER_VERTEX // 2 + 1, dtype=np.uint64)
              | np.uint64(1))


def pack_mesh(vertices, faces, interior=None, uv=None) -> np.ndarray:
    """Un-weld a mesh into the renderer's vertex layout; returns (3F, 10) float32 (body column 0).

    Winding is made outward (positive signed volume) so back-face culling works;
    exterior faces get smooth normals across edges sharper than 35 degrees only;
    without ``uv`` each face gets a planar UV on its dominant axis (metres).
    The one-mesh case of :func:`pack_meshes`.
    """
    return pack_meshes([{"vertices": vertices, "faces": faces, "interior": interior, "uv": uv}])[0]


def pack_meshes(meshes) -> tuple[np.ndarray, np.ndarray]:
    """:func:`pack_mesh` for many meshes in one numpy pass; returns ((sum 3F_i, 10) float32, (M,) vertex counts).

    ``meshes``: dicts with ``vertices``, ``faces`` and optional ``interior``, ``uv``.
    The meshes are concatenated (face indices offset, a mesh id per face), so
    winding, normals, corner smoothing and UVs run once over the whole batch;
    vertices of different meshes never share an index, so the smoothing sees
    exactly the neighbourhoods it sees per mesh. Rows ``[sum(counts[:k]),
    sum(counts[:k+1]))`` equal ``pack_mesh`` of mesh k (the tests check it).
    """
    m = len(meshes)
    Vs, Fs = [], []
    for d in meshes:
        Vs.append(np.asarray(d["vertices"], dtype=np.float64).reshape(-1, 3))
        Fs.append(np.asarray(d["faces"], dtype=np.int64).reshape(-1, 3))
    nf = np.array([len(f) for f in Fs], dtype=np.int64)
    counts = 3 * nf
    total_f = int(nf.sum())
    if total_f == 0:
        return np.zeros((0, FLOATS_PER_VERTEX), np.float32), counts
    nv = np.array([len(v) for v in Vs], dtype=np.int64)
    voff = np.concatenate([[0], np.cumsum(nv)[:-1]])
    V = np.concatenate(Vs)
    F = np.concatenate(Fs) + np.repeat(voff, nf)[:, None]
    owner = np.repeat(np.arange(m), nf)                    # face -> mesh
    fstart = np.concatenate([[0], np.cumsum(nf)[:-1]])
    tri = V[F]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    signed = np.bincount(owner, np.einsum("ij,ij->i", tri[:, 0], fn), minlength=m)
    flip = (signed < 0.0)[owner]                           # inward-wound meshes: flip every face
    if flip.any():
        F[flip] = F[flip, ::-1]
        tri[flip] = tri[flip, ::-1]
        fn[flip] = -fn[flip]
    length = np.linalg.norm(fn, axis=1, keepdims=True)
    fn_unit = fn / np.maximum(length, 1e-20)
    inter = np.zeros(total_f, bool)
    for k, d in enumerate(meshes):
        it = d.get("interior")
        if it is not None and nf[k]:
            inter[fstart[k]:fstart[k] + nf[k]] = np.asarray(it, bool).reshape(nf[k])
    ext = ~inter

    normals = np.repeat(fn_unit[:, None, :], 3, axis=1)
    if ext.any():
        normals = _smooth_batch(F, fn, fn_unit, ext, normals, owner, nf)

    axis = np.argmax(np.abs(fn_unit), axis=1)
    keep = np.array([[1, 2], [0, 2], [0, 1]])[axis]        # drop the dominant axis
    tuv = np.take_along_axis(tri, np.repeat(keep[:, None, :], 3, axis=1), axis=2)
    with_uv = [k for k, d in enumerate(meshes) if d.get("uv") is not None and nf[k]]
    if with_uv:
        UV = np.zeros((len(V), 2))
        for k in with_uv:
            UV[voff[k]:voff[k] + nv[k]] = np.asarray(meshes[k]["uv"], dtype=np.float64).reshape(-1, 2)[:nv[k]]
        has = np.zeros(m, bool)
        has[with_uv] = True
        fu = has[owner]
        tuv[fu] = UV[F[fu]]

    out = np.empty((total_f, 3, FLOATS_PER_VERTEX), np.float32)
    out[..., 0:3] = tri
    out[..., 3:6] = normals
    out[..., 6:8] = tuv
    out[..., 8] = inter[:, None]
    out[..., 9] = 0.0
    return out.reshape(total_f * 3, FLOATS_PER_VERTEX), counts


def _smooth_batch(F, fn, fn_unit, ext, normals, owner, nf):
    """:func:`_smooth_corner_normals` over a batch; a batch over its pair limit is smoothed mesh by mesh
    (so each mesh is kept flat exactly when ``pack_mesh`` would keep it flat)."""
    ef = np.flatnonzero(ext)
    deg = np.bincount(F[ef].ravel(), minlength=int(F.max()) + 1)
    if int((deg.astype(np.int64) ** 2).sum()) <= 5_000_000:
        return _smooth_corner_normals(F, fn, fn_unit, ext, normals)
    out = normals.copy()
    start = 0
    for n in nf.tolist():
        sl = slice(start, start + n)
        start += n
        if n and ext[sl].any():
            out[sl] = _smooth_corner_normals(F[sl], fn[sl], fn_unit[sl], ext[sl], normals[sl])
    return out


def _smooth_corner_normals(F, fn, fn_unit, ext, normals):
    """Per-corner "auto smooth": each exterior corner averages (area-weighted) the
    exterior faces around its vertex whose normal is within the crease angle of
    its own face. Cubes stay flat, cylinders and spheres come out smooth."""
    ef = np.flatnonzero(ext)
    cv = F[ef].ravel()                                  # corner -> vertex
    cf = np.repeat(ef, 3)                               # corner -> face
    order = np.argsort(cv, kind="stable")
    sv = cv[order]
    starts = np.flatnonzero(np.r_[True, sv[1:] != sv[:-1]])
    deg = np.diff(np.r_[starts, len(sv)])
    group = np.repeat(np.arange(len(starts)), deg)      # sorted corner -> vertex group
    d = deg[group]                                      # faces around each corner's vertex
    total = int(d.sum())
    if total > 5_000_000:                               # huge mesh: keep flat normals
        return normals
    i = np.repeat(np.arange(len(sv), dtype=np.int32), d)   # pair (corner i, corner j) at the same vertex
    ramp = np.arange(total, dtype=np.int32) - np.repeat((np.cumsum(d) - d).astype(np.int32), d)
    j = starts[group].astype(np.int32)[i] + ramp
    sf = cf[order].astype(np.int32)
    fi, fj = sf[i], sf[j]
    fu = fn_unit.astype(np.float32)
    fw = fn.astype(np.float32)
    keep = np.einsum("ij,ij->i", fu[fi], fu[fj]) > _SMOOTH_COS
    i, fj = i[keep], fj[keep]
    w = fw[fj]                                          # area-weighted neighbour normals
    acc = np.stack([np.bincount(i, w[:, k], minlength=len(sv)) for k in range(3)], axis=1)
    acc /= np.maximum(np.linalg.norm(acc, axis=1, keepdims=True), 1e-20)
    out = normals.reshape(-1, 3).copy()
    # sorted corner -> (face, slot) position in the (F, 3) layout
    corner_pos = (np.repeat(ef, 3) * 3 + np.tile(np.arange(3), len(ef)))[order]
    out[corner_pos] = acc
    return out.reshape(normals.shape)


def weld_indices(block: np.ndarray, counts) -> np.ndarray:
    """For each row of a packed ``block`` ((N, 10) float32, mesh k in rows ``[sum(counts[:k]),
    sum(counts[:k+1]))``): the row number of the first row of the same mesh with a bit-identical
    record, (N,) int64 (a row with no earlier twin maps to itself).

    Drawing ``block[weld_indices(block, counts)]`` as triangles draws exactly ``block``: every
    corner reads a vertex equal to its own, so each triangle is the same; only the number of
    distinct vertices (the vertex work of a GPU's or llvmpipe's vertex cache) shrinks (a fracture
    cell: ~126 corners, ~66 distinct records). Rows are grouped by a 64-bit hash and each checked
    against its group's first row, so a hash collision only leaves that row unwelded."""
    n = len(block)
    if n == 0:
        return np.zeros(0, np.int64)
    words = np.ascontiguousarray(block, dtype=np.float32).view(np.uint64)      # (N, 5): a record, bit for bit
    owner = np.repeat(np.arange(len(counts), dtype=np.uint64), np.asarray(counts, dtype=np.int64))
    key = (words * _WELD_MULT[:-1]).sum(axis=1) + owner * _WELD_MULT[-1]      # wraps modulo 2**64
    order = np.argsort(key, kind="stable")                  # stable: a group's first entry is its first row
    sorted_key = key[order]
    first = np.r_[True, sorted_key[1:] != sorted_key[:-1]]
    weld = np.empty(n, np.int64)
    weld[order] = order[first][np.cumsum(first) - 1]
    bad = (words[weld] != words).any(axis=1) | (owner[weld] != owner)
    weld[bad] = np.flatnonzero(bad)
    return weld
