"""The batched forward renderer.

Design
------
* Every dynamic mesh lives in ONE vertex buffer. Faces are un-welded (3 vertices
  per triangle) so each vertex carries its face's material flag (exterior /
  interior) and a flat-or-smooth normal; each vertex also carries its body slot.
  Layout, 10 float32 per vertex: position(3) normal(3) uv(2) interior(1) body(1).
* Per-body data (position, quaternion, colour, flags) lives in an RGBA32F texture,
  4 texels per body, 256 bodies per row. ``set_transforms`` writes a numpy
  mirror; ``render`` uploads the used rows once per frame.
* Each pass draws all bodies with ONE call (``vao.render`` over the used vertex
  range): the shadow pass (depth only), the main pass, then the ground in two
  quads (where the casters' shadow can fall, with PCF lookups; the rest of the
  square without). Draw calls per frame: 4 whatever the number of bodies (1 for
  an empty scene: the ground alone), plus one depth pre-pass over the vertex
  span of fracture debris while there is any (meshes added as a group by
  ``add_meshes``: a break's fragments overlap heavily on screen, and llvmpipe
  shades every fragment that passes the depth test in draw order), minus the
  shadow pass in frames where no caster moved (the map is kept).
* Shadows: the light's orthographic frustum is fitted every frame to the
  bounding box of the shadow casters (clipped to ``max_shadow_radius`` around
  the camera target), its size quantised and its centre snapped to whole
  texels so edges do not shimmer. The map is redrawn only when a caster moved,
  was added or removed, or the light's frustum changed. The depth pass draws light-facing faces
  (culling front faces instead leaks light along contacts with the ground),
  with a slope-scaled polygon offset, and lookups are offset 1.5 texels along
  the normal: no acne on lit faces, shadows meet bodies at contacts.
* Stats (:class:`RenderStats`): ``render_ms`` is the wall time of
  :meth:`Renderer.render` (submission; on llvmpipe it includes vertex shading
  and the wait for the shadow pass, which the main pass samples); ``gpu_ms``
  is a GL timer query read three frames later (None where unsupported).
* Warm-up: the first frame into a target first draws every pass state once
  with throw-away meshes (:meth:`Renderer.warm_up`), so llvmpipe compiles its
  shader variants before a break needs them, not in the break's frame.
* Vertex ranges: appended into a capacity-doubling buffer; removed ranges are
  zeroed (degenerate triangles) and kept in a free list for reuse (first fit);
  when more than half of the used range is garbage the buffer is compacted.
  ``add_meshes`` packs a whole break into one contiguous range and one write.
* Handles are body slots; freed slots are reused.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np
from PIL import Image

from .camera import Camera, gl_bytes, look_at, orthographic
from .gpu import GpuResources
from .packing import FLOATS_PER_VERTEX, VERTEX_BYTES, pack_mesh, pack_meshes

BODY_TEXELS = 4
BODIES_PER_ROW = 256                 # must match shaders/common.glsl
BODY_TEX_WIDTH = BODY_TEXELS * BODIES_PER_ROW


@dataclass
class RenderStats:
    """One frame's numbers, as Unity's Stats window shows them."""

    batches: int = 0          # draw calls issued, all passes
    triangles: int = 0        # triangles those calls drew (degenerate garbage included)
    vertices: int = 0
    shadow_casters: int = 0   # bodies drawn into the shadow map
    render_ms: float = 0.0    # CPU time to submit the frame
    gpu_ms: float | None = None  # GPU time (timer query, a few frames old); None if unsupported

    def as_dict(self) -> dict:
        return asdict(self)


def _srgb_to_linear(c):
    """The shaders' gamma-2 approximation of sRGB (square in, square root out)."""
    return tuple(float(v) ** 2 for v in c)


def tone_map(linear_rgb):
    """The shaders' tone curve (shaders/lighting.glsl ``tone_map``)."""
    e = np.asarray(linear_rgb, dtype=np.float64) * 1.5
    return e * (1.0 + e * 0.16) / (1.0 + e)


