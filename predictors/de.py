"""Differential evolution (current-to-best/1/bin), vectorised over the population: the search for the most
likely motion, of the Boltzmann expert (eq. 12) and of the product of experts (eq. 11, 20).

One generation: every member x_i makes a mutant v_i = x_i + F (x_best − x_i) + F (x_r1 − x_r2) with two
partners r1 ≠ r2, both ≠ i; a binomial crossover takes each coordinate from v_i with probability CR (and one
coordinate always); the trial, clipped into the search box, replaces x_i when it is no worse. The objective
is called once per generation on the whole population, so it must map an array (P, D) to values (P,).

The candidates are motions (array, shape (6,): translation, rotation vector; see predictors/se3.py), searched
in a box about the previous motion (:func:`search_window`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

Objective = Callable[[np.ndarray], np.ndarray]

# the members drawn about the box's centre spread by this share of the half-widths: a pushed object's motion
# rarely changes much in one step (1/15 s)
_NEAR_SPREAD = 0.15


def search_window(p_finger: np.ndarray | None, p_finger_next: np.ndarray | None, *, translation: float,
                  rotation: float) -> np.ndarray:
    """Half-widths of the box of candidate motions about the previous motion.

    Args:
        p_finger, p_finger_next: array, shape (3,), the fingertip now and one step on (None: no finger
            step).
        translation: metres; the box's half-width in translation is this plus twice the finger's step (the
            object may follow the finger).
        rotation: radians, the half-width in rotation.

    Returns:
        array, shape (6,).
    """
    step = 0.0
    if p_finger is not None and p_finger_next is not None:
        step = float(np.linalg.norm(np.asarray(p_finger_next) - np.asarray(p_finger)))
    return np.array([translation + 2.0 * step] * 3 + [rotation] * 3)


def initial_population(centre: np.ndarray, half: np.ndarray, *, size: int, near: slice, rng: np.random.Generator,
                       seeds: np.ndarray | None = None) -> np.ndarray:
    """A first population in the box ``centre ± half``.

    Uniform in the box, but: the rows ``near`` are drawn about the centre (a normal of 0.15 half-widths per
    axis), then from row 2 on the ``seeds``, all clipped into the box; row 0 is zero (no motion, which may
    lie outside the box and is a candidate all the same) and row 1 the centre itself.

    Args:
        centre: array, shape (D,).
        half: array, shape (D,), the box's half-widths.
        size: P, the population's size (at least 2).
        near: the rows drawn about the centre.
        rng: the random generator: the uniform draws first, then the normal ones.
        seeds: array, shape (M, D), candidates to include (the first P − 2 of them).

    Returns:
        array, shape (P, D).
    """
    centre = np.asarray(centre, dtype=float)
    lo, hi = centre - half, centre + half
    X = rng.uniform(lo, hi, size=(size, len(centre)))
    X[near] = centre + rng.normal(scale=_NEAR_SPREAD, size=(len(range(size)[near]), len(centre))) * half
    if seeds is not None:
        m = min(len(seeds), size - 2)
        X[2:2 + m] = seeds[:m]
    X = np.clip(X, lo, hi)
    X[0], X[1] = 0.0, centre
    return X


@dataclass(frozen=True)
class SpreadBelow:
    """Stop when the population's values span less than ``tol``."""

    tol: float

    def __call__(self, best: Sequence[float], fx: np.ndarray) -> bool:
        return bool(fx.max() - fx.min() < self.tol)


@dataclass(frozen=True)
class Stalled:
    """Stop when the best value has improved by less than ``tol`` over the last ``patience`` generations."""

    tol: float
    patience: int

    def __call__(self, best: Sequence[float], fx: np.ndarray) -> bool:
        return len(best) > self.patience and best[-1 - self.patience] - best[-1] < self.tol


StoppingRule = Callable[[Sequence[float], np.ndarray], bool]


def minimise(f: Objective, population: np.ndarray, lo: np.ndarray, hi: np.ndarray, *, rng: np.random.Generator,
             F: float, CR: float, generations: int, stop: StoppingRule) -> tuple[np.ndarray, np.ndarray]:
    """Minimise f by differential evolution from a first population (to maximise g, minimise −g).

    Args:
        f: the objective, array, shape (P, D) → array, shape (P,).
        population: array, shape (P, D), the first population (:func:`initial_population`); P ≥ 3.
        lo, hi: array, shape (D,), the search box (trials are clipped into it).
        rng: the random generator (per generation: the partners, the crossover, its forced coordinate).
        F: the mutation's scale.
        CR: the crossover probability.
        generations: at most this many generations.
        stop: called after each generation with the best value of each generation so far (the first
            population's first) and the population's values; True ends the search (:class:`SpreadBelow`,
            :class:`Stalled`).

    Returns:
        The final population, array, shape (P, D), and its values, array, shape (P,).
    """
    X = np.array(population, dtype=float)
    P, D = X.shape
    fx = f(X)
    rows = np.arange(P)
    best_values = [fx.min()]
    for _ in range(generations):
        best = X[np.argmin(fx)]
        # two distinct partners per member, both different from it
        r1 = (rows + rng.integers(1, P, size=P)) % P
        r2 = (r1 + rng.integers(1, P - 1, size=P)) % P
        r2 = np.where(r2 == rows, (r2 + 1) % P, r2)
        r2 = np.where(r2 == r1, (r2 + 1) % P, r2)
        V = X + F * (best - X) + F * (X[r1] - X[r2])
        cross = rng.uniform(size=(P, D)) < CR
        cross[rows, rng.integers(0, D, size=P)] = True
        U = np.clip(np.where(cross, V, X), lo, hi)
        fu = f(U)
        better = fu <= fx
        X[better], fx[better] = U[better], fu[better]
        best_values.append(fx.min())
        if stop(best_values, fx):
            break
    return X, fx


def polish_axes(f: Objective, x: np.ndarray, fx: float, lo: np.ndarray, hi: np.ndarray, *, points: int = 11
                ) -> tuple[np.ndarray, float]:
    """One round of coordinate line searches from the best member (as scipy's DE polishes its answer).

    Along each axis in turn, a coarse grid over a quarter of the search box, then a fine one around its best;
    each grid is one batched call of f. It helps where f is flat along some direction (the spin of a sliding
    object changes its work by ~1e-3 per degree) and the population alone leaves the answer off by the
    population's spread.

    Args:
        f: the objective, array, shape (S, D) → array, shape (S,).
        x: array, shape (D,), the start.
        fx: its value.
        lo, hi: array, shape (D,), the search box.
        points: grid points per line search.

    Returns:
        The polished point (array, shape (D,)) and its value; never worse than the start.
    """
    x = x.copy()
    for axis in range(len(x)):
        width = (hi[axis] - lo[axis]) / 8.0
        for _ in range(2):
            X = np.repeat(x[None], points, axis=0)
            X[:, axis] = np.clip(x[axis] + np.linspace(-width, width, points), lo[axis], hi[axis])
            fX = f(X)
            j = int(np.argmin(fX))
            if fX[j] < fx:
                x, fx = X[j].copy(), float(fX[j])
            width *= 2.0 / (points - 1)
    return x, fx
