"""Shadow frustum fitting: it contains the casters, its size is quantised, its centre snapped to whole texels."""
import math

import numpy as np
import pytest

from game.render.shadow import (MIN_RADIUS, caster_box, fit_light, ground_footprint, light_view, quantised_radius,
                                snap_offset)

SIZE = 1024
TO_LIGHT = -np.array([-0.65, -1.0, 0.15]) / np.linalg.norm([-0.65, -1.0, 0.15])   # the renderer's default sun


def fit(positions, radii, focus=(0.0, 0.0, 0.0), max_radius=40.0, to_light=TO_LIGHT):
    return fit_light(np.asarray(positions, float), np.asarray(radii, float), focus, to_light, shadow_size=SIZE,
                     max_radius=max_radius, ground_y=0.0)


def ndc(vp, points):
    p = np.c_[np.asarray(points, float), np.ones(len(points))] @ vp.astype(np.float64).T
    return p[:, :3] / p[:, 3:]


def corners(lo, hi):
    return np.array([[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)])


def random_casters(rng, n):
    return rng.uniform([-3, 0.2, -3], [3, 4, 3], (n, 3)), rng.uniform(0.05, 0.8, n)


def test_caster_box_holds_the_spheres_and_is_clipped_around_the_focus():
    pos = np.array([[0.0, 1.0, 0.0], [2.0, 0.5, -1.0]])
    lo, hi = caster_box(pos, np.array([0.5, 0.25]), (0, 0, 0), 40.0)
    assert np.allclose(lo, [-0.5, 0.25, -1.25]) and np.allclose(hi, [2.25, 1.5, 0.5])
    far = np.array([[100.0, 1.0, 0.0], [0.0, 1.0, 0.0]])
    lo, hi = caster_box(far, np.array([1.0, 1.0]), (0, 0, 0), 10.0)
    assert hi[0] == 10.0 and lo[0] == -1.0
    lo, hi = caster_box(np.array([[50.0, 0.0, 0.0]]), np.array([1.0]), (0, 0, 0), 10.0)   # wholly outside
    assert np.all(hi >= lo + 1e-3 - 1e-12)


@pytest.mark.parametrize("half", [0.01, 0.5, 0.7, 1.0, 1.3, 2.0, 7.77, 39.0])
def test_size_is_quantised_and_never_smaller_than_the_box(half):
    lo = np.zeros(3)
    hi = np.full(3, 2.0 * half / math.sqrt(3.0))          # half diagonal = half
    r = quantised_radius(lo, hi)
    steps = 4.0 * math.log2(r)
    assert abs(steps - round(steps)) < 1e-9                 # a power of 2 ** (1/4)
    want = max(half, MIN_RADIUS)
    assert want - 1e-9 <= r < want * 2 ** 0.25 + 1e-9


def test_frustum_contains_the_casters_box():
    rng = np.random.default_rng(7)
    for trial in range(200):
        pos, rad = random_casters(rng, int(rng.integers(1, 30)))
        lo, hi = caster_box(pos, rad, (0, 0, 0), 40.0)
        light = fit(pos, rad)
        p = ndc(light.view_proj, corners(lo, hi))
        texel_ndc = 2.0 / SIZE                               # the snap moves the window by less than a texel
        assert np.all(np.abs(p[:, :2]) <= 1.0 + texel_ndc), trial
        assert np.all(np.abs(p[:, 2]) <= 1.0), trial
        ground = ndc(light.view_proj, [[(lo[0] + hi[0]) / 2, 0.0, (lo[2] + hi[2]) / 2]])   # depth reaches the ground
        assert abs(ground[0, 2]) <= 1.0


def test_texel_grid_is_fixed_in_the_world():
    """The frustum's edge lies on whole texels along the light's axes, wherever the casters are."""
    rng = np.random.default_rng(1)
    for _ in range(50):
        pos, rad = random_casters(rng, 5)
        light = fit(pos, rad)
        view = light_view(np.zeros(3), TO_LIGHT)             # the light's axes do not depend on the centre
        inv = np.linalg.inv(light.view_proj.astype(np.float64))
        edge = inv @ [-1.0, -1.0, 0.0, 1.0]
        edge = edge[:3] / edge[3]
        for axis in (0, 1):
            k = view[axis, :3] @ edge / light.texel
            assert abs(k - round(k)) < 1e-3, k


