"""``<prediction>.samples.npz``: trajectories drawn from a predictor's distribution (``pushtrack predict --samples K``).

One array, ``poses``: array, shape (K, T+1, 4, 4), float, sample k's object pose at step t in the world frame
(row 0 of every sample is the initial pose). Written beside the prediction P.txt as P.samples.npz
(:func:`samples_path`), compressed, without pickles.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from predictors.errors import BadInput
from predictors.io import atomic_savez, read_npz


def samples_path(prediction: str | os.PathLike) -> Path:
    """Where the samples of a prediction go: P.txt → P.samples.npz (P → P.samples.npz without a suffix)."""
    prediction = Path(prediction)
    stem = prediction.stem if prediction.suffix else prediction.name
    return prediction.with_name(stem + ".samples.npz")


def _problem(poses: np.ndarray, n: int | None) -> str | None:
    """What is wrong with a ``poses`` array, or None: the writer and the reader hold files to the same rule."""
    if (poses.ndim != 4 or poses.shape[2:] != (4, 4) or len(poses) == 0 or (n is not None and poses.shape[1] != n)
            or not np.issubdtype(poses.dtype, np.number)):
        trial = "" if n is None else " for this trial"
        return f"'poses' must have shape (K, {'T+1' if n is None else n}, 4, 4){trial}, got {poses.shape}"
    if not np.all(np.isfinite(poses)):
        return "'poses' holds NaN or infinite values"
    return None


def write_samples(path: str | os.PathLike, T_world_samples: np.ndarray) -> None:
    """Write sampled trajectories atomically.

    Args:
        path: the file (usually :func:`samples_path` of the prediction).
        T_world_samples: array, shape (K, T+1, 4, 4), K >= 1.

    Raises:
        ValueError: the array has another shape or holds NaN or infinite values (a caller's bug).
    """
    problem = _problem(np.asarray(T_world_samples), None)
    if problem is not None:
        raise ValueError(f"refusing to write samples: {problem}")
    atomic_savez(path, poses=T_world_samples)


def read_samples(path: str | os.PathLike, *, n: int | None = None) -> np.ndarray:
    """Read sampled trajectories.

    Args:
        path: the file.
        n: the number of poses each sample must have (the trial's steps + 1), or None for any.

    Returns:
        array, shape (K, T+1, 4, 4), float.

    Raises:
        BadInput: the file is missing or not a pickle-free .npz, has no ``poses``, or ``poses`` has the wrong
            shape (for the trial, given ``n``) or holds NaN or infinite values.
    """
    data = read_npz(path, what="samples file")
    if "poses" not in data:
        raise BadInput(path, f"has no 'poses' array (found: {', '.join(data) or 'nothing'})")
    problem = _problem(data["poses"], n)
    if problem is not None:
        raise BadInput(path, problem)
    return data["poses"].astype(float)
