"""The ground plane: a square around the camera target, drawn as two quads from one small buffer.

The first quad is the shadow footprint (where a caster's shadow can fall; the
program with PCF shadow lookups), the second the whole square (the program
without lookups: llvmpipe pays for every sample, so they are kept to where a
shadow can be). The square is pushed back by a polygon offset so the footprint
wins where they overlap. 8 corners (x, z), one buffer write a frame.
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

    def draw(self, ctx, draw, set_uniforms, uniforms: dict, square: np.ndarray, footprint: np.ndarray | None) -> None:
        """Draw the footprint quad (when ``footprint`` is given: (4, 2) corners) and the square.

        ``draw(vao, mode, vertices, triangles, first=0)`` issues and counts a call;
        ``set_uniforms(program, values)`` writes ``uniforms`` to both programs."""
        data = np.concatenate([footprint if footprint is not None else square, square])
        self.buffer.write(data.tobytes())
        ctx.disable(ctx.CULL_FACE)
        if footprint is not None:
            set_uniforms(self.prog, uniforms)
            draw(self._vao, ctx.TRIANGLE_STRIP, 4, 2)
            ctx.polygon_offset = (1.0, 4.0)
        set_uniforms(self.prog_lit, uniforms)
        draw(self._vao_lit, ctx.TRIANGLE_STRIP, 4, 2, first=4)
        ctx.polygon_offset = (0.0, 0.0)
