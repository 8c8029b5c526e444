"""Preload for the nanny of a ``dask worker`` that runs pushtrack's pieces (docs/cluster.md).

    dask worker tcp://HOST:8786 --nworkers 2 --nthreads 1 --preload-nanny predictors.sweep_nanny

Imported by the nanny before it reads its configuration, this module sets ``predictors.sweep.WORKER_CONFIG``,
which the nanny hands on to the workers it starts; the embedded cluster sets the same. Two
of Dask's defaults cost pushtrack's pieces time:

- the nanny starts its workers with ``MALLOC_TRIM_THRESHOLD_=65536``, which turns off glibc's adaptive
  malloc thresholds: every large numpy temporary is then mapped and unmapped again, and a training or a
  prediction took 3.1x as long (train on 5 box trials: 11.1 s plain, 34.5 s with it, 10 s of it system
  time);
- a worker samples its threads' stacks every 10 ms for the dashboard's profile, checks its memory every
  100 ms and the event loop every 20 ms: an idle two-worker embedded cluster spent 10.8 s of CPU a minute
  on this (18 % of a core, taken from the pieces), 1.2 s with these settings.
"""

from __future__ import annotations

import dask

from predictors.sweep import WORKER_CONFIG

dask.config.set(WORKER_CONFIG)
