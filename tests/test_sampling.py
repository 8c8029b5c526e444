"""Log-space weights and the sampling–importance–resampling step (predictors/sampling.py)."""

from __future__ import annotations

import numpy as np
from scipy import special, stats

from predictors.sampling import importance_resample, log_mixture, logsumexp, mixture_candidates, sample_rows


def test_logsumexp_matches_scipy_and_survives_minus_infinity():
    rng = np.random.default_rng(0)
    a = rng.normal(scale=50.0, size=(4, 7))
    np.testing.assert_allclose(logsumexp(a, axis=1), special.logsumexp(a, axis=1), rtol=1e-12)
    np.testing.assert_allclose(logsumexp(a, axis=0, keepdims=True), special.logsumexp(a, axis=0, keepdims=True),
                               rtol=1e-12)
    with np.errstate(divide="ignore"):  # log(0): the answer is −inf, as it should be
        assert logsumexp(np.full(3, -np.inf)) == -np.inf


def test_the_mixture_density_is_the_gaussian_mixture_up_to_a_constant():
    rng = np.random.default_rng(1)
    centres = rng.normal(size=(3, 2, 4))
    sigma = np.array([0.5, 1.0, 2.0, 0.1])
    weights = np.array([0.3, 0.7])
    x = mixture_candidates(centres, sigma, rng.integers(0, 2, size=(3, 5)), rng=rng)
    ours = log_mixture(x, centres, sigma, weights)
    exact = np.log(sum(w * stats.multivariate_normal(mean=None, cov=np.diag(sigma**2)).pdf(x - centres[:, None, c])
                       for c, w in enumerate(weights)))
    offset = exact - ours
    np.testing.assert_allclose(offset, offset.flat[0], atol=1e-9)


def test_importance_resampling_draws_from_the_target():
    """A wide proposal N(0, 1), a narrow target N(0.3, 0.2²): the kept candidates follow the target."""
    rng = np.random.default_rng(2)
    n, k = 4000, 64
    centres = np.zeros((n, 1, 1))
    x = mixture_candidates(centres, np.ones(1), np.zeros((n, k), dtype=int), rng=rng)
    log_g = log_mixture(x, centres, np.ones(1), np.ones(1))
    log_p = -0.5 * ((x[..., 0] - 0.3) / 0.2) ** 2
    kept = importance_resample(x, log_p, log_g, rng=rng)[:, 0]
    assert abs(kept.mean() - 0.3) < 0.02 and abs(kept.std() - 0.2) < 0.02, (kept.mean(), kept.std())


def test_a_row_without_a_finite_weight_draws_uniformly_and_an_infinite_one_is_never_kept():
    rng = np.random.default_rng(3)
    log_w = np.tile([-np.inf, -np.inf, -np.inf, -np.inf], (2000, 1))
    counts = np.bincount(sample_rows(log_w, rng), minlength=4)
    assert np.all(np.abs(counts / 2000 - 0.25) < 0.04), counts
    x = np.arange(3.0)[None, :, None].repeat(500, axis=0)
    kept = importance_resample(x, np.array([[0.0, np.nan, -np.inf]] * 500), np.zeros((500, 3)), rng=rng)
    np.testing.assert_array_equal(kept, 0.0)
