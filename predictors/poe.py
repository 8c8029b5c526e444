"""The product of learned experts (eq. 9, 11), alone or with the Boltzmann expert as global expert (eq. 20).

At each step the predicted motion is the candidate q (a rigid motion in the world frame about the
object's centroid, as in predictors/physics.py) that maximises

    log p_global(q) + log p_local(q) + Σ_k log p_env,k(q)                         (eq. 11)

or, with physics, the same with log p_global replaced by −E(q) / (kT · temperature)  (eq. 20),

found by differential evolution, and the prediction is rolled out open loop over the whole trial.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from configs import config_path
from predictors.atomic import atomic_savez
from predictors.errors import BadInput
from predictors.experts import (DIM_GROUPS, ENV_SCALE_FLOOR, GLOBAL_SCALE_FLOOR, LOCAL_SCALE_FLOOR, TrainingData,
                                environment_conditions, global_conditions, local_conditions, local_frames,
                                surface_patches, training_data)
from predictors.kde import (BandwidthBounds, ConditionalMotionKDE, logsumexp, quaternion_products,
                            quaternions_from_rotvecs)
from predictors.physics import PhysicsExpert, load_physics_config, motion_about_centre, rotation_from_rotvec
from predictors.predictor import Prediction
from predictors.se3 import exp_from_transform, invert_transform, pq_from_transform
from predictors.trial import Trial
from predictors.yamlfile import read_yaml_mapping

MODEL_FORMAT = "pushtrack-poe/1"
EXPERTS = ("global", "local", "environment")


@dataclass(frozen=True)
class PoESettings:
    """Settings of the learned experts and their maximisation; see configs/predictors/poe.yaml."""

    neighbours: int = 48
    patches: int = 12
    patch_seed: int = 7
    contact_distance: float = 0.006
    fit_samples: int = 600
    max_samples: int = 60000
    sigma_p_min: float = 5e-4
    ang_max: float = 2000.0
    h_min: float = 0.02
    temperature: float = 1.0
    n_particles: int = 128
    population: int = 24
    generations: int = 25
    F: float = 0.6
    CR: float = 0.9
    tol: float = 1e-3
    patience: int = 4
    translation_window: float = 0.004
    rotation_window: float = 0.06
    seeds: int = 8
    environment_weight: float = 0.1

    def replace(self, **changes: Any) -> "PoESettings":
        return PoESettings(**{**asdict(self), **changes})


def load_poe_settings(path: str | os.PathLike | None = None, **overrides: Any) -> PoESettings:
    """Read configs/predictors/poe.yaml (or ``path``), then apply ``overrides``.

    Raises:
        BadInput: missing file, malformed YAML, unknown keys or values of the wrong type.
    """
    where = Path(path) if path is not None else config_path("predictors", "poe.yaml")
    raw = read_yaml_mapping(where, what="product-of-experts configuration", empty_ok=True)
    raw = {**raw, **{k: v for k, v in overrides.items() if v is not None}}
    known = {f.name: f for f in fields(PoESettings)}
    values = {}
    for key, value in raw.items():
        if key not in known:
            raise BadInput(where, f"unknown key {key}")
        default = known[key].default
        if isinstance(default, int):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise BadInput(where, f"{key} must be a positive integer, got {value!r}")
        elif (isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value < 0
              or (value == 0 and key != "environment_weight")):
            raise BadInput(where, f"{key} must be a positive number, got {value!r}")
        values[key] = type(default)(value)
    return PoESettings(**values)


# -- the model -------------------------------------------------------------------------------------------


@dataclass
class PoEModel:
    """The three learned experts and what they were trained on.

    Attributes:
        experts: "global", "local", "environment" → their conditional densities.
        objects: the training trials' object names.
        world: the training trials' world ("real", "virtual", or several joined by "+").
        n_trials: how many training trials.
        settings: the settings it was trained with (prediction uses them too).
    """

    experts: dict[str, ConditionalMotionKDE]
    objects: list[str]
    world: str
    n_trials: int
    settings: PoESettings = field(default_factory=PoESettings)

    def save(self, path: str | os.PathLike) -> None:
        """Write an .npz (no pickle) atomically."""
        arrays: dict[str, np.ndarray] = {
            "format": np.array(MODEL_FORMAT), "objects": np.array(self.objects, dtype=str),
            "world": np.array(self.world), "n_trials": np.array(self.n_trials),
            "settings": np.array(json.dumps(asdict(self.settings)))}
        for name, kde in self.experts.items():
            arrays.update(kde.arrays(name))
        atomic_savez(path, **arrays)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "PoEModel":
        """Read a model file.

        Raises:
            BadInput: not a readable .npz, another format version, or missing or malformed arrays.
        """
        path = Path(path)
        if not path.is_file():
            raise BadInput(path, "no such model file")
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {key: data[key] for key in data.files}
        except (OSError, ValueError, EOFError) as exc:
            raise BadInput(path, f"not a readable .npz model file: {exc}") from None
        fmt = str(arrays.get("format", ""))
        if fmt != MODEL_FORMAT:
            raise BadInput(path, f"model format must be {MODEL_FORMAT!r}, got {fmt or 'none'!r} "
                                 "(retrain it with pushtrack learn)")
        try:
            settings = PoESettings(**json.loads(str(arrays["settings"])))
            experts = {name: ConditionalMotionKDE.from_arrays(arrays, name) for name in EXPERTS}
            return cls(experts=experts, objects=[str(o) for o in arrays["objects"]], world=str(arrays["world"]),
                       n_trials=int(arrays["n_trials"]), settings=settings)
        except (KeyError, ValueError, TypeError, IndexError) as exc:
            raise BadInput(path, f"malformed model file: {exc}") from None


def trial_training_data(trial: Trial, settings: PoESettings) -> TrainingData:
    """The experts' samples from one recorded trial: its finger.txt and its whole object.txt."""
    patches = surface_patches(trial.mesh, settings.patches, rng=np.random.default_rng(settings.patch_seed))
    return training_data(trial.mesh, trial.ground_truth(), trial.T_world_finger, tip_radius=_tip_radius(trial),
                         T_object_patch=patches, contact_distance=settings.contact_distance)


