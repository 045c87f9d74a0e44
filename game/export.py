"""Fragments to a GLB file that tools import as one object per fragment.

Layout: one node per fragment, named ``fragment_000``, ``fragment_001``, ...,
each holding one mesh with up to two primitives that share the fragment's
vertex attributes (POSITION, NORMAL, TEXCOORD_0):

* material ``outside``: the original surface, with the input's UVs;
* material ``inside``: the new interior faces, planar UVs (metres).

A fragment with no interior faces has the ``outside`` primitive only (and one
that is all interior, the ``inside`` one only). The node's ``extras`` hold the
fragment's ``volume`` (m^3) and ``center_mass`` (x, y, z). Normals are the
renderer's (:func:`game.render.packing.pack_mesh`): flat on interior faces,
smooth on the surface except across creases sharper than 35 degrees.

Written with pygltflib: trimesh's exporter writes one primitive per mesh, so
it cannot give a fragment two material slots on one object.
"""
from __future__ import annotations

import numpy as np
import pygltflib as gl

from game.render.packing import pack_mesh

MATERIALS = (
    # name, base colour (linear RGBA), roughness
    ("outside", [200 / 255, 200 / 255, 210 / 255, 1.0], 0.7),
    ("inside", [230 / 255, 120 / 255, 40 / 255, 1.0], 0.95),
)


def fragment_primitives(frag):
    """A fragment's welded vertex attributes and its faces split by material.

    Parameters
    ----------
    frag : fracture.Fragment

    Returns
    -------
    attributes : (V, 8) float32
        position (3), normal (3), uv (2) per welded vertex.
    faces : dict str -> (F_k, 3) uint32
        ``"outside"`` / ``"inside"`` faces into ``attributes``; a material with
        no faces is absent.
    """
    m = frag.mesh
    packed = pack_mesh(m.vertices, m.faces, frag.interior, frag.uv)         # (3F, 10), outward winding
    attrs, corner = np.unique(packed[:, :8], axis=0, return_inverse=True)  # weld equal corners
    tri = corner.reshape(-1, 3).astype(np.uint32)
    inside = packed[0::3, 8] > 0.5
    faces = {}
    for name, mask in (("outside", ~inside), ("inside", inside)):
        if mask.any():
            faces[name] = tri[mask]
    return attrs.astype(np.float32), faces


class _Blob:
    """The GLB's one binary buffer, built as bufferViews and accessors are added."""

    def __init__(self, doc: gl.GLTF2):
        self.doc = doc
        self.chunks: list[bytes] = []
        self.size = 0

    def accessor(self, data: np.ndarray, component: int, kind: str, target: int, bounds: bool = False) -> int:
        raw = np.ascontiguousarray(data).tobytes()
        self.doc.bufferViews.append(gl.BufferView(buffer=0, byteOffset=self.size, byteLength=len(raw), target=target))
        pad = (-len(raw)) % 4                              # every view starts 4-byte aligned
        self.chunks.append(raw + b"\x00" * pad)
        self.size += len(raw) + pad
        acc = gl.Accessor(bufferView=len(self.doc.bufferViews) - 1, componentType=component,
                          count=int(len(data)), type=kind)
        if bounds:                                         # glTF requires min/max on POSITION
            acc.min = data.min(axis=0).astype(float).tolist()
            acc.max = data.max(axis=0).astype(float).tolist()
        self.doc.accessors.append(acc)
        return len(self.doc.accessors) - 1

    def bytes(self) -> bytes:
        return b"".join(self.chunks)


def fragments_gltf(pieces) -> gl.GLTF2:
    """A glTF document of ``pieces`` (list of fracture.Fragment) in the layout of this module."""
    doc = gl.GLTF2(asset=gl.Asset(generator="shatter", version="2.0"), scene=0)
    doc.materials = [
        gl.Material(name=name, doubleSided=False,
                    pbrMetallicRoughness=gl.PbrMetallicRoughness(baseColorFactor=rgba, metallicFactor=0.0,
                                                                 roughnessFactor=rough))
        for name, rgba, rough in MATERIALS
    ]
    material_index = {name: k for k, (name, _, _) in enumerate(MATERIALS)}
    blob = _Blob(doc)
    for i, frag in enumerate(pieces):
        name = f"fragment_{i:03d}"
        attrs, faces = fragment_primitives(frag)
        pos = blob.accessor(attrs[:, 0:3], gl.FLOAT, gl.VEC3, gl.ARRAY_BUFFER, bounds=True)
        nrm = blob.accessor(attrs[:, 3:6], gl.FLOAT, gl.VEC3, gl.ARRAY_BUFFER)
        tex = blob.accessor(attrs[:, 6:8], gl.FLOAT, gl.VEC2, gl.ARRAY_BUFFER)
        prims = [
            gl.Primitive(attributes=gl.Attributes(POSITION=pos, NORMAL=nrm, TEXCOORD_0=tex),
                         indices=blob.accessor(f.reshape(-1), gl.UNSIGNED_INT, gl.SCALAR, gl.ELEMENT_ARRAY_BUFFER),
                         material=material_index[mat], mode=gl.TRIANGLES)
            for mat, f in faces.items()
        ]
        doc.meshes.append(gl.Mesh(name=name, primitives=prims))
        doc.nodes.append(gl.Node(name=name, mesh=len(doc.meshes) - 1, extras={
            "volume": float(frag.volume),
            "center_mass": [float(c) for c in np.asarray(frag.center_mass).reshape(3)],
        }))
    doc.scenes = [gl.Scene(name="fragments", nodes=list(range(len(doc.nodes))))]
    data = blob.bytes()
    doc.buffers = [gl.Buffer(byteLength=len(data))]
    doc.set_binary_blob(data)
    return doc


def write_glb(pieces, path) -> None:
    """Write ``pieces`` (list of fracture.Fragment) to the GLB file ``path``; raises OSError if it cannot."""
    doc = fragments_gltf(pieces)
    data = b"".join(doc.save_to_bytes())
    with open(path, "wb") as fh:
        fh.write(data)
