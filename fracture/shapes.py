"""Primitive solids in the project's convention (metres, Y up), as trimesh meshes."""
from __future__ import annotations

import numpy as np
import trimesh

# trimesh builds cylinders along +Z; this turns +Z into +Y (Y up, ground plane XZ).
_Z_TO_Y = trimesh.transformations.rotation_matrix(-np.pi / 2.0, [1.0, 0.0, 0.0])


def cube(size: float = 1.0) -> trimesh.Trimesh:
    """Axis-aligned cube of edge ``size`` centred at the origin (12 triangles)."""
    return trimesh.creation.box(extents=(size, size, size))


def cylinder(radius: float = 0.5, height: float = 2.0, segments: int = 20) -> trimesh.Trimesh:
    """Cylinder along Y centred at the origin; with the defaults it is the thesis's
    Unity-primitive cylinder (radius 0.5, height 2, 20 segments, 80 triangles)."""
    m = trimesh.creation.cylinder(radius=radius, height=height, sections=segments)
    m.apply_transform(_Z_TO_Y)
    return m


def icosphere(radius: float = 0.5, subdivisions: int = 3) -> trimesh.Trimesh:
    """Icosphere; 20 * 4**subdivisions triangles (subdivisions=5 gives 20,480)."""
    return trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)


def sphere(radius: float = 0.5) -> trimesh.Trimesh:
    """A render-quality sphere (icosphere, 320 triangles)."""
    return icosphere(radius, 2)


def by_name(name: str) -> trimesh.Trimesh:
    """``cube`` | ``cylinder`` | ``sphere`` | ``icosphere20k`` with default sizes, or a size sweep:
    ``cylinder<segments>`` (radius 0.5, height 2, e.g. ``cylinder128``) and ``icosphere<subdivisions>``
    (radius 0.5, subdivisions 1..5, e.g. ``icosphere3``)."""
    head, digits = name.rstrip("0123456789"), name[len(name.rstrip("0123456789")):]
    if digits and head == "cylinder" and 3 <= int(digits) <= 4096:
        return cylinder(segments=int(digits))
    if digits and head == "icosphere" and 1 <= int(digits) <= 5:
        return icosphere(0.5, int(digits))
    table = {
        "cube": cube,
        "cylinder": cylinder,
        "sphere": sphere,
        "icosphere20k": lambda: icosphere(0.5, 5),
    }
    if name not in table:
        raise ValueError(f"unknown shape {name!r}; expected one of {', '.join(table)}")
    return table[name]()
