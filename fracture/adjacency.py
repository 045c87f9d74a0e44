"""Bonds between fragments: which fragments share interior faces, and over how much area.

A fracture's fragments touch where a cut passed between them: the volume
method's cells share a face on the bisector plane of their two seeds, the
surface method's fans share the side faces they fan to one common apex. Those
shared faces are the *bonds* of a support graph (NVIDIA Blast, Unreal's
Chaos): a game keeps bonded fragments together as one body until damage
breaks the bond. :func:`bonds` finds them from the fragments' geometry alone,
so it works for any method and for fragments built by hand.

How
    Every interior triangle gets a plane key (unit normal, offset over the
    scene's diagonal). Two triangles of different fragments can share area
    only if their keys are opposite (the same plane, facing away from each
    other): a k-d tree (``scipy.spatial.cKDTree``) pairs each key with the
    negated keys within a tolerance. Each candidate pair's overlap is then
    measured exactly, all pairs at once: one triangle is clipped by the other's
    three edges in their common plane (Sutherland-Hodgman, vectorised over the
    pairs; written here because no listed library clips batches of 2-D
    polygons), and the clipped polygon's area and centroid are summed per
    fragment pair.
"""
from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np
from scipy.spatial import cKDTree

from . import tolerances as tol

__all__ = ["Bonds", "bonds", "bonds_from_arrays"]


class Bonds(NamedTuple):
    """The bonds of a set of fragments (B bonds; one row per bonded pair).

    Attributes
    ----------
    pairs : (B, 2) int64
        Fragment indices ``i < j``, each unordered pair once, sorted.
    area : (B,) float64
        Area of the faces the two fragments share (m^2), > 0.
    centroid : (B, 3) float64
        Area-weighted centroid of the shared faces, in the fragments' frame.
    normal : (B, 3) float64
        Unit normal of the shared faces, pointing out of fragment ``pairs[:, 0]``
        into ``pairs[:, 1]`` (area-weighted mean where the faces are not one plane).
    lo, hi : (B, 3) float64
        Bounding box of the shared faces (a game measures damage to the nearest point of a bond).
    """

    pairs: np.ndarray
    area: np.ndarray
    centroid: np.ndarray
    normal: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    def __len__(self) -> int:       # the number of bonds, not of the tuple's fields
        return int(self.pairs.shape[0])


def _empty() -> Bonds:
    return Bonds(np.zeros((0, 2), np.int64), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)),
                 np.zeros((0, 3)))


def bonds(fragments: Sequence, partners: bool = False):
    """The bonds of ``fragments`` (:class:`fracture.Fragment`, e.g. from :func:`fracture.fracture_mesh`).

    Parameters
    ----------
    fragments : sequence of Fragment
        N fragments in one frame; each one's ``interior`` flags say which faces
        are cut faces (only those can be shared).
    partners : bool
        Also return, per fragment, which neighbour covers each face (see :func:`bonds_from_arrays`).

    Returns
    -------
    Bonds
        Pairs that share interior faces, with the shared area, centroid and normal.
        Fragment ``i`` is ``fragments[i]``. With ``partners``: ``(Bonds, partners)``.
    """
    arrays = [f.arrays() for f in fragments]
    return bonds_from_arrays([v for v, _ in arrays], [fc for _, fc in arrays],
                             [getattr(f, "interior", None) for f in fragments], partners=partners)


