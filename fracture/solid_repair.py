"""A closed solid for open, multi-shell, holed and self-intersecting meshes.

:func:`fracture.prepare_mesh` calls :func:`solidify` where trimesh's hole
filling cannot close a mesh (issue 18). The solid is the region where the
input's generalized winding number (:mod:`fracture.winding`) exceeds 1/2,
built from the input's own triangles so that its boundary lies on the input
surface wherever the winding field says it does:

1. shells: the faces split into edge-connected shells across manifold edges
   (edges of exactly two faces); each shell is wound consistently;
2. holes: each boundary loop of a shell is closed by a fan to the loop's
   centroid (a cap); the closed shell's signed volume says which way it
   faces (flat scraps, enclosing nothing, are dropped here);
3. which shells bound the solid: the winding number of all shells (input
   faces only, each turned outward) is evaluated just off both sides of
   sampled faces of each shell; a shell is kept when some of its faces
   separate ``w < 1/2`` from ``w > 1/2``. Loose scraps (about 1/2 on both
   sides), flat panels and shells buried inside others are dropped;
4. the solid is the boolean union (manifold3d) of the kept closed shells,
   turned outward, which resolves shells that pass through each other and
   removes buried caps and inner shells exactly. Every face keeps the index of
   the input face it lies on; caps are marked so that fracture methods give
   them interior material.

A mesh whose solid has no volume relative to its bounding box
(``tolerances.SOLID_MIN_VOLUME_RELATIVE``) gets None: the caller refuses it
with the error of a mesh that cannot be closed.

Only numpy, scipy, trimesh and manifold3d are used.
"""
from __future__ import annotations

from dataclasses import dataclass

import manifold3d as m3
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from . import tolerances as tol
from .topology import components as _components, edge_topology, signed_volumes, weld_meshgl
from .winding import winding_number

__all__ = ["RepairedSolid", "solidify", "boundary_faces", "tiles"]


@dataclass(eq=False)
class RepairedSolid:
    """The closed solid built from an open mesh.

    Attributes
    ----------
    vertices : (V, 3) float64
    faces : (F, 3) int64
        Closed, consistently and outward wound.
    face_index : (F,) int64
        Index into the faces passed to :func:`solidify` (``input_faces``) of
        the face each triangle lies on; -1 on caps.
    cap : (F,) bool
        True on caps (hole and intersection closures: interior material).
    uv : (V, 2) float64 or None
        Per vertex UVs carried from the input (cap centroids: the mean of their loop).
    volume : float
        Enclosed volume (> 0).
    message : str
        What was done, for the FractureWarning.
    """

    vertices: np.ndarray
    faces: np.ndarray
    face_index: np.ndarray
    cap: np.ndarray
    uv: np.ndarray | None
    volume: float
    message: str


