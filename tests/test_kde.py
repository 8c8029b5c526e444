"""The conditional motion KDE against a known conditional density of rigid-body motions."""

import math

import numpy as np
import pytest

from predictors.kde import ConditionalMotionKDE, _log_quaternion_normaliser
from predictors.se3 import quaternions_from_rotvecs

SIGMA_P = 0.001  # metres: a per-step translation spread like a slow push's
SIGMA_R = 0.03   # radians


def _draw(rng, n):
    """Motions whose mean depends on a 2-D condition: p ~ N(A c, σ_p²), rotation vector ~ N(B c, σ_r²)."""
    c = rng.uniform(-1.0, 1.0, size=(n, 2))
    A = np.array([[0.003, 0.0], [0.001, 0.002], [0.0, 0.0]])
    B = np.array([[0.0, 0.0], [0.0, 0.0], [0.08, -0.04]])
    p = c @ A.T + rng.normal(scale=SIGMA_P, size=(n, 3))
    mean_r = c @ B.T
    r = mean_r + rng.normal(scale=SIGMA_R, size=(n, 3))
    return c, p, r, A, mean_r


def _true_log_density(c, p, r, A, mean_r):
    """log density w.r.t. Lebesgue(R³) × Haar probability measure on SO(3)."""
    log_p = (-0.5 * ((p - c @ A.T) ** 2).sum(-1) / SIGMA_P**2 - 1.5 * math.log(2 * math.pi * SIGMA_P**2))
    log_r = (-0.5 * ((r - mean_r) ** 2).sum(-1) / SIGMA_R**2 - 1.5 * math.log(2 * math.pi * SIGMA_R**2))
    theta = np.linalg.norm(r, axis=-1)
    # Haar probability density in rotation-vector coordinates: 2 (1 − cos θ) / (θ² 8π²)
    log_haar = np.log(2 * (1 - np.cos(theta)) / theta**2 / (8 * math.pi**2))
    return log_p + log_r - log_haar


def test_held_out_log_likelihood_within_5_percent_of_the_true_density():
    rng = np.random.default_rng(4)
    c, p, r, _, _ = _draw(rng, 3000)
    kde = ConditionalMotionKDE.fit(c, p, quaternions_from_rotvecs(r), rng=rng)
    c2, p2, r2, A, mean_r2 = _draw(np.random.default_rng(5), 500)
    learned = kde.log_density(c2, p2, quaternions_from_rotvecs(r2)).mean()
    true = _true_log_density(c2, p2, r2, A, mean_r2).mean()
    assert true > 10  # the test is about a peaked density, where log-likelihoods are large and positive
    assert abs(learned - true) <= 0.05 * abs(true), (learned, true, kde.bandwidths)


def test_a_density_that_ignores_the_condition_is_worse():
    """Sanity of the comparison: a KDE fitted to shuffled conditions scores clearly lower."""
    rng = np.random.default_rng(6)
    c, p, r, _, _ = _draw(rng, 2000)
    shuffled = ConditionalMotionKDE.fit(rng.permutation(c), p, quaternions_from_rotvecs(r), rng=rng)
    kde = ConditionalMotionKDE.fit(c, p, quaternions_from_rotvecs(r), rng=rng)
    c2, p2, r2, _, _ = _draw(np.random.default_rng(7), 300)
    q2 = quaternions_from_rotvecs(r2)
    assert kde.log_density(c2, p2, q2).mean() > shuffled.log_density(c2, p2, q2).mean() + 1.0


@pytest.mark.parametrize("ang", [3.0, 100.0, 5000.0])
def test_quaternion_kernel_normaliser_matches_monte_carlo(ang):
    rng = np.random.default_rng(8)
    q = rng.normal(size=(400000, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)  # uniform on S³ = Haar on SO(3)
    if ang > 1000:  # Monte Carlo is hopeless this peaked; check the small-angle Gaussian limit instead
        # (1/π) ∫ exp(−ang θ²/8) θ²/2 dθ over [0, ∞)
        expected = 1.5 * math.log(8 / ang) + 0.5 * math.log(math.pi) - math.log(8 * math.pi)
        assert _log_quaternion_normaliser(ang) == pytest.approx(expected, abs=0.01)
        return
    mc = np.mean(np.exp(-ang * (1 - np.abs(q[:, 3]))))
    assert math.exp(_log_quaternion_normaliser(ang)) == pytest.approx(mc, rel=0.03)


def test_sign_of_quaternions_does_not_matter():
    rng = np.random.default_rng(9)
    c, p, r, _, _ = _draw(rng, 300)
    q = quaternions_from_rotvecs(r)
    kde = ConditionalMotionKDE.fit(c, p, q, rng=rng)
    flipped = ConditionalMotionKDE(c, p, -q, kde.scale, kde.bandwidths)
    assert np.allclose(kde.log_density(c[:20], p[:20], q[:20]), flipped.log_density(c[:20], p[:20], -q[:20]))