class Renderer:
    """Batched forward renderer. ``fbo``: draw into this framebuffer (e.g. a
    backend's); None: the renderer owns an offscreen one of ``size``.
    ``shadow_size`` square depth map; ``pcf_taps`` (1, 4, 5) on the ground,
    ``mesh_pcf_taps`` on bodies; ``ground``: draw the checkered ground plane at
    ``ground_y``; ``light_dir``: the direction light travels."""

    def __init__(self, ctx, size=(1280, 720), fbo=None, *, shadow_size: int = 1024,
                 sky=(0.62, 0.74, 0.86), ground: bool = True, ground_y: float = 0.0,
                 ground_color=(0.55, 0.55, 0.52), light_dir=(-0.65, -1.0, 0.15),
                 max_shadow_radius: float = 40.0, initial_vertices: int = 1 << 15,
                 initial_bodies: int = BODIES_PER_ROW, timer: bool = True, pcf_taps: int = 4,
                 mesh_pcf_taps: int | None = 1):
        self.ctx = ctx
        self.gpu = GpuResources(ctx)
        self.size = (int(size[0]), int(size[1]))
        self.sky = tuple(float(c) for c in sky)
        self.ground = ground
        self.ground_y = float(ground_y)
        self.ground_color = tuple(ground_color)
        self.ground_tile = 1.0
        self.ground_half_size = 150.0           # the ground square follows the camera target
        d = -np.asarray(light_dir, dtype=np.float64)
        self.light_dir = d / np.linalg.norm(d)          # towards the light
        self.light_color = _srgb_to_linear((1.0, 0.96, 0.90))
        self.light_intensity = 2.3
        self.ambient_sky = _srgb_to_linear((0.60, 0.68, 0.80))
        self.ambient_ground = _srgb_to_linear((0.46, 0.41, 0.36))
        self.fog_density = 0.0075
        self.shadow_size = int(shadow_size)
        self.max_shadow_radius = float(max_shadow_radius)
        self.stats = RenderStats()
        self._frame = 0
        #: set the camera's aspect from the target size on every render (resizes just work)
        self.auto_aspect = True
        #: lay the bodies' depth before shading them (one more draw; each body pixel shaded once)
        self.depth_prepass = True

        # programs
        self._uniform_names: dict[int, frozenset] = {}
        # PCF taps on the ground (where shadows are big and seen) and on bodies (small,
        # busy surfaces: one bilinear 2x2 comparison is enough and saves llvmpipe time).
        mesh_pcf_taps = pcf_taps if mesh_pcf_taps is None else mesh_pcf_taps
        for t in (pcf_taps, mesh_pcf_taps):
            if t not in (1, 4, 5):
                raise ValueError(f"PCF taps must be 1, 4 or 5, got {t}")
        self.pcf_taps, self.mesh_pcf_taps = pcf_taps, mesh_pcf_taps
        defines = {"PCF_TAPS": pcf_taps}
        self.prog_mesh = self.gpu.program("mesh", {"PCF_TAPS": mesh_pcf_taps})
        self.prog_shadow = self.gpu.program("shadow")
        self.prog_ground = self.gpu.program("ground", defines)
        self.prog_ground_lit = self.gpu.program("ground", {"PCF_TAPS": 0})

        # ground: the shadow map's footprint on the ground (shadow lookups) and the
        # big square around it (no lookups: llvmpipe pays for every sample, so the
        # lookups are kept to where a shadow can be). 8 corners (x, z), one write a frame.
        self._ground_vbo = self.gpu.buffer(reserve=8 * 2 * 4, dynamic=True)
        self._ground_vao = self.gpu.vertex_array(self.prog_ground, [(self._ground_vbo, "2f", "in_xz")])
        self._ground_lit_vao = self.gpu.vertex_array(self.prog_ground_lit, [(self._ground_vbo, "2f", "in_xz")])
        self._footprint = None

        # shadow map
        self._shadow_tex = self.gpu.depth_texture((self.shadow_size, self.shadow_size))
        self._shadow_tex.compare_func = "<="
        self._shadow_tex.repeat_x = self._shadow_tex.repeat_y = False
        self._shadow_fbo = self.gpu.framebuffer(depth_attachment=self._shadow_tex)
        self._light_vp = np.eye(4, dtype=np.float32)
        self._normal_bias = 0.0

        # per-body data
        rows = max(1, math.ceil(initial_bodies / BODIES_PER_ROW))
        self._body = np.zeros((rows * BODIES_PER_ROW, BODY_TEXELS, 4), np.float32)
        self._radius = np.zeros(rows * BODIES_PER_ROW, np.float32)
        self._body_tex = self._make_body_texture(rows)
        self._free_slots: list[int] = []
        self._slot_hw = 0               # slots [0, _slot_hw) have been handed out at some time
        self._body_dirty = True

        # vertex storage
        self._vcap = int(initial_vertices)
        self._cpu = np.zeros((self._vcap, FLOATS_PER_VERTEX), np.float32)
        self._vbo = self.gpu.buffer(reserve=self._vcap * VERTEX_BYTES, dynamic=True)
        self._vao_mesh = self._vao_shadow = None
        self._build_vaos()
        self._hw = 0                    # vertices [0, _hw) are drawn
        self._free: list[list[int]] = []   # sorted [start, count] garbage ranges below _hw
        self._garbage = 0
        self._ranges: dict[int, tuple[int, int]] = {}  # handle -> (first vertex, count)
        self.compactions = 0
        self.grows = 0
        self._shadow_stale = True         # a caster may have moved since the shadow map was drawn
        self._shadow_vp = None            # the light matrix the shadow map was drawn with
        self._prepass: set[int] = set()   # handles drawn in the depth pre-pass (fracture debris)
        self._prepass_span = False        # cached (first, count) or None; False: recompute
        #: run :meth:`warm_up` before the first frame into each target
        self.warm = True
        self._warmed: list = []

        # render target
        self._own_fbo = fbo is None
        self.fbo = fbo if fbo is not None else self._make_fbo(self.size)

        # GPU timer queries (ring: read a result a few frames after issuing it)
        self._queries = []
        if timer:
            try:
                self._queries = [self.gpu.query(time=True) for _ in range(3)]
            except Exception:
                self._queries = []
        self._query_used = [False] * len(self._queries)

    # -- construction helpers -------------------------------------------------------
    def _make_fbo(self, size):
        color = self.gpu.renderbuffer(size, 4)
        depth = self.gpu.depth_renderbuffer(size)
        return self.gpu.framebuffer([color], depth)

    def _release_fbo(self, fbo):
        self._warmed = [t for t in self._warmed if t is not fbo]
        attachments = list(fbo.color_attachments) + [fbo.depth_attachment]
        self.gpu.release(fbo)
        for a in attachments:
            self.gpu.release(a)

    def _make_body_texture(self, rows):
        tex = self.gpu.texture((BODY_TEX_WIDTH, rows), 4, dtype="f4")
        tex.filter = (self.ctx.NEAREST, self.ctx.NEAREST)
        tex.repeat_x = tex.repeat_y = False
        return tex

    def _build_vaos(self):
        self.gpu.release(self._vao_mesh)
        self.gpu.release(self._vao_shadow)
        self._vao_mesh = self.gpu.vertex_array(self.prog_mesh, [
            (self._vbo, "3f 3f 2f 1f 1f", "in_position", "in_normal", "in_uv", "in_interior", "in_body")])
        self._vao_shadow = self.gpu.vertex_array(self.prog_shadow, [
            (self._vbo, "3f 24x 1f", "in_position", "in_body")])

    # -- body slots -------------------------------------------------------------------
    def _alloc_slot(self) -> int:
        if self._free_slots:
            return self._free_slots.pop()
        slot = self._slot_hw
        if slot >= len(self._body):
            rows = 2 * (len(self._body) // BODIES_PER_ROW)
            body = np.zeros((rows * BODIES_PER_ROW, BODY_TEXELS, 4), np.float32)
            body[:len(self._body)] = self._body
            radius = np.zeros(rows * BODIES_PER_ROW, np.float32)
            radius[:len(self._radius)] = self._radius
            self._body, self._radius = body, radius
            self.gpu.release(self._body_tex)
            self._body_tex = self._make_body_texture(rows)
        self._slot_hw += 1
        return slot

    # -- vertex ranges -------------------------------------------------------------------
    def _alloc_vertices(self, n: int) -> int:
        for i, (start, count) in enumerate(self._free):
            if count >= n:                       # first fit
                if count == n:
                    self._free.pop(i)
                else:
                    self._free[i] = [start + n, count - n]
                self._garbage -= n
                return start
        if self._hw + n > self._vcap:
            self._grow(self._hw + n)
        start = self._hw
        self._hw += n
        return start

    def _grow(self, needed: int):
        cap = self._vcap
        while cap < needed:
            cap *= 2
        cpu = np.zeros((cap, FLOATS_PER_VERTEX), np.float32)
        cpu[:self._hw] = self._cpu[:self._hw]
        self._cpu = cpu
        old = self._vbo
        self._vbo = self.gpu.buffer(reserve=cap * VERTEX_BYTES, dynamic=True)
        if self._hw:
            self.ctx.copy_buffer(self._vbo, old, size=self._hw * VERTEX_BYTES)
        self._build_vaos()
        self.gpu.release(old)
        self._vcap = cap
        self.grows += 1

    def _free_vertices(self, start: int, count: int):
        if count == 0:
            return
        self._cpu[start:start + count] = 0.0
        self._vbo.clear(size=count * VERTEX_BYTES, offset=start * VERTEX_BYTES)
        # insert sorted and merge neighbours
        free = self._free
        lo, hi = 0, len(free)
        while lo < hi:
            mid = (lo + hi) // 2
            if free[mid][0] < start:
                lo = mid + 1
            else:
                hi = mid
        free.insert(lo, [start, count])
        self._garbage += count
        if lo + 1 < len(free) and free[lo][0] + free[lo][1] == free[lo + 1][0]:
            free[lo][1] += free[lo + 1][1]
            free.pop(lo + 1)
        if lo > 0 and free[lo - 1][0] + free[lo - 1][1] == free[lo][0]:
            free[lo - 1][1] += free[lo][1]
            free.pop(lo)
        # a free tail just lowers the high-water mark
        if free and free[-1][0] + free[-1][1] == self._hw:
            s, c = free.pop()
            self._hw = s
            self._garbage -= c
        if self._garbage > self._hw // 2 and self._hw > 3 * 1024:
            self._compact()

    def _compact(self):
        """Pack live ranges to the front (stable order) with one buffer write."""
        live = sorted(self._ranges.items(), key=lambda kv: kv[1][0])
        if live:
            parts = [self._cpu[s:s + c] for _, (s, c) in live]
            packed = np.concatenate(parts)
        else:
            packed = np.zeros((0, FLOATS_PER_VERTEX), np.float32)
        n = len(packed)
        pos = 0
        for h, (s, c) in live:
            self._ranges[h] = (pos, c)
            pos += c
        self._cpu[:n] = packed
        self._cpu[n:self._hw] = 0.0
        if n:
            self._vbo.write(packed.tobytes(), offset=0)
        self._hw = n
        self._free = []
        self._garbage = 0
        self.compactions += 1
        self._prepass_span = False

    # -- public mesh API (used by the scene code) -------------------------------------------
    def add_mesh(self, vertices, faces, interior=None, uv=None, color=(0.75, 0.72, 0.68),
                 casts_shadow: bool = True) -> int:
        """Upload one mesh (body frame); returns its handle. Hidden at the origin until a transform arrives."""
        return self.add_meshes([dict(vertices=vertices, faces=faces, interior=interior, uv=uv,
                                     color=color, casts_shadow=casts_shadow)])[0]

    def add_meshes(self, meshes, depth_prepass: bool | None = None) -> list[int]:
        """Upload many meshes with a single buffer write (one contiguous range); returns their handles.

        ``depth_prepass``: draw these meshes in the depth pre-pass (worth it where they
        overlap on screen, as a break's fragments do); None: when there are several
        (a break hands its fragments over in one call).

        All meshes are packed in one pass (:func:`pack_meshes`); body slots, colours and
        bounding radii are set with array writes."""
        meshes = list(meshes)
        m = len(meshes)
        if m == 0:
            return []
        block, counts = pack_meshes(meshes)
        handles = [self._alloc_slot() for _ in range(m)]
        slots = np.array(handles, dtype=np.intp)
        total = len(block)
        if total:
            block[:, 9] = np.repeat(slots, counts).astype(np.float32)
        b = self._body
        b[slots] = 0.0
        b[slots, 0, 3] = 1.0                     # visible
        b[slots, 1, 3] = 1.0                     # identity quaternion (x, y, z, w)
        b[slots, 2, :3] = [m_.get("color") if m_.get("color") is not None else (0.75, 0.72, 0.68) for m_ in meshes]
        b[slots, 2, 3] = [1.0 if m_.get("casts_shadow", True) else 0.0 for m_ in meshes]
        verts = [np.asarray(m_["vertices"], dtype=np.float64).reshape(-1, 3) for m_ in meshes]
        nv = np.array([len(v) for v in verts])
        radius = np.zeros(m)
        if nv.sum():
            sq = np.einsum("ij,ij->i", *(2 * [np.concatenate(verts)]))
            nz = nv > 0
            starts = np.concatenate([[0], np.cumsum(nv)[:-1]])[nz]
            radius[nz] = np.sqrt(np.maximum.reduceat(sq, starts))
        self._radius[slots] = radius
        self._body_dirty = True
        start = self._alloc_vertices(total) if total else 0
        pos = start
        for h, c in zip(handles, counts.tolist()):
            self._ranges[h] = (pos, c)
            pos += c
        if total:
            self._cpu[start:start + total] = block
            self._vbo.write(block.tobytes(), offset=start * VERTEX_BYTES)
        self._shadow_stale = True
        if (m > 1) if depth_prepass is None else depth_prepass:
            self._prepass.update(handles)
            self._prepass_span = False
        return handles

    def remove_mesh(self, handle: int) -> None:
        rng = self._ranges.pop(int(handle), None)
        if rng is None:
            raise KeyError(f"no mesh with handle {handle}")
        self._body[handle] = 0.0              # invisible, casts nothing
        self._radius[handle] = 0.0
        self._free_slots.append(int(handle))
        self._body_dirty = True
        self._shadow_stale = True
        if handle in self._prepass:
            self._prepass.discard(handle)
            self._prepass_span = False
        self._free_vertices(*rng)

    def remove_meshes(self, handles) -> None:
        for h in handles:
            self.remove_mesh(h)

    def set_transforms(self, handles, positions, quats_xyzw) -> None:
        """Body poses (world): positions (K, 3), quaternions (K, 4) as x, y, z, w."""
        h = np.asarray(handles, dtype=np.intp)
        if h.size == 0:
            return
        before = self._body[h, :2].copy()
        self._body[h, 0, :3] = positions
        self._body[h, 1, :] = quats_xyzw
        if not np.array_equal(before, self._body[h, :2]):   # a resting scene leaves the shadow map as it is
            self._body_dirty = True
            self._shadow_stale = True

    def set_color(self, handle: int, color) -> None:
        self._body[handle, 2, :3] = color
        self._body_dirty = True

    def set_casts_shadow(self, handle: int, flag: bool) -> None:
        self._body[handle, 2, 3] = 1.0 if flag else 0.0
        self._body_dirty = True
        self._shadow_stale = True

    @property
    def mesh_count(self) -> int:
        return len(self._ranges)

    def has_mesh(self, handle: int) -> bool:
        return int(handle) in self._ranges

    @property
    def buffer_info(self) -> dict:
        return {"capacity": self._vcap, "used": self._hw, "garbage": self._garbage,
                "live": self._hw - self._garbage, "free_ranges": len(self._free),
                "compactions": self.compactions, "grows": self.grows}

    # -- frame ------------------------------------------------------------------------------
    def resize(self, width: int, height: int) -> None:
        width, height = max(int(width), 1), max(int(height), 1)
        if (width, height) == self.size:
            return
        self.size = (width, height)
        if self._own_fbo:
            self._release_fbo(self.fbo)
            self.fbo = self._make_fbo(self.size)

    def set_target(self, fbo, size=None) -> None:
        """Render into another framebuffer (e.g. a window's ``ctx.screen``)."""
        if self._own_fbo:
            self._release_fbo(self.fbo)
        self._own_fbo = False
        self.fbo = fbo
        if size is not None:
            self.size = (int(size[0]), int(size[1]))

    def _update_light(self, camera: Camera):
        n = self._slot_hw
        body = self._body[:n]
        mask = (body[:, 0, 3] > 0.5) & (body[:, 2, 3] > 0.5)
        casters = int(mask.sum())
        if casters == 0:
            return 0
        pos = body[mask, 0, :3].astype(np.float64)
        r = self._radius[:n][mask, None].astype(np.float64)
        lo = (pos - r).min(axis=0)
        hi = (pos + r).max(axis=0)
        # keep the shadow map near the camera's focus when bodies are spread far
        m = self.max_shadow_radius
        t = np.asarray(camera.target, dtype=np.float64)
        lo = np.clip(lo, t - m, t + m)
        hi = np.clip(hi, t - m, t + m)
        hi = np.maximum(hi, lo + 1e-3)
        center = (lo + hi) / 2.0
        radius = max(float(np.linalg.norm(hi - lo)) / 2.0, 0.5)
        radius = 2.0 ** (math.ceil(math.log2(radius) * 4.0) / 4.0)   # quantised: less shimmer
        L = self.light_dir
        up = (0.0, 1.0, 0.0) if abs(L[1]) < 0.99 else (0.0, 0.0, 1.0)
        view = look_at(center, center - L, up).astype(np.float64)   # view at the centre
        texel = 2.0 * radius / self.shadow_size
        # snap the centre to whole texels in light space (stable shadow edges)
        cx, cy = view[0, :3] @ center, view[1, :3] @ center
        dx = math.floor(cx / texel) * texel - cx
        dy = math.floor(cy / texel) * texel - cy
        height = max(float(center[1] - self.ground_y), 0.0)
        depth_to_ground = height / max(L[1], 0.1) + radius + 1.0
        proj = orthographic(-radius + dx, radius + dx, -radius + dy, radius + dy,
                            -(radius + 1.0), depth_to_ground).astype(np.float64)
        # the view has its eye at the centre; ortho near/far are distances from it
        self._light_vp = (proj @ view).astype(np.float32)
        self._normal_bias = 1.5 * texel
        # where a shadow can fall on the ground: the casters' box projected along the
        # light onto the ground, as an (x, z) rectangle, slightly grown (PCF reach).
        # Tighter than the light square's whole footprint: llvmpipe pays for every
        # shadow lookup, and outside this rectangle the ground is lit for certain.
        box = np.array([[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]]
                        for i in (0, 1) for j in (0, 1) for k in (0, 1)])
        t = (box[:, 1] - self.ground_y) / max(L[1], 1e-3)
        proj = box - L[None, :] * t[:, None]
        pad = 4.0 * texel + 0.02
        x0, z0 = proj[:, 0].min() - pad, proj[:, 2].min() - pad
        x1, z1 = proj[:, 0].max() + pad, proj[:, 2].max() + pad
        self._footprint = np.array([(x0, z0), (x1, z0), (x0, z1), (x1, z1)], dtype=np.float32)
        return casters

    def _prepass_range(self):
        """(first, count): the vertex span of the meshes marked for the depth pre-pass, or None."""
        if self._prepass_span is False:
            rs = [self._ranges[h] for h in self._prepass if h in self._ranges]
            self._prepass_span = (min(s for s, _ in rs), max(s + c for s, c in rs)) if rs else None
            if self._prepass_span is not None:
                s, e = self._prepass_span
                self._prepass_span = (s, e - s)
        return self._prepass_span

    def _draw(self, vao, mode, vertices: int, triangles: int, first: int = 0):
        vao.render(mode, vertices=vertices, first=first)
        s = self.stats
        s.batches += 1
        s.vertices += vertices
        s.triangles += triangles

    def render(self, camera: Camera, fbo=None) -> RenderStats:
        """Draw the frame into ``fbo`` (default: the renderer's target) and return its stats.

        The first frame into a target first runs :meth:`warm_up` on it."""
        target = fbo if fbo is not None else self.fbo
        if self.warm and not any(t is target for t in self._warmed):
            self.warm_up(camera, target)
        return self._render(camera, target)

    def warm_up(self, camera: Camera, fbo=None) -> None:
        """Draw every pass variant once, with two throw-away meshes, then leave no trace.

        Why: llvmpipe (like GPU drivers with pipeline caches) compiles a shader
        variant per render state the first time it is used. The depth pre-pass
        and the ``<=`` shading pass only appear once fracture debris exists, so
        without this the first break's frame paid ~4 ms of LLVM compilation on
        top of the break itself. Two frames are drawn: one with a lone mesh
        (shading with ``<``) and one with a debris group (pre-pass, ``<=``).
        Buffers, body slots and stats are restored exactly as they were; the
        vertex range used is cleared on the GPU.
        """
        target = fbo if fbo is not None else self.fbo
        self._warmed.append(target)
        saved = (self._slot_hw, list(self._free_slots), self._hw, [list(r) for r in self._free], self._garbage,
                 self._queries, self._frame, self.stats, self._shadow_vp)
        self._queries = []
        from fracture.shapes import cube

        box = cube(0.2)
        t = np.asarray(camera.target, dtype=np.float32).reshape(3)
        made = []
        try:
            for group in (1, 2):
                hs = self.add_meshes([dict(vertices=box.vertices, faces=box.faces,
                                           interior=np.arange(len(box.faces)) % 2 == 0)] * group)
                made += hs
                self.set_transforms(hs, np.tile(t, (len(hs), 1)), np.tile([0, 0, 0, 1.0], (len(hs), 1)))
                self._render(camera, target)
            self.ctx.finish()
        finally:
            spans = [self._ranges.pop(h) for h in made if h in self._ranges]
            for h in made:
                self._body[h] = 0.0
                self._radius[h] = 0.0
                self._prepass.discard(h)
            for s, c in spans:
                self._cpu[s:s + c] = 0.0
                self._vbo.clear(size=c * VERTEX_BYTES, offset=s * VERTEX_BYTES)
            (self._slot_hw, self._free_slots, self._hw, self._free, self._garbage,
             self._queries, self._frame, self.stats, self._shadow_vp) = saved
            self._prepass_span = False
            self._body_dirty = self._shadow_stale = True

    def _render(self, camera: Camera, target) -> RenderStats:
        t0 = time.perf_counter()
        ctx = self.ctx
        stats = self.stats = RenderStats(gpu_ms=None)
        width, height = self.size
        if self.auto_aspect:
            camera.aspect = width / max(height, 1)

        # GPU time of the frame issued len(ring) frames ago
        q = None
        if self._queries:
            k = self._frame % len(self._queries)
            q = self._queries[k]
            if self._query_used[k]:
                self._last_gpu_ms = q.elapsed / 1e6
            stats.gpu_ms = getattr(self, "_last_gpu_ms", None)
            self._query_used[k] = True

        if self._body_dirty and self._slot_hw:
            rows = math.ceil(self._slot_hw / BODIES_PER_ROW)
            self._body_tex.write(self._body[:rows * BODIES_PER_ROW].tobytes(),
                                 viewport=(0, 0, BODY_TEX_WIDTH, rows))
            self._body_dirty = False

        casters = self._update_light(camera) if self._hw else 0
        stats.shadow_casters = casters
        light_vp = gl_bytes(self._light_vp)
        view_proj = gl_bytes(camera.view_projection)

        if q is not None:
            q.__enter__()
        try:
            ctx.enable(ctx.DEPTH_TEST | ctx.CULL_FACE)
            # 1. shadow pass: faces towards the light (back faces culled: culling front
            #    faces instead leaks light where a body's bottom touches the ground);
            #    slope-scaled polygon offset + the normal offset on lookup against acne
            #    Drawn only when a caster moved (or was added, removed) or the light's
            #    frustum changed: a resting scene keeps last frame's map.
            redraw = self._shadow_stale or self._shadow_vp != light_vp
            if redraw:
                self._shadow_fbo.use()
                self._shadow_fbo.clear(depth=1.0)
                self._shadow_stale = False
                self._shadow_vp = light_vp
            if casters and redraw:
                ctx.cull_face = "back"
                ctx.polygon_offset = (2.0, 4.0)
                self._body_tex.use(0)
                self._set_uniforms(self.prog_shadow, {"u_bodies": 0, "u_light_vp": light_vp, "u_all_bodies": 0.0})
                self._draw(self._vao_shadow, ctx.TRIANGLES, self._hw, self._hw // 3)
                ctx.polygon_offset = (0.0, 0.0)

            # 2. main pass
            target.use()
            target.viewport = (0, 0, width, height)
            target.clear(*self.sky, 1.0, depth=1.0)
            ctx.cull_face = "back"
            self._body_tex.use(0)
            self._shadow_tex.use(1)
            common = self._common_uniforms(camera, casters)
            span = self._prepass_range() if self._hw and self.depth_prepass else None
            if span is not None:
                # 2a. depth pre-pass over the fracture debris (the depth-only program, camera
                #     matrix): a break's fragments overlap a lot (interior faces behind each
                #     other) and llvmpipe shades every fragment that passes the depth test in
                #     draw order; with their depth laid first, 2b shades each pixel once.
                #     Only the debris span: for many separate bodies the extra vertex pass
                #     (single-threaded on llvmpipe) costs more than the overdraw it saves.
                first, count = span
                self._set_uniforms(self.prog_shadow, {"u_light_vp": view_proj, "u_all_bodies": 1.0})
                self._draw(self._vao_shadow, ctx.TRIANGLES, count, count // 3, first=first)
                # 2b. shading; depth equal to the pre-pass passes (invariant gl_Position)
                ctx.depth_func = "<="
            if self._hw:
                p = self.prog_mesh
                self._set_uniforms(p, common)
                self._set_uniforms(p, {"u_bodies": 0, "u_view_proj": view_proj, "u_light_vp": light_vp})
                self._draw(self._vao_mesh, ctx.TRIANGLES, self._hw, self._hw // 3)
                ctx.depth_func = "<"
            if self.ground:
                self._draw_ground(camera, common, view_proj, light_vp, casters)
            ctx.disable(ctx.DEPTH_TEST | ctx.CULL_FACE)
        finally:
            if q is not None:
                q.__exit__(None, None, None)
        self._frame += 1
        stats.render_ms = (time.perf_counter() - t0) * 1000.0
        return stats

    def _draw_ground(self, camera, common, view_proj, light_vp, casters):
        ctx = self.ctx
        cx, cz, h = float(camera.target[0]), float(camera.target[2]), self.ground_half_size
        square = np.array([(cx - h, cz - h), (cx + h, cz - h), (cx - h, cz + h), (cx + h, cz + h)], np.float32)
        shadowed = casters > 0 and self._footprint is not None
        data = np.concatenate([self._footprint if shadowed else square, square])
        self._ground_vbo.write(data.tobytes())
        albedo = np.asarray(_srgb_to_linear(self.ground_color))
        sky = np.asarray(self.ambient_sky)
        sun = np.asarray(self.light_color) * self.light_intensity * max(float(self.light_dir[1]), 0.0)
        ground = {"u_view_proj": view_proj, "u_light_vp": light_vp, "u_ground_y": self.ground_y,
                  "u_ground_lit": tuple(tone_map(albedo * (sky + sun))),
                  "u_ground_shade": tuple(tone_map(albedo * sky)), "u_tile": self.ground_tile}
        ctx.disable(ctx.CULL_FACE)
        if shadowed:
            p = self.prog_ground
            self._set_uniforms(p, common)
            self._set_uniforms(p, ground)
            self._draw(self._ground_vao, ctx.TRIANGLE_STRIP, 4, 2)
            # the rest of the square, pushed back so the footprint wins where they overlap
            ctx.polygon_offset = (1.0, 4.0)
        p = self.prog_ground_lit
        self._set_uniforms(p, common)
        self._set_uniforms(p, ground)
        self._draw(self._ground_lit_vao, ctx.TRIANGLE_STRIP, 4, 2, first=4)
        ctx.polygon_offset = (0.0, 0.0)

    def _common_uniforms(self, camera, casters) -> dict:
        li = tuple(c * self.light_intensity for c in self.light_color)
        return {
            "u_light_dir": tuple(np.asarray(self.light_dir, dtype=np.float64).tolist()),
            "u_light_color": li,
            "u_ambient_sky": self.ambient_sky,
            "u_ambient_ground": self.ambient_ground,
            "u_eye": tuple(np.asarray(camera.eye, dtype=np.float64).reshape(3).tolist()),
            "u_sky_linear": _srgb_to_linear(self.sky),
            "u_fog_density": self.fog_density,
            "u_shadow": 1,
            "u_shadow_texel": (1.0 / self.shadow_size, 1.0 / self.shadow_size),
            "u_shadow_on": 1.0 if casters else 0.0,
            "u_normal_bias": self._normal_bias,
        }

    def _set_uniforms(self, prog, values: dict):
        # Why the cached name set: ``name in program`` walks every member of a moderngl Program
        # (no __contains__), ~0.4 ms a frame over the 7 uniform writes.
        names = self._uniform_names.get(id(prog))
        if names is None:
            names = self._uniform_names[id(prog)] = frozenset(prog)
        for k, v in values.items():
            if k in names:
                if isinstance(v, bytes):
                    prog[k].write(v)
                else:
                    prog[k].value = v

    # -- output -------------------------------------------------------------------------
    def read_pixels(self, fbo=None) -> np.ndarray:
        """The target's colour as (H, W, 3) uint8, top row first."""
        target = fbo if fbo is not None else self.fbo
        w, h = self.size
        data = target.read(viewport=(0, 0, w, h), components=3, alignment=1)
        return np.frombuffer(data, np.uint8).reshape(h, w, 3)[::-1].copy()

    def screenshot(self, path, fbo=None) -> str:
        from pathlib import Path

        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(self.read_pixels(fbo)).save(p)
        return str(p)

    # -- lifetime -------------------------------------------------------------------------
    def resource_counts(self) -> dict:
        return self.gpu.counts()

    def release(self) -> None:
        """Free every GPU object this renderer created (a framebuffer passed in is not ours)."""
        self.gpu.release_all()
        self._ranges.clear()
        self._prepass.clear()
        self._prepass_span = False
        self._queries = []
        self._query_used = []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()
