"""Baked fractures: the fragments of a GLB written by :mod:`game.export` (``shatter fracture``, ``shatter bake``), read back."""
from __future__ import annotations

import os

import numpy as np
import pygltflib as gl
import trimesh

import fracture

from game.errors import UsageError

# numpy dtypes of the glTF accessor component types the export writes (and common readers accept)
_DTYPES = {gl.FLOAT: np.float32, gl.UNSIGNED_INT: np.uint32, gl.UNSIGNED_SHORT: np.uint16, gl.UNSIGNED_BYTE: np.uint8}
_WIDTH = {gl.SCALAR: 1, gl.VEC2: 2, gl.VEC3: 3}


def _accessor(doc: gl.GLTF2, blob: bytes, index: int) -> np.ndarray:
    acc = doc.accessors[index]
    view = doc.bufferViews[acc.bufferView]
    dtype = np.dtype(_DTYPES[acc.componentType])
    width = _WIDTH[acc.type]
    start = (view.byteOffset or 0) + (acc.byteOffset or 0)
    stride = view.byteStride or dtype.itemsize * width
    if stride != dtype.itemsize * width:  # the export writes tightly packed views only
        raise ValueError(f"accessor {index} is interleaved (byteStride {stride})")
    out = np.frombuffer(blob, dtype=dtype, count=acc.count * width, offset=start)
    return out.reshape(acc.count, width) if width > 1 else out


def load_baked(path) -> list[fracture.Fragment]:
    """The fragments of a GLB in the layout of :mod:`game.export`, in node order.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.glb`` written by :func:`game.export.write_glb` (``shatter
        fracture``) or by ``shatter bake``: one node ``fragment_NNN`` per
        fragment, whose mesh has an ``outside`` and / or an ``inside``
        primitive, and ``volume`` / ``center_mass`` in the node's extras.

    Returns
    -------
    list of fracture.Fragment
        One per node of the scene. ``mesh`` is closed: the export's vertices,
        which are split where normals or UVs differ, are welded again by exact
        position (positions are float32 in the file, so equal corners stayed
        equal). ``interior`` is True on the faces of the ``inside``
        primitive; faces come outside first, then inside, so their order
        differs from the fracture's. ``volume`` and ``center_mass`` are the
        extras (the fracture's own float64 values), ``uv`` the file's
        ``TEXCOORD_0`` at the first corner of each welded vertex (exact
        except along a UV seam), ``hull_vertices`` recomputed with
        :func:`fracture.capped_hull_vertices`, ``convex`` None (the file does
        not say).

    Raises
    ------
    UsageError
        A file that cannot be read, is not a GLB, or does not hold fragments
        in this layout; the message names the file and what is missing.
    """
    p = os.fspath(path)
    try:
        doc = gl.GLTF2.load_binary(p)
    except FileNotFoundError:
        raise UsageError(f"{p}: no such file; expected a GLB of baked fragments (shatter bake, shatter fracture)") from None
    except Exception as exc:  # pygltflib raises several kinds on foreign or truncated files
        raise UsageError(f"{p}: cannot read as a GLB ({' '.join(str(exc).split())[:200] or type(exc).__name__})") from None
    blob = doc.binary_blob()
    materials = [m.name for m in doc.materials]
    if blob is None or not {"outside", "inside"} & set(materials):
        raise UsageError(f"{p}: not a GLB of fragments (no binary buffer or no 'outside' / 'inside' materials); "
                         "expected one written by shatter fracture or shatter bake")
    roots = doc.scenes[doc.scene or 0].nodes if doc.scenes else range(len(doc.nodes))
    pieces = []
    for n in roots:
        node = doc.nodes[n]
        extras = node.extras or {}
        if node.mesh is None or "volume" not in extras or "center_mass" not in extras:
            raise UsageError(f"{p}: node {node.name or n} has no mesh or no volume / center_mass extras; "
                             "expected the fragment layout of shatter fracture")
        try:
            start: dict[int, int] = {}  # POSITION accessor -> its first row in verts
            pos, uvs, faces, inside = [], [], [], []
            for prim in doc.meshes[node.mesh].primitives:
                a = prim.attributes.POSITION
                if a not in start:  # the export's two primitives share one set of vertex accessors
                    v = _accessor(doc, blob, a).astype(np.float64)
                    t = prim.attributes.TEXCOORD_0
                    start[a] = sum(len(x) for x in pos)
                    pos.append(v)
                    uvs.append(_accessor(doc, blob, t).astype(np.float64) if t is not None else np.zeros((len(v), 2)))
                faces.append(_accessor(doc, blob, prim.indices).astype(np.int64).reshape(-1, 3) + start[a])
                inside.append(np.full(len(faces[-1]), materials[prim.material] == "inside"))
        except (KeyError, IndexError, ValueError, TypeError) as exc:
            raise UsageError(f"{p}: node {node.name or n}: unreadable geometry ({exc}); "
                             "expected the fragment layout of shatter fracture") from None
        verts = np.concatenate(pos)
        uv = np.concatenate(uvs)
        f = np.concatenate(faces)
        weld, first, inverse = np.unique(verts, axis=0, return_index=True, return_inverse=True)
        f = inverse.reshape(-1)[f]
        mesh = trimesh.Trimesh(weld, f, process=False)
        pieces.append(fracture.Fragment(
            mesh=mesh, interior=np.concatenate(inside), volume=float(extras["volume"]),
            center_mass=np.asarray(extras["center_mass"], dtype=np.float64).reshape(3),
            hull_vertices=fracture.capped_hull_vertices(weld), uv=uv[first],
        ))
    return pieces
