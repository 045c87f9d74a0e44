"""Input preparation shared by every fracture method.

:func:`prepare_mesh` turns whatever triangle mesh the caller passes into a
clean, closed, outward-wound indexed triangle set:

1. validation: no faces, NaN/inf coordinates, bad indices -> FractureError;
2. welding: vertices sharing a position (within ``WELD_RELATIVE`` of the
   bounding-box diagonal) become one vertex; real meshes split vertices at UV
   seams and normal creases, which would otherwise leave every piece open;
3. degenerate triangles (repeated vertex after welding, or area below
   ``DEGENERATE_AREA_RELATIVE * diag**2``) are dropped, unused vertices removed;
4. closure: every undirected edge must be shared by exactly two faces with
   opposite directions. Open or inconsistently wound meshes are repaired with
   trimesh (merge_vertices, fill_holes, fix_normals) and a FractureWarning;
   meshes that stay open become the solid where their generalized winding
   number exceeds 1/2 (:mod:`fracture.solid_repair`: shells capped and
   merged, caps marked in ``PreparedMesh.cap``), with a FractureWarning;
   meshes that enclose no volume that way (a plane, loose triangles, flat
   panels) and closed bodies touching along edges (which the volume method
   merges itself) raise UnrepairableMeshError (a FractureError);
5. orientation: bodies with negative signed volume (inverted winding) are
   flipped, with a FractureWarning; zero volume raises FractureError.

A mesh closed by welding alone but open where vertices with different UVs meet (UV seams, as
trimesh's ``is_watertight`` sees the file) is flagged ``PreparedMesh.seams`` (no repair, no
warning): the surface method checks its fans there (:func:`fracture.fracture_mesh`).
:func:`solid_mesh` gives the prepared solid as a mesh with its repair faces as an interior mask,
for callers that keep the solid (the game's object, ``shatter bake``).

Only numpy, scipy and trimesh are used here (manifold3d in :mod:`fracture.solid_repair`).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import trimesh

from . import tolerances as tol
from .errors import FractureError, FractureWarning, UnrepairableMeshError
from .topology import components as _components, edge_topology, signed_volumes

__all__ = ["PreparedMesh", "prepare_mesh", "solid_mesh", "weld", "edge_topology", "signed_volumes", "n_bodies"]


@dataclass(eq=False)
class PreparedMesh:
    """A validated, welded, closed, outward-wound triangle mesh.

    Attributes
    ----------
    vertices : (V, 3) float64
        Welded vertex positions, same frame as the input.
    faces : (F, 3) int64
        Triangles into ``vertices``, counter-clockwise seen from outside.
    uv : (V, 2) float64 or None
        Per welded vertex texture coordinate (from the input's
        ``mesh.visual.uv``). Where welding merged vertices carrying different
        UVs (a seam) the UV of the first merged input vertex is kept; use
        ``corner_uv`` for seam-exact UVs. None when the input has no UVs.
    corner_uv : (F, 3, 2) float64 or None
        Texture coordinate of every face corner as in the input (seam exact).
        Rows of faces added by hole filling are NaN. None when no UVs.
    face_index : (F,) int64
        For every face, the index of the input face it comes from, or -1 for a
        face added by repair (hole filling).
    volume : float
        Enclosed volume in m^3 (> 0).
    diagonal : float
        Bounding-box diagonal length (scale for relative tolerances).
    edges_sorted : (F * 3,) int64
        Undirected edge key ``min(a, b) * V + max(a, b)`` of face edge
        ``(faces[f, k], faces[f, (k + 1) % 3])`` at position ``3 * f + k``.
    edge_neighbour : (F * 3,) int64
        For the same position, the index ``3 * g + j`` of the opposite
        half-edge (the other face sharing that edge). The mesh is closed and
        manifold, so every half-edge has exactly one partner.
    repairs : list of str
        Human-readable descriptions of what was repaired (empty when nothing).
    warned : list of str
        The entries of ``repairs`` that were announced with a FractureWarning,
        in order (dropping degenerate triangles is recorded but not warned about).
    cap : (F,) bool or None
        True on faces that close an open input where its solid's boundary
        does not lie on it (hole rims, shells through shells; see
        :mod:`fracture.solid_repair`): fracture methods give them interior
        material. None when the mesh needed no such closure.
    seams : bool
        The input is open as given and closed only by welding vertices whose UVs differ (UV
        seams: trimesh's ``is_watertight`` says False, as for pybullet_data's ``duck.obj``).
        The surface method then checks that its fans tile the solid, as for any input that was
        not closed as given (:func:`fracture.fracture_mesh`). False for meshes without UVs
        (an STL's split corners are no seam) and for repaired meshes (``repairs``, ``cap``).
    """

    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray | None
    corner_uv: np.ndarray | None
    face_index: np.ndarray
    volume: float
    diagonal: float
    edges_sorted: np.ndarray
    edge_neighbour: np.ndarray
    repairs: list = field(default_factory=list)
    warned: list = field(default_factory=list)
    cap: np.ndarray | None = None
    seams: bool = False

    @property
    def face_neighbours(self) -> np.ndarray:
        """(F, 3) int64: the face across edge k of face f."""
        return (self.edge_neighbour // 3).reshape(-1, 3)


_P1, _P2, _P3 = np.int64(73856093), np.int64(19349663), np.int64(83492791)


def weld(vertices: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """Merge vertices whose positions quantise to the same ``eps`` grid cell.

    Parameters
    ----------
    vertices : (N, 3) float
    eps : float
        Quantisation step in metres (> 0).

    Returns
    -------
    keep : (V,) int64
        Index into ``vertices`` of the representative of each welded vertex
        (the lowest input index of its group), in increasing order.
    inverse : (N,) int64
        Welded index of every input vertex; ``vertices[keep][inverse]``
        reproduces ``vertices`` to within ``eps``.
    """
    v = np.asarray(vertices, dtype=np.float64)
    n = len(v)
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    q = np.floor((v - v.min(axis=0)) / eps + 0.5).astype(np.int64)
    with np.errstate(over="ignore"):
        h = q[:, 0] * _P1 + q[:, 1] * _P2 + q[:, 2] * _P3
    order = np.argsort(h, kind="stable")
    hs = h[order]
    new = np.empty(n, dtype=bool)
    new[0] = True
    np.not_equal(hs[1:], hs[:-1], out=new[1:])
    if new.all():  # already welded: identity
        return np.arange(n, dtype=np.int64), np.arange(n, dtype=np.int64)
    gid = np.cumsum(new) - 1
    first = order[new]
    qs = q[order]
    if not (qs == q[first][gid]).all():  # hash collision: exact (slower) path
        _, first, inv = np.unique(q, axis=0, return_index=True, return_inverse=True)
        inv = inv.reshape(-1)
        # renumber by first occurrence so the result is order-stable
        rank = np.empty(len(first), np.int64)
        rank[np.argsort(first, kind="stable")] = np.arange(len(first))
        return np.sort(first).astype(np.int64), rank[inv]
    # groups numbered in increasing order of their lowest input index
    rank = np.empty(len(first), np.int64)
    srt = np.argsort(first, kind="stable")
    rank[srt] = np.arange(len(first))
    inverse = np.empty(n, np.int64)
    inverse[order] = rank[gid]
    return first[srt].astype(np.int64), inverse


def n_bodies(prep: PreparedMesh) -> int:
    """Number of edge-connected bodies (closed shells) of a prepared mesh."""
    return int(_components(prep.edge_neighbour, len(prep.faces))[0])


def _input_uv(mesh: trimesh.Trimesh):
    vis = getattr(mesh, "visual", None)
    uv = getattr(vis, "uv", None) if vis is not None and getattr(vis, "kind", None) == "texture" else None
    if uv is None:
        return None
    uv = np.asarray(uv, dtype=np.float64)
    if uv.ndim != 2 or uv.shape[0] != len(mesh.vertices) or uv.shape[1] < 2 or not np.isfinite(uv).all():
        return None
    return uv[:, :2]


def prepare_mesh(mesh: trimesh.Trimesh) -> PreparedMesh:
    """Validate, weld, clean and orient a mesh for fracturing.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Any triangle mesh; it is not modified.

    Returns
    -------
    PreparedMesh
        Closed, consistently wound, outward-facing mesh; see its attributes.

    Raises
    ------
    FractureError
        No faces, non-finite coordinates, face indices out of range, or (near)
        zero volume.
    UnrepairableMeshError
        A mesh that stays open (or non-manifold) after repair; a FractureError.

    Warns
    -----
    FractureWarning
        When the input was open / inconsistently wound and repaired, or had
        inverted winding and was flipped. ``PreparedMesh.repairs`` lists the same.
    """
    if not isinstance(mesh, trimesh.Trimesh):
        raise FractureError(f"mesh must be a trimesh.Trimesh, got {type(mesh).__name__}")
    verts = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces)
    if faces.size == 0 or faces.ndim != 2 or faces.shape[1] != 3:
        raise FractureError(f"mesh has no triangles (faces shape {faces.shape}); a closed triangle mesh is needed")
    if len(faces) > tol.MAX_TRIANGLES:
        raise FractureError(f"mesh has {len(faces)} triangles; at most {tol.MAX_TRIANGLES} are accepted")
    if verts.ndim != 2 or verts.shape[1] != 3 or len(verts) < 4:
        raise FractureError(f"mesh has {len(verts)} vertices; a closed solid needs at least 4")
    if not np.isfinite(verts).all():
        bad = int((~np.isfinite(verts).all(axis=1)).sum())
        raise FractureError(f"mesh has {bad} vertices with NaN or infinite coordinates")
    faces = faces.astype(np.int64, copy=False)
    if faces.min() < 0 or faces.max() >= len(verts):
        raise FractureError(f"mesh face indices out of range 0..{len(verts) - 1}")
    repairs: list[str] = []
    warned: list[str] = []
    uv_in = _input_uv(mesh)
    corner_uv = uv_in[faces] if uv_in is not None else None

    used = np.unique(faces)
    lo, hi = verts[used].min(axis=0), verts[used].max(axis=0)
    diag = float(np.linalg.norm(hi - lo))
    if not diag > 0:
        raise FractureError("mesh has zero extent (all vertices at one point)")

    # 2. weld
    keep, inverse = weld(verts, tol.WELD_RELATIVE * diag)
    v = verts[keep]
    f = inverse[faces]
    uv = uv_in[keep] if uv_in is not None else None
    face_index = np.arange(len(f), dtype=np.int64)

    # 3. degenerate triangles, unused vertices
    t = v[f]
    area2 = np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    good = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])
    good &= area2 > 2.0 * tol.DEGENERATE_AREA_RELATIVE * diag * diag
    if not good.all():
        n_bad = int((~good).sum())
        if n_bad == len(f):
            raise FractureError("every triangle of the mesh is degenerate (zero area)")
        f = f[good]
        face_index = face_index[good]
        if corner_uv is not None:
            corner_uv = corner_uv[good]
        repairs.append(f"dropped {n_bad} degenerate triangles")
    used = np.zeros(len(v), dtype=bool)
    used[f.reshape(-1)] = True
    if not used.all():
        remap = np.cumsum(used) - 1
        v = v[used]
        f = remap[f]
        if uv is not None:
            uv = uv[used]

    # 4. closure and winding. Duplicate triangles (same three vertices, any order)
    # are only looked for when the edges do not pair up, so closed meshes pay nothing.
    key, nb, closed, consistent = edge_topology(f, len(v))
    closed_as_welded = bool(consistent)
    if not consistent:
        _, first = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
        if len(first) < len(f):
            first.sort()
            n_dup = len(f) - len(first)
            f = f[first]
            face_index = face_index[first]
            if corner_uv is not None:
                corner_uv = corner_uv[first]
            msg = f"mesh had {n_dup} duplicate triangles (same three vertices); removed them"
            repairs.append(msg)
            warned.append(msg)
            warnings.warn(msg, FractureWarning, stacklevel=2)
            key, nb, closed, consistent = edge_topology(f, len(v))
    if not consistent:
        n_open = int((nb < 0).sum())
        was_open = not closed
        what = f"open or non-manifold ({n_open} unpaired half-edges)" if was_open else "inconsistently wound"
        m = trimesh.Trimesh(v, f, process=False, validate=False)
        n0 = len(f)
        m.merge_vertices()
        trimesh.repair.fill_holes(m)
        # fix_normals only flips faces: where fill_holes left edges unpaired it cannot close the
        # mesh, and it is the slow part (seconds on a scanned mesh), so it runs only where it can help
        if edge_topology(np.asarray(m.faces, dtype=np.int64), len(m.vertices))[2]:
            trimesh.repair.fix_normals(m, multibody=True)
        v2 = np.asarray(m.vertices, dtype=np.float64)
        f2 = np.asarray(m.faces, dtype=np.int64)
        key, nb, closed, consistent = edge_topology(f2, len(v2))
        if not consistent:
            err = UnrepairableMeshError(
                f"mesh is {what} and trimesh could not repair it "
                f"({int((nb < 0).sum())} unpaired half-edges remain); a closed (watertight) mesh is needed",
                open_edges=was_open,
            )
            if not was_open:
                raise err
            if _closed_bodies(mesh, inverse):
                # closed bodies touching along edges: the volume method unions them as before
                err.closed_bodies = True
                raise err
            # from the welded faces before degenerate triangles were dropped: zero-area triangles that
            # bridge T-junctions (panels meeting mid-edge) carry the connectivity the solid needs
            return _prepare_open(verts[keep], inverse[faces], uv_in[keep] if uv_in is not None else None,
                                 diag, what, repairs, warned, err)
        added = len(f2) - n0
        if added < 0 or len(v2) != len(v):
            # repair changed the vertex set or removed faces: per-vertex data is no longer aligned
            uv = None
            corner_uv = None
            face_index = np.full(len(f2), -1, np.int64) if added < 0 else np.concatenate([face_index, np.full(added, -1, np.int64)])
        else:
            face_index = np.concatenate([face_index, np.full(added, -1, np.int64)])
            if corner_uv is not None and added:
                corner_uv = np.concatenate([corner_uv, np.full((added, 3, 2), np.nan)])
        v, f = v2, f2
        msg = f"mesh was {what}; repaired with trimesh (fill_holes added {max(added, 0)} faces, fix_normals)"
        repairs.append(msg)
        warned.append(msg)
        warnings.warn(msg, FractureWarning, stacklevel=2)

    # 5. orientation per body
    n_comp, labels = _components(nb, len(f))
    vols = signed_volumes(v, f, labels, n_comp)
    eps_vol = tol.MIN_FRAGMENT_VOLUME_RELATIVE * diag**3
    inv_bodies = vols < -eps_vol
    if inv_bodies.any():
        flip = inv_bodies[labels]
        f = f.copy()
        f[flip] = f[flip][:, [0, 2, 1]]
        if corner_uv is not None:
            corner_uv = corner_uv.copy()
            corner_uv[flip] = corner_uv[flip][:, [0, 2, 1]]
        key, nb, closed, consistent = edge_topology(f, len(v))
        vols = np.abs(vols)
        msg = f"{int(inv_bodies.sum())} of {n_comp} bodies had inverted winding (inward normals); flipped"
        repairs.append(msg)
        warned.append(msg)
        warnings.warn(msg, FractureWarning, stacklevel=2)
    volume = float(vols.sum())
    if not volume > eps_vol:
        raise FractureError(f"mesh encloses zero volume ({volume:.3g} m^3); a solid with positive volume is needed")
    seams = closed_as_welded and uv_in is not None and _uv_seams_open(faces, inverse, uv_in, face_index)
    return PreparedMesh(
        vertices=v,
        faces=f,
        uv=uv,
        corner_uv=corner_uv,
        face_index=face_index,
        volume=volume,
        diagonal=diag,
        edges_sorted=key,
        edge_neighbour=nb,
        repairs=repairs,
        warned=warned,
        seams=seams,
    )


def _uv_seams_open(faces: np.ndarray, inverse: np.ndarray, uv: np.ndarray, face_index: np.ndarray) -> bool:
    """Whether the kept input faces stay open when vertices are merged by position *and* UV.

    That is trimesh's own idea of the file (its ``merge_vertices`` keeps vertices with different
    UVs apart, so ``is_watertight`` is False along a UV seam).

    Parameters
    ----------
    faces : (N_f, 3) int64
        The input's faces (into its own vertices).
    inverse : (N_v,) int64
        Welded index of every input vertex (:func:`weld`).
    uv : (N_v, 2) float64
        The input's per-vertex UVs.
    face_index : (F,) int64
        The input faces the prepared mesh kept.
    """
    q = np.column_stack([inverse, np.round(uv * 1e9)]).astype(np.float64)
    _, ids = np.unique(q, axis=0, return_inverse=True)
    ids = ids.reshape(-1)
    if int(ids.max()) + 1 == int(inverse.max()) + 1:  # no vertex split by UV: closed as the welded mesh is
        return False
    return not edge_topology(ids[faces[face_index]], int(ids.max()) + 1)[2]


def solid_mesh(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, np.ndarray | None]:
    """The solid :func:`prepare_mesh` makes of ``mesh``, as a mesh, with its repair faces marked interior.

    What a caller that keeps the solid itself (the game's object, a baked library) fractures with
    ``fracture_mesh(solid, interior=mask)``: the faces a repair added (trimesh's hole fills, the
    winding-number solid's caps; ``face_index == -1``) lie on no input face and are interior
    material, on the solid and on every fragment of it.

    Parameters
    ----------
    mesh : trimesh.Trimesh

    Returns
    -------
    solid : trimesh.Trimesh
        ``PreparedMesh.vertices`` / ``faces`` (``process=False``), with the prepared per-vertex UVs
        as its ``visual.uv`` where the input had UVs.
    interior : (F,) bool or None
        True on the repair faces; None when there are none: the mesh was closed as given, or its
        solid's boundary lies wholly on its faces, so ``PreparedMesh.cap`` marks nothing (the shared
        ``wallhole.obj``: one of its two shells bounds the solid, the other is dropped, no hole capped).

    Raises
    ------
    FractureError
        As :func:`prepare_mesh` (and its FractureWarnings).
    """
    pm = prepare_mesh(mesh)
    visual = trimesh.visual.TextureVisuals(uv=pm.uv) if pm.uv is not None else None
    solid = trimesh.Trimesh(pm.vertices, pm.faces, visual=visual, process=False)
    added = np.asarray(pm.face_index) < 0
    return solid, (added if added.any() else None)


def _closed_bodies(mesh: trimesh.Trimesh, inverse: np.ndarray) -> bool:
    """Whether the mesh is several bodies (by stored vertex index) that are each closed once welded.

    Those are what the volume method merges with a boolean union
    (``fracture.volume.solid``): they keep that path.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The input (its faces define the bodies by shared vertex indices).
    inverse : (N,) int64
        Welded index of every input vertex (:func:`weld`).
    """
    try:
        body = trimesh.graph.connected_component_labels(mesh.face_adjacency, node_count=len(mesh.faces))
    except Exception:  # pragma: no cover - trimesh internals
        return False
    n_body = int(body.max()) + 1 if len(body) else 0
    if n_body < 2 or n_body > tol.MAX_UNION_BODIES:
        return False
    f = inverse[np.asarray(mesh.faces, dtype=np.int64)]
    n_v = int(inverse.max()) + 1
    key = edge_topology(f, n_v)[0]
    # every (body, edge) pair must occur exactly twice: each body closed on its own
    pair = np.repeat(body, 3) * np.int64(n_v) ** 2 + key
    _, counts = np.unique(pair, return_counts=True)
    return bool((counts == 2).all())


def _prepare_open(v, f, uv, diag, what, repairs, warned, err) -> PreparedMesh:
    """The PreparedMesh of an open mesh: its generalized-winding-number solid (:mod:`fracture.solid_repair`).

    Parameters
    ----------
    v : (V, 3) float64
        Welded vertices.
    f : (F, 3) int64
        Welded input faces (one per input face, degenerate ones included).
    uv : (V, 2) float64 or None
    diag : float
    what : str
        How the mesh is broken, for the warning.
    repairs, warned : list of str
        Appended to (and returned in the PreparedMesh).
    err : UnrepairableMeshError
        Raised when the mesh encloses no volume (today's message).
    """
    # triangles with a repeated vertex and duplicates carry nothing; zero-area ones with three
    # distinct vertices stay (manifold3d collapses them once the solid is built)
    distinct = np.flatnonzero((f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0]))
    _, first = np.unique(np.sort(f[distinct], axis=1), axis=0, return_index=True)
    face_index = distinct[np.sort(first)]
    f = f[face_index]
    from .solid_repair import solidify  # on first use: it imports manifold3d, closed meshes never need it

    rs = solidify(v, f, uv, diag)
    if rs is None:
        raise err
    key, nb, _, consistent = edge_topology(rs.faces, len(rs.vertices))
    if not consistent:  # pragma: no cover - solidify checks this
        raise err
    fi = np.where(rs.cap, -1, face_index[np.maximum(rs.face_index, 0)])
    msg = f"mesh is {what}; {rs.message}"
    repairs.append(msg)
    warned.append(msg)
    warnings.warn(msg, FractureWarning, stacklevel=3)
    return PreparedMesh(
        vertices=rs.vertices,
        faces=rs.faces,
        uv=rs.uv,
        corner_uv=None if rs.uv is None else np.where(rs.cap[:, None, None], np.nan, rs.uv[rs.faces]),
        face_index=fi,
        volume=rs.volume,
        diagonal=diag,
        edges_sorted=key,
        edge_neighbour=nb,
        repairs=repairs,
        warned=warned,
        cap=rs.cap,
    )
