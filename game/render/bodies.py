"""Body slots: per-body data in an RGBA32F texture that the shaders read by the vertex's body index.

Layout (shaders/common.glsl): 4 texels a body, :data:`BODIES_PER_ROW` bodies a row.

* texel 0: position xyz, visible (1/0)
* texel 1: orientation quaternion (x, y, z, w)
* texel 2: colour rgb (sRGB), casts shadow (1/0)
* texel 3: moving (1/0: its pose changed within the last few frames, :meth:`BodyTable.update_moving`),
  the rest reserved

A numpy mirror holds the same rows; :meth:`BodyTable.upload` writes the used
rows once a frame when something changed. Freed slots are reused (last freed
first); the table doubles its rows when the slots run out.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .settings import BODIES_PER_ROW

BODY_TEXELS = 4
NEVER = -(1 << 40)            # the frame a slot that never moved last moved in
BODY_TEX_WIDTH = BODY_TEXELS * BODIES_PER_ROW


@dataclass(frozen=True)
class SlotSnapshot:
    """What :meth:`BodyTable.restore` returns to: the slots handed out and the free list."""

    high_water: int
    free: tuple[int, ...]


class BodyTable:
    """Per-body rows ``(slots, 4, 4)`` float32, bounding radii ``(slots,)`` and their texture (owned by ``gpu``)."""

    def __init__(self, gpu, capacity: int):
        self.gpu = gpu
        rows = max(1, math.ceil(capacity / BODIES_PER_ROW))
        self._data = np.zeros((rows * BODIES_PER_ROW, BODY_TEXELS, 4), np.float32)
        self._radius = np.zeros(rows * BODIES_PER_ROW, np.float32)
        self._moved = np.full(rows * BODIES_PER_ROW, NEVER, np.int64)   # frame of each slot's last pose change
        # ... and that pose (position, quaternion x y z w; NaN: none yet), which later poses are measured from
        self._moved_pose = np.full((rows * BODIES_PER_ROW, 7), np.nan, np.float64)
        self.texture = self._make_texture(rows)
        self._free: list[int] = []
        self.high_water = 0           # slots [0, high_water) have been handed out at some time
        self.dirty = True             # the mirror differs from the texture

    def _make_texture(self, rows: int):
        tex = self.gpu.texture((BODY_TEX_WIDTH, rows), 4, dtype="f4")
        nearest = self.gpu.ctx.NEAREST
        tex.filter = (nearest, nearest)
        tex.repeat_x = tex.repeat_y = False
        return tex

    # -- slots ------------------------------------------------------------------------
    def alloc(self, n: int) -> list[int]:
        """``n`` slots: freed ones first (last freed first), then new ones (the texture doubles when full)."""
        return [self._alloc_one() for _ in range(n)]

    def _alloc_one(self) -> int:
        if self._free:
            return self._free.pop()
        slot = self.high_water
        if slot >= len(self._data):
            rows = 2 * (len(self._data) // BODIES_PER_ROW)
            data = np.zeros((rows * BODIES_PER_ROW, BODY_TEXELS, 4), np.float32)
            data[:len(self._data)] = self._data
            radius = np.zeros(rows * BODIES_PER_ROW, np.float32)
            radius[:len(self._radius)] = self._radius
            moved = np.full(rows * BODIES_PER_ROW, NEVER, np.int64)
            moved[:len(self._moved)] = self._moved
            pose = np.full((rows * BODIES_PER_ROW, 7), np.nan, np.float64)
            pose[:len(self._moved_pose)] = self._moved_pose
            self._data, self._radius, self._moved, self._moved_pose = data, radius, moved, pose
            self.gpu.release(self.texture)
            self.texture = self._make_texture(rows)
        self.high_water += 1
        return slot

    def free(self, slot: int) -> None:
        """Hide a slot (invisible, casts nothing) and hand it out again later."""
        self._clear([slot])
        self._free.append(int(slot))

    @property
    def free_slots(self) -> tuple[int, ...]:
        return tuple(self._free)

    # -- writing ----------------------------------------------------------------------
    def init(self, slots: np.ndarray, colors, casts_shadow, radius: np.ndarray, visible: bool = True) -> None:
        """New bodies: visible (or not), at the origin, identity rotation.

        ``slots`` (K,) intp; ``colors`` (K, 3); ``casts_shadow`` (K,) 1/0; ``radius`` (K,) bounding radii."""
        b = self._data
        b[slots] = 0.0
        b[slots, 0, 3] = 1.0 if visible else 0.0
        b[slots, 1, 3] = 1.0                     # identity quaternion (x, y, z, w)
        b[slots, 2, :3] = colors
        b[slots, 2, 3] = casts_shadow
        self._radius[slots] = radius
        self._moved[slots] = NEVER
        self._moved_pose[slots] = np.nan
        self.dirty = True

    def set_poses(self, slots: np.ndarray, positions, quats_xyzw, frame: int = 0, tolerance: float = 0.0) -> bool:
        """Positions (K, 3) and quaternions (K, 4, x y z w); True when a body *moved*: its pose changed
        and, with ``tolerance`` (m) > 0, no point of its bounding sphere is within ``tolerance`` of where
        it was when it last moved (those slots are marked moved at ``frame``). Why: a body settling on a
        pile creeps by micrometres a frame for seconds; as a shadow caster it has not moved until that adds
        up to a fraction of a shadow texel (the renderer passes one), and every frame until then would
        redraw the shadow map and the ground's shadows for nothing. The pose itself is always written."""
        slots = np.asarray(slots, dtype=np.intp)
        before = self._data[slots, :2].copy()
        self._data[slots, 0, :3] = positions
        self._data[slots, 1, :] = quats_xyzw
        changed = (before != self._data[slots, :2]).any(axis=(1, 2))
        if not changed.any():
            return False
        self.dirty = True
        now = np.concatenate([self._data[slots, 0, :3], self._data[slots, 1, :]], axis=1).astype(np.float64)
        if tolerance > 0.0:
            ref = self._moved_pose[slots]
            dq = np.minimum(np.linalg.norm(now[:, 3:] - ref[:, 3:], axis=1), np.linalg.norm(now[:, 3:] + ref[:, 3:], axis=1))
            # a rotation by angle a moves a point at distance r by at most r a, and |q - q'| >= a / 2 ... about
            reach = np.linalg.norm(now[:, :3] - ref[:, :3], axis=1) + 2.0 * dq * self._radius[slots]
            changed &= ~(reach <= tolerance)            # (NaN: never moved yet, so it moves)
            if not changed.any():
                return False
        self._moved_pose[slots[changed]] = now[changed]
        self._moved[slots[changed]] = frame
        return True

    def update_moving(self, frame: int, settle_frames: int) -> bool:
        """Flag as moving the slots whose pose changed within the last ``settle_frames`` frames (texel
        3.x, read by the shadow pass); True when a flag flipped (the resting casters changed)."""
        n = self.high_water
        moving = (frame - self._moved[:n]) < settle_frames
        flags = self._data[:n, 3, 0] > 0.5
        if np.array_equal(moving, flags):
            return False
        self._data[:n, 3, 0] = moving
        self.dirty = True
        return True

    def set_visible(self, slots: np.ndarray, flag: bool) -> None:
        self._data[slots, 0, 3] = 1.0 if flag else 0.0
        self.dirty = True

    def set_color(self, slot: int, color) -> None:
        self._data[slot, 2, :3] = color
        self.dirty = True

    def set_casts_shadow(self, slot: int, flag: bool) -> None:
        self._data[slot, 2, 3] = 1.0 if flag else 0.0
        self.dirty = True

    def _clear(self, slots) -> None:
        self._data[slots] = 0.0
        self._radius[slots] = 0.0
        self._moved[slots] = NEVER
        self._moved_pose[slots] = np.nan
        self.dirty = True

    def upload(self) -> None:
        """Write the rows in use to the texture if the mirror changed."""
        if self.dirty and self.high_water:
            rows = math.ceil(self.high_water / BODIES_PER_ROW)
            self.texture.write(self._data[:rows * BODIES_PER_ROW].tobytes(),
                               viewport=(0, 0, BODY_TEX_WIDTH, rows))
            self.dirty = False

    # -- reading ----------------------------------------------------------------------
    def rows(self, slots) -> np.ndarray:
        """A copy of the slots' texel rows, (K, 4, 4) float32 (layout in the module docstring)."""
        return self._data[np.asarray(slots, dtype=np.intp)].copy()

    def radii(self, slots) -> np.ndarray:
        """A copy of the slots' bounding radii (body frame, from the origin), (K,) float32."""
        return self._radius[np.asarray(slots, dtype=np.intp)].copy()

    def casters(self, moving: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Bodies that are visible and cast shadows (``moving``: only the moving ones, or only the
        resting ones): positions (C, 3) and radii (C,), float64."""
        n = self.high_water
        body = self._data[:n]
        mask = (body[:, 0, 3] > 0.5) & (body[:, 2, 3] > 0.5)
        if moving is not None:
            mask &= (body[:, 3, 0] > 0.5) == moving
        return body[mask, 0, :3].astype(np.float64), self._radius[:n][mask].astype(np.float64)

    # -- undo -------------------------------------------------------------------------
    def snapshot(self) -> SlotSnapshot:
        return SlotSnapshot(self.high_water, tuple(self._free))

    def restore(self, snap: SlotSnapshot) -> None:
        """Hide every slot handed out since ``snap`` and return the free list and high-water mark to it."""
        made = list(snap.free) + list(range(snap.high_water, self.high_water))
        if made:
            self._clear(made)
        self.high_water = snap.high_water
        self._free = list(snap.free)
        self.dirty = True


def bounding_radii(vertex_arrays) -> np.ndarray:
    """Each mesh's largest vertex distance from its origin (body frame).

    Parameters
    ----------
    vertex_arrays : sequence of (V_i, 3) arrays (V_i may be 0)

    Returns
    -------
    (M,) float64; 0 for a mesh without vertices
    """
    verts = [np.asarray(v, dtype=np.float64).reshape(-1, 3) for v in vertex_arrays]
    nv = np.array([len(v) for v in verts])
    radius = np.zeros(len(verts))
    if nv.sum():
        sq = np.einsum("ij,ij->i", *(2 * [np.concatenate(verts)]))
        nz = nv > 0
        starts = np.concatenate([[0], np.cumsum(nv)[:-1]])[nz]
        radius[nz] = np.sqrt(np.maximum.reduceat(sq, starts))
    return radius