def _cap_loops(faces: np.ndarray, n_vertices: int):
    """Boundary loops of a consistently wound shell.

    Parameters
    ----------
    faces : (F, 3) int64

    Returns
    -------
    start, end : (H,) int64
        Boundary half-edges ``start -> end`` (faces on their left).
    loop : (H,) int64
        Loop label of every boundary half-edge, 0 .. L-1.
    n_loops : int
    Or None when the boundary is not a union of loops (a vertex with more
    boundary edges in than out: the shell is not an oriented surface there).
    """
    _, nb, _, _ = edge_topology(faces, n_vertices)
    h = np.flatnonzero(nb < 0)
    if len(h) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64), 0
    a = faces.reshape(-1)[h]
    b = faces[:, [1, 2, 0]].reshape(-1)[h]
    # next half-edge: the k-th half-edge ending at x continues with the k-th starting at x
    # (any pairing is a valid loop set where several loops touch at a vertex)
    by_start = np.argsort(a, kind="stable")
    by_end = np.argsort(b, kind="stable")
    if not np.array_equal(a[by_start], b[by_end]):
        return None
    nxt = np.empty(len(h), np.int64)
    nxt[by_end] = by_start
    g = coo_matrix((np.ones(len(h), np.int8), (np.arange(len(h)), nxt)), shape=(len(h), len(h)))
    n_loops, loop = connected_components(g, directed=False)
    loop = loop.astype(np.int64)
    # a loop through a vertex twice (holes touching at a vertex) would give its fan edge to
    # that vertex four faces: split such loops into simple ones (rare, and only their half-edges)
    per = np.bincount(loop * np.int64(n_vertices) + a)
    twice = np.unique(np.flatnonzero(per > 1) // n_vertices)
    for lp in twice:
        members = np.flatnonzero(loop == lp)
        h0 = members[0]
        walk = [h0]
        while nxt[walk[-1]] != h0:
            walk.append(nxt[walk[-1]])
        stack, at = [], {}
        for he in walk:
            stack.append(he)
            at.setdefault(a[he], len(stack) - 1)
            if b[he] in at:  # closed a simple sub-loop back to b
                k = at[b[he]]
                sub = stack[k:]
                loop[sub] = n_loops
                n_loops += 1
                for x in sub:
                    at.pop(a[x], None)
                del stack[k:]
    if len(twice):
        _, loop = np.unique(loop, return_inverse=True)
        n_loops = int(loop.max()) + 1
    return a, b, loop.astype(np.int64), int(n_loops)


def boundary_faces(vertices: np.ndarray, faces: np.ndarray, offset: float,
                   which: np.ndarray | None = None, margin: float = 0.1) -> np.ndarray:
    """Which faces separate the outside (``w < 1/2``) from the inside (``w > 1/2``).

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int
        The oriented input (the winding field is theirs).
    offset : float
        Distance in metres off each side of a face centroid where ``w`` is evaluated.
    which : (K,) int, optional
        Evaluate only these faces (default: all).
    margin : float
        Both sides must be at least this far from 1/2 (a loose sheet has ``w`` about
        1/2 on both sides of itself).

    Returns
    -------
    (K,) int8
        +1 where the face's front is outside and back inside (on the boundary,
        outward), -1 where reversed, 0 where it is not on the boundary.
    """
    f = np.asarray(faces, dtype=np.int64)
    sel = np.arange(len(f)) if which is None else np.asarray(which, dtype=np.int64)
    t = vertices[f[sel]]
    c = t.mean(axis=1)
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1), 1e-300)[:, None]
    w = winding_number(vertices, f, np.concatenate([c + offset * n, c - offset * n]))
    front, back = w[: len(sel)], w[len(sel):]
    out = np.zeros(len(sel), np.int8)
    out[(front < 0.5 - margin) & (back > 0.5 + margin)] = 1
    out[(back < 0.5 - margin) & (front > 0.5 + margin)] = -1
    return out


def _close_shell(v: np.ndarray, f: np.ndarray, idx: np.ndarray) -> dict | None:
    """One consistently wound shell ``f[idx]`` closed by fans over its boundary loops.

    Parameters
    ----------
    v : (V, 3) float64
    f : (F, 3) int64
    idx : (K,) int64
        The shell's faces.

    Returns
    -------
    dict or None
        ``vertices`` (U + L, 3): its vertices then one centroid per loop; ``faces`` (K' + H, 3): its
        faces then the caps, closed and consistently wound (not yet outward); ``source`` (K' + H,):
        input face per face, -1 on caps; ``used`` (U,): its vertices' indices into ``v``; ``loop``,
        ``a`` (H,): loop and start vertex (local) of each boundary half-edge; ``n_loops``; ``volume``:
        signed closed volume; ``dropped``: faces dropped for lying on edges of three or more faces.
        None where it cannot be closed (not a union of loops).
    """
    fs = f[idx]
    # faces on an edge shared by three or more faces of this shell (scan overlaps) cannot be
    # part of a 2-manifold: drop them and let their hole be capped
    key = edge_topology(fs, len(v))[0]
    _, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    fan = (cnt[inv] > 2).reshape(-1, 3).any(axis=1)
    if fan.any():
        idx, fs = idx[~fan], fs[~fan]
    if len(fs) == 0:
        return None
    used = np.unique(fs)
    local = np.full(len(v), -1, np.int64)
    local[used] = np.arange(len(used))
    fl = local[fs]
    loops = _cap_loops(fl, len(used))
    if loops is None:
        return None
    a, b, loop, n_loops = loops
    vl = v[used]
    if n_loops:
        cnt = np.bincount(loop, minlength=n_loops)[:, None]
        centre = np.stack([np.bincount(loop, weights=vl[a, k], minlength=n_loops) for k in range(3)], 1) / cnt
        vl = np.vstack([vl, centre])
        fl = np.vstack([fl, np.stack([b, a, len(used) + loop], axis=1)])
    if not edge_topology(fl, len(vl))[3]:
        return None
    return {"vertices": vl, "faces": fl, "source": np.concatenate([idx, np.full(len(a), -1, np.int64)]),
            "used": used, "loop": loop, "a": a, "n_loops": n_loops, "volume": float(signed_volumes(vl, fl)[0]),
            "dropped": int(fan.sum())}


