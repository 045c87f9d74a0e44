"""The fracture worker: a warm process that computes break plans off the game's main thread.

pybullet and manifold3d hold the GIL, so a thread would not take a fracture
off the frame; a process does, and a plan is arrays in and arrays out
(:func:`game.break_plan.plan_break`). One process (``concurrent.futures``
with the ``forkserver`` start method: the child does not inherit the game's
GL context or pybullet client), started with the game and warmed with one
small plan of each method so the first real break does not pay for imports; meshes are
sent once per content hash and prepared (``fracture.precompute``) there.

Submitting costs the main thread the pickling of the request (the mesh
arrays only the first time); :meth:`FractureWorker.result` waits for a plan.
The same request gives the same plan as :func:`plan_break` in the main
thread (same seed, same arrays), so runs stay repeatable with the worker on.
"""
from __future__ import annotations

import hashlib
import multiprocessing
from collections import OrderedDict
from concurrent.futures import Future, ProcessPoolExecutor

import numpy as np

#: meshes kept prepared inside the worker by default (least recently used dropped first)
WORKER_MESHES = 32

_meshes: OrderedDict = OrderedDict()     # lives in the worker process only: key -> trimesh.Trimesh
_capacity = WORKER_MESHES                # ... and how many it keeps


def _warm(capacity: int) -> None:
    """Worker initializer: the cache size, the library imported, one tiny plan of each method.

    A whole plan (:func:`game.break_plan.plan_break`, colliders and bonds included), not only a fracture:
    with the fracture alone the first real plan still took 22 ms where the next took 4 (the cylinder,
    surface method, 10 seeds), and a break waits for a late plan in the frame it is due."""
    import fracture
    from game.break_plan import ColliderOptions, plan_break
    from game.settings import DestructionSettings

    global _capacity
    _capacity = int(capacity)

    options = ColliderOptions.from_settings(DestructionSettings(), bonds=True)
    for method in fracture.METHODS:
        plan_break(fracture.cube(), 4, method, 0, np.zeros(3), None, options)


def _mesh(key: str, arrays, method: str):
    """Runs in the worker: the prepared mesh for ``key`` (built from ``arrays`` the first time)."""
    import fracture
    import trimesh

    mesh = _meshes.get(key)
    if mesh is None:
        if arrays is None:
            raise KeyError(key)                   # cannot happen: the client mirrors this cache
        mesh = trimesh.Trimesh(arrays[0], arrays[1], process=False, validate=False)
        _meshes[key] = mesh
        while len(_meshes) > _capacity:
            _meshes.popitem(last=False)
    else:
        _meshes.move_to_end(key)
    fracture.precompute(mesh, method)             # cached per mesh and method by the library
    return mesh


def _prepare(key: str, arrays, method: str) -> None:
    _mesh(key, arrays, method)


def _plan(key: str, arrays, seeds, method, seed, impact, radius, options, interior=None, repaired=False):
    """Runs in the worker: the mesh by key (sent along the first time), then :func:`plan_break`."""
    from game.break_plan import plan_break

    return plan_break(_mesh(key, arrays, method), seeds, method, seed, impact, radius, options, interior, repaired)


def mesh_key(vertices: np.ndarray, faces: np.ndarray) -> str:
    """A content hash of a mesh's arrays (what the worker caches prepared meshes by)."""
    h = hashlib.blake2b(digest_size=16)
    for a in (np.ascontiguousarray(vertices, np.float64), np.ascontiguousarray(faces, np.int64)):
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


class FractureWorker:
    """Owner of the worker process; use as a context manager or call :meth:`close`.

    ``submit`` returns a :class:`concurrent.futures.Future` of a
    :class:`game.break_plan.BreakPlan` (its exception if the fracture failed).
    """

    def __init__(self, start_method: str = "forkserver", max_meshes: int = WORKER_MESHES):
        ctx = multiprocessing.get_context(start_method)
        self.max_meshes = int(max_meshes)
        self._pool = ProcessPoolExecutor(max_workers=1, mp_context=ctx, initializer=_warm,
                                         initargs=(self.max_meshes,))
        # The worker's mesh cache, mirrored: every request goes through this client in order, so an LRU
        # of the same size here knows exactly which meshes the worker holds and when to send the arrays.
        self._sent: OrderedDict = OrderedDict()
        self.submitted = 0
        self._pool.submit(int, 0).result()        # start it now (the initializer runs first)

    def _arrays(self, vertices, faces):
        key = mesh_key(vertices, faces)
        arrays = None if key in self._sent else (np.asarray(vertices, np.float64), np.asarray(faces, np.int64))
        self._sent[key] = True
        self._sent.move_to_end(key)
        while len(self._sent) > self.max_meshes:
            self._sent.popitem(last=False)
        return key, arrays

    def prepare(self, vertices, faces, method: str) -> Future:
        """Send a mesh ahead of its first break and prepare it there (at load: the break pays nothing)."""
        key, arrays = self._arrays(vertices, faces)
        return self._pool.submit(_prepare, key, arrays, method)

    def submit(self, vertices, faces, seeds: int, method: str, seed: int, impact, radius, options,
               interior=None, repaired: bool = False) -> Future:
        """A Future of the mesh's :class:`game.break_plan.BreakPlan`, as :func:`game.break_plan.plan_break` gives it.

        ``interior`` (F,) bool or None: the mesh's interior faces, sent with every request (it is
        the entity's, not the mesh's: not cached with the mesh); ``repaired`` as
        :func:`game.break_plan.plan_break`.
        """
        key, arrays = self._arrays(vertices, faces)
        self.submitted += 1
        return self._pool.submit(_plan, key, arrays, int(seeds), method, int(seed),
                                 None if impact is None else np.asarray(impact, np.float64), radius, options,
                                 None if interior is None else np.asarray(interior, bool), bool(repaired))

    def close(self) -> None:
        """Stop the process (idempotent); pending plans are cancelled."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self) -> FractureWorker:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
