"""Camera matrices, projection round trips, picking rays, orbit/zoom/pan."""
import numpy as np
import pytest

from game.render.camera import Camera, gl_bytes


def test_target_projects_to_screen_centre():
    cam = Camera(eye=(5, 4, 6), target=(0, 1, 0), aspect=16 / 9)
    x, y, z = cam.project(cam.target, 1280, 720)
    assert x == pytest.approx(640, abs=1e-3) and y == pytest.approx(360, abs=1e-3)
    assert -1 < z < 1


def test_matrices_are_float32_and_upload_column_major():
    cam = Camera()
    for m in (cam.view, cam.projection, cam.view_projection):
        assert m.dtype == np.float32 and m.shape == (4, 4)
    b = np.frombuffer(gl_bytes(cam.view), np.float32)
    assert np.allclose(b.reshape(4, 4).T, cam.view)


def test_view_maps_eye_to_origin_looking_down_minus_z():
    cam = Camera(eye=(1, 2, 3), target=(1, 2, -7))
    v = cam.view.astype(np.float64)
    assert np.allclose(v @ [1, 2, 3, 1], [0, 0, 0, 1], atol=1e-6)
    assert np.allclose(v @ [1, 2, -7, 1], [0, 0, -10, 1], atol=1e-5)


@pytest.mark.parametrize("px", [(0, 0), (640, 360), (1279, 719), (100, 600)])
def test_ray_passes_through_the_pixel(px):
    cam = Camera(eye=(8, 6, 10), target=(0, 0.5, 0), aspect=1280 / 720)
    origin, d = cam.ray(px[0], px[1], 1280, 720)
    assert np.linalg.norm(d) == pytest.approx(1.0)
    p = origin + d * 7.0
    x, y, _ = cam.project(p, 1280, 720)
    assert x == pytest.approx(px[0], abs=1e-2) and y == pytest.approx(px[1], abs=1e-2)


def test_centre_ray_points_at_target():
    cam = Camera(eye=(3, 3, 3), target=(0, 0, 0), aspect=1.0)
    origin, d = cam.ray(50, 50, 100, 100)
    assert np.allclose(d, -np.ones(3) / np.sqrt(3), atol=1e-6)


def test_orbit_keeps_distance_and_target():
    cam = Camera(eye=(0, 2, 10), target=(0, 2, 0))
    cam.orbit(90, 0)
    assert cam.distance == pytest.approx(10)
    assert np.allclose(cam.eye, [10, 2, 0], atol=1e-6) or np.allclose(cam.eye, [-10, 2, 0], atol=1e-6)
    cam.orbit(0, 200)   # clamped short of the pole
    assert cam.distance == pytest.approx(10)
    assert cam.eye[1] - cam.target[1] < 10


def test_zoom_and_pan():
    cam = Camera(eye=(0, 0, 10), target=(0, 0, 0))
    cam.zoom(0.5)
    assert cam.distance == pytest.approx(5)
    cam.zoom(1e-6)
    assert cam.distance == pytest.approx(0.2)
    cam = Camera(eye=(0, 0, 10), target=(0, 0, 0))
    cam.pan(0.1, 0.0)
    assert cam.target[0] < 0 and cam.distance == pytest.approx(10)
    assert np.allclose(cam.eye - cam.target, [0, 0, 10])


def test_set_viewport_changes_aspect():
    cam = Camera()
    cam.set_viewport(800, 400)
    assert cam.aspect == pytest.approx(2.0)


def test_matrices_follow_every_change_and_are_the_callers_to_keep():
    """The matrices are kept between changes: any change of eye, target, up (replaced or in place), field
    of view or aspect gives new ones, equal to those of a new camera; what a caller gets is its own copy."""
    from game.render.camera import Camera, look_at, perspective

    cam = Camera(eye=(3.0, 2.0, 4.0), target=(0.0, 0.5, 0.0), aspect=1.5)

    def fresh():
        v = look_at(cam.eye, cam.target, cam.up)
        p = perspective(cam.fov_deg, cam.aspect, cam.near, cam.far)
        return v, p, (p.astype(np.float64) @ v.astype(np.float64)).astype(np.float32)

    for change in (lambda: None, lambda: cam.eye.__setitem__(0, 5.0), lambda: setattr(cam, "target", cam.target + 1),
                   lambda: setattr(cam, "fov_deg", 70.0), lambda: cam.set_viewport(800, 800),
                   lambda: cam.orbit(30.0, 10.0), lambda: cam.up.__setitem__(2, 0.1)):
        change()
        for got, want in zip((cam.view, cam.projection, cam.view_projection), fresh()):
            assert np.array_equal(got, want)
    vp = cam.view_projection
    vp[:] = 0.0
    assert np.array_equal(cam.view_projection, fresh()[2])
