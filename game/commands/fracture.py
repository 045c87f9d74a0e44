"""`shatter fracture MESH --seeds N -o OUT.glb`: fracture a mesh file into a GLB of fragments."""
from __future__ import annotations

import os
import sys
import time
import warnings

import numpy as np
import trimesh

from game.errors import UsageError

HELP = "fracture a mesh file (OBJ, STL, PLY, GLB) into fragments written as one GLB"
DESCRIPTION = (
    "Fracture MESH with the surface method (the thesis's: 2D Voronoi on XZ, fragments fanned to an apex) "
    "or the volume method (3D Voronoi cells), and write every fragment as its own node of one GLB; "
    "original surface and new interior faces get separate PBR materials."
)

_OUTSIDE = trimesh.visual.material.PBRMaterial(
    name="outside", baseColorFactor=[200, 200, 210, 255], metallicFactor=0.0, roughnessFactor=0.7
)
_INSIDE = trimesh.visual.material.PBRMaterial(
    name="inside", baseColorFactor=[230, 120, 40, 255], metallicFactor=0.0, roughnessFactor=0.95
)


def add_arguments(parser):
    parser.add_argument("mesh", metavar="MESH", help="input mesh file (.obj, .stl, .ply, .glb, .gltf, .off)")
    parser.add_argument("--seeds", type=int, default=50, metavar="N", help="number of Voronoi seeds (default 50)")
    parser.add_argument("--method", choices=["surface", "volume"], default="surface", help="fracture method (default surface)")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0)")
    parser.add_argument("-o", "--out", required=True, metavar="OUT.glb", help="output GLB file")


def fragment_scene(pieces) -> trimesh.Scene:
    """One node per fragment (``fragment_000`` ...), with child geometries
    ``fragment_000_outside`` (original surface, input UVs) and
    ``fragment_000_inside`` (interior faces, planar UVs from world position)."""
    from fracture.finish import planar_uv

    scene = trimesh.Scene()
    for i, frag in enumerate(pieces):
        node = f"fragment_{i:03d}"
        scene.graph.update(frame_to=node, frame_from=scene.graph.base_frame, matrix=np.eye(4))
        m = frag.mesh
        v = np.asarray(m.vertices)
        f = np.asarray(m.faces)
        inside = np.asarray(frag.interior, dtype=bool)
        for part, mask, mat in (("outside", ~inside, _OUTSIDE), ("inside", inside, _INSIDE)):
            if not mask.any():
                continue
            pf = f[mask]
            if part == "outside" and frag.uv is not None:
                used, inv = np.unique(pf, return_inverse=True)
                pv, pfi, uv = v[used], inv.reshape(-1, 3), frag.uv[used]
            else:  # unshared corners so every face gets its own planar projection
                pv = v[pf].reshape(-1, 3)
                pfi = np.arange(len(pv)).reshape(-1, 3)
                n = np.repeat(np.asarray(m.face_normals)[mask], 3, axis=0)
                uv = planar_uv(pv, n)
            g = trimesh.Trimesh(pv, pfi, process=False)
            g.visual = trimesh.visual.TextureVisuals(uv=uv, material=mat)
            scene.add_geometry(g, node_name=f"{node}_{part}", geom_name=f"{node}_{part}", parent_node_name=node)
    return scene


def run(args) -> int:
    import fracture
    from fracture import tolerances as tol

    from game.assets import load_mesh

    if args.seeds < 1:
        raise UsageError(f"--seeds must be at least 1, got {args.seeds}")
    if args.seeds > tol.MAX_SEEDS:
        raise UsageError(f"--seeds must be at most {tol.MAX_SEEDS}, got {args.seeds}")
    out = args.out
    if os.path.splitext(out)[1].lower() != ".glb":
        raise UsageError(f"output must be a .glb file, got {out!r}")
    outdir = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(outdir):
        raise UsageError(f"output folder {outdir} does not exist")
    mesh = load_mesh(args.mesh)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", fracture.FractureWarning)
        t0 = time.perf_counter()
        pieces = fracture.fracture_mesh(mesh, n_seeds=args.seeds, method=args.method, seed=args.seed)
        ms = (time.perf_counter() - t0) * 1e3
    for w in caught:
        if issubclass(w.category, fracture.FractureWarning):
            print(f"warning: {w.message}", file=sys.stderr)
    if not pieces:
        raise UsageError("fracturing produced no fragments")
    scene = fragment_scene(pieces)
    try:
        scene.export(out, file_type="glb")
    except OSError as exc:
        raise UsageError(f"cannot write {out}: {exc.strerror or exc}") from None
    tris = sum(len(p.mesh.faces) for p in pieces)
    verts = sum(len(p.mesh.vertices) for p in pieces)
    print(
        f"{os.path.basename(args.mesh)}: {len(pieces)} fragments, {tris} triangles, {verts} vertices, "
        f"{ms:.2f} ms ({args.method}, {args.seeds} seeds, seed {args.seed}) -> {out}"
    )
    return 0
