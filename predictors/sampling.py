"""Log-space weights and resampling: logsumexp, normalised log weights, the effective sample size,
systematic resampling, and the sampling–importance–resampling step that draws from a density known only up
to a constant (the Boltzmann density of eq. 18, and the tracker's transition density).
"""

from __future__ import annotations

import numpy as np


def logsumexp(a: np.ndarray, axis: int = -1, keepdims: bool = False) -> np.ndarray:
    """log Σ exp(a) along an axis (scipy's is several times slower on small arrays); −inf-safe.

    Args:
        a: array.
        axis: the axis summed over.
        keepdims: keep it, with length 1.

    Returns:
        array, a's shape without ``axis`` (or with it of length 1).
    """
    m = np.max(a, axis=axis, keepdims=True)
    m = np.where(np.isfinite(m), m, 0.0)
    out = np.log(np.sum(np.exp(a - m), axis=axis, keepdims=True)) + m
    return out if keepdims else np.squeeze(out, axis=axis)


def normalise_log_weights(log_weight: np.ndarray) -> tuple[np.ndarray, bool]:
    """Normalise log weights so that their exponentials sum to 1.

    Args:
        log_weight: array, shape (N,); NaN counts as −inf.

    Returns:
        array, shape (N,), and False when the weights were degenerate (no finite entry) and were reset to uniform.
    """
    lw = np.where(np.isnan(log_weight), -np.inf, np.asarray(log_weight, dtype=float))
    m = lw.max()
    if not np.isfinite(m):
        return np.full(len(lw), -np.log(len(lw))), False
    lw = lw - m
    return lw - logsumexp(lw), True


def effective_sample_size(log_weight: np.ndarray) -> float:
    """1 / Σ w² of normalised weights (array, shape (N,), logs), in [1, N]."""
    w = np.exp(log_weight)
    return float(1.0 / np.sum(w * w))


def systematic_resample(weight: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Systematic resampling (the algorithm of ``filterpy.monte_carlo.systematic_resample``).

    Written here because filterpy's draws from numpy's global random state, which would make runs
    irreproducible for a given seed.

    Args:
        weight: array, shape (N,), summing to 1.
        rng: the random generator (one draw).

    Returns:
        array, shape (N,), int indices.
    """
    n = len(weight)
    positions = (rng.random() + np.arange(n)) / n
    cumulative = np.cumsum(weight)
    cumulative[-1] = 1.0  # guard against rounding
    return np.searchsorted(cumulative, positions, side="right").clip(0, n - 1)


def sample_rows(log_weight: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One column per row, drawn with probability ∝ exp(log_weight); uniform in rows with no finite entry.

    Args:
        log_weight: array, shape (N, K), unnormalised.
        rng: the random generator (one uniform draw per row).

    Returns:
        array, shape (N,), int column indices.
    """
    m = np.max(log_weight, axis=1, keepdims=True)
    m = np.where(np.isfinite(m), m, 0.0)
    p = np.exp(log_weight - m)
    p = np.where(np.isfinite(p), p, 0.0)
    total = p.sum(axis=1, keepdims=True)
    p = np.where(total > 0, p / np.where(total > 0, total, 1), 1.0 / log_weight.shape[1])
    u = rng.random((len(p), 1))
    return np.minimum((np.cumsum(p, axis=1) < u).sum(axis=1), log_weight.shape[1] - 1)


def mixture_candidates(centres: np.ndarray, sigma: np.ndarray, component: np.ndarray, *,
                       rng: np.random.Generator) -> np.ndarray:
    """Draws from per-row mixtures of diagonal Gaussians, each from the component it was assigned.

    Args:
        centres: array, shape (N, C, D), each row's component means.
        sigma: array, shape (D,), the components' common standard deviations.
        component: array, shape (N, K), int in [0, C): which component each of a row's K draws comes from.
        rng: the random generator (N K D normal draws).

    Returns:
        array, shape (N, K, D).
    """
    mean = np.take_along_axis(centres, component[..., None], axis=1)
    return mean + rng.normal(size=mean.shape) * sigma


def log_mixture(x: np.ndarray, centres: np.ndarray, sigma: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """log density of per-row mixtures of diagonal Gaussians, up to a constant common to all rows.

    Args:
        x: array, shape (N, K, D).
        centres: array, shape (N, C, D).
        sigma: array, shape (D,).
        weights: array, shape (C,), the components' weights; 1e-12 is added to each, so that a component of
            weight 0 keeps a finite log.

    Returns:
        array, shape (N, K).
    """
    d = (x[:, :, None, :] - centres[:, None, :, :]) / sigma  # (N, K, C, D)
    log_component = -0.5 * np.sum(d * d, axis=-1) + np.log(np.asarray(weights, dtype=float) + 1e-12)
    return logsumexp(log_component, axis=-1)


def importance_resample(candidates: np.ndarray, log_target: np.ndarray, log_proposal: np.ndarray, *,
                        rng: np.random.Generator) -> np.ndarray:
    """Sampling–importance–resampling: per row, keep one candidate drawn with probability ∝ p / g.

    With candidates drawn from a proposal g, the kept one approximates a draw from the density p
    normalised over the row; a candidate whose log p is not finite is never kept (unless none is finite,
    when the choice is uniform).

    Args:
        candidates: array, shape (N, K, D).
        log_target: array, shape (N, K), log p up to a constant per row.
        log_proposal: array, shape (N, K), log g up to a constant.
        rng: the random generator (one uniform draw per row).

    Returns:
        array, shape (N, D).
    """
    log_ratio = np.where(np.isfinite(log_target), log_target - log_proposal, -np.inf)
    choice = sample_rows(log_ratio, rng)
    return candidates[np.arange(len(candidates)), choice]
