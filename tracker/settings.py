"""The particle filter's motion-model settings (configs/tracking.yaml)."""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from predictors.io import config_path
from predictors.errors import BadInput
from predictors.io import dataclass_from_mapping, read_yaml_mapping
from tracker.spin.quasi_static import LIMITS as SPIN_LIMITS


SPIN_MODELS = ("quasi_static", "energy", "simulated")


@dataclass(frozen=True)
class MotionSettings:
    """How the filter's motion model proposes; see configs/tracking.yaml for how each value was set.

    Attributes:
        expert_points: the Boltzmann expert's object points.
        de_population, de_generations: the per-step search for the mean particle's most likely motion.
        candidates: candidate motions per particle and step.
        sigma_horizontal, sigma_vertical: metres per step, the proposal's spread per world axis.
        sigma_rotation: radians per step, about the vertical axis.
        sigma_tilt: radians per step, about each horizontal axis.
        own_motion_fraction: share of the candidates drawn around each particle's own last motion.
        condition_spin: give a rotationally symmetric object's unobservable spin its most likely value
            given the rest of the estimated motion (tracker/symmetry.py).
        spin_model: ``quasi_static`` (the moment balance about the finger, tracker/quasi_static.py, where it
            applies, else the expert), ``energy`` (the Boltzmann expert's most likely spin always) or
            ``simulated`` (quasi_static, but standing in contact one step simulated in ``spin_world``,
            tracker/simulated_spin.py, for an object listed in ``centres_of_mass`` tracked with its arm's
            joints, whose filter then also retries a badly explained frame around the simulated step;
            quasi_static otherwise).
        spin_limits: how quasi_static chooses a standing object's spin between rolling on the finger and
            the zero-moment spin: ``cone`` (the finger's friction cone decides) or ``mean`` (their mean).
        finger_mu: the finger's friction coefficient, for whether the finger sticks (``cone``).
        spin_world: the world profile ``simulated`` runs in (a name or path, as sim/step.py's world_from_spec).
        centres_of_mass: per object name, its centre of mass minus its geometric centre, object frame, metres.
        physics: keys replacing configs/predictors/physics.yaml's for the filter's expert.
        source: the file these came from (for the expert's error messages).
    """

    expert_points: int = 128
    de_population: int = 16
    de_generations: int = 10
    candidates: int = 6
    sigma_horizontal: float = 0.0015
    sigma_vertical: float = 0.0005
    sigma_rotation: float = 0.015
    sigma_tilt: float = 0.015
    own_motion_fraction: float = 0.0
    condition_spin: bool = True
    spin_model: str = "quasi_static"
    spin_limits: str = "cone"
    finger_mu: float = 0.25
    spin_world: str = "virtual"
    centres_of_mass: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    physics: dict[str, Any] = field(default_factory=dict)
    source: str | None = None


def load_motion_settings(path: str | os.PathLike | None = None) -> MotionSettings:
    """Read the motion-model settings.

    Args:
        path: a YAML file; configs/tracking.yaml when None.

    Raises:
        BadInput: missing file, malformed YAML, unknown keys or invalid values.
    """
    where = Path(path) if path is not None else config_path("tracking.yaml")
    raw = dict(read_yaml_mapping(where, what="tracking configuration"))
    physics = raw.pop("physics", {})
    if not isinstance(physics, dict):
        raise BadInput(where, "physics must be a mapping of configs/predictors/physics.yaml keys")
    centres = raw.pop("centres_of_mass", None) or {}
    if not isinstance(centres, dict):
        raise BadInput(where, "centres_of_mass must map object names to [x, y, z]")
    for name, value in centres.items():
        ok = isinstance(value, list) and len(value) == 3 and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                                  for v in value)
        if not ok or not all(math.isfinite(v) for v in value):
            raise BadInput(where, f"centres_of_mass.{name} must be [x, y, z] in metres, got {value!r}")
    settings = dataclass_from_mapping(MotionSettings, raw, where,
                                      exclude=frozenset({"physics", "source", "centres_of_mass"}))
    settings = dataclasses.replace(settings, physics=physics, source=str(where),
                                   centres_of_mass={str(k): tuple(float(v) for v in c) for k, c in centres.items()})
    if settings.spin_model not in SPIN_MODELS:
        raise BadInput(where, f"spin_model must be one of {', '.join(SPIN_MODELS)}, got {settings.spin_model!r}")
    if settings.spin_limits not in SPIN_LIMITS:
        raise BadInput(where, f"spin_limits must be one of {', '.join(SPIN_LIMITS)}, got {settings.spin_limits!r}")
    if settings.own_motion_fraction > 1:
        raise BadInput(where, f"own_motion_fraction must be in [0, 1], got {settings.own_motion_fraction}")
    return settings
