"""Pre-fracture ("bake") whole mesh libraries: many assets x seed counts x variants, on Dask.

One *job* fractures one asset at one seed count with one variant seed and
returns the GLB bytes of :mod:`game.export` (the layout ``shatter fracture``
writes) and a manifest row. Jobs run on Dask distributed: a ``LocalCluster`` of
worker processes by default, or an existing cluster (``scheduler=``). A job
carries the mesh *bytes*, not a path, so workers need no shared filesystem; the
client alone reads inputs and writes outputs. ``workers=0`` runs the same jobs
one after another in this process, without Dask.

Determinism
-----------
Variant ``k`` of an asset is fractured with the seed
``variant_seed(seed, sha256, k)``: the first 4 bytes (big-endian) of
``sha256(b"shatter-bake\\0<seed>\\0<sha256 of the file>\\0<k>")``, masked to 31
bits. It depends on the bake's ``--seed``, the file's content and the variant
index only, not on the seed count (variant k at 10 and at 100 seeds shares its
seed), the file's name, the job order or the worker that runs it. The fracture
library is deterministic for a mesh and a seed, and the export writes no
timestamps, so a job gives byte-identical GLBs serially, on a local cluster and
on a remote one.

Resuming
--------
Every GLB a bake writes carries its own bake record in the glTF
``asset.extras["shatter_bake"]``: the input's sha256, method, seeds, variant
and variant seed, plus its fragments, triangles and volume error. A job whose
output exists and holds the same record for the same input hash and
parameters is *skipped*: its manifest row has status ``skipped``, the results
from the record and the ``ms`` of the run that baked it (None where that run's
manifest no longer has the row). GLBs are written atomically (temporary file,
``os.replace``) as their jobs finish, and the manifest is rewritten atomically
after them, so a bake that is interrupted (Ctrl-C, killed) loses no finished
job: even a GLB whose manifest row never made it to disk is recognised by its
record. Failed jobs are always run again (a failure may be transient: a
worker that died, memory).
"""
from __future__ import annotations

import glob
import hashlib
import json
import os
import struct
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass, field

import fracture

from game.assets import MESH_EXTENSIONS
from game.errors import UsageError

#: The manifest's file name inside the output folder.
MANIFEST = "manifest.json"
#: Written as the manifest's ``format``; a manifest of another format is not resumed from.
FORMAT = "shatter-bake/1"
#: Key of the bake record in a baked GLB's ``asset.extras``.
RECORD_KEY = "shatter_bake"
#: Fields of the bake record that must match for a job to be skipped.
PARAM_KEYS = ("sha256", "method", "seeds", "variant", "variant_seed")
#: Row fields compared by :func:`comparable_rows` (everything but ``ms`` and ``status``).
_TIMING_KEYS = ("ms", "cpu_ms", "status")
OUT_OF_MEMORY = "out of memory (try fewer seeds or a smaller mesh)"
INSTALL_HINT = "pip install shatter[bake]"
#: Input files larger than this travel to the workers with ``Client.scatter`` instead of inside their task.
SCATTER_BYTES = 4 << 20
#: Environment variable naming an input file whose job kills its worker process: how the tests kill a worker.
CRASH_HOOK = "SHATTER_BAKE_CRASH"


# ---------------------------------------------------------------- options


def parse_seeds(text: str) -> tuple[int, ...]:
    """``"10,50,100"`` -> ``(10, 50, 100)``: seed counts in the order given, duplicates dropped.

    Raises
    ------
    UsageError
        Not a comma-separated list of integers in ``1 .. fracture.MAX_SEEDS``.
    """
    out: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        try:
            n = int(part)
        except ValueError:
            raise UsageError(f"--seeds must be seed counts separated by commas, like 10,50,100; got {text!r}") from None
        if not 1 <= n <= fracture.MAX_SEEDS:
            raise UsageError(f"--seeds counts must be between 1 and {fracture.MAX_SEEDS}, got {n}")
        if n not in out:
            out.append(n)
    return tuple(out)


