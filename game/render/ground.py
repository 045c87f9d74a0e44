"""The ground plane: a square around the camera target, drawn as two quads from one small buffer.

The first quad is the shadow footprint (where a caster's shadow can fall; the
program with PCF shadow lookups), the second the whole square (the program
without lookups: llvmpipe pays for every sample, so they are kept to where a
shadow can be). The square is pushed back by a polygon offset so the footprint
wins where they overlap. 8 corners (x, z), one buffer write a frame.

:class:`GroundLayer`: the sky and the square, drawn once into a target of their
own and copied (colour and depth, one blit) into each frame instead of clearing
the target and shading the square again, while they would come out the same.
"""
from __future__ import annotations

import numpy as np


class Ground:
    """The two ground programs and their vertex arrays over one dynamic buffer, owned by ``gpu``."""

    def __init__(self, gpu, pcf_taps: int):
        self.prog = gpu.program("ground", {"PCF_TAPS": pcf_taps})
        self.prog_lit = gpu.program("ground", {"PCF_TAPS": 0})
        self.buffer = gpu.buffer(reserve=8 * 2 * 4, dynamic=True)
        self._vao = gpu.vertex_array(self.prog, [(self.buffer, "2f", "in_xz")])
        self._vao_lit = gpu.vertex_array(self.prog_lit, [(self.buffer, "2f", "in_xz")])

    @staticmethod
    def square(cx: float, cz: float, half: float) -> np.ndarray:
        """(4, 2) float32 corners (x, z) of the square around (cx, cz), triangle-strip order."""
        return np.array([(cx - half, cz - half), (cx + half, cz - half), (cx - half, cz + half),
                         (cx + half, cz + half)], np.float32)

    def draw(self, ctx, draw, set_uniforms, uniforms: dict, square: np.ndarray, footprint: np.ndarray | None,
             with_square: bool = True) -> None:
        """Draw the footprint quad (when ``footprint`` is given: (4, 2) corners) and the square
        (unless ``with_square`` is False: the target already holds it, :class:`GroundLayer`).

        ``draw(vao, mode, vertices, triangles, first=0)`` issues and counts a call;
        ``set_uniforms(program, values)`` writes ``uniforms`` to both programs."""
        data = np.concatenate([footprint if footprint is not None else square, square])
        self.buffer.write(data.tobytes())
        ctx.disable(ctx.CULL_FACE)
        if footprint is not None:
            set_uniforms(self.prog, uniforms)
            draw(self._vao, ctx.TRIANGLE_STRIP, 4, 2)
        if with_square:
            ctx.polygon_offset = (1.0, 4.0)    # pushed back: the footprint wins where they overlap
            set_uniforms(self.prog_lit, uniforms)
            draw(self._vao_lit, ctx.TRIANGLE_STRIP, 4, 2, first=4)
        ctx.polygon_offset = (0.0, 0.0)


#: uniforms the square (the program without shadow lookups) does not depend on
_NOT_THE_SQUARES = frozenset({"u_light_vp", "u_normal_bias", "u_shadow", "u_shadow_texel", "u_shadow_on"})


class GroundLayer:
    """The sky and the ground square of one camera, kept in a colour + depth target of ``size``.

    Why: the square covers most of the screen and costs llvmpipe ~12 ms a frame at 1280x720
    (checker, grid lines, fog per pixel) although, under a camera that holds still, it comes
    out the same every frame; the shadows on it are drawn by the footprint quad, every frame.
    :meth:`key` says what the square's pixels depend on (size, camera matrix, corners,
    uniforms); the layer is drawn in the second frame with the same key (a camera that moves
    every frame never pays for it) and from then on copied into the frame (``ctx.copy_framebuffer``:
    colour and depth, as the clear and the square would leave them) until the key changes.
    Only into a target with the layer's formats (:meth:`fits`: one RGBA8 colour attachment,
    a depth attachment, no multisampling, the layer's size); others are drawn as before.
    The renderer keeps a second one holding the footprint quad too, for scenes at rest
    (its key adds the footprint, the shadow uniforms and the shadow map's redraw counts)."""

    def __init__(self, gpu, size):
        self.gpu = gpu
        self.size = (int(size[0]), int(size[1]))
        self.fbo = gpu.target(self.size)
        self.key = None           # what the layer holds (None: nothing)
        self.last = None          # the key of the last frame drawn
        self.draws = 0            # times the layer was drawn
        #: use the layer (False: every frame clears the target and draws the square)
        self.enabled = True

    def resize(self, size) -> None:
        size = (int(size[0]), int(size[1]))
        if size != self.size:
            self.gpu.release_target(self.fbo)
            self.size = size
            self.fbo = self.gpu.target(size)
        self.key = self.last = None

    @staticmethod
    def key(size, view_proj: bytes, square: np.ndarray, sky, uniforms: dict, every: bool = False) -> tuple:
        """Everything the sky and the square's pixels depend on (``every``: and the footprint's uniforms)."""
        values = tuple((k, v) for k, v in sorted(uniforms.items()) if every or k not in _NOT_THE_SQUARES)
        return tuple(size), view_proj, square.tobytes(), tuple(sky), repr(values)

    def fits(self, target) -> bool:
        """Whether a blit from the layer gives ``target`` the layer's pixels and depth."""
        colour = getattr(target, "color_attachments", None)
        depth = getattr(target, "depth_attachment", None)
        if depth is None or not colour or len(colour) != 1 or tuple(target.size) != self.size:
            return False
        c = colour[0]
        return (getattr(c, "components", 0) == 4 and getattr(c, "dtype", "") == "f1" and not c.samples
                and not depth.samples and not getattr(target, "samples", 0))

