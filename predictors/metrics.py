"""The paper's performance measures (section IV-B, eq. 21-24) and k-fold splitting.

N = 1000 points are drawn once, with a fixed seed, uniformly inside the object's volume and attached to
it. Steps whose range R_t is below 1 mm are left out of the average (E_t / R_t is meaningless there);
a trial whose object never moves 1 mm is left out of E_av and E_f and counted separately.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from predictors.physics.particles import sample_volume

N_POINTS = 1000
POINTS_SEED = 20240521
MIN_RANGE = 0.001  # metres


def metric_points(mesh: trimesh.Trimesh, *, n: int = N_POINTS, seed: int = POINTS_SEED) -> np.ndarray:
    """The evaluation points, drawn with a fixed seed uniformly inside the mesh, array, shape (n, 3)."""
    return sample_volume(mesh, n, rng=np.random.default_rng(seed))


def _points(T: np.ndarray, p_object: np.ndarray) -> np.ndarray:
    return np.matmul(p_object, np.swapaxes(T[..., :3, :3], -1, -2)) + T[..., None, :3, 3]


def errors_and_ranges(T_pred: np.ndarray, T_true: np.ndarray, p_object: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """E_t (eq. 21) and R_t (eq. 22) at every step.

    Args:
        T_pred: array, shape (T+1, 4, 4), predicted poses.
        T_true: array, shape (T+1, 4, 4), ground truth.
        p_object: array, shape (N, 3), points in the object frame.

    Returns:
        E: array, shape (T+1,). R: array, shape (T+1,).
    """
    p_pred, p_true = _points(T_pred, p_object), _points(T_true, p_object)
    E = np.linalg.norm(p_pred - p_true, axis=-1).mean(axis=-1)
    R = np.linalg.norm(p_true - p_true[:1], axis=-1).mean(axis=-1)
    return E, R


@dataclass
class TrialScore:
    """One trial's normalised errors.

    Attributes:
        E_av: mean of E_t / R_t over the steps t = 1..T with R_t ≥ 1 mm (eq. 23's inner sum), or None.
        E_f: E_T / R_T (eq. 24's summand), or None when R_T < 1 mm.
        steps_used: how many steps entered E_av.
        moved: whether the object ever moved 1 mm (R_t ≥ 1 mm at some step).
    """

    E_av: float | None
    E_f: float | None
    steps_used: int
    moved: bool


def score_trial(T_pred: np.ndarray, T_true: np.ndarray, p_object: np.ndarray, *,
                min_range: float = MIN_RANGE) -> TrialScore:
    """Eq. 23 and 24 for one trial.

    Args:
        T_pred: array, shape (T+1, 4, 4).
        T_true: array, shape (T+1, 4, 4).
        p_object: array, shape (N, 3).

    Returns:
        The trial's score; E_av and E_f are None when the object never moved ``min_range``.
    """
    if T_pred.shape != T_true.shape:
        raise ValueError(f"prediction has shape {T_pred.shape}, ground truth {T_true.shape}")
    E, R = errors_and_ranges(T_pred, T_true, p_object)
    used = R[1:] >= min_range
    if not used.any():
        return TrialScore(None, None, 0, False)
    E_av = float(np.mean(E[1:][used] / R[1:][used]))
    E_f = float(E[-1] / R[-1]) if R[-1] >= min_range else None
    return TrialScore(E_av, E_f, int(used.sum()), True)


@dataclass
class SetScore:
    """Eq. 23 and 24 over a set: the means over the trials that moved."""

    E_av: float | None
    E_f: float | None
    n_trials: int
    n_scored: int
    n_unmoved: int


def score_set(scores: list[TrialScore]) -> SetScore:
    """Average trial scores (eq. 23, 24); trials whose object never moved 1 mm are counted, not averaged."""
    av = [s.E_av for s in scores if s.E_av is not None]
    f = [s.E_f for s in scores if s.E_f is not None]
    return SetScore(E_av=float(np.mean(av)) if av else None, E_f=float(np.mean(f)) if f else None,
                    n_trials=len(scores), n_scored=len(av), n_unmoved=sum(not s.moved for s in scores))


def kfold_indices(n: int, k: int, *, rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray]]:
    """Random k-fold partition (section IV-B: 10-fold cross-validation).

    Args:
        n: how many trials.
        k: how many folds (2 ≤ k ≤ n).
        rng: the random generator.

    Returns:
        k pairs (train, test) of index arrays; the test sets partition range(n), sizes differ by ≤ 1.
    """
    if not 2 <= k <= n:
        raise ValueError(f"need 2 <= k <= n, got k={k}, n={n}")
    order = rng.permutation(n)
    folds = np.array_split(order, k)
    return [(np.sort(np.concatenate([folds[j] for j in range(k) if j != i])), np.sort(folds[i])) for i in range(k)]
