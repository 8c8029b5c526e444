"""The particle filter's motion-model settings (configs/tracking.yaml)."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from configs import config_path
from predictors.errors import BadInput
from predictors.yamlfile import read_yaml_mapping


@dataclass(frozen=True)
class MotionSettings:
    """How the filter's motion model proposes; see configs/tracking.yaml for how each value was set.

    Attributes:
        expert_points: the Boltzmann expert's object points.
        de_population, de_generations: the per-step search for the mean particle's most likely motion.
        candidates: candidate motions per particle and step.
        sigma_horizontal, sigma_vertical: metres per step, the proposal's spread per world axis.
        sigma_rotation: radians per step, per axis.
        own_motion_fraction: share of the candidates drawn around each particle's own last motion.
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
    own_motion_fraction: float = 0.0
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
    known = {f.name: f for f in fields(MotionSettings) if f.name != "source"}
    values: dict[str, Any] = {}
    for key, value in raw.items():
        if key not in known:
            raise BadInput(where, f"unknown key {key}")
        default = known[key].default
        if key == "physics":
            if not isinstance(value, dict):
                raise BadInput(where, "physics must be a mapping of configs/predictors/physics.yaml keys")
        elif isinstance(default, int):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise BadInput(where, f"{key} must be a positive integer, got {value!r}")
        elif isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
            raise BadInput(where, f"{key} must be a non-negative number, got {value!r}")
        values[key] = value
    settings = MotionSettings(**values, source=str(where))
    if settings.own_motion_fraction > 1:
        raise BadInput(where, f"own_motion_fraction must be in [0, 1], got {settings.own_motion_fraction}")
    return settings