def variant_seed(seed: int, sha256: str, variant: int) -> int:
    """The fracture seed of variant ``variant`` of the file whose content hash is ``sha256``.

    Parameters
    ----------
    seed : int
        The bake's ``--seed``.
    sha256 : str
        Hex sha256 of the input file's bytes.
    variant : int
        0-based variant index.

    Returns
    -------
    int
        In ``0 .. 2**31 - 1``; see the module docstring for why it is built this way.
    """
    digest = hashlib.sha256(f"shatter-bake\0{int(seed)}\0{sha256}\0{int(variant)}".encode()).digest()
    return int.from_bytes(digest[:4], "big") & 0x7FFFFFFF


# ---------------------------------------------------------------- inputs


@dataclass(frozen=True)
class Asset:
    """One input mesh file of a bake.

    Attributes
    ----------
    path : str
        The path as found (an argument, or joined under a folder argument);
        manifest rows and error messages name it so.
    name : str
        POSIX path without extension that its outputs go under, relative to
        the output folder: the file's path under the folder argument (or
        under a glob's fixed leading folders), the file's stem for a file
        argument.
    """

    path: str
    name: str


def _stem(rel: str) -> str:
    return os.path.splitext(rel)[0].replace(os.sep, "/")


def _is_mesh(path: str) -> bool:
    return os.path.splitext(path)[1].lower() in MESH_EXTENSIONS


def _walk(folder: str) -> list[str]:
    """Mesh files under ``folder``, in a stable (sorted) order."""
    found = []
    for root, dirs, files in os.walk(folder):
        dirs.sort()
        found += [os.path.join(root, f) for f in sorted(files) if _is_mesh(f)]
    return found


def _glob_root(pattern: str) -> str:
    """The leading folders of ``pattern`` that hold no glob magic (what match names are relative to)."""
    parts = pattern.replace(os.sep, "/").split("/")
    fixed = []
    for p in parts[:-1]:
        if glob.has_magic(p):
            break
        fixed.append(p)
    return "/".join(fixed) or "."


def find_assets(inputs) -> list[Asset]:
    """The mesh files that ``inputs`` (files, folders, globs) name, in order, each once.

    A folder is walked (sorted) for the extensions :func:`game.assets.load_mesh`
    reads; a glob keeps mesh files and walks folders it matches. A file named
    explicitly is kept whatever its extension, so that a wrong one fails in its
    own job with ``shatter fracture``'s message.

    Raises
    ------
    UsageError
        An input that does not exist, a glob or folder that yields no mesh file,
        or two different files whose outputs would have the same name.
    """
    assets: list[Asset] = []
    seen: dict[str, Asset] = {}
    names: dict[str, Asset] = {}

    def add(path: str, name: str) -> None:
        real = os.path.realpath(path)
        if real in seen:  # the same file through two inputs: bake it once
            return
        if name in names:
            raise UsageError(
                f"{names[name].path} and {path} would both bake into {name}/ in the output folder; "
                "rename one, or pass their common folder instead so the outputs keep the folder structure")
        asset = Asset(path, name)
        seen[real] = names[name] = asset
        assets.append(asset)

    for text in inputs:
        text = os.fspath(text)
        if glob.has_magic(text):
            root = _glob_root(text)
            matches = sorted(glob.glob(text, recursive=True))
            n0 = len(assets)
            for m in matches:
                if os.path.isdir(m):
                    for f in _walk(m):
                        add(f, _stem(os.path.relpath(f, root)))
                elif _is_mesh(m):
                    add(m, _stem(os.path.relpath(m, root)))
            if len(assets) == n0 and not any(os.path.isfile(m) and _is_mesh(m) for m in matches):
                raise UsageError(f"{text} matches no mesh file ({', '.join(MESH_EXTENSIONS)})")
        elif os.path.isdir(text):
            files = _walk(text)
            if not files:
                raise UsageError(f"{text}: folder holds no mesh file ({', '.join(MESH_EXTENSIONS)})")
            for f in files:
                add(f, _stem(os.path.relpath(f, text)))
        elif os.path.lexists(text):
            add(text, _stem(os.path.basename(text)))
        else:
            raise UsageError(f"{text}: no such file or folder; expected a mesh file, a folder of meshes or a glob")
    return assets


