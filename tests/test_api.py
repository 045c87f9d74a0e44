"""fracture.api and the package surface: dispatch to the methods, precompute, sample_seeds,
clear_caches, fracture_mesh(stats=), the public names, and the layering of fracture/ (no import cycle)."""
import ast
import warnings
from pathlib import Path

import numpy as np
import pytest
import trimesh

import fracture
from fracture import FractureError, FractureWarning, UnrepairableMeshError

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "fracture"


def _same_fragments(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        for u, v in zip(x.arrays(), y.arrays()):
            np.testing.assert_array_equal(u, v)
        np.testing.assert_array_equal(x.interior, y.interior)
        np.testing.assert_array_equal(x.hull_vertices, y.hull_vertices)
        assert x.volume == y.volume and x.convex == y.convex


# ---------------------------------------------------------------- layering


def _module_graph() -> dict:
    """Module name -> the fracture modules it imports (anywhere in its body, function-level imports included)."""
    mods = {}
    for p in PACKAGE.rglob("*.py"):
        parts = list(p.relative_to(ROOT).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        mods[".".join(parts[:-1] if is_pkg else parts)] = (p, is_pkg)
    graph = {}
    for name, (path, is_pkg) in mods.items():
        pkg = name if is_pkg else name.rsplit(".", 1)[0]
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                for alias in node.names:
                    sub = f"{target}.{alias.name}"
                    dep = sub if sub in mods else target  # "from . import x" depends on x, not on the package
                    if dep in mods and dep != name:
                        deps.add(dep)
            elif isinstance(node, ast.Import):
                deps.update(a.name for a in node.names if a.name in mods and a.name != name)
        graph[name] = deps
    return graph


def _cycle(graph: dict):
    state: dict = {}

    def visit(n, path):
        state[n] = "open"
        for d in sorted(graph[n]):
            if state.get(d) == "open":
                return path + [n, d]
            if d not in state:
                found = visit(d, path + [n])
                if found:
                    return found
        state[n] = "done"
        return None

    for n in sorted(graph):
        if n not in state:
            found = visit(n, [])
            if found:
                return found
    return None


def test_import_graph_of_fracture_is_acyclic():
    graph = _module_graph()
    assert {"fracture.api", "fracture.prepare", "fracture.volume.dispatch", "fracture.volume.solid"} <= set(graph)
    assert _cycle(graph) is None, " -> ".join(_cycle(graph))
    # the layers: preparation and the record types import no method; the methods do not import the entry point
    for leaf in ("fracture.prepare", "fracture.errors", "fracture.fragment", "fracture.tolerances", "fracture.shapes"):
        assert not graph[leaf] & {"fracture.api", "fracture.surface", "fracture.volume"}, leaf
    for name, deps in graph.items():
        if name.startswith("fracture.volume") or name == "fracture.surface":
            assert "fracture.api" not in deps and "fracture" not in deps, name
    assert "fracture.surface" not in set().union(*(d for n, d in graph.items() if n.startswith("fracture.volume")))


def test_the_cycle_check_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_volume_package_files_stay_small():
    for p in (PACKAGE / "volume").glob("*.py"):
        assert len(p.read_text().splitlines()) <= 800, p.name


# ---------------------------------------------------------------- public names


def test_public_names():
    expected = {"fracture_mesh", "precompute", "sample_seeds", "clear_caches", "prepare_mesh", "PreparedMesh",
                "Fragment", "FractureError", "UnrepairableMeshError", "FractureWarning", "ImpactSnapWarning",
                "METHODS", "MAX_SEEDS", "MAX_TRIANGLES", "capped_hull_vertices", "fragment_arrays",
                "mass_properties", "mass_properties_batch", "shape_by_name", "cube", "cylinder", "icosphere", "sphere",
                "Bonds", "bonds", "bonds_from_arrays"}
    assert set(fracture.__all__) == expected
    for name in fracture.__all__:
        assert getattr(fracture, name) is not None
    assert fracture.METHODS == ("surface", "volume")
    assert issubclass(UnrepairableMeshError, FractureError) and issubclass(FractureError, ValueError)
    assert issubclass(fracture.ImpactSnapWarning, FractureWarning)
    for name in ("fracture_mesh", "precompute", "sample_seeds", "clear_caches", "prepare_mesh", "capped_hull_vertices",
                 "fragment_arrays", "mass_properties", "mass_properties_batch", "shape_by_name"):
        assert getattr(fracture, name).__doc__, name
    assert "(V, 3) float64" in fracture.Fragment.arrays.__doc__ and "convex : bool or None" in fracture.Fragment.__doc__


# ---------------------------------------------------------------- dispatch


def test_dispatch_reaches_each_method_unchanged():
    from fracture.surface import fracture_surface
    from fracture.volume import fracture_volume_detailed

    cyl = fracture.cylinder()
    _same_fragments(fracture.fracture_mesh(cyl, 12, "surface", seed=3), fracture_surface(cyl, 12, np.random.default_rng(3)))
    _same_fragments(fracture.fracture_mesh(cyl, 12, "volume", seed=3),
                    fracture_volume_detailed(cyl, 12, np.random.default_rng(3)).fragments)
    pts = np.array([[-0.2, 0.0, 0.0], [0.2, 0.1, 0.0], [0.0, -0.5, 0.1]])
    _same_fragments(fracture.fracture_mesh(cyl, method="volume", points=pts),
                    fracture_volume_detailed(cyl, 0, None, points=pts).fragments)
    # a generator and its integer seed are the same randomness
    _same_fragments(fracture.fracture_mesh(cyl, 12, "volume", seed=np.random.default_rng(3)),
                    fracture.fracture_mesh(cyl, 12, "volume", seed=3))


def _closed_meshes():
    """Closed inputs that are not star-shaped (the surface method uses its own apexes there) or that a
    repair closes: pybullet's bunny, a torus, the bunny as an STL reader gives it (every corner its own
    vertex), a cube with one side's triangle missing (trimesh's fill_holes closes it), and the duck
    welded by position (no UVs)."""
    import pybullet_data

    d = Path(pybullet_data.getDataPath())
    bunny = trimesh.load(d / "bunny.obj", force="mesh", process=False)
    tri = np.asarray(bunny.vertices)[np.asarray(bunny.faces)]
    soup = trimesh.Trimesh(tri.reshape(-1, 3), np.arange(3 * len(tri)).reshape(-1, 3), process=False)
    box = fracture.cube()
    duck = trimesh.load(d / "duck.obj", force="mesh", process=False)
    _, first, inv = np.unique(np.asarray(duck.vertices), axis=0, return_index=True, return_inverse=True)
    duck = trimesh.Trimesh(np.asarray(duck.vertices)[first], inv.reshape(-1)[np.asarray(duck.faces)], process=False)
    return {"bunny": bunny, "torus": trimesh.creation.torus(1.0, 0.35, 24, 12), "stl_bunny": soup,
            "one_hole": trimesh.Trimesh(box.vertices, box.faces[1:], process=False), "duck": duck}


@pytest.mark.parametrize("name", ["bunny", "torus", "stl_bunny", "one_hole", "duck"])
def test_closed_meshes_take_today_s_path_byte_for_byte(name):
    """Issue 18: a mesh closed as given (or by trimesh's hole filling) is fractured by the methods
    themselves, untouched by the open-mesh solid or its checks: the same arrays, both methods, also
    where the surface method's fans do not tile it (bunny, torus, duck)."""
    from fracture.surface import fracture_surface
    from fracture.volume import fracture_volume_detailed

    mesh = _closed_meshes()[name]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for n in (10, 50):
            _same_fragments(fracture.fracture_mesh(mesh, n, "surface", seed=n),
                            fracture_surface(mesh, n, np.random.default_rng(n)))
            _same_fragments(fracture.fracture_mesh(mesh, n, "volume", seed=n),
                            fracture_volume_detailed(mesh, n, np.random.default_rng(n)).fragments)
    said = [str(w.message) for w in caught]
    assert not any("falling back" in m or "winding number" in m for m in said), said


def test_stats_are_filled_by_the_volume_method_only():
    convex, many, general, surface = {}, {}, {}, {"kept": 1}
    fracture.fracture_mesh(fracture.cylinder(), 10, "volume", seed=0, stats=convex)
    fracture.fracture_mesh(fracture.icosphere(0.5, 3), 10, "volume", seed=0, stats=many)
    fracture.fracture_mesh(trimesh.creation.torus(1.0, 0.35, 24, 12), 10, "volume", seed=0, stats=general)
    fracture.fracture_mesh(fracture.cylinder(), 10, "surface", seed=0, stats=surface)
    assert convex == {"free_cells": 0, "booleans": 0, "boolean_triangles": 0, "convex": True}
    assert many == {"free_cells": 0, "booleans": 0, "boolean_triangles": 0, "convex_many": True}
    # a non-convex solid takes the clipping path (fracture/volume/clipped.py); cells it cannot finish exactly
    # go to booleans, and are counted
    assert general.get("clipped") and general["booleans"] == general["clipped_redo"] and "convex" not in general
    assert surface == {"kept": 1}


def test_unrepairable_mesh_falls_back_by_type():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    sheet = trimesh.Trimesh(v, [[0, 1, 2], [1, 3, 2]], process=False)
    with pytest.warns(FractureWarning, match="falling back to the surface method"):
        with pytest.raises(UnrepairableMeshError, match="could not repair it"):
            fracture.fracture_mesh(sheet, 4, "volume", seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", FractureWarning)  # the surface method does not fall back
        with pytest.raises(UnrepairableMeshError):
            fracture.fracture_mesh(sheet, 4, "surface", seed=0)


def test_precompute_caches_and_follows_changes():
    from fracture import surface

    m = fracture.cylinder()
    fracture.precompute(m)
    assert surface._CACHE_KEY in m._cache.cache
    before = fracture.fracture_mesh(m, n_seeds=10, seed=0)
    m.vertices = m.vertices * 2.0  # the mesh changes: its cache is dropped, the next fracture prepares again
    after = fracture.fracture_mesh(m, n_seeds=10, seed=0)
    assert sum(p.volume for p in after) == pytest.approx(8.0 * sum(p.volume for p in before), rel=1e-9)
    with pytest.raises(FractureError, match="unknown method"):
        fracture.precompute(m, "nope")


def test_precompute_volume_and_clear_caches():
    from fracture.volume import solid

    m = fracture.icosphere(0.5, 2)
    fracture.clear_caches()
    assert len(solid._CACHE) == 0
    fracture.precompute(m, "volume")
    assert len(solid._CACHE) == 1
    first = fracture.fracture_mesh(m, 8, "volume", seed=1)
    fracture.clear_caches()
    assert len(solid._CACHE) == 0
    _same_fragments(fracture.fracture_mesh(m, 8, "volume", seed=1), first)  # prepared again, same result


# ---------------------------------------------------------------- sample_seeds


def test_sample_seeds_are_the_seeds_the_volume_method_places():
    from fracture.volume import fracture_volume_detailed

    for m in (fracture.cylinder(), fracture.icosphere(0.5, 3), trimesh.creation.torus(1.0, 0.35, 24, 12)):
        s = fracture.sample_seeds(m, 25, seed=4)
        assert s.shape == (25, 3) and s.dtype == np.float64
        np.testing.assert_array_equal(s, fracture_volume_detailed(m, 25, np.random.default_rng(4)).seeds)
        np.testing.assert_array_equal(s, fracture.sample_seeds(m, 25, np.random.default_rng(4)))
        assert m.contains(s).all()
        # fed back as points: the same fracture
        _same_fragments(fracture.fracture_mesh(m, method="volume", points=s), fracture.fracture_mesh(m, 25, "volume", seed=4))


@pytest.mark.parametrize("args, match", [
    ((fracture.cube(), 0), "n_seeds must be at least 1"),
    ((fracture.cube(), 2.5), "n_seeds must be an integer"),
    (("cube", 5), "mesh must be a trimesh.Trimesh"),
])
def test_sample_seeds_checks_its_arguments(args, match):
    with pytest.raises(FractureError, match=match):
        fracture.sample_seeds(*args)
    with pytest.raises(FractureError, match="seed must be"):
        fracture.sample_seeds(fracture.cube(), 5, seed=-1)


def test_repaired_is_checked_and_keeps_the_fallback_of_the_file_it_came_from():
    """``fracture_mesh(solid, interior=mask, repaired=True)`` (the solid of an open file, as the game and
    ``shatter bake`` keep it): the surface method falls back where its fans do not tile it, as for the file;
    where they tile it (a star-shaped solid) nothing changes; anything but a bool is refused."""
    from fracture.prepare import solid_mesh

    box = fracture.cube()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FractureWarning)
        solid, mask = solid_mesh(trimesh.Trimesh(box.vertices, box.faces[2:], process=False))
    _same_fragments(fracture.fracture_mesh(solid, 12, "surface", seed=1, interior=mask, repaired=True),
                    fracture.fracture_mesh(solid, 12, "surface", seed=1, interior=mask))
    with pytest.raises(FractureError, match="repaired must be True or False"):
        fracture.fracture_mesh(solid, 12, "surface", seed=1, repaired="yes")
    # an open bowl's solid is not star-shaped about its vertex mean: the thesis fans overlap there
    s = trimesh.creation.icosphere(3)
    bowl = trimesh.Trimesh(s.vertices, s.faces[s.triangles_center[:, 1] < 0.3], process=False)
    lump = trimesh.creation.box(extents=(0.3, 0.3, 1.6)).apply_translation((0.0, -0.9, 0.0))
    mesh = trimesh.util.concatenate([bowl, lump])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FractureWarning)
        solid, mask = solid_mesh(mesh)
        plain = fracture.fracture_mesh(solid, 20, "surface", seed=2, interior=mask)
    vol = fracture.prepare_mesh(solid).volume
    assert mask is not None
    assert abs(sum(p.volume for p in plain) - vol) > 1e-3 * vol       # the thesis path: fans do not tile it
    with pytest.warns(FractureWarning, match="repaired open mesh's solid.*falling back to the volume method"):
        pieces = fracture.fracture_mesh(solid, 20, "surface", seed=2, interior=mask, repaired=True)
    assert sum(p.volume for p in pieces) == pytest.approx(vol, rel=1e-6)
    assert all(p.mesh.is_watertight for p in pieces)
