"""`shatter fracture MESH --seeds N -o OUT.glb`: fracture a mesh file into a GLB of fragments."""
from __future__ import annotations

import os
import sys
import time
import warnings

import fracture

from game.errors import UsageError

HELP = "fracture a mesh file (OBJ, STL, PLY, GLB) into fragments written as one GLB"
DESCRIPTION = (
    "Fracture MESH with the surface method (the thesis's: 2D Voronoi on XZ, fragments fanned to an apex) "
    "or the volume method (3D Voronoi cells), and write one GLB: one node and mesh per fragment "
    "(fragment_000, ...) with two material slots, 'outside' (the original surface, its UVs) and "
    "'inside' (the new interior faces), and the fragment's volume and centre of mass in the node's extras."
)


def add_arguments(parser):
    parser.add_argument("mesh", metavar="MESH", help="input mesh file (.obj, .stl, .ply, .glb, .gltf, .off)")
    parser.add_argument("--seeds", type=int, default=50, metavar="N", help="number of Voronoi seeds (default 50)")
    parser.add_argument("--method", choices=list(fracture.METHODS), default="surface", help="fracture method (default surface)")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0)")
    parser.add_argument("-o", "--out", required=True, metavar="OUT.glb", help="output GLB file")


def run(args) -> int:
    from game.assets import load_mesh
    from game.export import write_glb

    if args.seeds < 1:
        raise UsageError(f"--seeds must be at least 1, got {args.seeds}")
    if args.seeds > fracture.MAX_SEEDS:
        raise UsageError(f"--seeds must be at most {fracture.MAX_SEEDS}, got {args.seeds}")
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
    try:
        write_glb(pieces, out)
    except OSError as exc:
        raise UsageError(f"cannot write {out}: {exc.strerror or exc}") from None
    tris = sum(len(p.mesh.faces) for p in pieces)
    verts = sum(len(p.mesh.vertices) for p in pieces)
    print(
        f"{os.path.basename(args.mesh)}: {len(pieces)} fragments, {tris} triangles, {verts} vertices, "
        f"{ms:.2f} ms ({args.method}, {args.seeds} seeds, seed {args.seed}) -> {out}"
    )
    return 0
