"""Motion models for the particle filter: the seam between the filter and the predictors.

A motion model moves every particle one step forward given the finger's next pose. It sees each
particle's current and previous pose (the previous one is what the acceleration term E_a of eq. 14 needs)
and returns the new poses and a log importance weight per particle (zero when it samples exactly from its
transition density). Motions ``q`` are 6-vectors (translation, rotation vector): a rigid motion in the
world frame about the object's current centroid (the convention of ``predictors.physics``).

- :class:`ConstantVelocityMotion`: the baseline random walk (each particle repeats its last motion, plus
  Gaussian noise).
- :class:`PhysicsMotion`: the Boltzmann minimum-energy expert (eq. 13–18) as the transition density.
  A learned product of experts (eq. 9, 11, 20) joins by providing the same ``log_density`` and
  ``most_likely_motion`` (see :class:`DensityExpert`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy.spatial.transform import Rotation

from predictors.se3 import average_transforms
from tracker.spin import SpinModel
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

    def log_density(self, T_world_object: np.ndarray, T_world_object_prev: np.ndarray,
                    T_world_finger_next: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Unnormalised log p(q), array of shape (..., S), for q of shape (..., S, 6) and poses (..., 4, 4)."""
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


def apply_motion_about(p_world_centre: np.ndarray, T_world_object: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Apply a world-frame motion about a centre: rotate by q[3:] about the centre, then translate by q[:3].

    Args:
        p_world_centre: array, shape (..., 3).
        T_world_object: array, shape (..., 4, 4).
        q: array, shape (..., 6).

    Returns:
        array, shape (..., 4, 4).
    """
    shape = np.broadcast_shapes(T_world_object.shape[:-2], q.shape[:-1], p_world_centre.shape[:-1])
    R = Rotation.from_rotvec(np.array(np.broadcast_to(q[..., 3:], shape + (3,))).reshape(-1, 3)).as_matrix().reshape(shape + (3, 3))
    T = np.broadcast_to(T_world_object, shape + (4, 4))
    c = np.broadcast_to(p_world_centre, shape + (3,))
    out = np.zeros(shape + (4, 4))
    out[..., :3, :3] = R @ T[..., :3, :3]
    out[..., :3, 3] = np.einsum("...ij,...j->...i", R, T[..., :3, 3] - c) + c + q[..., :3]
    out[..., 3, 3] = 1.0
    return out


def motion_between(p_object_centre: np.ndarray, T_world_object_prev: np.ndarray,
                   T_world_object: np.ndarray) -> np.ndarray:
    """The world-frame motion about the centroid that takes the previous pose to the current one.

    Args:
        p_object_centre: array, shape (3,), the centroid in the object frame.
        T_world_object_prev: array, shape (..., 4, 4).
        T_world_object: array, shape (..., 4, 4).

    Returns:
        array, shape (..., 6).
    """
    R = T_world_object[..., :3, :3] @ np.swapaxes(T_world_object_prev[..., :3, :3], -1, -2)
    c_prev = T_world_object_prev[..., :3, :3] @ p_object_centre + T_world_object_prev[..., :3, 3]
    c = T_world_object[..., :3, :3] @ p_object_centre + T_world_object[..., :3, 3]
    rotvec = Rotation.from_matrix(np.array(R).reshape(-1, 3, 3)).as_rotvec().reshape(R.shape[:-2] + (3,))
    return np.concatenate([c - c_prev, rotvec], axis=-1)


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
        q = motion_between(self.p_object_centre, particles.T_world_object_prev, particles.T_world_object)
        q = q + rng.normal(size=q.shape) * (self.sigma * spread)
        c = particles.T_world_object[:, :3, :3] @ self.p_object_centre + particles.T_world_object[:, :3, 3]
        return apply_motion_about(c, particles.T_world_object, q), np.zeros(len(particles))

    simulates = False

    def propose_simulated(self, particles: Particles, T_world_finger: np.ndarray, T_world_finger_next: np.ndarray,
                          *, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """A random walk has no simulator: raises ValueError."""
        raise ValueError("the constant-velocity motion model has no simulator")

    def condition_unobserved(self, T_world_object: np.ndarray, T_world_object_prev: np.ndarray,
                             T_world_object_prev2: np.ndarray, T_world_finger_prev: np.ndarray,
                             T_world_finger: np.ndarray) -> None:
        """Nothing: a random walk has no model of what the observation cannot see."""
        return None


class PhysicsMotion:
    """The minimum-energy density (eq. 18) as the filter's transition density, sampled by importance resampling.

    Per step: one search for the most likely motion q* of the weighted mean particle (the expensive part,
    done once, not per particle); then ``n_candidates`` motions per particle drawn from a Gaussian g around
    q* and the particle's own last motion, all scored by one batched ``log_density`` call; each particle
    keeps one candidate drawn with probability ∝ p(q)/g(q) (sampling–importance–resampling), which
    approximates a draw from the normalised density p(q | particle), so the particle's weight is unchanged.

    Args:
        expert: the density (``predictors.physics.PhysicsExpert`` or a product of experts).
        p_object_centre: array, shape (3,), the centroid the expert's motions are about, object frame.
        n_candidates: candidates per particle.
        sigma_translation, sigma_rotation: the spread of g, per world axis (metres, radians): a number or
            one per axis.
        own_motion_fraction: the share of g around each particle's own last motion.
        spin: the spin model (:class:`tracker.spin.SpinModel`) of an object whose spin the silhouette cannot
            see, or None.
    """

    def __init__(self, expert: DensityExpert, p_object_centre: np.ndarray, *, n_candidates: int = 6,
                 sigma_translation: float | tuple[float, float, float] = 0.0015,
                 sigma_rotation: float | tuple[float, float, float] = 0.015,
                 own_motion_fraction: float = 0.0, spin: SpinModel | None = None) -> None:
        self.expert = expert
        self.spin = spin
        self.p_object_centre = np.asarray(p_object_centre, dtype=float)
        self.n_candidates = int(n_candidates)
        self.sigma = np.concatenate([np.broadcast_to(np.asarray(sigma_translation, dtype=float), (3,)),
                                     np.broadcast_to(np.asarray(sigma_rotation, dtype=float), (3,))])
        self.own_motion_fraction = float(own_motion_fraction)
        self.last_q_star = np.zeros(6)

    def propose(self, particles: Particles, T_world_finger: np.ndarray, T_world_finger_next: np.ndarray, *,
                rng: np.random.Generator, spread: float = 1.0,
                q_centre: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """As :meth:`MotionModel.propose`; ``q_centre`` (array, shape (6,)) centres the candidates there
        instead of on the searched q* (:meth:`propose_simulated`)."""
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
        else:
            q_star = np.asarray(q_centre, dtype=float)
        self.last_q_star = q_star
        # a mixture proposal g: around q* (where the mean particle's energy is least) and around each
        # particle's own last motion (which covers particles whose contact differs from the mean's)
        q_own = motion_between(self.p_object_centre, particles.T_world_object_prev, particles.T_world_object)
        centres = np.stack([np.broadcast_to(q_star, (n, 6)), q_own], axis=1)  # (N, 2, 6)
        pick = (rng.random((n, k)) < self.own_motion_fraction).astype(int)
        mean = np.take_along_axis(centres, pick[..., None], axis=1)  # (N, K, 6)
        q = mean + rng.normal(size=(n, k, 6)) * sigma
        log_g = _log_mixture(q, centres, sigma, self.own_motion_fraction)
        log_p = self._log_density(particles, T_mean, T_world_finger, T_world_finger_next, q)
        log_r = np.where(np.isfinite(log_p), log_p - log_g, -np.inf)
        choice = _sample_rows(log_r, rng)
        q_chosen = q[np.arange(n), choice]
        return self.expert.apply_motion(particles.T_world_object, q_chosen), np.zeros(n)

    @property
    def simulates(self) -> bool:
        """Whether :meth:`propose_simulated` can run: only an object with a simulated spin has a simulator
        (tracker/spin/simulated.py)."""
        return self.spin is not None and self.spin.simulates

    def propose_simulated(self, particles: Particles, T_world_finger: np.ndarray, T_world_finger_next: np.ndarray,
                          *, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Propose around the step a rigid-body simulation gives the weighted mean particle (needs
        :attr:`simulates`).

        The expert is quasi-static: once a cylinder tips past its edge, its most likely motion is the whole
        fall at once, while the real one takes 2–3 frames; a simulation has the inertia the expert lacks.
        The candidates are drawn around the simulated motion and kept by the same importance resampling, so
        they remain draws weighted by the expert's density.
        """
        if not self.simulates:
            raise ValueError("this motion model has no simulator (no simulated spin)")
        w = particles.weight
        T_mean = average_transforms(particles.T_world_object, w)
        T_mean_prev = average_transforms(particles.T_world_object_prev, w)
        T_next = self.spin.simulated_step(T_mean_prev, T_mean, T_world_finger, T_world_finger_next)
        q_centre = motion_between(self.p_object_centre, T_mean, T_next)
        return self.propose(particles, T_world_finger, T_world_finger_next, rng=rng, q_centre=q_centre)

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
        """log p(q) for every particle's candidates, array, shape (N, K).

        For the Boltzmann expert, only the object points that any candidate of any particle could bring into
        contact with the table or the finger are evaluated (the other points add nothing to E_f and E_r,
        and E_a, E_g depend on the centroid only): the same density, several times cheaper.
        """
        T, T_prev = particles.T_world_object, particles.T_world_object_prev
        expert = self.expert
        if not (hasattr(expert, "relevant_particles") and hasattr(expert, "energy") and hasattr(expert, "radius")):
            return np.asarray(expert.log_density(T, T_prev, T_world_finger_next, q), dtype=float)
        radius = float(expert.radius)
        # how far any point of any particle's pose lies from the mean pose, plus how far a candidate moves it
        offset = np.linalg.norm(T[:, :3, 3] - T_mean[:3, 3], axis=1) + radius * np.linalg.norm(
            T[:, :3, :3] - T_mean[:3, :3], ord=2, axis=(1, 2))
        move = np.linalg.norm(q[..., :3], axis=-1) + radius * np.linalg.norm(q[..., 3:], axis=-1)
        reach = float(offset.max() + move.max()) + 1e-4
        subset = expert.relevant_particles(T_mean, T_world_finger_next, reach=reach)
        # Friction with the finger joins the candidates' score only when the expert measures the contact on
        # the object's surface: over the particles it rewarded spins that merely moved particles out of the
        # finger, which made the seed-100/101 cylinder tracks worse (docs/track.md).
        surface = getattr(expert, "surface_contact", None) is not None
        E = expert.energy(T, T_prev, T_world_finger_next, q, subset=subset,
                          T_world_finger=T_world_finger if surface else None)
        return -np.asarray(E, dtype=float) / expert.config.kT


def _log_mixture(q: np.ndarray, centres: np.ndarray, sigma: np.ndarray, own_fraction: float) -> np.ndarray:
    """log g(q) of the two-component diagonal Gaussian mixture (constants dropped), array of shape (N, K)."""
    d = (q[:, :, None, :] - centres[:, None, :, :]) / sigma  # (N, K, 2, 6)
    log_comp = -0.5 * np.sum(d * d, axis=-1) + np.log([1 - own_fraction + 1e-12, own_fraction + 1e-12])
    m = log_comp.max(axis=-1, keepdims=True)
    return (m + np.log(np.exp(log_comp - m).sum(axis=-1, keepdims=True)))[..., 0]


def _sample_rows(log_r: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One column index per row, drawn ∝ exp(log_r); uniform in rows with no finite entry. Shape (N,)."""
    m = np.max(log_r, axis=1, keepdims=True)
    m = np.where(np.isfinite(m), m, 0.0)
    p = np.exp(log_r - m)
    p = np.where(np.isfinite(p), p, 0.0)
    total = p.sum(axis=1, keepdims=True)
    p = np.where(total > 0, p / np.where(total > 0, total, 1), 1.0 / log_r.shape[1])
    u = rng.random((len(p), 1))
    return np.minimum((np.cumsum(p, axis=1) < u).sum(axis=1), log_r.shape[1] - 1)
