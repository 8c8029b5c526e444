"""The product of learned experts (eq. 9, 11), alone or with the Boltzmann expert as global expert (eq. 20).

At each step the predicted motion is the candidate q (a rigid motion in the world frame about the
object's centroid, as in predictors/physics/expert.py) that maximises

    log p_global(q) + log p_local(q) + Σ_k log p_env,k(q)                         (eq. 11)

or, with physics, the same with log p_global replaced by −E(q) / (kT · temperature)  (eq. 20),

found by differential evolution, and the prediction is rolled out open loop over the whole trial.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from predictors.experts import environment_conditions, global_conditions, local_conditions, local_frames, surface_patches
from predictors.formats.trial import Trial
from predictors.kde import ConditionalMotionKDE, logsumexp, quaternion_products, quaternions_from_rotvecs
from predictors.physics import PhysicsExpert, load_physics_config
from predictors.poe.model import PoEModel, PoESettings, _tip_radius
from predictors.predictor import Prediction
from predictors.se3 import exp_from_transform, invert_transform, motion_about_centre, pq_from_transform, rotation_from_rotvec


def body_motions_of_candidates(q: np.ndarray, p_world_centre: np.ndarray, T_world_X: np.ndarray,
                               q_X: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 7b for candidate motions about a centre, seen from frames X, without building matrices.

    A candidate moves a point x to R (x − c) + c + t; frame X (R_X, p_X) then moves by
    ``T_body = (R_Xᵀ R R_X, R_Xᵀ (R (p_X − c) + c + t − p_X))``.

    Args:
        q: array, shape (S, 6).
        p_world_centre: array, shape (3,).
        T_world_X: array, shape (F, 4, 4).
        q_X: array, shape (F, 4), the frames' quaternions (computed when None).

    Returns:
        p: array, shape (S, F, 3). quat: array, shape (S, F, 4).
    """
    Q = quaternions_from_rotvecs(q[:, 3:])  # (S, 4)
    if q_X is None:
        _, q_X = pq_from_transform(T_world_X)  # (F, 4)
    q_X_inv = q_X * np.array([-1.0, -1.0, -1.0, 1.0])
    quat = quaternion_products(quaternion_products(q_X_inv[None], Q[:, None]), q_X[None])
    R = rotation_from_rotvec(q[:, 3:])  # (S, 3, 3)
    d = T_world_X[:, :3, 3] - p_world_centre  # (F, 3)
    moved = np.einsum("sij,fj->sfi", R, d) + p_world_centre + q[:, None, :3] - T_world_X[:, :3, 3]
    p = np.einsum("fji,sfj->sfi", T_world_X[:, :3, :3], moved)
    return p, quat


def candidates_from_body_motions(p_body: np.ndarray, q_body: np.ndarray, T_world_X: np.ndarray,
                                 p_world_centre: np.ndarray) -> np.ndarray:
    """Inverse of :func:`body_motions_of_candidates` for one frame: eq. 4, then (t, rotation vector).

    Args:
        p_body: array, shape (M, 3). q_body: array, shape (M, 4). T_world_X: array, shape (4, 4).
        p_world_centre: array, shape (3,).

    Returns:
        array, shape (M, 6).
    """
    from predictors.se3 import transform_from_pq

    T_in = T_world_X @ transform_from_pq(p_body, q_body) @ invert_transform(T_world_X)
    xi = exp_from_transform(T_in)
    moved_centre = np.einsum("mij,j->mi", T_in[:, :3, :3], p_world_centre) + T_in[:, :3, 3]
    return np.concatenate([moved_centre - p_world_centre, xi[:, 3:]], axis=-1)


