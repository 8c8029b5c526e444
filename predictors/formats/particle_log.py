"""The tracker's particle log (``pushtrack track --particles-log P.npz``), read by ``pushtrack view``.

An .npz without pickles, compressed, with three arrays, one entry per frame k = 0..T:

- ``T_world_object``: array, shape (T+1, N, 4, 4), float: particle i's object pose in the world at frame k,
  before resampling (the particles the frame's estimate was computed from);
- ``weights``: array, shape (T+1, N), float: their normalised weights (non-negative, each row sums to 1);
- ``t``: array, shape (T+1,), seconds: the trial's time stamps.

Frame 0 holds the initial particles. A track made without observing (``--no-observe``) logs one particle per
frame, the filter's mean, with weight 1.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from predictors.errors import BadInput
from predictors.io import atomic_savez, read_npz

KEYS = ("T_world_object", "weights", "t")
WEIGHT_SUM_TOLERANCE = 1e-6  # float64 normalisation of a few thousand weights is off by ~1e-15


@dataclass(frozen=True)
class ParticleLog:
    """Every frame's particles and weights.

    Attributes:
        T_world_object: array, shape (T+1, N, 4, 4).
        weights: array, shape (T+1, N), rows summing to 1.
        t: array, shape (T+1,), seconds.
    """

    T_world_object: np.ndarray
    weights: np.ndarray
    t: np.ndarray

    @property
    def p_world_particles(self) -> np.ndarray:
        """The particles' object origins in the world: array, shape (T+1, N, 3)."""
        return self.T_world_object[:, :, :3, 3]


def _problem(T_world_object: np.ndarray, weights: np.ndarray, t: np.ndarray) -> str | None:
    """What is wrong with a log's arrays, or None: the writer and the reader hold files to the same rule."""
    arrays = {"T_world_object": T_world_object, "weights": weights, "t": t}
    for name, a in arrays.items():
        if not np.issubdtype(a.dtype, np.number):
            return f"'{name}' must be numbers, got {a.dtype}"
    if T_world_object.ndim != 4 or T_world_object.shape[2:] != (4, 4) or 0 in T_world_object.shape:
        return f"'T_world_object' must have shape (T+1, N, 4, 4), got {T_world_object.shape}"
    if weights.shape != T_world_object.shape[:2]:
        return f"'weights' must have shape {T_world_object.shape[:2]} (T+1, N), got {weights.shape}"
    if t.shape != T_world_object.shape[:1]:
        return f"'t' must have shape ({len(T_world_object)},) (one time per frame), got {t.shape}"
    for name, a in arrays.items():
        if not np.all(np.isfinite(a)):
            return f"'{name}' holds NaN or infinite values"
    if np.any(weights < 0) or np.any(np.abs(weights.sum(axis=1) - 1.0) > WEIGHT_SUM_TOLERANCE):
        return "'weights' must be non-negative and sum to 1 in every frame"
    if np.any(np.diff(t) <= 0):
        return "'t' must increase"
    return None


def write_particle_log(path: str | os.PathLike, log: ParticleLog) -> None:
    """Write a particle log atomically.

    Raises:
        ValueError: arrays of inconsistent shapes, non-finite values, or weights that are not normalised.
    """
    arrays = [np.asarray(getattr(log, key)) for key in KEYS]
    problem = _problem(*arrays)
    if problem is not None:
        raise ValueError(f"refusing to write a particle log: {problem}")
    atomic_savez(path, **dict(zip(KEYS, arrays)))


def read_particle_log(path: str | os.PathLike, *, t: np.ndarray | None = None) -> ParticleLog:
    """Read a particle log.

    Args:
        path: the file.
        t: array, shape (T+1,): the trial's time stamps, which the log's must be; None accepts any.

    Returns:
        The log, its arrays as float.

    Raises:
        BadInput: the file is missing or not a pickle-free .npz, lacks one of the three arrays, has arrays of
            inconsistent shapes, non-finite values or unnormalised weights, or is for another trial.
    """
    data = read_npz(path, what="particle log")
    missing = [key for key in KEYS if key not in data]
    if missing:
        raise BadInput(path, f"a particle log needs the arrays {', '.join(KEYS)}; missing {', '.join(missing)}"
                             f" (found: {', '.join(data) or 'nothing'})")
    problem = _problem(*(data[key] for key in KEYS))
    if problem is not None:
        raise BadInput(path, problem)
    log = ParticleLog(*(data[key].astype(float) for key in KEYS))
    if t is not None:
        t = np.asarray(t, dtype=float)
        if len(log.t) != len(t):
            raise BadInput(path, f"has {len(log.t)} frames but the trial has {len(t)} (steps + 1); is it for this trial?")
        if not np.allclose(log.t, t, rtol=0.0, atol=1e-6):
            raise BadInput(path, "its time stamps 't' are not the trial's; is it for this trial?")
    return log
