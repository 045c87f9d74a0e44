"""Property-based tests: random convex and non-convex closed meshes, random seed sets.

Meshes: convex hulls of random points (``trimesh.convex.convex_hull``), and
the union / difference of two such hulls (manifold3d through
``trimesh.boolean``). Seeds: a count and a seed, or explicit points (some
outside the mesh, some repeated).

Properties, for both methods:

* nothing but the documented ``FractureError`` is raised;
* every fragment is valid: watertight, consistently wound, positive volume,
  finite coordinates;
* volume is conserved where the method promises it: the surface method on
  star-shaped inputs (convex hulls) to ``tolerances.VOLUME_RELATIVE``, the
  volume method always to 1e-4;
* the surface method puts every input triangle in exactly one fragment.

Examples are derandomized so the normal suite is reproducible; set
``SHATTER_HYPOTHESIS_EXAMPLES=500`` (and optionally ``SHATTER_HYPOTHESIS_RANDOM=1``)
for a longer exploration by hand.
"""
import os
import warnings

import numpy as np
import pytest
import trimesh

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, assume, given, note, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import fracture  # noqa: E402
from fracture import FractureError, FractureWarning  # noqa: E402
from fracture import tolerances as tol  # noqa: E402

_N = int(os.environ.get("SHATTER_HYPOTHESIS_EXAMPLES", "0"))
_RANDOM = os.environ.get("SHATTER_HYPOTHESIS_RANDOM", "") not in ("", "0")


def _settings(n: int):
    return settings(max_examples=_N or n, deadline=None, derandomize=not _RANDOM, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


VOLUME_METHOD_REL = 1e-4


def _hull(seed: int, n: int, scale, offset) -> trimesh.Trimesh:
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(n, 3)) * np.asarray(scale) + np.asarray(offset)
    return trimesh.convex.convex_hull(pts)


@st.composite
def convex_meshes(draw):
    seed = draw(st.integers(0, 2**32 - 1))
    n = draw(st.integers(4, 60))
    scale = draw(st.tuples(*[st.floats(1e-3, 3.0)] * 3))  # slivers included
    offset = draw(st.tuples(*[st.floats(-5.0, 5.0)] * 3))
    m = _hull(seed, n, scale, offset)
    assume(m.is_volume and m.volume > 1e-6 * float(np.prod(scale)))
    return m


@st.composite
def nonconvex_meshes(draw):
    """Union or difference of two random hulls (manifold engine); one closed solid or several."""
    a = draw(convex_meshes())
    seed = draw(st.integers(0, 2**32 - 1))
    ext = a.extents
    rng = np.random.default_rng(seed)
    b = _hull(seed, int(rng.integers(4, 40)), ext * rng.uniform(0.2, 0.7, 3),
              a.centroid + ext * rng.uniform(-0.5, 0.5, 3))
    assume(b.is_volume)
    op = draw(st.sampled_from(["union", "difference"]))
    fn = trimesh.boolean.union if op == "union" else trimesh.boolean.difference
    m = fn([a, b], engine="manifold")
    assume(isinstance(m, trimesh.Trimesh) and len(m.faces) >= 4)
    assume(m.is_watertight and m.volume > 1e-3 * a.volume)
    return m


@st.composite
def seed_sets(draw):
    """Either ``{"n_seeds": n, "seed": s}`` or ``{"points": (S, 3)}`` (inside, outside, repeated)."""
    if draw(st.booleans()):
        return {"n_seeds": draw(st.integers(1, 60)), "seed": draw(st.integers(0, 2**31 - 1))}
    k = draw(st.integers(1, 30))
    u = np.array(draw(st.lists(st.tuples(*[st.floats(-0.2, 1.2)] * 3), min_size=k, max_size=k)), float)
    if k > 2 and draw(st.booleans()):
        u[-1] = u[0]  # a repeated seed
    return {"unit_points": u}