def _tip_radius(trial: Trial) -> float:
    f = trial.finger
    return f.tip_radius if f.shape == "sphere_rod" else f.radius


def train(trials: list[Trial], *, rng: np.random.Generator, settings: PoESettings | None = None,
          data: list[TrainingData] | None = None) -> PoEModel:
    """Fit the three experts to recorded trials.

    Args:
        trials: the training trials (each needs its object.txt).
        rng: draws the bandwidth-fit subsamples and, above ``max_samples``, which samples are kept.
        settings: the settings; configs/predictors/poe.yaml when None.
        data: the trials' samples when already extracted (one per trial, same order).

    Raises:
        BadInput: no trials.
    """
    settings = settings if settings is not None else load_poe_settings()
    if not trials:
        raise BadInput("training set", "holds no trials")
    data = data if data is not None else [trial_training_data(t, settings) for t in trials]
    joined = TrainingData.concatenate(data)
    group = {name: np.concatenate([np.full(len(getattr(d, name)[0]), i) for i, d in enumerate(data)])
             for name in ("global_", "local", "environment")}
    bounds = BandwidthBounds(sigma_p_min=settings.sigma_p_min, ang_max=settings.ang_max, h_min=settings.h_min)
    experts = {}
    for name, key, floor in (("global", "global_", GLOBAL_SCALE_FLOOR), ("local", "local", LOCAL_SCALE_FLOOR),
                             ("environment", "environment", ENV_SCALE_FLOOR)):
        (c, p, q), g = getattr(joined, key), group[key]
        if len(c) == 0:  # no patch ever touched the ground: a flat density that never prefers anything
            c, p, q, g = np.zeros((1, len(floor))), np.zeros((1, 3)), np.array([[0.0, 0.0, 0.0, 1.0]]), np.zeros(1)
        if len(c) > settings.max_samples:
            keep = np.sort(rng.choice(len(c), size=settings.max_samples, replace=False))
            c, p, q, g = c[keep], p[keep], q[keep], g[keep]
        experts[name] = ConditionalMotionKDE.fit(c, p, q, rng=rng, scale_floor=floor, bounds=bounds,
                                                 fit_samples=settings.fit_samples, k=settings.neighbours, groups=g,
                                                 dim_groups=DIM_GROUPS[name])
    worlds = sorted({str(t.meta.get("world", "unknown")) for t in trials})
    objects = sorted({str(t.meta["object"].get("name", "unknown")) for t in trials})
    return PoEModel(experts=experts, objects=objects, world="+".join(worlds), n_trials=len(trials), settings=settings)


# -- scoring candidates ------------------------------------------------------------------------------------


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
