"""Half-edge pairing, components and signed volumes of indexed triangle meshes.

The low layer under :mod:`fracture.prepare` and :mod:`fracture.solid_repair`
(which prepare calls, so neither may import the other's helpers). Only numpy
and scipy are used.
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

__all__ = ["edge_topology", "signed_volumes", "components"]


def edge_topology(faces: np.ndarray, n_vertices: int):
    """Half-edge pairing of a triangle mesh.

    Parameters
    ----------
    faces : (F, 3) int
    n_vertices : int

    Returns
    -------
    edges_sorted : (3F,) int64
        Undirected key of half-edge ``3f + k`` (edge ``faces[f,k] -> faces[f,(k+1)%3]``).
    neighbour : (3F,) int64
        Partner half-edge index, or -1 where the undirected edge is not shared
        by exactly two half-edges.
    closed : bool
        Every undirected edge is shared by exactly two faces.
    consistent : bool
        ``closed`` and the two half-edges of every edge run in opposite
        directions (consistent winding).
    """
    f = np.asarray(faces, dtype=np.int64)
    a = f.reshape(-1)
    b = f[:, [1, 2, 0]].reshape(-1)
    lo = np.minimum(a, b)
    hi = np.maximum(a, b)
    key = lo * np.int64(n_vertices) + hi
    m = len(key)
    neighbour = np.full(m, -1, dtype=np.int64)
    if m == 0:
        return key, neighbour, False, False
    order = np.argsort(key, kind="stable")
    ks = key[order]
    start = np.empty(m, dtype=bool)
    start[0] = True
    np.not_equal(ks[1:], ks[:-1], out=start[1:])
    idx = np.flatnonzero(start)
    counts = np.diff(np.append(idx, m))
    closed = bool((counts == 2).all())
    two = idx[counts == 2]
    e0, e1 = order[two], order[two + 1]
    neighbour[e0] = e1
    neighbour[e1] = e0
    consistent = False
    if closed:
        consistent = bool((a[e0] == b[e1]).all())
    return key, neighbour, closed, consistent


def signed_volumes(vertices: np.ndarray, faces: np.ndarray, labels: np.ndarray | None = None, n_labels: int = 1):
    """Signed enclosed volume, optionally per face label.

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int
    labels : (F,) int, optional
        Body label per face; None means one body.
    n_labels : int

    Returns
    -------
    (n_labels,) float64
        Sum of ``det[a, b, c] / 6`` per label (divergence theorem).
    """
    t = vertices[faces]
    ref = vertices.mean(axis=0) if len(vertices) else np.zeros(3)
    t = t - ref
    det = np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])) / 6.0
    if labels is None:
        return np.array([det.sum()])
    return np.bincount(labels, weights=det, minlength=n_labels)


def components(neighbour: np.ndarray, n_faces: int) -> tuple[int, np.ndarray]:
    """Edge-connected components of a triangle mesh.

    Parameters
    ----------
    neighbour : (3F,) int64
        Partner half-edge of every half-edge, -1 where unpaired (:func:`edge_topology`);
        faces connect only across paired edges.
    n_faces : int

    Returns
    -------
    n : int
    labels : (F,) int32
        Component of every face, 0 .. n-1.
    """
    src = np.repeat(np.arange(n_faces, dtype=np.int64), 3)
    ok = neighbour >= 0
    dst = neighbour[ok] // 3
    g = coo_matrix((np.ones(len(dst), dtype=np.int8), (src[ok], dst)), shape=(n_faces, n_faces))
    return connected_components(g, directed=False)


def weld_meshgl(g):
    """The vertex welding a manifold3d ``MeshGL64`` describes, applied.

    manifold3d splits a vertex where its properties differ and lists the copies in
    ``merge_from_vert`` -> ``merge_to_vert``; one representative per position makes
    the triangles a closed, indexed mesh again.

    Parameters
    ----------
    g : manifold3d.MeshGL64

    Returns
    -------
    vert_properties : (P, K) float64
        The mesh's vertex rows (position first), unwelded.
    tri : (T, 3) int64
        Triangles into ``vert_properties``.
    rep : (P,) int64
        Each row's representative row.
    used : (P,) bool
        Rows that are representatives.
    compact : (P,) int64
        A representative row's index among the representatives (``compact[rep[tri]]``: welded faces).
    """
    vp = np.asarray(g.vert_properties, dtype=np.float64)
    tri = np.asarray(g.tri_verts, dtype=np.int64).reshape(-1, 3)
    rep = np.arange(len(vp), dtype=np.int64)
    mf = np.asarray(g.merge_from_vert, dtype=np.int64)
    if len(mf):
        rep[mf] = np.asarray(g.merge_to_vert, dtype=np.int64)
    used = np.zeros(len(vp), bool)
    used[rep] = True
    return vp, tri, rep, used, np.cumsum(used) - 1
