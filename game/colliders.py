"""Fragment colliders: pure functions from fracture fragments to shrunk convex pieces (body frame).

Why (thesis 6.3/6.4): fragments fanned to a shared centre have convex hulls
that overlap where a fragment is not convex, and a physics engine pushes
overlapping bodies apart ("exploding" debris). So a convex fragment is its
hull; a non-convex one (a pyramid fan over a bent surface patch, whose single
hull would reach into its neighbours) is a compound of the convex pyramids
``(apex, surface triangle)`` (:func:`collider_pieces`); every piece is inset by
``hull_shrink_m`` (:func:`shrink_piece`), so pieces that shared a face are a
few mm apart, margins included. Where a collider may still reach outside its
fragment, :func:`colliders_disjoint` says so and the break's fragments start as
ghosts (game/systems/ghosts.py).
"""
from __future__ import annotations

import numpy as np
from fracture import capped_hull_vertices

from .settings import DestructionSettings

_D = DestructionSettings  # the defaults below are the settings' defaults


def shrink_piece(points: np.ndarray, inset: float, min_scale: float = _D.hull_shrink_min_scale) -> np.ndarray:
    """Scale a convex piece about its vertex centroid so every face moves inward by at least ``inset``.

    With pybullet's 1 mm convex margin added outside every hull, an inset of
    3 mm leaves a gap of about 4 mm between two pieces that shared a face. A
    piece thinner than that is scaled by ``min_scale`` at most (never collapsed).
    """
    from scipy.spatial import ConvexHull

    pts = np.asarray(points, dtype=np.float64)
    if inset <= 0:
        return pts
    try:
        h = ConvexHull(pts)
    except Exception:
        return pts
    hv = pts[h.vertices]
    c = hv.mean(axis=0)
    dist = -(h.equations[:, :3] @ c + h.equations[:, 3])
    dmin = float(dist.min())
    if not np.isfinite(dmin) or dmin <= 0:
        return hv
    s = max(1.0 - inset / dmin, min_scale)
    return c + (hv - c) * s