def output_name(asset: Asset, method: str, seeds: int, variant: int) -> str:
    """The output GLB of one job, relative to the output folder (POSIX): ``NAME/METHOD-SEEDS-vK.glb``."""
    return f"{asset.name}/{method}-{seeds}-v{variant}.glb"


# ---------------------------------------------------------------- the job (runs on a worker)


def _one_line(text) -> str:
    return " ".join(str(text).split())


#: Results a job's row and its GLB's record share.
RESULT_KEYS = ("fragments", "triangles", "volume_error")


def job_row(job: dict, **fields) -> dict:
    """A manifest row of ``job`` in the manifest's column order: no results, ``failed``, unless ``fields`` say otherwise."""
    row = {"input": job["input"], **{k: job.get(k) for k in PARAM_KEYS}, **dict.fromkeys(RESULT_KEYS),
           "output": job["output"], "ms": None, "cpu_ms": None, "status": "failed", "error": None, "warnings": []}
    row.update(fields)
    return row


def _solid(mesh):
    """What a job fractures: the game's object for this file (``game.populate.object_shape``).

    Where the library's repair added faces to close the file (trimesh's hole fills, the
    winding-number solid's caps), the solid it made (``fracture.prepare.solid_mesh``, UVs kept)
    with those faces as the ``interior`` mask, as the game breaks the object: the patches are
    interior material in the baked fragments, and the fragments fit the object
    (``game.populate.baked_plan``). The job passes ``repaired=True`` with it, so the surface
    method still falls back to the volume method where its fans do not tile that solid, as
    ``shatter fracture`` does for the file. Otherwise the file's own mesh and no mask (a closed file
    bakes what ``shatter fracture`` writes), also where the library cannot make one solid of it
    (closed bodies touching along edges: the volume method unions them itself) or refuses it
    (the fracture of the file then fails with the one line ``shatter fracture`` prints).

    Returns
    -------
    mesh : trimesh.Trimesh
    interior : (F,) bool or None
    """
    from fracture.prepare import solid_mesh

    try:
        # its repair warnings go into the job's row (the solid itself is closed and warns of nothing)
        solid, interior = solid_mesh(mesh)
    except fracture.FractureError:
        return mesh, None
    return (mesh, None) if interior is None else (solid, interior)


def run_job(job: dict, data: bytes | None = None) -> dict:
    """Fracture one asset as ``shatter fracture`` would; the Dask work unit.

    Parameters
    ----------
    job : dict
        ``input`` (the path, for messages), ``filename`` (its base name: the
        format is read from its extension), ``data`` (the file's bytes, unless
        passed as ``data``), ``sha256``, ``method``, ``seeds``, ``variant``,
        ``variant_seed``, ``output``.
    data : bytes, optional
        The file's bytes, when they travel apart from ``job`` (a large file
        scattered to the workers).

    Returns
    -------
    dict
        ``row``: the manifest row (status ``ok`` or ``failed`` with the
        one-line ``error`` that ``shatter fracture`` prints for this file,
        without its ``error: ``); ``glb``: the GLB bytes, None when failed.
        Never raises for a bad mesh: failures stay inside their job.
    """
    from game.assets import load_mesh
    from game.export import fragments_gltf

    if os.environ.get(CRASH_HOOK) == job["filename"]:
        os._exit(70)  # test hook: a worker killed in the middle of this job (tests/test_bake.py)
    t0, c0 = time.perf_counter(), time.process_time()
    row = job_row(job)
    glb = None
    try:
        if job.get("changed"):
            raise UsageError(f"{job['input']}: the file changed while the bake ran; run the bake again to bake the new content")
        # load_mesh reads a path (format by extension, the same checks and messages as
        # `shatter fracture`), so the bytes go into a private file of the same name and
        # its temporary path is put back to the input's in any message.
        with tempfile.TemporaryDirectory(prefix="shatter-bake-") as tmp:
            local = os.path.join(tmp, job["filename"])
            with open(local, "wb") as fh:
                fh.write(job["data"] if data is None else data)
            try:
                mesh = load_mesh(local)
            except UsageError as exc:
                raise UsageError(str(exc).replace(local, job["input"])) from None
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", fracture.FractureWarning)
            target, interior = _solid(mesh)
            pieces = fracture.fracture_mesh(target, n_seeds=job["seeds"], method=job["method"], seed=job["variant_seed"],
                                            interior=interior, repaired=interior is not None)
            if not pieces:
                raise UsageError("fracturing produced no fragments")
            # The volume error is against the solid the library fractured (welded,
            # repaired), not the raw file, whose volume is meaningless when it is open.
            whole = fracture.prepare_mesh(target).volume
        row["warnings"] = list(dict.fromkeys(_one_line(w.message) for w in caught
                                             if issubclass(w.category, fracture.FractureWarning)))
        total = sum(float(p.volume) for p in pieces)
        row["fragments"] = len(pieces)
        row["triangles"] = int(sum(len(p.mesh.faces) for p in pieces))
        row["volume_error"] = abs(total - whole) / whole
        doc = fragments_gltf(pieces)
        doc.asset.extras = {RECORD_KEY: {k: row[k] for k in (*PARAM_KEYS, *RESULT_KEYS)}}
        glb = b"".join(doc.save_to_bytes())
        row["status"] = "ok"
    except (UsageError, fracture.FractureError) as exc:
        row["error"] = _one_line(exc)
    except MemoryError:
        row["error"] = OUT_OF_MEMORY
    except OSError as exc:
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        row["error"] = _one_line(f"{where}{exc.strerror or exc}")
    except Exception as exc:  # a bug: it stays in this job too, named as one
        row["error"] = _one_line(f"internal error: {type(exc).__name__}: {exc}")
    row["ms"] = round((time.perf_counter() - t0) * 1e3, 2)
    row["cpu_ms"] = round((time.process_time() - c0) * 1e3, 2)
    return {"row": row, "glb": glb}


