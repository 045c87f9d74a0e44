"""Asset loading for the game and the CLI."""
from __future__ import annotations

import os

import numpy as np
import trimesh

from game.errors import UsageError

#: Mesh file extensions accepted by :func:`load_mesh` (all read by trimesh).
MESH_EXTENSIONS = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")


def load_mesh(path) -> trimesh.Trimesh:
    """Load a triangle mesh file as one :class:`trimesh.Trimesh`.

    Parameters
    ----------
    path : str or os.PathLike
        OBJ, STL, PLY, GLB/GLTF or OFF file. A file holding a scene (several
        meshes, e.g. a GLB) is flattened into one mesh with the scene
        transforms applied (``trimesh.load(..., force="mesh")``).

    Returns
    -------
    trimesh.Trimesh
        Loaded with ``process=False`` (vertices as in the file, UVs kept);
        the fracture library welds and validates it.

    Raises
    ------
    UsageError
        Missing or empty file, unsupported extension, unreadable file, no triangles,
        NaN / infinite coordinates. The message names the file and the problem.
    """
    p = os.fspath(path)
    ext = os.path.splitext(p)[1].lower()
    if ext not in MESH_EXTENSIONS:
        raise UsageError(f"{p}: unsupported mesh format {ext or '(no extension)'!r}; expected one of {', '.join(MESH_EXTENSIONS)}")
    if not os.path.exists(p):
        raise UsageError(f"{p}: no such file")
    if not os.path.isfile(p):
        raise UsageError(f"{p}: not a file")
    try:
        size = os.path.getsize(p)
    except OSError as exc:
        raise UsageError(f"{p}: cannot read: {exc.strerror or exc}") from None
    if size == 0:
        raise UsageError(f"{p}: file is empty (0 bytes); expected a mesh")
    try:
        mesh = trimesh.load(p, force="mesh", process=False)
    except PermissionError:
        raise UsageError(f"{p}: cannot read: permission denied") from None
    except Exception as exc:  # trimesh raises many kinds on bad files
        if isinstance(exc, ImportError):  # a format sniffer's optional dependency: the file was not recognised
            msg = "the file is not a valid mesh of this format"
        else:
            msg = " ".join(str(exc).split())[:200] or type(exc).__name__
        raise UsageError(f"{p}: cannot read as a {ext} mesh ({msg})") from None
    if isinstance(mesh, trimesh.Scene):  # older trimesh versions
        geoms = [g for g in mesh.dump() if isinstance(g, trimesh.Trimesh)]
        mesh = trimesh.util.concatenate(geoms) if geoms else None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise UsageError(f"{p}: file contains no triangles")
    if not np.isfinite(np.asarray(mesh.vertices)).all():
        raise UsageError(f"{p}: mesh has NaN or infinite vertex coordinates")
    return mesh
