"""The learned experts' settings (configs/predictors/poe.yaml), the trained model and its file, and training."""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from predictors.errors import BadInput
from predictors.experts import TrainingData, expert_layout, surface_patches, training_data
from predictors.formats.trial import FingerGeometry, Trial
from predictors.io import atomic_savez, config_path, dataclass_from_mapping, read_npz, read_yaml_mapping
from predictors.kde import BandwidthBounds, ConditionalMotionKDE
from predictors.poe.gaps import steady_ground_truth


MODEL_FORMAT = "pushtrack-poe/1"


EXPERTS = ("global", "local", "environment")

#: How a trial that knows the object's pose at some steps only trains: ``steady`` fills the steps between with
#: the steady motion of predictors.poe.gaps; ``refuse`` rejects it.
GAP_FILLS = ("steady", "refuse")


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
    previous_motion: bool = False  # condition every expert on the previous motion too (eq. 1)
    residual: bool = False  # kernels on the motion relative to the previous one (predictors.experts.residual_motions)
    per_dimension_bandwidths: bool = False  # a conditioning width per dimension, not per group of them
    local_lever: bool = False  # the local expert also sees the centre of mass in its contact frame
    physics_finger_margin: float = 0.003  # m: the Boltzmann expert's finger inflation inside the product
    physics_seed: bool = False  # the Boltzmann expert's own minimum (its deterministic solver) joins the DE's seeds
    finger_friction: bool = False  # the Boltzmann factor counts friction with the finger, as physics alone does
    experts: tuple[str, ...] = EXPERTS  # the learned experts that enter the product (with physics: no global)
    gap_fill: str = "steady"  # a trial known at some steps only: "steady" motion between them, or "refuse" it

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
    experts = raw.pop("experts", EXPERTS)
    if not isinstance(experts, (list, tuple)) or not all(isinstance(e, str) for e in experts) \
            or not set(experts) <= set(EXPERTS) or len(set(experts)) != len(experts):
        raise BadInput(where, f"experts must be a list of distinct names among {', '.join(EXPERTS)}, got {experts!r}")
    # every number must be positive, but the environment expert's weight may be 0 (leave it out), and so may the
    # finger's inflation
    may_be_zero = ("environment_weight", "physics_finger_margin", "experts", "gap_fill")
    positive = frozenset(f.name for f in fields(PoESettings) if f.name not in may_be_zero)
    settings = dataclass_from_mapping(PoESettings, raw, where, positive=positive, exclude=frozenset({"experts"}))
    if settings.gap_fill not in GAP_FILLS:
        raise BadInput(where, f"gap_fill must be one of {', '.join(GAP_FILLS)}, got {settings.gap_fill!r}")
    return settings.replace(experts=tuple(experts))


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
        arrays = read_npz(path, what="model file")
        for key, value in arrays.items():
            if value.dtype.kind in "fc" and not np.all(np.isfinite(value)):
                raise BadInput(path, f"array {key!r} holds NaN or infinite values")
        fmt = str(arrays.get("format", ""))
        if fmt != MODEL_FORMAT:
            raise BadInput(path, f"model format must be {MODEL_FORMAT!r}, got {fmt or 'none'!r} "
                                 "(retrain it with pushtrack learn)")
        try:
            raw = json.loads(str(arrays["settings"]))
            settings = PoESettings(**{**raw, "experts": tuple(raw.get("experts", EXPERTS))})
            experts = {name: ConditionalMotionKDE.from_arrays(arrays, name) for name in EXPERTS}
            return cls(experts=experts, objects=[str(o) for o in arrays["objects"]], world=str(arrays["world"]),
                       n_trials=int(arrays["n_trials"]), settings=settings)
        except (KeyError, ValueError, TypeError, IndexError) as exc:
            raise BadInput(path, f"malformed model file: {exc}") from None


def trial_training_poses(trial: Trial, settings: PoESettings) -> np.ndarray:
    """The object poses a trial trains with, array, shape (T+1, 4, 4): its object.txt when that holds every
    step, else (``gap_fill: steady``) the known poses and the steady motion between them.

    Raises:
        BadInput: object.txt holds some steps only and ``gap_fill`` is ``refuse``; a malformed object.txt.
    """
    if trial.ground_truth_complete or settings.gap_fill == "refuse":
        return trial.ground_truth()
    return steady_ground_truth(trial, radius=contact_radius(trial.finger))


def trial_training_data(trial: Trial, settings: PoESettings) -> TrainingData:
    """The experts' samples from one recorded trial: its finger.txt and its object.txt
    (:func:`trial_training_poses`)."""
    return training_data(trial.mesh, trial_training_poses(trial, settings), trial.T_world_finger,
                         tip_radius=contact_radius(trial.finger), T_object_patch=object_patches(trial.mesh, settings),
                         contact_distance=settings.contact_distance, previous_motion=settings.previous_motion,
                         residual=settings.residual, lever=settings.local_lever)


def object_patches(mesh: trimesh.Trimesh, settings: PoESettings) -> np.ndarray:
    """The environment expert's surface patches on an object, array, shape (K, 4, 4), ``T_object_patch``
    (drawn with the settings' own seed: they are part of the model, not of a run)."""
    return surface_patches(mesh, settings.patches, rng=np.random.default_rng(settings.patch_seed))


def contact_radius(finger: FingerGeometry) -> float:
    """The radius of the finger's part that touches the object: the tip sphere's, or the probe cylinder's."""
    return finger.tip_radius if finger.shape == "sphere_rod" else finger.radius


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
    for name, key in (("global", "global_"), ("local", "local"), ("environment", "environment")):
        floor, dim_groups = expert_layout(name, previous_motion=settings.previous_motion,
                                          per_dimension=settings.per_dimension_bandwidths, lever=settings.local_lever)
        (c, p, quat), g = getattr(joined, key), group[key]
        if len(c) == 0:  # no patch ever touched the ground: a flat density that never prefers anything
            c, p, quat, g = np.zeros((1, len(floor))), np.zeros((1, 3)), np.array([[0.0, 0.0, 0.0, 1.0]]), np.zeros(1)
        if len(c) > settings.max_samples:
            keep = np.sort(rng.choice(len(c), size=settings.max_samples, replace=False))
            c, p, quat, g = c[keep], p[keep], quat[keep], g[keep]
        experts[name] = ConditionalMotionKDE.fit(c, p, quat, rng=rng, scale_floor=floor, bounds=bounds,
                                                 fit_samples=settings.fit_samples, k=settings.neighbours, groups=g,
                                                 dim_groups=dim_groups)
    worlds = sorted({str(t.meta.get("world", "unknown")) for t in trials})
    objects = sorted({str(t.meta["object"].get("name", "unknown")) for t in trials})
    return PoEModel(experts=experts, objects=objects, world="+".join(worlds), n_trials=len(trials), settings=settings)