def solidify(vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray | None, diagonal: float) -> RepairedSolid | None:
    """The closed solid ``w > 1/2`` of an open, welded triangle mesh (see the module docstring).

    Parameters
    ----------
    vertices : (V, 3) float64
        Welded positions.
    faces : (F, 3) int64
        Non-degenerate triangles, no duplicates; any winding.
    uv : (V, 2) float64 or None
    diagonal : float
        Bounding-box diagonal (scale of the tolerances).

    Returns
    -------
    RepairedSolid or None
        None when the solid has no volume (below ``SOLID_MIN_VOLUME_RELATIVE``
        times the bounding-box volume) or cannot be made closed.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).copy()
    _, nb, _, _ = edge_topology(f, len(v))
    n_shell, label = _components(nb, len(f))
    order = np.argsort(label, kind="stable")
    bounds = np.searchsorted(label[order], np.arange(n_shell + 1))

    # 1. consistent winding inside each shell, all shells at once: on the double cover (face, flipped?)
    # a consistently wound pair of neighbours joins (f, s)-(g, s), an inconsistent one (f, s)-(g, 1 - s);
    # a shell is orientable where (f, 0) and (f, 1) stay apart, and f is flipped where (f, 1) is in
    # the double-cover component of the shell's first face unflipped
    F = len(f)
    h = np.flatnonzero(nb >= 0)
    h = h[h < nb[h]]
    same = f.reshape(-1)[h] == f.reshape(-1)[nb[h]]  # partners start at one vertex: they run the same way
    fa, fb = h // 3, nb[h] // 3
    src = np.concatenate([fa, fa + F])
    dst = np.concatenate([np.where(same, fb + F, fb), np.where(same, fb, fb + F)])
    g2 = coo_matrix((np.ones(len(src), np.int8), (src, dst)), shape=(2 * F, 2 * F))
    _, cover = connected_components(g2, directed=False)
    root = order[bounds[:-1]]  # first face of each shell
    target = cover[root][label]
    flip = cover[F:] == target
    oriented = ~np.bincount(label, weights=(cover[:F] == cover[F:]), minlength=n_shell).astype(bool)
    f[flip] = f[flip][:, [0, 2, 1]]

    # 3 (sampling). which shells bound the solid: the winding field, sampled on each shell's faces
    lo, hi = v.min(axis=0), v.max(axis=0)
    # two points per sampled face, each costing one solid angle per triangle
    budget = max(tol.WINDING_SAMPLE_WORK // (2 * len(f)), 4 * n_shell)
    per_shell = max(4, budget // max(n_shell, 1))
    rng = np.random.default_rng(0)  # fixed: preparation is deterministic
    samples, owner = [], []
    for s in range(n_shell):
        idx = order[bounds[s]:bounds[s + 1]]
        pick = idx if len(idx) <= per_shell else rng.choice(idx, per_shell, replace=False)
        samples.append(pick)
        owner.append(np.full(len(pick), s))
    samples = np.concatenate(samples)
    owner = np.concatenate(owner)

    # 2. close every orientable shell (caps over its holes): its closed volume's sign
    # says which way it faces, for the field below and for the union
    closed_shells = {}
    for s in np.flatnonzero(oriented):
        got = _close_shell(v, f, order[bounds[s]:bounds[s + 1]])
        if got is not None:
            closed_shells[s] = got
    sign = np.zeros(n_shell, np.int8)
    for s, got in closed_shells.items():
        if abs(got["volume"]) > tol.MIN_FRAGMENT_VOLUME_RELATIVE * diagonal**3:  # else a flat scrap
            sign[s] = 1 if got["volume"] > 0 else -1

    # 3. the field of the closable shells (input faces only, each turned outward)
    live = (sign != 0)[label]
    f_out = f.copy()
    inward = sign[label] < 0
    f_out[inward] = f_out[inward][:, [0, 2, 1]]
    offset = tol.WINDING_OFFSET_RELATIVE * diagonal
    side = np.zeros(len(samples), np.int8)
    keep_faces = np.flatnonzero(live)
    if len(keep_faces):
        remap = np.full(len(f), -1, np.int64)
        remap[keep_faces] = np.arange(len(keep_faces))
        ok = live[samples]
        side[ok] = boundary_faces(v, f_out[keep_faces], offset, remap[samples[ok]])
    on = np.bincount(owner, weights=(side != 0).astype(float), minlength=n_shell)
    tried = np.bincount(owner, minlength=n_shell)
    keep = (sign != 0) & (on >= tol.WINDING_SHELL_FRACTION * np.maximum(tried, 1)) & (on > 0)

    # 4. one outward Manifold per kept shell, merged
    has_uv = uv is not None
    parts, n_caps, n_fan = [], 0, 0
    for s in np.flatnonzero(keep):
        got = closed_shells[s]
        vl, fl, used, loop, a = got["vertices"], got["faces"], got["used"], got["loop"], got["a"]
        n_loops = got["n_loops"]
        if sign[s] < 0:
            fl = fl[:, [0, 2, 1]]
        props = vl
        if has_uv:
            uvl = uv[used]
            if n_loops:
                cnt = np.bincount(loop, minlength=n_loops)[:, None]
                cu = np.stack([np.bincount(loop, weights=uvl[a, k], minlength=n_loops) for k in range(2)], 1) / cnt
                uvl = np.vstack([uvl, cu])
            props = np.hstack([vl, uvl])
        man = m3.Manifold(m3.Mesh64(
            np.ascontiguousarray(props, dtype=np.float64),
            np.ascontiguousarray(fl, dtype=np.uint64),
            face_id=np.ascontiguousarray(got["source"] + 1, dtype=np.uint64),  # 0: cap
        ))
        if man.status() != m3.Error.NoError:
            continue
        n_caps += n_loops
        n_fan += got["dropped"]
        parts.append(man)
    if not parts:
        return None

    # the union resolves shells through each other and buries inner shells and caps
    union = m3.Manifold.batch_boolean(parts, m3.OpType.Add) if len(parts) > 1 else parts[0]
    if union.is_empty() or union.status() != m3.Error.NoError:
        return None
    # zero-area triangles kept to bridge T-junctions are flipped away (same surface, no slivers)
    union = union.remove_degenerates()
    g = union.to_mesh64()
    vp, tri, rep, used, compact = weld_meshgl(g)
    vo = vp[used]
    fo = compact[rep[tri]]
    fid = np.asarray(g.face_id, dtype=np.int64) - 1
    _, _, _, consistent = edge_topology(fo, len(vo))
    volume = float(union.volume())
    box = float(np.prod(hi - lo))
    if not consistent or not volume > tol.SOLID_MIN_VOLUME_RELATIVE * box:
        return None
    cap = fid < 0
    kept = int(len(parts))
    msg = (f"built the solid from the generalized winding number: {kept} of {n_shell} shells bound it"
           f" ({n_shell - kept} loose, flat or buried dropped), {n_caps} holes capped with interior faces,"
           f" shells merged by a boolean union"
           + (f", {n_fan} faces on edges of three or more faces dropped" if n_fan else ""))
    return RepairedSolid(
        vertices=vo[:, :3].copy(),
        faces=fo,
        face_index=np.where(cap, -1, fid),
        cap=cap,
        uv=vo[:, 3:5].copy() if has_uv else None,
        volume=volume,
        message=msg,
    )


def tiles(fragments: list, volume: float, rel: float) -> str | None:
    """Whether closed fragments tile a solid of ``volume`` without overlap; None if they do, else why not.

    The fragments tile it when each is a valid 2-manifold and their volumes sum to ``volume``
    and so does the volume of their union (manifold3d): overlap is exactly sum minus union, and
    what they leave uncovered is ``volume`` minus union.

    Parameters
    ----------
    fragments : list of Fragment
    volume : float
        The solid's volume (m^3).
    rel : float
        Relative tolerance on both volumes.
    """
    vols = np.array([f.volume for f in fragments], dtype=np.float64)
    total = float(vols.sum()) if len(vols) else 0.0
    if not (np.isfinite(vols).all() and (vols > 0).all()):
        return "some fragments have no positive volume"
    if abs(total - volume) > rel * volume:
        return f"fragment volumes sum to {total:.6g} of its {volume:.6g} m^3"
    parts = []
    for fr in fragments:  # one Manifold per fragment (tens of them), no loop over triangles
        v, f = fr.arrays()
        m = m3.Manifold(m3.Mesh64(np.ascontiguousarray(v), np.ascontiguousarray(f, dtype=np.uint64)))
        if m.status() != m3.Error.NoError:
            return "a fragment is not a closed 2-manifold"
        parts.append(m)
    union = float(m3.Manifold.batch_boolean(parts, m3.OpType.Add).volume()) if len(parts) > 1 else total
    if total - union > rel * volume:
        return f"fragments overlap by {total - union:.3g} m^3 ({(total - union) / volume:.2%} of the solid)"
    if volume - union > rel * volume:  # with the two above within rel each, a gap could be up to 2 rel
        return f"fragments leave {volume - union:.3g} m^3 of the solid uncovered ({(volume - union) / volume:.2%})"
    return None