# ---------------------------------------------------------------- files on the client


def read_record(path: str) -> dict | None:
    """The bake record of a GLB written by a bake, or None (no file, not a GLB, no record).

    Reads the GLB header and its JSON chunk only, not the binary buffer: a
    rerun checks every output of the library this way, and the geometry is
    most of each file's bytes. A file whose length is not the one its header
    gives (cut short) has no record.
    """
    try:
        with open(path, "rb") as fh:
            magic, version, length = struct.unpack("<4sII", fh.read(12))
            chunk, kind = struct.unpack("<I4s", fh.read(8))
            if magic != b"glTF" or version != 2 or kind != b"JSON" or length != os.fstat(fh.fileno()).st_size:
                return None
            doc = json.loads(fh.read(chunk))
        rec = doc["asset"]["extras"][RECORD_KEY]
    except (OSError, struct.error, ValueError, KeyError, TypeError):  # missing, foreign or cut short: baked again
        return None
    return rec if isinstance(rec, dict) else None


def _write_atomic(path: str, data: bytes) -> None:
    """Write ``data`` to ``path`` so that a reader (or a resumed bake) sees the old file or the whole new one."""
    os.makedirs(os.path.dirname(path), exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".", suffix=".part", dir=os.path.dirname(path))
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def load_manifest(outdir: str) -> dict:
    """Rows of the previous bake in ``outdir`` by output name (empty when there is none).

    Raises
    ------
    UsageError
        A ``manifest.json`` that is not one a bake wrote.
    """
    path = os.path.join(outdir, MANIFEST)
    if not os.path.exists(path):
        return {}
    try:
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
        if doc.get("format") != FORMAT:
            raise ValueError(f"format is {doc.get('format')!r}, not {FORMAT!r}")
        return {r["output"]: r for r in doc["jobs"]}
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise UsageError(f"{path} is not a bake manifest ({_one_line(exc)}); move it away or bake into another folder") from None


def comparable_rows(manifest: dict) -> list[dict]:
    """A manifest's rows without what differs between runs of the same bake (``ms``; ``skipped`` read as ``ok``)."""
    return [{k: v for k, v in r.items() if k not in _TIMING_KEYS} | {"done": r["status"] in ("ok", "skipped")}
            for r in manifest["jobs"]]


