"""Motion models for the particle filter: the seam between the filter and the predictors.

A motion model moves every particle one step forward given the finger's next pose. It sees each
particle's current and previous pose (the previous one is what the acceleration term E_a of eq. 14 needs)
and returns the new poses and a log importance weight per particle (zero when it samples exactly from its
transition density). Motions ``q`` are 6-vectors (translation, rotation vector): a rigid motion in the
world frame about the object's current centroid (the convention of ``predictors.physics``).

- :class:`ConstantVelocityMotion`: the baseline random walk (each particle repeats its last motion, plus
  Gaussian noise).
- :class:`PhysicsMotion`: the Boltzmann minimum-energy expert (eq. 13–18) as the transition density.
  A learned product of experts (eq. 9, 11, 20) joins by providing the same ``log_density_near`` and
  ``most_likely_motion`` (see :class:`DensityExpert`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from predictors.sampling import importance_resample, log_mixture, mixture_candidates
from predictors.se3 import apply_motion_about_centre, average_transforms, motion_from_poses
from tracker.simulation import TrialSimulation, support_tilt
from tracker.spin import SpinModel
from tracker.tipping import TippingBranch
from tracker.spin.symmetry import spin_transforms


@dataclass
class Particles:
    """The filter's particles.

    Attributes:
        T_world_object: array, shape (N, 4, 4), poses at step t.
        T_world_object_prev: array, shape (N, 4, 4), poses at step t − 1.
        log_weight: array, shape (N,), normalised so that logsumexp = 0.
    """

    T_world_object: np.ndarray
    T_world_object_prev: np.ndarray
    log_weight: np.ndarray

    @property
    def weight(self) -> np.ndarray:
        """array, shape (N,), summing to 1."""
        return np.exp(self.log_weight)

    def __len__(self) -> int:
        return len(self.T_world_object)


class MotionModel(Protocol):
    """What the particle filter needs from a motion model: everything the filter calls."""

    @property
    def simulates(self) -> bool:
        """Whether :meth:`propose_simulated` can run (the filter then retries a badly explained frame around
        the simulated step first)."""
        ...

    def propose(self, particles: Particles, T_world_finger: np.ndarray, T_world_finger_next: np.ndarray, *,
                rng: np.random.Generator, spread: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """Move every particle one step.

        Args:
            particles: the particles at step t.
            T_world_finger: array, shape (4, 4), the finger at step t.
            T_world_finger_next: array, shape (4, 4), the finger at step t + 1.
            rng: the random generator.
            spread: widens the proposal by this factor (the filter's retry when a frame fits badly).

        Returns:
            T_world_object_next: array, shape (N, 4, 4). log_weight: array, shape (N,), the log importance
            correction of the proposal (zeros when it samples the transition density itself).
        """
        ...

    def propose_simulated(self, particles: Particles, T_world_finger: np.ndarray, T_world_finger_next: np.ndarray,
                          *, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """As :meth:`propose`, around the step a rigid-body simulation gives the weighted mean particle.

        Raises:
            ValueError: the model has no simulator (``simulates`` is false).
        """
        ...

    def propose_towards(self, particles: Particles, T_world_object_target: np.ndarray, T_world_finger: np.ndarray,
                        T_world_finger_next: np.ndarray, *, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """As :meth:`propose`, around the motion that takes the weighted mean particle to
        ``T_world_object_target`` (array, shape (4, 4)): where a search of the frame found the object."""
        ...

    def condition_unobserved(self, T_world_object: np.ndarray, T_world_object_prev: np.ndarray,
                             T_world_object_prev2: np.ndarray, T_world_finger_prev: np.ndarray,
                             T_world_finger: np.ndarray) -> np.ndarray | None:
        """The body-frame turn that gives the filter's estimate what the observation cannot see (the spin of
        a symmetric object), given the estimates at t, t − 1, t − 2 and the finger at t − 1 and t (arrays,
        shape (4, 4)).

        Returns:
            array, shape (4, 4), ``T_object_turned``, the same for every particle; None: nothing unobserved.
        """
        ...


class DensityExpert(Protocol):
    """A density over one step's motion q (the Boltzmann expert, or a product of experts)."""

    def log_density_near(self, T_world_object: np.ndarray, T_world_object_prev: np.ndarray,
                         T_world_finger_next: np.ndarray, q: np.ndarray, *, T_world_object_mean: np.ndarray,
                         T_world_finger: np.ndarray | None = None) -> np.ndarray:
        """Unnormalised log p(q), array of shape (N, K), for each of N poses (N, 4, 4) and its K candidates q
        (N, K, 6); the poses lie near ``T_world_object_mean`` (4, 4), which the expert may use to save work.
        ``T_world_finger`` (4, 4) is the finger now, for friction with the finger."""
        ...

    def apply_motion(self, T_world_object: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Poses after motion q, array of shape (..., 4, 4)."""
        ...

    def most_likely_motion(self, T_world_object: np.ndarray, T_world_object_prev: np.ndarray,
                           T_world_finger_next: np.ndarray, *, rng: np.random.Generator,
                           T_world_finger: np.ndarray | None = None, window_scale: float = 1.0) -> np.ndarray:
        """The motion of highest density for one pose (array, shape (6,)), searched in a box widened by
        ``window_scale``."""
        ...


class ConstantVelocityMotion:
    """The baseline: each particle repeats its last motion plus Gaussian noise (a constant-velocity random walk).

    Args:
        p_object_centre: array, shape (3,), the object's centroid in its frame.
        sigma_translation: metres per step, per axis.
        sigma_rotation: radians per step, per axis.
    """

    def __init__(self, p_object_centre: np.ndarray, *, sigma_translation: float = 0.002,
                 sigma_rotation: float = 0.02) -> None:
        self.p_object_centre = np.asarray(p_object_centre, dtype=float)
        self.sigma = np.array([sigma_translation] * 3 + [sigma_rotation] * 3)

    def propose(self, particles: Particles, T_world_finger: np.ndarray, T_world_finger_next: np.ndarray, *,
                rng: np.random.Generator, spread: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        q = motion_from_poses(particles.T_world_object_prev, particles.T_world_object, self.p_object_centre)
        q = q + rng.normal(size=q.shape) * (self.sigma * spread)
        return apply_motion_about_centre(particles.T_world_object, q, self.p_object_centre), np.zeros(len(particles))

    simulates = False

    def propose_simulated(self, particles: Particles, T_world_finger: np.ndarray, T_world_finger_next: np.ndarray,
                          *, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """A random walk has no simulator: raises ValueError."""
        raise ValueError("the constant-velocity motion model has no simulator")

    def propose_towards(self, particles: Particles, T_world_object_target: np.ndarray, T_world_finger: np.ndarray,
                        T_world_finger_next: np.ndarray, *, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Every particle moved by the motion that takes the weighted mean to the target, plus the walk's noise."""
        T_mean = average_transforms(particles.T_world_object, particles.weight)
        q = motion_from_poses(T_mean, np.asarray(T_world_object_target, dtype=float), self.p_object_centre)
        q = q + rng.normal(size=(len(particles), 6)) * self.sigma
        return apply_motion_about_centre(particles.T_world_object, q, self.p_object_centre), np.zeros(len(particles))

    def condition_unobserved(self, T_world_object: np.ndarray, T_world_object_prev: np.ndarray,
                             T_world_object_prev2: np.ndarray, T_world_finger_prev: np.ndarray,
                             T_world_finger: np.ndarray) -> None:
        """Nothing: a random walk has no model of what the observation cannot see."""
        return None


@dataclass(frozen=True)
class SimulatedBranch:
    """When and how the motion model proposes around a simulated step besides the expert's (configs/
    tracking.yaml ``simulation``).

    Attributes:
        simulation: one simulated step of the trial's push (:class:`tracker.simulation.TrialSimulation`).
        n_object_faces: array, shape (F, 3), the normals of the faces the object can rest on
            (``tracker.simulation.support_normals_from_mesh``).
        tilt: radians: the branch is proposed when the estimate, or the pose the expert's most likely motion
            gives it, lies this far off every such face (it is tipping over an edge or falling).
        share: the share of the particles proposed around the simulated step then.
        speed_spread: each of those particles' simulated motion is scaled by 1 + speed_spread u, u uniform in
            [0, 1]: a fall speeds up from frame to frame, and the step simulated from a track that trails it
            is too slow (0: the simulated motion as it is).
    """

    simulation: TrialSimulation
    n_object_faces: np.ndarray
    tilt: float
    share: float
    speed_spread: float = 0.0


class PhysicsMotion:
    """The minimum-energy density (eq. 18) as the filter's transition density, sampled by importance resampling.

    Per step: one search for the most likely motion q* of the weighted mean particle (the expensive part,
    done once, not per particle); then ``n_candidates`` motions per particle drawn from a Gaussian g around
    q* and the particle's own last motion, all scored by one batched ``log_density_near`` call; each particle
    keeps one candidate drawn with probability ∝ p(q)/g(q) (``predictors.sampling.importance_resample``), which
    approximates a draw from the normalised density p(q | particle), so the particle's weight is unchanged.

    With a simulated branch (``simulated``), while the object tips or falls a share of the particles draws
    its candidates around the motion one simulated step gives the weighted mean particle instead of around
    q*, kept by the same importance resampling: both branches stay alive, and the observation chooses. With
    a tipping branch (``tipping``), while the object stands on a face and the finger pushes it high enough
    that it could tip, a share draws them around the expert's most likely tip about the support edge the
    push points at (tracker/tipping.py).

    Args:
        expert: the density (``predictors.physics.PhysicsExpert`` or a product of experts).
        p_object_centre: array, shape (3,), the centroid the expert's motions are about, object frame.
        n_candidates: candidates per particle.
        sigma_translation, sigma_rotation: the spread of g, per world axis (metres, radians): a number or
            one per axis.
        own_motion_fraction: the share of g around each particle's own last motion.
        spin: the spin model (:class:`tracker.spin.SpinModel`) of an object whose spin the silhouette cannot
            see, or None.
        simulated: the simulated branch, or None (no simulator: the trial has no arm joints, or the
            settings turn it off).
        tipping: the tipping branch (:class:`tracker.tipping.TippingBranch`), or None.

    Attributes:
        steps: proposals so far by kind ("expert", "both", "simulated"), for the record.
    """

    def __init__(self, expert: DensityExpert, p_object_centre: np.ndarray, *, n_candidates: int = 6,
                 sigma_translation: float | tuple[float, float, float] = 0.0015,
                 sigma_rotation: float | tuple[float, float, float] = 0.015,
                 own_motion_fraction: float = 0.0, spin: SpinModel | None = None,
                 simulated: SimulatedBranch | None = None, tipping: TippingBranch | None = None) -> None:
        self.expert = expert
        self.spin = spin
        self.simulated = simulated
        self.tipping = tipping
        self.p_object_centre = np.asarray(p_object_centre, dtype=float)
        self.n_candidates = int(n_candidates)
        self.sigma = np.concatenate([np.broadcast_to(np.asarray(sigma_translation, dtype=float), (3,)),
                                     np.broadcast_to(np.asarray(sigma_rotation, dtype=float), (3,))])
        self.own_motion_fraction = float(own_motion_fraction)
        self.steps = {"expert": 0, "both": 0, "tip": 0, "simulated": 0}
        self.falling = False  # the last proposal found the mean particle tipping or falling (simulated branch)

    def propose(self, particles: Particles, T_world_finger: np.ndarray, T_world_finger_next: np.ndarray, *,
                rng: np.random.Generator, spread: float = 1.0,
                q_centre: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """As :meth:`MotionModel.propose`; ``q_centre`` (array, shape (6,)) centres every particle's
        candidates there instead (:meth:`propose_simulated`)."""
        n, k = len(particles), self.n_candidates
        sigma = self.sigma * spread
        w = particles.weight
        T_mean = average_transforms(particles.T_world_object, w)
        T_mean_prev = average_transforms(particles.T_world_object_prev, w)
        if q_centre is None:
            # a wider proposal searches a wider box too: what it must follow (a fall) lies outside the usual one
            q_star = np.asarray(self.expert.most_likely_motion(T_mean, T_mean_prev, T_world_finger_next, rng=rng,
                                                               T_world_finger=T_world_finger, window_scale=spread),
                                dtype=float)
            q_branch = np.broadcast_to(q_star, (n, 6)).copy()
            tipping = self.simulated is not None and self._tipping(T_mean, q_star)
            if spread == 1.0:  # the step's first proposal decides (the filter may then retry it wider)
                self.falling = tipping
            if tipping:
                # the expert has no inertia and may tip what slides: keep the simulated branch alive too
                self.steps["both"] += 1
                simulated = rng.random(n) < self.simulated.share
                q_simulated = self._simulated_motion(T_mean_prev, T_mean, T_world_finger, T_world_finger_next)
                if self.simulated.speed_spread > 0:
                    q_simulated = q_simulated * (1.0 + self.simulated.speed_spread * rng.random((n, 1)))[simulated]
                q_branch[simulated] = q_simulated
            elif (q_tip := self._tip(T_mean, T_mean_prev, T_world_finger, T_world_finger_next)) is not None:
                # standing, pushed high enough to tip it: the tip about the edge the push points at too
                self.steps["tip"] += 1
                q_branch[rng.random(n) < self.tipping.share] = q_tip
            else:
                self.steps["expert"] += 1
        else:
            q_branch = np.broadcast_to(np.asarray(q_centre, dtype=float), (n, 6)).copy()
        # a mixture proposal g: around the particle's branch (q*, where the mean particle's energy is least,
        # or the simulated step) and around each particle's own last motion (which covers particles whose
        # contact differs from the mean's)
        q_own = motion_from_poses(particles.T_world_object_prev, particles.T_world_object, self.p_object_centre)
        centres = np.stack([q_branch, q_own], axis=1)  # (N, 2, 6)
        fraction = self.own_motion_fraction
        q = mixture_candidates(centres, sigma, (rng.random((n, k)) < fraction).astype(int), rng=rng)  # (N, K, 6)
        log_g = log_mixture(q, centres, sigma, np.array([1 - fraction, fraction]))
        log_p = self._log_density(particles, T_mean, T_world_finger, T_world_finger_next, q)
        q_chosen = importance_resample(q, log_p, log_g, rng=rng)
        return self.expert.apply_motion(particles.T_world_object, q_chosen), np.zeros(n)

    @property
    def simulates(self) -> bool:
        """Whether :meth:`propose_simulated` can run: the model has a simulated branch."""
        return self.simulated is not None

    def propose_simulated(self, particles: Particles, T_world_finger: np.ndarray, T_world_finger_next: np.ndarray,
                          *, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Propose every particle around the step a rigid-body simulation gives the weighted mean particle
        (needs :attr:`simulates`).

        The expert is quasi-static: once an object tips past its edge, its most likely motion is the whole
        fall at once, while the real one takes 2–3 frames; a simulation has the inertia the expert lacks.
        The candidates are drawn around the simulated motion and kept by the same importance resampling, so
        they remain draws weighted by the expert's density.
        """
        if self.simulated is None:
            raise ValueError("this motion model has no simulator")
        w = particles.weight
        T_mean = average_transforms(particles.T_world_object, w)
        T_mean_prev = average_transforms(particles.T_world_object_prev, w)
        self.steps["simulated"] += 1
        return self.propose(particles, T_world_finger, T_world_finger_next, rng=rng,
                            q_centre=self._simulated_motion(T_mean_prev, T_mean, T_world_finger, T_world_finger_next))

    def propose_towards(self, particles: Particles, T_world_object_target: np.ndarray, T_world_finger: np.ndarray,
                        T_world_finger_next: np.ndarray, *, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """As :meth:`MotionModel.propose_towards`: the candidates around that motion are kept by the same
        importance resampling, so they remain draws weighted by the expert's density."""
        T_mean = average_transforms(particles.T_world_object, particles.weight)
        q_centre = motion_from_poses(T_mean, np.asarray(T_world_object_target, dtype=float), self.p_object_centre)
        return self.propose(particles, T_world_finger, T_world_finger_next, rng=rng, q_centre=q_centre)

    def _simulated_motion(self, T_mean_prev: np.ndarray, T_mean: np.ndarray, T_world_finger: np.ndarray,
                          T_world_finger_next: np.ndarray) -> np.ndarray:
        """The motion (array, shape (6,)) of one simulated step from the mean particle."""
        T_next = self.simulated.simulation.step(T_mean_prev, T_mean, T_world_finger, T_world_finger_next)
        return motion_from_poses(T_mean, T_next, self.p_object_centre)

    def _tip(self, T_mean: np.ndarray, T_mean_prev: np.ndarray, T_world_finger: np.ndarray,
             T_world_finger_next: np.ndarray) -> np.ndarray | None:
        """The expert's most likely tip of the mean particle (array, shape (6,)), or None when the tipping
        branch does not apply (no branch, no push that could tip it, the finger not touching)."""
        if self.tipping is None:
            return None
        edge = self.tipping.edge_if_tippable(T_mean, T_world_finger, T_world_finger_next)
        if edge is None:
            return None
        contact = getattr(self.expert, "surface_contact", None)
        if contact is not None:
            depth, _, _ = contact.contact(T_mean, T_world_finger_next)
            if float(depth) < -self.expert.config.finger_contact:
                return None
        return self.tipping.most_likely_tip(self.expert, T_mean, T_mean_prev, T_world_finger, T_world_finger_next,
                                            edge, self.p_object_centre)

    def _tipping(self, T_mean: np.ndarray, q_star: np.ndarray) -> bool:
        """Whether the mean particle, or where q* takes it, lies off every face it could rest on."""
        T_both = np.stack([T_mean, self.expert.apply_motion(T_mean, q_star)])
        return bool(np.any(support_tilt(T_both[:, :3, :3], self.simulated.n_object_faces) > self.simulated.tilt))

    def condition_unobserved(self, T_world_object: np.ndarray, T_world_object_prev: np.ndarray,
                             T_world_object_prev2: np.ndarray, T_world_finger_prev: np.ndarray,
                             T_world_finger: np.ndarray) -> np.ndarray | None:
        """The body-frame turn that gives the filter's estimate its most likely unobservable spin.

        Args:
            T_world_object: array, shape (4, 4), the estimate after the observation (t).
            T_world_object_prev, T_world_object_prev2: array, shape (4, 4), the estimates at t − 1, t − 2.
            T_world_finger_prev, T_world_finger: array, shape (4, 4), the finger at t − 1 and t.

        Returns:
            array, shape (4, 4), ``T_object_turned``, or None when the object has no unobservable spin.
        """
        if self.spin is None:
            return None
        angle = self.spin.most_likely_spin(T_world_object, T_world_object_prev, T_world_object_prev2,
                                           T_world_finger_prev, T_world_finger)
        return spin_transforms(self.spin.axis, self.spin.p_object_centre, np.array([angle]))[0]

    def _log_density(self, particles: Particles, T_mean: np.ndarray, T_world_finger: np.ndarray,
                     T_world_finger_next: np.ndarray, q: np.ndarray) -> np.ndarray:
        """log p(q) for every particle's candidates, array, shape (N, K)."""
        return np.asarray(self.expert.log_density_near(particles.T_world_object, particles.T_world_object_prev,
                                                       T_world_finger_next, q, T_world_object_mean=T_mean,
                                                       T_world_finger=T_world_finger), dtype=float)