def _fracture(mesh, method, seeds):
    try:  # printed with a failing example, so it can be reproduced outside hypothesis
        note(f"vertices={np.asarray(mesh.vertices).tolist()!r}")
        note(f"faces={np.asarray(mesh.faces).tolist()!r}")
    except hypothesis.errors.InvalidArgument:  # not inside a @given test
        pass
    kw = dict(seeds)
    if "unit_points" in kw:  # points in the mesh's bounding box (and a little outside it)
        lo, hi = mesh.bounds
        kw = {"points": lo + kw.pop("unit_points") * (hi - lo)}
    n = kw.pop("n_seeds", 8)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FractureWarning)
        try:
            return fracture.fracture_mesh(mesh, n, method, **kw)
        except FractureError as exc:  # the documented refusal: allowed, but must say something
            assert str(exc) and "\n" not in str(exc)
            return None


def _check_valid(mesh, pieces, method, conserve_rel=None):
    assert pieces, "a closed mesh with positive volume gave no fragments"
    for p in pieces:
        m = p.mesh
        assert np.isfinite(np.asarray(m.vertices)).all()
        assert m.is_watertight, "fragment not watertight"
        assert m.is_winding_consistent, "fragment winding inconsistent"
        assert p.volume > 0 and m.volume > 0
        assert len(p.interior) == len(m.faces)
    if conserve_rel is not None:
        total = sum(p.volume for p in pieces)
        assert total == pytest.approx(mesh.volume, rel=conserve_rel), (total, mesh.volume)
    if method == "surface":
        src = np.concatenate([p.source_faces for p in pieces])
        assert len(src) == len(mesh.faces) and len(np.unique(src)) == len(mesh.faces)


@_settings(60)
@given(mesh=convex_meshes(), seeds=seed_sets())
def test_surface_convex(mesh, seeds):
    pieces = _fracture(mesh, "surface", seeds)
    assume(pieces is not None)
    _check_valid(mesh, pieces, "surface", conserve_rel=max(tol.VOLUME_RELATIVE, 1e-9))


@_settings(40)
@given(mesh=nonconvex_meshes(), seeds=seed_sets())
def test_surface_nonconvex(mesh, seeds):
    pieces = _fracture(mesh, "surface", seeds)
    assume(pieces is not None)
    _check_valid(mesh, pieces, "surface")


@_settings(30)
@given(mesh=convex_meshes(), seeds=seed_sets())
def test_volume_convex(mesh, seeds):
    pieces = _fracture(mesh, "volume", seeds)
    assume(pieces is not None)
    _check_valid(mesh, pieces, "volume", conserve_rel=VOLUME_METHOD_REL)


@_settings(30)
@given(mesh=nonconvex_meshes(), seeds=seed_sets())
def test_volume_nonconvex(mesh, seeds):
    pieces = _fracture(mesh, "volume", seeds)
    assume(pieces is not None)
    _check_valid(mesh, pieces, "volume", conserve_rel=VOLUME_METHOD_REL)


@_settings(30)
@given(mesh=convex_meshes(), n=st.integers(1, 40), seed=st.integers(0, 2**31 - 1),
       impact=st.tuples(*[st.floats(-0.5, 1.5)] * 3), radius=st.one_of(st.none(), st.floats(0.05, 1.0)))
def test_volume_impact(mesh, n, seed, impact, radius):
    """Impact anywhere (inside, outside: projected with a warning), with and without a radius."""
    lo, hi = mesh.bounds
    c = lo + np.asarray(impact) * (hi - lo)
    r = None if radius is None else radius * float(np.linalg.norm(hi - lo))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FractureWarning)
        try:
            pieces = fracture.fracture_mesh(mesh, n, "volume", seed=seed, impact=c, radius=r)
        except FractureError as exc:
            assert str(exc)
            return
    _check_valid(mesh, pieces, "volume", conserve_rel=VOLUME_METHOD_REL)


def test_refusals_are_counted():
    """The properties above accept FractureError; make sure valid random input is (almost) never refused."""
    refused = 0
    for seed in range(20):
        m = _hull(seed, 30, (1.0, 0.5, 2.0), (0.0, 0.0, 0.0))
        for method in ("surface", "volume"):
            if _fracture(m, method, {"n_seeds": 20, "seed": seed}) is None:
                refused += 1
    assert refused == 0


