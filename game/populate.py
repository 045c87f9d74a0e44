"""Turn scenario specs into entities: shared by `shatter run`, `shatter play` and the benchmarks."""
from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

import fracture

from .components import Destructible, Transform
from .events import BreakRequest
from .scenario import ObjectSpec, ProjectileSpec, Scenario
from .scene import find_entity, spawn_body, spawn_projectile


def object_mesh(spec: ObjectSpec) -> trimesh.Trimesh:
    """The spec's mesh, scaled, in its own frame (primitives are centred on the origin)."""
    if spec.shape == "mesh":
        from .assets import load_mesh

        # Validated and, where open or inverted, repaired once here (with a
        # FractureWarning), so the body has a real volume and later fractures
        # start from a closed solid. Raises FractureError on a mesh with no volume.
        pm = fracture.prepare_mesh(load_mesh(spec.mesh))
        mesh = trimesh.Trimesh(pm.vertices, pm.faces, process=False)
    else:
        mesh = fracture.shape_by_name(spec.shape)
    mesh = mesh.copy()
    scale = np.asarray(spec.scale, dtype=np.float64)
    if not np.allclose(scale, 1.0):
        mesh.apply_transform(np.diag([*scale, 1.0]))
    return mesh


def destructible_from(spec: ObjectSpec) -> Destructible | None:
    d = spec.destructible
    if d is None:
        return None
    return Destructible(seeds=d.seeds, method=d.method, threshold=d.threshold, density=spec.density,
                        rebreak=d.rebreak, max_depth=d.max_depth, min_volume=d.min_volume, radius=d.radius,
                        support=d.support, damage_radius=d.damage_radius, bond_strength=d.bond_strength)


def spawn_object(world, spec: ObjectSpec) -> int:
    """Spawn one scenario object; ``spec.position`` places the mesh's own origin."""
    mesh = object_mesh(spec)
    q = Rotation.from_euler("xyz", spec.rotation, degrees=True)
    # spawn_body places the centre of mass, so move the origin-relative COM into world space.
    com_world = np.asarray(spec.position) + q.apply(np.array(mesh.center_mass, dtype=np.float64))
    return spawn_body(world, mesh, com_world, orientation=q.as_quat(), density=spec.density,
                      destructible=destructible_from(spec), name=spec.name, kind=spec.shape,
                      color=spec.color, static=spec.static)


def schedule_scenario(world, sc: Scenario) -> None:
    """Queue the scenario's projectiles and scripted breaks on the world's schedule."""
    script = world.resources.script

    def shoot(p: ProjectileSpec):
        return lambda w: spawn_projectile(w, p.position, p.velocity, p.radius, p.mass)

    def request(b):
        def fire(w):
            eid = find_entity(w, b.object)
            if eid is not None:
                point = None if b.point is None else np.asarray(b.point, dtype=np.float64)
                if point is None and b.radius is not None:
                    point = np.asarray(w.get(eid, Transform).position, dtype=np.float64)
                w.events.post(BreakRequest(eid, impact=point, reason="scenario", radius=b.radius))
        return fire

    for p in sc.projectiles:
        script.add(p.time, shoot(p))
    for b in sc.breaks:
        script.add(b.time, request(b))


def populate(world, sc: Scenario) -> dict[str, int]:
    """Spawn every object and schedule every event of ``sc``; returns name -> entity."""
    ids = {spec.name: spawn_object(world, spec) for spec in sc.objects}
    schedule_scenario(world, sc)
    return ids
