"""`shatter bake INPUT... -o OUTDIR`: pre-fracture mesh libraries into GLBs, on a Dask cluster."""
from __future__ import annotations

import os
import re

import fracture

from game.errors import UsageError

HELP = "pre-fracture many meshes x seed counts x variants into GLBs and a manifest, on a Dask cluster"
DESCRIPTION = (
    "Fracture every mesh of INPUT (files, folders walked for mesh files, globs) at every seed count of --seeds, "
    "--variants times with different seeds, into OUTDIR/NAME/METHOD-SEEDS-vK.glb (the GLB layout of "
    "`shatter fracture`), and keep OUTDIR/manifest.json with one row per job. Jobs run on a Dask LocalCluster of "
    "--workers processes, or on an existing cluster with --scheduler; a rerun skips the jobs already baked with "
    "the same input and parameters. Exit status 0 when every job succeeded, 1 when some failed, 2 for bad options. "
    "Needs Dask: pip install shatter[bake]."
)

# Dask's address forms: PROTOCOL://HOST:PORT, or HOST:PORT (tcp); an IPv6 host in brackets.
_ADDRESS = re.compile(r"^(?:(?:tcp|tls|ws|wss)://)?(?:\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):\d{1,5}$")


def add_arguments(parser):
    parser.add_argument("inputs", nargs="+", metavar="INPUT", help="mesh files, folders of meshes, or globs (quote them)")
    parser.add_argument("-o", "--out", required=True, metavar="OUTDIR", help="output folder (created; a rerun resumes in it)")
    parser.add_argument("--seeds", default="50", metavar="N[,N...]",
                        help="seed counts, comma-separated, one GLB each (default 50)")
    parser.add_argument("--variants", type=int, default=1, metavar="K",
                        help="variants per asset and seed count, each with its own seed (default 1)")
    parser.add_argument("--method", choices=list(fracture.METHODS), default="surface", help="fracture method (default surface)")
    parser.add_argument("--seed", type=int, default=0, metavar="S",
                        help="the bake's seed; each variant's seed is derived from it, the file's hash and the variant index (default 0)")
    parser.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, tcp://HOST:PORT (default: a local cluster)")
    parser.add_argument("--workers", type=int, metavar="N",
                        help="worker processes of the local cluster (default: the core count); 0 bakes serially in this process")


def _check(args) -> None:
    if args.variants < 1:
        raise UsageError(f"--variants must be at least 1, got {args.variants}")
    if args.seed < 0:
        raise UsageError(f"--seed must be a non-negative integer, got {args.seed}")
    if args.workers is not None and args.workers < 0:
        raise UsageError(f"--workers must be 0 (serial) or more, got {args.workers}")
    if args.scheduler is not None:
        if args.workers is not None:
            raise UsageError("--workers sizes the local cluster; with --scheduler the cluster's own workers run the jobs: "
                             "give one of the two")
        if not _ADDRESS.match(args.scheduler):
            raise UsageError(f"--scheduler must be a Dask scheduler address like tcp://10.0.0.5:8786, got {args.scheduler!r}")
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise UsageError(f"-o {args.out} is a file; expected an output folder")


def run(args) -> int:
    from game.bake import MANIFEST, bake, parse_seeds

    seeds = parse_seeds(args.seeds)
    _check(args)
    res = bake(args.inputs, args.out, seeds=seeds, variants=args.variants, method=args.method, seed=args.seed,
               scheduler=args.scheduler, workers=args.workers)
    baked = len(res.rows) - res.count("skipped")
    rate = f"{baked / res.wall_s:.2f} jobs/s, " if baked and res.wall_s > 0 else ""
    print(f"{len(res.rows)} jobs ({res.where}): {res.count('ok')} ok, {res.count('skipped')} skipped, "
          f"{res.count('failed')} failed in {res.wall_s:.1f} s ({rate}{res.job_ms / 1e3:.1f} s in jobs) "
          f"-> {os.path.join(args.out, MANIFEST)}")
    for r in res.failed:
        print(f"failed: {r['input']} ({r['method']}, {r['seeds']} seeds, variant {r['variant']}): {r['error']}")
    return 1 if res.failed else 0
