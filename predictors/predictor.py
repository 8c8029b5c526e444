"""The predictor interface: every open-loop predictor (physics, engine, static, poe) looks like this."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from predictors.formats.trial import Trial


@dataclass
class Prediction:
    """An open-loop prediction of one trial.

    Attributes:
        T_world_object: array, shape (T+1, 4, 4), the most likely trajectory; row 0 is the initial pose.
        samples: array, shape (K, T+1, 4, 4), trajectories drawn from the predictor's distribution, or
            None when none were asked for (or the predictor gives a single guess).
    """

    T_world_object: np.ndarray
    samples: np.ndarray | None = None


@dataclass
class RolloutStep:
    """One step of a rollout, handed to ``predict(on_step=...)`` while the predictor runs (the live viewer's hook).

    A predictor reports its most likely trajectory step by step, and its samples step by step too: all K at
    once at each step (``physics``) or one sample's whole trajectory after another (``poe``). The arrays are
    valid during the call: copy what you keep.

    Attributes:
        step: the step k (1..T) just predicted.
        T_world_object: array, shape (4, 4), the most likely trajectory at step k, or None in a report of samples.
        samples: array, shape (M, 4, 4), the samples ``sample_index`` at step k, or None.
        sample_index: array, shape (M,), int, which of the K samples these are, or None.
    """

    step: int
    T_world_object: np.ndarray | None = None
    samples: np.ndarray | None = None
    sample_index: np.ndarray | None = None


OnStep = Callable[[RolloutStep], None]


def report_trajectory(on_step: OnStep | None, T_world_object: np.ndarray) -> None:
    """Report a trajectory computed all at once, step by step (for the predictors that give one guess).

    Args:
        on_step: the callback, or None (nothing to do).
        T_world_object: array, shape (T+1, 4, 4).
    """
    for k in range(1, len(T_world_object) if on_step is not None else 0):
        on_step(RolloutStep(k, T_world_object=T_world_object[k]))


def report_copies(on_step: OnStep | None, T_world_object: np.ndarray, samples: int) -> None:
    """Report K samples that are all copies of one trajectory, step by step (one guess has no spread).

    Args:
        on_step: the callback, or None (nothing to do).
        T_world_object: array, shape (T+1, 4, 4).
        samples: K (0: nothing to report).
    """
    index = np.arange(samples)
    for k in range(1, len(T_world_object) if on_step is not None and samples > 0 else 0):
        on_step(RolloutStep(k, samples=np.broadcast_to(T_world_object[k], (samples, 4, 4)), sample_index=index))


@runtime_checkable
class Predictor(Protocol):
    """Predicts a trial's object trajectory from its initial pose and finger motion only."""

    name: str

    def predict(self, trial: Trial, *, rng: np.random.Generator, samples: int = 0,
                on_step: OnStep | None = None) -> Prediction:
        """Predict all T steps of ``trial`` open loop.

        Args:
            trial: the trial (only meta, mesh, finger and the initial pose may be used).
            rng: the random generator.
            samples: how many trajectories to draw from the distribution (0: none).
            on_step: called with a :class:`RolloutStep` as each step is predicted (it must not draw from ``rng``).
        """
        ...


class StaticPredictor:
    """The ``static`` baseline: the object never moves."""

    name = "static"

    def predict(self, trial: Trial, *, rng: np.random.Generator, samples: int = 0,
                on_step: OnStep | None = None) -> Prediction:
        T = np.repeat(trial.T_world_object_initial[None], trial.steps + 1, axis=0)
        report_trajectory(on_step, T)
        report_copies(on_step, T, samples)
        return Prediction(T, np.repeat(T[None], samples, axis=0) if samples > 0 else None)
