"""Render system (last in the frame): interpolate poses, upload them once, draw every pass.

Reads ``world.resources.renderer`` and ``.camera``; writes the frame's
numbers (batches, triangles, vertices, shadow_casters, render_ms, gpu_ms) as
attributes of ``world.resources.frame_stats`` when set, else of
``frame.stats`` (the loop's :class:`game.stats.FrameStats`; its ``render_ms``
is the loop's own timing of this whole system and is left alone), and always
into the dict ``world.resources.render_stats`` (``render_ms`` there is the
renderer's submission time alone).
"""
from __future__ import annotations

import numpy as np

from game.components import RenderMesh, Transform

STAT_KEYS = ("batches", "triangles", "vertices", "shadow_casters", "render_ms", "gpu_ms")


def interpolate(prev_pos, pos, prev_q, q, alpha: float):
    """Vectorised pose interpolation: lerp positions, nlerp quaternions (shortest arc).

    All inputs are (N, 3) / (N, 4) arrays; returns (positions, unit quaternions) float32.
    """
    a = float(alpha)
    p = prev_pos + (pos - prev_pos) * a
    dot = np.einsum("ij,ij->i", prev_q, q)
    q1 = np.where(dot[:, None] < 0.0, -q, q)        # same hemisphere: shortest rotation
    r = prev_q + (q1 - prev_q) * a
    n = np.linalg.norm(r, axis=1, keepdims=True)
    r = r / np.where(n > 1e-12, n, 1.0)
    return p.astype(np.float32), r.astype(np.float32)


def gather(world):
    """(handles, prev_pos, pos, prev_q, q) for every entity with Transform and RenderMesh."""
    tstore = world.store(Transform)
    rows = [(rm.handle, tstore[e]) for e, rm in world.store(RenderMesh).items() if e in tstore and rm.handle >= 0]
    if not rows:
        return None
    handles = np.fromiter((h for h, _ in rows), dtype=np.intp, count=len(rows))
    ts = [t for _, t in rows]
    prev_pos = np.array([t.prev_position for t in ts], dtype=np.float64)
    pos = np.array([t.position for t in ts], dtype=np.float64)
    prev_q = np.array([t.prev_orientation for t in ts], dtype=np.float64)
    q = np.array([t.orientation for t in ts], dtype=np.float64)
    return handles, prev_pos, pos, prev_q, q


def run(world, frame) -> None:
    renderer = world.resources.renderer
    camera = world.resources.camera
    if renderer is None or camera is None:
        return
    data = gather(world)
    if data is not None:
        handles, prev_pos, pos, prev_q, q = data
        alpha = min(max(float(getattr(frame, "alpha", 1.0)), 0.0), 1.0)
        p, r = interpolate(prev_pos, pos, prev_q, q, alpha)
        renderer.set_transforms(handles, p, r)
    stats = renderer.render(camera)
    values = {k: getattr(stats, k) for k in STAT_KEYS}
    world.resources.render_stats = values
    record = world.resources.frame_stats
    if record is not None:
        for k, v in values.items():
            setattr(record, k, v)
    else:
        record = getattr(frame, "stats", None)
        if record is not None:
            for k, v in values.items():
                if k != "render_ms":
                    setattr(record, k, v)
