"""A particle filter over the object's pose (sequential importance resampling).

Predict with a :class:`tracker.motion.MotionModel`, weight with an observation log-likelihood, normalise in
log space (degenerate weights — all −inf or NaN — fall back to uniform rather than crash), and resample
systematically when the effective sample size falls below a fraction of N.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from predictors.sampling import effective_sample_size, normalise_log_weights, systematic_resample
from predictors.se3 import average_transforms
from tracker.motion import MotionModel, Particles
from tracker.relocation import RelocationSearch, relocate


@dataclass(frozen=True)
class Relocation:
    """The filter's last retry: a search of the frame itself (tracker/relocation.py).

    Attributes:
        search: the search's settings.
        p_object_hull: array, shape (V, 3), the mesh's convex-hull vertices, object frame.
        share: the share of the particles proposed around the pose it finds.
        n_object_faces: array, shape (F, 3), the convex hull's outward face normals, object frame (the falls
            the search tries first), or None.
    """

    search: RelocationSearch
    p_object_hull: np.ndarray
    share: float
    n_object_faces: np.ndarray | None = None


@dataclass
class StepResult:
    """What one filter step reports.

    Attributes:
        T_world_object: array, shape (4, 4), the weighted mean pose.
        ess: the effective sample size after weighting (before resampling).
        informative: whether the frame carried information.
        spread: metres, the weighted RMS distance of the particles' positions from the mean.
        resampled: whether the particles were resampled.
        T_world_object_best: array, shape (4, 4), the particle with the largest log-likelihood (the mean
            pose when uninformative).
        retries: how many times the step was proposed again (a search of the frame counts as one).
        relocated: whether particles proposed around a pose found by searching the frame were kept.
    """

    T_world_object: np.ndarray
    ess: float
    informative: bool
    spread: float
    resampled: bool
    T_world_object_best: np.ndarray | None = None
    retries: int = 0
    relocated: bool = False


class ParticleFilter:
    """The tracker's particle filter.

    Args:
        motion: the motion model.
        T_world_object_initial: array, shape (4, 4), the known initial pose.
        n_particles: how many particles.
        rng: the random generator.
        resample_fraction: resample when ESS < this × N.
        retry_margin: in the units of the fit that ``step``'s ``log_likelihood`` returns (the tracker's:
            the IoU, or the log-likelihood): when the best particle explains a frame worse than the median of
            the last ``retry_window`` informative frames' best by more than this, the step is proposed again with
            the proposal widened by each of ``retry_spreads`` in turn, and a wider set replaces the first
            when its best particle explains the frame better. This is how the filter follows what its motion
            model did not foresee (a cylinder that topples falls 60° in 4–6 frames). None: never retry.
        retry_spreads: the widening factors.
        retry_window: informative frames in the reference median.
        retry_simulated: retry first around the motion model's simulated step, when it has one (its
            ``simulates`` is true; ``propose_simulated``), before widening.
        retry_while_falling: try every retry, whatever the fit, in a step whose first proposal found the
            object tipping or falling (the motion model's ``falling``).
        relocation: when the widened proposals too explain the frame worse than that, search the frame for
            the object (:func:`tracker.relocation.relocate`, from the best particle so far) and propose a
            share of the particles around what it finds (``propose_towards``); None: never.

    The values the tracker uses are configs/tracking.yaml's ``filter`` section (tracker.settings).
    """

    def __init__(self, motion: MotionModel, T_world_object_initial: np.ndarray, *, n_particles: int,
                 rng: np.random.Generator, resample_fraction: float, retry_margin: float | None,
                 retry_spreads: tuple[float, ...], retry_window: int, retry_simulated: bool,
                 relocation: Relocation | None = None, retry_while_falling: bool = False) -> None:
        if n_particles < 1:
            raise ValueError("n_particles must be positive")
        self.motion = motion
        self.rng = rng
        self.resample_fraction = float(resample_fraction)
        self.retry_margin = retry_margin
        self.retry_spreads = tuple(float(f) for f in retry_spreads)
        self.retry_window = int(retry_window)
        self.retry_simulated = bool(retry_simulated)
        self.retry_while_falling = bool(retry_while_falling)
        self.relocation = relocation
        self.relocations = 0  # searches of the frame, for the record
        self._recent_best: list[float] = []
        self.retries = 0  # steps proposed again, for the record
        T0 = np.broadcast_to(np.asarray(T_world_object_initial, dtype=float), (n_particles, 4, 4)).copy()
        # at rest before the push: the previous pose equals the initial one
        self.particles = Particles(T0, T0.copy(), np.full(n_particles, -np.log(n_particles)))
        self.last_weighted = (self.particles.T_world_object, self.particles.weight)
        self._estimates = (T0[0].copy(), T0[0].copy())  # the estimates at t − 1 and t − 2

    def estimate(self) -> np.ndarray:
        """The weighted mean pose, array of shape (4, 4)."""
        return average_transforms(self.particles.T_world_object, self.particles.weight)

    def step(self, T_world_finger: np.ndarray, T_world_finger_next: np.ndarray,
             log_likelihood: Callable[[np.ndarray], np.ndarray | tuple[np.ndarray, np.ndarray]] | None
             ) -> StepResult:
        """Advance one step: predict, weight with the observation (if any), resample if needed.

        Args:
            T_world_finger: array, shape (4, 4), the finger at the current step.
            T_world_finger_next: array, shape (4, 4), the finger at the new step.
            log_likelihood: maps poses (N, 4, 4) to log-likelihoods (N,), or to log-likelihoods and a fit
                (N,) each — how well each pose explains the frame, in the units of ``retry_margin`` (the
                tracker's: the silhouette IoU), which decides when to retry; None for no observation.

        Returns:
            The step's :class:`StepResult`.
        """
        p = self.particles
        proposed = self._propose(T_world_finger, T_world_finger_next, log_likelihood, 1.0)
        ll = proposed[3]
        informative = ll is not None and bool(np.any(ll != ll[0]))  # a constant likelihood carries no information
        retried, relocated = 0, False
        if informative and self.retry_margin is not None:
            fit = _fit_of_best(proposed)
            reference = float(np.median(self._recent_best)) if self._recent_best else -np.inf
            # first around a simulated step, where the motion model has a simulator; then wider
            simulates = self.retry_simulated and self.motion.simulates
            retries = ([None] if simulates else []) + list(self.retry_spreads)
            # while the object falls the motion model lags it (a fall speeds up from frame to frame): every
            # retry is tried, and kept when its best particle explains the frame better
            falling = self.retry_while_falling and bool(getattr(self.motion, "falling", False))
            for widening in retries:
                if fit >= reference - self.retry_margin and not falling:
                    break
                self.retries += 1
                retried += 1
                wider = self._propose(T_world_finger, T_world_finger_next, log_likelihood, widening)
                if _best(wider[3]) > _best(proposed[3]):
                    proposed, fit = wider, _fit_of_best(wider)
            if self.relocation is not None and fit < reference - self.retry_margin:
                retried += 1
                found = self._relocate(T_world_finger, T_world_finger_next, log_likelihood, proposed)
                if found is not None:
                    proposed, fit, relocated = found, _fit_of_best(found), True
            self._recent_best = (self._recent_best + [fit])[-self.retry_window:]
        T_next, log_weight, bad, ll, _ = proposed
        if informative:
            log_weight = log_weight + ll
        log_weight[bad] = -np.inf
        log_weight, _ = normalise_log_weights(log_weight)
        w = np.exp(log_weight)
        ess = effective_sample_size(log_weight)
        estimate = average_transforms(T_next, w)
        # what the observation cannot see (the spin of a symmetric object) is set from the motion model,
        # given the rest of the estimated motion; the same body-frame turn for every particle
        T_object_turned = self.motion.condition_unobserved(estimate, *self._estimates, T_world_finger,
                                                           T_world_finger_next)
        if T_object_turned is not None:
            T_next = T_next @ T_object_turned
            estimate = average_transforms(T_next, w)
        self.particles = Particles(T_next, p.T_world_object, log_weight)
        self.last_weighted = (T_next, w)
        self._estimates = (estimate, self._estimates[0])
        spread = float(np.sqrt(np.sum(w * np.sum((T_next[:, :3, 3] - estimate[:3, 3]) ** 2, axis=1))))
        resampled = ess < self.resample_fraction * len(p)
        if resampled:
            idx = systematic_resample(w, self.rng)
            self.particles = Particles(T_next[idx], p.T_world_object[idx], np.full(len(p), -np.log(len(p))))
        T_best = T_next[int(np.nanargmax(np.where(np.isfinite(ll), ll, -np.inf)))] if informative else estimate
        return StepResult(estimate, ess, informative, spread, resampled, T_best, retried, relocated)

    def _relocate(self, T_world_finger: np.ndarray, T_world_finger_next: np.ndarray,
                  log_likelihood: Callable, proposed: tuple) -> tuple | None:
        """The proposed set with a share of its particles replaced by proposals around the pose a search of
        the frame found, or None when that pose explains the frame no better than the set's best particle."""
        T_next, log_weight, bad, ll, fit = proposed
        r = self.relocation
        start = T_next[int(np.nanargmax(np.where(np.isfinite(ll), ll, -np.inf)))]
        T_found, ll_found = relocate(lambda T: _scores(log_likelihood(T))[0], start, r.p_object_hull, r.search,
                                     rng=self.rng, n_object_faces=r.n_object_faces)
        self.relocations += 1
        if not ll_found > _best(ll):
            return None
        p = self.particles
        T_new, log_correction = self.motion.propose_towards(p, T_found, T_world_finger, T_world_finger_next,
                                                            rng=self.rng)
        take = self.rng.random(len(p)) < r.share
        T_next, log_weight, bad, ll, fit = T_next.copy(), log_weight.copy(), bad.copy(), ll.copy(), fit.copy()
        if not take.any():  # a handful of particles, none drawn: the set stays as it was
            return T_next, log_weight, bad, ll, fit
        T_next[take] = T_new[take]
        log_weight[take] = p.log_weight[take] + np.nan_to_num(log_correction[take], nan=-np.inf)
        bad[take] = ~np.all(np.isfinite(T_new[take].reshape(-1, 16)), axis=1)
        T_next[take & bad] = p.T_world_object[take & bad]
        ll[take], fit[take] = _scores(log_likelihood(T_next[take]))
        return T_next, log_weight, bad, ll, fit

    def _propose(self, T_world_finger: np.ndarray, T_world_finger_next: np.ndarray, log_likelihood: Callable | None,
                 spread: float | None) -> tuple:
        """Move the particles and score them: poses (N, 4, 4), log weights before the likelihood (N,),
        failed particles (N,) bool, and log-likelihoods and fits (N,) each, or None and None without an
        observation. ``spread`` None proposes around the motion model's simulated step instead
        (``propose_simulated``)."""
        p = self.particles
        if spread is None:
            T_next, log_correction = self.motion.propose_simulated(p, T_world_finger, T_world_finger_next,
                                                                   rng=self.rng)
        else:
            T_next, log_correction = self.motion.propose(p, T_world_finger, T_world_finger_next, rng=self.rng,
                                                         spread=spread)
        bad = ~np.all(np.isfinite(T_next.reshape(len(p), -1)), axis=1)
        if bad.any():  # a motion model that failed for some particles: keep them where they were
            T_next[bad] = p.T_world_object[bad]
        log_weight = p.log_weight + np.nan_to_num(log_correction, nan=-np.inf)
        ll, fit = (None, None) if log_likelihood is None else _scores(log_likelihood(T_next))
        return T_next, log_weight, bad, ll, fit


def _scores(result) -> tuple[np.ndarray, np.ndarray]:
    """Log-likelihoods and fits (arrays, shape (N,)) from what a log-likelihood callable returns: both, or
    the log-likelihoods alone, which are then the fit too."""
    if isinstance(result, tuple):
        ll, fit = result
        return np.asarray(ll, dtype=float), np.asarray(fit, dtype=float)
    ll = np.asarray(result, dtype=float)
    return ll, ll


def _fit_of_best(proposed: tuple) -> float:
    """The fit of the particle with the largest log-likelihood in a proposed set (0 when there is none)."""
    ll, fit = proposed[3], proposed[4]
    if not np.any(np.isfinite(ll)):
        return 0.0
    return float(fit[int(np.nanargmax(np.where(np.isfinite(ll), ll, -np.inf)))])


def _best(ll: np.ndarray) -> float:
    """The largest finite log-likelihood (0 when there is none)."""
    return float(np.nanmax(ll)) if np.any(np.isfinite(ll)) else 0.0
