"""The paper's metrics (eq. 21-24) and k-fold splitting."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from predictors.metrics import (errors_and_ranges, kfold_indices, metric_points, score_set, score_trial)
from predictors.se3 import transform_from_rotation_translation

BOX = trimesh.creation.box(extents=(0.10, 0.07, 0.05))


def straight_line(n: int, step: float) -> np.ndarray:
    return transform_from_rotation_translation(np.eye(3), np.outer(np.arange(n), [step, 0.0, 0.0]))


def test_points_are_fixed_and_inside():
    a, b = metric_points(BOX), metric_points(BOX)
    assert a.shape == (1000, 3)
    np.testing.assert_array_equal(a, b)
    assert np.all(np.abs(a) <= np.array([0.05, 0.035, 0.025]))


def test_errors_and_ranges_of_a_translation():
    p = metric_points(BOX)
    truth = straight_line(11, 0.002)
    pred = straight_line(11, 0.001)
    E, R = errors_and_ranges(pred, truth, p)
    np.testing.assert_allclose(R, 0.002 * np.arange(11), atol=1e-12)  # eq. 22
    np.testing.assert_allclose(E, 0.001 * np.arange(11), atol=1e-12)  # eq. 21
    score = score_trial(pred, truth, p)
    assert score.E_av == pytest.approx(0.5) and score.E_f == pytest.approx(0.5)
    assert score.steps_used == 10


def test_static_scores_one_and_perfect_scores_zero():
    p = metric_points(BOX)
    truth = straight_line(20, 0.003)
    static = np.repeat(truth[:1], 20, axis=0)
    assert score_trial(static, truth, p).E_av == pytest.approx(1.0)
    assert score_trial(static, truth, p).E_f == pytest.approx(1.0)
    assert score_trial(truth, truth, p).E_av == pytest.approx(0.0, abs=1e-12)


def test_steps_below_1mm_are_left_out_and_unmoved_trials_counted():
    p = metric_points(BOX)
    # the object creeps 0.2 mm per step: R_t < 1 mm until step 5
    truth = straight_line(10, 0.0002)
    pred = np.repeat(truth[:1], 10, axis=0)
    score = score_trial(pred, truth, p)
    assert score.steps_used == 5  # steps 5..9 have R_t >= 1 mm
    unmoved = score_trial(pred[:4], truth[:4], p)
    assert not unmoved.moved and unmoved.E_av is None and unmoved.E_f is None
    total = score_set([score, unmoved])
    assert total.n_trials == 2 and total.n_scored == 1 and total.n_unmoved == 1
    assert total.E_av == pytest.approx(score.E_av)


def test_kfold_partitions(rng):
    folds = kfold_indices(23, 10, rng=rng)
    assert len(folds) == 10
    tests = np.concatenate([test for _, test in folds])
    np.testing.assert_array_equal(np.sort(tests), np.arange(23))
    for train, test in folds:
        assert not set(train) & set(test) and len(train) + len(test) == 23
        assert len(test) in (2, 3)
    with pytest.raises(ValueError, match="need 2 <= k <= n"):
        kfold_indices(3, 5, rng=rng)