#: A convex hull found by hypothesis (random exploration): a pinched patch whose one-triangle parts the shared
#: centre sees; the surface method must still conserve its volume.
_HULL_V = [[-1.0298785608548628, -1.4886590659201013, -0.6126192994740253], [1.067149659669609, -0.8599670376018098, -1.628711149867075], [0.23293485656523646, 1.1107309331516448, 1.222621305611541], [-1.4305013374169777, 1.7293867884904448, -0.3120412136001495], [0.013238856890353978, -1.2105645303872437, -1.4487936887407484], [-1.9445469048884045, -1.0050149502107297, -0.9581650978545251], [0.33859777068113256, 1.3778223977599686, -1.3897075417448372], [-1.222348190023808, -0.7650967984775263, -1.6307582311837083], [1.1801776544823586, 0.9024041594273737, -0.131903851662784], [-0.44480062106156515, -1.5335582254986537, -0.6084765300648494], [-0.9969637424160227, -0.7852159231111975, 1.713921863055077], [-0.019461002273320663, 0.39694148657533274, -1.991091915965612], [1.7636105174587604, -1.2476101162043527, -1.4602675059913766], [1.7977065957126181, -2.0755577915036074, 0.41870838659277926], [0.03017864161633048, 2.2490238346975815, -0.3315937054780472], [-1.847152676712283, -0.27650909180453487, -0.07459072521561472], [-2.0731845348755225, -2.2391593249508808, 1.8958958963240298], [-0.4048849920350201, -0.13348320684253237, 1.6661138514329874], [0.8987947755751567, 0.43611782120831966, 0.8149155809974374], [0.18443297501608968, -1.3496039873982495, -1.1907634989359464]]
_HULL_F = [[14, 3, 2], [7, 3, 11], [10, 3, 16], [0, 13, 16], [16, 3, 15], [14, 2, 8], [13, 12, 8], [17, 2, 3], [3, 10, 17], [13, 2, 17], [16, 13, 17], [17, 10, 16], [5, 0, 16], [7, 0, 5], [16, 15, 5], [3, 7, 5], [5, 15, 3], [1, 7, 11], [11, 12, 1], [19, 12, 13], [14, 8, 6], [6, 12, 11], [6, 8, 12], [6, 3, 14], [11, 3, 6], [18, 2, 13], [13, 8, 18], [18, 8, 2], [13, 0, 9], [9, 19, 13], [0, 19, 9], [12, 19, 4], [7, 1, 4], [4, 1, 12], [4, 0, 7], [4, 19, 0]]


def test_surface_convex_regression_pinched_patch():
    mesh = trimesh.Trimesh(_HULL_V, _HULL_F, process=False)
    assert mesh.is_convex and mesh.is_watertight
    pieces = fracture.fracture_mesh(mesh, 2, "surface", seed=6)
    _check_valid(mesh, pieces, "surface", conserve_rel=1e-6)


def test_volume_regression_outside_points():
    v = [[1.9130328605185276, -0.5508428912008189, -0.9725317235804398],
         [0.8416156890970873, -2.406023865130694, -2.2468717767051323],
         [-0.04313580678749687, 0.2512646861757417, -1.3194926177128359],
         [-0.35045634014939, -0.13324561665151677, -0.7924089399109998],
         [-0.7905963013190399, -1.4049319341703332, 0.031295174050334974]]
    f = [[1, 0, 4], [2, 1, 4], [0, 1, 2], [4, 0, 3], [3, 2, 4], [0, 2, 3]]
    mesh = trimesh.Trimesh(v, f, process=False)
    lo, hi = mesh.bounds
    pts = lo + np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.5]]) * (hi - lo)
    pieces = fracture.fracture_mesh(mesh, method="volume", points=pts)
    _check_valid(mesh, pieces, "volume", conserve_rel=VOLUME_METHOD_REL)
