"""The renderer's defaults, written once: :data:`DEFAULTS` is what a plain ``Renderer(ctx)`` gets."""
from __future__ import annotations

from dataclasses import dataclass

BODIES_PER_ROW = 256                 # bodies per row of the body texture; must match shaders/common.glsl


@dataclass(frozen=True)
class RenderSettings:
    """Renderer defaults. Colours are sRGB; lengths in metres."""

    size: tuple[int, int] = (1280, 720)        # offscreen target, pixels
    shadow_size: int = 1024                    # square shadow map, texels
    pcf_taps: int = 4                          # shadow lookups per ground pixel (1, 4 or 5)
    mesh_pcf_taps: int | None = 1              # ... per body pixel; None: as on the ground
    sky: tuple[float, float, float] = (0.62, 0.74, 0.86)
    ground: bool = True                        # draw the checkered ground plane
    ground_y: float = 0.0
    ground_color: tuple[float, float, float] = (0.55, 0.55, 0.52)
    ground_tile: float = 1.0                   # checker size
    ground_half_size: float = 150.0            # the ground square around the camera target
    light_dir: tuple[float, float, float] = (-0.65, -1.0, 0.15)   # the direction light travels
    light_color: tuple[float, float, float] = (1.0, 0.96, 0.90)
    light_intensity: float = 2.3
    ambient_sky: tuple[float, float, float] = (0.60, 0.68, 0.80)
    ambient_ground: tuple[float, float, float] = (0.46, 0.41, 0.36)
    fog_density: float = 0.0075
    max_shadow_radius: float = 40.0            # the shadow frustum stays this close to the camera target
    body_color: tuple[float, float, float] = (0.75, 0.72, 0.68)   # a mesh added without a colour
    initial_vertices: int = 1 << 15            # vertex pool capacity before its first doubling
    initial_bodies: int = BODIES_PER_ROW       # body slots before the body texture's first doubling
    timer: bool = True                         # GPU timer queries (RenderStats.gpu_ms)


DEFAULTS = RenderSettings()
PCF_TAP_CHOICES = (1, 4, 5)
