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
import trimesh

from predictors.de import Stalled, initial_population, minimise, search_window
from predictors.experts import (environment_conditions, global_conditions, local_conditions, local_frames,
                                previous_motion_conditions, residual_motions)
from predictors.formats.trial import FingerGeometry, Trial
from predictors.kde import ConditionalMotionKDE
from predictors.physics import PhysicsExpert, load_physics_config
from predictors.physics.config import check_fitted_object
from predictors.poe.model import PoEModel, PoESettings, contact_radius, object_patches
from predictors.predictor import OnStep, Prediction, RolloutStep
from predictors.sampling import logsumexp
from predictors.se3 import (apply_motion_about_centre, exp_from_transform, inertial_from_body_motion, invert_transform,
                            pq_from_transform, quaternion_products, quaternions_from_rotvecs, rotation_from_rotvec, transform_from_pq)


def body_motions_of_candidates(q: np.ndarray, p_world_centre: np.ndarray, T_world_X: np.ndarray,
                               quat_X: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 7b for candidate motions about a centre, seen from frames X, without building matrices.

    A candidate moves a point x to R (x − c) + c + t; frame X (R_X, p_X) then moves by
    ``T_body = (R_Xᵀ R R_X, R_Xᵀ (R (p_X − c) + c + t − p_X))``.

    Args:
        q: array, shape (S, 6), the candidate motions.
        p_world_centre: array, shape (3,).
        T_world_X: array, shape (F, 4, 4).
        quat_X: array, shape (F, 4), the frames' quaternions (computed when None).

    Returns:
        p: array, shape (S, F, 3). quat: array, shape (S, F, 4).
    """
    quat_candidates = quaternions_from_rotvecs(q[:, 3:])  # (S, 4)
    if quat_X is None:
        _, quat_X = pq_from_transform(T_world_X)  # (F, 4)
    quat_X_inv = quat_X * np.array([-1.0, -1.0, -1.0, 1.0])
    quat = quaternion_products(quaternion_products(quat_X_inv[None], quat_candidates[:, None]), quat_X[None])
    R = rotation_from_rotvec(q[:, 3:])  # (S, 3, 3)
    d = T_world_X[:, :3, 3] - p_world_centre  # (F, 3)
    moved = np.einsum("sij,fj->sfi", R, d) + p_world_centre + q[:, None, :3] - T_world_X[:, :3, 3]
    p = np.einsum("fji,sfj->sfi", T_world_X[:, :3, :3], moved)
    return p, quat


def candidates_from_body_motions(p_body: np.ndarray, quat_body: np.ndarray, T_world_X: np.ndarray,
                                 p_world_centre: np.ndarray) -> np.ndarray:
    """Inverse of :func:`body_motions_of_candidates` for one frame: eq. 4, then (t, rotation vector).

    Args:
        p_body: array, shape (M, 3). quat_body: array, shape (M, 4). T_world_X: array, shape (4, 4).
        p_world_centre: array, shape (3,).

    Returns:
        array, shape (M, 6), the candidate motions.
    """
    T_in = inertial_from_body_motion(T_world_X, transform_from_pq(p_body, quat_body))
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
                 weights: list[float] | None = None, previous: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        self.frames = frames
        self.slots = slots
        self.weights = [1.0] * len(slots) if weights is None else list(weights)
        self.previous = previous  # residual kernels: the previous motion in each frame, (F, 3) and (F, 4)
        _, self.quat_frames = pq_from_transform(frames)
        # the neighbours' motions, gathered once per step rather than once per candidate batch
        self._gathered = []
        for kde, index, log_w, cols in slots:
            bw = kde.bandwidths
            index = index.reshape(-1, index.shape[-1])
            self._gathered.append((kde.p[index], kde.quat[index], log_w.reshape(index.shape) + kde._log_norm - bw.ang,
                                   1.0 / (2.0 * bw.sigma_p**2), bw.ang, cols))

    def log_density(self, q: np.ndarray, p_world_centre: np.ndarray) -> np.ndarray:
        """The weighted sum of the experts' log densities of candidate motions about a centre.

        Args:
            q: array, shape (S, 6), the candidate motions.
            p_world_centre: array, shape (3,), the centre they move about (the object's centroid).

        Returns:
            array, shape (S,).
        """
        total = np.zeros(len(q))
        if not self.slots:  # no learned expert has a say (physics alone, or no contact for the environment's)
            return total
        p, quat = body_motions_of_candidates(q, p_world_centre, self.frames, self.quat_frames)
        if self.previous is not None:
            p, quat = residual_motions(p, quat, self.previous[0][None], self.previous[1][None])
        for (p_nb, quat_nb, log_c, lin, ang, cols), weight in zip(self._gathered, self.weights):
            if weight == 0.0:
                continue
            dp2 = ((p[:, cols, None, :] - p_nb) ** 2).sum(-1)  # (S, F_e, k)
            dot = np.abs(np.einsum("sfi,fki->sfk", quat[:, cols], quat_nb))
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

    def patches(self, mesh: trimesh.Trimesh) -> np.ndarray:
        """The environment expert's surface patches on an object (``predictors.poe.model.object_patches``)."""
        return object_patches(mesh, self.settings)

    def experts_at(self, T_world_object: np.ndarray, p_finger: np.ndarray, p_finger_next: np.ndarray, *,
                   mesh: trimesh.Trimesh, finger: FingerGeometry, T_object_patch: np.ndarray,
                   T_in_prev: np.ndarray | None = None) -> StepExperts:
        """The experts' density of candidate motions at one pose (eq. 11, or eq. 20 without its Boltzmann
        factor): ``experts_at(...).log_density(q, p_world_centre)``.

        Args:
            T_world_object: array, shape (4, 4), the object now.
            p_finger, p_finger_next: array, shape (3,), the fingertip now and one step on.
            mesh: the object's mesh.
            finger: the finger's geometry.
            T_object_patch: array, shape (K, 4, 4), from :meth:`patches`.
            T_in_prev: array, shape (4, 4), the object's inertial motion from t − 1 to t (identity when None), for
                models trained with ``previous_motion`` or ``residual``.
        """
        experts, s, trained = self.model.experts, self.settings, self.model.settings
        T_in_prev = np.eye(4) if T_in_prev is None else np.asarray(T_in_prev, dtype=float)
        uses_previous = trained.previous_motion or trained.residual
        frames, slots, weights, previous = [], [], [], []

        def add(name: str, T_world_X: np.ndarray, c: np.ndarray, weight: float) -> None:
            # T_world_X (F, 4, 4) and c (F, d): one factor per frame
            if uses_previous:
                c_prev, quat_prev = previous_motion_conditions(T_world_X, np.broadcast_to(T_in_prev, T_world_X.shape))
                if trained.previous_motion:
                    c = np.concatenate([c, c_prev], axis=-1)
                previous.append((c_prev[:, :3], quat_prev))
            n = len(frames)
            idx, log_w = experts[name].neighbours(c if len(c) > 1 else c[0])
            slots.append((experts[name], idx, log_w, slice(n, n + len(T_world_X))))
            weights.append(weight)
            frames.extend(T_world_X)

        if not self.with_physics and "global" in s.experts:
            add("global", T_world_object[None], global_conditions(T_world_object, p_finger, p_finger_next)[None], 1.0)
        if "local" in s.experts:
            lf = local_frames(mesh, T_world_object[None], p_finger[None], contact_radius(finger))
            centre = (T_world_object[:3, :3] @ np.asarray(mesh.center_mass) + T_world_object[:3, 3])[None] \
                if trained.local_lever else None
            add("local", lf.T_world_Bl, local_conditions(lf, p_finger[None], p_finger_next[None], p_world_centre=centre),
                1.0)
        T_world_patch = T_world_object @ T_object_patch
        cond = environment_conditions(T_world_patch)
        contact = cond[:, 0] <= s.contact_distance
        if contact.any() and s.environment_weight > 0 and "environment" in s.experts:
            add("environment", T_world_patch[contact], cond[contact], s.environment_weight)
        residual = None
        if trained.residual and previous:
            residual = (np.concatenate([p for p, _ in previous]), np.concatenate([q for _, q in previous]))
        return StepExperts(np.stack(frames) if frames else np.zeros((0, 4, 4)), slots, weights, residual)

    def rollout(self, trial: Trial, *, rng: np.random.Generator, draw: bool = False,
                physics: PhysicsExpert | None = None, on_step: OnStep | None = None,
                sample: int | None = None) -> np.ndarray:
        """One open-loop trajectory: the maximum at each step, or (``draw``) a draw from the final population.

        ``on_step`` gets each step's :class:`~predictors.predictor.RolloutStep`: of the most likely trajectory,
        or of sample number ``sample``.

        Returns:
            array, shape (T+1, 4, 4).
        """
        T_object_patch = self.patches(trial.mesh)
        p_object_centre = physics.p_object_centroid if physics is not None else np.asarray(trial.mesh.center_mass)
        Tf = trial.T_world_finger
        n = len(Tf)
        out = np.empty((n, 4, 4))
        out[0] = trial.T_world_object_initial
        q_prev = np.zeros(6)
        for t in range(n - 1):
            T, T_prev = out[t], out[t - 1] if t > 0 else out[0]
            c = T[:3, :3] @ p_object_centre + T[:3, 3]
            step = self.experts_at(T, Tf[t, :3, 3], Tf[t + 1, :3, 3], mesh=trial.mesh, finger=trial.finger,
                                   T_object_patch=T_object_patch, T_in_prev=T @ invert_transform(T_prev))

            X, fx = self.search(step, c, physics=physics, T_world_object=T, T_world_object_prev=T_prev,
                                T_world_finger=Tf[t], T_world_finger_next=Tf[t + 1], q_prev=q_prev, rng=rng)
            if draw:
                w = np.exp(fx - fx.max())
                i = int(rng.choice(len(fx), p=w / w.sum()))
            else:
                i = int(np.argmax(fx))
            q_prev = X[i]
            out[t + 1] = apply_motion_about_centre(T, q_prev, p_object_centre)
            if on_step is not None:
                on_step(RolloutStep(t + 1, T_world_object=out[t + 1]) if sample is None else
                        RolloutStep(t + 1, samples=out[t + 1][None], sample_index=np.array([sample])))
        return out

    def objective(self, step: StepExperts, c: np.ndarray, *, physics: PhysicsExpert | None,
                  T_world_object: np.ndarray, T_world_object_prev: np.ndarray, T_world_finger: np.ndarray,
                  T_world_finger_next: np.ndarray) -> Any:
        """The log density that one step maximises (eq. 11, or eq. 20 with ``physics``): maps candidates,
        array, shape (S, 6), to array, shape (S,)."""
        s = self.settings
        To = T_world_finger if s.finger_friction else None

        def f(q: np.ndarray) -> np.ndarray:
            value = step.log_density(q, c)
            if physics is not None:
                value = value + physics.log_density(T_world_object, T_world_object_prev, T_world_finger_next, q,
                                                    T_world_finger=To) / s.temperature
            return value

        return f

    def search(self, step: StepExperts, c: np.ndarray, *, physics: PhysicsExpert | None, T_world_object: np.ndarray,
               T_world_object_prev: np.ndarray, T_world_finger: np.ndarray, T_world_finger_next: np.ndarray,
               q_prev: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """One step's maximisation of :meth:`objective` by differential evolution, seeded with the experts'
        heaviest neighbours (and, with ``physics_seed``, the Boltzmann expert's own minimum).

        Args:
            step: from :meth:`experts_at`. c: array, shape (3,), the object's centre of mass in the world.
            T_world_object, T_world_object_prev, T_world_finger, T_world_finger_next: array, shape (4, 4).
            q_prev: array, shape (6,), the previous motion (the search box's centre).

        Returns:
            The final population, array, shape (P, 6), and its log densities, array, shape (P,).
        """
        s = self.settings
        f = self.objective(step, c, physics=physics, T_world_object=T_world_object,
                           T_world_object_prev=T_world_object_prev, T_world_finger=T_world_finger,
                           T_world_finger_next=T_world_finger_next)
        seeds = self._seeds(step, c)
        if physics is not None and s.physics_seed:
            # eq. 20's product is the Boltzmann density reweighted by the experts: its own minimum (found by the
            # deterministic solver far more exactly than 24 x 25 DE evaluations can) is where the product's
            # mode lies when the experts are flat, and the DE keeps the best it has seen
            q_phys = physics.most_likely_motion(T_world_object, T_world_object_prev, T_world_finger_next, rng=rng,
                                                q_start=q_prev, T_world_finger=T_world_finger)
            seeds = np.vstack([q_phys[None], seeds])
        half = search_window(T_world_finger[:3, 3], T_world_finger_next[:3, 3], translation=s.translation_window,
                             rotation=s.rotation_window)
        return maximise(f, q_prev, half, seeds, rng=rng, settings=s)

    def _seeds(self, step: StepExperts, c: np.ndarray) -> np.ndarray:
        """Candidates from the heaviest neighbours of the first expert (global, or local with physics)."""
        if not step.slots:
            return np.zeros((0, 6))
        kde, index, log_w, cols = step.slots[0]
        if index.ndim == 2:  # the environment's patches: the first patch's neighbours
            index, log_w = index[0], log_w[0]
        top = np.argsort(log_w)[::-1][: self.settings.seeds]
        p, quat = kde.p[index[top]], kde.quat[index[top]]
        if step.previous is not None:  # residual kernels: the neighbours' changes of motion, after this one's
            p_prev, quat_prev = step.previous[0][cols.start], step.previous[1][cols.start]
            p, quat = p + p_prev, quaternion_products(quat_prev[None], quat)
        return candidates_from_body_motions(p, quat, step.frames[cols.start], c)

    def predict(self, trial: Trial, *, rng: np.random.Generator, samples: int = 0,
                on_step: OnStep | None = None) -> Prediction:
        physics = None
        if self.with_physics:
            check_fitted_object(self.physics_config, trial)
            physics = PhysicsExpert(trial.mesh, trial.finger, rng=rng, n_particles=self.settings.n_particles,
                                    config=self.physics_config.replace(finger_margin=self.settings.physics_finger_margin))
        T = self.rollout(trial, rng=rng, physics=physics, on_step=on_step)
        drawn = None
        if samples > 0:  # one whole sampled trajectory after another
            drawn = np.stack([self.rollout(trial, rng=rng, draw=True, physics=physics, on_step=on_step, sample=i)
                              for i in range(samples)])
        return Prediction(T, drawn)


def maximise(f: Any, q_start: np.ndarray, half: np.ndarray, seeds: np.ndarray, *, rng: np.random.Generator,
             settings: PoESettings) -> tuple[np.ndarray, np.ndarray]:
    """Maximise f by differential evolution (predictors/de.py) in the box ``q_start ± half``.

    Half of the first population is drawn about ``q_start``; zero motion, ``q_start`` and the expert seeds
    (clipped into the box) are in it too. The search stops when the best has gained less than ``tol`` over
    the last ``patience`` generations.

    Args:
        f: maps array, shape (S, 6) to array, shape (S,).
        q_start: array, shape (6,).
        half: array, shape (6,).
        seeds: array, shape (M, 6).
        rng: the random generator.
        settings: population, generations, F, CR, tol, patience.

    Returns:
        The final population, array, shape (P, 6), and its values, array, shape (P,).
    """
    P = settings.population
    X0 = initial_population(q_start, half, size=P, near=slice(0, P // 2), rng=rng, seeds=seeds)
    X, negative = minimise(lambda X: -f(X), X0, q_start - half, q_start + half, rng=rng, F=settings.F,
                           CR=settings.CR, generations=settings.generations,
                           stop=Stalled(settings.tol, settings.patience))
    return X, -negative