@dataclass
class BakeResult:
    """What :func:`bake` did.

    Attributes
    ----------
    rows : list of dict
        The manifest rows, in job order.
    wall_s : float
        Wall time from the first job submitted to the last result written.
    where : str
        ``"serial"``, ``"local cluster of N workers"`` or the scheduler address.
    """

    rows: list = field(default_factory=list)
    wall_s: float = 0.0
    where: str = ""

    def count(self, status: str) -> int:
        return sum(r["status"] == status for r in self.rows)

    @property
    def failed(self) -> list:
        return [r for r in self.rows if r["status"] == "failed"]

    @property
    def job_ms(self) -> float:
        """Sum of the ``ms`` of the jobs this run baked (skipped jobs not counted)."""
        return sum(r["ms"] or 0.0 for r in self.rows if r["status"] != "skipped")


class _Manifest:
    """The manifest of a bake in progress: rewritten atomically as jobs finish.

    Rewriting costs time in proportion to the rows, so after a large bake's
    rewrite the next one waits until 20 times its duration has passed (at most
    5 % of the client's time); small bakes rewrite it after every job. Jobs
    finished in between are not lost: their GLBs carry their own record.
    """

    def __init__(self, outdir: str, header: dict, n_jobs: int):
        self.path = os.path.join(outdir, MANIFEST)
        self.header = header
        self.rows: list = [None] * n_jobs
        self._next = 0.0

    def write(self, force: bool = False) -> None:
        now = time.perf_counter()
        if not force and now < self._next:
            return
        doc = dict(self.header, total=len(self.rows), jobs=[r for r in self.rows if r is not None])
        _write_atomic(self.path, (json.dumps(doc, indent=1) + "\n").encode())
        self._next = now + 20 * (time.perf_counter() - now)


# ---------------------------------------------------------------- running


def _import_distributed():
    try:
        import distributed
    except ImportError:
        raise UsageError(f"shatter bake runs on Dask distributed, which is not installed: {INSTALL_HINT} "
                         "(or --workers 0 to bake serially in this process)") from None
    return distributed


class _Serial:
    """Jobs one after another in this process (``--workers 0``, or no job left to run): no Dask needed."""

    where = "serial"

    def run(self, jobs, read):
        for job in jobs:
            yield job, run_job(read(job)), None

    def close(self):
        pass


class _Dask:
    """Jobs on a Dask cluster: a LocalCluster of worker processes, or an existing scheduler."""

    def __init__(self, scheduler: str | None, workers: int):
        distributed = _import_distributed()
        import logging

        self.distributed = distributed
        self.cluster = None
        if scheduler is None:
            # One thread per worker process: the fracture library is numpy-bound and
            # its warnings capture is per process, so jobs run side by side in processes.
            self.cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                                    dashboard_address=None, silence_logs=logging.ERROR)
            self.client = distributed.Client(self.cluster)
            self.where = f"local cluster of {workers} worker{'s' * (workers != 1)}"
        else:
            try:
                self.client = distributed.Client(scheduler, timeout="10s")
            except (OSError, TimeoutError) as exc:
                raise UsageError(f"cannot reach the Dask scheduler at {scheduler} ({_one_line(exc)}); start one "
                                 "with `dask scheduler` and `dask worker`, or leave out --scheduler for a local cluster") from None
            try:
                self.client.wait_for_workers(1, timeout=30)
            except (TimeoutError, OSError):
                self.client.close()
                raise UsageError(f"the Dask scheduler at {scheduler} has no workers (waited 30 s); "
                                 f"start some with `dask worker {scheduler}`") from None
            self.where = scheduler

    def run(self, jobs, read):
        # A bounded number of jobs in flight: the client reads each file's bytes
        # only when its job is submitted, so memory does not grow with the library.
        threads = sum(self.client.nthreads().values()) or 1
        window = 2 * threads + 2
        pending = iter(jobs)
        ac = self.distributed.as_completed()
        owner = {}

        def submit():
            job = next(pending, None)
            if job is None:
                return
            job = read(job)
            data = job.pop("data")
            if len(data) > SCATTER_BYTES:
                # a large mesh goes to a worker on its own, outside the task graph
                # (which Dask would warn about past 10 MB, and would route through the scheduler)
                data = self.client.scatter(data, hash=False)
            fut = self.client.submit(run_job, job, data, pure=False)
            owner[fut.key] = job
            ac.add(fut)

        for _ in range(window):
            submit()
        for fut in ac:
            job = owner.pop(fut.key)
            try:
                result, err = fut.result(), None
            except self.distributed.KilledWorker as exc:
                # Dask already re-ran it on other workers (distributed.scheduler.allowed-failures) and they died too
                result, err = None, _one_line(f"the workers running this job died (killed, or out of memory): {exc}")
            except Exception as exc:  # the job could not run at all (a worker without shatter, ...)
                result, err = None, _one_line(f"worker failed: {type(exc).__name__}: {exc}")
            fut.release()
            submit()
            yield job, result, err

    def close(self):
        try:
            self.client.close()
        finally:
            if self.cluster is not None:
                self.cluster.close()


