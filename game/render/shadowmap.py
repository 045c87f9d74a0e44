"""The shadow map: a square depth texture (compared with ``<=`` on lookup) and its framebuffer.

Beside it, the *resting* map: the depth of only the casters that have not moved for a while
(``BodyTable.update_moving``). Once that set has held still for a few frames, a frame in which
only a few bodies move does not redraw every caster: the renderer restores, from the resting
map, the texels the moving casters covered last frame and cover now (a scissored restore pass),
then draws only the moving casters over them (game/render/renderer.py ``_shadow_pass``).
"""
from __future__ import annotations


class ShadowMap:
    """Depth map of ``size`` texels a side and the resting casters' map, owned by ``gpu``.

    The map is redrawn only when :attr:`stale` (a caster moved, was added or removed)
    or the light's matrix changed: a resting scene keeps last frame's map. Counters
    (``full_draws``, ``resting_draws``, ``patches``) say which path each redraw took."""

    def __init__(self, gpu, size: int):
        self.size = int(size)
        self.texture = gpu.depth_texture((self.size, self.size))
        self.texture.compare_func = "<="
        self.texture.repeat_x = self.texture.repeat_y = False
        self.fbo = gpu.framebuffer(depth_attachment=self.texture)
        self.resting = gpu.depth_texture((self.size, self.size))
        self.resting.compare_func = ""                 # read texel for texel by the restore pass
        self.resting.repeat_x = self.resting.repeat_y = False   # (and looked up as the map by the ground's layer)
        self.resting_fbo = gpu.framebuffer(depth_attachment=self.resting)
        self.resting_light: bytes | None = None       # the light matrix of the resting map (None: invalid)
        self.resting_frame = -1                        # the frame it was drawn in
        self.stale = True
        self._drawn_with: bytes | None = None      # the light matrix of the map's contents
        self.full_draws = self.resting_draws = self.patches = 0

    def begin(self, light_vp: bytes) -> bool:
        """Bind and clear the map for this frame's light matrix if it must be redrawn; False: keep it."""
        if not self.stale and self._drawn_with == light_vp:
            return False
        self.fbo.use()
        self.fbo.clear(depth=1.0)
        self.stale = False
        self._drawn_with = light_vp
        self.full_draws += 1
        return True

    def begin_patch(self, light_vp: bytes) -> None:
        """Bind the map for a patch (its contents stay: drawn with ``light_vp``)."""
        self.fbo.use()
        self.stale = False
        self._drawn_with = light_vp
        self.patches += 1

    def begin_resting(self, light_vp: bytes, frame: int) -> None:
        """Bind and clear the resting map for ``light_vp`` (drawn in ``frame``)."""
        self.resting_fbo.use()
        self.resting_fbo.clear(depth=1.0)
        self.resting_light, self.resting_frame = light_vp, frame
        self.resting_draws += 1

    def drawn_with(self, light_vp: bytes) -> bool:
        """Whether the map holds this light's casters (as of its last redraw)."""
        return self._drawn_with == light_vp
