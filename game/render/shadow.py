"""Fitting the sun's orthographic shadow frustum to the shadow casters (pure numpy, no GL).

:func:`fit_light` is what the renderer calls each frame:

1. :func:`caster_box` - the casters' bounding box (spheres of their bounding
   radii), clipped to ``max_radius`` around the camera's focus;
2. :func:`quantised_radius` - the frustum's half size: the box's half diagonal
   rounded up to a power of 2^(1/4), so a box that changes a little keeps the
   same texel size (shadow edges would shimmer otherwise);
3. :func:`snap_offset` - the frustum's centre moved to whole texels in the
   light's frame, so the texel grid stays fixed in the world while casters move;
4. :func:`ground_footprint` - the box projected along the light onto the ground,
   cut down to the rectangle round the casters' spheres' shadows when they are
   given: where a shadow can fall (shadow lookups outside it are skipped).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .camera import look_at, orthographic

MIN_RADIUS = 0.5              # m: the smallest frustum half size
RADIUS_STEPS_PER_OCTAVE = 4   # half sizes are powers of 2 ** (1 / 4)
FOOTPRINT_PAD_TEXELS = 4.0    # the ground footprint grows by this (PCF reach) ...
FOOTPRINT_PAD = 0.02          # ... plus this (m)


@dataclass(frozen=True)
class LightFrustum:
    """One frame's shadow frustum."""

    view_proj: np.ndarray     # (4, 4) float32, world -> light clip space
    texel: float              # m: the size of one shadow-map texel
    footprint: np.ndarray     # (4, 2) float32 ground corners (x, z) in triangle-strip order