class _LogProgress:
    """Progress for a log file (stderr not a terminal, a nightly bake): a line every ``every`` seconds and one per failed job."""

    def __init__(self, total: int, initial: int, every: float = 60.0):
        self.total, self.n, self.initial, self.every = total, initial, initial, every
        self.t0 = self.last = time.perf_counter()

    def update(self, row: dict) -> None:
        self.n += 1
        if row["status"] == "failed":
            print(f"failed: {row['input']} ({row['seeds']} seeds, variant {row['variant']}): {row['error']}",
                  file=sys.stderr, flush=True)
        now = time.perf_counter()
        if now - self.last >= self.every:
            self.last = now
            rate = (self.n - self.initial) / (now - self.t0)
            print(f"bake: {self.n}/{self.total} jobs, {rate:.2f} jobs/s", file=sys.stderr, flush=True)

    def close(self) -> None:
        pass


class _BarProgress:
    """A tqdm bar on a terminal: jobs done / total, the rate, the failures so far."""

    def __init__(self, total: int, initial: int, failed: int):
        from tqdm import tqdm

        self.failed = failed
        self.bar = tqdm(total=total, initial=initial, unit="job", desc="bake", file=sys.stderr, dynamic_ncols=True)
        self.bar.set_postfix(failed=failed, refresh=False)

    def update(self, row: dict) -> None:
        self.failed += row["status"] == "failed"
        self.bar.set_postfix(failed=self.failed, refresh=False)
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


class _NoProgress:
    def update(self, row: dict) -> None:
        pass

    def close(self) -> None:
        pass


def _progress(total: int, initial: int, failed: int, enabled: bool):
    if not enabled:
        return _NoProgress()
    try:
        tty = sys.stderr.isatty()
    except (AttributeError, ValueError):  # stderr replaced or closed
        tty = False
    return _BarProgress(total, initial, failed) if tty else _LogProgress(total, initial)


def _plan(assets, outdir, seeds, variants, method, seed, previous):
    """Every job of the bake in order, and the manifest rows already known: skipped and unreadable jobs.

    Every input is hashed here (its variant seeds and the skip test need the
    hash), but its bytes are not kept: they are read again when its jobs are
    submitted, so the client's memory does not grow with the library.
    """
    jobs, rows = [], []
    for asset in assets:
        try:
            with open(asset.path, "rb") as fh:
                digest, why = hashlib.sha256(fh.read()).hexdigest(), None
        except OSError as exc:
            digest, why = None, exc
        for n in seeds:
            for k in range(variants):
                job = {"index": len(jobs), "input": asset.path, "filename": os.path.basename(asset.path),
                       "sha256": digest, "method": method, "seeds": n, "variant": k,
                       "variant_seed": None if digest is None else variant_seed(seed, digest, k),
                       "output": output_name(asset, method, n, k)}
                jobs.append(job)
                if why is not None:
                    rows.append(job_row(job, error=_one_line(f"{asset.path}: cannot read: {why.strerror or why}")))
                    continue
                rec = read_record(os.path.join(outdir, job["output"]))
                if rec is None or any(rec.get(key) != job[key] for key in PARAM_KEYS):
                    rows.append(None)
                    continue
                # ms and warnings from the run that baked it, where its manifest still has the row
                old = previous.get(job["output"], {})
                same = old.get("sha256") == digest and old.get("variant_seed") == job["variant_seed"]
                rows.append(job_row(job, **{k: rec.get(k) for k in RESULT_KEYS}, status="skipped",
                                    **{k: old.get(k) for k in ("ms", "cpu_ms")} if same else {},
                                    warnings=old.get("warnings", []) if same else []))
    return jobs, rows


