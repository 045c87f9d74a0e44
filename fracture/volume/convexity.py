"""Convexity of a prepared solid, detected once and cached with it (:class:`~fracture.volume.solid._Solid`).

Two descriptions, one per convex path of the volume method:

* :func:`_convex_solid`: a convex solid with few face planes (at most
  ``CONVEX_MAX_PLANES`` distinct planes among at most ``CONVEX_MAX_FACES``
  triangles, UVs one affine map per plane) as the intersection of its face
  half-spaces, with the boundary structure (corners, edges between planes,
  faces per plane in 2D plane frames) that :mod:`fracture.volume.convex_few`
  enumerates against;
* :func:`_convex_many`: whether the solid is convex at all (any plane count),
  by a local test at every edge of the one-body mesh, for
  :mod:`fracture.volume.convex_many`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import tolerances as tol
from ..prepare import PreparedMesh, n_bodies

__all__ = ["_ConvexSolid", "_convex_solid", "_convex_many"]


@dataclass(eq=False)
class _ConvexSolid:
    """A convex solid as the intersection of its face planes (``normals @ x <= offsets``).

    ``group`` (F,) gives each prepared face's plane; ``frames`` (G, 3, 3) rows
    origin, u, w of each plane's 2D frame; ``uv_map`` (G, 2, 3) the affine
    map ``(u, w, 1) -> uv`` of the input UVs on each plane (None without UVs);
    ``tri2d`` (F, 3, 2) the prepared faces in their plane's frame.
    """

    normals: np.ndarray
    offsets: np.ndarray
    group: np.ndarray
    frames: np.ndarray
    uv_map: np.ndarray | None
    tri2d: np.ndarray
    #: boundary structure for :func:`_convex_enumerate`: points of the mesh on two or more planes
    #: (polytope corners and points on its edges) ``vert`` (W, 3), their planes as pairs
    #: ``vert_plane`` (Q, 2) (point, plane), and the mesh edges between faces of two planes
    #: ``edge`` (E, 2) (points) with those planes ``edge_plane`` (E, 2)
    vert: np.ndarray | None = None
    vert_plane: np.ndarray | None = None
    #: (W,) whether ``vert`` lies on three or more planes: a corner of the polytope. The others
    #: lie inside one of its edges (a subdivided mesh's edge midpoints): never polytope vertices
    corner: np.ndarray | None = None
    edge: np.ndarray | None = None
    edge_plane: np.ndarray | None = None
    #: faces per plane: (count (G,), first position (G,), faces sorted by plane (F,))
    plane_faces: tuple | None = None
    #: (F, 3, 3) per edge of ``tri2d``: outward normal x, y (edge length) and offset
    tri_axes: np.ndarray | None = None
    #: (F,) the one edge of a face shared with a face of its plane, -1 for none or several
    tri_one: np.ndarray | None = None


def _face_planes(prep: PreparedMesh):
    """(triangles (F, 3, 3), cross products (F, 3), unit normals (F, 3), offsets (F,)) of the
    prepared faces (``normals @ x == offsets`` on face f), or None when a face has zero area."""
    t = prep.vertices[prep.faces]
    cr = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    area2 = np.linalg.norm(cr, axis=1)
    if not (area2 > 0).all():
        return None
    nrm = cr / area2[:, None]
    return t, cr, nrm, np.einsum("ij,ij->i", nrm, t[:, 0])


def _convex_solid(prep: PreparedMesh) -> _ConvexSolid | None:
    """The plane description of a convex prepared mesh, or None (not convex, too many planes, non-affine UVs)."""
    v, f = prep.vertices, prep.faces
    if len(f) > tol.CONVEX_MAX_FACES:
        return None
    eps = tol.CONVEX_PLANE_RELATIVE * prep.diagonal
    planes = _face_planes(prep)
    if planes is None:
        return None
    t, cr, nrm, off = planes
    # faces on one plane: the lowest-index face coplanar with each
    same = (np.einsum("ij,kj->ik", nrm, nrm) > 1.0 - 1e-10) & (np.abs(off[:, None] - off[None, :]) <= eps)
    first = np.argmax(same, axis=1)
    reps, group = np.unique(first, return_inverse=True)
    group = group.reshape(-1)
    g = len(reps)
    if g > tol.CONVEX_MAX_PLANES or g < 4:
        return None
    n = np.zeros((g, 3))
    np.add.at(n, group, cr)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    d = np.zeros(g)
    cnt = np.bincount(group, minlength=g)
    np.add.at(d, group, np.einsum("ij,ij->i", n[group], t.mean(axis=1)))
    d /= cnt
    # on its plane, and every vertex inside every plane: convex
    if np.abs(np.einsum("fkj,fj->fk", t, n[group]) - d[group, None]).max() > eps:
        return None
    if (v @ n.T - d).max() > eps:
        return None
    # plane frames
    helper = np.where(np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    u = np.cross(n, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    w = np.cross(n, u)
    origin = n * d[:, None]
    frames = np.stack([origin, u, w], axis=1)
    rel = t - origin[group][:, None, :]
    tri2d = np.stack([np.einsum("fkj,fj->fk", rel, u[group]), np.einsum("fkj,fj->fk", rel, w[group])], axis=2)
    uv_map = None
    if prep.uv is not None:
        uvc = prep.uv[f]  # (F, 3, 2): what the Manifold carries as vertex properties
        uv_map = np.zeros((g, 2, 3))
        for k in range(g):
            sel = group == k
            a = np.concatenate([tri2d[sel].reshape(-1, 2), np.ones((3 * sel.sum(), 1))], axis=1)
            b = uvc[sel].reshape(-1, 2)
            m, *_ = np.linalg.lstsq(a, b, rcond=None)
            scale = 1.0 + np.abs(b).max()
            if np.abs(a @ m - b).max() > 1e-9 * scale:
                return None  # UVs not one affine map per plane (seams): use the general path
            uv_map[k] = m.T
    # boundary structure: mesh vertices on >= 2 planes, mesh edges between two planes
    nv = len(v)
    vg = np.unique(f.reshape(-1) * g + np.repeat(group, 3))
    vid, vgrp = vg // g, vg % g
    nplanes = np.bincount(vid, minlength=nv)
    multi = nplanes >= 2
    local = np.full(nv, -1, np.int64)
    local[multi] = np.arange(int(multi.sum()))
    keep = multi[vid]
    nbr = prep.edge_neighbour
    a, b = f.reshape(-1), f[:, [1, 2, 0]].reshape(-1)
    ga, gb = np.repeat(group, 3), group[nbr // 3]
    e = (ga != gb) & (a < b)
    order_f = np.argsort(group, kind="stable")
    # outward normals (unnormalised) and offsets of the triangles' edges in their plane frame
    # (triangles are counter-clockwise there: u x w is the outward normal)
    nxt2 = tri2d[:, [1, 2, 0]]
    tnx, tny = nxt2[:, :, 1] - tri2d[:, :, 1], tri2d[:, :, 0] - nxt2[:, :, 0]
    tri_axes = np.stack([tnx, tny, tnx * tri2d[:, :, 0] + tny * tri2d[:, :, 1]], axis=2)
    inner = (gb == ga).reshape(-1, 3)                                # edge k of face f: (f[k], f[k + 1])
    return _ConvexSolid(n, d, group, frames, uv_map, tri2d, v[multi], np.stack([local[vid[keep]], vgrp[keep]], axis=1),
                        nplanes[multi] >= 3,
                        np.stack([local[a[e]], local[b[e]]], axis=1), np.stack([ga[e], gb[e]], axis=1),
                        (cnt, np.cumsum(cnt) - cnt, order_f), tri_axes,
                        np.where(inner.sum(axis=1) == 1, inner.argmax(axis=1), -1))


def _convex_many(prep: PreparedMesh) -> bool:
    """Whether a prepared mesh is convex (any plane count), by a local test at every edge.

    Every edge's neighbouring face has its far vertex on the inner side of the
    face's plane (within ``CONVEX_PLANE_RELATIVE``), the mesh is one body and
    outward wound: a closed, connected, locally convex surface bounds a convex solid.
    """
    v, f = prep.vertices, prep.faces
    if len(f) < 4 or prep.volume <= 0 or n_bodies(prep) != 1:
        return False
    planes = _face_planes(prep)
    if planes is None:
        return False
    _, _, nrm, off = planes
    g = prep.edge_neighbour // 3                      # (3F,) neighbour face across each edge
    far = v[f[g]]                                      # (3F, 3, 3): every vertex of the neighbour
    own = np.repeat(np.arange(len(f)), 3)
    d = np.einsum("kmj,kj->km", far, nrm[own]) - off[own, None]
    return bool(d.max() <= tol.CONVEX_PLANE_RELATIVE * prep.diagonal)