class StepExperts:
    """The learned experts' view of one step: their frames and their neighbours in the training data.

    Args:
        frames: array, shape (F, 4, 4): the object frame (global expert), B^l, then the ground-contact patches.
        slots: per expert (density, neighbour index (k,) or (F_e, k), log weights (same shape), frame slice).
        weights: per slot, the exponent of that expert's factor in the product (1: the plain product).
    """

    def __init__(self, frames: np.ndarray, slots: list[tuple[ConditionalMotionKDE, np.ndarray, np.ndarray, slice]],
                 weights: list[float] | None = None) -> None:
        self.frames = frames
        self.slots = slots
        self.weights = [1.0] * len(slots) if weights is None else list(weights)
        _, self.q_frames = pq_from_transform(frames)
        # the neighbours' motions, gathered once per step rather than once per candidate batch
        self._gathered = []
        for kde, index, log_w, cols in slots:
            bw = kde.bandwidths
            index = index.reshape(-1, index.shape[-1])
            self._gathered.append((kde.p[index], kde.q[index], log_w.reshape(index.shape) + kde._log_norm - bw.ang,
                                   1.0 / (2.0 * bw.sigma_p**2), bw.ang, cols))

    def log_density(self, q: np.ndarray, p_world_centre: np.ndarray) -> np.ndarray:
        """Sum of the experts' log densities of candidates, array, shape (S, 6) → (S,)."""
        p, quat = body_motions_of_candidates(q, p_world_centre, self.frames, self.q_frames)
        total = np.zeros(len(q))
        for (P_nb, Q_nb, log_c, lin, ang, cols), weight in zip(self._gathered, self.weights):
            if weight == 0.0:
                continue
            dp2 = ((p[:, cols, None, :] - P_nb) ** 2).sum(-1)  # (S, F_e, k)
            dot = np.abs(np.einsum("sfi,fki->sfk", quat[:, cols], Q_nb))
            log_k = log_c - lin * dp2 + ang * dot
            total += weight * logsumexp(log_k, axis=-1).sum(-1)
        return total


class PoEPredictor:
    """The ``poe`` predictor: the learned product of experts, optionally with the Boltzmann expert.

    Args:
        model: the trained experts.
        with_physics: replace the global expert by the Boltzmann expert (eq. 20).
        settings: prediction settings; the model's when None.
        physics_config: the Boltzmann expert's constants; configs/predictors/physics.yaml when None.
    """

    def __init__(self, model: PoEModel, *, with_physics: bool = False, settings: PoESettings | None = None,
                 physics_config: Any = None) -> None:
        self.model = model
        self.with_physics = with_physics
        self.settings = settings if settings is not None else model.settings
        self.physics_config = physics_config if physics_config is not None or not with_physics \
            else load_physics_config()
        self.name = "poe+physics" if with_physics else "poe"

    def _step_experts(self, T_world_object: np.ndarray, p_finger: np.ndarray, p_finger_next: np.ndarray,
                      trial: Trial, T_object_patch: np.ndarray) -> StepExperts:
        experts, s = self.model.experts, self.settings
        frames, slots, weights = [], [], []
        if not self.with_physics:
            c = global_conditions(T_world_object, p_finger, p_finger_next)
            slots.append((experts["global"], *experts["global"].neighbours(c), slice(0, 1)))
            weights.append(1.0)
            frames.append(T_world_object)
        lf = local_frames(trial.mesh, T_world_object[None], p_finger[None], _tip_radius(trial))
        c = local_conditions(lf, p_finger[None], p_finger_next[None])[0]
        n = len(frames)
        slots.append((experts["local"], *experts["local"].neighbours(c), slice(n, n + 1)))
        weights.append(1.0)
        frames.append(lf.T_world_Bl[0])
        T_world_patch = T_world_object @ T_object_patch
        cond = environment_conditions(T_world_patch)
        contact = cond[:, 0] <= s.contact_distance
        if contact.any() and s.environment_weight > 0:
            n = len(frames)
            idx, log_w = experts["environment"].neighbours(cond[contact])
            slots.append((experts["environment"], idx, log_w, slice(n, n + int(contact.sum()))))
            weights.append(s.environment_weight)
            frames.extend(T_world_patch[contact])
        return StepExperts(np.stack(frames), slots, weights)

    def rollout(self, trial: Trial, *, rng: np.random.Generator, draw: bool = False,
                physics: PhysicsExpert | None = None) -> np.ndarray:
        """One open-loop trajectory: the maximum at each step, or (``draw``) a draw from the final population.

        Returns:
            array, shape (T+1, 4, 4).
        """
        s = self.settings
        T_object_patch = surface_patches(trial.mesh, s.patches, rng=np.random.default_rng(s.patch_seed))
        p_object_centre = physics.p_object_centroid if physics is not None else np.asarray(trial.mesh.center_mass)
        Tf = trial.T_world_finger
        n = len(Tf)
        out = np.empty((n, 4, 4))
        out[0] = trial.T_world_object_initial
        q_prev = np.zeros(6)
        for t in range(n - 1):
            T, T_prev = out[t], out[t - 1] if t > 0 else out[0]
            c = T[:3, :3] @ p_object_centre + T[:3, 3]
            step = self._step_experts(T, Tf[t, :3, 3], Tf[t + 1, :3, 3], trial, T_object_patch)

            def f(q: np.ndarray) -> np.ndarray:
                value = step.log_density(q, c)
                if physics is not None:
                    value = value + physics.log_density(T, T_prev, Tf[t + 1], q) / s.temperature
                return value

            seeds = self._seeds(step, c)
            finger_step = float(np.linalg.norm(Tf[t + 1, :3, 3] - Tf[t, :3, 3]))
            half = np.array([s.translation_window + 2.0 * finger_step] * 3 + [s.rotation_window] * 3)
            X, fx = maximise(f, q_prev, half, seeds, rng=rng, settings=s)
            if draw:
                w = np.exp(fx - fx.max())
                i = int(rng.choice(len(fx), p=w / w.sum()))
            else:
                i = int(np.argmax(fx))
            q_prev = X[i]
            out[t + 1] = motion_about_centre(q_prev, c) @ T
        return out

    def _seeds(self, step: StepExperts, c: np.ndarray) -> np.ndarray:
        """Candidates from the heaviest neighbours of the first expert (global, or local with physics)."""
        kde, index, log_w, cols = step.slots[0]
        top = np.argsort(log_w)[::-1][: self.settings.seeds]
        return candidates_from_body_motions(kde.p[index[top]], kde.q[index[top]], step.frames[cols.start], c)

    def predict(self, trial: Trial, *, rng: np.random.Generator, samples: int = 0) -> Prediction:
        physics = None
        if self.with_physics:
            physics = PhysicsExpert(trial.mesh, trial.finger, config=self.physics_config, rng=rng,
                                    n_particles=self.settings.n_particles)
        T = self.rollout(trial, rng=rng, physics=physics)
        drawn = None
        if samples > 0:
            drawn = np.stack([self.rollout(trial, rng=rng, draw=True, physics=physics) for _ in range(samples)])
        return Prediction(T, drawn)


