"""Renderer: pixels of a known scene, batching, resource ownership, interior material, buffer management."""
import numpy as np
import pytest

from fracture import cube
from game.components import RenderMesh, Transform
from game.render import Camera, Renderer, pack_mesh
from game.world import World

pytestmark = pytest.mark.gl

W, H = 320, 180
SKY = np.array([0.62, 0.74, 0.86]) * 255


@pytest.fixture
def renderer(gl_ctx):
    r = Renderer(gl_ctx, (W, H), shadow_size=1024)
    yield r
    r.release()


def lum(px):
    return float(np.asarray(px, float) @ [0.2126, 0.7152, 0.0722])


def add_cube(r, pos, size=1.0, color=(0.8, 0.3, 0.25), interior=None, quat=(0, 0, 0, 1)):
    m = cube(size)
    h = r.add_mesh(m.vertices, m.faces, interior, None, color)
    r.set_transforms([h], [pos], [quat])
    return h


def grid_cubes(r, n, size=0.2):
    m = cube(size)
    handles = r.add_meshes([dict(vertices=m.vertices, faces=m.faces, interior=None, uv=None,
                                 color=(0.7, 0.7, 0.7)) for _ in range(n)])
    side = int(np.ceil(np.sqrt(n)))
    idx = np.arange(n)
    pos = np.stack([(idx % side - side / 2) * 0.3, np.full(n, 0.5), (idx // side - side / 2) * 0.3], axis=1)
    r.set_transforms(handles, pos, np.tile([0, 0, 0, 1.0], (n, 1)))
    return handles


def pixel(img, x, y):
    return img[int(round(y)), int(round(x))].astype(float)


def test_known_scene_object_shadow_and_sky(renderer):
    r = renderer
    cam = Camera(eye=(0.0, 3.5, 9.0), target=(0.0, 0.8, 0.0), aspect=W / H)
    centre = np.array([0.0, 1.5, 0.0])
    add_cube(r, centre, 1.0)
    stats = r.render(cam)
    img = r.read_pixels()
    assert img.shape == (H, W, 3) and img.dtype == np.uint8

    # the cube is where the camera matrices put it; a top corner is sky
    x, y, _ = cam.project(centre, W, H)
    assert 0 <= x < W and 0 <= y < H
    assert np.abs(pixel(img, x, y) - SKY).max() > 30, "cube centre shows sky"
    assert np.abs(pixel(img, 0, 0) - SKY).max() <= 3, "top-left corner is not sky"

    # its shadow: follow the light from the cube centre down to the ground
    travel = -r.light_dir
    shadow_pt = centre + travel * (centre[1] / -travel[1])
    lit_pt = np.array([-shadow_pt[0], 0.0, -shadow_pt[2]])          # mirrored: open ground
    sx, sy, _ = cam.project(shadow_pt, W, H)
    lx, ly, _ = cam.project(lit_pt, W, H)
    shadow_px, lit_px = pixel(img, sx, sy), pixel(img, lx, ly)
    assert lum(shadow_px) < 0.75 * lum(lit_px), (shadow_px, lit_px)
    assert stats.shadow_casters == 1
    assert stats.batches == 4       # shadow pass + bodies + ground (shadow footprint, rest)
    assert stats.triangles == 12 * 2 + 4 and stats.vertices == 36 * 2 + 8


def test_batches_do_not_grow_with_bodies(gl_ctx):
    cam = Camera(eye=(0, 12, 14), target=(0, 0, 0), aspect=W / H)
    seen = {}
    for n in (10, 100, 1000):
        r = Renderer(gl_ctx, (W, H), shadow_size=512)
        try:
            grid_cubes(r, n)
            s = r.render(cam)
            seen[n] = s
        finally:
            r.release()
    assert seen[10].batches == seen[100].batches == seen[1000].batches == 4   # shadow, bodies, ground (2)
    assert seen[1000].triangles == 1000 * 12 * 2 + 4
    assert [seen[n].shadow_casters for n in (10, 100, 1000)] == [10, 100, 1000]


def test_resources_return_to_start(gl_ctx):
    r = Renderer(gl_ctx, (W, H), shadow_size=256, initial_vertices=1024)
    try:
        start = r.resource_counts()
        assert sum(start.values()) > 0
        m = cube(0.3)
        handles = [r.add_mesh(m.vertices, m.faces, None, None, (0.5, 0.5, 0.5)) for _ in range(100)]
        r.set_transforms(handles, np.zeros((100, 3)), np.tile([0, 0, 0, 1.0], (100, 1)))
        r.render(Camera(aspect=W / H))
        assert r.grows > 0                     # the vertex buffer was replaced (old one released)
        for h in handles:
            r.remove_mesh(h)
        assert r.mesh_count == 0
        assert r.resource_counts() == start
        assert r.buffer_info["used"] == 0
    finally:
        r.release()
    assert sum(r.resource_counts().values()) == 0


def test_interior_material_differs(renderer):
    r = renderer
    cam = Camera(eye=(0.0, 2.5, 6.0), target=(0.0, 0.5, 0.0), aspect=W / H)
    m = cube(1.0)
    color = (0.7, 0.7, 0.7)
    ext = r.add_mesh(m.vertices, m.faces, np.zeros(len(m.faces), bool), None, color)
    inn = r.add_mesh(m.vertices, m.faces, np.ones(len(m.faces), bool), None, color)
    r.set_transforms([ext, inn], [(-1.0, 0.5, 0.0), (1.0, 0.5, 0.0)], [(0, 0, 0, 1)] * 2)
    r.render(cam)
    img = r.read_pixels()
    # same face (+Z, toward the camera), same lighting: sample a small patch on each
    pe = [cam.project((-1.0 + dx, 0.5 + dy, 0.5), W, H) for dx in (-0.2, 0, 0.2) for dy in (-0.2, 0, 0.2)]
    pi = [cam.project((1.0 + dx, 0.5 + dy, 0.5), W, H) for dx in (-0.2, 0, 0.2) for dy in (-0.2, 0, 0.2)]
    ce = np.mean([pixel(img, x, y) for x, y, _ in pe], axis=0)
    ci = np.mean([pixel(img, x, y) for x, y, _ in pi], axis=0)
    assert np.abs(ce - ci).max() > 20, (ce, ci)
    assert lum(ci) < lum(ce)                                  # darker stone
    assert ci[0] - ci[2] > ce[0] - ce[2]                      # warmer
    vi = np.std([lum(pixel(img, x, y)) for x, y, _ in pi])
    assert vi > 0.5                                           # procedural noise


def test_empty_scene_draws_only_the_ground(renderer):
    s = renderer.render(Camera(aspect=W / H))
    assert s.batches == 1 and s.shadow_casters == 0 and s.triangles == 2


def test_removed_mesh_leaves_no_ghost(renderer):
    r = renderer
    cam = Camera(eye=(0.0, 3.0, 6.0), target=(0.0, 0.5, 0.0), aspect=W / H)
    r.render(cam)
    empty = r.read_pixels()
    h = add_cube(r, (0.0, 0.5, 0.0))
    r.render(cam)
    assert np.abs(r.read_pixels().astype(int) - empty).max() > 30
    r.remove_mesh(h)
    r.render(cam)
    assert np.array_equal(r.read_pixels(), empty)
    with pytest.raises(KeyError):
        r.remove_mesh(h)


def test_free_list_and_compaction_preserve_image(gl_ctx):
    cam = Camera(eye=(0, 10, 12), target=(0, 0, 0), aspect=W / H)
    rng = np.random.default_rng(3)
    r = Renderer(gl_ctx, (W, H), shadow_size=512, initial_vertices=2048)
    try:
        handles = grid_cubes(r, 400)
        kill = rng.permutation(handles)[:300]
        for h in kill:
            r.remove_mesh(h)
        assert r.compactions >= 1
        info = r.buffer_info
        assert info["used"] - info["garbage"] == 100 * 36
        # reuse: new meshes land in freed ranges / slots
        extra = grid_cubes(r, 20, size=0.1)
        keep = [h for h in handles if h not in set(kill)] + list(extra)
        pos, q = r.poses(keep)
        r.render(cam)
        img = r.read_pixels()
    finally:
        r.release()
    # the same bodies in a fresh renderer draw the same picture
    r2 = Renderer(gl_ctx, (W, H), shadow_size=512)
    try:
        m, s = cube(0.2), cube(0.1)
        hs = r2.add_meshes([dict(vertices=(m if i < 100 else s).vertices, faces=m.faces, color=(0.7, 0.7, 0.7))
                            for i in range(len(keep))])
        r2.set_transforms(hs, pos, q)
        r2.render(cam)
        img2 = r2.read_pixels()
    finally:
        r2.release()
    assert np.abs(img.astype(int) - img2).max() <= 2


class _CountingBuffer:
    def __init__(self, buf):
        self._buf, self.writes = buf, 0

    def write(self, *a, **kw):
        self.writes += 1
        return self._buf.write(*a, **kw)

    def __getattr__(self, name):
        return getattr(self._buf, name)


def test_add_meshes_is_one_write(renderer):
    r = renderer
    counting = _CountingBuffer(r.pool.buffer)
    r.pool.buffer = counting
    try:
        m = cube(0.2)
        handles = r.add_meshes([dict(vertices=m.vertices, faces=m.faces, color=(1, 1, 1)) for _ in range(50)])
        assert counting.writes == 1 and len(set(handles)) == 50
        starts = sorted(r.pool.range(h)[0] for h in handles)
        assert starts == list(range(starts[0], starts[0] + 50 * 36, 36))     # one contiguous block
    finally:
        r.pool.buffer = counting._buf


def test_pack_mesh_layout_and_winding():
    m = cube(1.0)
    out = pack_mesh(m.vertices, m.faces, np.arange(12) % 2 == 0)
    assert out.shape == (36, 10) and out.dtype == np.float32
    assert np.array_equal(out[::3, 8], (np.arange(12) % 2 == 0).astype(np.float32))
    flipped = pack_mesh(m.vertices, m.faces[:, ::-1])
    tri = flipped[:, :3].reshape(-1, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert np.all(np.einsum("ij,ij->i", n, tri.mean(axis=1)) > 0)          # made outward again
    assert np.allclose(np.linalg.norm(flipped[:, 3:6], axis=1), 1.0)


def _batch_of_meshes():
    import fracture
    from fracture import cylinder, sphere

    ms = []
    for shape, seeds in ((cylinder(), 100), (cube(), 10), (sphere(0.5), 30)):
        for p in fracture.fracture_mesh(shape, seeds, seed=1):
            ms.append(dict(vertices=p.mesh.vertices - p.center_mass, faces=p.mesh.faces, interior=p.interior, uv=p.uv))
    m = cube(1.0)
    ms.append(dict(vertices=m.vertices, faces=m.faces[:, ::-1]))                       # inward: flipped
    ms.append(dict(vertices=m.vertices, faces=np.zeros((0, 3), np.int64)))             # empty
    ms.append(dict(vertices=m.vertices, faces=m.faces, interior=np.ones(12, bool)))    # all interior: flat
    ms.append(dict(vertices=m.vertices, faces=m.faces, uv=m.vertices[:, :2] * 2.0))   # own UVs
    return ms


def test_weld_indices_name_the_first_identical_vertex_of_the_same_mesh():
    from game.render.packing import pack_meshes, weld_indices

    m = cube(1.0)
    block, counts = pack_meshes([dict(vertices=m.vertices, faces=m.faces)] * 2
                                + [dict(vertices=m.vertices, faces=m.faces, interior=np.ones(12, bool))])
    w = weld_indices(block, counts)
    assert np.array_equal(block[w].view(np.uint32), block.view(np.uint32))     # same triangles, bit for bit
    owner = np.repeat(np.arange(3), counts)
    assert np.array_equal(owner[w], owner) and (w <= np.arange(len(w))).all()   # never another mesh, never later
    distinct = [len(np.unique(w[owner == k])) for k in range(3)]
    assert distinct[:2] == [24, 24] and 24 <= distinct[2] < 36    # a flat cube: 4 corners a face (interior
                                                                  # faces: per-triangle normals, a few bits apart)
    assert len(weld_indices(block[:0], np.zeros(0, np.int64))) == 0


def test_batched_packing_equals_per_mesh_packing():
    from game.render import pack_meshes

    ms = _batch_of_meshes()
    block, counts = pack_meshes(ms)
    ref = [pack_mesh(d["vertices"], d["faces"], d.get("interior"), d.get("uv")) for d in ms]
    assert counts.tolist() == [len(r) for r in ref]
    assert block.dtype == np.float32 and np.array_equal(block, np.concatenate(ref))   # bit for bit


def test_add_meshes_matches_add_mesh_one_by_one(gl_ctx):
    ms = _batch_of_meshes()[:40]
    for k, d in enumerate(ms):
        d["color"] = (0.1 + 0.02 * k, 0.5, 0.3)
        d["casts_shadow"] = k % 3 != 0
    a = Renderer(gl_ctx, (64, 48))
    b = Renderer(gl_ctx, (64, 48))
    try:
        ha = a.add_meshes(ms)
        hb = [b.add_mesh(**d) for d in ms]
        assert ha == hb
        for h in ha:
            assert a.pool.range(h)[1] == b.pool.range(h)[1] and np.array_equal(a.pool.vertices(h), b.pool.vertices(h))
        assert np.array_equal(a.bodies.rows(ha), b.bodies.rows(hb))
        assert np.allclose(a.bodies.radii(ha), b.bodies.radii(hb))
    finally:
        a.release()
        b.release()


def test_a_keyed_mesh_is_packed_once_and_draws_as_unkeyed(gl_ctx):
    """Renderer.add_mesh(key=...): the second upload under a key reuses the packed vertices and weld
    indices (a projectile's sphere), with the same rows, the same picture and the same counts."""
    from fracture import sphere

    ball = sphere(0.3)
    cam = Camera(eye=(0.0, 1.5, 3.5), target=(0.0, 0.4, 0.0), aspect=W / H)
    pics, rows = [], []
    for keyed in (False, True):
        r = Renderer(gl_ctx, (W, H))
        try:
            key = ("sphere", 0.3) if keyed else None
            hs = [r.add_mesh(ball.vertices, ball.faces, None, None, (0.3, 0.3, 0.35), key=key) for _ in range(3)]
            r.set_transforms(hs, [(-0.8, 0.4, 0.0), (0.0, 0.4, 0.0), (0.8, 0.4, 0.0)], [(0, 0, 0, 1.0)] * 3)
            assert r.packed_hits == (2 if keyed else 0)
            r.render(cam)
            r.render(cam)
            pics.append(r.read_pixels())
            rows.append([(r.pool.range(h)[1], r.pool.vertices(h)[:, :9].copy(), r.pool.vertices(h)[:, 9].copy())
                         for h in hs])
            r.remove_mesh(hs[1])                      # a reused block is a copy: the cache survives a removal
            h = r.add_mesh(ball.vertices, ball.faces, None, None, (0.3, 0.3, 0.35), key=key)
            assert np.array_equal(r.pool.vertices(h)[:, :9], rows[-1][0][1])
        finally:
            r.release()
    for (na, va, sa), (nb, vb, sb) in zip(*rows):
        assert na == nb and np.array_equal(va, vb) and np.array_equal(sa, sb)
    assert np.array_equal(pics[0], pics[1])


def test_a_preloaded_mesh_is_packed_once_and_takes_no_slot(gl_ctx):
    """Renderer.preload_mesh: packs under its key without a slot or a draw; the first add_mesh with the
    key then reuses it (a projectile packed at load), drawing what an unkeyed upload draws."""
    from fracture import sphere

    ball = sphere(0.3)
    cam = Camera(eye=(0.0, 1.5, 3.5), target=(0.0, 0.4, 0.0), aspect=W / H)
    pics = []
    for preload in (False, True):
        r = Renderer(gl_ctx, (W, H))
        try:
            if preload:
                before = (r.mesh_count, r.pool.used, r.bodies.high_water)
                r.preload_mesh(ball.vertices, ball.faces, key=("sphere", 0.3))
                r.preload_mesh(ball.vertices, ball.faces, key=("sphere", 0.3))     # again: a lookup
                assert (r.mesh_count, r.pool.used, r.bodies.high_water) == before and r.packed_hits == 0
            h = r.add_mesh(ball.vertices, ball.faces, None, None, (0.3, 0.3, 0.35), key=("sphere", 0.3) if preload else None)
            assert r.packed_hits == (1 if preload else 0)
            r.set_transforms([h], [(0.0, 0.4, 0.0)], [(0, 0, 0, 1.0)])
            r.render(cam)
            pics.append(r.read_pixels())
        finally:
            r.release()
    assert np.array_equal(pics[0], pics[1])
    with pytest.raises(ValueError, match="needs a key"):
        Renderer.preload_mesh(None, ball.vertices, ball.faces, key=None)


def test_screenshot_png(renderer, tmp_path):
    from PIL import Image

    add_cube(renderer, (0, 0.5, 0))
    renderer.render(Camera(aspect=W / H))
    path = renderer.screenshot(tmp_path / "shot.png")
    img = np.asarray(Image.open(path))
    assert img.shape == (H, W, 3)
    assert np.array_equal(img, renderer.read_pixels())


def test_render_system_interpolates_and_records_stats(renderer):
    from game.systems import render as render_system

    world = World()
    world.resources.renderer = renderer
    world.resources.camera = Camera(aspect=W / H)
    m = cube(0.5)
    h = renderer.add_mesh(m.vertices, m.faces, None, None, (0.6, 0.6, 0.6))
    half = np.sqrt(0.5)
    world.spawn(Transform(position=np.array([2.0, 1.0, 0.0]), orientation=np.array([0.0, half, 0.0, half]),
                          prev_position=np.array([0.0, 1.0, 0.0]), prev_orientation=np.array([0.0, 0.0, 0.0, 1.0])),
                RenderMesh(handle=h, triangles=12, vertices=36))

    class Frame:
        alpha, index, delta = 0.5, 0, 1 / 60

    render_system.run(world, Frame())
    pos, quat = renderer.poses([h])
    assert np.allclose(pos[0], [1.0, 1.0, 0.0])
    q = quat[0]
    assert np.allclose(q, [0, np.sin(np.pi / 8), 0, np.cos(np.pi / 8)], atol=1e-6)   # half of 90 degrees
    st = world.resources.render_stats
    assert st["batches"] == 4 and st["shadow_casters"] == 1 and st["render_ms"] > 0

    class Record:
        pass

    world.resources.frame_stats = rec = Record()
    render_system.run(world, Frame())
    # same poses again: the shadow map is kept (no shadow pass)
    assert rec.batches == 3 and rec.triangles == 12 + 4 and hasattr(rec, "gpu_ms")


def test_interpolate_takes_shortest_arc():
    from game.systems.render import interpolate

    q0 = np.array([[0.0, 0.0, 0.0, 1.0]])
    q1 = -np.array([[0.0, np.sin(0.1), 0.0, np.cos(0.1)]])      # same rotation, other hemisphere
    _, r = interpolate(np.zeros((1, 3)), np.zeros((1, 3)), q0, q1, 0.5)
    assert r[0, 3] > 0.99


def test_resize_own_framebuffer_keeps_counts(renderer):
    before = renderer.resource_counts()
    renderer.resize(160, 90)
    renderer.render(Camera(aspect=160 / 90))
    assert renderer.read_pixels().shape == (90, 160, 3)
    assert renderer.resource_counts() == before


def test_renderer_release_returns_context_to_start(gl_ctx):
    """Creating and releasing whole renderers leaves no GL objects behind (queries are pooled)."""
    from game.render.gpu import pooled_queries

    r = Renderer(gl_ctx, (W, H), shadow_size=256)
    r.render(Camera(aspect=W / H))
    r.release()
    pooled = pooled_queries(gl_ctx)
    for _ in range(3):
        r = Renderer(gl_ctx, (W, H), shadow_size=256)
        grid_cubes(r, 100)
        r.render(Camera(aspect=W / H))
        r.remove_meshes(r.handles())
        r.release()
        assert sum(r.resource_counts().values()) == 0
    assert pooled_queries(gl_ctx) == pooled


def test_shadow_map_redrawn_only_when_a_caster_moves(renderer):
    r = renderer
    cam = Camera(eye=(0.0, 3.5, 9.0), target=(0.0, 0.8, 0.0), aspect=W / H)
    h = add_cube(r, (0.0, 1.5, 0.0), 1.0)
    first = r.render(cam)
    img1 = r.read_pixels()
    again = r.render(cam)                       # nothing moved: the shadow map is kept
    assert first.batches == 4 and again.batches == 3   # (and the ground layer drawn: the same camera twice)
    assert np.array_equal(img1, r.read_pixels())
    r.set_transforms([h], [(0.0, 1.5, 0.0)], [(0, 0, 0, 1)])   # same pose: still kept
    assert r.render(cam).batches == 2           # bodies, footprint (the sky and the square: the ground layer)
    assert np.array_equal(img1, r.read_pixels())
    r.set_transforms([h], [(0.5, 1.5, 0.0)], [(0, 0, 0, 1)])   # moved: redrawn
    assert r.render(cam).batches == 3
    r.set_transforms([h], [(0.0, 1.5, 0.0)], [(0, 0, 0, 1)])
    r.render(cam)
    assert np.array_equal(img1, r.read_pixels())


def test_depth_prepass_keeps_the_image(renderer):
    """A group of overlapping meshes (like a break's fragments) gets the depth pre-pass:
    one more draw, the same pixels as drawing without it."""
    r = renderer
    cam = Camera(eye=(0.0, 2.0, 5.0), target=(0.0, 0.6, 0.0), aspect=W / H)
    m = cube(0.6)
    n = 27
    handles = r.add_meshes([dict(vertices=m.vertices, faces=m.faces, interior=np.arange(12) % 2 == 0, uv=None,
                                 color=(0.7, 0.6, 0.5)) for _ in range(n)])
    rng = np.random.default_rng(3)
    q = rng.normal(size=(n, 4))
    r.set_transforms(handles, rng.uniform(-0.4, 0.4, (n, 3)) + [0, 0.8, 0], q / np.linalg.norm(q, axis=1, keepdims=True))
    assert not r.depth_prepass                   # off by default (nearest-first order does its job cheaper)
    r.depth_prepass = True
    s = r.render(cam)
    with_pre = r.read_pixels().astype(int)
    r.depth_prepass = False
    s2 = r.render(cam)
    without = r.read_pixels().astype(int)
    assert s.batches == 5 and s2.batches == 3     # (shadow map kept in the second frame)
    differ = (np.abs(with_pre - without).max(axis=2) > 8).sum()
    assert differ <= 5, differ                   # at most a few edge pixels
    single = add_cube(r, (2.0, 0.5, 0.0), 0.5)   # one mesh alone: no pre-pass of its own
    r.depth_prepass = True
    r.remove_meshes(handles)
    assert r.render(cam).batches == 3 and r.has_mesh(single)    # shadow, bodies, footprint (+ ground layer)


def _pool_order(r):
    """Make ``r`` draw its meshes in pool order (no nearest-first sort), weld indices and all."""
    def order(camera):
        hs = np.array(r.handles(), np.intp)
        hs = hs[r.bodies.rows(hs)[:, 0, 3] > 0.5]
        return r.pool.write_order(hs)
    r._draw_order = order


def test_nearest_first_welded_draws_keep_depth_and_picture(gl_ctx):
    """The shadow and main passes draw through the pool's index buffer: visible meshes only, nearest
    body first, weld indices. The shadow map is bit for bit the un-welded draw of every vertex; the
    picture is the pool-order picture but for a few tie pixels; hidden meshes cost no triangles."""
    from game.render.camera import gl_bytes

    cam = Camera(eye=(0.0, 2.0, 5.0), target=(0.0, 0.6, 0.0), aspect=W / H)
    n = 30
    rng = np.random.default_rng(5)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    pos = rng.uniform(-0.6, 0.6, (n, 3)) + [0, 0.8, 0]
    sizes = rng.uniform(0.2, 0.6, n)
    pair = [Renderer(gl_ctx, (W, H), shadow_size=512) for _ in range(2)]
    try:
        for r in pair:
            hs = r.add_meshes([dict(vertices=cube(float(e)).vertices, faces=cube(float(e)).faces,
                                    interior=np.arange(12) % 3 == 0, color=(0.7, 0.6, 0.5)) for e in sizes])
            r.set_transforms(hs, pos, q)
            r.set_visible(hs[:3], False)
        r, ref = pair
        _pool_order(ref)
        s = r.render(cam)
        ref.render(cam)
        assert s.batches == 4 and s.triangles == 2 * (n - 3) * 12 + 4       # hidden meshes not drawn
        visible = np.array(r.handles()[3:])
        near = visible[np.argsort(((r.poses(visible)[0] - cam.eye) ** 2).sum(axis=1), kind="stable")]
        drawn = np.frombuffer(r.pool.index_buffer.read(size=(n - 3) * 36 * 4), np.uint32)
        assert np.array_equal(drawn, r.pool.order_indices(near))
        differ = (np.abs(r.read_pixels().astype(int) - ref.read_pixels().astype(int)).max(axis=2) > 8).sum()
        assert differ <= 5, differ
        # the shadow map drawn again without indices, every vertex in pool order: the same depth
        sm = r._shadow
        ordered = np.frombuffer(sm.texture.read(), np.float32).copy()
        assert (ordered < 1.0).sum() > 1000
        ctx = gl_ctx
        sm.fbo.use()
        sm.fbo.clear(depth=1.0)
        ctx.enable(ctx.DEPTH_TEST | ctx.CULL_FACE)
        ctx.cull_face = "back"
        ctx.polygon_offset = (2.0, 4.0)
        r.bodies.texture.use(0)
        r.prog_shadow["u_light_vp"].write(gl_bytes(r._light_vp))
        r.prog_shadow["u_all_bodies"].value = 0.0
        r.prog_shadow["u_subset"].value = 0.0
        r._vao_shadow.render(ctx.TRIANGLES, vertices=r.pool.used)
        ctx.polygon_offset = (0.0, 0.0)
        ctx.disable(ctx.DEPTH_TEST | ctx.CULL_FACE)
        assert np.array_equal(np.frombuffer(sm.texture.read(), np.float32), ordered)
        counts = r.resource_counts()
        r.set_visible(r.handles()[:3], True)            # the order changes; no GL object is made for it
        assert r.render(cam).triangles == 2 * n * 12 + 4
        assert r.resource_counts() == counts
    finally:
        for r in pair:
            r.release()


def test_ground_layer_gives_the_pictures_of_drawing_the_ground_every_frame(gl_ctx):
    """Under a camera that holds still the sky and the ground square come from the ground layer (one
    blit, colour and depth); every frame is pixel for pixel the frame that clears and draws the
    square: casters moving over it, the camera moving and stopping again, a resize. The layer is
    drawn only in the second frame of a still camera; its target is made once, counted, released."""
    pair = [Renderer(gl_ctx, (W, H), shadow_size=512) for _ in range(2)]
    r, plain = pair
    plain._layer.enabled = False
    try:
        counts = r.resource_counts()
        for x in pair:
            add_cube(x, (0.0, 0.5, 0.0), 0.8)
            h = add_cube(x, (1.0, 1.2, 0.5), 0.5, color=(0.3, 0.4, 0.8))
        cam = Camera(eye=(4.0, 3.0, 5.0), target=(0.0, 0.5, 0.0), aspect=W / H)
        layered = 0
        for k in range(12):
            if k in (5, 6):
                cam.eye = cam.eye + [0.3, 0.0, 0.0]          # the camera moves for two frames
            if k == 9:
                for x in pair:
                    x.resize(W // 2, H // 2)
            for x in pair:
                x.set_transforms([h], [(np.sin(k) * 0.5, 1.2, 0.5)], [(0, 0, 0, 1)])
            a, b = r.render(cam), plain.render(cam)
            assert np.array_equal(r.read_pixels(), plain.read_pixels()), f"frame {k}"
            layered += a.batches < b.batches
        assert r._layer.draws == 3 and layered == 5   # drawn in frames 1, 7, 10; copied in 2-4, 8, 11
        assert plain._layer.draws == 0
        assert r.resource_counts() == plain.resource_counts()
        assert {k: v for k, v in r.resource_counts().items() if k not in ("buffer", "texture")} == {
            k: v for k, v in counts.items() if k not in ("buffer", "texture")}
    finally:
        for x in pair:
            x.release()
    assert sum(r.resource_counts().values()) == 0


def test_ground_layer_with_shadows_while_the_scene_rests(gl_ctx):
    """Camera and casters at rest: from the third frame the ground's shadows (the footprint quad) come
    from the second layer too, and a frame is one blit and the bodies; a caster that moves brings the
    footprint back for as long as it moves. Every frame pixel for pixel the frame drawn in full."""
    pair = [Renderer(gl_ctx, (W, H), shadow_size=512) for _ in range(2)]
    r, plain = pair
    plain._layer.enabled = plain._layer_shadows.enabled = False
    try:
        for x in pair:
            add_cube(x, (0.0, 0.5, 0.0), 0.8)
            h = add_cube(x, (1.0, 1.2, 0.5), 0.5, color=(0.3, 0.4, 0.8))
        cam = Camera(eye=(4.0, 3.0, 5.0), target=(0.0, 0.5, 0.0), aspect=W / H)
        batches = []
        for k in range(10):
            if k in (5, 6):
                for x in pair:
                    x.set_transforms([h], [(1.0 + 0.2 * k, 1.2, 0.5)], [(0, 0, 0, 1)])
            a, b = r.render(cam), plain.render(cam)
            assert np.array_equal(r.read_pixels(), plain.read_pixels()), f"frame {k}"
            batches.append(a.batches)
        # 0: all; 1: square layer drawn; 2: shadows layer drawn; 3, 4: one blit + bodies; 5, 6: a caster
        # moves (shadow pass, bodies, footprint); 7: at rest, the shadow map and footprint of frame 6 held:
        # shadows layer drawn; 8, 9: one blit + bodies
        assert batches == [4, 3, 2, 1, 1, 3, 3, 2, 1, 1], batches
        assert r._layer.draws == 1 and r._layer_shadows.draws == 2
    finally:
        for x in pair:
            x.release()


def test_ground_layer_only_into_targets_of_its_formats(gl_ctx):
    r = Renderer(gl_ctx, (W, H), shadow_size=256)
    try:
        assert r._layer.fits(r.fbo)
        small = r.gpu.target((W // 2, H))
        no_depth = r.gpu.framebuffer([r.gpu.renderbuffer((W, H), 4)])
        assert not r._layer.fits(small) and not r._layer.fits(no_depth) and not r._layer.fits(gl_ctx.screen)
        cam = Camera(aspect=W / H)
        add_cube(r, (0, 0.5, 0))
        for _ in range(3):
            s = r.render(cam, fbo=no_depth)
        assert s.batches == 3 and r._layer.draws == 0    # bodies, footprint, square: drawn as before
    finally:
        r.release()


def test_warm_up_leaves_no_trace(renderer):
    """The first frame into a target draws every pass variant once with throw-away meshes;
    buffers, slots, counts and the picture are as if it had not happened."""
    r = renderer
    h = add_cube(r, (0, 0.5, 0))
    start = (r.resource_counts(), r.buffer_info, r.mesh_count, r.bodies.snapshot())
    cam = Camera(aspect=W / H)
    assert not r.is_warm()
    s = r.render(cam)                                  # warms up first
    assert r.is_warm() and (r.resource_counts(), r.buffer_info, r.mesh_count, r.bodies.snapshot()) == start
    assert s.batches == 4 and s.triangles == 12 + 12 + 2 + 2      # shadow, mesh, two ground quads: one cube
    img = r.read_pixels().copy()
    fresh = Renderer(r.ctx, (W, H), shadow_size=1024)
    try:
        fresh.warm = False
        hf = add_cube(fresh, (0, 0.5, 0))
        fresh.render(cam)
        assert np.array_equal(fresh.read_pixels(), img)
        assert fresh.add_mesh(cube(1.0).vertices, cube(1.0).faces) == hf + 1
    finally:
        fresh.release()
    assert r.add_mesh(cube(1.0).vertices, cube(1.0).faces) == h + 1   # slots continue where they were


def test_a_moving_caster_over_resting_ones_patches_the_shadow_map_and_looks_the_same(gl_ctx):
    """Once the resting casters hold still, a frame where one body moves restores the resting depth
    around it and redraws only it (no full redraw); every frame's picture is the one a full redraw
    gives; a body coming to rest, or one added, goes back to full redraws."""
    from game.render import renderer as rmod

    cam = Camera(eye=(4.0, 3.5, 5.0), target=(0.0, 0.5, 0.0), aspect=W / H)
    pair = [Renderer(gl_ctx, (W, H), shadow_size=512) for _ in range(2)]
    try:
        rest = [(x, 0.5, z) for x in (-1.5, 0.0, 1.5) for z in (-1.5, 0.0)]
        for r in pair:
            for p in rest:
                add_cube(r, p, 0.8)
            add_cube(r, (0.0, 0.9, 1.6), 0.5, color=(0.3, 0.4, 0.8))
        mover = pair[0].handles()[-1]
        full = pair[1]
        for k in range(40):
            pos = [(np.sin(k * 0.3) * 0.4, 0.9, 1.2 + 0.1 * np.cos(k * 0.3))]   # inside the frustum
            for r in pair:
                r.set_transforms([mover], pos, [(0, 0, 0, 1)])
            full._resting_since = full._frame            # never patched: every frame a full redraw
            a = pair[0].render(cam)
            full.render(cam)
            diff = np.abs(pair[0].read_pixels().astype(int) - full.read_pixels().astype(int)).max(axis=2)
            assert (diff > 8).sum() <= 2, f"frame {k}: {(diff > 8).sum()} pixels differ"
            assert a.shadow_casters == len(rest) + 1
        sm = pair[0]._shadow
        # the resting cubes were placed in frame 0: they rest from SHADOW_SETTLE_FRAMES on, and hold still
        assert sm.patches >= 40 - rmod.SHADOW_SETTLE_FRAMES - rmod.SHADOW_STABLE_FRAMES - 1 and sm.resting_draws == 1
        drawn = sm.full_draws
        add_cube(pair[0], (3.0, 0.5, 3.0), 0.5)                 # a new caster: the next frame redraws all
        pair[0].render(cam)
        assert sm.full_draws == drawn + 1
    finally:
        for r in pair:
            r.release()


def test_ground_shadows_of_resting_casters_kept_in_a_layer_under_a_moving_one(gl_ctx):
    """While the map is patched (one body moving over resting ones), the ground's shadows come from a
    layer holding the resting casters' shadows, and only the screen rectangle the mover's shadow can
    reach is drawn again: the same picture as drawing the whole footprint every frame (up to rounding
    and ties where bodies meet the ground), and the layer drawn once."""
    from fracture import sphere

    cam = Camera(eye=(4.0, 3.5, 5.0), target=(0.0, 0.5, 0.0), aspect=W / H)
    pair = [Renderer(gl_ctx, (W, H), shadow_size=512) for _ in range(2)]
    pair[1]._layer_resting.enabled = False
    ball = sphere(0.25)
    try:
        for r in pair:
            for p in [(x, 0.5, z) for x in (-1.5, 0.0, 1.5) for z in (-1.5, 0.0)]:
                add_cube(r, p, 0.8)
            r.add_mesh(ball.vertices, ball.faces, None, None, (0.3, 0.4, 0.8))
        mover = pair[0].handles()[-1]
        worst = []
        for k in range(45):
            for r in pair:   # rolling across the front, its shadow falling on the ground and on cubes
                r.set_transforms([mover], [(-1.5 + 0.07 * k, 0.25, 1.0)], [(0, 0, 0, 1)])
            a, b = pair[0].render(cam), pair[1].render(cam)
            assert a.batches <= b.batches + 1      # (+1: the frame that draws the layer)
            diff = np.abs(pair[0].read_pixels().astype(int) - pair[1].read_pixels().astype(int)).max(axis=2)
            worst.append(int((diff > 8).sum()))
        assert max(worst) <= 2, worst
        r0 = pair[0]
        assert r0.ground_patches >= 15 and r0._layer_resting.draws == 1 and r0._shadow.resting_draws == 1
        x, y, w, h = r0._movers_scissor(cam)
        assert 0 < w * h < 0.2 * W * H            # a small part of the frame is drawn again
        assert pair[1].ground_patches == 0
    finally:
        for r in pair:
            r.release()


def test_a_caster_creeping_by_less_than_a_fraction_of_a_texel_keeps_the_shadow_map(renderer):
    """A body settling by micrometres a frame has not moved for the shadow map until the creep adds up
    to SHADOW_MOVE_TEXELS of a texel (then the map is redrawn, and the creep is measured from there);
    the body itself is drawn where it is."""
    from game.render import renderer as rmod

    r = renderer
    cam = Camera(eye=(0.0, 3.5, 9.0), target=(0.0, 0.8, 0.0), aspect=W / H)
    h = add_cube(r, (0.0, 1.5, 0.0), 1.0)
    r.render(cam)
    r.render(cam)
    sm = r._shadow
    drawn = sm.full_draws
    tol = rmod.SHADOW_MOVE_TEXELS * r._light_texel
    step = tol / 10.0
    redraws = []
    for k in range(1, 31):
        r.set_transforms([h], [(step * k, 1.5, 0.0)], [(0, 0, 0, 1)])
        r.render(cam)
        redraws.append(sm.full_draws - drawn)
        assert np.allclose(r.bodies.rows([h])[0, 0, :3], (step * k, 1.5, 0.0))
    # the map follows the creep once every ~10 steps (0.25 texel), not every frame
    assert redraws[8] == 0 and 1 <= redraws[-1] <= 3, redraws
    r.set_transforms([h], [(0.5, 1.5, 0.0)], [(0, 0, 0, 1)])   # a real move: redrawn at once
    r.render(cam)
    assert sm.full_draws - drawn == redraws[-1] + 1