def bake(inputs, outdir, *, seeds=(50,), variants: int = 1, method: str = "surface", seed: int = 0,
         scheduler: str | None = None, workers: int | None = None, progress: bool = True) -> BakeResult:
    """Bake every asset of ``inputs`` at every seed count and variant into ``outdir``.

    Parameters
    ----------
    inputs : sequence of str
        Mesh files, folders, globs (:func:`find_assets`).
    outdir : str
        Output folder (created); GLBs go to ``outdir/NAME/METHOD-SEEDS-vK.glb``,
        the manifest to ``outdir/manifest.json``.
    seeds : sequence of int
        Seed counts.
    variants : int
        Variants (different fracture seeds) per asset and seed count.
    method : {"surface", "volume"}
    seed : int
        The bake's seed, from which every variant seed is derived (:func:`variant_seed`).
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://HOST:PORT``).
    workers : int, optional
        Worker processes of the local cluster (default: the core count);
        0 runs the jobs serially in this process, without Dask.
    progress : bool
        Report progress on stderr: a tqdm bar on a terminal; otherwise (a log
        file) one line per failed job as it fails and a progress line a minute.

    Returns
    -------
    BakeResult

    Raises
    ------
    UsageError
        Bad inputs or options, an unreachable scheduler, Dask not installed.
    KeyboardInterrupt
        After writing the manifest of the jobs finished so far.
    """
    if method not in fracture.METHODS:
        raise UsageError(f"method must be one of {', '.join(fracture.METHODS)}, got {method!r}")
    if workers is None:
        workers = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    assets = find_assets(inputs)
    try:
        os.makedirs(outdir, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot create the output folder {outdir}: {exc.strerror or exc}") from None
    previous = load_manifest(outdir)

    jobs, rows = _plan(assets, outdir, seeds, variants, method, seed, previous)
    header = {"format": FORMAT, "method": method, "seeds": list(seeds), "variants": variants, "seed": seed}
    manifest = _Manifest(outdir, header, len(jobs))
    manifest.rows = rows
    todo = [j for j in jobs if manifest.rows[j["index"]] is None]
    manifest.write(force=True)

    def read(job):
        with open(job["input"], "rb") as fh:
            data = fh.read()
        if hashlib.sha256(data).hexdigest() != job["sha256"]:
            # Its variant seeds came from the old bytes: bake it in the next run instead.
            return dict(job, data=b"", changed=True)
        return dict(job, data=data)

    result = BakeResult()
    # Nothing left to bake (a rerun of a finished bake): no cluster to start or reach.
    runner = _Serial() if (workers == 0 and scheduler is None) or not todo else None
    if not todo:
        runner.where = "nothing left to bake"
    n_failed = sum(r is not None and r["status"] == "failed" for r in manifest.rows)
    bar = _NoProgress()
    t0 = time.perf_counter()
    try:
        if runner is None:
            runner = _Dask(scheduler, workers)
        result.where = runner.where
        # the bar and the wall time start once the cluster is up: they measure the jobs, not its start
        bar = _progress(len(jobs), len(jobs) - len(todo), n_failed, progress)
        t0 = time.perf_counter()
        for job, out, err in runner.run(todo, read):
            if out is None:
                row = job_row(job, error=err)
            else:
                row = out["row"]
                if out["glb"] is not None:
                    _write_atomic(os.path.join(outdir, row["output"]), out["glb"])
            manifest.rows[job["index"]] = row
            manifest.write()
            bar.update(row)
    except KeyboardInterrupt:
        bar.close()
        done = sum(r is not None for r in manifest.rows)
        print(f"bake interrupted: {done} of {len(jobs)} jobs are in {manifest.path}; "
              "run the same command again to resume", file=sys.stderr)
        raise
    finally:
        result.wall_s = time.perf_counter() - t0
        bar.close()
        manifest.write(force=True)
        if runner is not None:
            runner.close()
    result.rows = [r for r in manifest.rows if r is not None]
    return result
