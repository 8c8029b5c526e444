"""Preload for the nanny of a ``dask worker`` that runs pushtrack's pieces (docs/cluster.md).

    dask worker tcp://HOST:8786 --nworkers 2 --nthreads 1 --preload-nanny predictors.sweep_nanny

Dask's nanny starts its worker processes with ``MALLOC_TRIM_THRESHOLD_=65536``, which turns off glibc's
adaptive malloc thresholds: every large numpy temporary is then mapped and unmapped again, and a training
or a prediction took 3.1x as long (train on 5 box trials: 11.1 s plain, 34.5 s with it, 10 s of it system
time). Imported by the nanny before it reads its configuration, this module takes the variable out.
"""

from __future__ import annotations

import dask

# the key that makes the nanny leave the variable unset (distributed.nanny._get_env_variables skips None)
NO_MALLOC_TRIM = {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}

dask.config.set(NO_MALLOC_TRIM)