def collider_pieces(frag, verts, faces, volume, com, max_pieces: int = 16) -> list[np.ndarray]:
    """Convex pieces (body frame, relative to ``com``) whose union is the fragment's collider.

    A convex fragment (hull volume = its volume) is its own hull. A non-convex
    fragment that is star-shaped from an apex (every surface-method fragment)
    is split into the tetrahedra ``(apex, surface triangle)``, which are exactly
    the thesis's per-triangle pyramids and do not overlap those of any other
    fragment; with more than ``max_pieces`` triangles, angularly adjacent
    triangles are grouped (recursive median split of their directions from the
    apex) and each group's hull with the apex is one piece. Anything else falls
    back to the convex hull.
    """
    hull = np.asarray(frag.hull_vertices, dtype=np.float64)
    apex = frag.apex
    if apex is None or max_pieces <= 1:
        return [hull - com]
    try:
        from scipy.spatial import ConvexHull

        hvol = ConvexHull(hull).volume
    except Exception:
        return [hull - com]
    if abs(hvol - volume) <= 1e-6 * max(volume, 1e-300):
        return [hull - com]
    apex = np.asarray(apex, dtype=np.float64)
    interior = np.asarray(frag.interior, dtype=bool)
    tri = verts[faces[~interior]]                      # (k, 3, 3) surface triangles
    if len(tri) == 0:
        return [hull - com]
    det = np.einsum("ij,ij->i", tri[:, 0] - apex, np.cross(tri[:, 1] - apex, tri[:, 2] - apex))
    tri = tri[det > 1e-12 * max(volume, 1e-300)]
    if len(tri) == 0:
        return [hull - com]
    if len(tri) <= max_pieces:
        groups = [np.array([i]) for i in range(len(tri))]
    else:
        d = tri.mean(axis=1) - apex
        d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
        groups = [np.arange(len(tri))]
        while len(groups) < max_pieces:
            j = max(range(len(groups)), key=lambda g: len(groups[g]))
            g = groups[j]
            if len(g) < 2:
                break
            x = d[g] - d[g].mean(axis=0)
            axis = np.linalg.svd(x, full_matrices=False)[2][0]
            order = g[np.argsort(x @ axis)]
            groups[j:j + 1] = [order[: len(g) // 2], order[len(g) // 2:]]
    out = []
    for g in groups:
        pts = np.vstack([apex[None], tri[g].reshape(-1, 3)])
        if len(pts) > 64:
            pts = capped_hull_vertices(pts)
        out.append(pts - com)
    return out


def _shrink_scale(dmin: np.ndarray, inset: float, min_scale: float) -> np.ndarray:
    """Scale factors about the centroid that move faces at least ``dmin`` away inward by ``inset``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        s = 1.0 - inset / dmin
    s = np.where(np.isfinite(s), s, 1.0)
    return np.where(dmin > 0, np.maximum(s, min_scale), 1.0)


def collider_pieces_batch(frags, verts, faces, vols, coms, hulls, max_pieces: int = _D.collider_pieces,
                          inset: float = _D.hull_shrink_m, min_scale: float = _D.hull_shrink_min_scale,
                          convex_tolerance: float = _D.collider_convex_tolerance, with_paths: bool = False):
    """Shrunk convex collider pieces (body frame) of every fragment, mostly in one numpy pass.

    Same colliders as :func:`collider_pieces` followed by :func:`shrink_piece`,
    without qhull where the fracture told us enough:

    * a fragment the fracture reports convex (``fragment.convex``; the surface
      method does) is one piece, its collider points scaled about their
      centroid; the inset distance is measured to the fragment's own face
      planes, which for a convex solid are its hull's planes (capped collider
      points lie inside them, so the gap to a sibling is never smaller);
    * a non-convex star-shaped fragment with at most ``max_pieces`` surface
      triangles is the compound of its pyramids ``(apex, triangle)``; a
      tetrahedron's centroid lies ``3 V / (4 A_i)`` from face i, so the inset
      is exact and vectorised over all pyramids of the break;
    * a non-convex fragment whose hull is within ``convex_tolerance`` of its
      volume (a slight bend: hull volume <= (1 + tol) x volume) is one piece,
      its hull inset against the hull's own planes (qhull) - a compound costs
      the narrowphase one convex test per piece and pair, and the few mm its
      hull may reach into a neighbour are left to the ghost filter (siblings
      ignore each other until they have moved apart). Off by default: in a
      resting pile such siblings never move apart and sink into each other;
    * anything else (unknown convexity: the volume method; more triangles
      than ``max_pieces``) takes the general path (qhull), whose pieces are
      groups of angularly adjacent pyramids, at most ``max_pieces`` of them.

    Returns a list with, per fragment, an (H, 3) array (one convex piece) or a
    list of them (a compound); with ``with_paths``, also a list of the path each
    fragment took: ``"convex"`` and ``"pyramids"`` colliders lie inside their
    own fragment, ``"hull"`` and ``"general"`` ones may reach outside it.
    """
    n = len(frags)
    out: list = [None] * n
    convex_ids, pyr_ids, slow_ids, hull_ids = [], [], [], []
    pyr_tris = []
    for i, f in enumerate(frags):
        cv = f.convex
        apex = f.apex
        if max_pieces <= 1 or cv is True:
            convex_ids.append(i)
            continue
        if cv is False and convex_tolerance > 0 and _nearly_convex(hulls[i], vols[i], convex_tolerance):
            hull_ids.append(i)
            continue
        if cv is False and apex is not None:
            interior = np.asarray(f.interior, dtype=bool)
            tri = verts[i][faces[i][~interior]]
            a = np.asarray(apex, dtype=np.float64)
            det = np.einsum("ij,ij->i", tri[:, 0] - a, np.cross(tri[:, 1] - a, tri[:, 2] - a))
            tri = tri[det > 1e-12 * max(vols[i], 1e-300)]
            if 0 < len(tri) <= max_pieces:
                pyr_ids.append(i)
                pyr_tris.append(np.concatenate([np.broadcast_to(a - coms[i], (len(tri), 1, 3)), tri - coms[i]], axis=1))
                continue
        slow_ids.append(i)
    if convex_ids:
        if max_pieces <= 1:
            # the thesis's single hull: shrink against the hull itself (qhull), the fragment may be non-convex
            for i in convex_ids:
                out[i] = shrink_piece(hulls[i], inset, min_scale)
        else:
            hc = np.array([len(hulls[i]) for i in convex_ids])
            hstart = np.concatenate([[0], np.cumsum(hc)[:-1]])
            hpts = np.concatenate([hulls[i] for i in convex_ids])
            cents = np.add.reduceat(hpts, hstart, axis=0) / hc[:, None]
            counts = np.array([len(faces[i]) for i in convex_ids])
            tris = np.concatenate([verts[i][faces[i]] - coms[i] for i in convex_ids])
            owner = np.repeat(np.arange(len(convex_ids)), counts)
            nrm = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
            ln = np.linalg.norm(nrm, axis=1)
            ok = ln > 0
            dist = np.full(len(tris), np.inf)
            dist[ok] = np.einsum("ij,ij->i", nrm[ok], tris[ok, 0] - cents[owner[ok]]) / ln[ok]
            dmin = np.minimum.reduceat(dist, np.concatenate([[0], np.cumsum(counts)[:-1]]))
            scale = _shrink_scale(dmin, inset, min_scale)
            own = np.repeat(np.arange(len(convex_ids)), hc)
            shrunk = cents[own] + (hpts - cents[own]) * scale[own, None]
            for i, piece in zip(convex_ids, np.split(shrunk, np.cumsum(hc)[:-1])):
                out[i] = piece
    if pyr_ids:
        tet = np.concatenate(pyr_tris)                      # (T, 4, 3): apex, a, b, c (body frame)
        counts = [len(t) for t in pyr_tris]
        x, a, b, c = tet[:, 0], tet[:, 1], tet[:, 2], tet[:, 3]
        vol6 = np.abs(np.einsum("ij,ij->i", a - x, np.cross(b - x, c - x)))
        area2 = np.stack([np.linalg.norm(np.cross(b - a, c - a), axis=1), np.linalg.norm(np.cross(b - x, c - x), axis=1),
                          np.linalg.norm(np.cross(a - x, c - x), axis=1), np.linalg.norm(np.cross(a - x, b - x), axis=1)], 1)
        # distance centroid -> face i = h_i / 4 = (3 V / A_i) / 4 = vol6 / (4 * area2_i)
        dmin = vol6 / (4.0 * np.maximum(area2.max(axis=1), 1e-300))
        scale = _shrink_scale(dmin, inset, min_scale)
        cen = tet.mean(axis=1)
        shrunk = cen[:, None, :] + (tet - cen[:, None, :]) * scale[:, None, None]
        start = 0
        for i, k in zip(pyr_ids, counts):
            out[i] = list(shrunk[start:start + k])
            start += k
    for i in hull_ids:
        out[i] = shrink_piece(hulls[i], inset, min_scale)
    for i in slow_ids:
        pcs = collider_pieces(frags[i], verts[i], faces[i], vols[i], coms[i], max_pieces)
        pcs = [shrink_piece(pc, inset, min_scale) for pc in pcs]
        out[i] = pcs[0] if len(pcs) == 1 else pcs
    if not with_paths:
        return out
    paths = [""] * n
    # max_pieces <= 1 puts every fragment on the "convex" list, but its single hull may reach outside it
    for ids, name in ((convex_ids, "convex" if max_pieces > 1 else "hull"), (pyr_ids, "pyramids"),
                      (hull_ids, "hull"), (slow_ids, "general")):
        for i in ids:
            paths[i] = name
    return out, paths


def colliders_disjoint(frags, method: str, paths) -> bool:
    """Whether the colliders of one break provably do not touch each other at release.

    True when the fragments tile the solid without overlap (every volume-method
    cell; surface-method fragments when all share one apex, the thesis's centre
    C: those with their own apex on a non-star input may overlap) and every
    collider lies inside its own fragment, inset (``paths`` from
    :func:`collider_pieces_batch`: "convex" or "pyramids"). Then no sibling
    pair starts in contact and the ghost filter, with its pairwise overlap
    tests in the frames after the break, is not needed.
    """
    if any(p not in ("convex", "pyramids") for p in paths):
        return False
    if method == "volume":
        return True
    apexes = [f.apex for f in frags]
    if any(a is None for a in apexes):
        return False
    a = np.asarray(apexes, dtype=np.float64)
    return bool(np.all(a == a[0]))


def _nearly_convex(hull: np.ndarray, volume: float, tolerance: float) -> bool:
    """Whether the convex hull of ``hull`` has at most ``(1 + tolerance) x volume``."""
    from scipy.spatial import ConvexHull

    try:
        return ConvexHull(np.asarray(hull, dtype=np.float64)).volume <= (1.0 + tolerance) * volume
    except Exception:
        return False


def obj_chunks(pieces, centers) -> list[str]:
    """Per fragment, the Wavefront text of its convex pieces in the parent's frame, position independent
    (faces by relative, negative indices), so an island's collider file is its members' texts joined
    (:meth:`game.physics.Physics.compound_shape_from_text`). ``pieces`` (N,): per fragment an (H, 3) hull or a list of
    them, relative to its centre; ``centers`` (N, 3) those centres in the parent's frame.

    Made where the break is planned (the fracture worker), off the frame: formatting ~2,000 points is
    half of a 90-piece island's collider cost. Also every compound file pybullet reads
    (:meth:`game.physics.Physics._write_compound`)."""
    out = []
    centers = np.asarray(centers, dtype=np.float64).reshape(-1, 3)
    for pc, c in zip(pieces, centers):
        hulls = pc if isinstance(pc, (list, tuple)) else [pc]
        text = []
        for h in hulls:
            h = np.asarray(h, dtype=np.float64).reshape(-1, 3) + c
            n = len(h)
            # Bullet's loader adds every face corner to the piece's hull, then reduces it to its hull
            # (read in PhysicsServerCommandProcessor.cpp): faces that name each point once are enough,
            # and a third of a fan's corners (88 pieces of 16 points: 5.2 -> 4.1 ms a compound)
            tri = (np.minimum(np.arange(-(-n // 3) * 3), n - 1) - n).reshape(-1, 3)
            text.append("o p\n")
            text.append(("v %.9g %.9g %.9g\n" * n) % tuple(h.ravel().tolist()))
            text.append(("f %d %d %d\n" * len(tri)) % tuple(tri.ravel().tolist()))
        out.append("".join(text))
    return out
