"""``--jobs`` and ``--scheduler``: where a command's sweep of pieces runs (predictors.sweep, docs/cluster.md)."""

from __future__ import annotations

import argparse

from predictors.sweep import SCHEDULER_ENV, Sweep


def add_sweep_options(p: argparse.ArgumentParser) -> None:
    """``--jobs N`` (a local cluster of N worker processes) and ``--scheduler ADDRESS`` (an existing cluster)."""
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="worker processes of a local Dask cluster (default: one per core); 1 runs everything in"
                        " this process. The files written do not depend on it")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help=f"run the pieces on an existing Dask cluster, e.g. tcp://HOST:8786 (default: ${SCHEDULER_ENV}"
                        " when set); its workers need pushtrack installed, not this machine's files")


def open_sweep(args: argparse.Namespace) -> Sweep:
    """The :class:`~predictors.sweep.Sweep` the options ask for (use it as a context manager)."""
    return Sweep(jobs=args.jobs, scheduler=args.scheduler)