def bonds_from_arrays(vertices: Sequence[np.ndarray], faces: Sequence[np.ndarray],
                      interior: Sequence[np.ndarray | None] | None = None, partners: bool = False):
    """:func:`bonds` on plain arrays.

    Parameters
    ----------
    vertices : sequence of (V_i, 3) float
        Each fragment's vertices, all in one frame.
    faces : sequence of (F_i, 3) int
        Each fragment's outward-wound triangles.
    interior : sequence of (F_i,) bool or None, optional
        Which faces are cut faces; None (for the sequence or one fragment):
        every face may be shared.
    partners : bool
        Also return which neighbour covers each face.

    Returns
    -------
    Bonds
        With ``partners``: ``(Bonds, partners)``, ``partners`` a list of (F_i,) int64 arrays: for each
        face of fragment ``i``, the one fragment whose faces cover all of it (but
        ``tolerances.BOND_COVERED_FRACTION``), else -1. While the two stay together the face is hidden
        (a renderer may leave it out).
    """
    n = len(vertices)
    none = [np.full(len(f), -1, dtype=np.int64) for f in faces]
    if n < 2:
        return (_empty(), none) if partners else _empty()
    tris, owner, index = [], [], []
    for i in range(n):     # per fragment: gather its cut triangles (ragged arrays, one fancy index each)
        v = np.asarray(vertices[i], dtype=np.float64)
        f = np.asarray(faces[i], dtype=np.int64)
        k = np.arange(len(f))
        if interior is not None and interior[i] is not None:
            k = k[np.asarray(interior[i], dtype=bool)]
        if len(k):
            tris.append(v[f[k]])
            owner.append(np.full(len(k), i, dtype=np.int64))
            index.append(k)
    if len(tris) < 2:
        return (_empty(), none) if partners else _empty()
    tri = np.concatenate(tris)                 # (T, 3, 3)
    own = np.concatenate(owner)                # (T,)
    face_of = np.concatenate(index)            # (T,) each triangle's index in its fragment
    lo, hi = tri.reshape(-1, 3).min(0), tri.reshape(-1, 3).max(0)
    diag = float(np.linalg.norm(hi - lo)) or 1.0
    cr = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    twice = np.linalg.norm(cr, axis=1)
    ok = twice > 2.0 * tol.BOND_MIN_AREA_RELATIVE * diag * diag
    tri, own, cr, twice, face_of = tri[ok], own[ok], cr[ok], twice[ok], face_of[ok]
    if len(tri) < 2:
        return (_empty(), none) if partners else _empty()
    nrm = cr / twice[:, None]
    offset = np.einsum("ij,ij->i", nrm, tri.mean(1)) / diag
    # One metric for both tolerances: the offset is scaled so that its tolerance equals the normal's.
    scale = tol.BOND_NORMAL_SINE / tol.BOND_PLANE_RELATIVE
    key = np.column_stack([nrm, offset * scale])
    a_idx, b_idx = _opposite_pairs(key, tol.BOND_NORMAL_SINE * 2.0)
    keep = (own[a_idx] < own[b_idx])            # each unordered fragment pair once, never a fragment with itself
    a_idx, b_idx = a_idx[keep], b_idx[keep]
    # Boxes first: most triangle pairs on a shared plane do not touch (a cheap test before clipping).
    tlo, thi = tri.min(1), tri.max(1)
    margin = tol.BOND_PLANE_RELATIVE * diag
    touch = ((tlo[a_idx] <= thi[b_idx] + margin) & (tlo[b_idx] <= thi[a_idx] + margin)).all(1)
    a_idx, b_idx = a_idx[touch], b_idx[touch]
    if len(a_idx) == 0:
        return (_empty(), none) if partners else _empty()
    code = own[a_idx] * n + own[b_idx]
    same = _same_regions(tri - lo, twice, code, a_idx, b_idx, diag)
    # Fragment pairs whose faces on both sides are one region (the usual case: a cell facet cut from
    # both cells) share all of it; only the others need the clipping.
    whole = np.isin(code, same)
    nt = len(tri)
    ta = np.unique(code[whole] * nt + a_idx[whole])       # each triangle once per fragment pair
    t_code, t_idx = ta // nt, ta % nt
    c_a, c_b = a_idx[~whole], b_idx[~whole]
    area, cen, plo, phi = _overlap(tri[c_a], tri[c_b], nrm[c_a], tol.BOND_PLANE_RELATIVE * diag)
    item_code = np.concatenate([t_code, code[~whole]])
    area = np.concatenate([0.5 * twice[t_idx], area])
    cen = np.concatenate([tri[t_idx].mean(1), cen])
    plo = np.concatenate([tri[t_idx].min(1), plo])
    phi = np.concatenate([tri[t_idx].max(1), phi])
    item_nrm = np.concatenate([nrm[t_idx], nrm[c_a]])
    if partners:
        _cover(none, own, face_of, twice, a_idx[whole], b_idx[whole], c_a, c_b, area[len(t_idx):], n)
    hit = area > tol.BOND_MIN_AREA_RELATIVE * diag * diag
    if not hit.any():
        return (_empty(), none) if partners else _empty()
    item_code, area, cen, plo, phi, item_nrm = item_code[hit], area[hit], cen[hit], plo[hit], phi[hit], item_nrm[hit]
    uniq, inv = np.unique(item_code, return_inverse=True)
    tot = np.bincount(inv, weights=area)
    centroid = np.column_stack([np.bincount(inv, weights=area * cen[:, k]) for k in range(3)]) / tot[:, None]
    normal = np.column_stack([np.bincount(inv, weights=area * item_nrm[:, k]) for k in range(3)])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    pairs = np.column_stack([uniq // n, uniq % n]).astype(np.int64)
    lo = np.full((len(uniq), 3), np.inf)
    hi = np.full((len(uniq), 3), -np.inf)
    np.minimum.at(lo, inv, plo)
    np.maximum.at(hi, inv, phi)
    out = Bonds(pairs, tot, centroid, normal, lo, hi)
    return (out, none) if partners else out


def _cover(out: list, own: np.ndarray, face_of: np.ndarray, twice: np.ndarray, w_a: np.ndarray, w_b: np.ndarray,
           c_a: np.ndarray, c_b: np.ndarray, clip_area: np.ndarray, n: int) -> None:
    """Write into ``out`` (per fragment (F_i,) int, -1) the neighbour that covers each triangle.

    ``w_a``/``w_b``: candidate triangle pairs whose fragment pair shares one whole region (each side's
    triangles are covered by the other side); ``c_a``/``c_b`` with ``clip_area``: the clipped pairs'
    overlaps. Areas are summed per (triangle, neighbour); a triangle covered by one neighbour to within
    ``BOND_COVERED_FRACTION`` of its area gets that neighbour.
    """
    nt = len(twice)
    whole = np.unique(np.concatenate([w_a * n + own[w_b], w_b * n + own[w_a]]))      # (triangle, neighbour)
    key = np.concatenate([whole, c_a * n + own[c_b], c_b * n + own[c_a]])
    got = np.concatenate([0.5 * twice[whole // n], clip_area, clip_area])
    uniq, inv = np.unique(key, return_inverse=True)
    total = np.bincount(inv, weights=got)
    t, nb = uniq // n, uniq % n
    full = total >= (1.0 - tol.BOND_COVERED_FRACTION) * 0.5 * twice[t]
    t, nb = t[full], nb[full]
    once = np.bincount(t, minlength=nt)[t] == 1          # covered by two neighbours (rare): left drawn
    t, nb = t[once], nb[once]
    frag = own[t]
    order = np.argsort(frag, kind="stable")
    t, nb, frag = t[order], nb[order], frag[order]
    bounds = np.searchsorted(frag, np.arange(n + 1))
    for i in np.flatnonzero(np.diff(bounds)):            # per fragment with covered faces: one fancy write
        s = slice(bounds[i], bounds[i + 1])
        out[i][face_of[t[s]]] = nb[s]


def _same_regions(tri: np.ndarray, twice: np.ndarray, code: np.ndarray, a_idx: np.ndarray, b_idx: np.ndarray,
                  diag: float) -> np.ndarray:
    """Codes of the fragment pairs whose candidate faces on side ``a`` and on side ``b`` cover one region.

    Two triangulations of one polygon have the same area and the same first and second moments; two
    different regions agree in all ten only by coincidence (the tolerance is ``1e-9`` relative), and
    where they do not agree the faces are clipped exactly instead.

    Parameters
    ----------
    tri : (T, 3, 3) float
        Triangles, moved near the origin (for the moments' precision).
    twice : (T,) float
        Twice their areas.
    code : (M,) int
        Fragment-pair code of each candidate triangle pair ``(a_idx, b_idx)``.

    Returns
    -------
    (C,) int
    """
    def moments(idx):
        t = tri[idx]
        s = t.sum(1)
        a = 0.5 * twice[idx]
        m2 = (a / 12.0)[:, None, None] * (np.einsum("tki,tkj->tij", t, t) + np.einsum("ti,tj->tij", s, s))
        return np.column_stack([a, a[:, None] * s / 3.0, m2.reshape(-1, 9)[:, [0, 1, 2, 4, 5, 8]]])

    codes = np.unique(code)
    nt = len(tri)
    sums = []
    for idx in (a_idx, b_idx):
        uniq = np.unique(code * nt + idx)                           # each triangle once per pair
        where = np.searchsorted(codes, uniq // nt)
        m = moments(uniq % nt)
        sums.append(np.stack([np.bincount(where, weights=m[:, k], minlength=len(codes)) for k in range(m.shape[1])],
                             axis=1))
    sa, sb = sums
    scale = np.concatenate([[1.0], np.full(3, diag), np.full(6, diag * diag)])
    close = np.abs(sa - sb) <= 1e-9 * sa[:, :1] * scale[None, :] + 1e-15 * diag * diag * scale[None, :]
    return codes[close.all(axis=1)]


def _opposite_pairs(key: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs ``(a, b)`` with ``|key[a] + key[b]| <= radius`` (opposite planes), each ordered pair once."""
    mat = cKDTree(key).sparse_distance_matrix(cKDTree(-key), radius, output_type="ndarray")
    return mat["i"].astype(np.int64), mat["j"].astype(np.int64)


def _overlap(a: np.ndarray, b: np.ndarray, normal: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """Area and centroid of the overlap of coplanar triangles ``a`` and ``b`` (opposite facing).

    Parameters
    ----------
    a, b : (M, 3, 3) float
        Triangles; ``b`` faces away from ``a`` (its winding is reversed in ``a``'s plane).
    normal : (M, 3) float
        Unit normals of ``a``.
    eps : float
        Distance within which a point counts as on a clipping edge.

    Returns
    -------
    area : (M,) float
    centroid : (M, 3) float
        Undefined (zero) where the area is zero.
    lo, hi : (M, 3) float
        Bounding box of the overlap polygon.
    """
    m = len(a)
    # A 2-D basis of each plane: u perpendicular to the normal, v = n x u.
    pick = np.where(np.abs(normal[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    u = np.cross(normal, pick)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(normal, u)
    origin = a[:, 0]

    def flat(p):  # (M, K, 3) -> (M, K, 2)
        d = p - origin[:, None, :]
        return np.stack([np.einsum("mkj,mj->mk", d, u), np.einsum("mkj,mj->mk", d, v)], axis=-1)

    pa = flat(a)                       # counter-clockwise in (u, v)
    pb = flat(b)[:, ::-1]              # b faces the other way: reversed, it is counter-clockwise too
    # Sutherland-Hodgman on fixed-size rows: a dropped corner is replaced by the corner before it
    # (a repeated point adds nothing to the area), so no row is ever compacted; rows double per pass.
    poly = pa
    for e in range(3):                 # clip by each edge of b (3 fixed passes, all pairs at once)
        p0, p1 = pb[:, e], pb[:, (e + 1) % 3]
        d = p1 - p0
        dn = np.linalg.norm(d, axis=1)
        dn[dn == 0] = 1.0
        nx = np.roll(poly, -1, axis=1)
        s_cur = (d[:, None, 0] * (poly[..., 1] - p0[:, None, 1])
                 - d[:, None, 1] * (poly[..., 0] - p0[:, None, 0])) / dn[:, None]
        s_nx = np.roll(s_cur, -1, axis=1)
        inside, inside_nx = s_cur >= -eps, s_nx >= -eps
        cross = inside != inside_nx
        t = np.where(cross, s_cur / np.where(cross, s_cur - s_nx, 1.0), 0.0)
        inter = poly + t[..., None] * (nx - poly)
        k = poly.shape[1]
        out = np.stack([poly, inter], axis=2).reshape(m, 2 * k, 2)
        emit = np.stack([inside, cross], axis=2).reshape(m, 2 * k)
        idx = np.where(emit, np.arange(2 * k)[None, :], -1)
        idx = np.maximum.accumulate(idx, axis=1)
        last = idx[:, -1:]
        idx = np.where(idx < 0, last, idx)        # before the first kept corner: the last one (cyclic)
        empty = last[:, 0] < 0
        poly = np.take_along_axis(out, np.maximum(idx, 0)[..., None], axis=1)
        poly[empty] = 0.0
    p, q = poly, np.roll(poly, -1, axis=1)
    cr = p[..., 0] * q[..., 1] - p[..., 1] * q[..., 0]
    area2 = cr.sum(1)
    area = 0.5 * area2
    safe = np.where(np.abs(area2) > 0, area2, 1.0)
    cx = ((p[..., 0] + q[..., 0]) * cr).sum(1) / (3.0 * safe)
    cy = ((p[..., 1] + q[..., 1]) * cr).sum(1) / (3.0 * safe)
    centroid = origin + cx[:, None] * u + cy[:, None] * v
    corners = origin[:, None, :] + p[..., :1] * u[:, None, :] + p[..., 1:] * v[:, None, :]
    return np.maximum(area, 0.0), centroid, corners.min(1), corners.max(1)
