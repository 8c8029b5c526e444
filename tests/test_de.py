"""The one differential evolution (predictors/de.py): its first population, its search, its stopping rules."""

from __future__ import annotations

import numpy as np

from predictors.de import SpreadBelow, Stalled, initial_population, minimise, polish_axes, search_window

TARGET = np.array([0.002, -0.001, 0.0005, 0.01, -0.02, 0.03])
HALF = np.array([0.005] * 3 + [0.06] * 3)


def _bowl(X: np.ndarray) -> np.ndarray:
    """A quadratic bowl with its minimum 0 at TARGET, scaled per axis like the search box."""
    return np.sum(((X - TARGET) / HALF) ** 2, axis=-1)


def test_the_first_population_holds_zero_the_centre_and_the_seeds_and_stays_in_the_box():
    centre = np.full(6, 0.5)  # far from zero: zero motion lies outside the box
    seeds = np.vstack([centre + 2 * HALF, centre - 0.5 * HALF])
    X = initial_population(centre, HALF, size=12, near=slice(0, 6), rng=np.random.default_rng(0), seeds=seeds)
    assert X.shape == (12, 6)
    np.testing.assert_array_equal(X[0], 0.0)
    np.testing.assert_array_equal(X[1], centre)
    np.testing.assert_array_equal(X[2], centre + HALF)  # a seed outside the box is clipped into it
    np.testing.assert_array_equal(X[3], centre - 0.5 * HALF)
    assert np.all((X[1:] >= centre - HALF) & (X[1:] <= centre + HALF))


def test_minimise_finds_the_bottom_of_a_bowl_and_repeats_itself_for_a_seed():
    X0 = initial_population(np.zeros(6), HALF, size=24, near=slice(2, 12), rng=np.random.default_rng(1))
    runs = []
    for _ in range(2):
        X, fx = minimise(_bowl, X0, -HALF, HALF, rng=np.random.default_rng(2), F=0.6, CR=0.9, generations=200,
                         stop=SpreadBelow(1e-10))
        runs.append((X, fx))
    X, fx = runs[0]
    np.testing.assert_array_equal(X, runs[1][0])
    best = X[np.argmin(fx)]
    np.testing.assert_allclose(best, TARGET, atol=1e-4 * HALF.max())
    assert fx.min() <= _bowl(X0).min()


def test_the_stopping_rules_end_the_search_early():
    calls = []

    def counted(X):
        calls.append(len(X))
        return _bowl(X)

    X0 = initial_population(np.zeros(6), HALF, size=24, near=slice(2, 12), rng=np.random.default_rng(1))
    minimise(counted, X0, -HALF, HALF, rng=np.random.default_rng(2), F=0.6, CR=0.9, generations=500,
             stop=Stalled(tol=1e-3, patience=3))
    stalled = len(calls) - 1
    calls.clear()
    minimise(counted, X0, -HALF, HALF, rng=np.random.default_rng(2), F=0.6, CR=0.9, generations=500,
             stop=SpreadBelow(1e-3))
    spread = len(calls) - 1
    assert 3 <= stalled < 500 and 1 <= spread < 500, (stalled, spread)
    # a rule that never stops runs every generation
    calls.clear()
    minimise(counted, X0, -HALF, HALF, rng=np.random.default_rng(2), F=0.6, CR=0.9, generations=7,
             stop=lambda best, fx: False)
    assert len(calls) == 8


def test_the_stalled_rule_measures_the_gain_over_its_patience():
    rule = Stalled(tol=0.1, patience=2)
    assert not rule([5.0, 4.0], np.zeros(3))  # too few generations to tell
    assert not rule([5.0, 4.0, 3.0], np.zeros(3))  # gained 2 over 2 generations
    assert rule([5.0, 4.0, 3.95, 3.91], np.zeros(3))  # gained 0.09 over the last 2


def test_polish_never_worsens_and_finds_a_flat_axis_minimum():
    def flat(X):  # very flat along axis 5, whose minimum lies at 0.01 (within the polish's reach of 0.015)
        return 1e-6 * (X[:, 5] - 0.01) ** 2 + np.sum(X[:, :5] ** 2, axis=-1)

    x = np.zeros(6)
    fx = float(flat(x[None])[0])
    y, fy = polish_axes(flat, x, fx, -HALF, HALF)
    assert fy < fx and abs(y[5] - 0.01) < 0.001
    z, fz = polish_axes(flat, y, fy, -HALF, HALF)
    assert fz <= fy


def test_the_search_window_widens_with_the_finger_step():
    np.testing.assert_array_equal(search_window(None, None, translation=0.004, rotation=0.06),
                                  [0.004] * 3 + [0.06] * 3)
    w = search_window(np.zeros(3), np.array([0.003, 0.004, 0.0]), translation=0.004, rotation=0.06)
    np.testing.assert_allclose(w, [0.014] * 3 + [0.06] * 3)
