"""The paper's performance measures (section IV-B, eq. 21-24) and k-fold splitting.

N = 1000 points are drawn once, with a fixed seed, uniformly inside the object's volume and attached to
it. Steps whose range R_t is below 1 mm are left out of the average (E_t / R_t is meaningless there);
a trial whose object never moves 1 mm is left out of E_av and E_f and counted separately.

A trial whose ground truth is known at its first and last step only (a real log, docs/import.md) has no
E_av: eq. 23 averages over every step, and an interpolated trajectory would score the interpolation. Such a
trial scores E_f (eq. 24) and the final errors of the object frame's origin and of its yaw
(:func:`score_endpoints`); so does every other trial, for comparison with the planar-pushing literature.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from predictors.physics.particles import sample_volume
from predictors.se3 import turn_about_vertical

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
        E_av: mean of E_t / R_t over the steps t = 1..T with R_t ≥ 1 mm (eq. 23's inner sum), or None (also
            when the ground truth is known at the endpoints only).
        E_f: E_T / R_T (eq. 24's summand), or None when R_T < 1 mm.
        steps_used: how many steps entered E_av.
        moved: whether the object ever moved 1 mm (R_t ≥ 1 mm at some known step).
        final_position_error: metres between the predicted and the true object frame's origin at step T.
        final_yaw_error: radians, the absolute difference of their turns about the vertical at step T.
        endpoint_only: the ground truth was known at the first and last step only (no E_av).
    """

    E_av: float | None
    E_f: float | None
    steps_used: int
    moved: bool
    final_position_error: float | None = None
    final_yaw_error: float | None = None
    endpoint_only: bool = False


def final_errors(T_pred: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    """Position error of the object frame's origin (m) and absolute yaw error (rad, in [0, π]) of one pose.

    Args:
        T_pred: array, shape (4, 4).
        T_true: array, shape (4, 4).
    """
    position = float(np.linalg.norm(T_pred[:3, 3] - T_true[:3, 3]))
    turn = turn_about_vertical(T_pred[:3, :3]) - turn_about_vertical(T_true[:3, :3])
    return position, float(abs(np.angle(np.exp(1j * turn))))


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
    final = final_errors(T_pred[-1], T_true[-1])
    used = R[1:] >= min_range
    if not used.any():
        return TrialScore(None, None, 0, False, *final)
    E_av = float(np.mean(E[1:][used] / R[1:][used]))
    E_f = float(E[-1] / R[-1]) if R[-1] >= min_range else None
    return TrialScore(E_av, E_f, int(used.sum()), True, *final)


def score_endpoints(T_pred_final: np.ndarray, T_true_initial: np.ndarray, T_true_final: np.ndarray,
                    p_object: np.ndarray, *, min_range: float = MIN_RANGE) -> TrialScore:
    """Eq. 24 and the final errors of a trial whose ground truth is known at steps 0 and T only.

    E_av (eq. 23) needs every step and is not scored (None); ``moved`` is R_T ≥ ``min_range``.

    Args:
        T_pred_final: array, shape (4, 4), the prediction at step T.
        T_true_initial: array, shape (4, 4).
        T_true_final: array, shape (4, 4).
        p_object: array, shape (N, 3).
    """
    E, R = errors_and_ranges(np.stack([T_true_initial, T_pred_final]), np.stack([T_true_initial, T_true_final]),
                             p_object)
    moved = bool(R[-1] >= min_range)
    E_f = float(E[-1] / R[-1]) if moved else None
    return TrialScore(None, E_f, 0, moved, *final_errors(T_pred_final, T_true_final), endpoint_only=True)


@dataclass
class SetScore:
    """Eq. 23 and 24 over a set: the means over the trials that moved (E_av over those with every step
    known); the final errors' means over every trial."""

    E_av: float | None
    E_f: float | None
    n_trials: int
    n_scored: int
    n_unmoved: int
    final_position_error: float | None = None
    final_yaw_error: float | None = None
    n_endpoint_only: int = 0


def _mean(values: list) -> float | None:
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None


def score_set(scores: list[TrialScore]) -> SetScore:
    """Average trial scores (eq. 23, 24); trials whose object never moved 1 mm are counted, not averaged."""
    return SetScore(E_av=_mean([s.E_av for s in scores]), E_f=_mean([s.E_f for s in scores]),
                    n_trials=len(scores), n_scored=sum(s.moved for s in scores),
                    n_unmoved=sum(not s.moved for s in scores),
                    final_position_error=_mean([s.final_position_error for s in scores]),
                    final_yaw_error=_mean([s.final_yaw_error for s in scores]),
                    n_endpoint_only=sum(s.endpoint_only for s in scores))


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
