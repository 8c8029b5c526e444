"""Open-loop rollout of the minimum-energy expert (section III-B): all T steps from the initial pose.

At each step t the most likely motion q* = argmin E(q) (eq. 12) moves the object from t to t+1, with the
finger at t+1 (finger.txt) as the obstacle. With ``samples=K`` it also draws K trajectories from the
Boltzmann density (eq. 18): each sample proposes motions around q* and around its own previous motion,
weighs them by exp(−E/kT) / proposal density (importance weights), and keeps one by resampling
(predictors/sampling.py).
"""

from __future__ import annotations

import numpy as np

from predictors.formats.trial import Trial
from predictors.physics import PhysicsConfig, PhysicsExpert, load_physics_config
from predictors.physics.config import check_fitted_object
from predictors.predictor import OnStep, Prediction, RolloutStep
from predictors.sampling import importance_resample, log_mixture, mixture_candidates


def rollout_most_likely(expert: PhysicsExpert, T_world_object_initial: np.ndarray, T_world_finger: np.ndarray,
                        *, rng: np.random.Generator, on_step: OnStep | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The most likely trajectory, step by step.

    Args:
        expert: the expert.
        T_world_object_initial: array, shape (4, 4).
        T_world_finger: array, shape (T+1, 4, 4).
        rng: the random generator.
        on_step: called with each step's :class:`~predictors.predictor.RolloutStep`.

    Returns:
        T_world_object: array, shape (T+1, 4, 4). q: array, shape (T, 6), the chosen motions.
    """
    n = len(T_world_finger)
    T = np.empty((n, 4, 4))
    T[0] = T_world_object_initial
    qs = np.zeros((n - 1, 6))
    q_prev = np.zeros(6)
    for t in range(n - 1):
        T_prev = T[t - 1] if t > 0 else T[0]
        q = expert.most_likely_motion(T[t], T_prev, T_world_finger[t + 1], rng=rng, q_start=q_prev,
                                      T_world_finger=T_world_finger[t])
        qs[t] = q
        T[t + 1] = expert.apply_motion(T[t], q)
        q_prev = q
        if on_step is not None:
            on_step(RolloutStep(t + 1, T_world_object=T[t + 1]))
    return T, qs


def rollout_samples(expert: PhysicsExpert, T_world_object_initial: np.ndarray, T_world_finger: np.ndarray,
                    q_most_likely: np.ndarray, *, samples: int, rng: np.random.Generator,
                    compiled: bool = False, on_step: OnStep | None = None) -> np.ndarray:
    """K trajectories drawn from the Boltzmann density by per-step importance resampling.

    Args:
        expert: the expert.
        T_world_object_initial: array, shape (4, 4).
        T_world_finger: array, shape (T+1, 4, 4).
        q_most_likely: array, shape (T, 6), the most likely trajectory's motions (proposal centres).
        samples: K.
        rng: the random generator.
        compiled: the energies by the compiled kernels (``solver: local``; the same to about 1e-10
            relative, several times faster: ``pushtrack fit``'s kT) rather than numpy.
        on_step: called with each step's :class:`~predictors.predictor.RolloutStep` (all K samples).

    Returns:
        array, shape (K, T+1, 4, 4).
    """
    cfg = expert.config.sampling
    n, K, M = len(T_world_finger), samples, cfg.proposals
    sigma = np.array([cfg.translation_sigma] * 3 + [cfg.rotation_sigma] * 3)
    out = np.empty((K, n, 4, 4))
    out[:, 0] = T_world_object_initial
    q_own = np.zeros((K, 6))
    for t in range(n - 1):
        T_now = out[:, t]
        T_prev = out[:, t - 1] if t > 0 else out[:, 0]
        # an equal mixture g around q* and around each sample's own last motion, both centres candidates too
        centres = np.stack([np.broadcast_to(q_most_likely[t], (K, 6)), q_own], axis=1)  # (K, 2, 6)
        Q = mixture_candidates(centres, sigma, rng.integers(0, 2, size=(K, M)), rng=rng)  # (K, M, 6)
        Q[:, 0] = q_most_likely[t]
        Q[:, 1] = q_own
        log_g = log_mixture(Q, centres, sigma, np.array([0.5, 0.5]))
        if compiled:
            log_p = -expert.local_solver().energies(T_now, T_prev, T_world_finger[t + 1], Q,
                                                    T_world_finger=T_world_finger[t]) / expert.config.kT
        else:
            log_p = expert.log_density(T_now, T_prev, T_world_finger[t + 1], Q, T_world_finger=T_world_finger[t])
        q = importance_resample(Q, log_p, log_g, rng=rng)
        out[:, t + 1] = expert.apply_motion(T_now, q)
        q_own = q
        if on_step is not None:
            on_step(RolloutStep(t + 1, samples=out[:, t + 1], sample_index=np.arange(K)))
    return out


class PhysicsPredictor:
    """The ``physics`` predictor: open-loop rollout of the minimum-energy expert.

    Args:
        config: the constants; configs/predictors/physics.yaml when None.
        n_particles: overrides the configured particle count.
    """

    name = "physics"

    def __init__(self, *, config: PhysicsConfig | None = None, n_particles: int | None = None) -> None:
        self.config = config if config is not None else load_physics_config()
        self.n_particles = n_particles

    def expert(self, trial: Trial, *, rng: np.random.Generator) -> PhysicsExpert:
        check_fitted_object(self.config, trial)
        return PhysicsExpert(trial.mesh, trial.finger, config=self.config, rng=rng, n_particles=self.n_particles)

    def predict(self, trial: Trial, *, rng: np.random.Generator, samples: int = 0,
                on_step: OnStep | None = None) -> Prediction:
        expert = self.expert(trial, rng=rng)
        T, qs = rollout_most_likely(expert, trial.T_world_object_initial, trial.T_world_finger, rng=rng,
                                    on_step=on_step)
        drawn = None
        if samples > 0:
            drawn = rollout_samples(expert, trial.T_world_object_initial, trial.T_world_finger, qs,
                                    samples=samples, rng=rng, on_step=on_step)
        return Prediction(T, drawn)
