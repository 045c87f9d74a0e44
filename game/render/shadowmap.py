"""The shadow map: a square depth texture (compared with ``<=`` on lookup) and its framebuffer."""
from __future__ import annotations


class ShadowMap:
    """Depth map of ``size`` texels a side, owned by ``gpu``.

    It is redrawn only when :attr:`stale` (a caster moved, was added or removed)
    or the light's matrix changed: a resting scene keeps last frame's map."""

    def __init__(self, gpu, size: int):
        self.size = int(size)
        self.texture = gpu.depth_texture((self.size, self.size))
        self.texture.compare_func = "<="
        self.texture.repeat_x = self.texture.repeat_y = False
        self.fbo = gpu.framebuffer(depth_attachment=self.texture)
        self.stale = True
        self._drawn_with: bytes | None = None      # the light matrix of the map's contents

    def begin(self, light_vp: bytes) -> bool:
        """Bind and clear the map for this frame's light matrix if it must be redrawn; False: keep it."""
        if not self.stale and self._drawn_with == light_vp:
            return False
        self.fbo.use()
        self.fbo.clear(depth=1.0)
        self.stale = False
        self._drawn_with = light_vp
        return True