def test_sub_texel_moves_keep_the_frustum_or_shift_it_by_one_texel():
    pos = np.array([[0.32, 1.2, -0.4], [1.12, 0.6, 0.2]])     # light x at 0.37 of a texel cell
    rad = np.array([0.5, 0.4])
    base = fit(pos, rad)
    lo, hi = caster_box(pos, rad, (0, 0, 0), 40.0)
    center = (lo + hi) / 2
    view = light_view(center, TO_LIGHT)
    side = view[0, :3]                                       # light x, horizontal and across the light
    assert abs(side[1]) < 1e-6 and abs(side @ TO_LIGHT) < 1e-6
    texel = base.texel
    frac = (side @ center) / texel % 1.0
    dx, _ = snap_offset(view, center, texel)
    assert 0.2 < frac < 0.8 and -texel < dx <= 0.0 and math.isclose(-dx / texel, frac, abs_tol=1e-6)
    probe = [[0.5, 0.0, 0.5], [0.0, 1.0, 0.0]]
    inside = fit(pos + side * (0.5 * (1.0 - frac) * texel), rad)      # stays in the same texel cell
    assert inside.texel == texel
    assert np.allclose(inside.view_proj, base.view_proj, atol=1e-6)
    assert np.allclose(ndc(inside.view_proj, probe), ndc(base.view_proj, probe), atol=1e-6)
    across = fit(pos + side * ((1.0 - frac) + 0.25) * texel, rad)    # crosses one texel edge
    shift = ndc(across.view_proj, probe) - ndc(base.view_proj, probe)
    assert np.allclose(shift[:, 0], -2.0 / SIZE, atol=1e-5) and np.allclose(shift[:, 1:], 0.0, atol=1e-5)


def test_small_growth_keeps_the_texel_size():
    pos = np.array([[0.0, 1.0, 0.0]])
    sizes = {fit(pos, [r]).texel for r in np.linspace(0.9, 0.95, 20)}
    assert len(sizes) == 1


def _assert_shadows_inside(pts, fp):
    """Points (P, 3) cast down the light onto the ground y = 0 all fall inside footprint ``fp`` (4, 2)."""
    t = pts[:, 1] / TO_LIGHT[1]
    shadow = (pts - TO_LIGHT * t[:, None])[:, [0, 2]]
    assert np.all(shadow >= fp[0] - 1e-5) and np.all(shadow <= fp[3] + 1e-5)


def test_ground_footprint_holds_every_shadow_point():
    rng = np.random.default_rng(5)
    for _ in range(50):
        pos, rad = random_casters(rng, 8)
        lo, hi = caster_box(pos, rad, (0, 0, 0), 40.0)
        light = fit(pos, rad)
        fp = ground_footprint(lo, hi, TO_LIGHT, 0.0, light.texel)
        assert fp.shape == (4, 2) and fp.dtype == np.float32
        _assert_shadows_inside(lo + rng.uniform(size=(200, 3)) * (hi - lo), fp)     # points of the box


def test_footprint_with_the_spheres_holds_their_shadows_and_is_no_bigger():
    """Cut down to the spheres' shadows, the footprint still holds every point of every sphere cast
    along the light onto the ground (the renderer skips shadow lookups outside it)."""
    rng = np.random.default_rng(7)
    for _ in range(50):
        pos, rad = random_casters(rng, 8)
        lo, hi = caster_box(pos, rad, (0, 0, 0), 40.0)
        light = fit(pos, rad)
        box = ground_footprint(lo, hi, TO_LIGHT, 0.0, light.texel)
        fp = ground_footprint(lo, hi, TO_LIGHT, 0.0, light.texel, pos, rad)
        assert np.array_equal(fp, light.footprint)
        assert np.all(fp[0] >= box[0]) and np.all(fp[3] <= box[3])
        d = rng.normal(size=(len(pos), 300, 3))
        d *= (rng.uniform(size=(len(pos), 300, 1)) ** (1 / 3)) / np.linalg.norm(d, axis=2, keepdims=True)
        _assert_shadows_inside((pos[:, None, :] + d * np.asarray(rad)[:, None, None]).reshape(-1, 3), fp)
    lo, hi = np.array([-1.0, 0.0, -1.0]), np.array([1.0, 2.0, 1.0])       # one sphere of radius 1 at y = 1
    area = [float(np.prod(f[3] - f[0])) for f in (ground_footprint(lo, hi, TO_LIGHT, 0.0, 0.0),
                                                   ground_footprint(lo, hi, TO_LIGHT, 0.0, 0.0,
                                                                    np.array([[0.0, 1.0, 0.0]]), np.array([1.0])))]
    assert area[1] < 0.8 * area[0]
