"""The predictor interface: every open-loop predictor (physics, engine, static, poe) looks like this."""

from __future__ import annotations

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


@runtime_checkable
class Predictor(Protocol):
    """Predicts a trial's object trajectory from its initial pose and finger motion only."""

    name: str

    def predict(self, trial: Trial, *, rng: np.random.Generator, samples: int = 0) -> Prediction:
        """Predict all T steps of ``trial`` open loop.

        Args:
            trial: the trial (only meta, mesh, finger and the initial pose may be used).
            rng: the random generator.
            samples: how many trajectories to draw from the distribution (0: none).
        """
        ...


class StaticPredictor:
    """The ``static`` baseline: the object never moves."""

    name = "static"

    def predict(self, trial: Trial, *, rng: np.random.Generator, samples: int = 0) -> Prediction:
        T = np.repeat(trial.T_world_object_initial[None], trial.steps + 1, axis=0)
        return Prediction(T, np.repeat(T[None], samples, axis=0) if samples > 0 else None)
