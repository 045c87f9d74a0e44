"""The batched forward renderer: the passes, over storage that lives in its own modules.

Design
------
* Every dynamic mesh lives in ONE vertex buffer (:mod:`game.render.pool`).
  Faces are un-welded (:mod:`game.render.packing`, 10 float32 per vertex) so
  each vertex carries its face's material flag (exterior / interior), a
  flat-or-smooth normal and its body slot.
* Per-body data (pose, colour, flags) lives in a texture (:mod:`game.render.bodies`);
  ``set_transforms`` writes its numpy mirror, ``render`` uploads the used rows
  once per frame. Handles are body slots; freed slots are reused.
* Each pass draws all bodies with ONE call: the shadow pass (depth only), the
  main pass, then the ground in two quads (:mod:`game.render.ground`). Draw
  calls per frame: 4 whatever the number of bodies (1 for an empty scene: the
  ground alone), minus the shadow pass in frames where no caster moved (the map
  is kept).
* Draw order: the shadow and main passes draw through the pool's index buffer
  (:meth:`Renderer._draw_order`): the visible meshes, nearest body first, each
  corner through its mesh's first bit-identical vertex (weld indices: a fracture
  cell's ~126 corners are ~66 distinct vertices). llvmpipe shades every fragment
  that passes the depth test in draw order; nearest first, a break's fragments
  (which overlap heavily on screen) are shaded about once per pixel without a
  depth pre-pass. The order is rewritten (one write) only when it changes.
* Depth pre-pass (``depth_prepass``, off by default): one more draw laying the
  depth of fracture debris (meshes added as a group by ``add_meshes``) before
  shading. It paid with the pool's order (pile of 100 fragments, 1280x720: about
  -1.4 ms of shading for +4 ms of depth-only raster and vertex work, net under
  1 ms); with nearest-first order it costs more than it saves in every case
  measured (pile settled/moving, the break's assembled cells, the camera close
  over the pile: frames 10-18 % faster without it), so it is kept as an option.
* Shadows: the light's orthographic frustum is fitted to the shadow casters
  (:func:`game.render.shadow.fit_light`: quantised size, texel-snapped centre)
  and kept while they stay inside it and it is at most one size step too big.
  The map (:mod:`game.render.shadowmap`) is redrawn only when a caster moved,
  was added or removed, or the frustum changed; once the resting casters have
  held for ``SHADOW_STABLE_FRAMES``, a frame in which a few bodies move only
  patches it (the resting map restored where they were and are, then only they
  are drawn: a settled pile of 100 fragments under one rolling ball, 1280x720,
  frame 16.7-20.9 -> 14.0-15.8 ms, pixel for pixel the full redraw). The
  depth pass draws light-facing faces (culling front faces instead leaks light
  along contacts with the ground), with a slope-scaled polygon offset, and
  lookups are offset 1.5 texels along the normal: no acne on lit faces,
  shadows meet bodies at contacts.
* Ground layer (:class:`game.render.ground.GroundLayer`): under a camera that
  holds still, the sky and the ground square come from a target of their own,
  copied into the frame (one blit, colour and depth) instead of the clear and
  the square's ~12 ms of per-pixel work on llvmpipe at 1280x720; the footprint
  quad (the ground's shadows) is drawn every frame. Drawn in a still camera's
  second frame, kept while its key (size, camera matrix, square, uniforms)
  holds; pixel for pixel the frame that draws the square. A second layer adds
  the footprint while the shadow map, the light and the footprint hold too (a
  scene at rest: a frame is one blit and the bodies). A third holds the square
  and the resting casters' shadows (drawn once per resting map, from it) for the
  frames that patch the map: the footprint is then drawn again only inside the
  screen rectangle the moving casters' shadows can reach (a pile at rest under a
  rolling ball, 1280x720: 13.2-14.7 -> 11.9-12.9 ms a frame; the picture up to
  one level of rounding, and ties where bodies meet the ground). Draw calls: the
  square's (and the footprint's) drop out while a layer is used.
* Creep: a caster has moved, for the shadow map, only once a point of its
  bounding sphere is ``SHADOW_MOVE_TEXELS`` of a texel from where it last moved
  (:meth:`BodyTable.set_poses`): a settling pile creeps by micrometres a frame
  for a second or more, and each frame would redraw the map and the ground's
  shadows for a shadow that moves by nothing visible. The bodies are drawn
  where they are.
* Stats (:class:`RenderStats`): ``render_ms`` is the wall time of
  :meth:`Renderer.render` (submission; on llvmpipe it includes vertex shading
  and the wait for the shadow pass, which the main pass samples); ``gpu_ms``
  is a GL timer query read three frames later (:mod:`game.render.timer`; None
  where unsupported).
* Warm-up: the first frame into a target first draws every pass state once
  with throw-away meshes (:meth:`Renderer.warm_up`), so llvmpipe compiles its
  shader variants before a break needs them, not in the break's frame.
* Every GL object is created through one :class:`game.render.gpu.GpuResources`,
  which counts them; :meth:`Renderer.release` frees them all.
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from fracture import cube

from .bodies import BodyTable, bounding_radii
from .camera import Camera, gl_bytes
from .ground import Ground, GroundLayer
from .gpu import GpuResources
from .lighting import srgb_to_linear, tone_map
from .packing import pack_meshes, weld_indices
from .pool import VertexPool
from .settings import DEFAULTS, PCF_TAP_CHOICES
from .shadow import (FOOTPRINT_PAD, FOOTPRINT_PAD_TEXELS, RADIUS_STEPS_PER_OCTAVE, caster_box, fit_light,
                     ground_footprint, quantised_radius, spheres_shadow_rect)
from .shadowmap import ShadowMap
from .timer import FrameTimer
from .uniforms import UniformWriter

NORMAL_BIAS_TEXELS = 1.5      # shadow lookups move this many texels along the surface normal
#: A body whose pose changed within this many frames is a *moving* caster; the others rest, and their
#: shadow depth is kept in the resting map (game/render/shadowmap.py).
SHADOW_SETTLE_FRAMES = 8
#: Frames only patch the shadow map once the resting casters have not changed for this many frames
#: (while a pile settles its bodies come to rest one by one, and each would redraw the resting map).
SHADOW_STABLE_FRAMES = 12
#: ... and while the moving casters' rectangle (this frame's and last frame's) is at most this fraction
#: of the map; beyond it every caster is redrawn.
SHADOW_PATCH_MAX_FRACTION = 0.25
SHADOW_PATCH_PAD_TEXELS = 2   # the rectangle's margin around the casters' projected spheres
#: A caster has moved (for the shadow map) once a point of its bounding sphere is this many shadow texels
#: from where it was when it last moved: a pile settling creeps by micrometres a frame for a second or two.
SHADOW_MOVE_TEXELS = 0.25
#: Meshes kept packed under their ``key`` (:meth:`Renderer.add_mesh`): a game fires a few projectile sizes.
PACKED_CACHE_SIZE = 16


@dataclass
class RenderStats:
    """One frame's numbers, as Unity's Stats window shows them."""

    batches: int = 0          # draw calls issued, all passes
    triangles: int = 0        # triangles those calls drew (hidden meshes included, except in the shadow and
                              # main passes, which draw visible meshes only; pre-pass: garbage included)
    vertices: int = 0
    shadow_casters: int = 0   # bodies drawn into the shadow map
    render_ms: float = 0.0    # CPU time to submit the frame
    gpu_ms: float | None = None  # GPU time (timer query, a few frames old); None if unsupported

    def as_dict(self) -> dict:
        return asdict(self)


class Renderer:
    """Batched forward renderer. ``fbo``: draw into this framebuffer (e.g. a
    backend's); None: the renderer owns an offscreen one of ``size``.
    ``shadow_size`` square depth map; ``pcf_taps`` (1, 4, 5) on the ground,
    ``mesh_pcf_taps`` on bodies; ``ground``: draw the checkered ground plane at
    ``ground_y``; ``light_dir``: the direction light travels. Defaults:
    :data:`game.render.settings.DEFAULTS`."""

    def __init__(self, ctx, size=DEFAULTS.size, fbo=None, *, shadow_size: int = DEFAULTS.shadow_size,
                 sky=DEFAULTS.sky, ground: bool = DEFAULTS.ground, ground_y: float = DEFAULTS.ground_y,
                 ground_color=DEFAULTS.ground_color, light_dir=DEFAULTS.light_dir,
                 max_shadow_radius: float = DEFAULTS.max_shadow_radius,
                 initial_vertices: int = DEFAULTS.initial_vertices, initial_bodies: int = DEFAULTS.initial_bodies,
                 timer: bool = DEFAULTS.timer, pcf_taps: int = DEFAULTS.pcf_taps,
                 mesh_pcf_taps: int | None = DEFAULTS.mesh_pcf_taps):
        self.ctx = ctx
        self.gpu = GpuResources(ctx)
        self.size = (int(size[0]), int(size[1]))
        self.sky = tuple(float(c) for c in sky)
        self.ground = ground
        self.ground_y = float(ground_y)
        self.ground_color = tuple(ground_color)
        self.ground_tile = DEFAULTS.ground_tile
        self.ground_half_size = DEFAULTS.ground_half_size      # the ground square follows the camera target
        d = -np.asarray(light_dir, dtype=np.float64)
        self.light_dir = d / np.linalg.norm(d)          # towards the light
        self.light_color = srgb_to_linear(DEFAULTS.light_color)
        self.light_intensity = DEFAULTS.light_intensity
        self.ambient_sky = srgb_to_linear(DEFAULTS.ambient_sky)
        self.ambient_ground = srgb_to_linear(DEFAULTS.ambient_ground)
        self.fog_density = DEFAULTS.fog_density
        self.shadow_size = int(shadow_size)
        self.max_shadow_radius = float(max_shadow_radius)
        self.stats = RenderStats()
        self._frame = 0
        #: set the camera's aspect from the target size on every render (resizes just work)
        self.auto_aspect = True
        #: lay fracture debris' depth before shading it (one more draw; each debris pixel shaded once).
        #: Off: with nearest-first draw order the shading it saves is less than its own cost (module docstring)
        self.depth_prepass = False

        # PCF taps on the ground (where shadows are big and seen) and on bodies (small,
        # busy surfaces: one bilinear 2x2 comparison is enough and saves llvmpipe time).
        mesh_pcf_taps = pcf_taps if mesh_pcf_taps is None else mesh_pcf_taps
        for t in (pcf_taps, mesh_pcf_taps):
            if t not in PCF_TAP_CHOICES:
                raise ValueError(f"PCF taps must be 1, 4 or 5, got {t}")
        self.pcf_taps, self.mesh_pcf_taps = pcf_taps, mesh_pcf_taps
        self._set_uniforms = UniformWriter()
        self.prog_mesh = self.gpu.program("mesh", {"PCF_TAPS": mesh_pcf_taps})
        self.prog_shadow = self.gpu.program("shadow")
        self.prog_restore = self.gpu.program("shadow_restore")
        self._vao_restore = self.gpu.vertex_array(self.prog_restore, [])   # one triangle from gl_VertexID
        self._ground = Ground(self.gpu, pcf_taps)

        self._shadow = ShadowMap(self.gpu, self.shadow_size)
        self._light_vp = np.eye(4, dtype=np.float32)   # the last fitted light matrix (kept without casters)
        self._light_texel = 1.0
        self._light_fit = None           # (centre, half size) of the casters' box the frustum was fitted to
        self._resting_since = 0          # the frame the resting casters last changed
        self._moving_rect = None         # texel rectangle of the moving casters drawn into the map, or None
        self._normal_bias = 0.0
        self._footprint = None                         # where casters' shadows can fall on the ground

        self._bodies = BodyTable(self.gpu, initial_bodies)
        self._vao_mesh = self._vao_shadow = self._vao_casters = None
        self._order_key = None            # (pool version, ordered handles) the index buffer holds
        self._order_count = 0             # ... and how many indices that is
        self._pool = VertexPool(self.gpu, initial_vertices, on_replace=self._build_vaos)
        self._build_vaos(self._pool.buffer)
        self._prepass: set[int] = set()   # handles drawn in the depth pre-pass (fracture debris)
        self._prepass_span = False        # cached (first, count) or None; False: recompute
        self._packed: dict = {}           # key -> (block, counts, weld) of a keyed one-mesh upload (add_mesh)
        self.packed_hits = 0              # uploads that reused a packed block
        #: run :meth:`warm_up` before the first frame into each target
        self.warm = True
        self._warmed: list = []

        # render target
        self._own_fbo = fbo is None
        self.fbo = fbo if fbo is not None else self.gpu.target(self.size)
        self._timer = FrameTimer(self.gpu, timer)
        self._layer = GroundLayer(self.gpu, self.size)   # the sky and the ground square, kept
        self._layer_shadows = GroundLayer(self.gpu, self.size)   # ... and the footprint (the ground's shadows)
        self._layer_resting = GroundLayer(self.gpu, self.size)   # ... and only the resting casters' shadows
        self._patched = False            # the shadow map's contents: the resting map patched (not a full draw)
        self._resting_fp = None          # (resting map's draw count, its casters' ground footprint or None)
        self.ground_patches = 0          # frames whose ground shadows were the resting layer + a scissored redraw

    def _build_vaos(self, buffer) -> None:
        """(Re)build the vertex arrays over the vertex pool's ``buffer`` (and its index buffer)."""
        for vao in (self._vao_mesh, self._vao_shadow, self._vao_casters):
            self.gpu.release(vao)
        index = self._pool.index_buffer
        self._vao_mesh = self.gpu.vertex_array(self.prog_mesh, [
            (buffer, "3f 3f 2f 1f 1f", "in_position", "in_normal", "in_uv", "in_interior", "in_body")], index)
        # depth only: the shadow map through the draw order (indexed), the pre-pass over a vertex span
        self._vao_casters = self.gpu.vertex_array(self.prog_shadow, [
            (buffer, "3f 24x 1f", "in_position", "in_body")], index)
        self._vao_shadow = self.gpu.vertex_array(self.prog_shadow, [
            (buffer, "3f 24x 1f", "in_position", "in_body")])
        self._order_key = None                       # the new index buffer holds no order yet

    def _release_fbo(self, fbo) -> None:
        self._warmed = [t for t in self._warmed if t is not fbo]
        self.gpu.release_target(fbo)

    # -- storage (read-only views for inspection and tests) ----------------------------------
    @property
    def pool(self) -> VertexPool:
        """The vertex pool (read it; change meshes through the renderer)."""
        return self._pool

    @property
    def bodies(self) -> BodyTable:
        """The body table (read it; change bodies through the renderer)."""
        return self._bodies

    @property
    def compactions(self) -> int:
        return self._pool.compactions

    @property
    def grows(self) -> int:
        return self._pool.grows

    # -- public mesh API (used by the scene code) -------------------------------------------
    def add_mesh(self, vertices, faces, interior=None, uv=None, color=DEFAULTS.body_color,
                 casts_shadow: bool = True, key=None) -> int:
        """Upload one mesh (body frame); returns its handle. Hidden at the origin until a transform arrives.

        ``key`` (hashable, optional) names a mesh uploaded again and again unchanged (a projectile):
        its packed vertices and weld indices are kept under it (:data:`PACKED_CACHE_SIZE` keys at most)
        and reused by the next upload with the same key, which must come with the same geometry."""
        return self.add_meshes([dict(vertices=vertices, faces=faces, interior=interior, uv=uv,
                                     color=color, casts_shadow=casts_shadow, key=key)])[0]

    def preload_mesh(self, vertices, faces, interior=None, uv=None, *, key) -> None:
        """Pack a keyed mesh now, so that its first :meth:`add_mesh` with ``key`` reuses the packing
        (a game's projectile, packed at load: the first shot's frame otherwise paid about 2.5 ms for it).
        Allocates no slot and draws nothing; a key already packed costs a lookup."""
        if key is None:
            raise ValueError("preload_mesh needs a key (the add_mesh key that will reuse it)")
        if key not in self._packed:
            self._packed_block([dict(vertices=vertices, faces=faces, interior=interior, uv=uv, key=key)])

    def add_meshes(self, meshes, depth_prepass: bool | None = None, visible: bool = True) -> list[int]:
        """Upload many meshes with a single buffer write (one contiguous range); returns their handles.

        ``depth_prepass``: draw these meshes in the depth pre-pass (worth it where they
        overlap on screen, as a break's fragments do); None: when there are several
        (a break hands its fragments over in one call). ``visible`` False: uploaded
        now, drawn (and casting shadows) only after :meth:`set_visible` (a break's
        fragments waiting to replace the intact object).

        All meshes are packed in one pass (:func:`pack_meshes`); body slots, colours and
        bounding radii are set with array writes."""
        meshes = list(meshes)
        m = len(meshes)
        if m == 0:
            return []
        block, counts, weld = self._packed_block(meshes)
        handles = self._bodies.alloc(m)
        slots = np.array(handles, dtype=np.intp)
        if len(block):
            block[:, 9] = np.repeat(slots, counts).astype(np.float32)
        colors = [d.get("color") if d.get("color") is not None else DEFAULTS.body_color for d in meshes]
        casts = [1.0 if d.get("casts_shadow", True) else 0.0 for d in meshes]
        self._bodies.init(slots, colors, casts, bounding_radii([d["vertices"] for d in meshes]), visible)
        self._pool.add(handles, block, counts, weld)
        self._casters_changed()
        if (m > 1) if depth_prepass is None else depth_prepass:
            self._prepass.update(handles)
            self._prepass_span = False
        return handles

    def _packed_block(self, meshes):
        """(block, counts, weld or None) of ``meshes``: :func:`pack_meshes`, or a copy of what a one-mesh
        upload with the same ``key`` packed before. Why: packing (winding, crease-angle normals, UVs) and
        welding a projectile's 320-triangle sphere took about 2.5 of the 3-4.5 ms a shot cost the frame
        it was fired in; the sphere is the same every time."""
        key = meshes[0].get("key") if len(meshes) == 1 else None
        if key is not None and key in self._packed:
            block, counts, weld = self._packed[key]
            self.packed_hits += 1
            return block.copy(), counts, weld
        block, counts = pack_meshes(meshes)
        if key is None:
            return block, counts, None
        weld = weld_indices(block, counts)
        if len(self._packed) >= PACKED_CACHE_SIZE:
            self._packed.pop(next(iter(self._packed)))      # the oldest key
        self._packed[key] = (block.copy(), counts, weld)
        return block, counts, weld

    def remove_mesh(self, handle: int) -> None:
        handle = int(handle)
        if handle not in self._pool:
            raise KeyError(f"no mesh with handle {handle}")
        compacted = self._pool.remove(handle)
        self._bodies.free(handle)
        self._casters_changed()
        if handle in self._prepass or compacted:       # a compaction moves every range
            self._prepass.discard(handle)
            self._prepass_span = False

    def remove_meshes(self, handles) -> None:
        for h in handles:
            self.remove_mesh(h)

    def set_transforms(self, handles, positions, quats_xyzw) -> None:
        """Body poses (world): positions (K, 3), quaternions (K, 4) as x, y, z, w."""
        h = np.asarray(handles, dtype=np.intp)
        if h.size == 0:
            return
        # a resting scene keeps the shadow map; so does one creeping by less than SHADOW_MOVE_TEXELS
        if self._bodies.set_poses(h, positions, quats_xyzw, self._frame,
                                  SHADOW_MOVE_TEXELS * self._light_texel if self._light_fit is not None else 0.0):
            self._shadow.stale = True

    def _casters_changed(self) -> None:
        """A mesh came, went, or changed visibility or shadow casting: the map and the resting set change."""
        self._shadow.stale = True
        self._resting_since = self._frame

    def poses(self, handles) -> tuple[np.ndarray, np.ndarray]:
        """The bodies' poses as last set: positions (K, 3) and quaternions (K, 4, x y z w), float32 copies."""
        rows = self._bodies.rows(handles)
        return rows[:, 0, :3], rows[:, 1, :]

    def set_visible(self, handles, flag: bool) -> None:
        """Show or hide meshes (a hidden mesh is not drawn and casts no shadow)."""
        h = np.asarray(handles, dtype=np.intp)
        if h.size:
            self._bodies.set_visible(h, flag)
            self._casters_changed()

    def set_color(self, handle: int, color) -> None:
        self._bodies.set_color(handle, color)

    def set_casts_shadow(self, handle: int, flag: bool) -> None:
        self._bodies.set_casts_shadow(handle, flag)
        self._casters_changed()

    @property
    def mesh_count(self) -> int:
        return len(self._pool)

    def has_mesh(self, handle: int) -> bool:
        return handle in self._pool

    def handles(self) -> list[int]:
        """Every live mesh handle."""
        return self._pool.handles()

    @property
    def buffer_info(self) -> dict:
        return self._pool.info()

    # -- frame ------------------------------------------------------------------------------
    def resize(self, width: int, height: int) -> None:
        width, height = max(int(width), 1), max(int(height), 1)
        if (width, height) == self.size:
            return
        self.size = (width, height)
        for x in (self._layer, self._layer_shadows, self._layer_resting):
            x.resize(self.size)
        if self._own_fbo:
            self._release_fbo(self.fbo)
            self.fbo = self.gpu.target(self.size)

    def set_target(self, fbo, size=None) -> None:
        """Render into another framebuffer (e.g. a window's ``ctx.screen``)."""
        if self._own_fbo:
            self._release_fbo(self.fbo)
        self._own_fbo = False
        self.fbo = fbo
        if size is not None:
            self.size = (int(size[0]), int(size[1]))
            for x in (self._layer, self._layer_shadows, self._layer_resting):
                x.resize(self.size)

    def _update_light(self, camera: Camera) -> int:
        """Fit the shadow frustum to the casters; returns how many there are (0: the last frustum is kept)."""
        positions, radii = self._bodies.casters()
        if len(positions) == 0:
            return 0
        lo, hi = caster_box(positions, radii, camera.target, self.max_shadow_radius)
        if self._light_fit is not None and _frustum_holds(lo, hi, *self._light_fit):
            # the frustum is kept while the casters stay inside it (a rolling ball does not refit it, so
            # the map can be patched: _shadow_pass); only where shadows can fall follows them
            self._footprint = ground_footprint(lo, hi, self.light_dir, self.ground_y, self._light_texel,
                                               positions, radii)
            return len(positions)
        light = fit_light(positions, radii, camera.target, self.light_dir, shadow_size=self.shadow_size,
                          max_radius=self.max_shadow_radius, ground_y=self.ground_y)
        self._light_fit = ((lo + hi) / 2.0, quantised_radius(lo, hi))
        self._light_vp = light.view_proj
        self._light_texel = light.texel
        self._normal_bias = NORMAL_BIAS_TEXELS * light.texel
        self._footprint = light.footprint
        return len(positions)

    def _prepass_range(self):
        """(first, count): the vertex span of the meshes marked for the depth pre-pass, or None."""
        if self._prepass_span is False:
            rs = [self._pool.range(h) for h in self._prepass if h in self._pool]
            self._prepass_span = (min(s for s, _ in rs), max(s + c for s, c in rs)) if rs else None
            if self._prepass_span is not None:
                s, e = self._prepass_span
                self._prepass_span = (s, e - s)
        return self._prepass_span

    def _draw(self, vao, mode, vertices: int, triangles: int, first: int = 0) -> None:
        vao.render(mode, vertices=vertices, first=first)
        s = self.stats
        s.batches += 1
        s.vertices += vertices
        s.triangles += triangles

    def render(self, camera: Camera, fbo=None) -> RenderStats:
        """Draw the frame into ``fbo`` (default: the renderer's target) and return its stats.

        The first frame into a target first runs :meth:`warm_up` on it."""
        target = fbo if fbo is not None else self.fbo
        if self.warm and not self.is_warm(target):
            self.warm_up(camera, target)
        return self._render(camera, target)

    def is_warm(self, fbo=None) -> bool:
        """Whether :meth:`warm_up` has run on ``fbo`` (default: the renderer's target)."""
        target = fbo if fbo is not None else self.fbo
        return any(t is target for t in self._warmed)

    def warm_up(self, camera: Camera, fbo=None) -> None:
        """Draw every pass variant once, with two throw-away meshes, then leave no trace.

        Why: llvmpipe (like GPU drivers with pipeline caches) compiles a shader
        variant per render state the first time it is used. The depth pre-pass
        and the ``<=`` shading pass (when ``depth_prepass`` is on) only appear once
        fracture debris exists, so without this the first break's frame paid ~4 ms
        of LLVM compilation on top of the break itself. Two frames are drawn: one
        with a lone mesh and one with a debris group (pre-pass and ``<=`` if on), then
        the shadow map's restore pass once (used only once a scene settles).
        Vertex pool, body slots, frame count and stats are restored exactly as
        they were (the pool's and the body table's snapshots); the throw-away
        vertices are cleared on the GPU. Nothing is timed.
        """
        target = fbo if fbo is not None else self.fbo
        self._warmed.append(target)
        pool, slots = self._pool.snapshot(), self._bodies.snapshot()
        frame, stats = self._frame, self.stats
        layers = [(x, x.key, x.last, x.draws) for x in (self._layer, self._layer_shadows, self._layer_resting)]
        patched, ground_patches = self._patched, self.ground_patches
        self._timer.paused = True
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
            # and the shadow map's restore pass (patches appear only once a scene settles)
            sm = self._shadow
            sm.fbo.use()
            sm.fbo.scissor = (0, 0, 1, 1)
            self.ctx.enable(self.ctx.DEPTH_TEST)
            try:
                self._restore_pass()
            finally:
                sm.fbo.scissor = None
                self.ctx.disable(self.ctx.DEPTH_TEST)
            self.ctx.finish()
        finally:
            self._pool.restore(pool)
            self._bodies.restore(slots)
            self._prepass.difference_update(made)
            self._prepass_span = False
            self._timer.paused = False
            self._frame, self.stats = frame, stats
            for x, key, last, draws in layers:
                x.key, x.last, x.draws = key, last, draws
            self._patched, self.ground_patches = patched, ground_patches
            self._shadow.stale = True

    def _render(self, camera: Camera, target) -> RenderStats:
        t0 = time.perf_counter()
        ctx = self.ctx
        stats = self.stats = RenderStats(gpu_ms=None)
        width, height = self.size
        if self.auto_aspect:
            camera.aspect = width / max(height, 1)
        stats.gpu_ms = self._timer.select(self._frame)    # the GPU time of a frame a few frames ago
        if self._bodies.update_moving(self._frame, SHADOW_SETTLE_FRAMES):
            self._resting_since = self._frame               # a body came to rest or started moving
        self._bodies.upload()
        used = self._pool.used
        drawn = self._draw_order(camera) if used else 0
        casters = self._update_light(camera) if used else 0
        stats.shadow_casters = casters
        light_vp = gl_bytes(self._light_vp)
        view_proj = gl_bytes(camera.view_projection)

        self._timer.start()
        try:
            ctx.enable(ctx.DEPTH_TEST | ctx.CULL_FACE)
            self._shadow_pass(light_vp, casters, drawn)
            self._main_pass(camera, target, view_proj, light_vp, casters, used, drawn)
            ctx.disable(ctx.DEPTH_TEST | ctx.CULL_FACE)
        finally:
            self._timer.stop()
        self._frame += 1
        stats.render_ms = (time.perf_counter() - t0) * 1000.0
        return stats

    def _draw_order(self, camera: Camera) -> int:
        """Write the draw order to the pool's index buffer if it changed; returns its index count.

        The order: every live, visible mesh, the nearest body (position to the camera's eye) first,
        through the pool's weld indices. Nearest first, llvmpipe's early depth test rejects most
        fragments hidden behind nearer bodies before they are shaded; a body's mesh draws as before
        (convex fragments, back faces culled, do not overdraw themselves); hidden meshes and garbage
        ranges cost nothing. Rewritten only when the order, the visible set or the pool changed."""
        handles = np.fromiter(self._pool.handles(), dtype=np.intp)
        rows = self._bodies.rows(handles)
        shown = rows[:, 0, 3] > 0.5
        handles = handles[shown]
        eye = np.asarray(camera.eye, dtype=np.float32).reshape(3)
        order = handles[np.argsort(((rows[shown, 0, :3] - eye) ** 2).sum(axis=1), kind="stable")]
        key = (self._pool.version, order.tobytes())
        if key != self._order_key:
            self._order_count = self._pool.write_order(order)
            self._order_key = key
        return self._order_count

    def _shadow_pass(self, light_vp: bytes, casters: int, used: int) -> None:
        """Faces towards the light (back faces culled: culling front faces instead leaks light
        where a body's bottom touches the ground); slope-scaled polygon offset + the normal
        offset on lookup against acne. Only when the map must be redrawn.

        Every caster is drawn, unless the resting casters have held for ``SHADOW_STABLE_FRAMES``
        and the moving ones cover a small rectangle: then the map is patched (:meth:`_patch_shadow`)."""
        sm = self._shadow
        if not casters or (not sm.stale and sm.drawn_with(light_vp)):
            return
        rect = self._caster_rect()
        region = None
        if (rect is not None and sm.drawn_with(light_vp)
                and self._frame - self._resting_since >= SHADOW_STABLE_FRAMES):
            region = rect if self._moving_rect is None else _rect_union(rect, self._moving_rect)
            if _rect_area(region) > SHADOW_PATCH_MAX_FRACTION * sm.size * sm.size:
                region = None
        ctx = self.ctx
        ctx.cull_face = "back"
        self._bodies.texture.use(0)
        if region is None:
            sm.begin(light_vp)
            self._draw_casters(light_vp, used, 0.0)
        else:
            self._patch_shadow(light_vp, used, region)
        self._patched = region is not None
        self._moving_rect = rect
        ctx.polygon_offset = (0.0, 0.0)

    def _draw_casters(self, light_vp: bytes, used: int, subset: float) -> None:
        """Casters into the bound map: ``subset`` 0 every one, 1 the resting ones, 2 the moving ones.
        ``used``: the draw order's index count (:meth:`_draw_order`)."""
        self.ctx.polygon_offset = (2.0, 4.0)
        self._set_uniforms(self.prog_shadow, {"u_bodies": 0, "u_light_vp": light_vp, "u_all_bodies": 0.0,
                                              "u_subset": subset})
        self._draw(self._vao_casters, self.ctx.TRIANGLES, used, used // 3)

    def _patch_shadow(self, light_vp: bytes, used: int, region) -> None:
        """The resting map (redrawn if its light changed or it was invalidated), then, inside
        ``region`` only: the resting depth restored over what the moving casters covered, and the
        moving casters drawn again where they are now."""
        sm = self._shadow
        if sm.resting_light != light_vp or sm.resting_frame < self._resting_since:
            sm.begin_resting(light_vp, self._frame)
            self._draw_casters(light_vp, used, 1.0)
        sm.begin_patch(light_vp)
        x0, y0, x1, y1 = region
        sm.fbo.scissor = (x0, y0, x1 - x0, y1 - y0)
        try:
            self._restore_pass()
            self._draw_casters(light_vp, used, 2.0)
        finally:
            sm.fbo.scissor = None

    def _restore_pass(self) -> None:
        """Depth from the resting map into the bound map (under its scissor), compared with nothing."""
        ctx = self.ctx
        ctx.polygon_offset = (0.0, 0.0)
        self._shadow.resting.use(2)
        self._set_uniforms(self.prog_restore, {"u_resting": 2})
        ctx.depth_func = "1"
        try:
            self._draw(self._vao_restore, ctx.TRIANGLES, 3, 1)
        finally:
            ctx.depth_func = "<"

    def _caster_rect(self):
        """Texel rectangle ``(x0, y0, x1, y1)`` of the moving casters' spheres in the light's view, or None."""
        pos, rad = self._bodies.casters(moving=True)
        if not len(pos):
            return None
        m = np.asarray(self._light_vp, dtype=np.float64)
        clip = np.c_[pos, np.ones(len(pos))] @ m.T           # orthographic: w = 1
        size = self._shadow.size
        xy = (clip[:, :2] * 0.5 + 0.5) * size
        r = rad / max(self._light_texel, 1e-12) + SHADOW_PATCH_PAD_TEXELS
        lo = np.clip(np.floor((xy - r[:, None]).min(axis=0)), 0, size).astype(int)
        hi = np.clip(np.ceil((xy + r[:, None]).max(axis=0)), 0, size).astype(int)
        if (hi <= lo).any():
            return None
        return int(lo[0]), int(lo[1]), int(hi[0]), int(hi[1])

    def _main_pass(self, camera: Camera, target, view_proj: bytes, light_vp: bytes, casters: int, used: int,
                   drawn: int) -> None:
        ctx = self.ctx
        width, height = self.size
        common = self._common_uniforms(camera, casters)
        square = ground = None
        if self.ground:
            cx, cz = float(camera.target[0]), float(camera.target[2])
            square = Ground.square(cx, cz, self.ground_half_size)
            ground = {**common, **self._ground_uniforms(view_proj, light_vp)}
        footprint = self._footprint if casters > 0 else None
        layered = self._ground_layer(target, view_proj, square, ground, footprint, camera.target) if self.ground else None
        target.use()
        target.viewport = (0, 0, width, height)
        if layered is not None:          # the sky and the square (and the footprint) as drawn, colour and depth
            ctx.copy_framebuffer(target, layered.fbo)
            target.use()
        else:
            target.clear(*self.sky, 1.0, depth=1.0)
        ctx.cull_face = "back"
        self._bodies.texture.use(0)
        self._shadow.texture.use(1)
        if layered is self._layer_resting:
            self._ground_patch(camera, target, ground, square, footprint)
        span = self._prepass_range() if used and self.depth_prepass else None
        if span is not None:
            # depth pre-pass over the fracture debris (the depth-only program, camera
            # matrix): a break's fragments overlap a lot (interior faces behind each
            # other) and llvmpipe shades every fragment that passes the depth test in
            # draw order; with their depth laid first, shading covers each pixel once.
            # Only the debris span: for many separate bodies the extra vertex pass
            # (single-threaded on llvmpipe) costs more than the overdraw it saves.
            first, count = span
            self._set_uniforms(self.prog_shadow, {"u_light_vp": view_proj, "u_all_bodies": 1.0})
            self._draw(self._vao_shadow, ctx.TRIANGLES, count, count // 3, first=first)
            ctx.depth_func = "<="          # depth equal to the pre-pass passes (invariant gl_Position)
        if used:
            p = self.prog_mesh
            self._set_uniforms(p, common)
            self._set_uniforms(p, {"u_bodies": 0, "u_view_proj": view_proj, "u_light_vp": light_vp})
            self._draw(self._vao_mesh, ctx.TRIANGLES, drawn, drawn // 3)
            ctx.depth_func = "<"
        if self.ground and layered is not self._layer_shadows and layered is not self._layer_resting:
            self._ground.draw(ctx, self._draw, self._set_uniforms, ground, square, footprint,
                              with_square=layered is None)

    def _ground_patch(self, camera: Camera, target, uniforms, square, footprint) -> None:
        """Over the resting layer (the resting casters' shadows): the footprint quad again, with this frame's
        map, inside the screen rectangle where the moving casters' shadows can fall only. Drawn before the
        bodies, depth written as is (the layer holds only the sky and the ground): the pixels of drawing
        the whole footprint after them."""
        rect = self._movers_scissor(camera)
        self.ground_patches += 1
        if rect[2] <= 0 or rect[3] <= 0:
            return
        ctx = self.ctx
        target.scissor = rect
        ctx.depth_func = "1"
        try:
            self._ground.draw(ctx, self._draw, self._set_uniforms, uniforms, square, footprint, with_square=False)
        finally:
            target.scissor = None
            ctx.depth_func = "<"
            ctx.enable(ctx.CULL_FACE)

    def _movers_scissor(self, camera: Camera) -> tuple[int, int, int, int]:
        """Scissor ``(x, y, w, h)`` (pixels) round the ground rectangle that the moving casters' spheres can
        shadow, grown by the lookups' reach (PCF taps and the normal offset); the whole target where a
        corner is behind the camera; empty (w = 0) without moving casters."""
        pos, rad = self._bodies.casters(moving=True)
        width, height = self.size
        if not len(pos):
            return 0, 0, 0, 0
        x0, z0, x1, z1 = spheres_shadow_rect(pos, rad, self.light_dir, self.ground_y)
        ly = max(float(np.asarray(self.light_dir, dtype=np.float64)[1]), 0.2)
        pad = (FOOTPRINT_PAD_TEXELS + 2.0 * NORMAL_BIAS_TEXELS / ly) * self._light_texel + FOOTPRINT_PAD
        corners = np.array([[x, self.ground_y, z, 1.0] for x in (x0 - pad, x1 + pad) for z in (z0 - pad, z1 + pad)])
        clip = corners @ np.asarray(camera.view_projection, dtype=np.float64).T
        if (clip[:, 3] <= 1e-6).any():
            return 0, 0, width, height
        px = (clip[:, :2] / clip[:, 3:4] * 0.5 + 0.5) * np.array([width, height])
        lo = np.clip(np.floor(px.min(axis=0)) - 2, 0, [width, height]).astype(int)
        hi = np.clip(np.ceil(px.max(axis=0)) + 2, 0, [width, height]).astype(int)
        if (hi <= lo).any():
            return 0, 0, 0, 0
        return int(lo[0]), int(lo[1]), int(hi[0] - lo[0]), int(hi[1] - lo[1])

    def _resting_layer(self, key, view_proj: bytes, square, uniforms, focus):
        """``_layer_resting`` (the square and the resting casters' shadows, drawn with the resting map) when this
        frame's map is that map patched with the moving casters and the resting set is the map's; else None.
        Drawn in the second frame with the same key, as the other layers."""
        rl, sm = self._layer_resting, self._shadow
        if (not rl.enabled or not self._patched or sm.resting_light is None
                or sm.resting_frame < self._resting_since):
            rl.last = None
            return None
        if self._resting_fp is None or self._resting_fp[0] != sm.resting_draws:
            # where the resting casters' shadows fall, once per resting map (they may creep within
            # SHADOW_MOVE_TEXELS; the footprint's PCF margin holds that)
            pos, rad = self._bodies.casters(moving=False)
            fp = None
            if len(pos):
                lo, hi = caster_box(pos, rad, focus, self.max_shadow_radius)
                fp = ground_footprint(lo, hi, self.light_dir, self.ground_y, self._light_texel, pos, rad)
            self._resting_fp = (sm.resting_draws, fp)
        fp = self._resting_fp[1]
        if fp is None:
            rl.last = None
            return None
        rkey = (key, fp.tobytes(), sm.resting_draws, sm.resting_light,
                GroundLayer.key(self.size, view_proj, square, self.sky, uniforms, every=True))
        if rkey != rl.key:
            if rkey != rl.last:
                rl.last = rkey
                return None
            ctx = self.ctx
            ctx.copy_framebuffer(rl.fbo, self._layer.fbo)
            rl.fbo.use()
            rl.fbo.viewport = (0, 0, *self.size)
            sm.resting.compare_func = "<="                 # looked up as the map is (a shadow sampler)
            try:
                sm.resting.use(1)
                self._ground.draw(ctx, self._draw, self._set_uniforms, uniforms, square, fp, with_square=False)
            finally:
                sm.resting.compare_func = ""
            ctx.enable(ctx.CULL_FACE)
            rl.key = rkey
            rl.draws += 1
        rl.last = rkey
        return rl

    def _ground_layer(self, target, view_proj: bytes, square, uniforms, footprint, focus=(0.0, 0.0, 0.0)):
        """The ground layer this frame starts from (:class:`game.render.ground.GroundLayer`), or None.

        ``_layer``: the sky and the square, drawn first if they are what they were last frame
        and it holds something else; ``_layer_shadows``: that and the footprint quad (the shadows
        on the ground), while the shadow map, the light and the footprint hold too (a scene at
        rest: the frame is one blit and the bodies), made from ``_layer`` the same way."""
        layer, shadows = self._layer, self._layer_shadows
        if square is None or not layer.enabled or not layer.fits(target):
            layer.last = shadows.last = self._layer_resting.last = None
            return None
        key = GroundLayer.key(self.size, view_proj, square, self.sky, uniforms)
        ctx = self.ctx
        if key != layer.key:
            if key != layer.last:
                layer.last, shadows.last = key, None
                return None
            layer.fbo.use()
            layer.fbo.viewport = (0, 0, *self.size)
            layer.fbo.clear(*self.sky, 1.0, depth=1.0)
            self._ground.draw(ctx, self._draw, self._set_uniforms, uniforms, square, None)
            ctx.enable(ctx.CULL_FACE)
            layer.key = key
            layer.draws += 1
        layer.last = key
        if footprint is None or not shadows.enabled:
            shadows.last = None
            return layer
        sm = self._shadow
        with_shadows = (key, footprint.tobytes(), sm.full_draws, sm.patches, sm.resting_draws,
                        GroundLayer.key(self.size, view_proj, square, self.sky, uniforms, every=True))
        if with_shadows != shadows.key:
            if with_shadows != shadows.last:
                shadows.last = with_shadows
                # a few casters move over resting ones: the resting shadows from a layer of their own
                resting = self._resting_layer(key, view_proj, square, uniforms, focus)
                return layer if resting is None else resting
            ctx.copy_framebuffer(shadows.fbo, layer.fbo)
            shadows.fbo.use()
            shadows.fbo.viewport = (0, 0, *self.size)
            sm.texture.use(1)
            self._ground.draw(ctx, self._draw, self._set_uniforms, uniforms, square, footprint, with_square=False)
            ctx.enable(ctx.CULL_FACE)
            shadows.key = with_shadows
            shadows.draws += 1
        shadows.last = with_shadows
        return shadows

    def _ground_uniforms(self, view_proj: bytes, light_vp: bytes) -> dict:
        albedo = np.asarray(srgb_to_linear(self.ground_color))
        sky = np.asarray(self.ambient_sky)
        sun = np.asarray(self.light_color) * self.light_intensity * max(float(self.light_dir[1]), 0.0)
        return {"u_view_proj": view_proj, "u_light_vp": light_vp, "u_ground_y": self.ground_y,
                "u_ground_lit": tuple(tone_map(albedo * (sky + sun))),
                "u_ground_shade": tuple(tone_map(albedo * sky)), "u_tile": self.ground_tile}

    def _common_uniforms(self, camera, casters) -> dict:
        li = tuple(c * self.light_intensity for c in self.light_color)
        return {
            "u_light_dir": tuple(np.asarray(self.light_dir, dtype=np.float64).tolist()),
            "u_light_color": li,
            "u_ambient_sky": self.ambient_sky,
            "u_ambient_ground": self.ambient_ground,
            "u_eye": tuple(np.asarray(camera.eye, dtype=np.float64).reshape(3).tolist()),
            "u_sky_linear": srgb_to_linear(self.sky),
            "u_fog_density": self.fog_density,
            "u_shadow": 1,
            "u_shadow_texel": (1.0 / self.shadow_size, 1.0 / self.shadow_size),
            "u_shadow_on": 1.0 if casters else 0.0,
            "u_normal_bias": self._normal_bias,
        }

    # -- output -------------------------------------------------------------------------
    def read_pixels(self, fbo=None) -> np.ndarray:
        """The target's colour as (H, W, 3) uint8, top row first."""
        target = fbo if fbo is not None else self.fbo
        w, h = self.size
        data = target.read(viewport=(0, 0, w, h), components=3, alignment=1)
        return np.frombuffer(data, np.uint8).reshape(h, w, 3)[::-1].copy()

    def screenshot(self, path, fbo=None) -> str:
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
        self._pool.forget()
        self._prepass.clear()
        self._prepass_span = False
        self._timer.clear()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()


def _rect_union(a, b):
    return min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])


def _rect_area(r) -> int:
    return max(r[2] - r[0], 0) * max(r[3] - r[1], 0)


def _frustum_holds(lo: np.ndarray, hi: np.ndarray, center: np.ndarray, radius: float) -> bool:
    """Whether a frustum fitted to a box of half size ``radius`` around ``center`` still serves the box
    ``lo``/``hi``: its corners lie within ``radius`` of ``center`` (inside the frustum, depth included),
    and it is not more than one quantisation step smaller (the shadows keep their resolution)."""
    corners = np.array([[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    if np.linalg.norm(corners - center, axis=1).max() > radius:
        return False
    return quantised_radius(lo, hi) >= radius * 2.0 ** (-1.0 / RADIUS_STEPS_PER_OCTAVE) * (1 - 1e-9)
