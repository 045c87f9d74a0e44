"""Perspective camera: view/projection matrices, picking rays, orbit/zoom/pan.

Matrices are numpy float32 (4, 4) in the math convention ``clip = P @ V @ p``
(column vectors). :func:`gl_bytes` gives the column-major bytes GLSL expects.
"""
from __future__ import annotations

import math

import numpy as np


def gl_bytes(m: np.ndarray) -> bytes:
    """Column-major float32 bytes of a (4, 4) matrix, as ``uniform mat4`` wants them."""
    return np.ascontiguousarray(np.asarray(m, dtype=np.float32).T).tobytes()


def _cross(a, b) -> np.ndarray:
    """a x b of two (3,) vectors (np.cross spends ~50 us a call on axis handling for these)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    eye = np.asarray(eye, dtype=np.float64)
    f = np.asarray(target, dtype=np.float64) - eye
    f /= math.sqrt(float(f @ f))
    s = _cross(f, np.asarray(up, dtype=np.float64))
    if math.sqrt(float(s @ s)) < 1e-9:  # looking along up: pick any side vector
        s = _cross(f, [0.0, 0.0, 1.0] if abs(f[2]) < 0.9 else [1.0, 0.0, 0.0])
    s /= math.sqrt(float(s @ s))
    u = _cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m.astype(np.float32)


def perspective(fov_deg: float, aspect: float, near: float, far: float) -> np.ndarray:
    f = 1.0 / math.tan(math.radians(fov_deg) / 2.0)
    m = np.zeros((4, 4))
    m[0, 0] = f / aspect
    m[1, 1] = f
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2.0 * far * near / (near - far)
    m[3, 2] = -1.0
    return m.astype(np.float32)


def orthographic(left, right, bottom, top, near, far) -> np.ndarray:
    m = np.eye(4)
    m[0, 0] = 2.0 / (right - left)
    m[1, 1] = 2.0 / (top - bottom)
    m[2, 2] = -2.0 / (far - near)
    m[0, 3] = -(right + left) / (right - left)
    m[1, 3] = -(top + bottom) / (top - bottom)
    m[2, 3] = -(far + near) / (far - near)
    return m.astype(np.float32)


class Camera:
    def __init__(self, eye=(8.0, 6.0, 10.0), target=(0.0, 0.5, 0.0), up=(0.0, 1.0, 0.0),
                 fov_deg: float = 50.0, near: float = 0.1, far: float = 300.0, aspect: float = 16 / 9):
        self.eye = np.asarray(eye, dtype=np.float64).copy()
        self.target = np.asarray(target, dtype=np.float64).copy()
        self.up = np.asarray(up, dtype=np.float64).copy()
        self.fov_deg = float(fov_deg)
        self.near = float(near)
        self.far = float(far)
        self.aspect = float(aspect)
        self._key = None            # the values the cached matrices were made from (see _matrices)
        self._mats = None

    # -- matrices -------------------------------------------------------------
    # Made again only when the camera changed (a frame reads them several times; eye, target and up may be
    # replaced or changed in place, so the key is their values). Copies are handed out: callers may write.
    def _matrices(self) -> tuple:
        key = (*(np.asarray(v, dtype=np.float64).tobytes() for v in (self.eye, self.target, self.up)),
               self.fov_deg, self.aspect, self.near, self.far)
        if self._key != key:
            view = look_at(self.eye, self.target, self.up)
            proj = perspective(self.fov_deg, self.aspect, self.near, self.far)
            self._mats = (view, proj, (proj.astype(np.float64) @ view.astype(np.float64)).astype(np.float32))
            self._key = key
        return self._mats

    @property
    def view(self) -> np.ndarray:
        return self._matrices()[0].copy()

    @property
    def projection(self) -> np.ndarray:
        return self._matrices()[1].copy()

    @property
    def view_projection(self) -> np.ndarray:
        return self._matrices()[2].copy()

    def set_viewport(self, width: int, height: int) -> None:
        self.aspect = max(width, 1) / max(height, 1)

    @property
    def forward(self) -> np.ndarray:
        f = self.target - self.eye
        return f / np.linalg.norm(f)

    @property
    def distance(self) -> float:
        return float(np.linalg.norm(self.target - self.eye))

    # -- picking ----------------------------------------------------------------
    def project(self, point, width: int, height: int) -> tuple[float, float, float]:
        """World point -> (x_px, y_px, ndc_depth), pixels from the top-left corner."""
        p = self.view_projection.astype(np.float64) @ np.append(np.asarray(point, dtype=np.float64), 1.0)
        ndc = p[:3] / p[3]
        return (ndc[0] + 1.0) * 0.5 * width, (1.0 - ndc[1]) * 0.5 * height, float(ndc[2])

    def ray(self, x_px: float, y_px: float, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
        """World-space ray through pixel (x, y) from the top-left: (origin on the near plane, unit direction)."""
        nx = 2.0 * x_px / width - 1.0
        ny = 1.0 - 2.0 * y_px / height
        inv = np.linalg.inv(self.view_projection.astype(np.float64))
        a = inv @ np.array([nx, ny, -1.0, 1.0])
        b = inv @ np.array([nx, ny, 1.0, 1.0])
        a, b = a[:3] / a[3], b[:3] / b[3]
        d = b - a
        return a, d / np.linalg.norm(d)

    # -- controls ---------------------------------------------------------------
    def orbit(self, yaw_deg: float, pitch_deg: float) -> None:
        """Rotate the eye around the target: yaw about ``up``, pitch clamped short of the poles."""
        off = self.eye - self.target
        r = np.linalg.norm(off)
        up = self.up / np.linalg.norm(self.up)
        pitch = math.asin(np.clip(np.dot(off / r, up), -1.0, 1.0))
        horiz = off - np.dot(off, up) * up
        if np.linalg.norm(horiz) < 1e-9:
            horiz = np.cross(up, [1.0, 0.0, 0.0])
        horiz /= np.linalg.norm(horiz)
        side = np.cross(up, horiz)
        yaw = math.radians(yaw_deg)
        horiz = horiz * math.cos(yaw) + side * math.sin(yaw)
        pitch = np.clip(pitch + math.radians(pitch_deg), math.radians(-89.0), math.radians(89.0))
        self.eye = self.target + r * (math.cos(pitch) * horiz + math.sin(pitch) * up)

    def zoom(self, factor: float, min_distance: float = 0.2, max_distance: float = 500.0) -> None:
        """Move the eye towards (factor < 1) or away from (factor > 1) the target."""
        off = self.eye - self.target
        r = np.clip(np.linalg.norm(off) * factor, min_distance, max_distance)
        self.eye = self.target + off / np.linalg.norm(off) * r

    def pan(self, dx: float, dy: float) -> None:
        """Slide eye and target in the view plane; (dx, dy) in fractions of the view height at the target."""
        f = self.forward
        right = np.cross(f, self.up)
        right /= np.linalg.norm(right)
        up = np.cross(right, f)
        scale = 2.0 * self.distance * math.tan(math.radians(self.fov_deg) / 2.0)
        move = (-dx * right + dy * up) * scale
        self.eye = self.eye + move
        self.target = self.target + move
