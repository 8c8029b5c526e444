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


def test_endpoint_scoring_is_eq_24_at_the_last_step_and_has_no_e_av():
    from predictors.metrics import score_endpoints

    p = metric_points(BOX)
    truth, pred = straight_line(11, 0.002), straight_line(11, 0.001)
    full = score_trial(pred, truth, p)
    ends = score_endpoints(pred[-1], truth[0], truth[-1], p)
    assert ends.E_av is None and ends.endpoint_only and ends.moved and ends.steps_used == 0
    assert ends.E_f == pytest.approx(full.E_f) == pytest.approx(0.5)
    assert ends.final_position_error == pytest.approx(full.final_position_error) == pytest.approx(0.01)
    unmoved = score_endpoints(truth[0], truth[0], straight_line(2, 0.0005)[-1], p)  # 0.5 mm: not scored
    assert unmoved.E_f is None and not unmoved.moved and unmoved.final_position_error == pytest.approx(0.0005)


def test_final_yaw_error_wraps():
    from predictors.metrics import final_errors

    def yawed(deg: float) -> np.ndarray:
        a = np.radians(deg)
        return transform_from_rotation_translation(np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0],
                                                             [0, 0, 1]]), np.zeros(3))

    assert np.degrees(final_errors(yawed(179.0), yawed(-179.0))[1]) == pytest.approx(2.0)
    assert np.degrees(final_errors(yawed(10.0), yawed(-20.0))[1]) == pytest.approx(30.0)


def test_set_means_of_final_errors_and_endpoint_trials():
    from predictors.metrics import TrialScore

    s = score_set([TrialScore(0.5, 0.4, 10, True, 0.002, 0.1), TrialScore(None, 0.2, 0, True, 0.004, 0.3, True),
                   TrialScore(None, None, 0, False, 0.0003, 0.0, True)])
    assert s.E_av == pytest.approx(0.5) and s.E_f == pytest.approx(0.3)
    assert (s.n_trials, s.n_scored, s.n_unmoved, s.n_endpoint_only) == (3, 2, 1, 2)
    assert s.final_position_error == pytest.approx(0.0021) and s.final_yaw_error == pytest.approx(0.4 / 3)