def caster_box(positions: np.ndarray, radii: np.ndarray, focus, max_radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Bounding box of spheres, clipped to the cube of half size ``max_radius`` around ``focus``.

    Parameters
    ----------
    positions : (C, 3) float64 sphere centres, C >= 1
    radii : (C,) float64
    focus : (3,) the camera target
    max_radius : float

    Returns
    -------
    lo, hi : (3,) float64 corners, ``hi >= lo + 1e-3`` on every axis
    """
    r = np.asarray(radii, dtype=np.float64)[:, None]
    lo = (positions - r).min(axis=0)
    hi = (positions + r).max(axis=0)
    t = np.asarray(focus, dtype=np.float64)
    lo = np.clip(lo, t - max_radius, t + max_radius)
    hi = np.clip(hi, t - max_radius, t + max_radius)
    hi = np.maximum(hi, lo + 1e-3)
    return lo, hi


def quantised_radius(lo: np.ndarray, hi: np.ndarray) -> float:
    """The box's half diagonal (at least :data:`MIN_RADIUS`) rounded up to a power of 2^(1/4)."""
    radius = max(float(np.linalg.norm(hi - lo)) / 2.0, MIN_RADIUS)
    steps = RADIUS_STEPS_PER_OCTAVE
    return 2.0 ** (math.ceil(math.log2(radius) * steps) / steps)


def light_view(center: np.ndarray, to_light: np.ndarray) -> np.ndarray:
    """(4, 4) float64 view matrix with its eye at ``center`` looking along the light (``-to_light``)."""
    up = (0.0, 1.0, 0.0) if abs(to_light[1]) < 0.99 else (0.0, 0.0, 1.0)
    return look_at(center, center - to_light, up).astype(np.float64)


def snap_offset(view: np.ndarray, center: np.ndarray, texel: float) -> tuple[float, float]:
    """(dx, dy) in (-texel, 0]: moves ``center`` in the light's x/y to a whole multiple of ``texel``."""
    cx, cy = view[0, :3] @ center, view[1, :3] @ center
    return math.floor(cx / texel) * texel - cx, math.floor(cy / texel) * texel - cy


def ground_footprint(lo: np.ndarray, hi: np.ndarray, to_light: np.ndarray, ground_y: float,
                     texel: float, positions: np.ndarray | None = None, radii: np.ndarray | None = None) -> np.ndarray:
    """Where the box's shadow can fall: its corners projected along the light onto y = ``ground_y``;
    with the casters' spheres (``positions`` (C, 3), ``radii`` (C,)): only the part of that
    rectangle that also holds the spheres' shadows (:func:`spheres_shadow_rect`; a sphere's
    bounding box casts a shadow up to a third wider, and the ground's shadow lookups are paid
    per pixel of this rectangle).

    Returns
    -------
    (4, 2) float32 corners (x, z) of the enclosing rectangle grown by the PCF reach,
    in triangle-strip order (x0 z0, x1 z0, x0 z1, x1 z1).
    """
    L = to_light
    box = np.array([[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]]
                    for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    t = (box[:, 1] - ground_y) / max(L[1], 1e-3)
    proj = box - L[None, :] * t[:, None]
    x0, z0 = proj[:, 0].min(), proj[:, 2].min()
    x1, z1 = proj[:, 0].max(), proj[:, 2].max()
    if positions is not None and len(positions):
        sx0, sz0, sx1, sz1 = spheres_shadow_rect(positions, radii, L, ground_y)
        x0, z0, x1, z1 = max(x0, sx0), max(z0, sz0), min(x1, sx1), min(z1, sz1)
        x1, z1 = max(x1, x0), max(z1, z0)          # (spheres wholly outside the clipped box: an empty rectangle)
    pad = FOOTPRINT_PAD_TEXELS * texel + FOOTPRINT_PAD
    x0, z0, x1, z1 = x0 - pad, z0 - pad, x1 + pad, z1 + pad
    return np.array([(x0, z0), (x1, z0), (x0, z1), (x1, z1)], dtype=np.float32)


def spheres_shadow_rect(positions: np.ndarray, radii: np.ndarray, to_light: np.ndarray,
                        ground_y: float) -> tuple[float, float, float, float]:
    """(x0, z0, x1, z1): the rectangle round the shadows of spheres on y = ``ground_y``.

    A sphere's shadow is the ellipse where the cylinder of its radius along the light meets
    the ground: centred on the centre's projection, half as wide along x as
    ``r * sqrt(1 + (Lx / Ly) ** 2)`` (z likewise), which holds every point of the sphere
    cast along the light either way."""
    L = np.asarray(to_light, dtype=np.float64)
    ly = max(float(L[1]), 1e-3)
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    r = np.asarray(radii, dtype=np.float64).reshape(-1)
    t = (p[:, 1] - ground_y) / ly
    cx, cz = p[:, 0] - L[0] * t, p[:, 2] - L[2] * t
    hx = r * math.sqrt(1.0 + (L[0] / ly) ** 2)
    hz = r * math.sqrt(1.0 + (L[2] / ly) ** 2)
    return float((cx - hx).min()), float((cz - hz).min()), float((cx + hx).max()), float((cz + hz).max())


def fit_light(positions: np.ndarray, radii: np.ndarray, focus, to_light: np.ndarray, *, shadow_size: int,
              max_radius: float, ground_y: float) -> LightFrustum:
    """The shadow frustum for casters at ``positions`` (C, 3) with bounding ``radii`` (C,), C >= 1.

    ``to_light``: unit (3,) vector towards the light; ``shadow_size``: the map's texels a side.
    Near and far reach from one half size in front of the box's centre to the ground behind it."""
    lo, hi = caster_box(positions, radii, focus, max_radius)
    center = (lo + hi) / 2.0
    radius = quantised_radius(lo, hi)
    L = to_light
    view = light_view(center, L)
    texel = 2.0 * radius / shadow_size
    dx, dy = snap_offset(view, center, texel)
    height = max(float(center[1] - ground_y), 0.0)
    depth_to_ground = height / max(L[1], 0.1) + radius + 1.0
    # the view has its eye at the centre; ortho near/far are distances from it
    proj = orthographic(-radius + dx, radius + dx, -radius + dy, radius + dy,
                        -(radius + 1.0), depth_to_ground).astype(np.float64)
    return LightFrustum((proj @ view).astype(np.float32), texel,
                        ground_footprint(lo, hi, L, ground_y, texel, positions, radii))
