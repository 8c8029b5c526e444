"""Sweeps on Dask (issue 22): the default ``experiment fig9`` (box) with ``--jobs 1`` against ``--jobs 2``.

    python bench/sweep.py [--jobs 2] [--trials N --folds K] [--out DIR]

Runs ``/usr/bin/time pushtrack experiment fig9 --objects box --jobs 1`` and then ``--jobs J`` (default 2) in
this one run, prints their wall, user and system seconds and peak memory side by side, the speed-up
(wall of --jobs 1 over wall of --jobs J), the machine's own scaling (J processes of a fixed CPU load
against one, before and after the runs) and whether the two wrote the same files (JSON without timing
fields, fig9.md without its s/trial column, everything else byte for byte). Then the per-piece overhead,
two ways: the CPU seconds the cluster run spent beyond the one-process run, per piece of the sweep (it
holds starting the workers, their imports, moving data and Dask's bookkeeping), and the round trip of an
empty piece on an embedded cluster of J workers against a call in this process. Without ``--trials`` and
``--folds`` the experiment is configs/fig9.yaml's (40 trials, 10 folds). Timings need a quiet machine: the
figures are only as good as the machine is idle.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def timed(argv: list[str], log: Path) -> dict[str, float]:
    """Run ``argv`` under /usr/bin/time; its wall, user and system seconds and peak memory (MB)."""
    report = log.with_suffix(".time")
    with log.open("w") as out:
        subprocess.run(["/usr/bin/time", "-o", str(report), "-f", "%e %U %S %M", *argv], stdout=out,
                       stderr=subprocess.STDOUT, check=True)
    wall, user, system, rss = report.read_text().split()[-4:]
    return {"wall": float(wall), "user": float(user), "sys": float(system), "rss_mb": float(rss) / 1024}


def empty_piece_seconds(jobs: int, n: int = 400) -> tuple[float, float, float]:
    """Seconds per empty piece on an embedded cluster of ``jobs`` workers and in this process, and the
    seconds the cluster took to start."""
    from predictors.sweep import Piece, Sweep

    pieces = [Piece(f"abs {i}", abs, (i,)) for i in range(n)]
    start = time.perf_counter()
    Sweep(jobs=1).run(pieces)
    here = (time.perf_counter() - start) / n
    with Sweep(jobs=jobs) as sweep:
        start = time.perf_counter()
        sweep.run(pieces[:2])  # starts the cluster
        started = time.perf_counter() - start
        start = time.perf_counter()
        sweep.run(pieces)
        there = (time.perf_counter() - start) / n
    return there, here, started


def _spin(n: int) -> float:
    """A fixed pure-Python CPU load (no memory traffic to speak of); its wall seconds."""
    start = time.perf_counter()
    total = 0
    for i in range(n):
        total += i * i
    return time.perf_counter() - start


def machine_scaling(jobs: int, n: int = 10_000_000, repeats: int = 3) -> float:
    """How much faster ``jobs`` processes get ``jobs`` copies of a fixed CPU load done than one process, one
    after another (medians of ``repeats`` alternating runs): the ceiling of any sweep's speed-up on this
    machine (a VM's cores may share a host core, or be lent elsewhere, so it need not be ``jobs``)."""
    import multiprocessing
    import statistics

    alone, together = [], []
    with multiprocessing.get_context("spawn").Pool(jobs) as pool:
        pool.map(_spin, [1000] * jobs)  # the workers start before the timing
        for _ in range(repeats):
            alone.append(pool.apply(_spin, (n,)))
            start = time.perf_counter()
            pool.map(_spin, [n] * jobs, chunksize=1)
            together.append(time.perf_counter() - start)
    return jobs * statistics.median(alone) / statistics.median(together)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2, help="worker processes of the second run (default: 2)")
    parser.add_argument("--trials", type=int, default=None, help="fewer trials, to try the script (default: 40)")
    parser.add_argument("--folds", type=int, default=None, help="fewer folds, to try the script (default: 10)")
    parser.add_argument("--out", default=None, help="where the runs go (default: a temporary directory, removed)")
    args = parser.parse_args()
    from predictors.sweep import comparable_outputs
    from pushtrack.experiments.fig9 import count_pieces, load_fig9_config

    cfg = load_fig9_config(objects=["box"], trials=args.trials, folds=args.folds)
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    out.mkdir(parents=True, exist_ok=True)
    pushtrack = [sys.executable, "-m", "pushtrack.cli", "experiment", "fig9", "--objects", "box"]
    pushtrack += [f"--{k}={v}" for k, v in (("trials", args.trials), ("folds", args.folds)) if v is not None]
    runs = {}
    ceiling = [machine_scaling(args.jobs)]
    try:
        for jobs in (1, args.jobs):
            shutil.rmtree(out / f"jobs{jobs}", ignore_errors=True)
            print(f"running --jobs {jobs} ...", file=sys.stderr, flush=True)
            runs[jobs] = timed(pushtrack + ["--jobs", str(jobs), "--out", str(out / f"jobs{jobs}")],
                               out / f"jobs{jobs}.log")
        same = comparable_outputs(out / "jobs1") == comparable_outputs(out / f"jobs{args.jobs}")
        there, here, started = empty_piece_seconds(args.jobs)
        ceiling.append(machine_scaling(args.jobs))
    finally:
        if not args.out:
            shutil.rmtree(out, ignore_errors=True)
    n = count_pieces(cfg)
    print(f"experiment fig9, box: {cfg.trials} trials, {cfg.folds} folds, {n} pieces")
    print(f"{'':<10} {'wall [s]':>9} {'user [s]':>9} {'sys [s]':>8} {'peak RSS [MB]':>14}")
    for jobs, r in runs.items():
        print(f"--jobs {jobs:<3} {r['wall']:>9.1f} {r['user']:>9.1f} {r['sys']:>8.1f} {r['rss_mb']:>14.0f}")
    one, many = runs[1], runs[args.jobs]
    print(f"speed-up {one['wall'] / many['wall']:.2f}x (wall, --jobs 1 / --jobs {args.jobs});"
          f" files identical: {'yes' if same else 'NO'}")
    print(f"the machine's own scaling: {args.jobs} processes do {args.jobs} copies of a fixed CPU load"
          f" {ceiling[0]:.2f}x / {ceiling[1]:.2f}x as fast as one does them in turn (before / after the runs):"
          " the ceiling of any speed-up here")
    print("(peak RSS is the client process's: /usr/bin/time does not count the workers)")
    extra = (many["user"] + many["sys"]) - (one["user"] + one["sys"])
    # the embedded cluster's workers are the client's child processes, reaped when it closes the cluster, so
    # /usr/bin/time's user and system seconds include theirs
    print(f"per-piece overhead: {1000 * extra / n:.0f} ms of CPU per piece beyond --jobs 1 ({extra:.1f} s in all,"
          f" the workers' start included)")
    print(f"an empty piece: {1000 * there:.1f} ms on a {args.jobs}-worker local cluster, {1e6 * here:.1f} us in"
          f" this process; the cluster started in {started:.1f} s")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
