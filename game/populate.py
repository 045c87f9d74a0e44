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
    return object_shape(spec)[0]


def object_shape(spec: ObjectSpec) -> tuple[trimesh.Trimesh, np.ndarray | None]:
    """The spec's mesh (as :func:`object_mesh`) and its per-face interior mask (:func:`object_solid`)."""
    return object_solid(spec)[:2]


def object_solid(spec: ObjectSpec) -> tuple[trimesh.Trimesh, np.ndarray | None, bool]:
    """The spec's mesh (as :func:`object_mesh`), its per-face interior mask, and whether it was repaired.

    Returns
    -------
    mesh : trimesh.Trimesh
    interior : (F,) bool or None
        True on the faces the repair of an open mesh file added, which lie on none of its faces
        (``fracture.PreparedMesh.face_index == -1``: the winding-number solid's caps,
        ``PreparedMesh.cap``, and trimesh's hole fills): interior material, on the intact object and,
        passed to the fracture, on its fragments. None when there are none (primitives, closed meshes).
    repaired : bool
        The file was not closed as given (open, or open only at its UV seams like pybullet_data's
        duck): the mesh is the library's closed solid of it, and its breaks ask the surface method to
        check that its fans tile that solid (``Destructible.repaired``).
    """
    interior, repaired = None, False
    if spec.shape == "mesh":
        from .assets import load_mesh

        from fracture.prepare import solid_mesh

        # Validated and, where open or inverted, repaired once here (with a
        # FractureWarning), so the body has a real volume and later fractures
        # start from a closed solid. Raises FractureError on a mesh with no volume.
        # The same solid and mask as `shatter bake` (game/bake.py), so baked fragments fit.
        raw = load_mesh(spec.mesh)
        repaired = not raw.is_watertight
        solid, interior = solid_mesh(raw)
        mesh = trimesh.Trimesh(solid.vertices, solid.faces, process=False)
    else:
        mesh = fracture.shape_by_name(spec.shape)
    mesh = mesh.copy()
    scale = np.asarray(spec.scale, dtype=np.float64)
    if not np.allclose(scale, 1.0):
        mesh.apply_transform(np.diag([*scale, 1.0]))   # keeps the face order: the mask still fits
    return mesh, interior, repaired


def destructible_from(spec: ObjectSpec) -> Destructible | None:
    d = spec.destructible
    if d is None:
        return None
    return Destructible(seeds=d.seeds, method=d.method, threshold=d.threshold, density=spec.density,
                        rebreak=d.rebreak, max_depth=d.max_depth, min_volume=d.min_volume, radius=d.radius,
                        support=d.support, damage_radius=d.damage_radius, bond_strength=d.bond_strength,
                        damage_impulse=d.damage_impulse)


def spawn_object(world, spec: ObjectSpec) -> int:
    """Spawn one scenario object; ``spec.position`` places the mesh's own origin."""
    mesh, interior, repaired = object_solid(spec)
    q = Rotation.from_euler("xyz", spec.rotation, degrees=True)
    # spawn_body places the centre of mass, so move the origin-relative COM into world space.
    com_world = np.asarray(spec.position) + q.apply(np.array(mesh.center_mass, dtype=np.float64))
    d = destructible_from(spec)
    if d is not None:
        d.repaired = repaired
    if d is not None and spec.destructible.baked is not None:
        d.baked = str(spec.destructible.baked)
        d.baked_plan = baked_plan(world, spec, mesh, d)
    eid = spawn_body(world, mesh, com_world, orientation=q.as_quat(), density=spec.density,
                     destructible=d, name=spec.name, kind=spec.shape,
                     color=spec.color, static=spec.static, interior=interior)
    if d is not None and interior is not None:
        from .components import Shape
        from .fracture_cost import material_inputs
        from .scene import shape_mesh

        material_inputs(shape_mesh(world.get(eid, Shape)), interior)   # cached now, not in the frame of its break
    return eid


