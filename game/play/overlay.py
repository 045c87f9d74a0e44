"""On-screen overlay for `shatter play`: text, panels and a frame-time graph, two draw calls a frame.

* :class:`FontAtlas` rasterises the printable ASCII glyphs of a monospace font
  once with freetype-py into one single-channel texture (plus a white block
  that solid panels sample).
* :class:`Overlay` collects quads during a frame (``panel``, ``text``) and
  graph triangles (``bars``, ``rect``), then :meth:`Overlay.draw` uploads each
  list with one buffer write and draws it with one call: the ``overlay``
  program (textured quads) then the ``overlay_graph`` program (coloured
  triangles). Every GPU object goes through :class:`game.render.gpu.GpuResources`
  and :meth:`Overlay.release` frees them all.

Coordinates are framebuffer pixels from the top-left corner.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from game.render.gpu import GpuResources

from .settings import DEFAULTS

FIRST_CHAR, LAST_CHAR = 32, 126
TEXT_FLOATS = 8          # pos(2) uv(2) rgba(4)
GRAPH_FLOATS = 6         # pos(2) rgba(4)
LINE_CACHE_SIZE = 1024   # text lines whose quads are kept (Overlay.text)


def find_font() -> str:
    """A monospace TTF: matplotlib's bundled DejaVu Sans Mono (always installed with our deps), else the system's."""
    candidates = []
    try:
        import matplotlib

        candidates.append(Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSansMono.ttf")
    except Exception:
        pass
    candidates += [Path("/usr/share/fonts/truetype/dejavu/DejaVuSansMono.ttf"),
                   Path("/usr/share/fonts/TTF/DejaVuSansMono.ttf"),
                   Path("/usr/share/fonts/truetype/liberation/LiberationMono-Regular.ttf")]
    for c in candidates:
        if c.is_file():
            return str(c)
    raise FileNotFoundError("no monospace font found (looked for matplotlib's DejaVuSansMono.ttf and system fonts)")


class FontAtlas:
    """Glyph bitmaps of one font at one pixel size, packed in a grid; metrics as numpy tables indexed by code."""

    def __init__(self, path: str | None = None, px: int = DEFAULTS.font_px):
        import freetype

        self.path = path or find_font()
        face = freetype.Face(self.path)
        face.set_pixel_sizes(0, int(px))
        self.px = int(px)
        self.ascender = int(round(face.size.ascender / 64.0))
        self.line_height = int(round(face.size.height / 64.0))
        glyphs = {}
        for code in range(FIRST_CHAR, LAST_CHAR + 1):
            face.load_char(chr(code), freetype.FT_LOAD_RENDER | freetype.FT_LOAD_TARGET_LIGHT)
            g = face.glyph
            bm = g.bitmap
            w, h = bm.width, bm.rows
            img = np.zeros((h, w), np.uint8)
            if w and h:
                img = np.array(bm.buffer, dtype=np.uint8).reshape(h, bm.pitch)[:, :w]
            glyphs[code] = (img, g.bitmap_left, g.bitmap_top, g.advance.x / 64.0)
        self.advance = float(glyphs[ord("M")][3])
        cell_w = max(img.shape[1] for img, *_ in glyphs.values()) + 2
        cell_h = max(img.shape[0] for img, *_ in glyphs.values()) + 2
        cols = 16
        n = LAST_CHAR - FIRST_CHAR + 2           # + the white block
        rows = (n + cols - 1) // cols
        W, H = cols * cell_w, rows * cell_h
        atlas = np.zeros((H, W), np.uint8)
        # tables indexed by character code (0..127); unknown codes fall back to '?'
        self.offset = np.zeros((128, 4), np.float32)   # x0, y0, x1, y1 relative to (pen x, baseline)
        self.uv = np.zeros((128, 4), np.float32)       # u0, v0, u1, v1
        self.visible = np.zeros(128, bool)
        for i, code in enumerate(range(FIRST_CHAR, LAST_CHAR + 1)):
            img, left, top, _adv = glyphs[code]
            cx, cy = (i % cols) * cell_w + 1, (i // cols) * cell_h + 1
            h, w = img.shape
            if w == 0 or h == 0:
                continue
            atlas[cy:cy + h, cx:cx + w] = img
            self.offset[code] = (left, -top, left + w, -top + h)
            self.uv[code] = (cx / W, cy / H, (cx + w) / W, (cy + h) / H)
            self.visible[code] = True
        # white block for solid quads: sample the centre of a 4x4 white patch
        i = n - 1
        wx, wy = (i % cols) * cell_w + 1, (i // cols) * cell_h + 1
        atlas[wy:wy + 4, wx:wx + 4] = 255
        self.white_uv = ((wx + 2.0) / W, (wy + 2.0) / H)
        self.image = atlas
        self.size = (W, H)

    def codes(self, s: str) -> np.ndarray:
        c = np.frombuffer(s.encode("ascii", "replace"), dtype=np.uint8).astype(np.intp)
        return np.where((c >= FIRST_CHAR) & (c <= LAST_CHAR), c, ord("?"))

    def text_width(self, s: str) -> float:
        return len(s) * self.advance


class Overlay:
    """Per-frame immediate-mode overlay: call ``begin``, add panels/text/graph geometry, then ``draw``."""

    def __init__(self, ctx, size, font_px: int = DEFAULTS.font_px, font_path: str | None = None):
        self.ctx = ctx
        self.gpu = GpuResources(ctx)
        self.size = (int(size[0]), int(size[1]))
        self.font = FontAtlas(font_path, font_px)
        self.prog = self.gpu.program("overlay")
        self.prog_graph = self.gpu.program("overlay_graph")
        self.atlas = self.gpu.texture(self.font.size, 1, self.font.image.tobytes())
        self.atlas.filter = (ctx.NEAREST, ctx.NEAREST)
        self.atlas.repeat_x = self.atlas.repeat_y = False
        self._cap = {"text": 0, "graph": 0}
        self._vbo = {"text": None, "graph": None}
        self._vao = {"text": None, "graph": None}
        self._ensure("text", 4096)
        self._ensure("graph", 2048)
        self._text: list[np.ndarray] = []
        self._lines: dict = {}          # (x, y, text, rgba) -> that line's quads (see text)
        self._graph: list[np.ndarray] = []
        self.draw_calls = 0

    # -- buffers ---------------------------------------------------------------------
    def _ensure(self, kind: str, vertices: int) -> None:
        if vertices <= self._cap[kind]:
            return
        cap = max(self._cap[kind], 1024)
        while cap < vertices:
            cap *= 2
        floats = TEXT_FLOATS if kind == "text" else GRAPH_FLOATS
        self.gpu.release(self._vao[kind])
        self.gpu.release(self._vbo[kind])
        vbo = self.gpu.buffer(reserve=cap * floats * 4, dynamic=True)
        if kind == "text":
            vao = self.gpu.vertex_array(self.prog, [(vbo, "2f 2f 4f", "in_pos", "in_uv", "in_color")])
        else:
            vao = self.gpu.vertex_array(self.prog_graph, [(vbo, "2f 4f", "in_pos", "in_color")])
        self._vbo[kind], self._vao[kind], self._cap[kind] = vbo, vao, cap

    def resize(self, width: int, height: int) -> None:
        self.size = (max(int(width), 1), max(int(height), 1))

    # -- geometry --------------------------------------------------------------------
    def begin(self) -> None:
        self._text.clear()
        self._graph.clear()

    @staticmethod
    def _quads(x0, y0, x1, y1, u0, v0, u1, v1, rgba) -> np.ndarray:
        """(N,) corner arrays -> (6N, 8) vertices of two triangles per quad."""
        n = len(x0)
        out = np.empty((n, 6, TEXT_FLOATS), np.float32)
        xs = np.stack([x0, x1, x1, x0, x1, x0], axis=1)
        ys = np.stack([y0, y0, y1, y0, y1, y1], axis=1)
        us = np.stack([u0, u1, u1, u0, u1, u0], axis=1)
        vs = np.stack([v0, v0, v1, v0, v1, v1], axis=1)
        out[..., 0], out[..., 1], out[..., 2], out[..., 3] = xs, ys, us, vs
        out[..., 4:8] = np.asarray(rgba, np.float32).reshape(-1, 1, 4)
        return out.reshape(-1, TEXT_FLOATS)

    def panel(self, x, y, w, h, rgba=(0.04, 0.05, 0.07, 0.72)) -> None:
        """A solid rectangle (drawn in the text batch, under text added after it)."""
        u, v = self.font.white_uv
        one = np.ones(1, np.float32)
        self._text.append(self._quads(one * x, one * y, one * (x + w), one * (y + h), one * u, one * v,
                                      one * u, one * v, rgba))

    def text(self, x, y, s: str, rgba=(0.92, 0.94, 0.96, 1.0)) -> float:
        """Draw ``s`` with its top-left at (x, y); returns the x after the last character.

        A line's quads are kept by (position, text, colour) for the next frames: most of the overlay
        (labels, the help panel) is the same from frame to frame, and building a line's quads is ~20
        numpy calls (in play about 80 lines a frame)."""
        if not s:
            return x
        f = self.font
        key = (float(x), float(y), s, tuple(rgba))
        quads = self._lines.get(key)
        if quads is None:
            codes = f.codes(s)
            pen = np.round(x) + np.arange(len(codes)) * f.advance
            keep = f.visible[codes]
            quads = False
            if keep.any():
                c = codes[keep]
                px = np.round(pen[keep])
                base = np.round(y) + f.ascender
                off, uv = f.offset[c], f.uv[c]
                quads = self._quads(px + off[:, 0], base + off[:, 1], px + off[:, 2], base + off[:, 3],
                                    uv[:, 0], uv[:, 1], uv[:, 2], uv[:, 3], rgba)
            if len(self._lines) >= LINE_CACHE_SIZE:     # lines that change every frame would grow it forever
                self._lines.clear()
            self._lines[key] = quads
        if quads is not False:
            self._text.append(quads)
        return x + len(s) * f.advance

    def rect(self, x, y, w, h, rgba) -> None:
        """A solid rectangle in the graph batch."""
        self.bars(np.array([x], np.float32), np.array([y + h], np.float32), w, np.array([h], np.float32),
                  np.asarray(rgba, np.float32).reshape(1, 4))

    def bars(self, x, bottom, width, heights, colors) -> None:
        """Vertical bars: left edges ``x`` (N,), common ``bottom`` (scalar or (N,)), ``heights`` (N,), colours (N, 4)."""
        x = np.asarray(x, np.float32)
        n = len(x)
        if n == 0:
            return
        b = np.broadcast_to(np.asarray(bottom, np.float32), (n,))
        t = b - np.asarray(heights, np.float32)
        x1 = x + np.float32(width)
        out = np.empty((n, 6, GRAPH_FLOATS), np.float32)
        out[..., 0] = np.stack([x, x1, x1, x, x1, x], axis=1)
        out[..., 1] = np.stack([t, t, b, t, b, b], axis=1)
        out[..., 2:6] = np.asarray(colors, np.float32).reshape(n, 1, 4)
        self._graph.append(out.reshape(-1, GRAPH_FLOATS))

    # -- drawing ---------------------------------------------------------------------
    def draw(self, fbo=None) -> int:
        """Draw the collected geometry over the frame in ``fbo`` (default the current target); returns draw calls."""
        ctx = self.ctx
        calls = 0
        if fbo is not None:
            fbo.use()
        ctx.disable(ctx.DEPTH_TEST | ctx.CULL_FACE)
        ctx.enable(ctx.BLEND)
        ctx.blend_func = ctx.SRC_ALPHA, ctx.ONE_MINUS_SRC_ALPHA
        screen = (float(self.size[0]), float(self.size[1]))
        try:
            for kind, parts, prog in (("text", self._text, self.prog), ("graph", self._graph, self.prog_graph)):
                if not parts:
                    continue
                data = np.concatenate(parts) if len(parts) > 1 else parts[0]
                n = len(data)
                self._ensure(kind, n)
                self._vbo[kind].write(data.tobytes())
                prog["u_screen"].value = screen
                if kind == "text":
                    self.atlas.use(0)
                    prog["u_atlas"].value = 0
                self._vao[kind].render(ctx.TRIANGLES, vertices=n)
                calls += 1
        finally:
            ctx.disable(ctx.BLEND)
        self.draw_calls = calls
        return calls

    def release(self) -> None:
        self.gpu.release_all()