def maximise(f: Any, q_start: np.ndarray, half: np.ndarray, seeds: np.ndarray, *, rng: np.random.Generator,
             settings: PoESettings) -> tuple[np.ndarray, np.ndarray]:
    """Differential evolution (current-to-best/1/bin), vectorised over the population, maximising f.

    The box is ``q_start ± half``; zero motion, ``q_start`` and the expert seeds (clipped into the box)
    are in the first population.

    Args:
        f: maps array, shape (S, 6) to array, shape (S,).
        q_start: array, shape (6,).
        half: array, shape (6,).
        seeds: array, shape (M, 6).
        rng: the random generator.
        settings: population, generations, F, CR, tol.

    Returns:
        The final population, array, shape (P, 6), and its values, array, shape (P,).
    """
    P = settings.population
    lo, hi = q_start - half, q_start + half
    X = rng.uniform(lo, hi, size=(P, 6))
    k = P // 2
    X[:k] = q_start + rng.normal(scale=0.15, size=(k, 6)) * half
    m = min(len(seeds), P - 2)
    X[2:2 + m] = seeds[:m]
    X = np.clip(X, lo, hi)
    X[0], X[1] = 0.0, q_start
    fx = f(X)
    rows = np.arange(P)
    history = [fx.max()]
    for _ in range(settings.generations):
        best = X[np.argmax(fx)]
        r1 = (rows + rng.integers(1, P, size=P)) % P
        r2 = (r1 + rng.integers(1, P - 1, size=P)) % P
        r2 = np.where(r2 == rows, (r2 + 1) % P, r2)
        r2 = np.where(r2 == r1, (r2 + 1) % P, r2)
        V = X + settings.F * (best - X) + settings.F * (X[r1] - X[r2])
        cross = rng.uniform(size=(P, 6)) < settings.CR
        cross[rows, rng.integers(0, 6, size=P)] = True
        U = np.clip(np.where(cross, V, X), lo, hi)
        fu = f(U)
        better = fu >= fx
        X[better], fx[better] = U[better], fu[better]
        history.append(fx.max())
        # stop when the best has gained less than tol over the last `patience` generations
        if len(history) > settings.patience and history[-1] - history[-1 - settings.patience] < settings.tol:
            break
    return X, fx