#: Baked fragments fit their object when their box is its box within this fraction of its diagonal (the
#: GLB stores positions as float32), and their volumes add up to its volume as a runtime fracture's must
#: (game.break_plan.VOLUME_SUM_TOLERANCE: the surface method's fans overlap on non-star-shaped meshes).
BAKED_FIT_RELATIVE = 1e-3


def baked_plan(world, spec: ObjectSpec, mesh: trimesh.Trimesh, d: Destructible):
    """The break plan of the object's baked fragments (``[objects.destructible] baked``), made now.

    The GLB's fragments are in the frame of the mesh file they were baked from: they get the object's
    ``scale`` and the same recentring as its body (centre of mass at the origin), and must fit the object
    (:data:`BAKED_FIT_RELATIVE`); colliders and, with the support graph, bonds are computed here once,
    so the break itself runs no fracture (the prefracture of OpenFracture and Blast).

    Raises
    ------
    ScenarioError
        The file is not a GLB of fragments, or its fragments are not this object's.
    """
    where = f"objects.{spec.name}.destructible.baked" if spec.name else "destructible.baked"
    return baked_plan_from_file(world, spec.destructible.baked, mesh, spec.scale, d, where)


def baked_plan_from_file(world, path, mesh: trimesh.Trimesh, scale, d: Destructible, where: str = "baked"):
    """:func:`baked_plan` from a GLB ``path`` for ``mesh`` (the object's mesh, its own frame, already scaled),
    the fragments scaled by ``scale`` (3,); errors name ``where``."""
    from .baked import load_baked
    from .break_plan import ColliderOptions, plan_from_fragments
    from .errors import ScenarioError, UsageError

    try:
        frags = load_baked(path)
    except UsageError as exc:
        raise ScenarioError(f"{where}: {exc}") from None
    scale = np.diag([*np.asarray(scale, dtype=np.float64), 1.0])
    vol, com, _ = fracture.mass_properties_batch([np.asarray(mesh.vertices)], [np.asarray(mesh.faces)])
    moved = []
    for f in frags:   # one trimesh per fragment: their vertex counts differ
        m = f.mesh.copy()
        m.apply_transform(scale)
        m.apply_translation(-com[0])
        v, c, _ = fracture.mass_properties_batch([np.asarray(m.vertices)], [np.asarray(m.faces)])
        moved.append(fracture.Fragment(mesh=m, interior=f.interior, volume=float(v[0]), center_mass=c[0],
                                       hull_vertices=fracture.capped_hull_vertices(np.asarray(m.vertices)), uv=f.uv))
    total = sum(f.volume for f in moved)
    lo = np.min([f.mesh.bounds[0] for f in moved], axis=0)
    hi = np.max([f.mesh.bounds[1] for f in moved], axis=0)
    local = trimesh.Trimesh(np.asarray(mesh.vertices) - com[0], mesh.faces, process=False)
    diag = float(np.linalg.norm(local.bounds[1] - local.bounds[0]))
    off = float(np.abs(np.concatenate([lo - local.bounds[0], hi - local.bounds[1]])).max())
    from .break_plan import VOLUME_SUM_TOLERANCE

    if abs(total - float(vol[0])) > VOLUME_SUM_TOLERANCE * float(vol[0]) or off > BAKED_FIT_RELATIVE * diag:
        raise ScenarioError(f"{where}: the fragments of {path} are not this object's mesh "
                            f"(volume {total:.6g} m^3 against {float(vol[0]):.6g}, boxes {off:.3g} m apart); "
                            "bake the object's own mesh file, at its scale 1")
    options = ColliderOptions.from_settings(world.resources.settings.destruction, bonds=d.support == "graph")
    try:
        plan = plan_from_fragments(moved, local, "baked", len(moved), options)
        plan.baked = True
        return plan
    except ValueError as exc:
        raise ScenarioError(f"{where}: unusable fragments in {path}: {exc}") from None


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
